//! Human demonstrations: a hand reaches, grasps, carries and places (or lifts) the
//! instructed object while the eyes lead the hand, seen from a head camera that moves a
//! little. Gaze is generated as a raw eye-tracker stream (120 Hz, with fixation jitter,
//! saccades and blink dropouts) and then goes through the same filter and resampling as
//! real data (`vlia_core::gaze_filter`, `vlia_core::gaze_resample`).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use vlia_core::camera::{PinholeIntrinsics, look_at};
use vlia_core::frames::{SourceFrame, to_first_camera_frame};
use vlia_core::gaze_filter::{GazeFilterConfig, GazeSample, gaze_mask};
use vlia_core::gaze_resample::resample_gaze;
use vlia_core::{
    ActionMask, GazeLabel, GazePoint, Hand, HandMask, HandPose, Image, Result, Sample, UNIFIED_DIM,
    UnifiedVector,
};

use crate::bodies::{hand_bodies, knuckles, scene_bodies};
use crate::catalogue::PLATE_HEIGHT;
use crate::language::Task;
use crate::render::Renderer;
use crate::scene::{Audience, Scene, Split};

/// Knobs of human demonstrations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HumanDemoConfig {
    /// Video frame rate.
    pub fps: f64,
    /// Eye-tracker sampling rate.
    pub gaze_hz: f64,
    /// How long before the hand arrives the eyes fixate the target (and later the
    /// plate), seconds; drawn uniformly per clip.
    pub gaze_lead_s: (f64, f64),
    /// Amplitude of head motion, metres of eye translation.
    pub head_motion_m: f64,
    /// Blinks per second (each a ~100 ms low-confidence dropout).
    pub blink_rate_hz: f64,
    /// Fixation jitter, degrees.
    pub jitter_deg: f64,
}

impl Default for HumanDemoConfig {
    fn default() -> Self {
        HumanDemoConfig {
            fps: 30.0,
            gaze_hz: 120.0,
            gaze_lead_s: (0.3, 0.5),
            head_motion_m: 0.01,
            blink_rate_hz: 0.3,
            jitter_deg: 0.08,
        }
    }
}

/// One video frame of a clip, in the world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct HumanFrame {
    pub world_from_camera: Isometry3<f64>,
    pub hand: HandPose,
    pub object_positions: Vec<Point3<f64>>,
    /// Filtered, resampled gaze label in pixels of the clip's image size.
    pub gaze: GazeLabel,
}

/// A whole demonstration.
#[derive(Clone, Debug, PartialEq)]
pub struct HumanClip {
    pub scene: Scene,
    /// The acting hand (the other one is absent).
    pub hand: Hand,
    pub frames: Vec<HumanFrame>,
    /// When the hand reaches the object, and the plate (if the task places), seconds.
    pub hand_at_target_s: f64,
    pub hand_at_plate_s: Option<f64>,
    /// When the eyes start moving to the object, and to the plate, seconds.
    pub gaze_to_target_s: f64,
    pub gaze_to_plate_s: Option<f64>,
}

/// Grasp point in the wrist frame: under the palm, ahead of the wrist.
const GRASP_OFFSET: Vector3<f64> = Vector3::new(0.075, 0.0, -0.04);

/// Minimum-jerk interpolation weight for s in [0, 1].
fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Fingertips for a wrist pose and an aperture (1 open, 0 closed).
pub fn hand_pose(
    wrist: Point3<f64>,
    rotation: Rotation3<f64>,
    aperture: f64,
    hand: Hand,
) -> HandPose {
    let k = knuckles(hand);
    let side = if hand == Hand::Right { 1.0 } else { -1.0 };
    let curl = 0.25 + (1.0 - aperture) * 1.1;
    let mut fingertips = [Point3::origin(); 5];
    for (i, tip) in fingertips.iter_mut().enumerate() {
        let local = if i == 0 {
            let swing = 0.3 + (1.0 - aperture) * 0.8;
            k[0] + Vector3::new(0.045 * swing.cos(), -side * 0.03 * swing.sin(), -0.04)
        } else {
            k[i] + Vector3::new(0.07 * curl.cos(), 0.0, -0.07 * curl.sin())
        };
        *tip = wrist + rotation * local;
    }
    HandPose {
        wrist_position: wrist,
        wrist_rotation: rotation,
        fingertips,
    }
}

/// Orientation of a hand reaching forward and down, turned inwards a little.
fn reach_rotation(hand: Hand, rng: &mut StdRng) -> Rotation3<f64> {
    let side = if hand == Hand::Right { 1.0 } else { -1.0 };
    let yaw: f64 = side * rng.random_range(0.15..0.4);
    let pitch: f64 = rng.random_range(0.7..0.95);
    let x = Vector3::new(
        -yaw.sin() * pitch.cos(),
        yaw.cos() * pitch.cos(),
        -pitch.sin(),
    );
    let up = Vector3::z();
    let z = (up - x * up.dot(&x)).normalize();
    let y = z.cross(&x);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
}

/// A keyframe of the hand: time, wrist position, aperture.
#[derive(Clone, Copy)]
struct Key {
    t: f64,
    wrist: Point3<f64>,
    aperture: f64,
}

/// Generates the clip of `seed` for `audience` (on-task or in-the-wild), with gaze in
/// pixels of `camera`'s image size.
pub fn generate_clip(
    seed: u64,
    audience: Audience,
    camera: &PinholeIntrinsics,
    config: &HumanDemoConfig,
) -> Result<HumanClip> {
    let scene = Scene::sample(seed, Split::Id, audience);
    let mut rng = StdRng::seed_from_u64(seed ^ 0x00ba_5ed0_u64.rotate_left(17));
    let target = scene.target_object().position;
    let hand = if target.x > 0.03 || (target.x > -0.03 && rng.random_bool(0.5)) {
        Hand::Right
    } else {
        Hand::Left
    };
    let side = if hand == Hand::Right { 1.0 } else { -1.0 };
    let rotation = reach_rotation(hand, &mut rng);
    let grasp = |object: Point3<f64>| object - rotation * GRASP_OFFSET;

    // Keyframes of the wrist.
    let rest = Point3::new(
        side * rng.random_range(0.14..0.22),
        rng.random_range(-0.3..-0.22),
        rng.random_range(0.08..0.14),
    );
    let mut keys = vec![Key {
        t: 0.0,
        wrist: rest,
        aperture: 1.0,
    }];
    let mut t = rng.random_range(0.2..0.5);
    keys.push(Key {
        t,
        wrist: rest,
        aperture: 1.0,
    });
    let mut push = |keys: &mut Vec<Key>, dt: f64, wrist: Point3<f64>, aperture: f64| {
        t += dt;
        keys.push(Key { t, wrist, aperture });
        t
    };
    let above = Vector3::new(0.0, 0.0, 0.08);
    push(
        &mut keys,
        rng.random_range(0.6..0.9),
        grasp(target) + above,
        1.0,
    );
    let hand_at_target_s = push(&mut keys, rng.random_range(0.25..0.35), grasp(target), 1.0);
    let grasped_s = push(&mut keys, 0.2, grasp(target), 0.25);
    let lift = Vector3::new(0.0, 0.0, 0.12);
    let mut hand_at_plate_s = None;
    let mut released_s = None;
    let plate_centre = scene.plate
        + Vector3::new(
            0.0,
            0.0,
            PLATE_HEIGHT + scene.target_object().kind.shape.centre_height() + 0.004,
        );
    match scene.task {
        Task::PlaceOnPlate => {
            push(&mut keys, 0.3, grasp(target) + lift, 0.25);
            push(
                &mut keys,
                rng.random_range(0.6..0.9),
                grasp(plate_centre) + lift,
                0.25,
            );
            hand_at_plate_s = Some(push(&mut keys, 0.25, grasp(plate_centre), 0.25));
            released_s = Some(push(&mut keys, 0.2, grasp(plate_centre), 1.0));
            push(&mut keys, 0.4, grasp(plate_centre) + lift, 1.0);
        }
        Task::PickUp => {
            push(&mut keys, 0.4, grasp(target) + lift * 1.6, 0.25);
            push(&mut keys, 0.4, grasp(target) + lift * 1.6, 0.25);
        }
    }
    let duration = t;

    // Eyes: a first look somewhere on the table, then the target `lead` before the hand,
    // then the plate `lead` before the hand gets there.
    let lead = |rng: &mut StdRng| rng.random_range(config.gaze_lead_s.0..=config.gaze_lead_s.1);
    let gaze_to_target_s = (hand_at_target_s - lead(&mut rng)).max(0.05);
    let gaze_to_plate_s = hand_at_plate_s.map(|h| (h - lead(&mut rng)).max(grasped_s));
    let first_look = Point3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.05..0.15),
        0.0,
    );
    let mut fixations = vec![(0.0, first_look), (gaze_to_target_s, target)];
    if let Some(t) = gaze_to_plate_s {
        fixations.push((t, scene.plate));
    }

    // Head: a small smooth sway around a per-clip eye position.
    let eye = Point3::new(
        rng.random_range(-0.03..0.03),
        rng.random_range(-0.33..-0.27),
        rng.random_range(0.42..0.48),
    );
    let look = Point3::new(
        rng.random_range(-0.03..0.03),
        rng.random_range(0.02..0.08),
        0.0,
    );
    let phase: [f64; 3] = [
        rng.random_range(0.0..std::f64::consts::TAU),
        rng.random_range(0.0..std::f64::consts::TAU),
        rng.random_range(0.0..std::f64::consts::TAU),
    ];
    let head = |t: f64| -> Result<Isometry3<f64>> {
        let a = config.head_motion_m;
        let sway = Vector3::new(
            a * (1.7 * t + phase[0]).sin(),
            a * 0.5 * (1.1 * t + phase[1]).sin(),
            a * 0.7 * (2.3 * t + phase[2]).sin(),
        );
        look_at(eye + sway, look + sway * 0.5, Vector3::z())
    };

    // Raw eye-tracker stream.
    let n_gaze = (duration * config.gaze_hz).floor() as usize + 1;
    let saccade_s = 0.04;
    let mut blink_until = -1.0;
    let mut samples = Vec::with_capacity(n_gaze);
    for i in 0..n_gaze {
        let t = i as f64 / config.gaze_hz;
        let camera_from_world = head(t)?.inverse();
        let project = |p: Point3<f64>| camera.project(&(camera_from_world * p)).unwrap_or_default();
        let current = fixations
            .iter()
            .rposition(|(start, _)| *start <= t)
            .unwrap_or(0);
        let (start, point) = fixations[current];
        let mut gaze = project(point);
        if current > 0 && t - start < saccade_s {
            let from = project(fixations[current - 1].1);
            let s = ((t - start) / saccade_s) as f32;
            gaze = GazePoint::new(
                from.x + (gaze.x - from.x) * s,
                from.y + (gaze.y - from.y) * s,
            );
        }
        let jitter = camera.fx * config.jitter_deg.to_radians();
        gaze.x += (rng.random_range(-1.0..1.0) * jitter) as f32;
        gaze.y += (rng.random_range(-1.0..1.0) * jitter) as f32;
        if t > blink_until
            && rng.random_bool((config.blink_rate_hz / config.gaze_hz).clamp(0.0, 1.0))
        {
            blink_until = t + 0.1;
        }
        let confidence = if t <= blink_until {
            0.1
        } else {
            rng.random_range(0.85..1.0)
        };
        samples.push(GazeSample {
            t,
            point: gaze,
            confidence,
        });
    }
    let mask = gaze_mask(&samples, camera, &GazeFilterConfig::default())?;
    let n_frames = (duration * config.fps).floor() as usize + 1;
    let labels = resample_gaze(
        &samples,
        &mask,
        config.fps,
        0.0,
        n_frames,
        2.5 / config.gaze_hz,
    )?;

    // Frames.
    let mut frames = Vec::with_capacity(n_frames);
    for (k, gaze) in labels.into_iter().enumerate() {
        let t = k as f64 / config.fps;
        let (wrist, aperture) = interpolate(&keys, t);
        let pose = hand_pose(wrist, rotation, aperture, hand);
        let mut object_positions: Vec<Point3<f64>> =
            scene.objects.iter().map(|o| o.position).collect();
        let carried = t >= grasped_s && released_s.is_none_or(|r| t < r);
        if carried {
            object_positions[scene.target] = wrist + rotation * GRASP_OFFSET;
        } else if released_s.is_some_and(|r| t >= r) {
            object_positions[scene.target] = plate_centre - Vector3::new(0.0, 0.0, 0.004);
        }
        let gaze = if camera.size.contains(gaze.point) {
            gaze
        } else {
            GazeLabel::MISSING
        };
        frames.push(HumanFrame {
            world_from_camera: head(t)?,
            hand: pose,
            object_positions,
            gaze,
        });
    }
    Ok(HumanClip {
        scene,
        hand,
        frames,
        hand_at_target_s,
        hand_at_plate_s,
        gaze_to_target_s,
        gaze_to_plate_s,
    })
}

fn interpolate(keys: &[Key], t: f64) -> (Point3<f64>, f64) {
    let i = keys.iter().rposition(|k| k.t <= t).unwrap_or(0);
    let Some(next) = keys.get(i + 1) else {
        let last = keys[keys.len() - 1];
        return (last.wrist, last.aperture);
    };
    let k = keys[i];
    let s = min_jerk((t - k.t) / (next.t - k.t).max(1e-9));
    (
        k.wrist + (next.wrist - k.wrist) * s,
        k.aperture + (next.aperture - k.aperture) * s,
    )
}

impl HumanClip {
    /// The head-camera image of frame `t`.
    pub fn render(&self, t: usize, renderer: &mut Renderer) -> Image {
        let frame = &self.frames[t.min(self.frames.len() - 1)];
        let mut bodies = scene_bodies(&self.scene, &frame.object_positions);
        bodies.extend(hand_bodies(&frame.hand, self.hand));
        renderer.render(&self.scene.stage(), &bodies, &frame.world_from_camera)
    }

    /// Every frame's hands in the unified layout, in the camera frame of frame 0; the idle
    /// hand is absent (zeros).
    pub fn unified(&self) -> Result<Vec<UnifiedVector>> {
        let cameras: Vec<_> = self.frames.iter().map(|f| f.world_from_camera).collect();
        let hands: Vec<_> = self.frames.iter().map(|f| f.hand).collect();
        let aligned = to_first_camera_frame(&cameras, &hands, SourceFrame::World)?;
        Ok(aligned
            .iter()
            .map(|pose| {
                let mut v = [0.0; UNIFIED_DIM];
                pose.write(self.hand, &mut v);
                v
            })
            .collect())
    }

    /// Hand presence: only the acting hand.
    pub fn hand_mask(&self) -> HandMask {
        HandMask {
            left: self.hand == Hand::Left,
            right: self.hand == Hand::Right,
        }
    }

    /// The training sample at frame `t`: hands at `t` as the state, the hands of frames
    /// `t+1 ..= t+horizon` (the last one repeated past the end) as actions, the gaze label
    /// of `t`. `unified` is [`HumanClip::unified`], computed once per clip.
    pub fn sample(
        &self,
        t: usize,
        horizon: usize,
        unified: &[UnifiedVector],
        renderer: &mut Renderer,
    ) -> Result<Sample> {
        let last = self.frames.len() - 1;
        let t = t.min(last);
        Ok(Sample {
            image: self.render(t, renderer),
            instruction: self.scene.instruction.clone(),
            embodiment: vlia_embodiments::human_hands::NAME.to_string(),
            state: unified[t],
            actions: (1..=horizon).map(|k| unified[(t + k).min(last)]).collect(),
            action_mask: ActionMask::ALL,
            hand_masks: vec![self.hand_mask(); horizon],
            gaze: self.frames[t].gaze,
        })
    }
}
