//! Human demonstrations: a hand reaches, grasps, carries and places (or lifts) the
//! instructed object while the eyes lead the hand, seen from a head camera that moves a
//! little. Gaze is generated as a raw eye-tracker stream (120 Hz, with fixation jitter,
//! saccades and blink dropouts) and then goes through the same filter and resampling as
//! real data (`vlia_core::gaze_filter`, `vlia_core::gaze_resample`).
//!
//! The eyes follow the pattern measured in human object manipulation (Land, Mennie &
//! Rusted 1999; Land & Hayhoe 2001; Johansson et al. 2001):
//! - a short first look somewhere on the table (its labels are marked invalid: the eyes
//!   are not yet on the task);
//! - then the named object, while the hand still rests: the hand starts moving only
//!   `eye_hand_latency_s` later (Land et al. measured a 0.56 s mean lead of the first
//!   object-related fixation over manipulation), so these *intention frames* show an
//!   unmoved hand and a gaze that only the instruction can explain;
//! - the eyes stay on the object through the grasp and leave it at lift-off for the
//!   landing site (the plate), arriving there well before the object (Johansson et al.);
//! - in a pick-up there is no landing site: the eyes stay on the lifted object, following
//!   its current position, so no label points at empty space;
//! - a placing clip ends at the release, so "no hand in view" never pairs with "gaze on
//!   the plate" (which is what a robot's first frame would look like).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use vlia_core::action_chunk::ChunkSteps;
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
    /// Length of the first look at a random table point, seconds; drawn per clip. Its
    /// frames carry no intention and are marked gaze-invalid.
    pub first_look_s: (f64, f64),
    /// From the eyes' landing on the named object to the hand's movement onset, seconds;
    /// drawn per clip.
    pub eye_hand_latency_s: (f64, f64),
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
            first_look_s: (0.1, 0.2),
            eye_hand_latency_s: (0.4, 0.7),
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

impl HumanFrame {
    /// Where the hand holds an object: under the palm, ahead of the wrist (world frame).
    pub fn grasp_point(&self) -> Point3<f64> {
        self.hand.wrist_position + self.hand.wrist_rotation * GRASP_OFFSET
    }
}

/// The phases of a clip, in order. Held-out gaze error is reported per phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ClipPhase {
    /// The first look, before the eyes go to the task (labels invalid).
    FirstLook,
    /// The eyes are on the named object, the hand has not moved yet: only the
    /// instruction tells where the gaze is.
    Intention,
    /// From the hand's movement onset to lift-off.
    Reaching,
    /// From lift-off until the hand is over the plate (a pick-up: to the end).
    Carrying,
    /// Lowering onto the plate and releasing.
    Placing,
}

impl ClipPhase {
    pub const ALL: [ClipPhase; 5] = [
        ClipPhase::FirstLook,
        ClipPhase::Intention,
        ClipPhase::Reaching,
        ClipPhase::Carrying,
        ClipPhase::Placing,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ClipPhase::FirstLook => "first look",
            ClipPhase::Intention => "intention",
            ClipPhase::Reaching => "reaching",
            ClipPhase::Carrying => "carrying",
            ClipPhase::Placing => "placing",
        }
    }
}

/// When the events of a clip happen, seconds from its first frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipTimeline {
    /// The eyes leave the first look for the named object.
    pub gaze_to_target_s: f64,
    /// The hand starts moving.
    pub movement_onset_s: f64,
    /// The hand reaches the object.
    pub hand_at_target_s: f64,
    /// The grip is closed and the object starts to rise; the eyes leave for the plate.
    pub lift_off_s: f64,
    /// The hand is over the plate and starts lowering (placing tasks).
    pub placing_s: Option<f64>,
    /// The object touches the plate (placing tasks).
    pub hand_at_plate_s: Option<f64>,
}

/// A whole demonstration.
#[derive(Clone, Debug, PartialEq)]
pub struct HumanClip {
    pub scene: Scene,
    /// The acting hand (the other one is absent).
    pub hand: Hand,
    pub frames: Vec<HumanFrame>,
    pub timeline: ClipTimeline,
    /// Video frame rate of `frames`.
    pub fps: f64,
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
    generate_clip_in(
        Scene::sample(seed, Split::Id, audience),
        seed,
        camera,
        config,
    )
}

/// A clip of `scene` (its named object, its instruction); `seed` draws the hand, the
/// timing, the head and the eyes.
pub fn generate_clip_in(
    scene: Scene,
    seed: u64,
    camera: &PinholeIntrinsics,
    config: &HumanDemoConfig,
) -> Result<HumanClip> {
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

    let draw = |rng: &mut StdRng, (lo, hi): (f64, f64)| {
        if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        }
    };
    let gaze_to_target_s = draw(&mut rng, config.first_look_s);
    let movement_onset_s = gaze_to_target_s + draw(&mut rng, config.eye_hand_latency_s);

    // Keyframes of the wrist: at rest until the movement onset.
    let rest = Point3::new(
        side * rng.random_range(0.14..0.22),
        rng.random_range(-0.3..-0.22),
        rng.random_range(0.08..0.14),
    );
    let mut keys = vec![
        Key {
            t: 0.0,
            wrist: rest,
            aperture: 1.0,
        },
        Key {
            t: movement_onset_s,
            wrist: rest,
            aperture: 1.0,
        },
    ];
    let mut t = movement_onset_s;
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
    let lift_off_s = push(&mut keys, 0.2, grasp(target), 0.25);
    let lift = Vector3::new(0.0, 0.0, 0.12);
    let mut placing_s = None;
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
            placing_s = Some(push(
                &mut keys,
                rng.random_range(0.6..0.9),
                grasp(plate_centre) + lift,
                0.25,
            ));
            hand_at_plate_s = Some(push(&mut keys, 0.25, grasp(plate_centre), 0.25));
            // The clip ends as the hand opens (see the module docs).
            released_s = Some(push(&mut keys, 0.2, grasp(plate_centre), 1.0));
        }
        Task::PickUp => {
            push(&mut keys, 0.4, grasp(target) + lift * 1.6, 0.25);
            push(&mut keys, 0.4, grasp(target) + lift * 1.6, 0.25);
        }
    }
    let duration = t;
    let timeline = ClipTimeline {
        gaze_to_target_s,
        movement_onset_s,
        hand_at_target_s,
        lift_off_s,
        placing_s,
        hand_at_plate_s,
    };
    // Where the named object is at time `t`: carried with the grip from lift-off on.
    let carried = |t: f64| t >= lift_off_s && released_s.is_none_or(|r| t < r);
    let object_at = |t: f64| -> Point3<f64> {
        if carried(t) {
            interpolate(&keys, t).0 + rotation * GRASP_OFFSET
        } else if released_s.is_some_and(|r| t >= r) {
            plate_centre - Vector3::new(0.0, 0.0, 0.004)
        } else {
            target
        }
    };

    // Eyes: a first look somewhere on the table, the named object from
    // `gaze_to_target_s` on, the plate from lift-off (placing tasks).
    let first_look = Point3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.05..0.15),
        0.0,
    );
    let mut fixations = vec![
        (0.0, Look::Point(first_look)),
        (gaze_to_target_s, Look::NamedObject),
    ];
    if scene.task == Task::PlaceOnPlate {
        fixations.push((lift_off_s, Look::Point(scene.plate)));
    }
    let look_at_point = |look: Look, t: f64| match look {
        Look::Point(p) => p,
        Look::NamedObject => object_at(t),
    };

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
        let (start, look) = fixations[current];
        let mut gaze = project(look_at_point(look, t));
        if current > 0 && t - start < saccade_s {
            let from = project(look_at_point(fixations[current - 1].1, t));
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
        object_positions[scene.target] = object_at(t);
        // The first look (and the saccade leaving it) carries no intention.
        let on_task = t >= gaze_to_target_s + saccade_s;
        let gaze = if on_task && camera.size.contains(gaze.point) {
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
        timeline,
        fps: config.fps,
    })
}

/// What the eyes fixate.
#[derive(Clone, Copy, Debug)]
enum Look {
    Point(Point3<f64>),
    /// The named object wherever it is now (it moves once lifted).
    NamedObject,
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
    /// The phase of frame `t`.
    pub fn phase(&self, t: usize) -> ClipPhase {
        let s = t as f64 / self.fps;
        let tl = &self.timeline;
        if s < tl.gaze_to_target_s {
            ClipPhase::FirstLook
        } else if s < tl.movement_onset_s {
            ClipPhase::Intention
        } else if s < tl.lift_off_s {
            ClipPhase::Reaching
        } else if tl.placing_s.is_none_or(|p| s < p) {
            ClipPhase::Carrying
        } else {
            ClipPhase::Placing
        }
    }

    /// Pixel of a world point in frame `t`'s image (None behind the camera).
    pub fn project(
        &self,
        t: usize,
        camera: &PinholeIntrinsics,
        p: Point3<f64>,
    ) -> Option<GazePoint> {
        let frame = &self.frames[t.min(self.frames.len() - 1)];
        camera.project(&(frame.world_from_camera.inverse() * p))
    }

    /// Pixel of the named object in frame `t`.
    pub fn named_object_pixel(&self, t: usize, camera: &PinholeIntrinsics) -> Option<GazePoint> {
        let frame = &self.frames[t.min(self.frames.len() - 1)];
        self.project(t, camera, frame.object_positions[self.scene.target])
    }

    /// Pixels of every object of frame `t` (scene order, so the named object is at
    /// `scene.target`; None behind the camera), then the plate's.
    pub fn candidate_pixels(&self, t: usize, camera: &PinholeIntrinsics) -> Vec<Option<GazePoint>> {
        let frame = &self.frames[t.min(self.frames.len() - 1)];
        frame
            .object_positions
            .iter()
            .chain(std::iter::once(&self.scene.plate))
            .map(|p| self.project(t, camera, *p))
            .collect()
    }

    /// The instruction-free guess of frame `t`: the pixel of the object nearest to the
    /// hand's grasp point (in 3-D), whatever the instruction names.
    pub fn nearest_object_pixel(&self, t: usize, camera: &PinholeIntrinsics) -> Option<GazePoint> {
        let frame = &self.frames[t.min(self.frames.len() - 1)];
        let grip = frame.grasp_point();
        let nearest = frame
            .object_positions
            .iter()
            .min_by(|a, b| (*a - grip).norm().total_cmp(&(*b - grip).norm()))?;
        self.project(t, camera, *nearest)
    }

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
    /// `t+1 ..= t+horizon` (the last one repeated past the end, flagged as padding) as actions, the gaze label
    /// of `t`. `unified` is [`HumanClip::unified`], computed once per clip.
    pub fn sample(
        &self,
        t: usize,
        horizon: usize,
        unified: &[UnifiedVector],
        renderer: &mut Renderer,
    ) -> Result<Sample> {
        let mut sample = self.sample_without_image(t, horizon, unified)?;
        sample.image = self.render(t, renderer);
        Ok(sample)
    }

    /// [`HumanClip::sample`] without rendering: its image is [`Image::placeholder`].
    pub fn sample_without_image(
        &self,
        t: usize,
        horizon: usize,
        unified: &[UnifiedVector],
    ) -> Result<Sample> {
        let last = self.frames.len() - 1;
        let t = t.min(last);
        let steps = ChunkSteps::new(t + 1, horizon, last);
        Ok(Sample {
            image: Image::placeholder(),
            views: Default::default(),
            instruction: self.scene.instruction.clone(),
            embodiment: vlia_embodiments::human_hands::NAME.to_string(),
            state: unified[t],
            actions: steps.frames.iter().map(|&f| unified[f]).collect(),
            action_mask: ActionMask::ALL,
            hand_masks: vec![self.hand_mask(); horizon],
            action_is_pad: steps.is_pad,
            gaze: self.frames[t].gaze,
        })
    }
}
