//! Frames of a rollout video, drawn from an [`EpisodeTrace`]: the head camera rendered
//! again at the video's size, with the predicted intention (yellow ring; the given one
//! white in oracle evaluation), the named object (cyan square), each gripper's path so
//! far (left magenta, right orange) and the chunk being executed as dots ahead of it, a
//! caption with the instruction and the outcome, and a timeline whose ticks are the steps
//! at which chunks were predicted.

use nalgebra::Point3;
use vlia_core::{GazePoint, Hand, Image, ImageSize, LayoutKind};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::EpisodeResult;
use vlia_sim::render::Renderer;
use vlia_sim::trace::EpisodeTrace;
use vlia_train::error::{Result, RunError};

use super::overlay::{self, Anchor};

/// Height of the strip under the image that holds the timeline.
const STRIP: u32 = 40;
/// Steps of gripper path drawn behind the grippers (3 s at 30 fps): the whole episode's
/// path covers the picture.
const TRAIL_STEPS: usize = 90;

/// One episode to draw, and what to call it.
pub struct Rollout<'a> {
    pub trace: &'a EpisodeTrace,
    pub result: &'a EpisodeResult,
    /// E.g. `ID, episode 1`.
    pub title: String,
}

/// Draws rollout frames at one size for one world.
pub struct FrameDrawer {
    renderer: Renderer,
    aloha: Aloha,
    /// The head camera's pose, inverted once: every overlay point is projected with it.
    camera_from_world: nalgebra::Isometry3<f64>,
    side: u32,
    /// Model-image pixels to video pixels (the camera's intrinsics scale with the side).
    gaze_scale: f32,
}

impl FrameDrawer {
    /// Frames of `side` pixels (even) for a world rendered at `world_side` with `fov_deg`.
    pub fn new(side: u32, world_side: u32, fov_deg: f64) -> Result<Self> {
        if !side.is_multiple_of(2) {
            return Err(RunError::Invalid(format!(
                "eval.video_size must be even (H.264 frames), got {side}"
            )));
        }
        let aloha = Aloha::new(LayoutKind::ZeroPad);
        Ok(FrameDrawer {
            renderer: Renderer::new(ImageSize::new(side, side)?, fov_deg)?,
            camera_from_world: aloha.rig().world_from_camera.inverse(),
            aloha,
            side,
            gaze_scale: side as f32 / world_side as f32,
        })
    }

    /// The size of one episode's frames.
    pub fn frame_size(&self) -> ImageSize {
        ImageSize {
            width: self.side,
            height: self.side + STRIP,
        }
    }

    /// Where a predicted or given gaze (model-image pixels) lands in the frame.
    pub fn gaze_in_frame(&self, gaze: GazePoint) -> GazePoint {
        GazePoint::new(gaze.x * self.gaze_scale, gaze.y * self.gaze_scale)
    }

    fn project(&self, p: Point3<f64>) -> Option<GazePoint> {
        self.renderer
            .intrinsics()
            .project(&(self.camera_from_world * p))
    }

    /// The pinch points a chunk's joint targets would put each gripper at.
    fn planned_pinches(&self, actions: &[Vec<f32>]) -> Vec<[Option<GazePoint>; 2]> {
        actions
            .iter()
            .map(|a| {
                [Hand::Left, Hand::Right].map(|hand| {
                    let (pose, _) = self.aloha.gripper_in_world(a, hand).ok()?;
                    self.project(Point3::from(pose.translation.vector))
                })
            })
            .collect()
    }

    /// Frame `step` of `rollout`.
    pub fn frame(&mut self, rollout: &Rollout<'_>, step: usize) -> Result<Image> {
        let trace = rollout.trace;
        let last = trace.steps.len().saturating_sub(1);
        let now = &trace.steps[step.min(last)];
        let stage = trace.scene.stage();
        let camera = self.aloha.rig().world_from_camera;
        let picture = self.renderer.render(&stage, &now.bodies, &camera);
        let mut frame = Image::black(self.frame_size());
        let width = 3 * self.side as usize;
        frame.data_mut()[..width * self.side as usize].copy_from_slice(picture.data());
        let s = self.side as f32;

        // The paths so far, then the chunk being executed ahead of them.
        for (arm, colour) in [(0, overlay::LEFT_ARM), (1, overlay::RIGHT_ARM)] {
            let now = step.min(last);
            let path: Vec<GazePoint> = trace.steps[now.saturating_sub(TRAIL_STEPS)..=now]
                .iter()
                .filter_map(|t| self.project(t.pinch[arm]))
                .collect();
            vlia_sim::preview::draw_polyline(&mut frame, &path, colour);
        }
        let query = trace.query_at(step);
        if let Some(q) = query {
            for pinches in self.planned_pinches(&q.actions) {
                for (p, colour) in pinches.iter().zip([overlay::LEFT_ARM, overlay::RIGHT_ARM]) {
                    if let Some(p) = p {
                        overlay::fill_rect(
                            &mut frame,
                            (p.x.max(0.0) as u32, p.y.max(0.0) as u32),
                            (
                                p.x.max(0.0) as u32 + 2,
                                (p.y.max(0.0) as u32 + 2).min(self.side),
                            ),
                            colour,
                            0.8,
                        );
                    }
                }
            }
        }
        if let Some(t) = self.project(now.target) {
            overlay::draw_square(&mut frame, t, s / 22.0, overlay::NAMED_OBJECT);
        }
        if let Some(q) = query {
            if let Some(g) = q.given_intention {
                overlay::draw_ring(
                    &mut frame,
                    self.gaze_in_frame(g),
                    s / 26.0,
                    overlay::GIVEN_INTENTION,
                );
            }
            if let Some(g) = q.gaze {
                overlay::draw_ring(
                    &mut frame,
                    self.gaze_in_frame(g),
                    s / 26.0,
                    overlay::INTENTION,
                );
            }
        }

        // Caption: instruction and title over the top; the outcome in the strip's corner.
        let text_px = (self.side / 18).max(10);
        overlay::fill_rect(
            &mut frame,
            (0, 0),
            (self.side, 2 * text_px + 8),
            [0, 0, 0],
            0.55,
        );
        overlay::draw_text(
            &mut frame,
            &trace.scene.instruction,
            (4, 3),
            text_px,
            overlay::TEXT,
            Anchor::TopLeft,
        )?;
        overlay::draw_text(
            &mut frame,
            &rollout.title,
            (4, text_px as i32 + 5),
            text_px,
            overlay::TEXT,
            Anchor::TopLeft,
        )?;
        let (outcome, colour) = match (&rollout.result.success, &rollout.result.failure) {
            (true, _) => (
                format!("success, step {}", rollout.result.steps),
                overlay::SUCCESS,
            ),
            (false, Some(reason)) => (format!("failed: {reason}"), overlay::FAILURE),
            (false, None) => ("failed".to_string(), overlay::FAILURE),
        };

        // Timeline: a tick per predicted chunk, the current step in red.
        let y0 = self.side + 6;
        let total = last.max(1) as f32;
        let x_of = |k: usize| 4.0 + (s - 8.0) * k as f32 / total;
        overlay::fill_rect(
            &mut frame,
            (4, y0 + 5),
            (self.side - 4, y0 + 7),
            [110, 110, 110],
            1.0,
        );
        for q in &trace.queries {
            overlay::draw_tick(
                &mut frame,
                x_of(q.step),
                (y0 + 1) as f32,
                (y0 + 11) as f32,
                overlay::TEXT,
            );
        }
        let x = x_of(step.min(last));
        overlay::fill_rect(
            &mut frame,
            (x.max(1.0) as u32 - 1, y0),
            (x as u32 + 2, y0 + 13),
            overlay::FAILURE,
            1.0,
        );
        overlay::draw_text(
            &mut frame,
            &format!("step {} / {}", step.min(last), last),
            (4, (y0 + 15) as i32),
            text_px.min(STRIP - 18),
            overlay::TEXT,
            Anchor::TopLeft,
        )?;
        overlay::draw_text(
            &mut frame,
            &outcome,
            (self.side as i32 - 4, (y0 + 15) as i32),
            text_px.min(STRIP - 18),
            colour,
            Anchor::TopRight,
        )?;
        Ok(frame)
    }

    /// Frames of `left` and `right` side by side, a 4-pixel gap between; the shorter
    /// episode holds its last frame.
    pub fn pair_frame(
        &mut self,
        left: &Rollout<'_>,
        right: &Rollout<'_>,
        step: usize,
    ) -> Result<Image> {
        let a = self.frame(left, step)?;
        let b = self.frame(right, step)?;
        let size = self.pair_size();
        let mut out = Image::black(size);
        let (w, h) = (self.side as usize, self.frame_size().height as usize);
        let ow = size.width as usize;
        for y in 0..h {
            out.data_mut()[3 * y * ow..3 * (y * ow + w)]
                .copy_from_slice(&a.data()[3 * y * w..3 * (y + 1) * w]);
            let start = 3 * (y * ow + w + 4);
            out.data_mut()[start..start + 3 * w]
                .copy_from_slice(&b.data()[3 * y * w..3 * (y + 1) * w]);
        }
        Ok(out)
    }

    /// The size of a side-by-side pair's frames.
    pub fn pair_size(&self) -> ImageSize {
        ImageSize {
            width: 2 * self.side + 4,
            height: self.side + STRIP,
        }
    }
}
