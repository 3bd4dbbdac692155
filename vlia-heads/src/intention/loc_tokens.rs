//! PaliGemma's location tokens: `<locNNNN>` with 1024 bins per axis, y first then x, as
//! PaliGemma writes detection boxes. Token ids here are bin indices; in a PaliGemma
//! vocabulary `<loc0000>` is id [`LOC_TOKEN_BASE`].

use burn::prelude::*;
use vlia_core::{GazePoint, ImageSize, IntentionHead, Result};

use super::{bin_centre, bin_of, check_point, check_tokens, head_loss, size_ok};

/// Bins per axis.
pub const LOC_BINS: u32 = 1024;
/// Vocabulary id of `<loc0000>` in PaliGemma's tokenizer.
pub const LOC_TOKEN_BASE: u32 = 256_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LocTokens;

impl LocTokens {
    /// PaliGemma vocabulary id of a location bin.
    pub fn vocab_id(bin: u32) -> u32 {
        LOC_TOKEN_BASE + bin.min(LOC_BINS - 1)
    }
}

impl IntentionHead for LocTokens {
    fn tokens_per_intention(&self) -> usize {
        2
    }

    fn num_classes(&self) -> usize {
        LOC_BINS as usize
    }

    fn encode(&self, gaze: GazePoint, image: ImageSize) -> Result<Vec<u32>> {
        check_point(gaze)?;
        let image = size_ok(image)?;
        Ok(vec![
            bin_of(gaze.y, image.height, LOC_BINS),
            bin_of(gaze.x, image.width, LOC_BINS),
        ])
    }

    fn decode(&self, tokens: &[u32], image: ImageSize) -> Result<GazePoint> {
        check_tokens(tokens, 2, self.num_classes())?;
        Ok(GazePoint::new(
            bin_centre(tokens[1], image.width, LOC_BINS),
            bin_centre(tokens[0], image.height, LOC_BINS),
        ))
    }

    fn loss(&self, logits: Tensor<3>, targets: Tensor<2, Int>, gaze_mask: Tensor<1>) -> Tensor<1> {
        head_loss(2, logits, targets, gaze_mask)
    }
}
