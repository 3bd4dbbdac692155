//! `vlia train`: one training run of a config (pre-training and/or post-training).

use std::path::Path;

use vlia_core::{DeviceChoice, Registry};
use vlia_train::ProgressOutput;
use vlia_train::{TrainOptions, train};

pub fn run(
    registry: &Registry,
    config_path: &Path,
    resume: bool,
    stop_after: Option<usize>,
    device: DeviceChoice,
    threads: Option<usize>,
) -> Result<(), String> {
    let threads = super::thread_count(threads, 1)?;
    let (config, setup) = super::load_run(registry, config_path)?;
    let out_dir = config.run.output_dir.join(&config.run.name);
    let outcome = train(
        &setup,
        &TrainOptions {
            out_dir: out_dir.clone(),
            resume,
            stop_after,
            device: device.device().map_err(|e| e.to_string())?,
            progress: ProgressOutput::Terminal,
            threads,
            on_checkpoint: vlia_eval::figures::loss_curve_refresh(ProgressOutput::Terminal),
        },
    )
    .map_err(|e| e.to_string())?;
    vlia_eval::figures::draw_run_loss_curve(&out_dir).map_err(|e| e.to_string())?;
    println!(
        "trained {} steps in {:.1} s; checkpoint {}; metrics {}; loss curve {}",
        outcome.steps_done,
        outcome.train_seconds,
        outcome.checkpoint.display(),
        out_dir.join("metrics.jsonl").display(),
        out_dir.join("loss_curve.png").display()
    );
    Ok(())
}
