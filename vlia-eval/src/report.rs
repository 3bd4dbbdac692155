//! One model's whole evaluation, its JSON report and a printable summary.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use serde::{Deserialize, Serialize};
use vlia_core::normalization::DatasetStats;
use vlia_heads::vlia::Vlia;
use vlia_sim::scene::Split;

use vlia_train::error::Result;
use vlia_train::{ProgressOutput, RunSetup};

use crate::closed_loop::{self, SplitSummary, TransferSummary};
use crate::counterfactual::{self, CounterfactualSummary};
use crate::offline::{self, OfflineMetrics};
use crate::prediction_figure;
use crate::video::{CounterfactualRollout, Rollouts};
use vlia_sim::eval::SplitResult;

/// What to evaluate and where to put figures.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    pub device: Device,
    pub splits: Vec<Split>,
    /// Predict intention before acting (the model's `cot`, or off for a w/o-CoT row).
    pub cot: bool,
    /// Folder for `predictions.png` (none = no figure).
    pub figure_dir: Option<PathBuf>,
    pub progress: ProgressOutput,
}

/// Everything measured about one model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub cot: bool,
    /// The closed loop acted on the oracle intention instead of a predicted one.
    #[serde(default)]
    pub oracle_intention: bool,
    pub offline: OfflineMetrics,
    pub closed_loop: Vec<SplitSummary>,
    /// Only when the model predicts intention.
    pub intention_transfer: Option<TransferSummary>,
    pub counterfactual: Option<CounterfactualSummary>,
    /// Why the robot evaluations (closed loop, transfer, counterfactual) did not run:
    /// a checkpoint that never saw robot data (a shared pre-training) cannot act.
    #[serde(default)]
    pub robot_skipped: Option<String>,
    pub seconds: f64,
}

/// Evaluates `model`.
pub fn evaluate(
    setup: &RunSetup,
    model: &Vlia,
    stats: &DatasetStats,
    options: &EvalOptions,
) -> Result<EvalReport> {
    Ok(evaluate_with_rollouts(setup, model, stats, options, 0)?.0)
}

/// Evaluates `model` and keeps, for videos, the first `videos` episodes of each split
/// and `videos` counterfactual scenes played out under both instructions.
pub fn evaluate_with_rollouts(
    setup: &RunSetup,
    model: &Vlia,
    stats: &DatasetStats,
    options: &EvalOptions,
    videos: usize,
) -> Result<(EvalReport, Rollouts)> {
    let started = Instant::now();
    let device = &options.device;
    let mut held_out = offline::held_out_world(setup)?;
    let predictions = offline::predict(setup, model, stats, &mut held_out, options.cot, device)?;
    let offline_metrics = offline::metrics(&predictions)?;
    let robot = setup.robot.name();
    let robot_skipped = stats.get(robot).is_err().then(|| {
        format!(
            "the checkpoint has no normalisation statistics for the robot `{robot}` (it was trained on human data only, e.g. a shared pre-training): only the offline human metrics apply"
        )
    });
    if let Some(reason) = &robot_skipped {
        options.progress.say(&format!(
            "closed loop, transfer and counterfactual skipped: {reason}"
        ));
    }
    let splits: &[Split] = match robot_skipped {
        Some(_) => &[],
        None => &options.splits,
    };
    let episodes: usize = splits.iter().map(|&s| closed_loop::trials(setup, s)).sum();
    let bar = options.progress.bar(
        episodes as u64,
        &format!("closed loop {}", setup.config.run.name),
    )?;
    let mut done = 0u64;
    let results = closed_loop::run_splits(
        setup,
        model,
        stats,
        splits,
        options.cot,
        videos,
        device,
        &mut || {
            // Called when each episode starts, and once more after each split.
            done += 1;
            bar.set_position(done.saturating_sub(1).min(episodes as u64));
        },
    )?;
    bar.finish_and_clear();
    let size =
        vlia_core::ImageSize::new(setup.config.world.image_size, setup.config.world.image_size)?;
    // With an oracle intention the "predicted" gaze is the given one: nothing to score.
    let predicts = options.cot
        && setup.builder.head.tokens_per_intention() > 0
        && !setup.config.eval.oracle_intention
        && robot_skipped.is_none();
    let transfer = if predicts {
        closed_loop::transfer(&results, size)
    } else {
        None
    };
    let (counterfactual, cases) = if predicts {
        let (summary, cases) = counterfactual::run(setup, model, stats, device)?;
        (Some(summary), cases)
    } else {
        (None, Vec::new())
    };
    if let Some(dir) = &options.figure_dir {
        prediction_figure::write(
            &dir.join("predictions.png"),
            &held_out,
            &predictions,
            &cases,
        )?;
    }
    let mut rollouts = Rollouts {
        splits: results
            .iter()
            .map(|r| SplitResult {
                split: r.split,
                successes: r.episodes.iter().take(videos).filter(|e| e.success).count(),
                episodes: r.episodes.iter().take(videos).cloned().collect(),
            })
            .collect(),
        counterfactual: Vec::new(),
    };
    if videos > 0 && robot_skipped.is_none() {
        for (k, (original, changed)) in counterfactual::scene_pairs(setup, videos)
            .iter()
            .enumerate()
        {
            let seed = setup.config.eval.seed + k as u64;
            rollouts.counterfactual.push(CounterfactualRollout {
                original: closed_loop::run_traced(
                    setup,
                    model,
                    stats,
                    original,
                    options.cot,
                    seed,
                    device,
                )?,
                changed: closed_loop::run_traced(
                    setup,
                    model,
                    stats,
                    changed,
                    options.cot,
                    seed,
                    device,
                )?,
            });
        }
    }
    let report = EvalReport {
        cot: options.cot,
        oracle_intention: setup.config.eval.oracle_intention,
        offline: offline_metrics,
        closed_loop: closed_loop::summarise(&results, predicts.then_some(size)),
        intention_transfer: transfer,
        counterfactual,
        robot_skipped,
        seconds: started.elapsed().as_secs_f64(),
    };
    Ok((report, rollouts))
}

impl EvalReport {
    /// A Markdown summary.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let o = &self.offline;
        let opt =
            |v: Option<f64>, unit: &str| v.map_or("n/a".to_string(), |v| format!("{v:.2}{unit}"));
        s.push_str(&format!(
            "Offline, {} held-out human frames ({} with gaze labels):\n\n| gaze error | gaze error (centre guess) | fingertip | wrist | wrist rotation |\n|---|---|---|---|---|\n| {} ({}) | {} | {:.2} cm | {:.2} cm | {:.1} deg |\n\n",
            o.frames,
            o.gaze_frames,
            opt(o.gaze_error_px, " px"),
            opt(o.gaze_error_percent, "% of diagonal"),
            opt(o.centre_gaze_error_percent, "%"),
            o.fingertip_error_cm,
            o.wrist_error_cm,
            o.wrist_rotation_error_deg
        ));
        s.push_str("Held-out gaze error per phase (labelled frames; % of the image diagonal):\n\n| phase | frames | model (argmax) | model (expected) | centre guess | nearest object to the hand | named object chosen (chance) |\n|---|---|---|---|---|---|---|\n");
        let pct = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.1}%"));
        for g in &o.gaze_by_phase {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                g.phase,
                g.frames,
                pct(g.argmax_pct),
                pct(g.expected_pct),
                pct(g.centre_pct),
                pct(g.nearest_object_pct),
                match (g.named_object_choice, g.choice_chance) {
                    (Some(c), Some(chance)) =>
                        format!("{:.0}% ({:.0}%)", 100.0 * c, 100.0 * chance),
                    _ => "n/a".to_string(),
                }
            ));
        }
        s.push('\n');
        if let Some(reason) = &self.robot_skipped {
            s.push_str(&format!(
                "Closed loop, intention transfer and counterfactual following: not run, {reason}.\n"
            ));
            return s;
        }
        s.push_str(&format!(
            "Closed loop (CoT {}{}):\n\n| split | success (95% interval) | grasped the instructed object | median closest approach, cm (grasp < 3) | mean steps | intention transfer, median % |\n|---|---|---|---|---|---|\n",
            if self.cot { "on" } else { "off" },
            if self.oracle_intention {
                ", oracle intention"
            } else {
                ""
            }
        ));
        for split in &self.closed_loop {
            let transfer =
                split
                    .transfer
                    .as_ref()
                    .map_or("n/a".to_string(), |t| match t.looked_at {
                        Some(l) => format!(
                            "{:.1}% (named object {:.0}%)",
                            t.median_error_percent,
                            100.0 * l.named_object
                        ),
                        None => format!("{:.1}%", t.median_error_percent),
                    });
            s.push_str(&format!(
                "| {} | {} | {} | {:.1} | {:.0} | {transfer} |\n",
                split.split,
                split.success.cell(),
                split.grasp.cell(),
                split.median_closest_approach_cm,
                split.mean_steps
            ));
        }
        if let Some(t) = &self.intention_transfer {
            s.push_str(&format!(
                "\nIntention transfer ({} robot episodes, first observation: the arm at rest, as in the human intention frames): mean {:.1}%, median {:.1}% of the diagonal from the instructed object; {:.0}% within 10%.\n",
                t.episodes,
                t.mean_error_percent,
                t.median_error_percent,
                100.0 * t.within_10_percent
            ));
            if let Some(l) = t.looked_at {
                s.push_str(&format!(
                    "The first predicted gaze lies nearest to the named object in {:.0}% of the episodes, to another object in {:.0}%, to the plate in {:.0}%.\n",
                    100.0 * l.named_object,
                    100.0 * l.other_object,
                    100.0 * l.plate
                ));
            }
        }
        if let Some(c) = &self.counterfactual {
            s.push_str(&format!(
                "Counterfactual following: {} of scenes (chance {:.0}%); original instruction on its object: {}.\n",
                c.followed.cell(),
                100.0 * c.chance,
                c.original_on_target.cell()
            ));
        }
        s
    }
}
