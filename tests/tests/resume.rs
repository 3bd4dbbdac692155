//! Resuming a training continues it exactly: a run of all three phases (grounding,
//! pre-training, post-training) interrupted twice (once inside pre-training, with
//! optimiser state in the checkpoint, once inside post-training) and
//! resumed ends with the same metrics and bit-identical weights, EMA included, as an
//! uninterrupted run of the same config on the same device and thread count. Two
//! data-parallel threads train the same model as one, up to floating-point rounding,
//! with either way of averaging the action loss. A run folder moved and renamed as a
//! whole still resumes.

use std::path::Path;

use burn::prelude::Device;
use vlia_core::config_load::parse_config;
use vlia_train::config::ExperimentConfig;
use vlia_train::error::Mismatch;
use vlia_train::metrics_log::{self, StepRecord};
use vlia_train::{Phase, RunError, TrainOptions, train};
use vlia_train::{ProgressOutput, RunSetup};

const CONFIG: &str = r#"
[run]
name = "resume"
seed = 3

[model]
preset = "tiny"
horizon = 8
intention_dropout = 0.2

[data.augment]
crop_scale = [0.9, 1.0]
max_rotation_deg = 5.0
brightness = [0.8, 1.2]
contrast = [0.8, 1.2]
saturation = [0.8, 1.2]

[train]
grounding_steps = 3
pretrain_steps = 6
steps = 6
batch_size = 4
learning_rate = 1e-3
min_learning_rate = 1e-4
warmup_steps = 2
frozen_backbone_steps = 2
ema_decay = 0.9
checkpoint_every = 4

[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 3
robot_demos = 2
execute_steps = 8
"#;

fn options(dir: &Path, resume: bool, stop_after: Option<usize>, threads: usize) -> TrainOptions {
    TrainOptions {
        out_dir: dir.to_path_buf(),
        resume,
        stop_after,
        device: Device::flex(),
        progress: ProgressOutput::Hidden,
        threads,
        on_checkpoint: Default::default(),
        ranks: vlia_train::distributed::Ranks::single(),
    }
}

/// The reproducible part of every metrics line of a run folder.
fn metrics(dir: &Path) -> Vec<StepRecord> {
    metrics_log::read(&dir.join("metrics.jsonl"))
        .unwrap()
        .into_iter()
        .map(StepRecord::reproducible)
        .collect()
}

/// Every model and EMA tensor of a checkpoint, by name.
fn weights(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut out: Vec<(String, Vec<u8>)> = file
        .tensors()
        .into_iter()
        .filter(|(name, _)| name.starts_with("model.") || name.starts_with("ema."))
        .map(|(name, view)| (name, view.data().to_vec()))
        .collect();
    out.sort();
    out
}

#[test]
fn an_interrupted_and_resumed_run_equals_an_uninterrupted_one() {
    interrupted_and_resumed(1);
}

#[test]
fn an_interrupted_and_resumed_run_on_two_threads_equals_an_uninterrupted_one() {
    interrupted_and_resumed(2);
}

fn interrupted_and_resumed(threads: usize) {
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(CONFIG, "resume test", &registry).unwrap();
    let setup = RunSetup::new(&config, &registry).unwrap();
    let root = tempfile::tempdir().unwrap();
    let (whole, pieces) = (root.path().join("whole"), root.path().join("pieces"));

    let uninterrupted = train(&setup, &options(&whole, false, None, threads)).unwrap();
    assert_eq!(uninterrupted.steps_done, 15);

    let first = train(&setup, &options(&pieces, false, Some(5), threads)).unwrap();
    assert_eq!(first.steps_done, 5);
    // Starting again without --resume must refuse rather than overwrite the run.
    assert!(train(&setup, &options(&pieces, false, None, threads)).is_err());
    let second = train(&setup, &options(&pieces, true, Some(11), threads)).unwrap();
    assert_eq!(second.steps_done, 11);
    let resumed = train(&setup, &options(&pieces, true, None, threads)).unwrap();
    assert_eq!(resumed.steps_done, 15);

    let (a, b) = (metrics(&whole), metrics(&pieces));
    assert_eq!(a.len(), 15);
    // Grounding trains the intention alone; the frozen-backbone warm-up starts with the
    // first phase that trains actions.
    let phases: Vec<(&str, bool, bool)> = a
        .iter()
        .map(|r| (r.phase.name(), r.action_loss == 0.0, r.frozen_backbone))
        .collect();
    let expected: Vec<(&str, bool, bool)> = (0..15)
        .map(|s| match s {
            0..3 => ("grounding", true, false),
            3..5 => ("pretrain", false, true),
            5..9 => ("pretrain", false, false),
            _ => ("posttrain", false, false),
        })
        .collect();
    assert_eq!(phases, expected);
    assert_eq!(a, b, "metrics of the resumed run differ");
    let (wa, wb) = (
        weights(&uninterrupted.checkpoint),
        weights(&resumed.checkpoint),
    );
    assert!(
        wa.iter().any(|(n, _)| n.starts_with("ema.")),
        "the EMA is checkpointed"
    );
    assert_eq!(wa.len(), wb.len());
    for ((na, da), (nb, db)) in wa.iter().zip(&wb) {
        assert_eq!(na, nb);
        assert!(da == db, "tensor {na} differs after resuming");
    }
    // The weights moved at all (the comparison above is not between two initialisations).
    let fresh = tempfile::tempdir().unwrap();
    let one_step = train(&setup, &options(fresh.path(), false, Some(1), threads)).unwrap();
    assert_ne!(weights(&one_step.checkpoint), wa);
    // Only the latest checkpoint and the end of pre-training are kept.
    let mut kept: Vec<String> = std::fs::read_dir(pieces.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    kept.sort();
    assert_eq!(
        kept,
        ["step_0000009.safetensors", "step_0000015.safetensors"]
    );
    // The resumed run's metrics log (both pieces) draws as one loss curve.
    let curve = vlia_eval::figures::draw_run_loss_curve(&pieces)
        .unwrap()
        .unwrap();
    assert!(curve.exists());
}

/// The checkpoint hook runs after every checkpoint, metrics synced: the loss curve a
/// long run redraws there exists before the run ends.
#[test]
fn the_checkpoint_hook_follows_every_checkpoint() {
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(CONFIG, "hook test", &registry).unwrap();
    let setup = RunSetup::new(&config, &registry).unwrap();
    let root = tempfile::tempdir().unwrap();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let record = seen.clone();
    let mut opts = options(root.path(), false, None, 1);
    opts.on_checkpoint = vlia_train::CheckpointHook::new(move |dir, step| {
        let lines = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        record.lock().unwrap().push((step, lines.lines().count()));
    });
    train(&setup, &opts).unwrap();
    // Every 4 steps, at the end of grounding (3) and pre-training (9), and at the end;
    // each time with the metrics of every step so far on disk.
    let expected: Vec<(usize, usize)> = [3, 4, 8, 9, 12, 15].iter().map(|&s| (s, s)).collect();
    assert_eq!(*seen.lock().unwrap(), expected);

    let refreshed = tempfile::tempdir().unwrap();
    let mut opts = options(refreshed.path(), false, Some(5), 1);
    opts.on_checkpoint = vlia_eval::figures::loss_curve_refresh(ProgressOutput::Hidden);
    train(&setup, &opts).unwrap();
    assert!(refreshed.path().join("loss_curve.png").is_file());
}

#[test]
fn resuming_with_another_config_is_refused() {
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(CONFIG, "resume test", &registry).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let setup = RunSetup::new(&config, &registry).unwrap();
    train(&setup, &options(dir.path(), false, Some(2), 1)).unwrap();
    // Neither a fresh start over the checkpoints nor a resume of an empty folder.
    assert!(matches!(
        train(&setup, &options(dir.path(), false, None, 1)),
        Err(RunError::AlreadyStarted { .. })
    ));
    let empty = tempfile::tempdir().unwrap();
    assert!(matches!(
        train(&setup, &options(empty.path(), true, None, 1)),
        Err(RunError::NothingToResume { .. })
    ));
    let mut changed = config.clone();
    changed.train.learning_rate = 5e-4;
    let other = RunSetup::new(&changed, &registry).unwrap();
    let refused = train(&other, &options(dir.path(), true, None, 1)).unwrap_err();
    // Typed, so a caller can act on it (the differing keys are in it).
    match &refused {
        RunError::ConfigMismatch {
            purpose: Mismatch::Resume,
            differences,
            ..
        } => assert_eq!(differences, &["train.learning_rate: 0.001 vs 0.0005"]),
        other => panic!("expected a resume mismatch, got {other:?}"),
    }
    let error = refused.to_string();
    assert!(error.contains("different config"), "{error}");
    assert!(
        error.contains("train.learning_rate: 0.001 vs 0.0005"),
        "the key and both values are named: {error}"
    );
}

#[test]
fn a_run_folder_moved_and_renamed_still_resumes() {
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(CONFIG, "resume test", &registry).unwrap();
    let root = tempfile::tempdir().unwrap();
    let (before, after) = (root.path().join("before"), root.path().join("elsewhere"));
    let setup = RunSetup::new(&config, &registry).unwrap();
    train(&setup, &options(&before, false, Some(2), 1)).unwrap();
    std::fs::rename(&before, &after).unwrap();
    let mut moved = config.clone();
    moved.run.name = "renamed".into();
    moved.run.output_dir = root.path().to_path_buf();
    let setup = RunSetup::new(&moved, &registry).unwrap();
    let resumed = train(&setup, &options(&after, true, None, 1)).unwrap();
    assert_eq!(resumed.steps_done, 15);
    assert_eq!(metrics(&after).len(), 15);
}

/// The tensors of a checkpoint as f32 values (the model's and EMA's are stored in f32).
fn values(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

#[test]
fn two_threads_train_the_same_model_as_one() {
    let per_value = one_and_two_threads_agree(CONFIG);
    // With per-sample weights a shard's share of the action loss is its share of the
    // samples, not of the counted values: the shards must still add up to the batch.
    let config = CONFIG.replace(
        "[train]\n",
        "[train]\naction_loss_average = \"per_sample\"\n",
    );
    assert_ne!(config, CONFIG);
    let per_sample = one_and_two_threads_agree(&config);
    // And the setting reaches the loss: post-training mixes 48-D human and 14-D robot
    // samples, whose weights it changes.
    let post = |m: &[StepRecord]| -> Vec<f32> {
        m.iter()
            .filter(|r| r.phase == Phase::Posttrain)
            .map(|r| r.loss)
            .collect()
    };
    assert_eq!(post(&per_sample).len(), 6);
    assert_ne!(post(&per_sample), post(&per_value));
}

/// Trains `config_text` on one thread and on two, checks that they agree, and returns
/// the one-thread run's metrics.
fn one_and_two_threads_agree(config_text: &str) -> Vec<StepRecord> {
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(config_text, "resume test", &registry).unwrap();
    let setup = RunSetup::new(&config, &registry).unwrap();
    let root = tempfile::tempdir().unwrap();
    let (one, two) = (root.path().join("one"), root.path().join("two"));
    let a = train(&setup, &options(&one, false, None, 1)).unwrap();
    let b = train(&setup, &options(&two, false, None, 2)).unwrap();
    // Losses: each step's batch, draws and weights are the same; only the order of
    // floating-point sums differs (two shards' partial sums, then their sum).
    let (ma, mb) = (metrics(&one), metrics(&two));
    assert_eq!(ma.len(), 15);
    let mut worst_loss = 0.0f32;
    for (x, y) in ma.iter().zip(&mb) {
        let relative = (x.loss - y.loss).abs() / x.loss.abs().max(1e-6);
        worst_loss = worst_loss.max(relative);
    }
    // Weights after 15 AdamW steps with clipping and the EMA.
    let (wa, wb) = (weights(&a.checkpoint), weights(&b.checkpoint));
    assert_eq!(wa.len(), wb.len());
    let mut worst_weight = 0.0f32;
    for ((na, da), (nb, db)) in wa.iter().zip(&wb) {
        assert_eq!(na, nb);
        for (x, y) in values(da).iter().zip(values(db)) {
            worst_weight = worst_weight.max((x - y).abs());
        }
    }
    eprintln!(
        "1 vs 2 threads: worst relative loss difference {worst_loss:e}, worst weight difference {worst_weight:e}"
    );
    assert!(
        worst_loss < 1e-4,
        "losses differ by {worst_loss:e} (relative)"
    );
    assert!(
        worst_weight < 1e-4,
        "weights differ by up to {worst_weight:e}"
    );
    ma
}
