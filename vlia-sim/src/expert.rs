//! The scripted ALOHA expert that produces robot demonstrations: it plans a top-down
//! pick-and-place with the arm on the object's side, through inverse kinematics on the
//! ViperX forward kinematics, and replays the plan as a [`Policy`]. It is privileged (it
//! reads the scene), which is why it is only a demonstrator and a sanity check of the
//! evaluator, never a baseline.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use vlia_core::{Hand, Observation, Policy, PolicyError, PolicyOutput, Result};
use vlia_embodiments::aloha::Aloha;
use vlia_embodiments::viperx::{self, ARM_JOINTS};

use crate::catalogue::PLATE_HEIGHT;
use crate::scene::Scene;
use crate::sim::{SimConfig, start_state};

/// Longest Cartesian step between two IK solutions of a segment, metres.
const CARTESIAN_STEP: f64 = 0.02;
/// Share of the simulator's speed limits the plan uses, so the arm tracks it exactly.
const SPEED_MARGIN: f64 = 0.8;

/// One target of the plan.
struct Waypoint {
    pinch: Point3<f64>,
    opening: f64,
    /// Extra steps to hold the pose (for the gripper to act).
    hold: usize,
}

/// The expert: a joint-space trajectory and a cursor into it.
#[derive(Clone, Debug)]
pub struct ScriptedExpert {
    trajectory: Vec<[f32; 14]>,
    cursor: usize,
    horizon: usize,
    /// Whether inverse kinematics reached every waypoint.
    pub reachable: bool,
}

impl ScriptedExpert {
    /// Plans the episode of `scene` from the simulator's start state.
    pub fn plan(scene: &Scene, aloha: &Aloha, sim: &SimConfig, horizon: usize) -> Result<Self> {
        let target = scene.target_object().position;
        let hand = if target.x < 0.0 {
            Hand::Left
        } else {
            Hand::Right
        };
        let world_from_base = match hand {
            Hand::Left => aloha.rig().world_from_left_base,
            Hand::Right => aloha.rig().world_from_right_base,
        };
        let base = Point3::from(world_from_base.translation.vector);
        let radial = Vector3::new(target.x - base.x, target.y - base.y, 0.0).normalize();
        let down = top_down_rotation(radial);

        let h = scene.target_object().kind.shape.centre_height();
        let plate_top = PLATE_HEIGHT + h + 0.01;
        let p = scene.plate;
        let waypoints = [
            Waypoint {
                pinch: target + Vector3::new(0.0, 0.0, 0.10),
                opening: 1.0,
                hold: 0,
            },
            Waypoint {
                pinch: target,
                opening: 1.0,
                hold: 2,
            },
            Waypoint {
                pinch: target,
                opening: 0.0,
                hold: 4,
            },
            Waypoint {
                pinch: target + Vector3::new(0.0, 0.0, 0.12),
                opening: 0.0,
                hold: 0,
            },
            Waypoint {
                pinch: Point3::new(p.x, p.y, plate_top + 0.10),
                opening: 0.0,
                hold: 0,
            },
            Waypoint {
                pinch: Point3::new(p.x, p.y, plate_top),
                opening: 0.0,
                hold: 2,
            },
            Waypoint {
                pinch: Point3::new(p.x, p.y, plate_top),
                opening: 1.0,
                hold: 4,
            },
            Waypoint {
                pinch: Point3::new(p.x, p.y, plate_top + 0.12),
                opening: 1.0,
                hold: 0,
            },
        ];

        let start = start_state();
        let offset = match hand {
            Hand::Left => 0,
            Hand::Right => 7,
        };
        let mut q = [0.0f64; ARM_JOINTS];
        for (qi, s) in q.iter_mut().zip(&start[offset..offset + 6]) {
            *qi = f64::from(*s);
        }
        let mut pinch = Point3::from(
            (world_from_base * viperx::forward_kinematics(&q))
                .translation
                .vector,
        );
        let mut opening = f64::from(start[offset + 6]);
        let mut trajectory = vec![start];
        let mut reachable = true;
        let dt = 1.0 / sim.fps;
        for w in &waypoints {
            // Straight Cartesian segments, each cut into short IK steps.
            let pieces = ((w.pinch - pinch).norm() / CARTESIAN_STEP).ceil().max(1.0) as usize;
            for k in 1..=pieces {
                let s = k as f64 / pieces as f64;
                let point = pinch + (w.pinch - pinch) * s;
                let target_pose = Isometry3::from_parts(Translation3::from(point.coords), down);
                let solution =
                    viperx::inverse_kinematics(&(world_from_base.inverse() * target_pose), &q);
                reachable &= solution.converged;
                let g = opening + (w.opening - opening) * s;
                push_segment(&mut trajectory, offset, &q, &solution.joints, g, sim, dt);
                q = solution.joints;
            }
            for _ in 0..w.hold {
                let last = *trajectory.last().unwrap_or(&start);
                trajectory.push(last);
            }
            pinch = w.pinch;
            opening = w.opening;
        }
        Ok(ScriptedExpert {
            trajectory,
            cursor: 0,
            horizon,
            reachable,
        })
    }

    /// Number of control steps in the plan.
    pub fn len(&self) -> usize {
        self.trajectory.len()
    }

    pub fn is_empty(&self) -> bool {
        self.trajectory.is_empty()
    }

    /// The planned native states, one per control step, from the start state.
    pub fn trajectory(&self) -> &[[f32; 14]] {
        &self.trajectory
    }
}

/// Gripper pointing down (its x axis along -z), fingers spread across `radial`.
fn top_down_rotation(radial: Vector3<f64>) -> UnitQuaternion<f64> {
    let x = -Vector3::z();
    let y = Vector3::z().cross(&radial).normalize();
    let z = x.cross(&y);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// Appends the joint-space interpolation from `from` to `to` (and the gripper to
/// `opening`) in as many steps as the speed limits require.
fn push_segment(
    trajectory: &mut Vec<[f32; 14]>,
    offset: usize,
    from: &[f64; ARM_JOINTS],
    to: &[f64; ARM_JOINTS],
    opening: f64,
    sim: &SimConfig,
    dt: f64,
) {
    let last = *trajectory.last().unwrap_or(&start_state());
    let gripper_from = f64::from(last[offset + 6]);
    let joint_move = from
        .iter()
        .zip(to)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    let steps = (joint_move / (sim.max_joint_speed * SPEED_MARGIN * dt))
        .max((opening - gripper_from).abs() / (sim.max_gripper_speed * SPEED_MARGIN * dt))
        .ceil()
        .max(1.0) as usize;
    for k in 1..=steps {
        let s = k as f64 / steps as f64;
        let mut command = last;
        for j in 0..ARM_JOINTS {
            command[offset + j] = (from[j] + (to[j] - from[j]) * s) as f32;
        }
        command[offset + 6] = (gripper_from + (opening - gripper_from) * s) as f32;
        trajectory.push(command);
    }
}

impl Policy for ScriptedExpert {
    fn infer(
        &mut self,
        observation: &Observation,
    ) -> std::result::Result<PolicyOutput, PolicyError> {
        // Find where along the plan the robot is (it may lag or have been perturbed), then
        // return the next `horizon` commands.
        let distance = |i: usize| -> f32 {
            self.trajectory[i]
                .iter()
                .zip(&observation.state)
                .map(|(a, b)| (a - b).abs())
                .sum()
        };
        let window_end = (self.cursor + 3 * self.horizon).min(self.trajectory.len() - 1);
        let best = (self.cursor..=window_end)
            .map(distance)
            .fold(f32::INFINITY, f32::min);
        // Among equally near steps (a held pose repeats), take the latest, or the plan
        // would never get past a hold.
        let nearest = (self.cursor..=window_end)
            .rev()
            .find(|&i| distance(i) <= best + 1e-6)
            .unwrap_or(self.cursor);
        self.cursor = nearest;
        let last = self.trajectory.len() - 1;
        let actions = (1..=self.horizon)
            .map(|k| self.trajectory[(nearest + k).min(last)].to_vec())
            .collect();
        Ok(PolicyOutput {
            gaze: None,
            actions,
        })
    }

    fn reset(&mut self) {
        self.cursor = 0;
    }
}
