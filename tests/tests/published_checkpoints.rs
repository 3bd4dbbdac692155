//! The checkpoints published under `docs/results/full/` (the full preset's `ours` and
//! `pi0-like`, their eval weights) still load, act like the policies they were, and run
//! GazeWorld's closed loop: a format change that orphaned them, or loaded their weights
//! into the wrong places, fails here rather than in a reader's re-evaluation.

use std::path::PathBuf;

use burn::prelude::Device;
use vlia_core::normalization::DatasetStats;
use vlia_core::{GazePoint, LayoutKind, Policy};
use vlia_embodiments::aloha::Aloha;
use vlia_eval::closed_loop::{median, run_traced};
use vlia_sim::eval::observe;
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::scene::{Scene, Split};
use vlia_sim::sim::RobotSim;
use vlia_sim::world::GazeWorld;
use vlia_train::TrainedPolicy;
use vlia_train::config::ExperimentConfig;

/// Test scenes of the ID split whose first frame is compared with the scripted expert.
const SCENES: u64 = 20;

/// The published checkpoint `name`, after checking that the config and statistics
/// published beside it (`<name>.toml`, `<name>.norm_stats.json`, for reading and for
/// `vlia eval --config`) are the ones stored in it.
fn load(name: &str) -> TrainedPolicy {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/results/full");
    let path = dir.join(format!("{name}.safetensors"));
    let trained = TrainedPolicy::load(&path, &Device::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let stats = DatasetStats::load(&dir.join(format!("{name}.norm_stats.json"))).unwrap();
    assert_eq!(stats, trained.stats, "{name}.norm_stats.json");
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig =
        vlia_core::load_config(&dir.join(format!("{name}.toml")), &registry).unwrap();
    assert_eq!(config, trained.setup.config, "{name}.toml");
    trained
}

/// What the policy does on the first frame of a test scene, beside the expert.
struct FirstFrame {
    /// Mean distance (native ALOHA units) of the policy's action chunk to the expert's.
    to_expert: f32,
    /// The same for holding still (the state repeated).
    still_to_expert: f32,
    /// Whether the policy predicted a gaze.
    predicted_gaze: bool,
    /// The predicted gaze and the instructed object's projection.
    gaze: Option<(GazePoint, GazePoint)>,
}

fn first_frames(trained: &TrainedPolicy) -> Vec<FirstFrame> {
    let config = &trained.setup.config;
    let closed_loop = GazeWorld::closed_loop(&config.world);
    let mut renderer = GazeWorld::renderer(&config.world).unwrap();
    let mut policy = trained.policy(config.model.cot, config.eval.seed);
    (0..SCENES)
        .map(|i| {
            let scene = Scene::robot(config.eval.seed + i, Split::Id);
            let sim = RobotSim::new(
                scene.clone(),
                Aloha::new(LayoutKind::ZeroPad),
                closed_loop.sim,
            );
            let observation = observe(&sim, &mut renderer, &closed_loop.cameras).unwrap();
            let expert =
                ScriptedExpert::plan(&scene, sim.aloha(), &closed_loop.sim, config.model.horizon)
                    .unwrap()
                    .infer(&observation)
                    .unwrap()
                    .actions;
            let output = policy.infer(&observation).unwrap();
            assert_eq!(output.actions.len(), expert.len());
            let to_expert = |chunk: &[Vec<f32>]| {
                let sum: f32 = chunk
                    .iter()
                    .zip(&expert)
                    .map(|(a, b)| a.iter().zip(b).map(|(u, v)| (u - v).powi(2)).sum::<f32>())
                    .map(f32::sqrt)
                    .sum();
                sum / expert.len() as f32
            };
            let oracle = vlia_sim::eval::oracle_intention(&sim, &renderer);
            FirstFrame {
                to_expert: to_expert(&output.actions),
                still_to_expert: to_expert(&vec![observation.state.clone(); expert.len()]),
                predicted_gaze: output.gaze.is_some(),
                gaze: output.gaze.zip(oracle.target),
            }
        })
        .collect()
}

/// The policy's first chunk is nearer to the expert's than holding still in at least a
/// quarter of the scenes. A trained policy's chunk either follows the expert (the right
/// arm: 0.02-0.2 away) or reaches with the other arm (about 0.9, beyond holding still's
/// 0.67); GazeWorld's random policy is 4-6 away in every scene. Measured on these
/// files: `ours` follows in 17 of 20 scenes, `pi0-like` in 10.
fn follows_the_expert(frames: &[FirstFrame]) {
    let followed = frames
        .iter()
        .filter(|f| f.to_expert < f.still_to_expert)
        .count();
    eprintln!(
        "first chunk nearer to the expert's than holding still: {followed} of {} scenes",
        frames.len()
    );
    assert!(
        4 * followed >= frames.len(),
        "the first chunk is nearer to the expert's than holding still in {followed} of {} scenes",
        frames.len()
    );
}

/// Two closed-loop episodes run to their end.
fn runs_closed_loop(trained: &TrainedPolicy) -> Vec<vlia_sim::eval::EpisodeResult> {
    let config = &trained.setup.config;
    let device = Device::default();
    (0..2)
        .map(|i| {
            let scene = Scene::robot(config.eval.seed + i, Split::Id);
            let e = run_traced(
                &trained.setup,
                &trained.model,
                &trained.stats,
                &scene,
                config.model.cot,
                config.eval.seed + i,
                &device,
            )
            .unwrap();
            assert!(e.steps > 0 && e.closest_approach_m.is_finite());
            e
        })
        .collect()
}

#[test]
fn published_ours_looks_at_the_named_object_and_acts() {
    let trained = load("ours");
    assert!(
        trained.setup.config.model.cot,
        "ours predicts its intention"
    );
    let frames = first_frames(&trained);
    follows_the_expert(&frames);
    // As the table's transfer column measures it: the gaze predicted on a robot frame
    // lies nearer to the instructed object than a centre guess, which never reads the
    // instruction.
    let size = trained.setup.config.world.image_size as f32;
    let centre = GazePoint::new(size / 2.0, size / 2.0);
    let distance = |a: GazePoint, b: GazePoint| f64::from((a.x - b.x).hypot(a.y - b.y));
    let pairs: Vec<(GazePoint, GazePoint)> = frames.iter().filter_map(|f| f.gaze).collect();
    assert_eq!(pairs.len(), frames.len(), "a gaze on every first frame");
    let predicted = median(pairs.iter().map(|&(p, t)| distance(p, t)).collect()).unwrap();
    let guessed = median(pairs.iter().map(|&(_, t)| distance(centre, t)).collect()).unwrap();
    eprintln!("median first-frame gaze error {predicted:.1} px, centre guess {guessed:.1} px");
    assert!(
        predicted < 0.5 * guessed,
        "median gaze error {predicted:.1} px against the centre guess's {guessed:.1} px"
    );
    assert!(
        runs_closed_loop(&trained)
            .iter()
            .all(|e| !e.intention.is_empty())
    );
}

#[test]
fn published_pi0_like_acts_without_an_intention() {
    let trained = load("pi0-like");
    assert!(!trained.setup.config.model.cot);
    let frames = first_frames(&trained);
    follows_the_expert(&frames);
    assert!(frames.iter().all(|f| !f.predicted_gaze));
    assert!(
        runs_closed_loop(&trained)
            .iter()
            .all(|e| e.intention.is_empty())
    );
}
