//! One token per gaze point naming a cell of a `bins` x `bins` grid (row-major).

use burn::prelude::*;
use vlia_core::{GazePoint, ImageSize, IntentionHead, Result};

use super::{bin_centre, bin_of, check_point, check_tokens, head_loss, size_ok};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridBins {
    bins: u32,
}

impl GridBins {
    pub fn new(bins: u32) -> Self {
        GridBins { bins: bins.max(1) }
    }
}

impl IntentionHead for GridBins {
    fn tokens_per_intention(&self) -> usize {
        1
    }

    fn num_classes(&self) -> usize {
        (self.bins * self.bins) as usize
    }

    fn encode(&self, gaze: GazePoint, image: ImageSize) -> Result<Vec<u32>> {
        check_point(gaze)?;
        let image = size_ok(image)?;
        let (col, row) = (
            bin_of(gaze.x, image.width, self.bins),
            bin_of(gaze.y, image.height, self.bins),
        );
        Ok(vec![row * self.bins + col])
    }

    fn decode(&self, tokens: &[u32], image: ImageSize) -> Result<GazePoint> {
        check_tokens(tokens, 1, self.num_classes())?;
        let (row, col) = (tokens[0] / self.bins, tokens[0] % self.bins);
        Ok(GazePoint::new(
            bin_centre(col, image.width, self.bins),
            bin_centre(row, image.height, self.bins),
        ))
    }

    fn loss(&self, logits: Tensor<3>, targets: Tensor<2, Int>, gaze_mask: Tensor<1>) -> Tensor<1> {
        head_loss(1, logits, targets, gaze_mask)
    }
}
