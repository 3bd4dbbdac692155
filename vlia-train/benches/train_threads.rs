//! Training throughput of one run on 1 thread against N data-parallel threads
//! (`vlia train --threads N`), end to end: batches drawn on the batch thread, forward,
//! backward, gradient sum, clipping, AdamW, the EMA. Runs alternate (1, N, 1, N) so the
//! machine's drift hits both alike; prints samples/s of the timed steps and the ratio.
//!
//!   cargo bench -p experiments --bench train_threads [-- tiny64|base|small] [-- threads N] [-- batch B]
//!
//! A plain run times `tiny64` and `base` at batch 32; `small` (about 4 minutes) runs only
//! when named.

use std::time::Instant;

use burn::prelude::Device;
use vlia_core::config_load::parse_config;
use vlia_train::config::ExperimentConfig;
use vlia_train::metrics_log;
use vlia_train::{ProgressOutput, RunSetup};
use vlia_train::{TrainOptions, train};

const STEPS: usize = 40;
/// Steps not timed: start-up (world generation, the first allocations).
const WARM_UP: usize = 5;

fn config(preset: &str, batch: usize) -> String {
    let model = if preset == "tiny64" { "tiny" } else { preset };
    format!(
        r#"
[run]
name = "threads-bench"
[model]
preset = "{model}"
horizon = 16
[train]
pretrain_steps = {STEPS}
steps = 0
batch_size = {batch}
warmup_steps = 2
frozen_backbone_steps = 0
ema_decay = 0.99
checkpoint_every = 1000
[world]
image_size = 64
human_on_task_clips = 20
human_wild_clips = 50
robot_demos = 10
"#
    )
}

/// Samples per second over the timed steps of one training.
fn run(setup: &RunSetup, threads: usize, batch: usize) -> f64 {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let started = Instant::now();
    train(
        setup,
        &TrainOptions {
            out_dir: dir.path().to_path_buf(),
            resume: false,
            stop_after: None,
            device: Device::flex(),
            progress: ProgressOutput::Hidden,
            threads,
            on_checkpoint: Default::default(),
            ranks: vlia_train::distributed::Ranks::single(),
        },
    )
    .expect("the bench config trains");
    let wall = started.elapsed().as_secs_f64();
    let records = metrics_log::read(&dir.path().join("metrics.jsonl")).expect("metrics");
    let timed = &records[WARM_UP..];
    let seconds: f64 = timed.iter().map(|r| batch as f64 / r.samples_per_s).sum();
    eprintln!("    {threads} thread(s): {wall:.1} s in all");
    timed.len() as f64 * batch as f64 / seconds
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let value_of = |name: &str| {
        let i = args.iter().position(|a| a == name)?;
        let parsed = args.get(i + 1).and_then(|n| n.parse::<usize>().ok());
        match parsed {
            Some(n) if n > 0 => Some(n),
            _ => {
                eprintln!("error: `{name}` takes a positive whole number");
                std::process::exit(2);
            }
        }
    };
    let threads = value_of("threads")
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let batch = value_of("batch").unwrap_or(32);
    let named = |p: &str| args.iter().any(|a| a == p);
    let any_named = ["tiny64", "base", "small"].into_iter().any(named);
    let presets: Vec<&str> = ["tiny64", "base", "small"]
        .into_iter()
        .filter(|&p| if any_named { named(p) } else { p != "small" })
        .collect();
    let registry = vlia_embodiments::builtin_registry();
    println!(
        "VLIA training throughput, Burn flex CPU, batch {batch}, {} timed steps per run, 1 vs {threads} threads",
        STEPS - WARM_UP
    );
    for preset in presets {
        let config: ExperimentConfig =
            parse_config(&config(preset, batch), "bench config", &registry).expect("bench config");
        let setup = RunSetup::new(&config, &registry).expect("bench setup");
        let mut rates = [Vec::new(), Vec::new()];
        for _ in 0..2 {
            rates[0].push(run(&setup, 1, batch));
            rates[1].push(run(&setup, threads, batch));
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (one, many) = (mean(&rates[0]), mean(&rates[1]));
        println!(
            "{preset:>6}: 1 thread {one:6.1} samples/s ({:.1}, {:.1}), {threads} threads {many:6.1} samples/s ({:.1}, {:.1}): {:.2}x",
            rates[0][0],
            rates[0][1],
            rates[1][0],
            rates[1][1],
            many / one
        );
    }
}
