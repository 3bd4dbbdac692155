//! Training samples and inference observations.

use std::collections::BTreeMap;

use crate::action_layout::{ActionMask, HandMask, UnifiedVector};
use crate::error::{CoreError, Result, check_finite};
use crate::gaze::{GazeLabel, GazePoint};
use crate::image::Image;

/// The images of a frame's cameras other than the gaze camera, by camera name
/// (`[model] cameras`). A camera the model takes but the frame lacks (human clips have
/// one camera) is simply absent: its block of the prefix is masked out.
pub type Views = BTreeMap<String, Image>;

/// One training example in the unified layout, whatever embodiment it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// The gaze camera's image at time t (the egocentric camera of human clips, the head
    /// camera of robots): the intention is a pixel of it.
    pub image: Image,
    /// The frame's other cameras.
    pub views: Views,
    /// The task instruction.
    pub instruction: String,
    /// Registry name of the embodiment that produced the sample.
    pub embodiment: String,
    /// State s_t in the unified layout.
    pub state: UnifiedVector,
    /// Action chunk a_{t..t+H} in the unified layout, `[H]`.
    pub actions: Vec<UnifiedVector>,
    /// Which dimensions are real for this embodiment.
    pub action_mask: ActionMask,
    /// Hand presence per action step, `[H]` (all present for robots).
    pub hand_masks: Vec<HandMask>,
    /// `[H]`, true for the steps past the episode's end, which repeat its last action
    /// (LeRobot's `action_is_pad`; built by [`crate::action_chunk::ChunkSteps`]).
    pub action_is_pad: Vec<bool>,
    /// Gaze point at time t with its mask (invalid for robot data).
    pub gaze: GazeLabel,
}

impl Sample {
    /// Action horizon H.
    pub fn horizon(&self) -> usize {
        self.actions.len()
    }

    /// The loss mask of action step `step`: the embodiment's mask with absent hands cleared.
    pub fn loss_mask(&self, step: usize) -> ActionMask {
        let hands = self.hand_masks.get(step).copied().unwrap_or(HandMask::NONE);
        self.action_mask.with_hands(hands)
    }

    /// Checks internal consistency: a non-empty chunk, one hand mask and one padding flag
    /// per step, finite values, and a finite gaze point when the gaze is valid.
    pub fn validate(&self) -> Result<()> {
        if self.actions.is_empty() {
            return Err(CoreError::invalid(
                "a sample needs at least one action step",
            ));
        }
        if self.hand_masks.len() != self.actions.len() {
            return Err(CoreError::invalid(format!(
                "sample has {} action steps but {} hand masks",
                self.actions.len(),
                self.hand_masks.len()
            )));
        }
        if self.action_is_pad.len() != self.actions.len() {
            return Err(CoreError::invalid(format!(
                "sample has {} action steps but {} padding flags",
                self.actions.len(),
                self.action_is_pad.len()
            )));
        }
        check_finite("sample state", &self.state)?;
        for (i, a) in self.actions.iter().enumerate() {
            check_finite(&format!("sample action step {i}"), a)?;
        }
        if self.gaze.valid && !self.gaze.point.is_finite() {
            return Err(CoreError::invalid(format!(
                "sample gaze is marked valid but is not finite: {:?}",
                self.gaze.point
            )));
        }
        Ok(())
    }
}

/// What a policy sees at inference time: the embodiment's *native* state, not the unified
/// one (the policy converts through its embodiment).
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// The gaze camera's image, any size (the policy fits it to the model's input).
    pub image: Image,
    /// The other cameras the robot has, by name.
    pub views: Views,
    pub instruction: String,
    /// Registry name of the embodiment acting.
    pub embodiment: String,
    /// Native state vector of that embodiment.
    pub state: Vec<f32>,
    /// An intention (pixel of `image`) to act on instead of predicting one: the oracle
    /// row of the ablation, or a person steering the robot. `None` = predict it.
    pub intention: Option<GazePoint>,
}
