//! Rotary position embeddings in the rotate-half convention of HF Gemma: the head
//! dimension is split into two halves `(x1, x2)` rotated as `(x1 cos - x2 sin,
//! x2 cos + x1 sin)` with frequency `base^(-2i/d)` for index `i` of each half. Burn's
//! `nn::RotaryEncoding` rotates interleaved pairs instead, which does not match
//! checkpoints.

use std::sync::Arc;

use burn::prelude::*;

use crate::fused::rotary::{RotationTables, rotate};

/// The rotation of every position of a forward pass: cos and sin of
/// `position * base^(-2i/d)`, `[batch, 1, seq, head_dim]`. Computed once per pass and
/// shared by every layer's queries and keys (recomputing them per layer was ~2.6% of a
/// 6-block training step, in `sinf`/`cosf` alone). On flex the rotation is the fused
/// kernel of [`crate::fused::rotary`], which reads the same values from `tables`.
#[derive(Clone, Debug)]
pub struct Rotary {
    cos: Tensor<4>,
    sin: Tensor<4>,
    tables: Option<Arc<RotationTables>>,
}

impl Rotary {
    /// The rotations of integer `positions` `[batch, seq]` for heads of `head_dim`
    /// (even).
    pub fn new(positions: Tensor<2, Int>, head_dim: usize, base: f64) -> Self {
        let [b, s] = positions.dims();
        let (d, half) = (head_dim, head_dim / 2);
        let device = positions.device();
        let inv_freq: Vec<f32> = (0..half)
            .map(|i| (base.powf(-2.0 * i as f64 / d as f64)) as f32)
            .collect();
        let inv_freq = Tensor::<1>::from_floats(inv_freq.as_slice(), &device).reshape([1, 1, half]);
        let angles = positions.float().reshape([b, s, 1]).mul(inv_freq); // [b, s, half]
        let tables = RotationTables::of(&angles);
        let angles = Tensor::cat(vec![angles.clone(), angles], 2).reshape([b, 1, s, d]);
        Rotary {
            cos: angles.clone().cos(),
            sin: angles.sin(),
            tables,
        }
    }

    /// Rotates `x` `[batch, heads, seq, head_dim]`.
    pub fn apply(&self, x: Tensor<4>) -> Tensor<4> {
        match &self.tables {
            Some(tables) => rotate(x, tables, |x| self.apply_composed(x)),
            None => self.apply_composed(x),
        }
    }

    /// [`Rotary::apply`] from Burn's operations.
    fn apply_composed(&self, x: Tensor<4>) -> Tensor<4> {
        let half = x.dims()[3] / 2;
        let x1 = x.clone().narrow(3, 0, half);
        let x2 = x.clone().narrow(3, half, half);
        let rotated = Tensor::cat(vec![x2.neg(), x1], 3);
        x.mul(self.cos.clone()) + rotated.mul(self.sin.clone())
    }
}

/// Applies RoPE to `x` at integer `positions` (one-off; a forward pass builds one
/// [`Rotary`] for all its layers).
///
/// # Shapes
/// - x: `[batch, heads, seq, head_dim]` (head_dim even)
/// - positions: `[batch, seq]`
/// - output: like `x`
pub fn apply_rotary(x: Tensor<4>, positions: Tensor<2, Int>, base: f64) -> Tensor<4> {
    let d = x.dims()[3];
    Rotary::new(positions, d, base).apply(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_preserves_norms_and_relative_angles() {
        let device = Device::flex();
        let x = Tensor::<4>::random(
            [1, 1, 2, 8],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        );
        // The same vector at positions (3, 5) and (10, 12): equal dot products.
        let q = x.clone().narrow(2, 0, 1);
        let pair = Tensor::cat(vec![q.clone(), q], 2);
        let dot = |p: [i64; 2]| {
            let pos = Tensor::<2, Int>::from_ints([p], &device);
            let r = apply_rotary(pair.clone(), pos, 10000.0);
            (r.clone().narrow(2, 0, 1) * r.narrow(2, 1, 1))
                .sum()
                .into_scalar::<f32>()
        };
        assert!((dot([3, 5]) - dot([10, 12])).abs() < 1e-4);
        let pos = Tensor::<2, Int>::from_ints([[0, 7]], &device);
        let r = apply_rotary(x.clone(), pos, 10000.0);
        let norm = |t: Tensor<4>| t.powf_scalar(2.0).sum().into_scalar::<f32>();
        assert!((norm(r.clone()) - norm(x.clone())).abs() < 1e-3);
        // Position 0 is the identity.
        let first = (r.narrow(2, 0, 1) - x.narrow(2, 0, 1))
            .abs()
            .max()
            .into_scalar::<f32>();
        assert!(first < 1e-6);
    }

    /// The fused rotation (flex) against the composed one, values and gradients.
    #[test]
    fn the_fused_rotation_matches_the_composed_one() {
        use crate::test_util::{max_abs_difference, value_and_grad};
        let device = Device::flex().autodiff();
        let normal = burn::tensor::Distribution::Normal(0.0, 1.0);
        let x = Tensor::<4>::random([2, 3, 5, 8], normal, &device);
        let w = Tensor::<4>::random([2, 3, 5, 8], normal, &device);
        let positions = Tensor::<2, Int>::from_ints([[0, 1, 2, 9, 40], [3, 3, 7, 8, 100]], &device);
        let rotary = Rotary::new(positions, 8, 10000.0);
        assert!(rotary.tables.is_some(), "flex takes the fused rotation");
        let (fused, fused_grad) = value_and_grad(|x| rotary.apply(x), &x, &w);
        let (composed, composed_grad) = value_and_grad(|x| rotary.apply_composed(x), &x, &w);
        let (value_error, grad_error) = (
            max_abs_difference(&fused, &composed),
            max_abs_difference(&fused_grad, &composed_grad),
        );
        println!(
            "max |difference| fused - composed: values {value_error:e}, gradients {grad_error:e}"
        );
        assert!(value_error < 1e-6 && grad_error < 1e-6);
    }
}
