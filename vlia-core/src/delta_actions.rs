//! Actions relative to the current state: on an embodiment's `delta_mask` dimensions,
//! every action of a chunk is stored as `action - state` for learning and turned back
//! with `+ state` at inference. The GazeVLA authors (and openpi for ALOHA) learn deltas:
//! "stay where you are" becomes zero, and the model spends its capacity on the motion.

use crate::action_layout::{ActionMask, UNIFIED_DIM, UnifiedVector};
use crate::sample::Sample;

/// Subtracts the sample's state from its actions on `mask` (before normalisation).
pub fn to_delta(sample: &mut Sample, mask: &ActionMask) {
    let state = sample.state;
    for action in &mut sample.actions {
        subtract(action, &state, mask);
    }
}

fn subtract(action: &mut UnifiedVector, state: &UnifiedVector, mask: &ActionMask) {
    for i in (0..UNIFIED_DIM).filter(|&i| mask.is_set(i)) {
        action[i] -= state[i];
    }
}

/// Adds `state` (unified, not normalised) back to a predicted chunk on `mask` (after
/// unnormalisation).
pub fn from_delta(chunk: &mut [UnifiedVector], state: &UnifiedVector, mask: &ActionMask) {
    for action in chunk {
        for i in (0..UNIFIED_DIM).filter(|&i| mask.is_set(i)) {
            action[i] += state[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action_layout::HandMask;
    use crate::gaze::{GazeLabel, ImageSize};
    use crate::image::Image;

    #[test]
    fn round_trip_on_the_mask_only() {
        let mut state = [0.0f32; UNIFIED_DIM];
        state[0] = 0.5;
        state[1] = -0.25;
        let mut action = [1.0f32; UNIFIED_DIM];
        action[0] = 0.75;
        let mut mask = ActionMask::NONE;
        mask.0[0] = true;
        let mut sample = Sample {
            image: Image::black(ImageSize::new(4, 4).unwrap()),
            views: Default::default(),
            instruction: String::new(),
            embodiment: "x".into(),
            state,
            actions: vec![action; 2],
            action_mask: ActionMask::ALL,
            hand_masks: vec![HandMask::BOTH; 2],
            action_is_pad: vec![false; 2],
            gaze: GazeLabel::MISSING,
        };
        to_delta(&mut sample, &mask);
        assert_eq!(sample.actions[1][0], 0.25);
        assert_eq!(sample.actions[1][1], 1.0, "dimension 1 is not in the mask");
        from_delta(&mut sample.actions, &state, &mask);
        assert_eq!(sample.actions, vec![action; 2]);
    }
}
