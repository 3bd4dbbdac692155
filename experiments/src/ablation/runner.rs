//! Executes an ablation plan: pre-trainings, post-trainings (reused when their folder
//! already holds the finished run of the same config, resumed when it holds part of it),
//! every variant's evaluation on the same seeded trials, then the results page. The
//! tasks go to `jobs` worker threads (Burn's CPU backend uses one core per run unless
//! `threads` says otherwise), each as soon as the tasks it needs are done
//! (`ablation::scheduler`); every run depends only on its own config and seed, so the
//! results do not depend on `jobs`.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use burn::prelude::*;
use vlia_core::Registry;
use vlia_core::normalization::DatasetStats;
use vlia_heads::vlia::Vlia;

use crate::ablation::config::{AblationConfig, slug};
use crate::ablation::plan::{TrainJob, VariantPlan, plan};
use crate::ablation::results::{self, JobTiming};
use crate::ablation::scheduler::run_tasks;
use crate::ablation::variant::{VariantResult, VariantSummary};
use vlia_eval::closed_loop::TABLE_SPLITS;
use vlia_eval::video::{self, VideoOutcome};
use vlia_eval::{EvalOptions, evaluate_with_rollouts};
use vlia_train::checkpoint;
use vlia_train::error::{Result, RunError};
use vlia_train::phase::total_steps;
use vlia_train::trained_policy::eval_weights;
use vlia_train::trainer::training_differences;
use vlia_train::{ProgressOutput, RunSetup};
use vlia_train::{TrainOptions, train};

/// How to run an ablation.
#[derive(Clone, Debug)]
pub struct AblationOptions {
    pub config_path: PathBuf,
    /// Preset name (`None` = the file's default).
    pub preset: Option<String>,
    /// Replaces `[ablation] output_dir`.
    pub output_dir: Option<PathBuf>,
    pub device: Device,
    /// Runs at once (at least 1).
    pub jobs: usize,
    /// Threads per training step (`TrainOptions::threads`).
    pub threads: usize,
    pub progress: ProgressOutput,
}

/// Where the results went.
#[derive(Debug)]
pub struct AblationOutcome {
    pub root: PathBuf,
    pub results_md: PathBuf,
    pub results_json: PathBuf,
    pub rows: Vec<VariantResult>,
    pub wall_seconds: f64,
}

/// What a task of the ablation produced (shared with the tasks that depend on it).
#[derive(Clone)]
enum TaskOutput {
    Trained(Arc<Trained>),
    Evaluated(Arc<VariantResult>),
}

/// A finished training's weights for evaluation (EMA when kept and asked for).
struct Trained {
    model: Vlia,
    stats: DatasetStats,
    checkpoint: PathBuf,
    timing: JobTiming,
}

fn run_job(job: &TrainJob, registry: &Registry, options: &AblationOptions) -> Result<Trained> {
    let setup = RunSetup::new(&job.config, registry)?;
    let total = total_steps(&job.config.train);
    let started = Instant::now();
    let latest = checkpoint::latest(&job.dir.join("checkpoints"))?;
    let mut resume = false;
    let pick = |model, ema| eval_weights(job.config.eval.use_ema, model, ema);
    if let Some(path) = &latest {
        let meta = checkpoint::read_meta(path)?;
        let changed = training_differences(&meta.config, &job.config);
        if !changed.is_empty() {
            return Err(RunError::file(
                &job.dir,
                format!(
                    "holds a training of another config ({}; checkpoint vs plan): delete the folder (or choose another [ablation] name) to retrain",
                    changed.join(", ")
                ),
            ));
        }
        if meta.step == total {
            options.progress.say(&format!(
                "  reusing the finished run in {}",
                job.dir.display()
            ));
            let loaded = checkpoint::load_for(path, &setup, &options.device)?;
            return Ok(Trained {
                model: pick(loaded.model, loaded.ema),
                stats: loaded.meta.stats,
                checkpoint: path.clone(),
                timing: JobTiming {
                    dir: job.dir.clone(),
                    used_by: job.used_by.clone(),
                    steps: total,
                    seconds: None,
                },
            });
        }
        resume = true;
        options.progress.say(&format!(
            "  resuming {} from step {}",
            job.dir.display(),
            meta.step
        ));
    }
    let outcome = train(
        &setup,
        &TrainOptions {
            out_dir: job.dir.clone(),
            resume,
            stop_after: None,
            device: options.device.clone(),
            progress: options.progress.clone(),
            threads: options.threads,
            on_checkpoint: vlia_eval::figures::loss_curve_refresh(options.progress.clone()),
            ranks: vlia_train::distributed::Ranks::single(),
        },
    )?;
    vlia_eval::figures::draw_run_loss_curve(&job.dir)?;
    Ok(Trained {
        model: pick(outcome.model, outcome.ema),
        stats: outcome.stats,
        checkpoint: outcome.checkpoint,
        timing: JobTiming {
            dir: job.dir.clone(),
            used_by: job.used_by.clone(),
            steps: total,
            seconds: Some(started.elapsed().as_secs_f64()),
        },
    })
}

fn evaluate_variant(
    variant: &VariantPlan,
    weights: &Trained,
    root: &std::path::Path,
    registry: &Registry,
    options: &AblationOptions,
) -> Result<VariantResult> {
    let setup = RunSetup::new(&variant.config, registry)?;
    let figure_dir = root.join("variants").join(slug(&variant.name));
    std::fs::create_dir_all(&figure_dir).map_err(|e| RunError::file(&figure_dir, e))?;
    let (report, rollouts) = evaluate_with_rollouts(
        &setup,
        &weights.model,
        &weights.stats,
        &EvalOptions {
            device: options.device.clone(),
            splits: TABLE_SPLITS.to_vec(),
            cot: variant.config.model.cot,
            figure_dir: Some(figure_dir.clone()),
            progress: options.progress.clone(),
        },
        variant.config.eval.videos,
    )?;
    let json = serde_json::to_vec_pretty(&report).map_err(|e| RunError::Invalid(e.to_string()))?;
    vlia_core::io::atomic_write(&figure_dir.join("eval.json"), &json)?;
    // The numbers are written; a video that cannot be is said in the table, not fatal.
    let videos = match variant.config.eval.videos {
        0 => VideoOutcome::default(),
        _ => video::write_or_report(
            &rollouts,
            &variant.config,
            &figure_dir.join("videos"),
            &options.progress,
        ),
    };
    Ok(VariantResult {
        name: variant.name.clone(),
        config: variant.config.clone(),
        pretrained: variant.pretrain.is_some(),
        checkpoint: weights.checkpoint.clone(),
        figure_dir,
        summary: VariantSummary::of(&variant.config, &report),
        report,
        videos,
    })
}

/// Runs the ablation of `options.config_path`.
pub fn run(options: &AblationOptions, registry: &Registry) -> Result<AblationOutcome> {
    let started = Instant::now();
    let config = AblationConfig::load(&options.config_path)?;
    let (preset_name, preset) = config.preset(options.preset.as_deref())?;
    let mut variants = Vec::new();
    for v in &config.variants {
        variants.push((
            v.name.clone(),
            config.variant_config(v, preset, registry)?,
            v.pretrain,
        ));
    }
    let output_dir = options
        .output_dir
        .clone()
        .unwrap_or_else(|| config.ablation.output_dir.clone());
    let root = output_dir.join(format!("{}-{preset_name}", slug(&config.ablation.name)));
    // Videos are a view of the table, not part of it: without ffmpeg the table runs
    // without them, and says so before the work.
    if variants.iter().any(|(_, c, _)| c.eval.videos > 0)
        && let Err(e) = video::encoder::check_ffmpeg()
    {
        options
            .progress
            .say(&format!("no rollout videos in this table: {e}"));
        for (_, c, _) in &mut variants {
            c.eval.videos = 0;
        }
    }
    let plan = plan(&root, &variants)?;
    options.progress.say(&format!(
        "ablation `{}` ({preset_name}): {} variants, {} pre-training(s), {} post-training(s), {} at a time -> {}",
        config.ablation.name,
        plan.variants.len(),
        plan.pretrains.len(),
        plan.posttrains.len(),
        options.jobs.max(1),
        root.display()
    ));
    for (stage, jobs) in [
        ("pre-training", &plan.pretrains),
        ("post-training", &plan.posttrains),
    ] {
        for (i, job) in jobs.iter().enumerate() {
            options.progress.say(&format!(
                "[{stage} {}/{}] {} for {}",
                i + 1,
                jobs.len(),
                job.dir.display(),
                job.used_by.join(", ")
            ));
        }
    }
    // One task list: pre-trainings, post-trainings, then evaluations, each started as
    // soon as what it needs is done.
    let (n_pre, n_post) = (plan.pretrains.len(), plan.posttrains.len());
    let mut after: Vec<Vec<usize>> = vec![Vec::new(); n_pre + n_post];
    for v in &plan.variants {
        if let Some(p) = v.pretrain {
            let deps = &mut after[n_pre + v.posttrain];
            if !deps.contains(&p) {
                deps.push(p);
            }
        }
    }
    after.extend(plan.variants.iter().map(|v| vec![n_pre + v.posttrain]));
    let outputs = run_tasks(&after, options.jobs, &|i, inputs: Vec<TaskOutput>| {
        if i < n_pre {
            return Ok(TaskOutput::Trained(Arc::new(run_job(
                &plan.pretrains[i],
                registry,
                options,
            )?)));
        }
        if i < n_pre + n_post {
            return Ok(TaskOutput::Trained(Arc::new(run_job(
                &plan.posttrains[i - n_pre],
                registry,
                options,
            )?)));
        }
        let variant = &plan.variants[i - n_pre - n_post];
        let [TaskOutput::Trained(weights)] = inputs.as_slice() else {
            unreachable!("an evaluation depends on exactly its post-training");
        };
        options
            .progress
            .say(&format!("[evaluation] {}", variant.name));
        Ok(TaskOutput::Evaluated(Arc::new(evaluate_variant(
            variant, weights, &root, registry, options,
        )?)))
    })?;
    let mut timing = Vec::new();
    let mut rows = Vec::new();
    for output in outputs {
        match output {
            TaskOutput::Trained(t) => timing.push(t.timing.clone()),
            TaskOutput::Evaluated(r) => rows.push(Arc::unwrap_or_clone(r)),
        }
    }
    let wall_seconds = started.elapsed().as_secs_f64();
    let (results_md, results_json) = results::write(
        &root,
        &config,
        preset_name,
        &rows,
        &timing,
        wall_seconds,
        options.jobs,
    )?;
    Ok(AblationOutcome {
        root,
        results_md,
        results_json,
        rows,
        wall_seconds,
    })
}
