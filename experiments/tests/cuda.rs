//! Burn's CUDA backend (`--features cuda`, a machine with an NVIDIA GPU and its driver;
//! `experiments/scripts/gpu_check.sh` runs these): one GPU trains what the CPU trains,
//! and two GPUs with `engine = "burn"` (NCCL) train what two threads on one GPU train.
#![cfg(feature = "cuda")]

use std::path::Path;
use std::process::{Command, Output};

mod common;

use common::data_parallel::{config, final_checkpoint, losses, max_difference, text};

fn train(config: &Path, device: &str, threads: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(["train", "--config", config.to_str().unwrap()])
        .args(["--device", device, "--threads", threads])
        .output()
        .unwrap()
}

/// The largest difference between two runs' losses over all steps, relative to the loss.
fn max_relative_loss_difference(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(x, y)| (x - y).abs() / x.abs().max(1e-6))
        .fold(0.0, f64::max)
}

#[test]
fn one_gpu_trains_what_the_cpu_trains() {
    let dir = common::fresh_dir("cuda-one");
    let cpu = config(&dir, "cpu", "threads");
    let out = train(&cpu, "flex", "1");
    assert!(out.status.success(), "{}", text(&out));
    let gpu = config(&dir, "gpu", "threads");
    let out = train(&gpu, "cuda", "1");
    assert!(out.status.success(), "{}", text(&out));

    let (a, b) = (losses(&dir.join("cpu")), losses(&dir.join("gpu")));
    assert!(b.iter().flatten().all(|v| v.is_finite()), "{b:?}");
    // Step 0 is the same weights on the same batch: only the order of f32 sums differs.
    let first = max_relative_loss_difference(&a[..1], &b[..1]);
    assert!(
        first < 1e-4,
        "step 0's losses differ by {first:e} (relative)"
    );
    // Over 20 AdamW steps the rounding differences grow but stay small.
    let all = max_relative_loss_difference(&a, &b);
    assert!(all < 2e-2, "the losses differ by up to {all:e} (relative)");
    let weights = max_difference(
        &final_checkpoint(&dir.join("cpu")),
        &final_checkpoint(&dir.join("gpu")),
    );
    println!("cpu vs cuda: step 0 {first:e}, all steps {all:e} (relative), weights {weights:e}");
}

#[test]
#[ignore = "needs two CUDA GPUs (NCCL cannot join one GPU to itself): cargo test --release --features experiments/cuda --test cuda -- --ignored"]
fn two_gpus_train_what_two_threads_on_one_gpu_train() {
    let dir = common::fresh_dir("cuda-two");
    let threads = config(&dir, "threads", "threads");
    let out = train(&threads, "cuda", "2");
    assert!(out.status.success(), "{}", text(&out));

    let burn = config(&dir, "burn", "burn");
    let two = std::fs::read_to_string(&burn)
        .unwrap()
        .replace("bucket_mib = 0.01", "bucket_mib = 0.01\ndevices = [0, 1]");
    std::fs::write(&burn, two).unwrap();
    let out = train(&burn, "cuda", "1");
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("on CUDA devices [0, 1]"), "{log}");

    // The same shards and the same sums (NCCL's a + b, the threads' a + b), so only
    // kernels that do not repeat bit for bit on a GPU can tell the two apart.
    let (a, b) = (losses(&dir.join("threads")), losses(&dir.join("burn")));
    let loss = max_relative_loss_difference(&a, &b);
    let weights = max_difference(
        &final_checkpoint(&dir.join("threads")),
        &final_checkpoint(&dir.join("burn")),
    );
    println!("2 threads on one GPU vs 2 GPUs: losses {loss:e} (relative), weights {weights:e}");
    assert!(
        loss < 1e-5,
        "the losses differ by up to {loss:e} (relative)"
    );
    assert!(weights < 1e-4, "the parameters differ by up to {weights:e}");
}
