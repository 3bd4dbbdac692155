//! Counterfactual instruction following: on robot scenes with several objects, change
//! only the instruction (same image, same state) and check whether the predicted gaze
//! moves onto the newly named object, i.e. whether that object's projection is now the
//! nearest one to the predicted gaze.

use burn::prelude::*;
use serde::{Deserialize, Serialize};
use vlia_core::gaze::nearest_candidate;
use vlia_core::normalization::DatasetStats;
use vlia_core::{GazePoint, LayoutKind, Policy};
use vlia_embodiments::aloha::Aloha;
use vlia_heads::vlia::Vlia;
use vlia_sim::eval::{observe, oracle_intention};
use vlia_sim::render::Renderer;
use vlia_sim::scene::{Scene, Split};
use vlia_sim::sim::{RobotSim, SimConfig};
use vlia_sim::world::GazeWorld;
use vlia_sim::wrist_camera::WristCamera;

use crate::interval::Rate;
use vlia_train::error::{Result, RunError};
use vlia_train::run_setup::RunSetup;
use vlia_train::trained_policy::make_policy;

/// Counterfactual scenes use seeds from here above `eval.seed`.
const SEED_OFFSET: u64 = 1 << 21;

/// One scene of the test.
#[derive(Clone, Debug, PartialEq)]
pub struct CounterfactualCase {
    pub original: Scene,
    pub changed: Scene,
    /// Predicted gaze with the original and with the changed instruction.
    pub gaze_original: GazePoint,
    pub gaze_changed: GazePoint,
    /// Projected positions of every object (index = scene object).
    pub objects: Vec<Option<GazePoint>>,
    pub followed: bool,
}

/// The share of scenes whose gaze followed the changed instruction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CounterfactualSummary {
    pub followed: Rate,
    /// Share where the original instruction's gaze was already on its own object.
    pub original_on_target: Rate,
    /// The rate a gaze landing on a random object would reach (mean of 1 / objects).
    pub chance: f64,
}

fn projections(scene: &Scene, renderer: &Renderer) -> Vec<Option<GazePoint>> {
    (0..scene.objects.len())
        .map(|k| {
            let s = scene.with_target(k).expect("k is an object index");
            let sim = RobotSim::new(s, Aloha::new(LayoutKind::ZeroPad), SimConfig::default());
            oracle_intention(&sim, renderer).target
        })
        .collect()
}

fn predict_gaze(
    policy: &mut dyn Policy,
    scene: &Scene,
    renderer: &mut Renderer,
    cameras: &[WristCamera],
) -> Result<GazePoint> {
    let sim = RobotSim::new(
        scene.clone(),
        Aloha::new(LayoutKind::ZeroPad),
        SimConfig::default(),
    );
    let observation = observe(&sim, renderer, cameras)?;
    let output = policy
        .infer(&observation)
        .map_err(|e| RunError::Invalid(format!("the policy failed: {e}")))?;
    output.gaze.ok_or_else(|| {
        RunError::Invalid(
            "counterfactual following needs a policy that predicts gaze (CoT on)".into(),
        )
    })
}

/// The first `n` in-distribution scenes (from `eval.seed`'s counterfactual range) with at
/// least two objects, each with its changed twin: the instruction names the next object
/// after the target.
pub fn scene_pairs(setup: &RunSetup, n: usize) -> Vec<(Scene, Scene)> {
    let first = setup.config.eval.seed + SEED_OFFSET;
    // Bounded, in case a world never has two objects.
    (first..first + 20 * n as u64)
        .map(|seed| Scene::robot(seed, Split::Id))
        .filter(|s| s.objects.len() >= 2)
        .take(n)
        .map(|original| {
            let other = (original.target + 1) % original.objects.len();
            let changed = original
                .with_target(other)
                .expect("other is an object index");
            (original, changed)
        })
        .collect()
}

/// Runs the test on `eval.counterfactual_scenes` scene pairs ([`scene_pairs`]).
pub fn run(
    setup: &RunSetup,
    model: &Vlia,
    stats: &DatasetStats,
    device: &Device,
) -> Result<(CounterfactualSummary, Vec<CounterfactualCase>)> {
    let config = &setup.config;
    let mut renderer = GazeWorld::renderer(&config.world)?;
    let cameras = config.world.cameras.as_slice();
    let mut policy = make_policy(setup, model, stats, true, device, config.eval.seed);
    let mut cases = Vec::new();
    for (original, changed) in scene_pairs(setup, config.eval.counterfactual_scenes) {
        let objects = projections(&original, &renderer);
        let gaze_original = predict_gaze(&mut policy, &original, &mut renderer, cameras)?;
        let gaze_changed = predict_gaze(&mut policy, &changed, &mut renderer, cameras)?;
        cases.push(CounterfactualCase {
            followed: nearest_candidate(gaze_changed, &objects) == Some(changed.target),
            original,
            changed,
            gaze_original,
            gaze_changed,
            objects,
        });
    }
    let n = cases.len();
    let on_target = cases
        .iter()
        .filter(|c| nearest_candidate(c.gaze_original, &c.objects) == Some(c.original.target))
        .count();
    let summary = CounterfactualSummary {
        followed: Rate::wilson(cases.iter().filter(|c| c.followed).count(), n),
        original_on_target: Rate::wilson(on_target, n),
        chance: cases
            .iter()
            .map(|c| 1.0 / c.objects.len() as f64)
            .sum::<f64>()
            / n.max(1) as f64,
    };
    Ok((summary, cases))
}
