//! The paper's zero-padding layout, shared by every robot: native values first, zeros
//! after.

use vlia_core::action_layout::{zero_pad, zero_unpad};
use vlia_core::embodiment::check_native_len;
use vlia_core::{ActionMask, Embodiment, Result, UnifiedVector};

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
    // Built-in bodies have at most 48 native dims, checked when they are constructed.
    ActionMask::first(body.action_dim()).unwrap_or(ActionMask::NONE)
}
