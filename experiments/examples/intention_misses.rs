//! Diagnostic: where the first predicted intention lands on the test scenes of the ID and
//! OOD-position splits, by where the instructed object stands (the robot demonstrations'
//! region, nearer to the camera, farther to a side): what the first gaze looks at (the
//! named object, another object or the plate), the object's distance from the head
//! camera, and its distance in the image from the plate and from the image border.
//!
//! `cargo run --release -p experiments --example intention_misses -- CHECKPOINT`

use std::path::Path;

use burn::prelude::Device;
use vlia_core::{LayoutKind, Policy};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::{FirstFrameLayout, LookedAt, observe};
use vlia_sim::scene::{Placement, Scene, Split};
use vlia_sim::sim::RobotSim;
use vlia_sim::world::GazeWorld;
use vlia_train::TrainedPolicy;

/// One test scene's first frame.
struct FirstGaze {
    looked_at: Option<LookedAt>,
    placement: Placement,
    /// The instructed object's distance from the head camera, metres.
    camera_distance_m: f64,
    /// Pixels between the object's projection and the plate's.
    object_to_plate_px: f64,
    /// The object's pixel distance from the nearest image border (negative outside).
    object_to_border_px: f64,
}

fn main() -> Result<(), String> {
    let Some(checkpoint) = std::env::args().nth(1) else {
        return Err("usage: intention_misses CHECKPOINT".into());
    };
    let trained = TrainedPolicy::load(Path::new(&checkpoint), &Device::default())
        .map_err(|e| e.to_string())?;
    let config = &trained.setup.config;
    if !config.model.cot {
        return Err(format!(
            "{checkpoint}: the checkpoint predicts no intention (model.cot = false)"
        ));
    }
    let closed_loop = GazeWorld::closed_loop(&config.world);
    let mut renderer = GazeWorld::renderer(&config.world).map_err(|e| e.to_string())?;
    let mut policy = trained.policy(true, config.eval.seed);
    for (split, trials) in [
        (Split::Id, config.eval.trials_id),
        (Split::OodPosition, config.eval.trials_ood),
    ] {
        let mut gazes = Vec::new();
        for i in 0..trials as u64 {
            let scene = Scene::robot(config.eval.seed + i, split);
            let sim = RobotSim::new(
                scene.clone(),
                Aloha::new(LayoutKind::ZeroPad),
                closed_loop.sim,
            );
            let observation =
                observe(&sim, &mut renderer, &closed_loop.cameras).map_err(|e| e.to_string())?;
            policy.reset();
            let output = policy.infer(&observation).map_err(|e| e.to_string())?;
            let gaze = output
                .gaze
                .ok_or("the policy predicted no gaze on a robot frame")?;
            let layout = FirstFrameLayout::of(&sim, &renderer);
            let target = sim.object_positions()[layout.target];
            let eye = sim.aloha().rig().world_from_camera.translation.vector;
            let object = layout.objects[layout.target];
            let object_to_plate_px = match (object, layout.plate) {
                (Some(o), Some(p)) => f64::from(o.distance(p)),
                _ => f64::NAN,
            };
            gazes.push(FirstGaze {
                looked_at: layout.looked_at(gaze),
                placement: scene.target_placement(),
                camera_distance_m: (target.coords - eye).norm(),
                object_to_plate_px,
                object_to_border_px: object.map_or(f64::NAN, |o| {
                    let size = f64::from(config.world.image_size);
                    let (x, y) = (f64::from(o.x), f64::from(o.y));
                    x.min(y).min(size - x).min(size - y)
                }),
            });
        }
        report(split, &gazes);
    }
    Ok(())
}

/// Per split and placement of the object: what the first gaze looks at, and where the
/// object is.
fn report(split: Split, gazes: &[FirstGaze]) {
    println!("\n{} ({} scenes)", split.name(), gazes.len());
    println!(
        "| object placement | scenes | first gaze on the named object | on another object | on the plate | object's distance from the camera, m | object to plate, px | object to the image border, px (min) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for placement in [
        Placement::RobotRange,
        Placement::NearCamera,
        Placement::Side,
        Placement::HumanRange,
    ] {
        let these: Vec<&FirstGaze> = gazes.iter().filter(|g| g.placement == placement).collect();
        if these.is_empty() {
            continue;
        }
        let n = these.len() as f64;
        let count = |kind| these.iter().filter(|g| g.looked_at == Some(kind)).count();
        let mean = |f: &dyn Fn(&FirstGaze) -> f64| these.iter().map(|g| f(g)).sum::<f64>() / n;
        println!(
            "| {placement:?} | {} | {} | {} | {} | {:.2} | {:.1} | {:.1} ({:.1}) |",
            these.len(),
            count(LookedAt::NamedObject),
            count(LookedAt::OtherObject),
            count(LookedAt::Plate),
            mean(&|g| g.camera_distance_m),
            mean(&|g| g.object_to_plate_px),
            mean(&|g| g.object_to_border_px),
            these
                .iter()
                .map(|g| g.object_to_border_px)
                .fold(f64::INFINITY, f64::min),
        );
    }
}
