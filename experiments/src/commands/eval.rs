//! `vlia eval`: every metric of one checkpoint, printed and written as JSON next to it;
//! with `--videos N`, rollout videos after the numbers are safe.

use std::path::{Path, PathBuf};

use vlia_core::{DeviceChoice, Registry};
use vlia_eval::{EvalOptions, evaluate_with_rollouts, video};
use vlia_sim::scene::Split;
use vlia_train::ProgressOutput;
use vlia_train::TrainedPolicy;

/// What `vlia eval` was asked for besides the metrics.
pub struct EvalOutputs {
    /// `--videos`: overrides `eval.videos`.
    pub videos: Option<usize>,
    /// `--video-dir`: default `<run>/eval/videos`.
    pub video_dir: Option<PathBuf>,
    /// `--record`: a Rerun recording of the traced episodes.
    pub record: Option<PathBuf>,
    /// `--force`: replace an existing recording.
    pub force: bool,
}

pub fn run(
    registry: &Registry,
    checkpoint: &Path,
    config_path: Option<&Path>,
    cot: Option<bool>,
    device: DeviceChoice,
    outputs: EvalOutputs,
) -> Result<(), String> {
    // Without a config the checkpoint's own is used (its header alone is read here, so
    // that the checks below fail before the weights are loaded).
    let given = config_path
        .map(|path| super::load_checked_config(registry, path))
        .transpose()?;
    let mut config = match &given {
        Some(config) => config.clone(),
        None => {
            vlia_train::checkpoint::read_meta(checkpoint)
                .map_err(|e| e.to_string())?
                .config
        }
    };
    if let Some(n) = outputs.videos {
        config.eval.videos = n;
        let mut problems = Vec::new();
        config.eval.check(&mut problems);
        if let Some(p) = problems.first() {
            return Err(format!("--videos {n}: {}: {}", p.key_path, p.message));
        }
    }
    if config.eval.videos > 0 {
        video::encoder::check_ffmpeg().map_err(|e| e.to_string())?;
    }
    if let Some(path) = &outputs.record {
        if !vlia_eval::recording::ENABLED {
            return Err(vlia_eval::recording::not_built("--record").to_string());
        }
        let inputs: Vec<&Path> = std::iter::once(checkpoint).chain(config_path).collect();
        vlia_core::output_path::check_output_file(path, "--record", &inputs, outputs.force)
            .map_err(|e| e.to_string())?;
    }
    // A recording without videos holds the first episode of each split.
    let traced = match outputs.record {
        Some(_) => config.eval.videos.max(1),
        None => config.eval.videos,
    };
    let device = device.device().map_err(|e| e.to_string())?;
    let trained =
        TrainedPolicy::load_with(checkpoint, given.as_ref(), registry, &device).map_err(|e| {
            match config_path {
                Some(path) => format!("{}: {e}", path.display()),
                None => e.to_string(),
            }
        })?;
    let (setup, model, stats) = (trained.setup, trained.model, trained.stats);
    let out_dir = config.run.output_dir.join(&config.run.name).join("eval");
    std::fs::create_dir_all(&out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let progress = ProgressOutput::Terminal;
    let (report, rollouts) = evaluate_with_rollouts(
        &setup,
        &model,
        &stats,
        &EvalOptions {
            device,
            splits: Split::ALL.to_vec(),
            cot: cot.unwrap_or(config.model.cot),
            figure_dir: Some(out_dir.clone()),
            progress: progress.clone(),
        },
        traced,
    )
    .map_err(|e| e.to_string())?;
    println!("{}", report.markdown());
    let json = serde_json::to_vec_pretty(&report).map_err(|e| e.to_string())?;
    vlia_core::io::atomic_write(&out_dir.join("eval.json"), &json).map_err(|e| e.to_string())?;
    println!(
        "written: {} and {}",
        out_dir.join("eval.json").display(),
        out_dir.join("predictions.png").display()
    );
    if config.eval.videos > 0 && report.robot_skipped.is_some() {
        println!("no rollout videos: the closed loop did not run (see above)");
    } else if config.eval.videos > 0 {
        let dir = outputs.video_dir.unwrap_or_else(|| out_dir.join("videos"));
        let files = video::write(&rollouts, &config, &dir, &progress).map_err(|e| {
            format!(
                "{e}\nthe evaluation's numbers are written ({}); only the videos are missing",
                out_dir.join("eval.json").display()
            )
        })?;
        for f in &files {
            println!(
                "video: {} ({}, {} frames)",
                f.path.display(),
                f.label,
                f.frames
            );
        }
    }
    if outputs.record.is_some() && report.robot_skipped.is_some() {
        println!("no recording: the closed loop did not run (see above)");
    } else if let Some(path) = &outputs.record {
        let path =
            vlia_eval::rollout_recording::record(&rollouts, &config.world, path).map_err(|e| {
                format!(
                    "{e}\nthe evaluation's numbers are written ({}); only the recording is missing",
                    out_dir.join("eval.json").display()
                )
            })?;
        println!(
            "recording: {} (open it with `rerun {}`)",
            path.display(),
            path.display()
        );
    }
    Ok(())
}
