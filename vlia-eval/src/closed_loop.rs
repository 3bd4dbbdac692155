//! Closed-loop success of a trained model in GazeWorld splits, and intention transfer:
//! the gaze the model predicts on robot observations (which never carry gaze labels)
//! against the projected position of the instructed object.

use burn::prelude::*;
use serde::{Deserialize, Serialize};
use vlia_core::gaze::gaze_error_percent;
use vlia_core::normalization::DatasetStats;
use vlia_core::{ImageSize, Policy};
use vlia_heads::vlia::Vlia;
use vlia_sim::eval::{ClosedLoopConfig, LookedAt, SplitResult, evaluate_split};
use vlia_sim::scene::Split;
use vlia_sim::world::GazeWorld;

use vlia_train::RunSetup;
use vlia_train::error::Result;
use vlia_train::trained_policy::make_policy;

use crate::interval::Rate;

/// The splits of the paper's table, in its column order.
pub const TABLE_SPLITS: [Split; 4] = [
    Split::Id,
    Split::OodPosition,
    Split::OodObject,
    Split::OodScene,
];

/// One split's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SplitSummary {
    pub split: String,
    pub success: Rate,
    /// Episodes in which a gripper held the instructed object (a step before success).
    pub grasp: Rate,
    /// Median over episodes of the closest approach of a pinch point to the instructed
    /// object before it was held, cm (grasps need < 3 cm): progress where successes are rare.
    pub median_closest_approach_cm: f64,
    /// Mean episode length in steps (30 per second).
    pub mean_steps: f64,
    /// How failed episodes ended, with counts.
    pub failures: Vec<(String, usize)>,
    /// Intention transfer on this split's episodes (`None` where no gaze was predicted):
    /// whether the intention holds where the split moves the scene.
    #[serde(default)]
    pub transfer: Option<TransferSummary>,
}

/// Predicted gaze on robot observations against the instructed object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransferSummary {
    /// Episodes scored (their first observation, before anything has moved).
    pub episodes: usize,
    pub mean_error_percent: f64,
    pub median_error_percent: f64,
    /// Share of episodes whose predicted gaze is within 10% of the diagonal of the object.
    pub within_10_percent: f64,
    /// What the first predicted gaze looks at (`None` in results written before it was
    /// scored): where the intention goes when it misses.
    #[serde(default)]
    pub looked_at: Option<LookedAtShares>,
}

/// Shares of episodes whose first predicted gaze is nearest to the instructed object, to
/// another object, or to the plate (of the scene's objects and the plate).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LookedAtShares {
    pub named_object: f64,
    pub other_object: f64,
    pub plate: f64,
}

/// Trials of `split` in the config.
pub fn trials(setup: &RunSetup, split: Split) -> usize {
    if split == Split::Id {
        setup.config.eval.trials_id
    } else {
        setup.config.eval.trials_ood
    }
}

/// The closed loop of `setup`'s world and evaluation settings, tracing the first
/// `traced` episodes of each split.
fn closed_loop_config(setup: &RunSetup, traced: usize) -> ClosedLoopConfig {
    ClosedLoopConfig {
        oracle_intention: setup.config.eval.oracle_intention,
        trace_episodes: traced,
        ..GazeWorld::closed_loop(&setup.config.world)
    }
}

/// Runs every trial of `splits`, keeping the traces of the first `traced` episodes of
/// each; `on_episode` is called after each episode.
#[allow(clippy::too_many_arguments)]
pub fn run_splits(
    setup: &RunSetup,
    model: &Vlia,
    stats: &DatasetStats,
    splits: &[Split],
    cot: bool,
    traced: usize,
    device: &Device,
    on_episode: &mut dyn FnMut(),
) -> Result<Vec<SplitResult>> {
    let config = &setup.config;
    let closed_loop = closed_loop_config(setup, traced);
    let mut renderer = GazeWorld::renderer(&config.world)?;
    let mut results = Vec::new();
    for &split in splits {
        let mut episode = 0u64;
        let result = evaluate_split(
            split,
            trials(setup, split),
            config.eval.seed,
            &closed_loop,
            &mut renderer,
            &mut |_| {
                on_episode();
                episode += 1;
                Ok(Box::new(make_policy(
                    setup,
                    model,
                    stats,
                    cot,
                    device,
                    config.eval.seed + episode,
                )) as Box<dyn Policy>)
            },
        )?;
        on_episode();
        results.push(result);
    }
    Ok(results)
}

/// One traced episode of `scene` (e.g. a counterfactual twin), its policy seeded with
/// `seed`.
pub fn run_traced(
    setup: &RunSetup,
    model: &Vlia,
    stats: &DatasetStats,
    scene: &vlia_sim::scene::Scene,
    cot: bool,
    seed: u64,
    device: &Device,
) -> Result<vlia_sim::eval::EpisodeResult> {
    let mut renderer = GazeWorld::renderer(&setup.config.world)?;
    let mut policy = make_policy(setup, model, stats, cot, device, seed);
    Ok(vlia_sim::eval::run_episode(
        scene,
        &mut policy,
        &mut renderer,
        &closed_loop_config(setup, 1),
        true,
    )?)
}

/// Success rates, episode lengths and failure reasons per split, with each split's
/// intention transfer when `transfer_size` (the image's) is given.
pub fn summarise(results: &[SplitResult], transfer_size: Option<ImageSize>) -> Vec<SplitSummary> {
    results
        .iter()
        .map(|r| {
            let mut failures: Vec<(String, usize)> = Vec::new();
            for reason in r.episodes.iter().filter_map(|e| e.failure.as_ref()) {
                match failures.iter_mut().find(|(f, _)| f == reason) {
                    Some((_, n)) => *n += 1,
                    None => failures.push((reason.clone(), 1)),
                }
            }
            let grasps = r.episodes.iter().filter(|e| e.grasped_target).count();
            let approaches: Vec<f64> = r
                .episodes
                .iter()
                .map(|e| 100.0 * e.closest_approach_m)
                .collect();
            SplitSummary {
                split: r.split.name().to_string(),
                success: Rate::wilson(r.successes, r.trials()),
                grasp: Rate::wilson(grasps, r.trials()),
                median_closest_approach_cm: median(approaches).unwrap_or(f64::NAN),
                mean_steps: r.episodes.iter().map(|e| e.steps as f64).sum::<f64>()
                    / r.trials().max(1) as f64,
                failures,
                transfer: transfer_size.and_then(|size| transfer(std::slice::from_ref(r), size)),
            }
        })
        .collect()
}

/// Intention transfer over the first query of every episode (`None` when the policy
/// predicted no gaze, e.g. with CoT off).
pub fn transfer(results: &[SplitResult], size: ImageSize) -> Option<TransferSummary> {
    let scored: Vec<(f64, Option<LookedAt>)> = results
        .iter()
        .flat_map(|r| r.episodes.iter())
        .filter_map(|e| Some((e.intention.first()?, &e.first_frame)))
        .filter_map(|(record, layout)| {
            record.oracle.target.map(|t| {
                (
                    f64::from(gaze_error_percent(record.predicted, t, size)),
                    layout.looked_at(record.predicted),
                )
            })
        })
        .collect();
    if scored.is_empty() {
        return None;
    }
    let n = scored.len();
    let share =
        |what: LookedAt| scored.iter().filter(|(_, l)| *l == Some(what)).count() as f64 / n as f64;
    let looked_at = LookedAtShares {
        named_object: share(LookedAt::NamedObject),
        other_object: share(LookedAt::OtherObject),
        plate: share(LookedAt::Plate),
    };
    let errors: Vec<f64> = scored.iter().map(|(e, _)| *e).collect();
    Some(TransferSummary {
        episodes: n,
        mean_error_percent: errors.iter().sum::<f64>() / n as f64,
        within_10_percent: errors.iter().filter(|&&e| e <= 10.0).count() as f64 / n as f64,
        median_error_percent: median(errors)?,
        looked_at: Some(looked_at),
    })
}

/// The median of `values` (`None` when empty).
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}
