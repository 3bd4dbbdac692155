//! Executes an ablation plan: pre-trainings, post-trainings (reused when their folder
//! already holds the finished run of the same config, resumed when it holds part of it),
//! then every variant's evaluation on the same seeded trials, then the results page.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use vlia_core::Registry;
use vlia_core::normalization::DatasetStats;
use vlia_heads::vlia::Vlia;

use crate::ablation::config::{AblationConfig, slug};
use crate::ablation::plan::{TrainJob, plan};
use crate::ablation::results::{self, JobTiming, VariantResult};
use crate::error::{ExperimentError, Result};
use crate::evaluation::closed_loop::TABLE_SPLITS;
use crate::evaluation::{EvalOptions, evaluate};
use crate::run_setup::RunSetup;
use crate::training::checkpoint;
use crate::training::phase::total_steps;
use crate::training::trainer::training_part;
use crate::training::{TrainOptions, train};

/// How to run an ablation.
#[derive(Clone, Debug)]
pub struct AblationOptions {
    pub config_path: PathBuf,
    /// Preset name (`None` = the file's default).
    pub preset: Option<String>,
    /// Replaces `[ablation] output_dir`.
    pub output_dir: Option<PathBuf>,
    pub device: Device,
    pub progress: bool,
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

/// A finished training's weights for evaluation (EMA when kept and asked for).
struct Trained {
    model: Vlia,
    stats: DatasetStats,
    checkpoint: PathBuf,
}

fn say(progress: bool, message: &str) {
    if progress {
        eprintln!("{message}");
    }
}

fn run_job(
    job: &TrainJob,
    registry: &Registry,
    options: &AblationOptions,
    timing: &mut Vec<JobTiming>,
) -> Result<Trained> {
    let setup = RunSetup::new(&job.config, registry)?;
    let total = total_steps(&job.config.train);
    let started = Instant::now();
    let latest = checkpoint::latest(&job.dir.join("checkpoints"))?;
    let mut resume = false;
    if let Some(path) = &latest {
        let meta = checkpoint::read_meta(path)?;
        if training_part(&meta.config) != training_part(&job.config) {
            return Err(ExperimentError::file(
                &job.dir,
                "holds a training of another config: delete the folder (or choose another [ablation] name) to retrain",
            ));
        }
        if meta.step == total {
            say(
                options.progress,
                &format!("  reusing the finished run in {}", job.dir.display()),
            );
            let loaded = checkpoint::load(path, setup.init_model(&options.device)?)?;
            let model = match (job.config.eval.use_ema, loaded.ema) {
                (true, Some(ema)) => ema,
                _ => loaded.model,
            };
            timing.push(JobTiming {
                dir: job.dir.clone(),
                used_by: job.used_by.clone(),
                steps: total,
                seconds: None,
            });
            return Ok(Trained {
                model,
                stats: loaded.meta.stats,
                checkpoint: path.clone(),
            });
        }
        resume = true;
        say(
            options.progress,
            &format!("  resuming {} from step {}", job.dir.display(), meta.step),
        );
    }
    let outcome = train(
        &setup,
        &TrainOptions {
            out_dir: job.dir.clone(),
            resume,
            stop_after: None,
            device: options.device.clone(),
            progress: options.progress,
        },
    )?;
    let seconds = started.elapsed().as_secs_f64();
    timing.push(JobTiming {
        dir: job.dir.clone(),
        used_by: job.used_by.clone(),
        steps: total,
        seconds: Some(seconds),
    });
    let model = match (job.config.eval.use_ema, outcome.ema) {
        (true, Some(ema)) => ema,
        _ => outcome.model,
    };
    Ok(Trained {
        model,
        stats: outcome.stats,
        checkpoint: outcome.checkpoint,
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
    let plan = plan(&root, &variants)?;
    say(
        options.progress,
        &format!(
            "ablation `{}` ({preset_name}): {} variants, {} pre-training(s), {} post-training(s) -> {}",
            config.ablation.name,
            plan.variants.len(),
            plan.pretrains.len(),
            plan.posttrains.len(),
            root.display()
        ),
    );
    let mut timing = Vec::new();
    for (i, job) in plan.pretrains.iter().enumerate() {
        say(
            options.progress,
            &format!(
                "[pre-training {}/{}] for {}",
                i + 1,
                plan.pretrains.len(),
                job.used_by.join(", ")
            ),
        );
        run_job(job, registry, options, &mut timing)?;
    }
    let mut trained = Vec::new();
    for (i, job) in plan.posttrains.iter().enumerate() {
        say(
            options.progress,
            &format!(
                "[post-training {}/{}] for {}",
                i + 1,
                plan.posttrains.len(),
                job.used_by.join(", ")
            ),
        );
        trained.push(run_job(job, registry, options, &mut timing)?);
    }
    let mut rows = Vec::new();
    for (i, variant) in plan.variants.iter().enumerate() {
        say(
            options.progress,
            &format!(
                "[evaluation {}/{}] {}",
                i + 1,
                plan.variants.len(),
                variant.name
            ),
        );
        let setup = RunSetup::new(&variant.config, registry)?;
        let weights = &trained[variant.posttrain];
        let figure_dir = root.join("variants").join(slug(&variant.name));
        std::fs::create_dir_all(&figure_dir).map_err(|e| ExperimentError::file(&figure_dir, e))?;
        let report = evaluate(
            &setup,
            &weights.model,
            &weights.stats,
            &EvalOptions {
                device: options.device.clone(),
                splits: TABLE_SPLITS.to_vec(),
                cot: variant.config.model.cot,
                figure_dir: Some(figure_dir.clone()),
                progress: options.progress,
            },
        )?;
        let json = serde_json::to_vec_pretty(&report)
            .map_err(|e| ExperimentError::Invalid(e.to_string()))?;
        vlia_core::io::atomic_write(&figure_dir.join("eval.json"), &json)?;
        rows.push(VariantResult {
            name: variant.name.clone(),
            config: variant.config.clone(),
            pretrained: variant.pretrain.is_some(),
            checkpoint: weights.checkpoint.clone(),
            figure_dir,
            report,
        });
    }
    let wall_seconds = started.elapsed().as_secs_f64();
    let (results_md, results_json) =
        results::write(&root, &config, preset_name, &rows, &timing, wall_seconds)?;
    Ok(AblationOutcome {
        root,
        results_md,
        results_json,
        rows,
        wall_seconds,
    })
}
