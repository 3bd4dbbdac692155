//! Crash consistency: `vlia train` killed with SIGKILL at random moments (while generating
//! data, between steps, during a checkpoint write), then started again (with `--resume`
//! once a checkpoint exists), ends with metrics and weights bit-identical to an
//! uninterrupted run. The number of kills is bounded; their moments are drawn from a seeded
//! generator over the uninterrupted run's duration.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

use rand::{RngExt, SeedableRng};

const KILLS: usize = 6;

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

/// Metrics lines without the wall-clock throughput.
fn metrics(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("samples_per_s");
            v
        })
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
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut killed = 0;
    for _ in 0..KILLS {
        let mut child = train(&killed_config, has_checkpoint(&run)).spawn().unwrap();
        let wait = duration.mul_f64(rng.random_range(0.05..0.95));
        std::thread::sleep(wait);
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL on Unix
            killed += 1;
        }
        let status = child.wait().unwrap();
        if status.success() {
            break;
        }
    }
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
    let (a, b) = (tensors(&last(&whole_run)), tensors(&last(&run)));
    assert_eq!(a.len(), b.len());
    for ((na, da), (nb, db)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert!(da == db, "tensor {na} differs after {killed} kills");
    }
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
