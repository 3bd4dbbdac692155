//! `vlia eval --record`: the traced episodes as a Rerun recording, read back with Rerun's
//! own decoder (with the `rerun` feature); without it, a clear error saying how to build it.

use vlia_core::LayoutKind;
use vlia_embodiments::aloha::Aloha;
use vlia_eval::rollout_recording::record;
use vlia_eval::video::Rollouts;
use vlia_sim::config::WorldConfig;
use vlia_sim::eval::{SplitResult, run_episode};
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::scene::{Scene, Split};
use vlia_sim::world::GazeWorld;

fn one_traced_episode(world: &WorldConfig) -> Rollouts {
    let closed_loop = vlia_sim::eval::ClosedLoopConfig {
        max_steps: 40,
        ..GazeWorld::closed_loop(world)
    };
    let scene = Scene::robot(3, Split::Id);
    let mut policy = ScriptedExpert::plan(
        &scene,
        &Aloha::new(LayoutKind::ZeroPad),
        &closed_loop.sim,
        16,
    )
    .unwrap();
    let mut renderer = GazeWorld::renderer(world).unwrap();
    let episode = run_episode(&scene, &mut policy, &mut renderer, &closed_loop, true).unwrap();
    Rollouts {
        splits: vec![SplitResult {
            split: Split::Id,
            successes: usize::from(episode.success),
            episodes: vec![episode],
        }],
        counterfactual: Vec::new(),
    }
}

#[cfg(feature = "rerun")]
#[test]
fn a_recording_holds_every_step_of_the_episode() {
    let world = WorldConfig::default();
    let rollouts = one_traced_episode(&world);
    let steps = rollouts.splits[0].episodes[0].steps;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eval.rrd");
    record(&rollouts, &world, &path).unwrap();
    let summary = vlia_eval::recording::summary(&path).unwrap();
    let rows = |entity: &str| summary.entities.get(entity).copied().unwrap_or(0);
    assert_eq!(
        rows("/id_01/camera"),
        steps + 1,
        "{:?}",
        summary.entities.keys()
    );
    assert_eq!(rows("/id_01/camera/intention/oracle"), steps + 1);
    assert_eq!(rows("/id_01/state/left_waist"), steps + 1);
    assert_eq!(rows("/id_01/action/right_gripper"), steps);
    assert_eq!(rows("/id_01/instruction"), 1);
    assert_eq!(summary.steps, (0..=steps as i64).collect());
    // Only the finished file is left.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["eval.rrd"]);
}

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_feature_a_recording_says_how_to_get_one() {
    let world = WorldConfig::default();
    let rollouts = one_traced_episode(&world);
    let err = record(&rollouts, &world, std::path::Path::new("never.rrd"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("--features rerun"), "{err}");
    assert!(!std::path::Path::new("never.rrd").exists());
}
