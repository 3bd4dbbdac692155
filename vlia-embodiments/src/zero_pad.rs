//! The paper's zero-padding layout, shared by every robot: native values first, zeros
//! after. Bodies that offer nothing else are plain [`ZeroPadBody`]s.

use std::sync::Arc;

use vlia_core::action_layout::{zero_pad, zero_unpad};
use vlia_core::embodiment::{check_native_len, unsupported_layout};
use vlia_core::{ActionMask, Embodiment, JointSpec, LayoutKind, Result, UnifiedVector};

/// Native -> unified by zero padding, after checking length and finiteness.
pub fn pad<E: Embodiment + ?Sized>(body: &E, native: &[f32]) -> Result<UnifiedVector> {
    check_native_len(body, native)?;
    zero_pad(native)
}

/// Unified -> native: the first `action_dim` values.
pub fn unpad<E: Embodiment + ?Sized>(body: &E, unified: &UnifiedVector) -> Result<Vec<f32>> {
    zero_unpad(unified, body.action_dim())
}

/// The first `action_dim` dimensions are real.
pub fn mask<E: Embodiment + ?Sized>(body: &E) -> ActionMask {
    // Built-in bodies have at most 48 native dims (checked by the registry tests).
    ActionMask::first(body.action_dim()).unwrap_or(ActionMask::NONE)
}

/// A body described by its joints alone, in the zero-padding layout.
#[derive(Clone, Debug)]
pub struct ZeroPadBody {
    name: &'static str,
    joints: Vec<JointSpec>,
}

impl ZeroPadBody {
    pub fn new(name: &'static str, joints: Vec<JointSpec>) -> Self {
        ZeroPadBody { name, joints }
    }

    /// A registry factory that builds this body for `zero_pad` and explains, with `why`,
    /// that the aligned layout is not offered.
    pub fn factory(
        name: &'static str,
        joints: fn() -> Vec<JointSpec>,
        why: &'static str,
    ) -> impl Fn(LayoutKind) -> Result<Arc<dyn Embodiment>> + Send + Sync + 'static {
        move |layout| match layout {
            LayoutKind::ZeroPad => {
                Ok(Arc::new(ZeroPadBody::new(name, joints())) as Arc<dyn Embodiment>)
            }
            LayoutKind::Aligned => Err(unsupported_layout(name, layout, why)),
        }
    }
}

impl Embodiment for ZeroPadBody {
    fn name(&self) -> &str {
        self.name
    }

    fn layout(&self) -> LayoutKind {
        LayoutKind::ZeroPad
    }

    fn joints(&self) -> &[JointSpec] {
        &self.joints
    }

    fn to_unified(&self, native: &[f32]) -> Result<UnifiedVector> {
        pad(self, native)
    }

    fn from_unified(&self, unified: &UnifiedVector, _seed: Option<&[f32]>) -> Result<Vec<f32>> {
        unpad(self, unified)
    }

    fn action_mask(&self) -> ActionMask {
        mask(self)
    }
}
