//! Training throughput on a 480x640 LeRobot video dataset, fitted to the model's 64x64
//! input on load (resize with padding inside the sample transform), against the same run
//! on a dataset written at 64x64: the letterbox's cost in a real training. Both datasets
//! are written by the real `lerobot` package (experiments/tests/write_aloha_dataset.py,
//! in the lerobot venv the tests use); runs alternate (resized, native, resized, native)
//! so the machine's drift hits both alike; prints samples/s of the timed steps and the
//! ratio.
//!
//!   cargo bench -p vlia-train --bench letterbox_load [-- --cameras 3]
//!
//! `--cameras 3` reads the two wrist cameras too (three blocks of image tokens).

use std::path::{Path, PathBuf};
use std::process::Command;

use burn::prelude::Device;
use vlia_core::config_load::parse_config;
use vlia_train::config::ExperimentConfig;
use vlia_train::metrics_log;
use vlia_train::{ProgressOutput, RunSetup};
use vlia_train::{TrainOptions, train};

const STEPS: usize = 40;
/// Steps not timed: start-up (the first video decodes, the first allocations).
const WARM_UP: usize = 5;
const BATCH: usize = 16;

fn config(dataset: &Path, cameras: usize) -> String {
    let (model_cameras, map) = if cameras == 3 {
        (
            "cameras = [\"cam_high\", \"cam_left_wrist\", \"cam_right_wrist\"]",
            "[data.sources.robot.cameras]\ncam_left_wrist = \"observation.images.cam_left_wrist\"\ncam_right_wrist = \"observation.images.cam_right_wrist\"",
        )
    } else {
        ("", "")
    };
    format!(
        r#"
[run]
name = "letterbox-bench"
[model]
preset = "tiny"
horizon = 16
image_size = 64
{model_cameras}
[[embodiments]]
name = "aloha"
[data]
human_fraction = 0.0
[data.sources.robot]
path = "{}"
embodiment = "aloha"
image_key = "observation.images.cam_high"
{map}
[train]
steps = {STEPS}
batch_size = {BATCH}
warmup_steps = 2
checkpoint_every = 1000
"#,
        dataset.display()
    )
}

/// The lerobot venv's python (where the tests make it).
fn lerobot_python() -> PathBuf {
    let venv = std::env::var_os("VLIA_LEROBOT_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").expect("HOME")).join(".cache/vlia-venvs/lerobot")
        });
    let python = venv.join("bin/python");
    if !python.is_file() {
        eprintln!(
            "error: no lerobot venv at {} (run `cargo test --release --workspace` once, or set VLIA_LEROBOT_VENV)",
            venv.display()
        );
        std::process::exit(2);
    }
    python
}

fn write_dataset(dir: &Path, height: u32, width: u32) -> PathBuf {
    let path = dir.join(format!("aloha_{height}x{width}"));
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/tests/write_aloha_dataset.py");
    let status = Command::new(lerobot_python())
        .arg(script)
        .arg(&path)
        .args(["--episodes", "4", "--frames", "50"])
        .args([
            "--height",
            &height.to_string(),
            "--width",
            &width.to_string(),
        ])
        .output()
        .expect("python runs");
    if !status.status.success() {
        eprintln!("{}", String::from_utf8_lossy(&status.stderr));
        std::process::exit(2);
    }
    path
}

/// Samples per second over the timed steps of one training.
fn run(setup: &RunSetup) -> f64 {
    let dir = tempfile::tempdir().expect("a temporary folder");
    train(
        setup,
        &TrainOptions {
            out_dir: dir.path().to_path_buf(),
            resume: false,
            stop_after: None,
            device: Device::flex(),
            progress: ProgressOutput::Hidden,
            threads: 1,
            on_checkpoint: Default::default(),
            ranks: vlia_train::distributed::Ranks::single(),
        },
    )
    .expect("the bench config trains");
    let records = metrics_log::read(&dir.path().join("metrics.jsonl")).expect("metrics");
    let timed = &records[WARM_UP..];
    let seconds: f64 = timed.iter().map(|r| BATCH as f64 / r.samples_per_s).sum();
    timed.len() as f64 * BATCH as f64 / seconds
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cameras = match args.iter().position(|a| a == "--cameras") {
        Some(i) => match args.get(i + 1).map(String::as_str) {
            Some("1") => 1,
            Some("3") => 3,
            _ => {
                eprintln!("error: --cameras takes 1 or 3");
                std::process::exit(2);
            }
        },
        None => 1,
    };
    let dir = tempfile::tempdir().expect("a temporary folder");
    let native = write_dataset(dir.path(), 480, 640);
    let resized = write_dataset(dir.path(), 64, 64);
    let registry = vlia_embodiments::builtin_registry();
    let setup = |dataset: &Path| {
        let config: ExperimentConfig =
            parse_config(&config(dataset, cameras), "bench", &registry).expect("bench config");
        RunSetup::new(&config, &registry).expect("bench setup")
    };
    let (native, resized) = (setup(&native), setup(&resized));
    println!(
        "tiny at 64x64, {cameras} camera(s), batch {BATCH}, {STEPS} steps ({WARM_UP} untimed), 1 thread: samples/s"
    );
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for round in 0..2 {
        let r = run(&resized);
        let n = run(&native);
        println!("  round {round}: 64x64 dataset {r:.1}, 480x640 letterboxed on load {n:.1}");
        a.push(r);
        b.push(n);
    }
    let (r, n) = (a.iter().sum::<f64>() / 2.0, b.iter().sum::<f64>() / 2.0);
    println!(
        "mean: 64x64 {r:.1}, 480x640 {n:.1} samples/s; 480x640 / 64x64 = {:.3}",
        n / r
    );
}
