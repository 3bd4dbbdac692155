//! AV-ALOHA: ALOHA's two ViperX arms plus a 7-joint arm that carries the camera (active
//! vision), 21 native values `[left 6 + gripper, right 6 + gripper, camera arm 7]`, the
//! order of the AV-ALOHA simulation datasets' 21-D state and action. Zero padding only:
//! the camera arm has no counterpart among the human slots, and its kinematics are not
//! bundled.

use vlia_core::JointSpec;

use crate::viperx;

/// Registry name.
pub const NAME: &str = "av_aloha";

/// Why the aligned layout is not offered.
pub const NO_ALIGNED: &str =
    "the camera arm has no human counterpart and no kinematics are bundled";

/// The 21 native joints.
pub fn joints() -> Vec<JointSpec> {
    let mut joints = viperx::arm_with_gripper_specs("left");
    joints.extend(viperx::arm_with_gripper_specs("right"));
    // The camera arm's joint limits are not in the dataset metadata VLIA reads; they are
    // bounded at +-pi (a full turn of each joint).
    let pi = std::f32::consts::PI;
    joints.extend((1..=7).map(|i| JointSpec::new(format!("camera_arm_joint_{i}"), -pi, pi, "rad")));
    joints
}
