//! Crash consistency: `vlia train` and `vlia ablate` killed with SIGKILL at random moments
//! (while generating data, between steps, during a checkpoint write, during evaluation),
//! then started again (`train --resume` once a checkpoint exists; `ablate` resumes by
//! itself), end with metrics, weights and evaluations bit-identical to an uninterrupted
//! run. The number of kills is bounded; their moments are drawn from a seeded generator
//! over the uninterrupted run's duration.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use vlia_train::metrics_log::{self, StepRecord};

const KILLS: usize = 6;

/// The `[model.size]` keys of a micro model.
const MICRO_MODEL_SIZE: &str = include_str!("fixtures/micro_model_size.toml");

fn config(out: &Path) -> String {
    format!(
        r#"
[run]
name = "crash"
seed = 11
output_dir = "{}"

[model]
preset = "tiny"
horizon = 8

[train]
pretrain_steps = 20
steps = 20
batch_size = 4
warmup_steps = 2
frozen_backbone_steps = 2
ema_decay = 0.9
checkpoint_every = 3

[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 3
robot_demos = 2
"#,
        out.display()
    )
}

fn train(config: &Path, resume: bool) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_vlia"));
    command
        .args(["train", "--config", config.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if resume {
        command.arg("--resume");
    }
    command
}

fn has_checkpoint(run: &Path) -> bool {
    std::fs::read_dir(run.join("checkpoints")).is_ok_and(|entries| {
        entries
            .flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with("step_"))
    })
}

/// The reproducible part of every metrics line of a run.
fn metrics(run: &Path) -> Vec<StepRecord> {
    metrics_log::read(&run.join("metrics.jsonl"))
        .unwrap()
        .into_iter()
        .map(StepRecord::reproducible)
        .collect()
}

/// Every tensor of a checkpoint, by name.
fn tensors(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut out: Vec<(String, Vec<u8>)> = file
        .tensors()
        .into_iter()
        .map(|(name, view)| (name, view.data().to_vec()))
        .collect();
    out.sort();
    out
}

/// Runs `command()` up to `KILLS` times, each killed at a random moment of `duration`
/// unless it finished first; returns how many kills landed.
fn kill_repeatedly(command: impl Fn() -> Command, duration: Duration, seed: u64) -> usize {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut killed = 0;
    for _ in 0..KILLS {
        let mut child = command().spawn().unwrap();
        std::thread::sleep(duration.mul_f64(rng.random_range(0.05..0.95)));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL on Unix
            killed += 1;
        }
        if child.wait().unwrap().success() {
            break;
        }
    }
    killed
}

/// Asserts two checkpoints hold the same tensors, bit for bit.
fn same_tensors(a: &Path, b: &Path, killed: usize) {
    let (a, b) = (tensors(a), tensors(b));
    assert_eq!(a.len(), b.len());
    for ((na, da), (nb, db)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert!(da == db, "tensor {na} differs after {killed} kills");
    }
}

#[test]
fn a_training_killed_at_random_moments_ends_bit_identical() {
    let root = std::env::temp_dir().join(format!("vlia-crash-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let (whole_dir, killed_dir) = (root.join("whole"), root.join("killed"));
    let whole_config = root.join("whole.toml");
    let killed_config = root.join("killed.toml");
    std::fs::write(&whole_config, config(&whole_dir)).unwrap();
    std::fs::write(&killed_config, config(&killed_dir)).unwrap();

    let started = Instant::now();
    let out = train(&whole_config, false).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let duration = started.elapsed();

    let run = killed_dir.join("crash");
    let killed = kill_repeatedly(|| train(&killed_config, has_checkpoint(&run)), duration, 7);
    let out = train(&killed_config, has_checkpoint(&run))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // With --resume a run that already finished has nothing left to do.
    assert!(out.status.success(), "{stderr}");
    assert!(killed > 0, "no kill landed while the training ran");

    let whole_run = whole_dir.join("crash");
    assert_eq!(
        metrics(&whole_run),
        metrics(&run),
        "metrics differ after {killed} kills"
    );
    let last = |run: &Path| run.join("checkpoints/step_0000040.safetensors");
    same_tensors(&last(&whole_run), &last(&run), killed);
    let leftovers: Vec<_> = std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporaries left: {leftovers:?}");
    let _ = std::fs::remove_dir_all(&root);
    println!("{killed} kills over an uninterrupted run of {duration:?}");
}

/// A two-variant ablation of a micro model: a shared pre-training, two post-trainings,
/// two evaluations and the results page.
fn ablation(out: &Path) -> String {
    format!(
        r#"
[ablation]
name = "crash"
default_preset = "quick"
output_dir = "{}"

[base.run]
seed = 9

[base.model]
preset = "tiny"
horizon = 8

[base.model.size]
{MICRO_MODEL_SIZE}

[[base.embodiments]]
name = "human_hands"

[[base.embodiments]]
name = "aloha"

[base.train]
batch_size = 2
warmup_steps = 1
ema_decay = 0.9
checkpoint_every = 3

[base.eval]
trials_id = 1
trials_ood = 1
held_out_clips = 1
counterfactual_scenes = 1

[base.world]
image_size = 16
human_on_task_clips = 1
human_wild_clips = 2
robot_demos = 1

[presets.quick]
train.pretrain_steps = 30
train.steps = 30

[[variants]]
name = "pre"
pretrain = true

[[variants]]
name = "post"
pretrain = false
"#,
        out.display()
    )
}

fn ablate(config: &Path) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_vlia"));
    command
        .args([
            "ablate",
            "--config",
            config.to_str().unwrap(),
            "--jobs",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    command
}

/// A JSON file of the ablation under `out` without its wall-clock fields, with `out`
/// itself written as `<out>`.
fn without_timings(path: &Path, out: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(map) => {
                for key in ["seconds", "wall_seconds", "finished_utc", "machine"] {
                    map.remove(key);
                }
                map.values_mut().for_each(strip);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace(out.to_str().unwrap(), "<out>");
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    strip(&mut value);
    value
}

#[test]
fn an_ablation_killed_at_random_moments_ends_bit_identical() {
    let root = std::env::temp_dir().join(format!("vlia-crash-ablate-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let (whole_dir, killed_dir) = (root.join("whole"), root.join("killed"));
    let (whole_config, killed_config) = (root.join("whole.toml"), root.join("killed.toml"));
    std::fs::write(&whole_config, ablation(&whole_dir)).unwrap();
    std::fs::write(&killed_config, ablation(&killed_dir)).unwrap();

    let started = Instant::now();
    let out = ablate(&whole_config).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let duration = started.elapsed();

    let killed = kill_repeatedly(|| ablate(&killed_config), duration, 13);
    let out = ablate(&killed_config).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(killed > 0, "no kill landed while the ablation ran");

    let (whole, rerun) = (
        whole_dir.join("crash-quick"),
        killed_dir.join("crash-quick"),
    );
    let mut trainings: Vec<_> = std::fs::read_dir(whole.join("train"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    trainings.sort();
    assert_eq!(trainings.len(), 3, "{trainings:?}");
    for name in &trainings {
        let (a, b) = (
            whole.join("train").join(name),
            rerun.join("train").join(name),
        );
        assert_eq!(
            metrics(&a),
            metrics(&b),
            "{name:?}: metrics differ after {killed} kills"
        );
        let last = |run: &Path| run.join("checkpoints/step_0000030.safetensors");
        same_tensors(&last(&a), &last(&b), killed);
    }
    for variant in ["pre", "post"] {
        let eval = |dir: &Path| {
            without_timings(&dir.join("variants").join(variant).join("eval.json"), dir)
        };
        assert_eq!(eval(&whole), eval(&rerun), "{variant}: evaluation differs");
    }
    assert_eq!(
        without_timings(&whole.join("results.json"), &whole),
        without_timings(&rerun.join("results.json"), &rerun),
        "results.json differs after {killed} kills"
    );
    let _ = std::fs::remove_dir_all(&root);
    println!("{killed} ablation kills over an uninterrupted run of {duration:?}");
}
