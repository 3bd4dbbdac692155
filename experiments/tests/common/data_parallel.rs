//! The config and the comparisons of the data-parallel tests (MPI ranks, CUDA devices):
//! the same run trained two ways, compared step by step and tensor by tensor.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

/// All three phases (grounding, pre-training, post-training: 20 steps), intention
/// dropout and augmentation, so every random draw of a step is exercised.
pub const CONFIG: &str = r#"
[run]
name = "NAME"
output_dir = "OUT"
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
steps = 11
batch_size = 4
learning_rate = 1e-3
min_learning_rate = 1e-4
warmup_steps = 2
ema_decay = 0.9
checkpoint_every = 5

[train.distributed]
engine = "ENGINE"
bucket_mib = 0.01

[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 3
robot_demos = 2
execute_steps = 8
"#;

pub fn config(dir: &Path, name: &str, engine: &str) -> PathBuf {
    let text = CONFIG
        .replace("NAME", name)
        .replace("OUT", dir.to_str().unwrap())
        .replace("ENGINE", engine);
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

pub fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Each step's (total, action, intent) losses from a run's metrics.jsonl.
pub fn losses(run: &Path) -> Vec<[f64; 3]> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|line| {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            ["loss", "action_loss", "intent_loss"].map(|k| v[k].as_f64().unwrap())
        })
        .collect()
}

/// Every tensor of a checkpoint (weights and EMA), as f32 values.
pub fn tensors(path: &Path) -> BTreeMap<String, Vec<f32>> {
    let bytes = std::fs::read(path).unwrap();
    let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    file.tensors()
        .into_iter()
        .map(|(name, view)| {
            let values = view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            (name, values)
        })
        .collect()
}

/// The largest difference between two checkpoints' tensors.
pub fn max_difference(a: &Path, b: &Path) -> f32 {
    let (a, b) = (tensors(a), tensors(b));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    a.iter()
        .flat_map(|(name, x)| x.iter().zip(&b[name]).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f32::max)
}

pub fn final_checkpoint(run: &Path) -> PathBuf {
    run.join("checkpoints/step_0000020.safetensors")
}
