//! Rollout videos of an evaluation: the first `eval.videos` episodes of each split, and
//! as many counterfactual pairs side by side (the same scene under two instructions), as
//! MP4s in `<folder>/videos/`.

pub mod encoder;
pub mod overlay;
pub mod rollout;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vlia_sim::eval::{EpisodeResult, SplitResult};
use vlia_train::ProgressOutput;
use vlia_train::config::ExperimentConfig;
use vlia_train::error::{Result, RunError};

use crate::video::rollout::{FrameDrawer, Rollout};

/// A counterfactual scene played out in closed loop under both instructions.
#[derive(Clone, Debug, PartialEq)]
pub struct CounterfactualRollout {
    pub original: EpisodeResult,
    pub changed: EpisodeResult,
}

/// What an evaluation keeps for its videos.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rollouts {
    /// Per split, the episodes that were traced (the first `eval.videos`).
    pub splits: Vec<SplitResult>,
    pub counterfactual: Vec<CounterfactualRollout>,
}

/// One written video.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VideoFile {
    pub path: PathBuf,
    /// What it shows, e.g. `ID, episode 1 (success)`.
    pub label: String,
    pub frames: usize,
}

/// The videos of an evaluation, or why they are missing (the numbers never depend on them).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VideoOutcome {
    pub files: Vec<VideoFile>,
    pub error: Option<String>,
}

/// The name of a split's `k`-th traced episode (from 0) in file names and recordings:
/// `id_01`, `ood_position_02`, ...
pub fn episode_name(split: vlia_sim::scene::Split, k: usize) -> String {
    format!("{}_{:02}", split.name(), k + 1)
}

/// The name of the `k`-th counterfactual pair (from 0): `counterfactual_01`, ...
pub fn pair_name(k: usize) -> String {
    format!("counterfactual_{:02}", k + 1)
}

fn outcome_word(result: &EpisodeResult) -> &'static str {
    if result.success { "success" } else { "failure" }
}

fn traced<'a>(result: &'a EpisodeResult, title: String) -> Result<Rollout<'a>> {
    let trace = result.trace.as_ref().ok_or_else(|| {
        RunError::Invalid("a rollout video needs a traced episode (eval.videos)".into())
    })?;
    Ok(Rollout {
        trace,
        result,
        title,
    })
}

/// Writes every video of `rollouts` into `dir` (created), `fps` frames per second.
pub fn write(
    rollouts: &Rollouts,
    config: &ExperimentConfig,
    dir: &Path,
    progress: &ProgressOutput,
) -> Result<Vec<VideoFile>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| RunError::file(dir, format!("cannot create the videos' folder: {e}")))?;
    let mut drawer = FrameDrawer::new(
        config.eval.video_size,
        config.world.image_size,
        config.world.fov_deg,
    )?;
    let fps = vlia_sim::sim::SimConfig::default().fps;
    let total = rollouts
        .splits
        .iter()
        .map(|s| s.episodes.len())
        .sum::<usize>()
        + rollouts.counterfactual.len();
    let bar = progress.bar(total as u64, "rollout videos")?;
    let mut files = Vec::new();
    for split in &rollouts.splits {
        for (i, result) in split.episodes.iter().enumerate() {
            let label = format!(
                "{}, episode {} ({})",
                split.split.name(),
                i + 1,
                outcome_word(result)
            );
            let rollout = traced(result, format!("{}, episode {}", split.split.name(), i + 1))?;
            let path = dir.join(format!("{}.mp4", episode_name(split.split, i)));
            let steps = rollout.trace.steps.len();
            let frames = encoder::write_mp4(
                &path,
                drawer.frame_size(),
                fps,
                (0..steps).map(|t| drawer.frame(&rollout, t)),
            )?;
            files.push(VideoFile {
                path,
                label,
                frames,
            });
            bar.inc(1);
        }
    }
    for (i, pair) in rollouts.counterfactual.iter().enumerate() {
        let left = traced(&pair.original, "instruction as given".into())?;
        let right = traced(&pair.changed, "instruction changed".into())?;
        let steps = left.trace.steps.len().max(right.trace.steps.len());
        let path = dir.join(format!("{}.mp4", pair_name(i)));
        let frames = encoder::write_mp4(
            &path,
            drawer.pair_size(),
            fps,
            (0..steps).map(|t| drawer.pair_frame(&left, &right, t)),
        )?;
        files.push(VideoFile {
            path,
            label: format!(
                "counterfactual pair {} ({} / {})",
                i + 1,
                outcome_word(&pair.original),
                outcome_word(&pair.changed)
            ),
            frames,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(files)
}

/// [`write`], with a failure kept as the outcome's error instead of ending the caller.
pub fn write_or_report(
    rollouts: &Rollouts,
    config: &ExperimentConfig,
    dir: &Path,
    progress: &ProgressOutput,
) -> VideoOutcome {
    match write(rollouts, config, dir, progress) {
        Ok(files) => VideoOutcome { files, error: None },
        Err(e) => VideoOutcome {
            files: Vec::new(),
            error: Some(e.to_string()),
        },
    }
}
