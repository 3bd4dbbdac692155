//! Kinematics of the ViperX-300 6-DoF arm (Trossen `vx300s`), the arm of ALOHA.
//!
//! Parameters come from the MuJoCo Menagerie model `trossen_vx300s/vx300s.xml`: the body
//! offsets along the chain, the joint axes and ranges, and the `pinch` site 0.1 m beyond
//! the `gripper_link` (between the fingertips). The two fingers slide along the gripper's
//! y axis by 0.021..0.057 m each. Frames: base at the arm's mount, x forward, z up.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use vlia_core::JointSpec;

/// Number of arm joints (the gripper is separate).
pub const ARM_JOINTS: usize = 6;

/// Joint names in chain order.
pub const JOINT_NAMES: [&str; ARM_JOINTS] = [
    "waist",
    "shoulder",
    "elbow",
    "forearm_roll",
    "wrist_angle",
    "wrist_rotate",
];

/// Joint ranges in radians (Menagerie `vx300s.xml`).
pub const JOINT_LIMITS: [(f64, f64); ARM_JOINTS] = [
    (-3.14158, 3.14158),
    (-1.85005, 1.25664),
    (-1.76278, 1.6057),
    (-3.14158, 3.14158),
    (-1.8675, 2.23402),
    (-3.14158, 3.14158),
];

/// Offset of each joint from the previous one (the first from the base), metres.
const JOINT_OFFSETS: [[f64; 3]; ARM_JOINTS] = [
    [0.0, 0.0, 0.079],
    [0.0, 0.0, 0.04805],
    [0.05955, 0.0, 0.3],
    [0.2, 0.0, 0.0],
    [0.1, 0.0, 0.0],
    [0.069744, 0.0, 0.0],
];

/// Rotation axis of each joint in its own frame.
const JOINT_AXES: [[f64; 3]; ARM_JOINTS] = [
    [0.0, 0.0, 1.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
];

/// The pinch point (between the fingertips) in the frame of the last joint.
const PINCH_OFFSET: [f64; 3] = [0.1, 0.0, 0.0];

/// Finger slide range per finger, metres from the gripper's centre line.
pub const FINGER_RANGE: (f64, f64) = (0.021, 0.057);

/// A neutral pose inside the workspace (elbow bent, gripper level), used to seed inverse
/// kinematics when no current state is known.
pub const HOME: [f64; ARM_JOINTS] = [0.0, -0.6, 0.6, 0.0, 0.0, 0.0];

/// Pose of the pinch point in the base frame.
pub fn forward_kinematics(q: &[f64; ARM_JOINTS]) -> Isometry3<f64> {
    chain(q).1
}

/// Joint frames (each joint's pose in the base frame, before its own rotation) and the
/// pinch pose.
fn chain(q: &[f64; ARM_JOINTS]) -> ([Isometry3<f64>; ARM_JOINTS], Isometry3<f64>) {
    let mut pose = Isometry3::identity();
    let mut frames = [Isometry3::identity(); ARM_JOINTS];
    for i in 0..ARM_JOINTS {
        let [x, y, z] = JOINT_OFFSETS[i];
        pose *= Translation3::new(x, y, z);
        frames[i] = pose;
        let axis = nalgebra::Unit::new_normalize(Vector3::from(JOINT_AXES[i]));
        pose *= UnitQuaternion::from_axis_angle(&axis, q[i]);
    }
    let [x, y, z] = PINCH_OFFSET;
    (frames, pose * Translation3::new(x, y, z))
}

/// Positions (base frame) of the six joint origins followed by the pinch point: the
/// polyline a renderer draws the arm along.
pub fn link_points(q: &[f64; ARM_JOINTS]) -> [Point3<f64>; ARM_JOINTS + 1] {
    let (frames, pinch) = chain(q);
    let mut points = [Point3::origin(); ARM_JOINTS + 1];
    for (p, f) in points.iter_mut().zip(frames.iter()) {
        *p = Point3::from(f.translation.vector);
    }
    points[ARM_JOINTS] = Point3::from(pinch.translation.vector);
    points
}

/// Geometric Jacobian of the pinch pose: rows 0..3 linear, 3..6 angular velocity, both in
/// the base frame.
fn jacobian(q: &[f64; ARM_JOINTS]) -> (Matrix6<f64>, Isometry3<f64>) {
    let (frames, ee) = chain(q);
    let p_ee = ee.translation.vector;
    let mut j = Matrix6::zeros();
    for i in 0..ARM_JOINTS {
        let axis = frames[i].rotation * Vector3::from(JOINT_AXES[i]);
        let origin = frames[i].translation.vector;
        let linear = axis.cross(&(p_ee - origin));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
    }
    (j, ee)
}

/// Result of an inverse-kinematics solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    pub joints: [f64; ARM_JOINTS],
    /// Remaining position error, metres.
    pub position_error: f64,
    /// Remaining orientation error, radians.
    pub rotation_error: f64,
    /// Whether both errors fell below the solver's tolerance.
    pub converged: bool,
}

/// Damped-least-squares inverse kinematics for the pinch pose `target` (base frame),
/// starting at `seed` and staying inside the joint limits. For an unreachable target it
/// returns the closest pose it found with `converged = false`, which is what a position-
/// controlled arm would do with such a command.
pub fn inverse_kinematics(target: &Isometry3<f64>, seed: &[f64; ARM_JOINTS]) -> IkSolution {
    const MAX_ITERATIONS: usize = 200;
    const TOLERANCE: f64 = 1e-7;
    const DAMPING: f64 = 1e-3;
    let mut q = clamp_to_limits(seed);
    let mut best = None::<IkSolution>;
    for _ in 0..MAX_ITERATIONS {
        let (j, ee) = jacobian(&q);
        let position_error = target.translation.vector - ee.translation.vector;
        let rotation_error = (target.rotation * ee.rotation.inverse()).scaled_axis();
        let solution = IkSolution {
            joints: q,
            position_error: position_error.norm(),
            rotation_error: rotation_error.norm(),
            converged: position_error.norm() < TOLERANCE && rotation_error.norm() < TOLERANCE,
        };
        let better = best.is_none_or(|b| {
            solution.position_error + solution.rotation_error < b.position_error + b.rotation_error
        });
        if better {
            best = Some(solution);
        }
        if solution.converged {
            break;
        }
        let error = Vector6::new(
            position_error.x,
            position_error.y,
            position_error.z,
            rotation_error.x,
            rotation_error.y,
            rotation_error.z,
        );
        let jjt = j * j.transpose() + Matrix6::identity() * DAMPING * DAMPING;
        let Some(step) = jjt.lu().solve(&error).map(|y| j.transpose() * y) else {
            break;
        };
        for (qi, di) in q.iter_mut().zip(step.iter()) {
            *qi += di;
        }
        q = clamp_to_limits(&wrap_angles(&q));
    }
    best.unwrap_or(IkSolution {
        joints: q,
        position_error: f64::INFINITY,
        rotation_error: f64::INFINITY,
        converged: false,
    })
}

fn wrap_angles(q: &[f64; ARM_JOINTS]) -> [f64; ARM_JOINTS] {
    q.map(|a| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI)
}

fn clamp_to_limits(q: &[f64; ARM_JOINTS]) -> [f64; ARM_JOINTS] {
    let mut out = *q;
    for (v, (lo, hi)) in out.iter_mut().zip(JOINT_LIMITS) {
        *v = v.clamp(lo, hi);
    }
    out
}

/// Finger offset (metres from the centre line) for a normalised gripper opening in [0, 1].
pub fn finger_offset(opening: f64) -> f64 {
    FINGER_RANGE.0 + opening * (FINGER_RANGE.1 - FINGER_RANGE.0)
}

/// Inverse of [`finger_offset`].
pub fn opening_from_finger_offset(offset: f64) -> f64 {
    (offset - FINGER_RANGE.0) / (FINGER_RANGE.1 - FINGER_RANGE.0)
}

/// The two fingertip points (left finger at +y, right at -y of the gripper) for a pinch
/// pose and opening.
pub fn fingertips(pinch: &Isometry3<f64>, opening: f64) -> [Point3<f64>; 2] {
    let d = finger_offset(opening);
    [
        pinch * Point3::new(0.0, d, 0.0),
        pinch * Point3::new(0.0, -d, 0.0),
    ]
}

/// Joint specs of one arm plus its gripper, names prefixed (`left_waist`, ...).
pub fn arm_with_gripper_specs(prefix: &str) -> Vec<JointSpec> {
    let mut specs: Vec<JointSpec> = JOINT_NAMES
        .iter()
        .zip(JOINT_LIMITS)
        .map(|(name, (lo, hi))| {
            JointSpec::new(format!("{prefix}_{name}"), lo as f32, hi as f32, "rad")
        })
        .collect();
    specs.push(JointSpec::new(
        format!("{prefix}_gripper"),
        0.0,
        1.0,
        "normalised (0 closed, 1 open)",
    ));
    specs
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: Vector3<f64>, b: [f64; 3]) -> bool {
        (a - Vector3::from(b)).norm() < 1e-9
    }

    #[test]
    fn forward_kinematics_matches_hand_computed_poses() {
        // Zero pose: arm stretched along x at shoulder height 0.079 + 0.04805 + 0.3.
        let reach = 0.05955 + 0.2 + 0.1 + 0.069744 + 0.1;
        let p = forward_kinematics(&[0.0; 6]);
        assert!(close(p.translation.vector, [reach, 0.0, 0.42705]));
        assert!(p.rotation.angle() < 1e-12);
        // Waist +90 deg: the same pose turned onto +y.
        let p = forward_kinematics(&[FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(close(p.translation.vector, [0.0, reach, 0.42705]));
        // Elbow +90 deg about +y: the forearm (0.469744 m from the elbow) points down.
        let p = forward_kinematics(&[0.0, 0.0, FRAC_PI_2, 0.0, 0.0, 0.0]);
        assert!(close(
            p.translation.vector,
            [0.05955, 0.0, 0.42705 - 0.469744]
        ));
        // Shoulder +90 deg: the upper arm lies along +x, the forearm points down from it.
        let p = forward_kinematics(&[0.0, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0]);
        assert!(close(
            p.translation.vector,
            [0.3, 0.0, 0.12705 - 0.05955 - 0.469744]
        ));
        // Wrist rotate only spins the gripper about its own axis: the pinch stays put.
        let p = forward_kinematics(&[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        assert!(close(p.translation.vector, [reach, 0.0, 0.42705]));
        assert!((p.rotation.angle() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn inverse_kinematics_recovers_reachable_poses() {
        let poses = [
            [0.3, -0.4, 0.5, 0.2, 0.4, -0.3],
            [-0.8, 0.1, -0.2, -0.5, 1.0, 1.2],
            [0.0, -1.0, 1.2, 0.0, -0.3, 0.0],
        ];
        for q in poses {
            let target = forward_kinematics(&q);
            let sol = inverse_kinematics(&target, &HOME);
            assert!(sol.converged, "{q:?}: {sol:?}");
            let reached = forward_kinematics(&sol.joints);
            assert!((reached.translation.vector - target.translation.vector).norm() < 1e-6);
            assert!(reached.rotation.angle_to(&target.rotation) < 1e-6);
            // Seeded at the answer, it stays there.
            let sol = inverse_kinematics(&target, &q);
            assert!(sol.joints.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-6));
        }
    }

    #[test]
    fn unreachable_target_returns_best_effort() {
        let far = Isometry3::translation(3.0, 0.0, 0.4);
        let sol = inverse_kinematics(&far, &HOME);
        assert!(!sol.converged);
        assert!(sol.position_error > 2.0 && sol.position_error.is_finite());
        assert!(
            sol.joints
                .iter()
                .zip(JOINT_LIMITS)
                .all(|(q, (lo, hi))| *q >= lo && *q <= hi)
        );
    }

    #[test]
    fn finger_mapping_round_trips() {
        for g in [0.0, 0.25, 1.0] {
            assert!((opening_from_finger_offset(finger_offset(g)) - g).abs() < 1e-12);
        }
        let tips = fingertips(&Isometry3::identity(), 1.0);
        assert!(((tips[0] - tips[1]).norm() - 0.114).abs() < 1e-12);
    }
}
