//! The tanh-approximate GELU, fused: `y = x * s` with `s = sigmoid(2u)`,
//! `u = sqrt(2/pi) (x + 0.044715 x^3)`, and `dy/dx = s + x s (1 - s) 2u'`, one exponential
//! per element each way (the composed form evaluates it in the forward and again in the
//! sigmoid's backward, around a dozen other passes).

use burn::prelude::*;

use super::{FusedUnary, Saved, apply, lanes};
use crate::activation::{CUBIC, TWO_SQRT_2_OVER_PI, gelu_tanh_composed};

#[derive(Clone, Copy, Debug)]
struct GeluTanh;

/// `s = sigmoid(2u)` at `x`.
#[inline(always)]
fn gate(x: f32) -> f32 {
    let k = TWO_SQRT_2_OVER_PI as f32;
    let u2 = x * (k + (k * CUBIC as f32) * x * x);
    // exp overflows to +inf for very negative u2, which gives s = 0, the limit.
    1.0 / (1.0 + lanes::exp(-u2))
}

impl FusedUnary for GeluTanh {
    const SAVES: Saved = Saved::Input;

    fn row_len(shape: &[usize]) -> usize {
        shape.iter().product()
    }

    #[inline(always)]
    fn forward(&self, _row: usize, x: &[f32], out: &mut [f32]) {
        lanes::map_into(out, x, |x| x * gate(x));
    }

    #[inline(always)]
    fn backward(&self, _row: usize, x: &[f32], grad: &[f32], out: &mut [f32]) {
        let k = TWO_SQRT_2_OVER_PI as f32;
        let k3 = 3.0 * k * CUBIC as f32;
        lanes::map_pairs_into(out, x, grad, |x, g| {
            let s = gate(x);
            let du2 = k + k3 * x * x;
            g * (s + x * s * (1.0 - s) * du2)
        });
    }
}

/// Tanh-approximate GELU, elementwise (fused on flex, see [`super`]).
pub fn gelu_tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    apply(GeluTanh, x, gelu_tanh_composed)
}

#[cfg(test)]
mod tests {
    use super::super::{assert_dispatch_matches_baseline, spread_values};
    use super::*;

    /// Values and gradients against an f64 reference are tested in `crate::activation`.
    #[test]
    fn the_avx2_build_gives_the_baseline_bits() {
        let x = spread_values(1003, 12.0);
        let grad = spread_values(1003, 2.0);
        assert_dispatch_matches_baseline(&GeluTanh, &x, &grad, 1003);
    }
}
