//! Layer normalisation over the last dimension, fused: `y = (x - mean) r` with
//! `r = 1 / sqrt(var + eps)`, and `dx = r (dy - mean(dy) - y mean(dy y))`, one pass each
//! way per row. Burn's autodiff has no backward for its `layer_norm` op and runs the
//! backend's default decomposition (two means, a subtraction, a product, a square root,
//! a division) with a graph node per step.

use burn::nn::LayerNorm;
use burn::prelude::*;

use super::{FusedUnary, Route, Saved, apply, lanes, route};

#[derive(Clone, Copy, Debug)]
struct LayerNormalize {
    epsilon: f32,
}

impl LayerNormalize {
    /// Mean and `1 / sqrt(var + eps)` of one row.
    #[inline(always)]
    fn moments(&self, x: &[f32]) -> (f32, f32) {
        let n = x.len() as f32;
        let mean = lanes::sum(x) / n;
        let var = lanes::sum_of(x, |v| (v - mean) * (v - mean)) / n;
        (mean, 1.0 / (var + self.epsilon).sqrt())
    }
}

impl FusedUnary for LayerNormalize {
    const SAVES: Saved = Saved::Input;

    fn row_len(shape: &[usize]) -> usize {
        shape.last().copied().unwrap_or(1)
    }

    #[inline(always)]
    fn forward(&self, _row: usize, x: &[f32], out: &mut [f32]) {
        let (mean, r) = self.moments(x);
        lanes::map_into(out, x, |v| (v - mean) * r);
    }

    #[inline(always)]
    fn backward(&self, _row: usize, x: &[f32], grad: &[f32], out: &mut [f32]) {
        let (mean, r) = self.moments(x);
        let n = x.len() as f32;
        let grad_mean = lanes::sum(grad) / n;
        let projection = lanes::sum_of_pairs(x, grad, |v, g| (v - mean) * r * g) / n;
        lanes::map_pairs_into(out, x, grad, |v, g| {
            r * (g - grad_mean - (v - mean) * r * projection)
        });
    }
}

/// `norm` (Burn's `LayerNorm`, whose epsilon is private, hence the argument: the value
/// it was configured with) applied to `x`: on flex the normalisation is the fused
/// kernel and the scale and shift are two broadcast operations; elsewhere Burn's own
/// `LayerNorm::forward` (a backend op on wgpu).
pub fn layer_norm<const D: usize>(norm: &LayerNorm, epsilon: f64, x: Tensor<D>) -> Tensor<D> {
    if route(&x) == Route::Composed {
        return norm.forward(x);
    }
    let kernel = LayerNormalize {
        epsilon: epsilon as f32,
    };
    // Other routes returned Burn's whole LayerNorm above.
    let normalized = apply(kernel, x, |_| {
        unreachable!("the composed route is Burn's LayerNorm")
    });
    let mut shape = [1usize; D];
    shape[D - 1] = norm.gamma.val().dims()[0];
    let scaled = normalized * norm.gamma.val().reshape(shape);
    match &norm.beta {
        Some(beta) => scaled + beta.val().reshape(shape),
        None => scaled,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{max_abs_difference, value_and_grad};
    use burn::module::Param;
    use burn::nn::LayerNormConfig;
    use burn::tensor::Distribution;

    #[test]
    fn the_avx2_build_gives_the_baseline_bits() {
        let x = super::super::spread_values(45 * 4, 5.0);
        let grad = super::super::spread_values(45 * 4, 1.0);
        let kernel = LayerNormalize { epsilon: 1e-6 };
        super::super::assert_dispatch_matches_baseline(&kernel, &x, &grad, 45);
    }

    #[test]
    fn matches_burns_layer_norm_and_its_gradient() {
        let device = Device::flex().autodiff();
        let mut norm = LayerNormConfig::new(48).with_epsilon(1e-6).init(&device);
        // Non-trivial scale and shift (fresh leaves, so that both backward passes below
        // can reach them), so that their broadcast is checked too.
        let around = |mean| Tensor::<1>::random([48], Distribution::Normal(mean, 0.5), &device);
        norm.gamma = Param::from_tensor(around(1.0));
        norm.beta = Some(Param::from_tensor(around(0.0)));
        let x = Tensor::<3>::random([2, 9, 48], Distribution::Normal(1.5, 3.0), &device);
        let w = Tensor::<3>::random([2, 9, 48], Distribution::Normal(0.0, 1.0), &device);
        let (ours, our_grad) = value_and_grad(|x| layer_norm(&norm, 1e-6, x), &x, &w);
        let (burns, burn_grad) = value_and_grad(|x| norm.forward(x), &x, &w);
        let errors = (
            max_abs_difference(&ours, &burns),
            max_abs_difference(&our_grad, &burn_grad),
        );
        println!("max |difference| to Burn's LayerNorm: values, gradients {errors:?}");
        assert!(errors.0 < 1e-5 && errors.1 < 1e-5, "{errors:?}");
    }
}
