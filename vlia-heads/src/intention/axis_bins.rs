//! Two tokens per gaze point, an x bin then a y bin, each one of `bins` per axis.

use burn::prelude::*;
use vlia_core::{GazePoint, ImageSize, IntentionHead, Result};

use super::{bin_centre, bin_of, check_point, check_tokens, head_loss, size_ok};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AxisBins {
    bins: u32,
}

impl AxisBins {
    pub fn new(bins: u32) -> Self {
        AxisBins { bins: bins.max(1) }
    }
}

impl IntentionHead for AxisBins {
    fn tokens_per_intention(&self) -> usize {
        2
    }

    fn num_classes(&self) -> usize {
        self.bins as usize
    }

    fn encode(&self, gaze: GazePoint, image: ImageSize) -> Result<Vec<u32>> {
        check_point(gaze)?;
        let image = size_ok(image)?;
        Ok(vec![
            bin_of(gaze.x, image.width, self.bins),
            bin_of(gaze.y, image.height, self.bins),
        ])
    }

    fn decode(&self, tokens: &[u32], image: ImageSize) -> Result<GazePoint> {
        check_tokens(tokens, 2, self.num_classes())?;
        Ok(GazePoint::new(
            bin_centre(tokens[0], image.width, self.bins),
            bin_centre(tokens[1], image.height, self.bins),
        ))
    }

    fn loss(&self, logits: Tensor<3>, targets: Tensor<2, Int>, gaze_mask: Tensor<1>) -> Tensor<1> {
        head_loss(2, logits, targets, gaze_mask)
    }
}
