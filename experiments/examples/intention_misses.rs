//! Diagnostic: where the first predicted intention lands on the test scenes of the ID and
//! OOD-position splits, by where the instructed object stands (the robot demonstrations'
//! region, nearer to the camera, farther to a side): what the first gaze looks at (the
//! named object, another object or the plate), the object's distance from the head
//! camera, and its distance in the image from the plate and from the image border.
//! Then the same by the named object's distance from the image border on human frames:
//! how many of the training clips' intention frames show the object that near the border,
//! and what the model looks at on held-out clips' intention frames there. It separates
//! "human data never shows a target there" from "it does, but the robot frame is read
//! differently".
//!
//! `cargo run --release -p experiments --example intention_misses -- CHECKPOINT [HELD_OUT_CLIPS]`

use std::path::Path;

use burn::prelude::Device;
use nalgebra::Point3;
use vlia_core::gaze::gaze_error_percent;
use vlia_core::{GazePoint, Hand, ImageSize, LayoutKind, Policy};
use vlia_embodiments::aloha::Aloha;
use vlia_eval::closed_loop::median;
use vlia_eval::offline::{held_out_world, predict};
use vlia_sim::bodies::scene_bodies;
use vlia_sim::eval::{FirstFrameLayout, LookedAt, observe};
use vlia_sim::human_demo::ClipPhase;
use vlia_sim::scene::{Audience, Placement, Scene, Split};
use vlia_sim::sim::RobotSim;
use vlia_sim::world::{GazeWorld, human_clip, human_demo_config};
use vlia_train::TrainedPolicy;

/// One test scene's first frame.
struct FirstGaze {
    looked_at: Option<LookedAt>,
    /// What the first gaze looks at when the frame is rendered without the robot's arms
    /// (a diagnostic: is it the arms in view that turn the gaze?).
    looked_at_without_arms: Option<LookedAt>,
    placement: Placement,
    /// The instructed object's distance from the head camera, metres.
    camera_distance_m: f64,
    /// Pixels between the object's projection and the plate's.
    object_to_plate_px: f64,
    /// The object's pixel distance from the nearest image border (negative outside).
    object_to_border_px: f64,
    /// Pixels between the object's projection and the nearer gripper's pinch point: in
    /// a human clip an object that close to the hand is already held.
    object_to_gripper_px: f64,
}

fn main() -> Result<(), String> {
    let Some(checkpoint) = std::env::args().nth(1) else {
        return Err("usage: intention_misses CHECKPOINT [HELD_OUT_CLIPS]".into());
    };
    let held_out_clips = match std::env::args().nth(2) {
        Some(n) => n
            .parse::<usize>()
            .map_err(|e| format!("HELD_OUT_CLIPS = {n}: {e}"))?,
        None => 200,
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
            let mut without_arms = observation.clone();
            without_arms.image = renderer.render(
                &scene.stage(),
                &scene_bodies(&scene, sim.object_positions()),
                &sim.aloha().rig().world_from_camera,
            );
            policy.reset();
            let gaze_without_arms = policy
                .infer(&without_arms)
                .map_err(|e| e.to_string())?
                .gaze
                .ok_or("the policy predicted no gaze on a robot frame")?;
            let target = sim.object_positions()[layout.target];
            let eye = sim.aloha().rig().world_from_camera.translation.vector;
            let object = layout.objects[layout.target];
            let object_to_plate_px = match (object, layout.plate) {
                (Some(o), Some(p)) => f64::from(o.distance(p)),
                _ => f64::NAN,
            };
            let camera_from_world = sim.aloha().rig().world_from_camera.inverse();
            let mut object_to_gripper_px = f64::INFINITY;
            for hand in Hand::BOTH {
                let (pinch, _) = sim
                    .aloha()
                    .gripper_in_world(sim.state(), hand)
                    .map_err(|e| e.to_string())?;
                let pixel = renderer
                    .intrinsics()
                    .project(&(camera_from_world * Point3::from(pinch.translation.vector)));
                if let (Some(o), Some(g)) = (object, pixel) {
                    object_to_gripper_px = object_to_gripper_px.min(f64::from(o.distance(g)));
                }
            }
            gazes.push(FirstGaze {
                looked_at: layout.looked_at(gaze),
                looked_at_without_arms: layout.looked_at(gaze_without_arms),
                placement: scene.target_placement(),
                camera_distance_m: (target.coords - eye).norm(),
                object_to_plate_px,
                object_to_border_px: object
                    .map_or(f64::NAN, |o| to_border_px(o, config.world.image_size)),
                object_to_gripper_px,
            });
        }
        report(split, &gazes);
    }
    human_frames(&trained, held_out_clips)
}

/// The smallest of `f` over `gazes`.
fn least(gazes: &[&FirstGaze], f: impl Fn(&FirstGaze) -> f64) -> f64 {
    gazes.iter().map(|g| f(g)).fold(f64::INFINITY, f64::min)
}

/// Pixels from `p` to the nearest border of a `size`-pixel square image (negative outside).
fn to_border_px(p: GazePoint, size: u32) -> f64 {
    let size = f64::from(size);
    let (x, y) = (f64::from(p.x), f64::from(p.y));
    x.min(y).min(size - x).min(size - y)
}

/// Bands of the named object's distance from the image border, px: the OOD-position side
/// objects stand 8 px from it on average, no ID robot scene's nearer than 15.
const BANDS: [(f64, f64); 3] = [(f64::NEG_INFINITY, 8.0), (8.0, 15.0), (15.0, f64::INFINITY)];

fn band_name((lo, hi): (f64, f64)) -> String {
    match (lo.is_finite(), hi.is_finite()) {
        (false, _) => format!("under {hi} px"),
        (_, false) => format!("{lo} px or more"),
        _ => format!("{lo}-{hi} px"),
    }
}

/// Intention frames of human clips by the named object's distance from the image border:
/// how the training clips cover each band, and what the model looks at on held-out ones.
fn human_frames(trained: &TrainedPolicy, held_out_clips: usize) -> Result<(), String> {
    let config = &trained.setup.config;
    let world = &config.world;
    let size = world.image_size;
    let camera = *GazeWorld::renderer(world)
        .map_err(|e| e.to_string())?
        .intrinsics();
    let demo_config = human_demo_config(world);
    println!("\nhuman intention frames (eyes on the named object, hand not yet moving)");
    println!(
        "| named object to the image border | training on-task frames | training in-the-wild frames |"
    );
    println!("|---|---|---|");
    let mut coverage = [[0usize; 2]; BANDS.len()];
    for (column, (audience, clips)) in [
        (Audience::HumanOnTask, world.human_on_task_clips),
        (Audience::HumanWild, world.human_wild_clips),
    ]
    .into_iter()
    .enumerate()
    {
        for i in 0..clips {
            let clip =
                human_clip(world, audience, i, &camera, &demo_config).map_err(|e| e.to_string())?;
            for t in (0..clip.frames.len()).filter(|&t| clip.phase(t) == ClipPhase::Intention) {
                if let Some(p) = clip.named_object_pixel(t, &camera) {
                    coverage[band_of(to_border_px(p, size))][column] += 1;
                }
            }
        }
    }
    let totals = [0, 1].map(|c| coverage.iter().map(|b| b[c]).sum::<usize>().max(1));
    for (band, counts) in BANDS.iter().zip(&coverage) {
        let cell = |c: usize| {
            format!(
                "{} ({:.1}%)",
                counts[c],
                100.0 * counts[c] as f64 / totals[c] as f64
            )
        };
        println!("| {} | {} | {} |", band_name(*band), cell(0), cell(1));
    }

    let mut setup = trained.setup.clone();
    setup.config.eval.held_out_clips = held_out_clips;
    let mut held_out = held_out_world(&setup).map_err(|e| e.to_string())?;
    let predictions = predict(
        &setup,
        &trained.model,
        &trained.stats,
        &mut held_out,
        true,
        &trained.device,
    )
    .map_err(|e| e.to_string())?;
    println!(
        "\n{held_out_clips} held-out on-task clips, their intention frames (every 4th frame): what the predicted gaze looks at"
    );
    println!(
        "| named object to the image border | frames | on the named object | on another object | on the plate | median error, % of the diagonal |"
    );
    println!("|---|---|---|---|---|---|");
    let image = ImageSize::new(size, size).map_err(|e| e.to_string())?;
    for (b, band) in BANDS.iter().enumerate() {
        let mut looked = [0usize; 3];
        let mut errors = Vec::new();
        for p in predictions.iter().filter(|p| {
            p.phase == ClipPhase::Intention
                && p.sample.gaze.valid
                && p.candidates[p.named_object].is_some_and(|o| band_of(to_border_px(o, size)) == b)
        }) {
            let Some(gaze) = p.gaze else {
                return Err("the model predicted no gaze on a human frame".into());
            };
            let (plate, objects) = p
                .candidates
                .split_last()
                .ok_or("a held-out frame has no candidates")?;
            let layout = FirstFrameLayout {
                objects: objects.to_vec(),
                target: p.named_object,
                plate: *plate,
            };
            match layout.looked_at(gaze) {
                Some(LookedAt::NamedObject) => looked[0] += 1,
                Some(LookedAt::OtherObject) => looked[1] += 1,
                Some(LookedAt::Plate) => looked[2] += 1,
                None => {}
            }
            errors.push(f64::from(gaze_error_percent(
                gaze,
                p.sample.gaze.point,
                image,
            )));
        }
        let frames = errors.len();
        let median = median(errors).map_or("n/a".to_string(), |m| format!("{m:.1}%"));
        println!(
            "| {} | {frames} | {} | {} | {} | {median} |",
            band_name(*band),
            looked[0],
            looked[1],
            looked[2],
        );
    }
    Ok(())
}

fn band_of(border_px: f64) -> usize {
    BANDS
        .iter()
        .position(|&(lo, hi)| border_px >= lo && border_px < hi)
        .unwrap_or(BANDS.len() - 1)
}

/// Per split and placement of the object: what the first gaze looks at, and where the
/// object is.
fn report(split: Split, gazes: &[FirstGaze]) {
    println!("\n{} ({} scenes)", split.name(), gazes.len());
    println!(
        "| object placement | scenes | first gaze on the named object | on another object | on the plate | object's distance from the camera, m | object to plate, px | object to the image border, px (min) | object to the nearer gripper, px (min) | arms hidden: on the named object / another / the plate |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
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
        let count_without_arms = |kind| {
            these
                .iter()
                .filter(|g| g.looked_at_without_arms == Some(kind))
                .count()
        };
        let mean = |f: &dyn Fn(&FirstGaze) -> f64| these.iter().map(|g| f(g)).sum::<f64>() / n;
        println!(
            "| {placement:?} | {} | {} | {} | {} | {:.2} | {:.1} | {:.1} ({:.1}) | {:.1} ({:.1}) | {} / {} / {} |",
            these.len(),
            count(LookedAt::NamedObject),
            count(LookedAt::OtherObject),
            count(LookedAt::Plate),
            mean(&|g| g.camera_distance_m),
            mean(&|g| g.object_to_plate_px),
            mean(&|g| g.object_to_border_px),
            least(&these, |g| g.object_to_border_px),
            mean(&|g| g.object_to_gripper_px),
            least(&these, |g| g.object_to_gripper_px),
            count_without_arms(LookedAt::NamedObject),
            count_without_arms(LookedAt::OtherObject),
            count_without_arms(LookedAt::Plate),
        );
    }
}
