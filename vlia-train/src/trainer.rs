//! The training loop of `vlia train`: phases with fresh AdamW each (grounding,
//! pre-training, post-training), the frozen-backbone warm-up, global-norm clipping,
//! warm-up + cosine learning rates, the optional EMA, periodic atomic checkpoints, exact
//! resume, a progress bar, JSONL metrics and a loss-curve PNG.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::config::{ExperimentConfig, LoraConfig};
use burn::module::Module;
use burn::optim::{AdamWConfig, ModuleOptimizer};
use burn::prelude::*;
use vlia_core::grad_clip::clip_global_norm;
use vlia_core::lr_schedule::warmup_cosine;
use vlia_core::normalization::DatasetStats;
use vlia_heads::vlia::Vlia;

use crate::batches::TrainingData;
use crate::checkpoint::{self, CheckpointMeta};
use crate::data_parallel::{Split, loss_and_gradients};
use crate::distributed::Ranks;
use crate::error::{Mismatch, Result, RunError};
use crate::metrics_log::{MetricsLog, StepRecord};
use crate::phase::{
    batch_size, first_action_step, min_learning_rate, phase_of, steps_before_posttraining,
    total_steps,
};
use crate::prefetch::{BatchPrefetcher, PreparedBatch};
use crate::run_lock::RunLock;
use crate::{ProgressOutput, RunSetup};
use crate::{ema, lora};

/// How to run a training.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// The run's folder: `checkpoints/`, `metrics.jsonl`, `loss_curve.png`.
    pub out_dir: PathBuf,
    /// Continue from the latest checkpoint in `out_dir/checkpoints`.
    pub resume: bool,
    /// Stop (with a checkpoint) once this many steps are done, as an interruption would.
    pub stop_after: Option<usize>,
    /// The compute device (training runs on its autodiff twin).
    pub device: Device,
    /// Where the progress bar goes.
    pub progress: ProgressOutput,
    /// Threads that compute each step (data-parallel shards of the batch, see
    /// `training::data_parallel`); 1 = the single-threaded path.
    pub threads: usize,
    /// Called after every checkpoint, once `metrics.jsonl` is synced (e.g. to redraw
    /// the loss curve of a long run before it ends).
    pub on_checkpoint: CheckpointHook,
    /// The processes of a data-parallel job (`distributed`): rank 0 writes the run
    /// folder, the others only compute. `Ranks::single()` for one process.
    pub ranks: Ranks,
}

/// Something to do after each checkpoint, given the run folder and the step. What it
/// does cannot stop the training: its failures are the caller's to report.
#[derive(Clone, Default)]
pub struct CheckpointHook(Option<std::sync::Arc<HookFn>>);

type HookFn = dyn Fn(&std::path::Path, usize) + Send + Sync;

impl CheckpointHook {
    pub fn new(hook: impl Fn(&std::path::Path, usize) + Send + Sync + 'static) -> Self {
        CheckpointHook(Some(std::sync::Arc::new(hook)))
    }

    fn call(&self, run_dir: &std::path::Path, step: usize) {
        if let Some(hook) = &self.0 {
            hook(run_dir, step);
        }
    }
}

impl std::fmt::Debug for CheckpointHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "CheckpointHook(set)"
        } else {
            "CheckpointHook(none)"
        })
    }
}

/// What a training produced.
#[derive(Debug)]
pub struct TrainOutcome {
    /// The trained weights (inference copy).
    pub model: Vlia,
    pub ema: Option<Vlia>,
    pub stats: DatasetStats,
    /// The last checkpoint written.
    pub checkpoint: PathBuf,
    /// Steps completed in total (including those before a resume).
    pub steps_done: usize,
    /// Wall time of this call's training steps, seconds.
    pub train_seconds: f64,
}

/// The config a checkpoint must match to be resumed or reused: everything except
/// `[eval]`, which changes nothing about training, `[train.distributed]`, which changes
/// how steps are computed but not what they compute, `train.keep_every`, which only
/// decides which checkpoints stay on disk, and where the run is kept
/// (`run.name`, `run.output_dir`), so that a run folder moved or renamed as a whole
/// still resumes.
pub fn training_part(config: &ExperimentConfig) -> ExperimentConfig {
    let mut c = config.clone();
    c.eval = Default::default();
    c.train.distributed = Default::default();
    // Which checkpoints stay on disk changes no weight.
    c.train.keep_every = None;
    c.run.name.clear();
    c.run.output_dir = Default::default();
    c
}

/// How the training part of `config` differs from that of a checkpoint's `trained`
/// config, one `key: checkpoint vs config` line per difference (empty: it may resume).
pub fn training_differences(trained: &ExperimentConfig, config: &ExperimentConfig) -> Vec<String> {
    vlia_core::config_diff::differences(&training_part(trained), &training_part(config))
        .iter()
        .map(ToString::to_string)
        .collect()
}

/// Freezes or unfreezes the vision tower, the language model and the intention head.
/// With LoRA, thawing gives back exactly what LoRA trains (adapters and the parts
/// trained in full), never the adapted weights themselves.
fn set_backbone_frozen(mut model: Vlia, frozen: bool, adapters: Option<&LoraConfig>) -> Vlia {
    if let (false, Some(config)) = (frozen, adapters) {
        return model.unfreeze_group(lora::trainable(config));
    }
    if frozen {
        model.vlm = model.vlm.freeze();
        model.intention_start = model.intention_start.freeze();
        model.intention_embed = model.intention_embed.freeze();
        model.intention_classifier = model.intention_classifier.freeze();
    } else {
        model.vlm = model.vlm.unfreeze();
        model.intention_start = model.intention_start.unfreeze();
        model.intention_embed = model.intention_embed.unfreeze();
        model.intention_classifier = model.intention_classifier.unfreeze();
    }
    model
}

fn new_optimizer(config: &ExperimentConfig) -> ModuleOptimizer {
    // openpi's and the authors' AdamW: b2 = 0.95, eps = 1e-8.
    AdamWConfig::new()
        .with_beta_1(0.9)
        .with_beta_2(0.95)
        .with_epsilon(1e-8)
        .with_weight_decay(config.train.weight_decay as f32)
        .init()
}

/// Where a run starts: its model, EMA, optimiser state, statistics and step.
struct Start {
    model: Vlia,
    ema: Option<Vlia>,
    optimizer: Option<burn::optim::OptimizerRecord>,
    stats: Option<DatasetStats>,
    step: usize,
}

fn starting_point(setup: &RunSetup, options: &TrainOptions, dir: &Path) -> Result<Start> {
    let config = &setup.config;
    let device = options.device.clone().autodiff();
    let fresh = setup.init_model(&device)?;
    let latest = checkpoint::latest(dir)?;
    match (latest, options.resume) {
        (Some(latest), false) => Err(RunError::AlreadyStarted { latest }),
        (None, true) => Err(RunError::NothingToResume {
            run_dir: dir.to_path_buf(),
        }),
        (Some(path), true) => {
            let meta = checkpoint::read_meta(&path)?;
            let changed = training_differences(&meta.config, config);
            if !changed.is_empty() {
                return Err(RunError::ConfigMismatch {
                    checkpoint: path,
                    purpose: Mismatch::Resume,
                    differences: changed,
                });
            }
            let loaded = checkpoint::load(&path, lora::attach(fresh, config.train.lora.as_ref()))?;
            Ok(Start {
                model: loaded.model,
                ema: loaded.ema.map(|e| e.valid()),
                optimizer: loaded.optimizer,
                stats: Some(loaded.meta.stats),
                step: loaded.meta.step,
            })
        }
        (None, false) => {
            let train = &config.train;
            let model = if let Some(init) = &train.init_from {
                checkpoint::load(init, fresh)?.model
            } else if let Some(dir) = &train.init_vlm_from {
                setup.load_vlm(fresh, dir, &device)?
            } else if let Some(path) = &train.init_pi0_from {
                setup.load_pi0(fresh, path, &device, &options.progress)?
            } else {
                fresh
            };
            // Adapters go on after the starting weights are in: loading replaces parameters.
            let model = lora::attach(model, train.lora.as_ref());
            Ok(Start {
                ema: config.train.ema_decay.map(|_| model.valid()),
                model,
                optimizer: None,
                stats: None,
                step: 0,
            })
        }
    }
}

/// Trains `setup`'s config; see [`TrainOptions`].
pub fn train(setup: &RunSetup, options: &TrainOptions) -> Result<TrainOutcome> {
    let config = &setup.config;
    let train = &config.train;
    let total = total_steps(train);
    let dir = options.out_dir.join("checkpoints");
    let ranks = &options.ranks;
    let root = ranks.is_root();
    let config_text =
        toml::to_string_pretty(config).map_err(|e| RunError::Invalid(e.to_string()))?;
    check_same_job(ranks, &config_text, options.threads, train)?;
    let shard_devices = crate::device_allreduce::shard_devices(train, &options.device, ranks)?;
    // Held until the training returns: a second training of this folder is refused.
    let _lock = root
        .then(|| RunLock::acquire(&options.out_dir))
        .transpose()?;
    if root {
        for folder in [&options.out_dir, &dir] {
            vlia_core::io::remove_stale_temporaries(folder)?;
        }
    }
    let checked = crate::preflight::preflight(setup, options.resume, &options.progress)?;
    let start = starting_point(setup, options, &dir)?;
    let mut sources = setup.training_sources_with(checked.datasets, &options.progress)?;
    let stats = match start.stats {
        Some(s) => s,
        None => setup.stats_from(checked.given_stats, &mut sources)?,
    };
    if root {
        std::fs::create_dir_all(&options.out_dir)
            .map_err(|e| RunError::file(&options.out_dir, e))?;
        vlia_core::io::atomic_write(&options.out_dir.join("config.toml"), config_text.as_bytes())?;
        stats.save(&options.out_dir.join("norm_stats.json"))?;
    }
    let data = TrainingData::new(setup, sources, stats.clone())?;
    options
        .progress
        .say(&data.intention_share_summary(config.data.intention_share));
    if train.lora.is_some() {
        let (trained, total) = lora::trained_parameters(&start.model);
        options.progress.say(&format!(
            "LoRA: {trained} of the model's {total} parameter values train ({:.1}%)",
            100.0 * trained as f64 / total.max(1) as f64
        ));
    }
    if train.grounding_steps > 0 {
        options
            .progress
            .say(&data.grounding_summary(train.grounding_steps));
    }
    let metrics_path = options.out_dir.join("metrics.jsonl");
    let mut log = root
        .then(|| MetricsLog::open(&metrics_path, start.step))
        .transpose()?;

    let mut model = start.model;
    let mut ema = start.ema;
    let mut optimizer = new_optimizer(config);
    if let Some(record) = start.optimizer {
        optimizer = optimizer.load_record(record);
    }
    let mut frozen = false;
    let mut step = start.step;
    let end = options.stop_after.map_or(total, |s| s.min(total));
    let mut batches = BatchPrefetcher::spawn(data, train.clone(), config.run.seed, step..end)?;
    let bar = options
        .progress
        .bar(total as u64, &format!("training {}", config.run.name))?;
    bar.set_position(step as u64);
    let mut last_checkpoint = checkpoint::latest(&dir)?;
    let started = Instant::now();
    let device = options.device.clone().autodiff();
    while step < end {
        let at = phase_of(train, step).expect("step < total");
        if at.local == 0 {
            // Each phase starts with a fresh optimiser, as separate trainings would.
            optimizer = new_optimizer(config);
        }
        let want_frozen = (first_action_step(train)
            ..first_action_step(train) + train.frozen_backbone_steps)
            .contains(&step);
        if want_frozen != frozen {
            model = set_backbone_frozen(model, want_frozen, train.lora.as_ref());
            frozen = want_frozen;
        }
        let step_started = Instant::now();
        // The batch and the generator of this step, which goes on into the loss.
        let PreparedBatch { batch, mut rng, .. } = batches.next(step)?;
        let settings = at.phase.settings(setup.settings, &setup.config.train);
        let split = Split {
            threads: options.threads,
            ranks,
            bucket_len: train.distributed.bucket_len(),
            devices: &shard_devices,
        };
        let (values, mut grads) =
            loss_and_gradients(setup, &model, &batch, &settings, &mut rng, split, &device)?;
        if !values.is_finite() {
            return Err(RunError::Invalid(format!(
                "step {step}: the loss is not finite ({values:?}); lower train.learning_rate or train.grad_clip_norm (the last checkpoint is kept)"
            )));
        }
        let grad_norm = clip_global_norm(&model, &mut grads, train.grad_clip_norm);
        let lr = warmup_cosine(
            at.local,
            train.warmup_steps,
            at.length,
            train.learning_rate,
            min_learning_rate(train, at.phase),
        );
        model = optimizer.step(lr, model, grads);
        if let (Some(decay), Some(e)) = (train.ema_decay, ema.take()) {
            ema = Some(ema::update(e, &model, decay));
        }
        let seconds = step_started.elapsed().as_secs_f64();
        let record = StepRecord {
            step,
            phase: at.phase,
            loss: values.total,
            action_loss: values.action,
            intent_loss: values.intent,
            learning_rate: lr,
            grad_norm,
            frozen_backbone: frozen,
            samples_per_s: batch_size(train, at.phase) as f64 / seconds.max(1e-9),
        };
        if let Some(log) = log.as_mut() {
            log.append(&record)?;
        }
        bar.set_message(format!(
            "{} loss {:.3} (action {:.3}, intent {:.3}) lr {lr:.1e} {:.0} samples/s",
            at.phase.name(),
            values.total,
            values.action,
            values.intent,
            record.samples_per_s
        ));
        bar.inc(1);
        step += 1;
        let phase_end = at.local + 1 == at.length;
        let checkpoint_due = phase_end || step % train.checkpoint_every == 0 || step == end;
        if let (true, Some(log)) = (checkpoint_due, log.as_mut()) {
            log.sync()?;
            let path = checkpoint::path_for(&dir, step);
            let meta = CheckpointMeta {
                step,
                phase: phase_of(train, step).map(|p| p.phase),
                seed: config.run.seed,
                config: config.clone(),
                stats: stats.clone(),
            };
            // At a phase end the next step starts a fresh optimiser: no state to keep.
            let optim = (!phase_end).then_some(&optimizer);
            checkpoint::save(&path, &meta, &model, ema.as_ref(), optim)?;
            prune(&dir, last_checkpoint.as_deref(), train)?;
            last_checkpoint = Some(path);
            options.on_checkpoint.call(&options.out_dir, step);
        }
    }
    bar.finish_and_clear();
    let train_seconds = started.elapsed().as_secs_f64();
    // Other ranks write nothing: they report where rank 0 wrote the last checkpoint.
    let checkpoint = last_checkpoint
        .or_else(|| (!root && step > 0).then(|| checkpoint::path_for(&dir, step)))
        .ok_or_else(|| RunError::Invalid("training ran no step and found no checkpoint".into()))?;
    Ok(TrainOutcome {
        model: model.valid(),
        ema,
        stats,
        checkpoint,
        steps_done: step,
        train_seconds,
    })
}

/// Refuses a job whose ranks were started with different configs or thread counts (each
/// would compute a different share of a different batch), or whose batches leave a rank
/// without samples. Every rank calls it before step 0.
fn check_same_job(
    ranks: &Ranks,
    config_text: &str,
    threads: usize,
    train: &crate::config::TrainConfig,
) -> Result<()> {
    let Some(collective) = ranks.collective() else {
        return Ok(());
    };
    let shares = collective.size() * threads.max(1);
    let smallest = smallest_batch(train);
    if smallest < shares {
        return Err(RunError::Invalid(format!(
            "a batch of {smallest} cannot be shared by {} ranks x {} threads: raise train.batch_size (and train.grounding_batch_size) to at least {shares}, or start fewer ranks or threads",
            collective.size(),
            threads.max(1)
        )));
    }
    // FNV-1a of the config and the thread count: stable across builds and machines.
    let mut hash = 0xcbf2_9ce4_8422_2325_u64;
    for byte in config_text.bytes().chain(threads.to_le_bytes()) {
        hash = (hash ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
    }
    let hashes = collective.gather_u64(hash);
    let differing: Vec<String> = hashes
        .iter()
        .enumerate()
        .filter(|(_, h)| **h != hashes[0])
        .map(|(rank, _)| rank.to_string())
        .collect();
    if differing.is_empty() {
        Ok(())
    } else {
        Err(RunError::Invalid(format!(
            "rank(s) {} were started with another config or --threads than rank 0: every rank of a job must train the same config file with the same --threads",
            differing.join(", ")
        )))
    }
}

/// The smallest batch the training's phases draw (grounding may draw its own size).
pub(crate) fn smallest_batch(train: &crate::config::TrainConfig) -> usize {
    [
        Some(train.batch_size),
        (train.grounding_steps > 0).then(|| train.grounding_batch_size.unwrap_or(train.batch_size)),
    ]
    .into_iter()
    .flatten()
    .min()
    .unwrap_or(train.batch_size)
}

/// Removes the previous periodic checkpoint once a newer one is safely written; the
/// checkpoint at the end of pre-training is kept (post-training variants start from it),
/// and so are multiples of `train.keep_every`.
fn prune(dir: &Path, previous: Option<&Path>, train: &crate::config::TrainConfig) -> Result<()> {
    let Some(previous) = previous else {
        return Ok(());
    };
    let step_of = |step: usize| previous == checkpoint::path_for(dir, step);
    let end_of_pretraining = train.pretrain_steps > 0 && step_of(steps_before_posttraining(train));
    let kept_for_curves = checkpoint::step_of_path(previous)
        .zip(train.keep_every)
        .is_some_and(|(step, every)| step % every == 0);
    let keep = end_of_pretraining || kept_for_curves;
    if !keep {
        std::fs::remove_file(previous).map_err(|e| RunError::file(previous, e))?;
    }
    Ok(())
}
