//! The unified 48-D action layout shared by every embodiment.
//!
//! Per hand (24 values): wrist position (3), wrist rotation in 6-D form (6), then the
//! thumb, index, middle, ring and little fingertip positions (3 each). The left hand
//! comes first (indices 0..24), the right hand second (24..48). This is the order of the
//! GazeVLA authors' released code. Positions are metres in the camera frame of the first
//! frame of a clip; the 6-D rotation is the first two *columns* of the rotation matrix
//! (see [`crate::rotation`]).
//!
//! Robots write their native joint vectors into this space through an
//! [`crate::Embodiment`]: either zero-padded into the first dimensions (the paper's
//! choice) or aligned with the human slots.

use std::ops::Range;

use crate::error::{CoreError, Result, check_finite};

/// Length of the unified action/state vector.
pub const UNIFIED_DIM: usize = 48;
/// Values per hand in the unified layout.
pub const HAND_DIM: usize = 24;
/// A vector in the unified layout.
pub type UnifiedVector = [f32; UNIFIED_DIM];

/// One of the two hands (or, for robots, arms).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hand {
    Left,
    Right,
}

impl Hand {
    /// Both hands, in layout order.
    pub const BOTH: [Hand; 2] = [Hand::Left, Hand::Right];

    /// Index of this hand's first value in the unified vector.
    pub const fn offset(self) -> usize {
        match self {
            Hand::Left => 0,
            Hand::Right => HAND_DIM,
        }
    }
}

/// The five fingertips, in layout order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Fingertip {
    Thumb,
    Index,
    Middle,
    Ring,
    Little,
}

impl Fingertip {
    /// All fingertips, in layout order.
    pub const ALL: [Fingertip; 5] = [
        Fingertip::Thumb,
        Fingertip::Index,
        Fingertip::Middle,
        Fingertip::Ring,
        Fingertip::Little,
    ];
}

/// Range of one hand's 24 values.
pub const fn hand_range(hand: Hand) -> Range<usize> {
    hand.offset()..hand.offset() + HAND_DIM
}

/// Range of a wrist position (3 values).
pub const fn wrist_position_range(hand: Hand) -> Range<usize> {
    hand.offset()..hand.offset() + 3
}

/// Range of a wrist rotation in 6-D form (6 values).
pub const fn wrist_rotation_range(hand: Hand) -> Range<usize> {
    hand.offset() + 3..hand.offset() + 9
}

/// Range of one fingertip position (3 values).
pub const fn fingertip_range(hand: Hand, finger: Fingertip) -> Range<usize> {
    let start = hand.offset() + 9 + 3 * finger as usize;
    start..start + 3
}

/// Which of the 48 dimensions carry real values for an embodiment (or a sample).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActionMask(pub [bool; UNIFIED_DIM]);

impl ActionMask {
    /// Every dimension is real (human hands).
    pub const ALL: ActionMask = ActionMask([true; UNIFIED_DIM]);
    /// No dimension is real.
    pub const NONE: ActionMask = ActionMask([false; UNIFIED_DIM]);

    /// The first `n` dimensions are real (a zero-padded robot of `n` native dims).
    pub fn first(n: usize) -> Result<Self> {
        if n > UNIFIED_DIM {
            return Err(CoreError::invalid(format!(
                "cannot mask the first {n} dimensions of a {UNIFIED_DIM}-D layout"
            )));
        }
        let mut mask = [false; UNIFIED_DIM];
        mask[..n].fill(true);
        Ok(ActionMask(mask))
    }

    /// Real exactly in the given ranges.
    pub fn from_ranges(ranges: &[Range<usize>]) -> Self {
        let mut mask = [false; UNIFIED_DIM];
        for range in ranges {
            for i in range.clone().filter(|&i| i < UNIFIED_DIM) {
                mask[i] = true;
            }
        }
        ActionMask(mask)
    }

    /// Whether dimension `index` is real.
    pub fn is_set(&self, index: usize) -> bool {
        self.0.get(index).copied().unwrap_or(false)
    }

    /// Number of real dimensions.
    pub fn count(&self) -> usize {
        self.0.iter().filter(|&&b| b).count()
    }

    /// This mask with the dimensions of absent hands cleared. For robots the hand mask is
    /// all-present, so this leaves zero-padded layouts untouched.
    pub fn with_hands(&self, hands: HandMask) -> ActionMask {
        let mut mask = self.0;
        for hand in Hand::BOTH {
            if !hands.is_present(hand) {
                mask[hand_range(hand)].fill(false);
            }
        }
        ActionMask(mask)
    }

    /// The mask as 0.0 / 1.0 weights, ready to multiply a loss.
    pub fn as_weights(&self) -> [f32; UNIFIED_DIM] {
        self.0.map(|b| if b { 1.0 } else { 0.0 })
    }
}

/// Presence of the left and right hand in a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct HandMask {
    pub left: bool,
    pub right: bool,
}

impl HandMask {
    /// Both hands present (also what robots report).
    pub const BOTH: HandMask = HandMask {
        left: true,
        right: true,
    };
    /// Neither hand visible.
    pub const NONE: HandMask = HandMask {
        left: false,
        right: false,
    };

    /// Whether `hand` is present.
    pub fn is_present(&self, hand: Hand) -> bool {
        match hand {
            Hand::Left => self.left,
            Hand::Right => self.right,
        }
    }
}

/// Zero-pads a native vector (a robot's joints) into the unified layout: native value `i`
/// goes to unified dimension `i`, the rest are 0. Errors when `native` is longer than the
/// layout or holds a non-finite value.
pub fn zero_pad(native: &[f32]) -> Result<UnifiedVector> {
    if native.len() > UNIFIED_DIM {
        return Err(CoreError::invalid(format!(
            "a native vector of {} values does not fit the {UNIFIED_DIM}-D unified layout",
            native.len()
        )));
    }
    check_finite("native vector", native)?;
    let mut unified = [0.0; UNIFIED_DIM];
    unified[..native.len()].copy_from_slice(native);
    Ok(unified)
}

/// Inverse of [`zero_pad`]: the first `native_dim` values.
pub fn zero_unpad(unified: &UnifiedVector, native_dim: usize) -> Result<Vec<f32>> {
    if native_dim > UNIFIED_DIM {
        return Err(CoreError::invalid(format!(
            "native dimension {native_dim} exceeds the {UNIFIED_DIM}-D unified layout"
        )));
    }
    Ok(unified[..native_dim].to_vec())
}

/// Converts a slice to a unified vector, checking its length and finiteness.
pub fn unified_from_slice(what: &str, values: &[f32]) -> Result<UnifiedVector> {
    crate::error::check_finite_len(what, values, UNIFIED_DIM)?;
    let mut unified = [0.0; UNIFIED_DIM];
    unified.copy_from_slice(values);
    Ok(unified)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_tile_the_layout_exactly_once() {
        let mut seen = [0u8; UNIFIED_DIM];
        for hand in Hand::BOTH {
            for i in wrist_position_range(hand).chain(wrist_rotation_range(hand)) {
                seen[i] += 1;
            }
            for finger in Fingertip::ALL {
                for i in fingertip_range(hand, finger) {
                    seen[i] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "{seen:?}");
        assert_eq!(fingertip_range(Hand::Right, Fingertip::Little), 45..48);
        assert_eq!(wrist_rotation_range(Hand::Left), 3..9);
    }

    #[test]
    fn zero_pad_round_trips_and_rejects_bad_input() {
        let native: Vec<f32> = (0..14).map(|i| i as f32 * 0.5 - 3.0).collect();
        let unified = zero_pad(&native).unwrap();
        assert!(unified[14..].iter().all(|&v| v == 0.0));
        assert_eq!(zero_unpad(&unified, 14).unwrap(), native);
        assert!(zero_pad(&[0.0; 49]).is_err());
        assert!(zero_pad(&[0.0, f32::NAN]).is_err());
        assert!(zero_unpad(&unified, 49).is_err());
    }

    #[test]
    fn hand_mask_clears_absent_hand() {
        let mask = ActionMask::ALL.with_hands(HandMask {
            left: false,
            right: true,
        });
        assert_eq!(mask.count(), HAND_DIM);
        assert!(!mask.is_set(0) && mask.is_set(24));
        let robot = ActionMask::first(14).unwrap().with_hands(HandMask::BOTH);
        assert_eq!(robot.count(), 14);
        assert!(ActionMask::first(49).is_err());
    }
}
