//! AV-ALOHA: ALOHA's two ViperX arms plus a 7-joint arm that carries the camera (active
//! vision), 21 native values `[left 6 + gripper, right 6 + gripper, camera arm 7]`, the
//! order of the AV-ALOHA simulation datasets' 21-D state and action. Zero padding only:
//! the camera arm has no counterpart among the human slots, and its kinematics are not
//! bundled.

use vlia_core::embodiment::unsupported_layout;
use vlia_core::{ActionMask, Embodiment, JointSpec, LayoutKind, Result, UnifiedVector};

use crate::viperx;
use crate::zero_pad;

/// Registry name.
pub const NAME: &str = "av_aloha";

/// The AV-ALOHA embodiment.
#[derive(Clone, Debug)]
pub struct AvAloha {
    joints: Vec<JointSpec>,
}

impl Default for AvAloha {
    fn default() -> Self {
        let mut joints = viperx::arm_with_gripper_specs("left");
        joints.extend(viperx::arm_with_gripper_specs("right"));
        // The camera arm's joint limits are not part of the published datasets' metadata
        // that VLIA relies on; they are bounded at +-pi (a full turn of each joint).
        let pi = std::f32::consts::PI;
        joints.extend(
            (1..=7).map(|i| JointSpec::new(format!("camera_arm_joint_{i}"), -pi, pi, "rad")),
        );
        AvAloha { joints }
    }
}

impl Embodiment for AvAloha {
    fn name(&self) -> &str {
        NAME
    }

    fn layout(&self) -> LayoutKind {
        LayoutKind::ZeroPad
    }

    fn joints(&self) -> &[JointSpec] {
        &self.joints
    }

    fn to_unified(&self, native: &[f32]) -> Result<UnifiedVector> {
        zero_pad::pad(self, native)
    }

    fn from_unified(&self, unified: &UnifiedVector, _seed: Option<&[f32]>) -> Result<Vec<f32>> {
        zero_pad::unpad(self, unified)
    }

    fn action_mask(&self) -> ActionMask {
        zero_pad::mask(self)
    }
}

/// The registry factory.
pub fn factory(layout: LayoutKind) -> Result<std::sync::Arc<dyn Embodiment>> {
    match layout {
        LayoutKind::ZeroPad => Ok(std::sync::Arc::new(AvAloha::default())),
        LayoutKind::Aligned => Err(unsupported_layout(
            NAME,
            layout,
            "the camera arm has no human counterpart and no kinematics are bundled",
        )),
    }
}
