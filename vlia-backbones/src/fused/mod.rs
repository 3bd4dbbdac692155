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
//! products, are most of a step (perf, the lab notebook, 2026-12-15). Here each is one pass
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
mod lanes;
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
/// `f32` data. Implementations mark both methods `#[inline(always)]` so that they are
/// compiled into each target of the row loops (see [`forward_each_row`]).
trait FusedUnary: Clone + Send + Sync + std::fmt::Debug + 'static {
    /// What [`FusedUnary::backward`] receives as `saved`.
    const SAVES: Saved;
    /// Length of the rows the function works on (1 for elementwise functions).
    fn row_len(shape: &[usize]) -> usize;
    /// Writes `f(x)` of row number `row` into `out` (of `x`'s length).
    fn forward(&self, row: usize, x: &[f32], out: &mut [f32]);
    /// Writes `grad * f'(x)` of row number `row` into `out`, from the saved input or
    /// output of that row (empty for [`Saved::Nothing`]).
    fn backward(&self, row: usize, saved: &[f32], grad: &[f32], out: &mut [f32]);
}

/// Applies `K` row by row to a flex tensor.
fn map_rows<K: FusedUnary>(kernel: &K, x: &FlexTensor) -> FlexTensor {
    let x = x.to_contiguous();
    let shape: Vec<usize> = x.layout().shape().to_vec();
    let row_len = K::row_len(&shape).max(1);
    let input: &[f32] = x.storage();
    let mut out = output_buffer(input.len());
    forward_each_row(kernel, input, row_len, &mut out);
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
    let mut out = output_buffer(grad_data.len());
    let saved = saved.map(FlexTensor::to_contiguous);
    let saved_data: &[f32] = saved.as_ref().map_or(&[], |s| s.storage());
    backward_each_row(kernel, saved_data, grad_data, row_len, &mut out);
    FlexTensor::from_data(TensorData::new(out, shape))
}

// The two row loops are compiled for AVX2 + FMA too and dispatched at run time: the
// kernels and `lanes` are inlined into them, so their loops vectorise eight wide where
// the CPU allows (the workspace itself builds for baseline x86-64).

/// The output of a row loop. Zeroed memory: `calloc`, which large buffers get from fresh
/// pages without a pass (writing rows into uninitialised spare capacity would need
/// `unsafe`, and appending through iterator adapters kept them out of the vectorised
/// loops: their code is not inlined into the AVX2 version).
fn output_buffer(len: usize) -> Vec<f32> {
    vec![0.0; len]
}

/// `K::forward` of each row of `input`, into the same row of `out`.
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn forward_each_row<K: FusedUnary>(kernel: &K, input: &[f32], row_len: usize, out: &mut [f32]) {
    let rows = input.chunks(row_len).zip(out.chunks_mut(row_len));
    for (row, (x, out)) in rows.enumerate() {
        kernel.forward(row, x, out);
    }
}

/// `K::backward` of each row of `grad` with the same row of `saved` (empty when the
/// kernel saves nothing), into the same row of `out`.
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn backward_each_row<K: FusedUnary>(
    kernel: &K,
    saved: &[f32],
    grad: &[f32],
    row_len: usize,
    out: &mut [f32],
) {
    let rows = grad.chunks(row_len).zip(out.chunks_mut(row_len));
    if saved.is_empty() {
        for (row, (g, out)) in rows.enumerate() {
            kernel.backward(row, &[], g, out);
        }
    } else {
        for (row, (s, (g, out))) in saved.chunks(row_len).zip(rows).enumerate() {
            kernel.backward(row, s, g, out);
        }
    }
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

/// Checks that the dispatched row loops (AVX2 + FMA where this CPU has them) give the
/// same bits as the kernel compiled for baseline x86-64, called here row by row, forward
/// and backward, for rows of `row_len` taken from `x` (and `grad`).
#[cfg(test)]
fn assert_dispatch_matches_baseline<K: FusedUnary>(
    kernel: &K,
    x: &[f32],
    grad: &[f32],
    row_len: usize,
) {
    let mut dispatched = vec![0.0; x.len()];
    forward_each_row(kernel, x, row_len, &mut dispatched);
    let mut baseline = vec![0.0; x.len()];
    for (row, (x, out)) in x
        .chunks(row_len)
        .zip(baseline.chunks_mut(row_len))
        .enumerate()
    {
        kernel.forward(row, x, out);
    }
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&dispatched), bits(&baseline), "forward");
    let saved: &[f32] = match K::SAVES {
        Saved::Input => x,
        Saved::Output => &baseline,
        Saved::Nothing => &[],
    };
    let mut dispatched_grad = vec![0.0; x.len()];
    backward_each_row(kernel, saved, grad, row_len, &mut dispatched_grad);
    let mut baseline_grad = vec![0.0; x.len()];
    for (row, (g, out)) in grad
        .chunks(row_len)
        .zip(baseline_grad.chunks_mut(row_len))
        .enumerate()
    {
        let s = if saved.is_empty() {
            &[][..]
        } else {
            &saved[row * row_len..][..row_len]
        };
        kernel.backward(row, s, g, out);
    }
    assert_eq!(bits(&dispatched_grad), bits(&baseline_grad), "backward");
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let avx2 = false;
    println!(
        "{}: AVX2 + FMA detected: {avx2}",
        std::any::type_name::<K>()
    );
}

/// Rows of `n` values spread over `[-scale, scale]`, with values of every sign and size.
#[cfg(test)]
fn spread_values(n: usize, scale: f32) -> Vec<f32> {
    (0..n)
        .map(|i| scale * (((i * 7919) % 1999) as f32 / 999.5 - 1.0))
        .collect()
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
