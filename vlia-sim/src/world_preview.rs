//! The contact sheet `vlia gen --preview` writes: what the data looks like.
//!
//! Row 1: the robot's view in each evaluation split, with the scripted expert's gripper
//! path (green) and the oracle intention, the instructed object (yellow cross).
//! Rows 2 and 3: on-task and in-the-wild human clips with the gaze label (red cross) and
//! the wrist trajectory of the clip (blue), drawn into the shown frame's camera.

use nalgebra::Point3;

use vlia_core::{GazePoint, Hand, Image, Result};

use crate::eval::ClosedLoopConfig;
use crate::human_demo::HumanClip;
use crate::preview::{contact_sheet, draw_cross, draw_polyline, upscale};
use crate::render::Renderer;
use crate::robot_demo::record_expert_episode;
use crate::scene::{Scene, Split};
use crate::world::PreparedClip;

const SCALE: u32 = 3;
const RED: [u8; 3] = [230, 30, 30];
const GREEN: [u8; 3] = [40, 220, 60];
const BLUE: [u8; 3] = [40, 90, 255];
const YELLOW: [u8; 3] = [255, 220, 0];

/// Points far outside the image (a hand right below the camera projects to thousands of
/// pixels away) would draw meaningless lines across the tile.
fn near_image(p: &GazePoint, renderer: &Renderer) -> bool {
    let size = renderer.intrinsics().size;
    let (w, h) = (size.width as f32, size.height as f32);
    p.x > -0.5 * w && p.x < 1.5 * w && p.y > -0.5 * h && p.y < 1.5 * h
}

fn scaled(p: GazePoint) -> GazePoint {
    GazePoint::new(p.x * SCALE as f32, p.y * SCALE as f32)
}

/// Share of an episode at which the shown frame is taken.
const SHOWN_AT: f64 = 0.4;

/// Builds the sheet: robot tiles for `splits` (scenes of `eval_seed`), then up to
/// `columns` clips of each human source.
pub fn world_preview(
    on_task: &[PreparedClip],
    wild: &[PreparedClip],
    eval_seed: u64,
    closed_loop: &ClosedLoopConfig,
    renderer: &mut Renderer,
) -> Result<Image> {
    let columns = Split::ALL.len();
    let mut tiles = Vec::new();
    for split in Split::ALL {
        let scene = Scene::robot(eval_seed, split);
        let demo = record_expert_episode(scene.clone(), closed_loop, renderer)?;
        let aloha = vlia_embodiments::aloha::Aloha::new(vlia_core::LayoutKind::ZeroPad);
        let shown = (demo.frames.len() as f64 * SHOWN_AT) as usize;
        let mut tile = upscale(&demo.render(shown, renderer, &aloha), SCALE);
        let camera_from_world = aloha.rig().world_from_camera.inverse();
        let hand = if scene.target_object().position.x < 0.0 {
            Hand::Left
        } else {
            Hand::Right
        };
        let path: Vec<GazePoint> = demo
            .frames
            .iter()
            .filter_map(|f| aloha.gripper_in_world(&f.state, hand).ok())
            .filter_map(|(pinch, _)| {
                renderer
                    .intrinsics()
                    .project(&(camera_from_world * Point3::from(pinch.translation.vector)))
            })
            .filter(|p| near_image(p, renderer))
            .map(scaled)
            .collect();
        draw_polyline(&mut tile, &path, GREEN);
        if let Some(target) = renderer
            .intrinsics()
            .project(&(camera_from_world * scene.target_object().position))
        {
            draw_cross(&mut tile, scaled(target), 6.0, YELLOW);
        }
        tiles.push(tile);
    }
    for clips in [on_task, wild] {
        for c in clips.iter().take(columns) {
            tiles.push(human_tile(&c.clip, renderer));
        }
        // Keep rows aligned when a source has fewer clips than columns.
        while tiles.len() % columns != 0 {
            tiles.push(Image::black(tiles[0].size()));
        }
    }
    contact_sheet(&tiles, columns)
}

fn human_tile(clip: &HumanClip, renderer: &mut Renderer) -> Image {
    let shown = (clip.frames.len() as f64 * SHOWN_AT) as usize;
    let mut tile = upscale(&clip.render(shown, renderer), SCALE);
    let camera_from_world = clip.frames[shown].world_from_camera.inverse();
    let path: Vec<GazePoint> = clip
        .frames
        .iter()
        .filter_map(|f| {
            renderer
                .intrinsics()
                .project(&(camera_from_world * f.hand.wrist_position))
        })
        .filter(|p| near_image(p, renderer))
        .map(scaled)
        .collect();
    draw_polyline(&mut tile, &path, BLUE);
    let gaze = clip.frames[shown].gaze;
    if gaze.valid {
        draw_cross(&mut tile, scaled(gaze.point), 6.0, RED);
    }
    tile
}
