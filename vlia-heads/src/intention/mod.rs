//! Intention heads: how a gaze point becomes tokens the VLM predicts, chosen by config
//! (`[model.intention_head] kind = ...`).

mod axis_bins;
mod fourier_embedding;
mod grid_bins;
mod loc_tokens;
mod no_intention;

use std::sync::Arc;

use burn::prelude::*;
use burn::tensor::activation::log_softmax;

use crate::config::IntentionHeadConfig;
pub use axis_bins::AxisBins;
pub use fourier_embedding::fourier_table;
pub use grid_bins::GridBins;
pub use loc_tokens::LocTokens;
pub use no_intention::NoIntention;
use vlia_core::{CoreError, GazePoint, ImageSize, IntentionHead, Result};

/// The head a config names.
pub fn intention_head(config: &IntentionHeadConfig) -> Arc<dyn IntentionHead> {
    match *config {
        IntentionHeadConfig::AxisBins { bins } => Arc::new(AxisBins::new(bins)),
        IntentionHeadConfig::GridBins { bins } => Arc::new(GridBins::new(bins)),
        IntentionHeadConfig::LocTokens => Arc::new(LocTokens),
        IntentionHeadConfig::None => Arc::new(NoIntention),
    }
}

/// The bin of a coordinate `value` in `0..extent` split into `bins` equal bins; values
/// outside the image fall into the border bins.
pub(crate) fn bin_of(value: f32, extent: u32, bins: u32) -> u32 {
    let u = value / extent as f32;
    ((u * bins as f32).floor().max(0.0) as u32).min(bins - 1)
}

/// The centre of bin `b`, in pixels.
pub(crate) fn bin_centre(b: u32, extent: u32, bins: u32) -> f32 {
    (b as f32 + 0.5) / bins as f32 * extent as f32
}

pub(crate) fn check_point(gaze: GazePoint) -> Result<()> {
    if !gaze.is_finite() {
        return Err(CoreError::invalid(format!(
            "cannot encode a non-finite gaze point {gaze:?}"
        )));
    }
    Ok(())
}

pub(crate) fn check_tokens(tokens: &[u32], expected: usize, classes: usize) -> Result<()> {
    if tokens.len() != expected || tokens.iter().any(|&t| t as usize >= classes) {
        return Err(CoreError::invalid(format!(
            "expected {expected} intention tokens in 0..{classes}, got {tokens:?}"
        )));
    }
    Ok(())
}

/// Next-token cross-entropy averaged over tokens, then over the samples whose
/// `gaze_mask` is 1. Masked samples are multiplied by exactly 0, so they contribute
/// neither value nor gradient.
///
/// # Shapes
/// - logits: `[batch, tokens, classes]`; targets: `[batch, tokens]`; gaze_mask: `[batch]`
/// - output: `[1]`
pub fn masked_cross_entropy(
    logits: Tensor<3>,
    targets: Tensor<2, Int>,
    gaze_mask: Tensor<1>,
) -> Tensor<1> {
    let [b, t, _] = logits.dims();
    let log_probs = log_softmax(logits, 2);
    let picked = log_probs
        .gather(2, targets.reshape([b, t, 1]))
        .reshape([b, t]);
    masked_negative_mean(picked, gaze_mask)
}

/// The negated mean over tokens of `log_likelihood` `[batch, tokens]`, averaged over the
/// samples whose `gaze_mask` is 1 (the reduction both cross-entropies share).
fn masked_negative_mean(log_likelihood: Tensor<2>, gaze_mask: Tensor<1>) -> Tensor<1> {
    let [b, _] = log_likelihood.dims();
    let per_sample = log_likelihood.mean_dim(1).reshape([b]).neg();
    let weight = gaze_mask.clone().sum().clamp_min(1.0);
    (per_sample * gaze_mask).sum().div(weight)
}

/// [`masked_cross_entropy`] against target distributions `soft` `[batch, tokens,
/// classes]` instead of class ids: `-sum_c q_c log p_c` per token, averaged the same way.
pub fn masked_soft_cross_entropy(
    logits: Tensor<3>,
    soft: Tensor<3>,
    gaze_mask: Tensor<1>,
) -> Tensor<1> {
    let [b, t, _] = logits.dims();
    let log_probs = log_softmax(logits, 2);
    let expected = (log_probs * soft).sum_dim(2).reshape([b, t]);
    masked_negative_mean(expected, gaze_mask)
}

/// Shared by the heads: the loss of a head with `tokens` tokens, or exactly zero (with the
/// logits still in the graph) for a head without tokens.
pub(crate) fn head_loss(
    tokens: usize,
    logits: Tensor<3>,
    targets: Tensor<2, Int>,
    gaze_mask: Tensor<1>,
) -> Tensor<1> {
    if tokens == 0 {
        return logits.sum().mul_scalar(0.0).reshape([1]);
    }
    masked_cross_entropy(logits, targets, gaze_mask)
}

/// Image size check shared by the heads.
pub(crate) fn size_ok(image: ImageSize) -> Result<ImageSize> {
    ImageSize::new(image.width, image.height)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::IntentionHeadConfig;

    fn heads() -> Vec<Arc<dyn IntentionHead>> {
        [
            IntentionHeadConfig::AxisBins { bins: 32 },
            IntentionHeadConfig::GridBins { bins: 16 },
            IntentionHeadConfig::LocTokens,
        ]
        .iter()
        .map(intention_head)
        .collect()
    }

    #[test]
    fn tokens_round_trip_to_within_half_a_bin() {
        let size = ImageSize::new(64, 48).unwrap();
        for head in heads() {
            let bins_x = match head.tokens_per_intention() {
                1 => (head.num_classes() as f32).sqrt(),
                _ => head.num_classes() as f32,
            };
            let half_x = size.width as f32 / bins_x / 2.0 + 1e-4;
            let half_y = size.height as f32 / bins_x / 2.0 + 1e-4;
            for i in 0..500 {
                let p = GazePoint::new((i as f32 * 7.31) % 64.0, (i as f32 * 3.17) % 48.0);
                let tokens = head.encode(p, size).unwrap();
                assert_eq!(tokens.len(), head.tokens_per_intention());
                let back = head.decode(&tokens, size).unwrap();
                assert!(
                    (back.x - p.x).abs() <= half_x && (back.y - p.y).abs() <= half_y,
                    "{head:?}: {p:?} -> {tokens:?} -> {back:?}"
                );
            }
            // Off-image points clamp to the border bins; bad tokens are errors.
            let t = head.encode(GazePoint::new(-5.0, 1e6), size).unwrap();
            assert!(head.decode(&t, size).is_ok());
            assert!(
                head.decode(&[u32::MAX; 2][..head.tokens_per_intention()], size)
                    .is_err()
            );
            assert!(head.encode(GazePoint::new(f32::NAN, 0.0), size).is_err());
        }
        let none = intention_head(&IntentionHeadConfig::None);
        assert_eq!(none.tokens_per_intention(), 0);
        assert!(
            none.encode(GazePoint::new(1.0, 1.0), size)
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn soft_targets_are_gaussians_around_the_label() {
        let size = ImageSize::new(64, 64).unwrap();
        let gaze = GazePoint::new(20.7, 41.2);
        for head in heads() {
            let tokens = head.encode(gaze, size).unwrap();
            // sigma 0: exactly the one-hot encoding.
            let hard = head.soft_targets(gaze, size, 0.0).unwrap();
            for (row, &t) in hard.iter().zip(&tokens) {
                assert_eq!(row.iter().sum::<f32>(), 1.0);
                assert_eq!(row[t as usize], 1.0, "{head:?}");
            }
            let soft = head.soft_targets(gaze, size, 2.0).unwrap();
            assert_eq!(soft.len(), head.tokens_per_intention());
            for (position, (row, &t)) in soft.iter().zip(&tokens).enumerate() {
                assert_eq!(row.len(), head.num_classes());
                assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{head:?}");
                // The label's own bin is the most likely, and weight falls with the
                // decoded point's distance from the label.
                let best = (0..row.len()).max_by(|&a, &b| row[a].total_cmp(&row[b]));
                assert_eq!(best, Some(t as usize), "{head:?} token {position}");
                let distance: Vec<f32> = (0..row.len())
                    .map(|class| {
                        let mut probe = tokens.clone();
                        probe[position] = class as u32;
                        head.decode(&probe, size).unwrap().distance(gaze)
                    })
                    .collect();
                let mut by_distance: Vec<usize> = (0..row.len()).collect();
                by_distance.sort_by(|&a, &b| distance[a].total_cmp(&distance[b]));
                for pair in by_distance.windows(2) {
                    assert!(row[pair[0]] + 1e-7 >= row[pair[1]], "{head:?}: {pair:?}");
                }
            }
        }
        // Axis bins of 2 px, sigma 2 px: the neighbour's weight is exp(-(d1^2 - d0^2) / 8).
        let axis = intention_head(&IntentionHeadConfig::AxisBins { bins: 32 });
        let at_centre = GazePoint::new(21.0, 41.0); // the centre of x bin 10
        let row = &axis.soft_targets(at_centre, size, 2.0).unwrap()[0];
        let ratio = row[11] / row[10];
        assert!((ratio - (-4.0f32 / 8.0).exp()).abs() < 1e-5, "{ratio}");
        assert!((row[9] - row[11]).abs() < 1e-7);
    }

    #[test]
    fn soft_cross_entropy_with_one_hot_targets_is_the_cross_entropy() {
        let device = Device::flex();
        let logits = Tensor::<3>::random(
            [3, 2, 5],
            burn::tensor::Distribution::Normal(0.0, 2.0),
            &device,
        );
        let targets = [[1i64, 4], [0, 2], [3, 3]];
        let mut one_hot = vec![0.0f32; 3 * 2 * 5];
        for (i, row) in targets.iter().enumerate() {
            for (k, &t) in row.iter().enumerate() {
                one_hot[(i * 2 + k) * 5 + t as usize] = 1.0;
            }
        }
        let ids = Tensor::<1, Int>::from_ints(targets.as_flattened(), &device).reshape([3, 2]);
        let soft = Tensor::<1>::from_floats(one_hot.as_slice(), &device).reshape([3, 2, 5]);
        let mask = Tensor::<1>::from_floats([1.0, 0.0, 1.0], &device);
        let hard = masked_cross_entropy(logits.clone(), ids, mask.clone()).into_scalar::<f32>();
        let smooth = masked_soft_cross_entropy(logits, soft, mask).into_scalar::<f32>();
        assert!((hard - smooth).abs() < 1e-5, "{hard} vs {smooth}");
    }

    #[test]
    fn expected_decoding_is_the_mean_of_each_token_distribution() {
        let size = ImageSize::new(64, 64).unwrap();
        // Axis bins: x split evenly between bins 0 and 2 -> the centre of bin 1; y sure.
        let axis = intention_head(&IntentionHeadConfig::AxisBins { bins: 32 });
        let mut x = vec![0.0f32; 32];
        x[0] = 0.5;
        x[2] = 0.5;
        let mut y = vec![0.0f32; 32];
        y[10] = 1.0;
        let p = axis.decode_expected(&[x, y.clone()], size).unwrap();
        assert!(
            (p.x - 3.0).abs() < 1e-5 && (p.y - 21.0).abs() < 1e-5,
            "{p:?}"
        );
        // A sure distribution decodes like argmax.
        let mut sure = vec![0.0f32; 32];
        sure[7] = 1.0;
        let p = axis.decode_expected(&[sure, y], size).unwrap();
        assert_eq!(p, axis.decode(&[7, 10], size).unwrap());
        // Grid bins: one token moves both coordinates.
        let grid = intention_head(&IntentionHeadConfig::GridBins { bins: 4 });
        let mut cells = vec![0.0f32; 16];
        cells[0] = 0.5; // (0, 0)
        cells[15] = 0.5; // (3, 3)
        let p = grid.decode_expected(&[cells], size).unwrap();
        assert!(
            (p.x - 32.0).abs() < 1e-4 && (p.y - 32.0).abs() < 1e-4,
            "{p:?}"
        );
        // Wrong shapes are errors, not panics.
        assert!(axis.decode_expected(&[vec![1.0; 32]], size).is_err());
        assert!(
            axis.decode_expected(&[vec![1.0; 3], vec![1.0; 3]], size)
                .is_err()
        );
    }

    #[test]
    fn masked_samples_get_no_gradient() {
        let device = Device::flex().autodiff();
        let logits = Tensor::<3>::random(
            [3, 2, 5],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        )
        .require_grad();
        let targets = Tensor::<2, Int>::from_ints([[1, 2], [3, 4], [0, 0]], &device);
        let mask = Tensor::<1>::from_floats([1.0, 0.0, 1.0], &device);
        let loss = masked_cross_entropy(logits.clone(), targets, mask);
        let grads = loss.backward();
        let g = logits.grad(&grads).unwrap();
        let per_sample: Vec<f32> = g
            .abs()
            .sum_dim(2)
            .sum_dim(1)
            .reshape([3])
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(per_sample[1], 0.0, "{per_sample:?}");
        assert!(per_sample[0] > 0.0 && per_sample[2] > 0.0);
        assert!(loss.into_scalar::<f32>() > 0.0);
    }
}
