//! Unitree G1 upper body: two 7-DoF arms and two 6-DoF Inspire hands, 26 native values
//! `[left arm 7, right arm 7, left hand 6, right hand 6]`.
//!
//! Arm joint ranges are those of the MuJoCo Menagerie `unitree_g1` model (29-DoF
//! version). Inspire hand joints are normalised closures in [0, 1]. Zero padding only:
//! no G1 kinematics are bundled, so the aligned layout is not offered.

use std::f32::consts::FRAC_PI_3;

use vlia_core::JointSpec;

/// Registry name.
pub const NAME: &str = "unitree_g1";

/// Why the aligned layout is not offered.
pub const NO_ALIGNED: &str = "no G1 kinematics are bundled";

const ARM: [(&str, f32, f32); 7] = [
    ("shoulder_pitch", -3.0892, 2.6704),
    ("shoulder_roll", -1.5882, 2.2515),
    ("shoulder_yaw", -2.618, 2.618),
    // The model writes these as -1.0472 and 2.0944.
    ("elbow", -FRAC_PI_3, 2.0 * FRAC_PI_3),
    ("wrist_roll", -1.97222, 1.97222),
    ("wrist_pitch", -1.61443, 1.61443),
    ("wrist_yaw", -1.61443, 1.61443),
];

const HAND: [&str; 6] = [
    "little",
    "ring",
    "middle",
    "index",
    "thumb_bend",
    "thumb_rotation",
];

/// The 26 native joints.
pub fn joints() -> Vec<JointSpec> {
    let mut joints = Vec::with_capacity(26);
    for side in ["left", "right"] {
        for (name, lo, hi) in ARM {
            // The right shoulder roll is the mirror image of the left one.
            let (lo, hi) = if side == "right" && name == "shoulder_roll" {
                (-hi, -lo)
            } else {
                (lo, hi)
            };
            joints.push(JointSpec::new(format!("{side}_{name}"), lo, hi, "rad"));
        }
    }
    for side in ["left", "right"] {
        for name in HAND {
            joints.push(JointSpec::new(
                format!("{side}_hand_{name}"),
                0.0,
                1.0,
                "normalised (0 open, 1 closed)",
            ));
        }
    }
    joints
}
