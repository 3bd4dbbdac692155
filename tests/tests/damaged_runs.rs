//! A run folder survives what users and machines do to it: a second training of the same
//! folder is refused while the first holds it; a damaged checkpoint (a mis-shaped
//! optimiser moment, a NaN weight) is refused with the tensor named instead of a panic;
//! a metrics line torn by a full disk and a temporary left by a killed checkpoint write do
//! not stop `--resume`; evaluating with a config that changes what the weights mean is
//! refused with the keys and both values named; a batch that cannot fit in memory is
//! refused before any work.

use std::collections::HashMap;
use std::path::Path;
use vlia_train::TrainedPolicy;

use burn::prelude::Device;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use vlia_core::config_load::parse_config;
use vlia_train::config::ExperimentConfig;
use vlia_train::run_lock::RunLock;
use vlia_train::{ProgressOutput, RunSetup};
use vlia_train::{TrainOptions, train};

const CONFIG: &str = r#"
[run]
name = "damaged"
seed = 5

[model]
preset = "tiny"
horizon = 8

[train]
steps = 6
batch_size = 4
warmup_steps = 2
checkpoint_every = 3

[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 2
robot_demos = 2
"#;

fn setup() -> RunSetup {
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(CONFIG, "damaged-run test", &registry).unwrap();
    RunSetup::new(&config, &registry).unwrap()
}

fn options(dir: &Path, resume: bool, stop_after: Option<usize>) -> TrainOptions {
    TrainOptions {
        out_dir: dir.to_path_buf(),
        resume,
        stop_after,
        device: Device::flex(),
        progress: ProgressOutput::Hidden,
        threads: 1,
        on_checkpoint: Default::default(),
        ranks: vlia_train::distributed::Ranks::single(),
    }
}

/// Rewrites a safetensors file with `edit` applied to each (name, dtype, shape, bytes);
/// the metadata is kept.
fn rewrite(path: &Path, mut edit: impl FnMut(&str, &mut Vec<usize>, &mut Vec<u8>)) {
    let bytes = std::fs::read(path).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let metadata: Option<HashMap<String, String>> = header.metadata().clone();
    let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = file
        .tensors()
        .into_iter()
        .map(|(name, view)| {
            let mut shape = view.shape().to_vec();
            let mut data = view.data().to_vec();
            edit(&name, &mut shape, &mut data);
            (name, view.dtype(), shape, data)
        })
        .collect();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    std::fs::write(path, safetensors::serialize(views, metadata).unwrap()).unwrap();
}

#[test]
fn a_second_training_of_a_locked_run_folder_is_refused() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    let held = RunLock::acquire(dir.path()).unwrap();
    let error = train(&setup, &options(dir.path(), false, None))
        .unwrap_err()
        .to_string();
    assert!(error.contains("in use"), "{error}");
    assert!(
        error.contains(&std::process::id().to_string()),
        "the holder's pid is named: {error}"
    );
    assert!(
        !dir.path().join("checkpoints").exists(),
        "nothing was written"
    );
    drop(held);
    train(&setup, &options(dir.path(), false, Some(3))).unwrap();
}

#[test]
fn a_mis_shaped_optimiser_moment_is_refused_naming_the_parameter() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    let first = train(&setup, &options(dir.path(), false, Some(3))).unwrap();
    let mut damaged = None;
    rewrite(&first.checkpoint, |name, shape, bytes| {
        if damaged.is_none() && name.starts_with("optim.") && name.ends_with("moment_1") {
            // One value fewer: a shape the parameter does not have.
            let n = shape.iter().product::<usize>();
            *shape = vec![n - 1];
            bytes.truncate(4 * (n - 1));
            damaged = Some(name.to_string());
        }
    });
    assert!(damaged.is_some(), "the checkpoint holds optimiser moments");
    let error = train(&setup, &options(dir.path(), true, None))
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("optimiser state cannot be restored"),
        "{error}"
    );
    assert!(error.contains("of parameter `"), "{error}");
    assert!(error.contains("step_0000003"), "the file is named: {error}");
}

#[test]
fn a_nan_weight_is_refused_naming_the_tensor() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    let first = train(&setup, &options(dir.path(), false, Some(3))).unwrap();
    let target = "model.expert.action_out.weight";
    rewrite(&first.checkpoint, |name, _, bytes| {
        if name == target {
            bytes[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
        }
    });
    let error = train(&setup, &options(dir.path(), true, None))
        .unwrap_err()
        .to_string();
    assert!(error.contains("not finite"), "{error}");
    assert!(error.contains(target), "{error}");
    assert!(error.contains("flat index 1"), "{error}");
}

#[test]
fn a_torn_metrics_line_and_a_stale_temporary_do_not_stop_resume() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    train(&setup, &options(dir.path(), false, Some(3))).unwrap();
    // Steps after the checkpoint were logged, the last one torn by a full disk...
    let metrics = dir.path().join("metrics.jsonl");
    let mut text = std::fs::read_to_string(&metrics).unwrap();
    let last = text.lines().last().unwrap().to_string();
    text.push_str(&last.replace("\"step\":2", "\"step\":3"));
    text.push('\n');
    text.push_str(&last[..last.len() / 2]);
    std::fs::write(&metrics, text).unwrap();
    // ...and a checkpoint write was killed half-way.
    let stale = dir
        .path()
        .join("checkpoints/.step_0000006.safetensors.tmp-99999");
    std::fs::write(&stale, b"half a checkpoint").unwrap();

    let resumed = train(&setup, &options(dir.path(), true, None)).unwrap();
    assert_eq!(resumed.steps_done, 6);
    assert!(!stale.exists(), "the stale temporary is removed");
    let steps: Vec<u64> = std::fs::read_to_string(&metrics)
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(steps, [0, 1, 2, 3, 4, 5]);
}

#[test]
fn evaluating_with_a_config_that_changes_the_meaning_is_refused() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    let trained = train(&setup, &options(dir.path(), false, Some(3))).unwrap();
    let registry = vlia_embodiments::builtin_registry();
    let device = Device::flex();
    let mut changed = setup.config.clone();
    changed.data.delta_actions = !changed.data.delta_actions;
    changed.data.normalization = vlia_core::normalization::NormMode::Quantile;
    let other = RunSetup::new(&changed, &registry).unwrap();
    let error = TrainedPolicy::load_into(&trained.checkpoint, other.clone(), &device)
        .map(|t| (t.model, t.stats))
        .unwrap_err()
        .to_string();
    assert!(
        error.contains(&format!(
            "data.delta_actions: {} vs {}",
            setup.config.data.delta_actions, changed.data.delta_actions
        )),
        "{error}"
    );
    assert!(error.contains("data.normalization"), "{error}");
    // [eval], the closed loop's pacing and CoT may differ.
    let mut inference = setup.config.clone();
    inference.eval.trials_id = 3;
    inference.world.execute_steps = 4;
    inference.model.cot = false;
    let fine = RunSetup::new(&inference, &registry).unwrap();
    TrainedPolicy::load_into(&trained.checkpoint, fine.clone(), &device)
        .map(|t| (t.model, t.stats))
        .unwrap();
}

#[test]
fn a_batch_far_beyond_the_machines_memory_is_refused_up_front() {
    let registry = vlia_embodiments::builtin_registry();
    let mut config = setup().config;
    // ~27 TB of activations at the tiny preset's ~2.7 MB per sample.
    config.train.batch_size = 10_000_000;
    let setup = RunSetup::new(&config, &registry).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let error = train(&setup, &options(dir.path(), false, None))
        .unwrap_err()
        .to_string();
    assert!(
        error.contains(
            "a batch of 10000000 (train.batch_size or train.grounding_batch_size) needs about"
        ),
        "{error}"
    );
    assert!(error.contains("use a batch of at most"), "{error}");
    // Refused before generating data or running a step (metrics start after both).
    assert!(!dir.path().join("checkpoints").exists());
    assert!(!dir.path().join("metrics.jsonl").exists());
}
