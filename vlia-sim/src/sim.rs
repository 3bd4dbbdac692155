//! The kinematic ALOHA simulation used for robot demonstrations and closed-loop
//! evaluation: joints move towards the commanded targets within speed limits and joint
//! limits; a closing gripper near an object grasps it; an opening gripper releases it;
//! the episode succeeds when the instructed object is released onto the plate.

use nalgebra::{Isometry3, Point3, Translation3};

use vlia_core::{CoreError, Embodiment, Hand, Result};
use vlia_embodiments::aloha::Aloha;

use crate::bodies::{aloha_bodies, scene_bodies};
use crate::catalogue::{PLATE_HEIGHT, PLATE_RADIUS};
use crate::render::Body;
use crate::scene::Scene;

/// Native ALOHA values per arm (6 joints + gripper).
const PER_ARM: usize = 7;

/// Physical limits of the simulation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// Control rate, steps per second.
    pub fps: f64,
    /// Fastest joint motion, rad/s.
    pub max_joint_speed: f64,
    /// Fastest gripper motion, openings per second.
    pub max_gripper_speed: f64,
    /// A gripper closed below this opening grasps an object in reach.
    pub grasp_below: f32,
    /// A grasping gripper opened above this releases its object.
    pub release_above: f32,
    /// Distance from the pinch point to an object's centre within which it is grasped.
    pub grasp_radius: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            fps: 30.0,
            max_joint_speed: 2.5,
            max_gripper_speed: 4.0,
            grasp_below: 0.4,
            release_above: 0.6,
            grasp_radius: 0.03,
        }
    }
}

/// How an episode stands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    Running,
    /// The instructed object was released on the plate.
    Success,
    /// The episode cannot succeed any more.
    Failure(String),
}

/// The arm start pose: both arms at the ViperX home pose, grippers open.
pub fn start_state() -> [f32; 14] {
    let mut s = [0.0f32; 14];
    for arm in 0..2 {
        for (j, q) in vlia_embodiments::viperx::HOME.iter().enumerate() {
            s[arm * PER_ARM + j] = *q as f32;
        }
        s[arm * PER_ARM + 6] = 1.0;
    }
    s
}

/// One running episode.
#[derive(Clone, Debug)]
pub struct RobotSim {
    config: SimConfig,
    aloha: Aloha,
    scene: Scene,
    state: Vec<f32>,
    positions: Vec<Point3<f64>>,
    /// Per arm: the attached object and its pose relative to the pinch frame.
    attached: [Option<(usize, Isometry3<f64>)>; 2],
    outcome: Outcome,
    steps: usize,
}

impl RobotSim {
    pub fn new(scene: Scene, aloha: Aloha, config: SimConfig) -> Self {
        let positions = scene.objects.iter().map(|o| o.position).collect();
        RobotSim {
            config,
            aloha,
            scene,
            state: start_state().to_vec(),
            positions,
            attached: [None, None],
            outcome: Outcome::Running,
            steps: 0,
        }
    }

    /// Whether a gripper holds the instructed object.
    pub fn holds_target(&self) -> bool {
        self.attached
            .iter()
            .any(|a| a.is_some_and(|(object, _)| object == self.scene.target))
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Distance from the nearer pinch point to the instructed object's centre, metres: the
    /// dense measure of how close a policy came to grasping (grasps need less than
    /// `grasp_radius`).
    pub fn pinch_to_target(&self) -> Result<f64> {
        let target = self.positions[self.scene.target];
        let mut nearest = f64::INFINITY;
        for hand in Hand::BOTH {
            let (pinch, _) = self.aloha.gripper_in_world(&self.state, hand)?;
            nearest = nearest.min((Point3::from(pinch.translation.vector) - target).norm());
        }
        Ok(nearest)
    }

    pub fn aloha(&self) -> &Aloha {
        &self.aloha
    }

    /// Current native state (14).
    pub fn state(&self) -> &[f32] {
        &self.state
    }

    pub fn outcome(&self) -> &Outcome {
        &self.outcome
    }

    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Current object centres.
    pub fn object_positions(&self) -> &[Point3<f64>] {
        &self.positions
    }

    /// Advances one control step towards `command` (native 14). Errors on a malformed
    /// command; a finished episode ignores further commands.
    pub fn step(&mut self, command: &[f32]) -> Result<()> {
        vlia_core::embodiment::check_native_len(&self.aloha, command)?;
        if self.outcome != Outcome::Running {
            return Ok(());
        }
        let dt = 1.0 / self.config.fps;
        let mut target = command.to_vec();
        self.aloha.clamp_to_limits(&mut target)?;
        for (i, (s, t)) in self.state.iter_mut().zip(&target).enumerate() {
            let max = if i % PER_ARM == 6 {
                self.config.max_gripper_speed
            } else {
                self.config.max_joint_speed
            } * dt;
            *s += (t - *s).clamp(-max as f32, max as f32);
        }
        self.steps += 1;
        for (arm, hand) in Hand::BOTH.into_iter().enumerate() {
            self.update_grasp(arm, hand)?;
        }
        Ok(())
    }

    fn update_grasp(&mut self, arm: usize, hand: Hand) -> Result<()> {
        let (pinch, _) = self.aloha.gripper_in_world(&self.state, hand)?;
        let opening = self.state[arm * PER_ARM + 6];
        match self.attached[arm] {
            Some((object, offset)) => {
                let pose = pinch * offset;
                self.positions[object] = Point3::from(pose.translation.vector);
                if opening > self.config.release_above {
                    self.attached[arm] = None;
                    self.release(object);
                }
            }
            None if opening < self.config.grasp_below => {
                let p = Point3::from(pinch.translation.vector);
                let reachable = (0..self.positions.len())
                    .filter(|i| self.attached.iter().all(|a| a.is_none_or(|(o, _)| o != *i)))
                    .map(|i| (i, (self.positions[i] - p).norm()))
                    .filter(|(_, d)| *d < self.config.grasp_radius)
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((object, _)) = reachable {
                    if object != self.scene.target {
                        self.outcome = Outcome::Failure(format!(
                            "grasped the wrong object ({})",
                            self.scene.objects[object].kind.name()
                        ));
                    }
                    let object_pose = Isometry3::from_parts(
                        Translation3::from(self.positions[object].coords),
                        pinch.rotation,
                    );
                    self.attached[arm] = Some((object, pinch.inverse() * object_pose));
                }
            }
            None => {}
        }
        Ok(())
    }

    /// Drops an object straight down; on the plate if it lands within the rim.
    fn release(&mut self, object: usize) {
        let kind = self.scene.objects[object].kind;
        let p = self.positions[object];
        let on_plate = (p.xy() - self.scene.plate.xy()).norm() < PLATE_RADIUS - 0.01;
        let z = kind.shape.centre_height() + if on_plate { PLATE_HEIGHT } else { 0.0 };
        self.positions[object] = Point3::new(p.x, p.y, z);
        if object == self.scene.target && on_plate && self.outcome == Outcome::Running {
            self.outcome = Outcome::Success;
        }
    }

    /// Ends the episode as a failure (e.g. the step budget ran out).
    pub fn fail(&mut self, reason: &str) {
        if self.outcome == Outcome::Running {
            self.outcome = Outcome::Failure(reason.to_string());
        }
    }

    /// Everything to draw for the current state.
    pub fn bodies(&self) -> Vec<Body> {
        let mut bodies = scene_bodies(&self.scene, &self.positions);
        bodies.extend(aloha_bodies(&self.aloha, &self.state));
        bodies
    }
}

/// Errors for commands of the wrong size, as the policy server and evaluator report them.
pub fn check_chunk(chunk: &[Vec<f32>], dim: usize) -> Result<()> {
    if chunk.is_empty() {
        return Err(CoreError::invalid(
            "the policy returned an empty action chunk",
        ));
    }
    for (i, a) in chunk.iter().enumerate() {
        if a.len() != dim {
            return Err(CoreError::invalid(format!(
                "action {i} of the chunk has {} values, the robot takes {dim}",
                a.len()
            )));
        }
    }
    Ok(())
}
