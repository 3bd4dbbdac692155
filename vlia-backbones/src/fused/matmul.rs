//! The batched matrix product of attention, `y = scale * a b` over `[.., m, k] x [.., k, n]`
//! with equal batch dimensions, fused: the scale is gemm's product factor (not a pass over
//! `a`), outputs are `Vec<f32>`s Burn takes without a copy, and the backward pass is
//! `da = scale * dy b^T`, `db = scale * a^T dy` from the saved operands, one node in all.
//!
//! Why: the attention scores (`q k^T / sqrt(d)`) and values (`weights v`) went through
//! flex's matmul, which zeroes and copies every output ([`super::linear`] says why), and
//! the scale on the queries was a separate pass with its own node and backward.
//! Operands are read in place with their strides, so `k.swap_dims(2, 3)` costs nothing.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::{Autodiff, Flex};
use burn::prelude::*;

use super::gemm::{Matrix, matmul_into};
use super::{FlexTensor, Route, route};

type AutodiffTensor = burn::backend::tensor::FloatTensor<Autodiff<Flex>>;

/// `(lhs * scale).matmul(rhs)`, fused on flex when both have the same batch dimensions
/// (see [`super`]); anything else (broadcast batches, other backends) is Burn's matmul.
pub fn scaled_matmul<const D: usize>(lhs: Tensor<D>, rhs: Tensor<D>, scale: f32) -> Tensor<D> {
    let (lhs_dims, rhs_dims) = (lhs.dims(), rhs.dims());
    let lhs_route = route(&lhs);
    let fusable = D >= 2
        && lhs_route == route(&rhs)
        && lhs_dims[..D - 2] == rhs_dims[..D - 2]
        && lhs_dims[D - 1] == rhs_dims[D - 2];
    match lhs_route {
        Route::FusedAutodiff if fusable => {
            let lhs = lhs.try_into_primitive::<Autodiff<Flex>>().expect("routed");
            let rhs = rhs.try_into_primitive::<Autodiff<Flex>>().expect("routed");
            Tensor::from_primitive::<Autodiff<Flex>>(forward_autodiff(lhs, rhs, scale))
        }
        Route::Fused if fusable => {
            let lhs = lhs.try_into_primitive::<Flex>().expect("routed");
            let rhs = rhs.try_into_primitive::<Flex>().expect("routed");
            Tensor::from_primitive::<Flex>(forward(&lhs, &rhs, scale))
        }
        _ if scale == 1.0 => lhs.matmul(rhs),
        _ => (lhs * scale).matmul(rhs),
    }
}

/// The matrices of a flex tensor `[.., rows, cols]` read in place, one per batch index in
/// row-major order; `None` for layouts gemm cannot read (negative strides).
pub(super) fn matrices(t: &FlexTensor) -> Option<Vec<Matrix<'_>>> {
    let layout = t.layout();
    let (shape, strides) = (layout.shape(), layout.strides());
    let rank = shape.len();
    let strides: Vec<usize> = strides
        .iter()
        .map(|&s| usize::try_from(s).ok())
        .collect::<Option<_>>()?;
    let data = &t.storage::<f32>()[layout.start_offset()..];
    let batch = &shape[..rank - 2];
    let offsets = (0..batch.iter().product()).map(|mut index: usize| {
        let mut offset = 0;
        for (size, stride) in batch.iter().zip(&strides).rev() {
            offset += (index % size) * stride;
            index /= size;
        }
        offset
    });
    Some(
        offsets
            .map(|offset| Matrix {
                // Clamped so that slicing cannot panic; `matmul_into` refuses a matrix
                // that then reaches outside its slice.
                data: &data[offset.min(data.len())..],
                rows: shape[rank - 2],
                cols: shape[rank - 1],
                row_stride: strides[rank - 2],
                col_stride: strides[rank - 1],
            })
            .collect(),
    )
}

/// `f` of `t`'s matrices, copying `t` first only if gemm cannot read it in place.
pub(super) fn with_matrices<R>(t: &FlexTensor, f: impl FnOnce(&[Matrix]) -> R) -> R {
    match matrices(t) {
        Some(matrices) => f(&matrices),
        None => f(&matrices(&t.to_contiguous()).expect("contiguous")),
    }
}

/// `scale * op(lhs_i) op(rhs_i)` for every batch index `i`, into one row-major buffer of
/// `shape` (`[.., m, n]`), where `op` transposes a matrix where the caller asks.
fn batched_product(
    lhs: &[Matrix],
    rhs: &[Matrix],
    scale: f32,
    shape: Vec<usize>,
    [transpose_lhs, transpose_rhs]: [bool; 2],
) -> FlexTensor {
    let rank = shape.len();
    let matrix_len = shape[rank - 2] * shape[rank - 1];
    let mut out = vec![0.0; lhs.len() * matrix_len];
    for ((out, &a), &b) in out.chunks_mut(matrix_len.max(1)).zip(lhs).zip(rhs) {
        matmul_into(
            out,
            false,
            scale,
            orient(a, transpose_lhs),
            orient(b, transpose_rhs),
        );
    }
    FlexTensor::from_data(TensorData::new(out, shape))
}

/// `m`, or its transpose.
fn orient(m: Matrix, transpose: bool) -> Matrix {
    if transpose { m.transposed() } else { m }
}

fn forward(lhs: &FlexTensor, rhs: &FlexTensor, scale: f32) -> FlexTensor {
    let mut shape = lhs.layout().shape().to_vec();
    *shape.last_mut().expect("rank >= 2") = *rhs.layout().shape().last().expect("rank >= 2");
    with_matrices(lhs, |a| {
        with_matrices(rhs, |b| batched_product(a, b, scale, shape, [false, false]))
    })
}

/// The operands the backward pass needs: `rhs` for `d lhs` (if `lhs` is tracked) and
/// `lhs` for `d rhs` (if `rhs` is tracked), as views in their own layouts.
#[derive(Debug, Clone)]
struct MatmulState {
    lhs: Option<FlexTensor>,
    rhs: Option<FlexTensor>,
    lhs_shape: Vec<usize>,
    rhs_shape: Vec<usize>,
    scale: f32,
}

#[derive(Debug)]
struct MatmulNode;

impl Backward<Flex, 2> for MatmulNode {
    type State = MatmulState;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<Flex>(&ops.node).to_contiguous();
        let state = ops.state;
        let [lhs_node, rhs_node] = ops.parents;
        with_matrices(&grad, |dy| {
            if let Some(node) = lhs_node {
                let rhs = state.rhs.as_ref().expect("saved for a tracked lhs");
                let d_lhs = with_matrices(rhs, |b| {
                    batched_product(dy, b, state.scale, state.lhs_shape.clone(), [false, true])
                });
                grads.register::<Flex>(node.id, d_lhs);
            }
            if let Some(node) = rhs_node {
                let lhs = state.lhs.as_ref().expect("saved for a tracked rhs");
                let d_rhs = with_matrices(lhs, |a| {
                    batched_product(a, dy, state.scale, state.rhs_shape.clone(), [true, false])
                });
                grads.register::<Flex>(node.id, d_rhs);
            }
        });
    }
}

fn forward_autodiff(lhs: AutodiffTensor, rhs: AutodiffTensor, scale: f32) -> AutodiffTensor {
    let (lhs_tracked, rhs_tracked) = (lhs.is_tracked(), rhs.is_tracked());
    let (lhs, lhs_node) = lhs.into_parts();
    let (rhs, rhs_node) = rhs.into_parts();
    let output = forward(&lhs, &rhs, scale);
    match MatmulNode
        .prepare::<NoCheckpointing>([lhs_node, rhs_node])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let state = MatmulState {
                lhs_shape: lhs.layout().shape().to_vec(),
                rhs_shape: rhs.layout().shape().to_vec(),
                lhs: rhs_tracked.then_some(lhs),
                rhs: lhs_tracked.then_some(rhs),
                scale,
            };
            prep.finish(state, output)
        }
        OpsKind::UnTracked(prep) => prep.finish(output),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_difference;
    use burn::tensor::Distribution;

    /// Output and the gradients of both operands under `sum(f(a, b) * w)`, flattened.
    fn output_and_grads(
        a: &Tensor<4>,
        b: &Tensor<4>,
        w: &Tensor<4>,
        f: impl Fn(Tensor<4>, Tensor<4>) -> Tensor<4>,
    ) -> [Vec<f32>; 3] {
        let (a, b) = (a.clone().require_grad(), b.clone().require_grad());
        let y = f(a.clone(), b.clone());
        let grads = (y.clone() * w.clone()).sum().backward();
        let flat = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
        [
            flat(y),
            flat(a.grad(&grads).unwrap()),
            flat(b.grad(&grads).unwrap()),
        ]
    }

    /// Against Burn's `(a * scale).matmul(b)`: values and both gradients, with the right
    /// operand a transposed view (as the attention scores use it) and contiguous.
    #[test]
    fn matches_burns_matmul_and_its_gradients() {
        let device = Device::flex().autodiff();
        let normal = |shape| Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
        for (scale, transposed) in [(0.25, true), (1.0, false)] {
            let a = normal([2, 3, 7, 5]);
            let b = if transposed {
                normal([2, 3, 9, 5]).swap_dims(2, 3)
            } else {
                normal([2, 3, 5, 9])
            };
            assert_eq!(route(&b), Route::FusedAutodiff);
            let w = normal([2, 3, 7, 9]);
            let ours = output_and_grads(&a, &b, &w, |a, b| scaled_matmul(a, b, scale));
            let burns = output_and_grads(&a, &b, &w, |a, b| (a * scale).matmul(b));
            for (name, (x, y)) in ["y", "da", "db"].iter().zip(ours.iter().zip(&burns)) {
                assert_eq!(x.len(), y.len(), "{name}");
                let error = max_abs_difference(x, y);
                println!("scale {scale}, transposed {transposed}: {name} {error:e}");
                assert!(error < 1e-5, "{name} differs by {error}");
            }
        }
    }

    /// Inference takes the fused route too, and a broadcast batch falls back to Burn's.
    #[test]
    fn inference_and_broadcast_batches() {
        let device = Device::flex();
        let a = Tensor::<3>::random([4, 6, 3], Distribution::Normal(0.0, 1.0), &device);
        let b = Tensor::<3>::random([4, 3, 2], Distribution::Normal(0.0, 1.0), &device);
        assert_eq!(route(&a), Route::Fused);
        let values = |t: Tensor<3>| t.into_data().try_to_vec::<f32>().unwrap();
        let error = max_abs_difference(
            &values(scaled_matmul(a.clone(), b.clone(), 0.5)),
            &values((a.clone() * 0.5).matmul(b.clone())),
        );
        assert!(error < 1e-6, "differs by {error}");
        let shared = b.narrow(0, 0, 1);
        let error = max_abs_difference(
            &values(scaled_matmul(a.clone(), shared.clone(), 2.0)),
            &values((a * 2.0).matmul(shared)),
        );
        assert!(error < 1e-6, "broadcast differs by {error}");
    }
}
