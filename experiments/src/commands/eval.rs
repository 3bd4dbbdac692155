//! `vlia eval`: every metric of one checkpoint, printed and written as JSON next to it.

use std::path::Path;

use vlia_core::{DeviceChoice, Registry};
use vlia_eval::{EvalOptions, evaluate};
use vlia_sim::scene::Split;
use vlia_train::ProgressOutput;
use vlia_train::TrainedPolicy;

pub fn run(
    registry: &Registry,
    checkpoint: &Path,
    config_path: &Path,
    cot: Option<bool>,
    device: DeviceChoice,
) -> Result<(), String> {
    let (config, setup) = super::load_run(registry, config_path)?;
    let device = device.device().map_err(|e| e.to_string())?;
    let (model, stats) = TrainedPolicy::load_into(checkpoint, setup.clone(), &device)
        .map(|t| (t.model, t.stats))
        .map_err(|e| e.to_string())?;
    let out_dir = config.run.output_dir.join(&config.run.name).join("eval");
    std::fs::create_dir_all(&out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let report = evaluate(
        &setup,
        &model,
        &stats,
        &EvalOptions {
            device,
            splits: Split::ALL.to_vec(),
            cot: cot.unwrap_or(config.model.cot),
            figure_dir: Some(out_dir.clone()),
            progress: ProgressOutput::Terminal,
        },
    )
    .map_err(|e| e.to_string())?;
    let json = serde_json::to_vec_pretty(&report).map_err(|e| e.to_string())?;
    vlia_core::io::atomic_write(&out_dir.join("eval.json"), &json).map_err(|e| e.to_string())?;
    println!("{}", report.markdown());
    println!(
        "written: {} and {}",
        out_dir.join("eval.json").display(),
        out_dir.join("predictions.png").display()
    );
    Ok(())
}
