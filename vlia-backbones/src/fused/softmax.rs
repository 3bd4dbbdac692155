//! Softmax over the last dimension, fused: one pass forward (max, exponentials and their
//! sum, normalisation, per row) and one backward, `dx = y * (dy - sum(dy * y))`. With a
//! mask, masked entries get probability 0 directly (no float bias tensor is built and
//! added), and their gradient is 0 since `y` is.

use std::sync::Arc;

use burn::prelude::*;

use super::{FusedUnary, Route, Saved, apply, lanes, route};

/// A boolean mask (`true` = masked) broadcast over the rows of `[batch, heads, q, k]`
/// scores: its own batch and head dimensions are 1 or the scores'.
#[derive(Debug)]
struct RowMask {
    masked: Vec<bool>,
    /// The mask's batch and head sizes.
    batch: usize,
    heads: usize,
    /// The scores' head count and query length.
    score_heads: usize,
    queries: usize,
}

impl RowMask {
    /// The mask row of score row number `row`.
    #[inline(always)]
    fn row(&self, row: usize, len: usize) -> &[bool] {
        let q = row % self.queries;
        let h = (row / self.queries) % self.score_heads;
        let b = row / (self.queries * self.score_heads);
        let b = if self.batch == 1 { 0 } else { b };
        let h = if self.heads == 1 { 0 } else { h };
        let start = ((b * self.heads + h) * self.queries + q) * len;
        &self.masked[start..start + len]
    }
}

#[derive(Clone, Debug)]
struct SoftmaxLast {
    mask: Option<Arc<RowMask>>,
}

impl FusedUnary for SoftmaxLast {
    const SAVES: Saved = Saved::Output;

    fn row_len(shape: &[usize]) -> usize {
        shape.last().copied().unwrap_or(1)
    }

    #[inline(always)]
    fn forward(&self, row: usize, x: &[f32], out: &mut [f32]) {
        // The max starts at f32::MIN, as Burn's attention clamps, so that a row masked
        // everywhere with -inf gives zeros rather than NaN.
        match &self.mask {
            None => {
                let max = lanes::max(x);
                lanes::map_into(out, x, |v| lanes::exp(v - max));
            }
            Some(mask) => {
                let masked = mask.row(row, x.len());
                let max = lanes::max_unmasked(x, masked);
                for ((o, &v), &m) in out.iter_mut().zip(x).zip(masked) {
                    *o = if m { 0.0 } else { lanes::exp(v - max) };
                }
            }
        }
        // A fully masked row sums to 0 and stays all zeros.
        let inv = 1.0 / lanes::sum(out).max(f32::MIN_POSITIVE);
        for o in out {
            *o *= inv;
        }
    }

    #[inline(always)]
    fn backward(&self, _row: usize, y: &[f32], grad: &[f32], out: &mut [f32]) {
        let dot = lanes::sum_of_pairs(y, grad, |y, g| y * g);
        lanes::map_pairs_into(out, y, grad, |y, g| y * (g - dot));
    }
}

/// Softmax over the last dimension (fused on flex, see [`super`]).
pub fn softmax_last<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    apply(SoftmaxLast { mask: None }, x, |x| {
        burn::tensor::activation::softmax(x, D - 1)
    })
}

/// Softmax of attention scores `[batch, heads, q, k]` over the keys, with the entries
/// where `mask` (`[batch or 1, heads or 1, q, k]`) is `true` left out. On flex the masked
/// entries get exactly 0; elsewhere (`composed`) the caller adds a very negative bias,
/// which agrees wherever a row keeps at least one key.
pub fn masked_softmax_last(
    scores: Tensor<4>,
    mask: Tensor<4, Bool>,
    composed: impl FnOnce(Tensor<4>, Tensor<4, Bool>) -> Tensor<4>,
) -> Tensor<4> {
    let [b, h, q, k] = scores.dims();
    let [mb, mh, mq, mk] = mask.dims();
    let broadcasts = (mb == b || mb == 1) && (mh == h || mh == 1) && (mq, mk) == (q, k);
    if route(&scores) == Route::Composed || !broadcasts {
        return composed(scores, mask);
    }
    let masked = match mask
        .clone()
        .into_data()
        .convert::<bool>()
        .try_to_vec::<bool>()
    {
        Ok(masked) => masked,
        Err(_) => return composed(scores, mask),
    };
    let kernel = SoftmaxLast {
        mask: Some(Arc::new(RowMask {
            masked,
            batch: mb,
            heads: mh,
            score_heads: h,
            queries: q,
        })),
    };
    apply(kernel, scores, move |scores| composed(scores, mask))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{max_abs_difference, value_and_grad};
    use burn::tensor::Distribution;

    #[test]
    fn matches_burns_softmax_and_its_gradient() {
        let device = Device::flex().autodiff();
        let x = Tensor::<3>::random([3, 5, 76], Distribution::Normal(0.0, 4.0), &device);
        // Masked scores as attention writes them: a very negative finite value.
        let masked = Tensor::<3, Bool>::from_bool(
            TensorData::new((0..3 * 5 * 76).map(|i| i % 7 == 3).collect(), [3, 5, 76]),
            &device,
        );
        let x = x.mask_fill(masked, f32::MIN);
        let w = Tensor::<3>::random([3, 5, 76], Distribution::Normal(0.0, 1.0), &device);
        let (ours, our_grad) = value_and_grad(softmax_last, &x, &w);
        let (burns, burn_grad) =
            value_and_grad(|x| burn::tensor::activation::softmax(x, 2), &x, &w);
        let (value_error, grad_error) = (
            max_abs_difference(&ours, &burns),
            max_abs_difference(&our_grad, &burn_grad),
        );
        println!(
            "max |difference| to Burn's softmax: values {value_error:e}, gradients {grad_error:e}"
        );
        assert!(value_error < 1e-6 && grad_error < 1e-6);
        // Rows sum to one; masked entries get exactly zero.
        for (i, row) in ours.chunks(76).enumerate() {
            let sum: f32 = row.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "row {i} sums to {sum}");
        }
        assert!(
            ours.iter()
                .enumerate()
                .all(|(i, &p)| i % 7 != 3 || p == 0.0)
        );
    }

    /// The masked kernel against a bias added before the plain softmax, for masks that
    /// broadcast over the batch, over the heads, or neither.
    #[test]
    fn masked_softmax_matches_an_added_bias_for_every_broadcast() {
        let device = Device::flex().autodiff();
        let shape = [2, 3, 5, 6];
        let x = Tensor::<4>::random(shape, Distribution::Normal(0.0, 2.0), &device);
        let w = Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
        for mask_shape in [[2, 1, 5, 6], [1, 1, 5, 6], [2, 3, 5, 6]] {
            let n: usize = mask_shape.iter().product();
            // Every row keeps key 0.
            let masked = (0..n).map(|i| i % 6 != 0 && (i * 7) % 5 < 2).collect();
            let mask = Tensor::<4, Bool>::from_bool(TensorData::new(masked, mask_shape), &device);
            let biased = |x: Tensor<4>, mask: Tensor<4, Bool>| {
                let bias = Tensor::<4>::zeros(mask.dims(), &device).mask_fill(mask, f32::MIN);
                softmax_last(x + bias)
            };
            let (fused, fused_grad) = value_and_grad(
                |x| masked_softmax_last(x, mask.clone(), |_, _| panic!("flex is fused")),
                &x,
                &w,
            );
            let (composed, composed_grad) = value_and_grad(|x| biased(x, mask.clone()), &x, &w);
            let errors = (
                max_abs_difference(&fused, &composed),
                max_abs_difference(&fused_grad, &composed_grad),
            );
            assert!(
                errors.0 < 1e-6 && errors.1 < 1e-6,
                "mask {mask_shape:?}: {errors:?}"
            );
        }
    }

    /// Masked and unmasked, rows of a length that is not a multiple of the lanes.
    #[test]
    fn the_avx2_build_gives_the_baseline_bits() {
        let (rows, len) = (2 * 3 * 11, 29);
        let x = super::super::spread_values(rows * len, 30.0);
        let grad = super::super::spread_values(rows * len, 1.0);
        let plain = SoftmaxLast { mask: None };
        super::super::assert_dispatch_matches_baseline(&plain, &x, &grad, len);
        let masked = SoftmaxLast {
            mask: Some(Arc::new(RowMask {
                masked: (0..2 * 11 * len).map(|i| (i * 5) % 7 < 2).collect(),
                batch: 2,
                heads: 1,
                score_heads: 3,
                queries: 11,
            })),
        };
        super::super::assert_dispatch_matches_baseline(&masked, &x, &grad, len);
    }

    #[test]
    fn the_inference_path_agrees_and_fully_masked_rows_are_zero() {
        let device = Device::flex();
        let x = Tensor::<2>::from_floats(
            [
                [1.0, 2.0, 3.0],
                [f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY],
            ],
            &device,
        );
        let y: Vec<f32> = softmax_last(x).into_data().try_to_vec().unwrap();
        let e = [1.0f32.exp(), 2.0f32.exp(), 3.0f32.exp()];
        let s: f32 = e.iter().sum();
        assert!(
            max_abs_difference(&y[..3], &[e[0] / s, e[1] / s, e[2] / s]) < 1e-6,
            "{y:?}"
        );
        assert_eq!(&y[3..], &[0.0, 0.0, 0.0]);
    }
}
