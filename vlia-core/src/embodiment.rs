//! The embodiment plug-in trait: how a body's native action/state vectors map into the
//! unified 48-D layout and back.

use crate::action_layout::{ActionMask, HandMask, UnifiedVector};
use crate::error::{CoreError, Result};

/// How a robot's native vector is placed in the unified layout.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    Hash,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum LayoutKind {
    /// The paper's choice: native values in the first dimensions, zeros after.
    #[default]
    ZeroPad,
    /// End-effector pose in the human wrist slots and gripper fingers in the thumb and
    /// index fingertip slots, so human and robot dimensions share meaning. Needs the
    /// robot's forward (and inverse) kinematics.
    Aligned,
}

impl LayoutKind {
    /// The name used in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            LayoutKind::ZeroPad => "zero_pad",
            LayoutKind::Aligned => "aligned",
        }
    }
}

/// One native degree of freedom.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct JointSpec {
    pub name: String,
    /// Lower and upper limit in `unit`.
    pub lower: f32,
    pub upper: f32,
    /// Unit of the value, e.g. "rad", "m", "normalised".
    pub unit: &'static str,
}

impl JointSpec {
    pub fn new(name: impl Into<String>, lower: f32, upper: f32, unit: &'static str) -> Self {
        JointSpec {
            name: name.into(),
            lower,
            upper,
            unit,
        }
    }
}

/// A body that produces demonstrations or executes actions: human hands, a bimanual arm,
/// a humanoid. Implement this in any crate and register it with a
/// [`crate::Registry`] to use it from config; nothing in the core has to change.
// `from_unified` takes `&self` on purpose: the conversion depends on the body.
#[allow(clippy::wrong_self_convention)]
pub trait Embodiment: Send + Sync + std::fmt::Debug {
    /// The registry name, as written in config files.
    fn name(&self) -> &str;

    /// The layout this instance was built with.
    fn layout(&self) -> LayoutKind;

    /// Native action dimensions, in order, with limits.
    fn joints(&self) -> &[JointSpec];

    /// Native action dimension.
    fn action_dim(&self) -> usize {
        self.joints().len()
    }

    /// Native state dimension (equal to the action dimension for every built-in body).
    fn state_dim(&self) -> usize {
        self.action_dim()
    }

    /// Whether demonstrations of this body carry gaze labels.
    fn has_gaze(&self) -> bool {
        false
    }

    /// Native action (or state) vector -> unified layout. Errors on a wrong length or a
    /// non-finite value.
    fn to_unified(&self, native: &[f32]) -> Result<UnifiedVector>;

    /// Unified layout -> native vector. `seed` is the current native state where one is
    /// known; layouts that need inverse kinematics start their search there.
    fn from_unified(&self, unified: &UnifiedVector, seed: Option<&[f32]>) -> Result<Vec<f32>>;

    /// Which unified dimensions carry real values.
    fn action_mask(&self) -> ActionMask;

    /// Unified dimensions whose actions are learned relative to the current state
    /// (positions and joint angles; not grippers or rotations) when `data.delta_actions`
    /// is on, as the GazeVLA authors and openpi's ALOHA configs do. Default: none.
    fn delta_mask(&self) -> ActionMask {
        ActionMask::NONE
    }

    /// Hand presence this body reports (robots always have both "hands").
    fn hand_mask(&self) -> HandMask {
        HandMask::BOTH
    }

    /// A whole action chunk back to native vectors; each step seeds the next, starting
    /// from `current_state`.
    fn chunk_from_unified(
        &self,
        chunk: &[UnifiedVector],
        current_state: &[f32],
    ) -> Result<Vec<Vec<f32>>> {
        let mut seed = current_state.to_vec();
        let mut out = Vec::with_capacity(chunk.len());
        for step in chunk {
            let native = self.from_unified(step, Some(&seed))?;
            seed.clone_from(&native);
            out.push(native);
        }
        Ok(out)
    }

    /// Clamps a native vector to the joint limits in place.
    fn clamp_to_limits(&self, native: &mut [f32]) -> Result<()> {
        check_native_len(self, native)?;
        for (v, j) in native.iter_mut().zip(self.joints()) {
            *v = v.clamp(j.lower, j.upper);
        }
        Ok(())
    }
}

/// Checks a native vector against an embodiment's action dimension and finiteness.
pub fn check_native_len<E: Embodiment + ?Sized>(embodiment: &E, native: &[f32]) -> Result<()> {
    crate::error::check_finite_len(
        &format!("native vector of `{}`", embodiment.name()),
        native,
        embodiment.action_dim(),
    )
}

/// An error for a layout an embodiment does not offer.
pub fn unsupported_layout(name: &str, layout: LayoutKind, why: &str) -> CoreError {
    CoreError::invalid(format!(
        "embodiment `{name}` does not offer the `{}` layout: {why}",
        layout.as_str()
    ))
}
