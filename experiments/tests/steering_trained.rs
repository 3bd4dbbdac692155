//! Steering on a trained checkpoint: a small model trained to act on GazeWorld's true
//! intention (`model.robot_intention = "oracle"`, 100 robot demonstrations; the
//! settings of experiments/configs/probes/steering_oracle_100demos.toml) and served
//! through `vlia serve`'s policy comes closer to an object when its intention is
//! steered there than when it is steered elsewhere, in unseen ID scenes.

mod common;

use vlia_serve::{ServeOptions, open};
use vlia_sim::scene::{Scene, Split};
use vlia_sim::steering::steer_scene;
use vlia_sim::world::GazeWorld;

const STEPS: usize = 1500;

#[test]
fn a_trained_expert_moves_toward_the_object_it_is_steered_to() {
    let dir = common::fresh_dir("steering");
    common::train(
        &dir,
        "steering",
        &format!(
            r#"
[run]
name = "steering"
output_dir = "{}"
[model]
preset = "tiny"
horizon = 16
robot_intention = "oracle"
intention_dropout = 0.1
[data]
human_fraction = 0.0
[train]
steps = {STEPS}
batch_size = 32
learning_rate = 1e-3
min_learning_rate = 1e-4
warmup_steps = 20
ema_decay = 0.99
checkpoint_every = {STEPS}
[world]
image_size = 64
human_on_task_clips = 2
human_wild_clips = 0
robot_demos = 100
"#,
            dir.display()
        ),
    );
    let checkpoint = dir.join(format!("steering/checkpoints/step_{STEPS:07}.safetensors"));

    let registry = vlia_embodiments::builtin_registry();
    let device = burn::prelude::Device::flex();
    let (mut policy, _, _) = open(
        &registry,
        &checkpoint,
        None,
        &device,
        &ServeOptions::default(),
    )
    .unwrap();
    let world = vlia_train::checkpoint::read_meta(&checkpoint)
        .unwrap()
        .config
        .world;
    let closed_loop = GazeWorld::closed_loop(&world);
    let mut renderer = GazeWorld::renderer(&world).unwrap();
    let (mut objects, mut closer) = (0, 0);
    let (mut steered_cm, mut elsewhere_cm) = (0.0, 0.0);
    for i in 0..30 {
        let scene = Scene::robot(1000 + i, Split::Id);
        for o in steer_scene(&scene, &mut policy, &mut renderer, &closed_loop, 150).unwrap() {
            objects += 1;
            closer += usize::from(o.steered_m < o.elsewhere_m);
            steered_cm += 100.0 * o.steered_m;
            elsewhere_cm += 100.0 * o.elsewhere_m;
        }
    }
    let share = closer as f64 / objects as f64;
    println!(
        "steered closer for {closer}/{objects} objects; mean closest approach {:.1} cm steered, {:.1} cm elsewhere",
        steered_cm / objects as f64,
        elsewhere_cm / objects as f64
    );
    // An intention-blind policy is closer half of the time (`pi0-like` measured 52/100):
    // require better than that at p < 0.01 (one-sided normal approximation).
    assert!(objects >= 40, "only {objects} objects were in view");
    let threshold = 0.5 + 2.33 * (0.25 / objects as f64).sqrt();
    assert!(
        share >= threshold,
        "steered closer for only {closer}/{objects} objects ({:.0}%, needs {:.0}%)",
        100.0 * share,
        100.0 * threshold
    );
}
