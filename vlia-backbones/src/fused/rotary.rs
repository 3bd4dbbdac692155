//! Rotary position embedding, fused: each head row `(x1, x2)` becomes
//! `(x1 cos - x2 sin, x2 cos + x1 sin)` in one pass, and the backward is the rotation by
//! the opposite angle, `(g1 cos + g2 sin, g2 cos - g1 sin)`. The composed form is a
//! negation, a concatenation, two broadcast products and a sum each way.

use std::sync::Arc;

use burn::prelude::*;

use super::{FusedUnary, Route, Saved, apply, route};

/// cos and sin of every (sequence, position, frequency) of a forward pass,
/// `[batch, seq, head_dim / 2]` row-major.
#[derive(Debug)]
pub struct RotationTables {
    batch: usize,
    seq: usize,
    half: usize,
    cos: Vec<f32>,
    sin: Vec<f32>,
}

impl RotationTables {
    /// The tables of `angles` `[batch, seq, head_dim / 2]`, if the fused kernel will run
    /// on that device and dtype (else `None`: the caller keeps the composed form).
    pub fn of(angles: &Tensor<3>) -> Option<Arc<Self>> {
        if route(angles) == Route::Composed {
            return None;
        }
        let [batch, seq, half] = angles.dims();
        let values = |t: Tensor<3>| t.into_data().convert::<f32>().try_to_vec::<f32>().ok();
        Some(Arc::new(RotationTables {
            batch,
            seq,
            half,
            cos: values(angles.clone().cos())?,
            sin: values(angles.clone().sin())?,
        }))
    }
}

#[derive(Clone, Debug)]
struct Rotate {
    tables: Arc<RotationTables>,
    heads: usize,
}

impl Rotate {
    /// cos and sin of the position of row number `row` of `[batch, heads, seq, _]`.
    #[inline(always)]
    fn angles(&self, row: usize) -> (&[f32], &[f32]) {
        let t = &self.tables;
        let (batch, position) = (row / (self.heads * t.seq), row % t.seq);
        let start = (batch * t.seq + position) * t.half;
        let range = start..start + t.half;
        (&t.cos[range.clone()], &t.sin[range])
    }

    /// Writes `x` rotated by the row's angles (or by their opposites when `inverse`)
    /// into `out`.
    #[inline(always)]
    fn rotate(&self, row: usize, x: &[f32], inverse: bool, out: &mut [f32]) {
        let (cos, sin) = self.angles(row);
        let sign = if inverse { -1.0 } else { 1.0 };
        let (x1, x2) = x.split_at(cos.len());
        let (out1, out2) = out.split_at_mut(cos.len());
        let halves = out1.iter_mut().zip(out2).zip(x1.iter().zip(x2));
        for (((o1, o2), (&a, &b)), (&c, &s)) in halves.zip(cos.iter().zip(sin)) {
            *o1 = a * c - sign * b * s;
            *o2 = b * c + sign * a * s;
        }
    }
}

impl FusedUnary for Rotate {
    const SAVES: Saved = Saved::Nothing;

    fn row_len(shape: &[usize]) -> usize {
        shape.last().copied().unwrap_or(1)
    }

    #[inline(always)]
    fn forward(&self, row: usize, x: &[f32], out: &mut [f32]) {
        self.rotate(row, x, false, out);
    }

    #[inline(always)]
    fn backward(&self, row: usize, _: &[f32], grad: &[f32], out: &mut [f32]) {
        self.rotate(row, grad, true, out);
    }
}

/// Rotates `x` `[batch, heads, seq, 2 * half]` by `tables` (fused on flex, see
/// [`super`]); `composed` is the same rotation from Burn's operations, used where the
/// kernel does not run or the shapes do not match the tables.
pub fn rotate(
    x: Tensor<4>,
    tables: &Arc<RotationTables>,
    composed: impl FnOnce(Tensor<4>) -> Tensor<4>,
) -> Tensor<4> {
    let [batch, heads, seq, dim] = x.dims();
    let t = tables.as_ref();
    if (batch, seq, dim) != (t.batch, t.seq, 2 * t.half) {
        return composed(x);
    }
    let kernel = Rotate {
        tables: Arc::clone(tables),
        heads,
    };
    apply(kernel, x, composed)
}
