//! Fused CPU kernels, with their own backward passes, for the two elementwise chains that
//! dominate a small model's training step on Burn's flex backend: the attention softmax
//! and the tanh-GELU of every MLP.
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
//! rounding (tested in [`gelu`] and [`softmax`]).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::{Autodiff, Flex};
use burn::prelude::*;
use burn::tensor::DType;

pub mod gelu;
pub mod softmax;

/// Flex's float tensor primitive.
type FlexTensor = burn::backend::tensor::FloatTensor<Flex>;

/// A unary function with a hand-written backward, evaluated on contiguous `f32` data.
trait FusedUnary: Copy + Send + Sync + std::fmt::Debug + 'static {
    /// Whether the backward needs the forward's output (else its input).
    const SAVES_OUTPUT: bool;
    /// Length of the rows the function works on (1 for elementwise functions).
    fn row_len(shape: &[usize]) -> usize;
    /// Appends `f(x)` of one row to `out` (appending rather than writing into a zeroed
    /// buffer: the zeroing pass showed in the profile).
    fn forward(x: &[f32], out: &mut Vec<f32>);
    /// Appends `grad * f'(x)` of one row to `out`, from the saved input or output.
    fn backward(saved: &[f32], grad: &[f32], out: &mut Vec<f32>);
}

/// Applies `K` row by row to a flex tensor.
fn map_rows<K: FusedUnary>(x: &FlexTensor) -> FlexTensor {
    let x = x.to_contiguous();
    let shape: Vec<usize> = x.layout().shape().to_vec();
    let row = K::row_len(&shape).max(1);
    let input: &[f32] = x.storage();
    let mut out = Vec::with_capacity(input.len());
    for x in input.chunks(row) {
        K::forward(x, &mut out);
    }
    FlexTensor::from_data(TensorData::new(out, shape))
}

/// `grad * f'(saved)` row by row.
fn backward_rows<K: FusedUnary>(saved: &FlexTensor, grad: &FlexTensor) -> FlexTensor {
    let saved = saved.to_contiguous();
    let grad = grad.to_contiguous();
    let shape: Vec<usize> = saved.layout().shape().to_vec();
    let row = K::row_len(&shape).max(1);
    let saved_data: &[f32] = saved.storage();
    let grad_data: &[f32] = grad.storage();
    let mut out = Vec::with_capacity(saved_data.len());
    for (s, g) in saved_data.chunks(row).zip(grad_data.chunks(row)) {
        K::backward(s, g, &mut out);
    }
    FlexTensor::from_data(TensorData::new(out, shape))
}

/// The autodiff node of a fused function: its state is the saved input or output.
#[derive(Debug)]
struct FusedNode<K>(K);

impl<K: FusedUnary> Backward<Flex, 1> for FusedNode<K> {
    type State = FlexTensor;

    fn backward(self, ops: Ops<FlexTensor, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let saved = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            backward_rows::<K>(&saved, &grad)
        });
    }
}

/// The fused forward on an autodiff flex tensor, recording one node.
fn forward_autodiff<K: FusedUnary>(
    kernel: K,
    x: burn::backend::tensor::FloatTensor<Autodiff<Flex>>,
) -> burn::backend::tensor::FloatTensor<Autodiff<Flex>> {
    let (primitive, node) = x.into_parts();
    let output = map_rows::<K>(&primitive);
    match FusedNode(kernel)
        .prepare::<NoCheckpointing>([node])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let state = if K::SAVES_OUTPUT {
                output.clone()
            } else {
                primitive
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

/// The route `x` takes through [`gelu::gelu_tanh`] and [`softmax::softmax_last`].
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
            Tensor::from_primitive::<Flex>(map_rows::<K>(&p))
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
