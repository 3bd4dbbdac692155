//! The qualitative figure, like the paper's: held-out human frames with the predicted
//! gaze (green cross) and the recorded one (red), the predicted (green) and true (red)
//! wrist trajectories; then counterfactual pairs on robot scenes: the same image under
//! the original and the changed instruction, the predicted gaze in green and the named
//! object's position in red.

use std::path::Path;

use nalgebra::Point3;
use vlia_core::action_layout::wrist_position_range;
use vlia_core::{GazePoint, Hand, Image, LayoutKind};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::observe;
use vlia_sim::preview::{contact_sheet, draw_cross, draw_polyline, save_png, upscale};
use vlia_sim::sim::{RobotSim, SimConfig};
use vlia_sim::world::GazeWorld;

use crate::counterfactual::CounterfactualCase;
use crate::offline::FramePrediction;
use vlia_train::error::Result;

const SCALE: u32 = 4;
const GREEN: [u8; 3] = [40, 220, 60];
const RED: [u8; 3] = [235, 40, 40];

fn scaled(p: GazePoint) -> GazePoint {
    GazePoint::new(p.x * SCALE as f32, p.y * SCALE as f32)
}

/// Wrist positions of a chunk (camera frame of the clip's first frame) projected into
/// frame `t`'s image.
fn wrist_track(
    world: &GazeWorld,
    prediction: &FramePrediction,
    chunk: &[vlia_core::UnifiedVector],
) -> Result<Vec<GazePoint>> {
    let clip = &world.on_task[prediction.clip].clip;
    let renderer = GazeWorld::renderer(&world.config)?;
    let first = clip.frames[0].world_from_camera;
    let now = clip.frames[prediction.frame].world_from_camera;
    let hand = if prediction.sample.hand_masks[0].is_present(Hand::Left) {
        Hand::Left
    } else {
        Hand::Right
    };
    let r = wrist_position_range(hand);
    Ok(chunk
        .iter()
        .filter_map(|v| {
            let p = Point3::new(
                f64::from(v[r.start]),
                f64::from(v[r.start + 1]),
                f64::from(v[r.start + 2]),
            );
            renderer
                .intrinsics()
                .project(&(now.inverse() * (first * p)))
                .map(scaled)
        })
        .collect())
}

fn human_tile(world: &GazeWorld, p: &FramePrediction) -> Result<Image> {
    let mut image = upscale(&p.sample.image, SCALE);
    draw_polyline(&mut image, &wrist_track(world, p, &p.sample.actions)?, RED);
    draw_polyline(&mut image, &wrist_track(world, p, &p.actions)?, GREEN);
    if p.sample.gaze.valid {
        draw_cross(&mut image, scaled(p.sample.gaze.point), 8.0, RED);
    }
    if let Some(g) = p.gaze {
        draw_cross(&mut image, scaled(g), 8.0, GREEN);
    }
    Ok(image)
}

fn counterfactual_tiles(case: &CounterfactualCase, world: &GazeWorld) -> Result<[Image; 2]> {
    let mut renderer = GazeWorld::renderer(&world.config)?;
    let sim = RobotSim::new(
        case.original.clone(),
        Aloha::new(LayoutKind::ZeroPad),
        SimConfig::default(),
    );
    let base = upscale(&observe(&sim, &mut renderer, &[])?.image, SCALE);
    let mut tiles = [base.clone(), base];
    for (tile, (gaze, target)) in tiles.iter_mut().zip([
        (case.gaze_original, case.original.target),
        (case.gaze_changed, case.changed.target),
    ]) {
        if let Some(Some(t)) = case.objects.get(target) {
            draw_cross(tile, scaled(*t), 8.0, RED);
        }
        draw_cross(tile, scaled(gaze), 8.0, GREEN);
    }
    Ok(tiles)
}

/// Writes the figure: the first row(s) human frames, then counterfactual pairs.
pub fn write(
    path: &Path,
    world: &GazeWorld,
    predictions: &[FramePrediction],
    cases: &[CounterfactualCase],
) -> Result<()> {
    let mut tiles = Vec::new();
    // Frames spread over the clips, where the gaze label is valid.
    let valid: Vec<&FramePrediction> = predictions.iter().filter(|p| p.sample.gaze.valid).collect();
    for k in 0..4.min(valid.len()) {
        tiles.push(human_tile(world, valid[k * valid.len() / 4])?);
    }
    for case in cases.iter().take(2) {
        tiles.extend(counterfactual_tiles(case, world)?);
    }
    if tiles.is_empty() {
        return Ok(());
    }
    let sheet = contact_sheet(&tiles, 4)?;
    save_png(&sheet, path)?;
    Ok(())
}
