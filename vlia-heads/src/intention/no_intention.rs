//! No intention tokens: the pi0-like baseline and the "w/o intention" ablations.

use burn::prelude::*;
use vlia_core::{CoreError, GazePoint, ImageSize, IntentionHead, Result};

use super::head_loss;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NoIntention;

impl IntentionHead for NoIntention {
    fn tokens_per_intention(&self) -> usize {
        0
    }

    fn num_classes(&self) -> usize {
        1
    }

    fn encode(&self, _gaze: GazePoint, _image: ImageSize) -> Result<Vec<u32>> {
        Ok(Vec::new())
    }

    fn decode(&self, _tokens: &[u32], _image: ImageSize) -> Result<GazePoint> {
        Err(CoreError::invalid(
            "the `none` intention head predicts no gaze point",
        ))
    }

    fn loss(&self, logits: Tensor<3>, targets: Tensor<2, Int>, gaze_mask: Tensor<1>) -> Tensor<1> {
        head_loss(0, logits, targets, gaze_mask)
    }
}
