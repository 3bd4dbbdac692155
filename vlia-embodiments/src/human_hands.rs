//! Human hands: the unified layout itself (48 values), with gaze.

use vlia_core::action_layout::{
    Fingertip, fingertip_range, unified_from_slice, wrist_position_range,
};
use vlia_core::{ActionMask, Embodiment, Hand, JointSpec, LayoutKind, Result, UnifiedVector};

/// Registry name.
pub const NAME: &str = "human_hands";

/// Positions are bounded at 2 m from the camera: anything farther is a tracking error.
const POSITION_BOUND: f32 = 2.0;

/// Human hands. Both layouts are the identity: the unified layout *is* the human one.
#[derive(Clone, Debug)]
pub struct HumanHands {
    layout: LayoutKind,
    joints: Vec<JointSpec>,
}

impl HumanHands {
    pub fn new(layout: LayoutKind) -> Self {
        let mut joints = Vec::with_capacity(48);
        for hand in Hand::BOTH {
            let side = match hand {
                Hand::Left => "left",
                Hand::Right => "right",
            };
            for axis in ["x", "y", "z"] {
                joints.push(JointSpec::new(
                    format!("{side}_wrist_{axis}"),
                    -POSITION_BOUND,
                    POSITION_BOUND,
                    "m",
                ));
            }
            for i in 0..6 {
                joints.push(JointSpec::new(
                    format!("{side}_wrist_rot6d_{i}"),
                    -1.0,
                    1.0,
                    "rotation matrix entry",
                ));
            }
            for finger in Fingertip::ALL {
                let f = format!("{finger:?}").to_lowercase();
                for axis in ["x", "y", "z"] {
                    joints.push(JointSpec::new(
                        format!("{side}_{f}_tip_{axis}"),
                        -POSITION_BOUND,
                        POSITION_BOUND,
                        "m",
                    ));
                }
            }
            debug_assert_eq!(joints.len(), fingertip_range(hand, Fingertip::Little).end);
        }
        HumanHands { layout, joints }
    }
}

impl Embodiment for HumanHands {
    fn name(&self) -> &str {
        NAME
    }

    fn layout(&self) -> LayoutKind {
        self.layout
    }

    fn joints(&self) -> &[JointSpec] {
        &self.joints
    }

    fn has_gaze(&self) -> bool {
        true
    }

    fn to_unified(&self, native: &[f32]) -> Result<UnifiedVector> {
        unified_from_slice("human hand vector", native)
    }

    fn from_unified(&self, unified: &UnifiedVector, _seed: Option<&[f32]>) -> Result<Vec<f32>> {
        Ok(unified.to_vec())
    }

    fn action_mask(&self) -> ActionMask {
        ActionMask::ALL
    }

    /// Wrist and fingertip positions of both hands (not the rotations).
    fn delta_mask(&self) -> ActionMask {
        ActionMask::from_ranges(
            &Hand::BOTH
                .iter()
                .flat_map(|&h| {
                    std::iter::once(wrist_position_range(h))
                        .chain(Fingertip::ALL.iter().map(move |&f| fingertip_range(h, f)))
                })
                .collect::<Vec<_>>(),
        )
    }
}

/// The registry factory.
pub fn factory(layout: LayoutKind) -> Result<std::sync::Arc<dyn Embodiment>> {
    Ok(std::sync::Arc::new(HumanHands::new(layout)))
}
