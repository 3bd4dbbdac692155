//! `model.robot_intention = "oracle"`: robot training samples carry GazeWorld's true
//! intention as the expert's conditioning, never as a gaze label (robot data has none).

mod common;

use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::oracle_intention;
use vlia_sim::sim::{RobotSim, SimConfig};
use vlia_sim::world::GazeWorld;
use vlia_train::Phase;
use vlia_train::batches::TrainingData;

/// The training data of a robot-only run, and the world it draws from.
fn data(robot_intention: &str) -> (TrainingData, GazeWorld) {
    let text = format!(
        r#"
[run]
name = "oracle-conditioning"
[model]
preset = "tiny"
horizon = 8
robot_intention = "{robot_intention}"
[[embodiments]]
name = "human_hands"
[[embodiments]]
name = "aloha"
[data]
human_fraction = 0.0
[data.augment]
crop_scale = [0.9, 1.0]
max_rotation_deg = 5.0
brightness = [0.8, 1.2]
contrast = [0.8, 1.2]
saturation = [0.8, 1.2]
[train]
steps = 10
warmup_steps = 1
[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 0
robot_demos = 3
"#
    );
    let (setup, world, stats) = common::gazeworld_run(&text);
    let data = TrainingData::new(&setup, setup.sources(world.clone()), stats).unwrap();
    (data, world)
}

#[test]
fn robot_samples_are_conditioned_on_the_oracle_but_never_labelled() {
    let (mut oracle, world) = data("oracle");
    let batch = oracle
        .batch(Phase::Posttrain, 16, &mut StdRng::seed_from_u64(3))
        .unwrap();
    assert!(batch.embodiments.iter().all(|e| e == "aloha"));
    assert!(batch.gaze_mask.iter().all(|&m| m == 0.0), "no gaze labels");
    // The augmentation may push a point off the image (then it is dropped), rarely.
    let given = batch.given_intention.iter().filter(|g| g.is_some()).count();
    assert!(given >= 14, "{given} of 16 robot samples got the oracle");
    for g in batch.given_intention.iter().flatten() {
        assert!(batch.image_size.contains(*g), "{g:?}");
    }

    // At a demo's first frame the oracle is the instructed object's projection.
    let demo = &world.robot[0];
    let sim = RobotSim::new(
        demo.scene.clone(),
        Aloha::new(vlia_core::LayoutKind::ZeroPad),
        SimConfig::default(),
    );
    let renderer = GazeWorld::renderer(&world.config).unwrap();
    let expected = oracle_intention(&sim, &renderer).target.unwrap();
    let got = world.robot_oracle(0, 0).unwrap();
    assert!(got.distance(expected) < 1e-3, "{got:?} vs {expected:?}");
    // Once the object has left its spot, the eyes are on the plate.
    let last = demo.frames.len() - 1;
    let plate = renderer
        .intrinsics()
        .project(
            &(Aloha::new(vlia_core::LayoutKind::ZeroPad)
                .rig()
                .world_from_camera
                .inverse()
                * demo.scene.plate),
        )
        .unwrap();
    assert!(world.robot_oracle(0, last).unwrap().distance(plate) < 1e-3);

    let (mut predicted, _) = data("predicted");
    let batch = predicted
        .batch(Phase::Posttrain, 16, &mut StdRng::seed_from_u64(3))
        .unwrap();
    assert!(batch.given_intention.iter().all(|g| g.is_none()));
}
