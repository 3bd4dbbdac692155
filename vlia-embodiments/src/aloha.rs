//! Bimanual ALOHA: two ViperX-300 6-DoF arms with parallel grippers, 14 native values
//! `[left 6 joints, left gripper, right 6 joints, right gripper]` (openpi's order).
//!
//! Layouts: `zero_pad` (the paper's) and `aligned`, which writes each gripper's pinch pose
//! into the human wrist slots and its two fingertips into the thumb and index slots, all
//! in the head camera's frame, so that a human reach and a robot reach look alike.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use vlia_core::action_layout::{
    Fingertip, fingertip_range, wrist_position_range, wrist_rotation_range,
};
use vlia_core::camera::look_at;
use vlia_core::embodiment::check_native_len;
use vlia_core::{
    ActionMask, CoreError, Embodiment, Hand, HandPose, JointSpec, LayoutKind, Result, UNIFIED_DIM,
    UnifiedVector,
};

use crate::viperx::{self, ARM_JOINTS};
use crate::zero_pad;

/// Registry name.
pub const NAME: &str = "aloha";
/// Native values per arm (6 joints + gripper).
const PER_ARM: usize = ARM_JOINTS + 1;

/// Where the arms and the head camera stand, in a world frame whose origin is the table
/// centre (x along the table, y away from the camera, z up; metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlohaRig {
    pub world_from_left_base: Isometry3<f64>,
    pub world_from_right_base: Isometry3<f64>,
    /// Head camera pose (OpenCV axes: x right, y down, z forward).
    pub world_from_camera: Isometry3<f64>,
}

impl Default for AlohaRig {
    /// GazeWorld's rig: the arm bases 0.94 m apart on the table's x axis facing each other
    /// (the spacing of the ALOHA simulation scene), the head camera 0.3 m behind the
    /// table centre and 0.45 m above it, looking at a point 0.05 m beyond the centre.
    /// These are our own choices, not measurements of a real ALOHA.
    fn default() -> Self {
        let facing_left = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        AlohaRig {
            world_from_left_base: Isometry3::translation(-0.469, 0.0, 0.0),
            world_from_right_base: Isometry3::from_parts(
                nalgebra::Translation3::new(0.469, 0.0, 0.0),
                facing_left,
            ),
            world_from_camera: look_at(
                Point3::new(0.0, -0.3, 0.45),
                Point3::new(0.0, 0.05, 0.0),
                Vector3::z(),
            )
            .expect("the default camera looks at a point distinct from its eye"),
        }
    }
}

impl AlohaRig {
    /// Pose of an arm's base in the camera frame.
    pub fn camera_from_base(&self, hand: Hand) -> Isometry3<f64> {
        let base = match hand {
            Hand::Left => self.world_from_left_base,
            Hand::Right => self.world_from_right_base,
        };
        self.world_from_camera.inverse() * base
    }
}

/// The ALOHA embodiment.
#[derive(Clone, Debug)]
pub struct Aloha {
    layout: LayoutKind,
    rig: AlohaRig,
    joints: Vec<JointSpec>,
}

impl Aloha {
    /// ALOHA with the default rig.
    pub fn new(layout: LayoutKind) -> Self {
        Self::with_rig(layout, AlohaRig::default())
    }

    /// ALOHA standing in a given rig (the aligned layout expresses poses in its camera).
    pub fn with_rig(layout: LayoutKind, rig: AlohaRig) -> Self {
        let mut joints = viperx::arm_with_gripper_specs("left");
        joints.extend(viperx::arm_with_gripper_specs("right"));
        Aloha {
            layout,
            rig,
            joints,
        }
    }

    pub fn rig(&self) -> &AlohaRig {
        &self.rig
    }

    /// Gripper pinch pose and opening of one arm from a native vector, in the world frame.
    pub fn gripper_in_world(&self, native: &[f32], hand: Hand) -> Result<(Isometry3<f64>, f64)> {
        check_native_len(self, native)?;
        let (q, opening) = arm_values(native, hand);
        let base = match hand {
            Hand::Left => self.rig.world_from_left_base,
            Hand::Right => self.rig.world_from_right_base,
        };
        Ok((base * viperx::forward_kinematics(&q), opening))
    }

    /// Gripper pinch pose and opening of one arm from a native vector, in the camera frame.
    pub fn gripper_in_camera(&self, native: &[f32], hand: Hand) -> Result<(Isometry3<f64>, f64)> {
        let (pinch, opening) = self.gripper_in_world(native, hand)?;
        Ok((self.rig.world_from_camera.inverse() * pinch, opening))
    }

    fn aligned_to_unified(&self, native: &[f32]) -> Result<UnifiedVector> {
        let mut unified = [0.0; UNIFIED_DIM];
        for hand in Hand::BOTH {
            let (pinch, opening) = self.gripper_in_camera(native, hand)?;
            let [left_finger, right_finger] = viperx::fingertips(&pinch, opening);
            let pose = HandPose {
                wrist_position: Point3::from(pinch.translation.vector),
                wrist_rotation: pinch.rotation.to_rotation_matrix(),
                fingertips: [
                    left_finger,
                    right_finger,
                    Point3::origin(),
                    Point3::origin(),
                    Point3::origin(),
                ],
            };
            pose.write(hand, &mut unified);
        }
        Ok(unified)
    }

    fn aligned_from_unified(
        &self,
        unified: &UnifiedVector,
        seed: Option<&[f32]>,
    ) -> Result<Vec<f32>> {
        if let Some(seed) = seed {
            check_native_len(self, seed)?;
        }
        let mut native = Vec::with_capacity(2 * PER_ARM);
        for hand in Hand::BOTH {
            let pose = HandPose::read(hand, unified).map_err(|e| {
                CoreError::invalid(format!("aligned ALOHA action, {hand:?} wrist: {e}"))
            })?;
            let camera_from_pinch = Isometry3::from_parts(
                nalgebra::Translation3::from(pose.wrist_position.coords),
                UnitQuaternion::from_rotation_matrix(&pose.wrist_rotation),
            );
            let target = self.rig.camera_from_base(hand).inverse() * camera_from_pinch;
            let start = seed.map_or(viperx::HOME, |s| arm_values(s, hand).0);
            let solution = viperx::inverse_kinematics(&target, &start);
            let offset = (pose.fingertips[0] - pose.fingertips[1]).norm() / 2.0;
            native.extend(solution.joints.iter().map(|&q| q as f32));
            native.push(viperx::opening_from_finger_offset(offset) as f32);
        }
        Ok(native)
    }
}

/// One arm's joints (f64) and gripper opening from a 14-D native vector.
fn arm_values(native: &[f32], hand: Hand) -> ([f64; ARM_JOINTS], f64) {
    let start = match hand {
        Hand::Left => 0,
        Hand::Right => PER_ARM,
    };
    let mut q = [0.0; ARM_JOINTS];
    for (qi, v) in q.iter_mut().zip(&native[start..start + ARM_JOINTS]) {
        *qi = f64::from(*v);
    }
    (q, f64::from(native[start + ARM_JOINTS]))
}

impl Embodiment for Aloha {
    fn name(&self) -> &str {
        NAME
    }

    fn layout(&self) -> LayoutKind {
        self.layout
    }

    fn joints(&self) -> &[JointSpec] {
        &self.joints
    }

    fn to_unified(&self, native: &[f32]) -> Result<UnifiedVector> {
        match self.layout {
            LayoutKind::ZeroPad => zero_pad::pad(self, native),
            LayoutKind::Aligned => self.aligned_to_unified(native),
        }
    }

    fn from_unified(&self, unified: &UnifiedVector, seed: Option<&[f32]>) -> Result<Vec<f32>> {
        match self.layout {
            LayoutKind::ZeroPad => zero_pad::unpad(self, unified),
            LayoutKind::Aligned => self.aligned_from_unified(unified, seed),
        }
    }

    fn action_mask(&self) -> ActionMask {
        match self.layout {
            LayoutKind::ZeroPad => zero_pad::mask(self),
            LayoutKind::Aligned => ActionMask::from_ranges(&aligned_ranges()),
        }
    }

    /// Zero padding: the 12 arm joints (not the grippers). Aligned: the pinch positions
    /// and the two fingertip positions of each gripper (not the rotations).
    fn delta_mask(&self) -> ActionMask {
        match self.layout {
            LayoutKind::ZeroPad => {
                ActionMask::from_ranges(&[0..PER_ARM - 1, PER_ARM..2 * PER_ARM - 1])
            }
            LayoutKind::Aligned => ActionMask::from_ranges(
                &Hand::BOTH
                    .iter()
                    .flat_map(|&h| {
                        [
                            wrist_position_range(h),
                            fingertip_range(h, Fingertip::Thumb),
                            fingertip_range(h, Fingertip::Index),
                        ]
                    })
                    .collect::<Vec<_>>(),
            ),
        }
    }
}

/// Unified ranges the aligned layout fills: wrist pose, thumb and index of both hands.
fn aligned_ranges() -> Vec<std::ops::Range<usize>> {
    Hand::BOTH
        .iter()
        .flat_map(|&h| {
            [
                wrist_position_range(h),
                wrist_rotation_range(h),
                fingertip_range(h, Fingertip::Thumb),
                fingertip_range(h, Fingertip::Index),
            ]
        })
        .collect()
}

/// The registry factory (both layouts are offered).
pub fn factory(layout: LayoutKind) -> Result<std::sync::Arc<dyn Embodiment>> {
    Ok(std::sync::Arc::new(Aloha::new(layout)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATE: [f32; 14] = [
        0.2, -0.5, 0.6, 0.1, 0.3, -0.2, 0.8, -0.3, -0.4, 0.5, -0.1, 0.2, 0.4, 0.1,
    ];

    #[test]
    fn aligned_layout_round_trips_through_inverse_kinematics() {
        let aloha = Aloha::new(LayoutKind::Aligned);
        let unified = aloha.to_unified(&STATE).unwrap();
        assert_eq!(aloha.action_mask().count(), 30);
        // Unused fingertip slots stay zero.
        assert!(
            unified[fingertip_range(Hand::Left, Fingertip::Middle).start..24]
                .iter()
                .all(|&v| v == 0.0)
        );
        let back = aloha.from_unified(&unified, Some(&STATE)).unwrap();
        for (a, b) in back.iter().zip(STATE) {
            assert!((a - b).abs() < 1e-3, "{back:?} vs {STATE:?}");
        }
        // Without a seed, IK starts from HOME and still reaches the same gripper poses.
        let unseeded = aloha.from_unified(&unified, None).unwrap();
        let again = aloha.to_unified(&unseeded).unwrap();
        for (a, b) in again.iter().zip(unified) {
            assert!((a - b).abs() < 1e-4);
        }
    }

    #[test]
    fn aligned_positions_are_in_the_camera_frame() {
        let aloha = Aloha::new(LayoutKind::Aligned);
        let unified = aloha.to_unified(&STATE).unwrap();
        // Both grippers are in front of the head camera (positive depth).
        assert!(unified[2] > 0.0 && unified[24 + 2] > 0.0);
        let (pinch, _) = aloha.gripper_in_camera(&STATE, Hand::Left).unwrap();
        assert!((pinch.translation.vector.x as f32 - unified[0]).abs() < 1e-6);
    }

    #[test]
    fn bad_native_vectors_are_errors() {
        for layout in [LayoutKind::ZeroPad, LayoutKind::Aligned] {
            let aloha = Aloha::new(layout);
            assert!(aloha.to_unified(&STATE[..13]).is_err());
            let mut bad = STATE;
            bad[3] = f32::NAN;
            assert!(aloha.to_unified(&bad).is_err());
        }
        // A degenerate wrist rotation cannot be inverted.
        let aloha = Aloha::new(LayoutKind::Aligned);
        assert!(aloha.from_unified(&[0.0; UNIFIED_DIM], None).is_err());
    }
}
