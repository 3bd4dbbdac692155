//! Intention steering on a trained checkpoint, through the same policy `vlia serve`
//! builds: in GazeWorld ID scenes, the intention is held on each object's pixel in turn
//! (the instruction unchanged), and the closest approach of a gripper to each object is
//! compared between "steered to it" and "steered elsewhere".
//!
//! `cargo run --release -p experiments --example steering_probe -- CHECKPOINT [SCENES] [STEPS]`

use vlia_serve::{ServeOptions, open};
use vlia_sim::scene::{Scene, Split};
use vlia_sim::steering::steer_scene;
use vlia_sim::world::GazeWorld;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(checkpoint) = args.first() else {
        return Err("usage: steering_probe CHECKPOINT [SCENES] [STEPS]".into());
    };
    let scenes: u64 = args
        .get(1)
        .map_or(Ok(10), |s| s.parse())
        .map_err(|e| format!("SCENES: {e}"))?;
    let steps: usize = args
        .get(2)
        .map_or(Ok(90), |s| s.parse())
        .map_err(|e| format!("STEPS: {e}"))?;
    let registry = vlia_embodiments::builtin_registry();
    let device = burn::prelude::Device::flex();
    let (mut policy, _, _) = open(
        &registry,
        checkpoint.as_ref(),
        None,
        &device,
        &ServeOptions::default(),
    )
    .map_err(|e| e.to_string())?;
    let config = vlia_train::checkpoint::read_meta(checkpoint.as_ref())
        .map_err(|e| e.to_string())?
        .config;
    let closed_loop = GazeWorld::closed_loop(&config.world);
    let mut renderer = GazeWorld::renderer(&config.world).map_err(|e| e.to_string())?;
    let (mut steered, mut elsewhere, mut closer) = (Vec::new(), Vec::new(), 0usize);
    for i in 0..scenes {
        let scene = Scene::robot(config.eval.seed + i, Split::Id);
        for o in steer_scene(&scene, &mut policy, &mut renderer, &closed_loop, steps)
            .map_err(|e| e.to_string())?
        {
            closer += usize::from(o.steered_m < o.elsewhere_m);
            steered.push(100.0 * o.steered_m);
            elsewhere.push(100.0 * o.elsewhere_m);
        }
    }
    let n = steered.len();
    println!(
        "{checkpoint}: {scenes} ID scenes, {n} objects, {steps} control steps each:\n\
         median closest approach to an object steered to it {:.1} cm, steered elsewhere {:.1} cm; \
         closer when steered to it for {closer}/{n} objects ({:.0}%)",
        median(steered),
        median(elsewhere),
        100.0 * closer as f64 / n.max(1) as f64
    );
    Ok(())
}
