//! Fused CPU kernels, with their own backward passes, for the elementwise chains that
//! dominate a small model's training step on Burn's flex backend: the attention softmax,
//! the tanh-GELU of every MLP, the RMS and layer normalisations before every block and
//! the rotary position embedding of every query and key; and the linear layers, whose
//! matmul outputs flex zeroes and copies before writing them ([`linear`]).
//!
//! Why by hand: Burn's autodiff builds both from primitive operations (softmax from
//! max / sub / exp / sum / div, the GELU from five products and a sigmoid), each a pass
//! over memory with its own allocation and graph node, and the backward of `exp` and
//! `sigmoid` recomputes the exponential. At `tiny`'s sizes these passes, not the matrix
//! products, are most of a step (perf, docs/NOTES.md sessions 8-9). Here each is one pass
//! forward and one backward, with a single graph node.
//!
//! The fused path is taken for `f32` tensors on flex, with or without autodiff (the
//! default checkpointing strategy). Every other backend, dtype or strategy gets the same
//! function composed from Burn's operations, so the results agree everywhere to f32
//! rounding (tested in [`gelu`], [`layer_norm`], [`rms`], [`rotary`] and [`softmax`]).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::{Autodiff, Flex};
use burn::prelude::*;
use burn::tensor::DType;

pub mod gelu;
mod gemm;
pub mod layer_norm;
pub mod linear;
pub mod matmul;
pub mod rms;
pub mod rotary;
pub mod softmax;

/// Flex's float tensor primitive.
type FlexTensor = burn::backend::tensor::FloatTensor<Flex>;

/// What a fused function's backward pass needs from its forward pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Saved {
    Input,
    Output,
    /// A linear function: the backward needs neither.
    Nothing,
}

/// A unary function with a hand-written backward, evaluated row by row on contiguous
/// `f32` data.
trait FusedUnary: Clone + Send + Sync + std::fmt::Debug + 'static {
    /// What [`FusedUnary::backward`] receives as `saved`.
    const SAVES: Saved;
    /// Length of the rows the function works on (1 for elementwise functions).
    fn row_len(shape: &[usize]) -> usize;
    /// Appends `f(x)` of row number `row` to `out` (appending rather than writing into a
    /// zeroed buffer: the zeroing pass showed in the profile).
    fn forward(&self, row: usize, x: &[f32], out: &mut Vec<f32>);
    /// Appends `grad * f'(x)` of row number `row` to `out`, from the saved input or
    /// output of that row (empty for [`Saved::Nothing`]).
    fn backward(&self, row: usize, saved: &[f32], grad: &[f32], out: &mut Vec<f32>);
}

/// Applies `K` row by row to a flex tensor.
fn map_rows<K: FusedUnary>(kernel: &K, x: &FlexTensor) -> FlexTensor {
    let x = x.to_contiguous();
    let shape: Vec<usize> = x.layout().shape().to_vec();
    let row_len = K::row_len(&shape).max(1);
    let input: &[f32] = x.storage();
    let mut out = Vec::with_capacity(input.len());
    for (row, x) in input.chunks(row_len).enumerate() {
        kernel.forward(row, x, &mut out);
    }
    FlexTensor::from_data(TensorData::new(out, shape))
}

/// `grad * f'(saved)` row by row.
fn backward_rows<K: FusedUnary>(
    kernel: &K,
    saved: Option<&FlexTensor>,
    grad: &FlexTensor,
) -> FlexTensor {
    let grad = grad.to_contiguous();
    let shape: Vec<usize> = grad.layout().shape().to_vec();
    let row_len = K::row_len(&shape).max(1);
    let grad_data: &[f32] = grad.storage();
    let mut out = Vec::with_capacity(grad_data.len());
    match saved.map(FlexTensor::to_contiguous) {
        Some(saved) => {
            let saved_data: &[f32] = saved.storage();
            let rows = saved_data.chunks(row_len).zip(grad_data.chunks(row_len));
            for (row, (s, g)) in rows.enumerate() {
                kernel.backward(row, s, g, &mut out);
            }
        }
        None => {
            for (row, g) in grad_data.chunks(row_len).enumerate() {
                kernel.backward(row, &[], g, &mut out);
            }
        }
    }
    FlexTensor::from_data(TensorData::new(out, shape))
}

/// The autodiff node of a fused function: its state is the saved input or output.
#[derive(Debug)]
struct FusedNode<K>(K);

impl<K: FusedUnary> Backward<Flex, 1> for FusedNode<K> {
    type State = Option<FlexTensor>;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (kernel, saved) = (self.0, ops.state);
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            backward_rows(&kernel, saved.as_ref(), &grad)
        });
    }
}

/// The fused forward on an autodiff flex tensor, recording one node.
fn forward_autodiff<K: FusedUnary>(
    kernel: K,
    x: burn::backend::tensor::FloatTensor<Autodiff<Flex>>,
) -> burn::backend::tensor::FloatTensor<Autodiff<Flex>> {
    let (primitive, node) = x.into_parts();
    let output = map_rows(&kernel, &primitive);
    match FusedNode(kernel)
        .prepare::<NoCheckpointing>([node])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let state = match K::SAVES {
                Saved::Input => Some(primitive),
                Saved::Output => Some(output.clone()),
                Saved::Nothing => None,
            };
            prep.finish(state, output)
        }
        OpsKind::UnTracked(prep) => prep.finish(output),
    }
}

/// Where a tensor's fused function runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Route {
    /// The fused kernel with its own autodiff node (f32 on flex with autodiff).
    FusedAutodiff,
    /// The fused kernel (f32 on flex).
    Fused,
    /// Composed from Burn's operations (any other backend, dtype or checkpointing).
    Composed,
}

/// The route `x` takes through the fused functions ([`gelu::gelu_tanh`],
/// [`softmax::softmax_last`], [`rms::rms_normalize`], [`layer_norm::layer_norm`],
/// [`rotary::rotate`]).
pub fn route<const D: usize>(x: &Tensor<D>) -> Route {
    if x.dtype() != DType::F32 {
        Route::Composed
    } else if x.clone().try_into_primitive::<Autodiff<Flex>>().is_ok() {
        Route::FusedAutodiff
    } else if x.clone().try_into_primitive::<Flex>().is_ok() {
        Route::Fused
    } else {
        Route::Composed
    }
}

/// `K` on `x` where it is fused (f32 on flex), else `composed(x)`.
fn apply<K: FusedUnary, const D: usize>(
    kernel: K,
    x: Tensor<D>,
    composed: impl FnOnce(Tensor<D>) -> Tensor<D>,
) -> Tensor<D> {
    match route(&x) {
        Route::FusedAutodiff => {
            let p = x.try_into_primitive::<Autodiff<Flex>>().expect("routed");
            Tensor::from_primitive::<Autodiff<Flex>>(forward_autodiff(kernel, p))
        }
        Route::Fused => {
            let p = x.try_into_primitive::<Flex>().expect("routed");
            Tensor::from_primitive::<Flex>(map_rows(&kernel, &p))
        }
        Route::Composed => composed(x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fused kernels are what flex runs (the value tests in `gelu` and `softmax`
    /// would also pass on the composed fallback).
    #[test]
    fn flex_tensors_take_the_fused_route() {
        let x = |device: &Device| Tensor::<2>::zeros([2, 3], device);
        assert_eq!(route(&x(&Device::flex())), Route::Fused);
        assert_eq!(route(&x(&Device::flex().autodiff())), Route::FusedAutodiff);
        assert_eq!(
            route(&x(&Device::flex().autodiff()).require_grad()),
            Route::FusedAutodiff
        );
        let half = x(&Device::flex()).cast(burn::tensor::FloatDType::F16);
        assert_eq!(route(&half), Route::Composed);
    }
}
