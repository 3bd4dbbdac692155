//! The linear layer `y = x W + b`, fused: one product forward (the bias is its starting
//! value), and `dx = dy W^T`, `dW = x^T dy`, `db = sum(dy)` backward, straight from the
//! saved operands.
//!
//! Why: flex allocates every matmul output with `FlexTensor::empty`, which zeroes a byte
//! vector and then copies it into a 16-byte-aligned buffer (cubecl's `Bytes` takes the
//! vector's declared alignment of 1 as unaligned), and the bias is a second pass. That
//! copy and zeroing were 11-13% of a training step of the ablation's model, most of it
//! in the linear layers (perf, the lab notebook, 2026-12-15 and 2026-12-17). Here outputs are `Vec<f32>`s that
//! Burn takes over without a copy; the product is the same `gemm` crate call flex makes.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, NodeGuard, Ops, OpsKind};
use burn::backend::{Autodiff, Flex};
use burn::nn::Linear;
use burn::prelude::*;

use super::gemm::{Matrix, matmul_into};
use super::matmul::with_matrices;
use super::{FlexTensor, Route, route};

type AutodiffTensor = burn::backend::tensor::FloatTensor<Autodiff<Flex>>;

/// `layer.forward(x)`, fused on flex (see [`super`]).
pub fn linear<const D: usize>(layer: &Linear, x: Tensor<D>) -> Tensor<D> {
    let weight = layer.weight.val();
    let bias = layer.bias.as_ref().map(|b| b.val());
    let [d_input, _] = weight.dims();
    let x_route = route(&x);
    // Everything on one route, and the shapes Linear accepts; else Burn's linear (which
    // also gives the error message for a wrong input width).
    let same_route = route(&weight) == x_route && bias.as_ref().is_none_or(|b| route(b) == x_route);
    if !same_route || x.dims()[D - 1] != d_input {
        return layer.forward(x);
    }
    match x_route {
        Route::FusedAutodiff => {
            let x = x.try_into_primitive::<Autodiff<Flex>>().expect("routed");
            let weight = weight.try_into_primitive::<Autodiff<Flex>>();
            let bias = bias.map(|b| b.try_into_primitive::<Autodiff<Flex>>().expect("routed"));
            let output = forward_autodiff(x, weight.expect("routed"), bias);
            Tensor::from_primitive::<Autodiff<Flex>>(output)
        }
        Route::Fused => {
            let x = x.try_into_primitive::<Flex>().expect("routed");
            let weight = weight.try_into_primitive::<Flex>().expect("routed");
            let bias = bias.map(|b| b.try_into_primitive::<Flex>().expect("routed"));
            Tensor::from_primitive::<Flex>(forward(&x.to_contiguous(), &weight, bias.as_ref()))
        }
        Route::Composed => layer.forward(x),
    }
}

/// `f` of the weight as a matrix, read in place where gemm can.
fn with_weight<R>(weight: &FlexTensor, f: impl FnOnce(Matrix) -> R) -> R {
    with_matrices(weight, |matrices| f(matrices[0]))
}

/// Number of rows of `x` seen as `[rows, last]`.
fn rows_of(shape: &[usize]) -> usize {
    shape[..shape.len() - 1].iter().product()
}

/// `x W (+ b)` for a contiguous `x` of shape `[.., d_input]`.
fn forward(x: &FlexTensor, weight: &FlexTensor, bias: Option<&FlexTensor>) -> FlexTensor {
    let shape = x.layout().shape().to_vec();
    let (rows, d_input) = (rows_of(&shape), shape[shape.len() - 1]);
    let d_output = weight.layout().shape()[1];
    let mut out = match bias {
        Some(bias) => bias.to_contiguous().storage::<f32>().repeat(rows),
        None => vec![0.0; rows * d_output],
    };
    let x = Matrix::row_major(x.storage(), rows, d_input);
    with_weight(weight, |w| matmul_into(&mut out, bias.is_some(), 1.0, x, w));
    let mut out_shape = shape;
    *out_shape.last_mut().expect("rank >= 1") = d_output;
    FlexTensor::from_data(TensorData::new(out, out_shape))
}

/// What the backward pass needs: `x` for `dW` (if the weight is tracked), the weight for
/// `dx` (if `x` is tracked), and `x`'s shape.
#[derive(Debug, Clone)]
struct LinearState {
    x: Option<FlexTensor>,
    weight: Option<FlexTensor>,
    x_shape: Vec<usize>,
}

/// The autodiff node; its parents are `x`, the weight and, with `N = 3`, the bias.
#[derive(Debug)]
struct LinearNode;

impl<const N: usize> Backward<Flex, N> for LinearNode {
    type State = LinearState;

    fn backward(self, ops: Ops<Self::State, N>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<Flex>(&ops.node).to_contiguous();
        let state = ops.state;
        let d_output = *grad.layout().shape().last().expect("rank >= 1");
        let rows = rows_of(&state.x_shape);
        let d_input = state.x_shape[state.x_shape.len() - 1];
        let dy = Matrix::row_major(grad.storage(), rows, d_output);
        let mut parents = ops.parents.into_iter();
        if let Some(node) = parents.next().flatten() {
            let weight = state.weight.as_ref().expect("saved for a tracked input");
            let mut dx = vec![0.0; rows * d_input];
            with_weight(weight, |w| {
                matmul_into(&mut dx, false, 1.0, dy, w.transposed())
            });
            let dx = FlexTensor::from_data(TensorData::new(dx, state.x_shape.clone()));
            grads.register::<Flex>(node.id, dx);
        }
        if let Some(node) = parents.next().flatten() {
            let x = state.x.as_ref().expect("saved for a tracked weight");
            let x = Matrix::row_major(x.storage(), rows, d_input);
            let mut dw = vec![0.0; d_input * d_output];
            matmul_into(&mut dw, false, 1.0, x.transposed(), dy);
            let dw = FlexTensor::from_data(TensorData::new(dw, [d_input, d_output]));
            grads.register::<Flex>(node.id, dw);
        }
        if let Some(node) = parents.next().flatten() {
            let mut db = vec![0.0f32; d_output];
            for row in grad.storage::<f32>().chunks(d_output.max(1)) {
                db.iter_mut().zip(row).for_each(|(sum, g)| *sum += g);
            }
            grads.register::<Flex>(
                node.id,
                FlexTensor::from_data(TensorData::new(db, [d_output])),
            );
        }
    }
}

/// Records the node over `nodes` (x, weight, and the bias if any).
fn record<const N: usize>(
    nodes: [NodeGuard; N],
    state: LinearState,
    output: FlexTensor,
) -> AutodiffTensor {
    match LinearNode
        .prepare::<NoCheckpointing>(nodes)
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(state, output),
        OpsKind::UnTracked(prep) => prep.finish(output),
    }
}

fn forward_autodiff(
    x: AutodiffTensor,
    weight: AutodiffTensor,
    bias: Option<AutodiffTensor>,
) -> AutodiffTensor {
    let (x_tracked, weight_tracked) = (x.is_tracked(), weight.is_tracked());
    let (x, x_node) = x.into_parts();
    let (weight, weight_node) = weight.into_parts();
    let x = x.to_contiguous();
    let (bias, bias_node) = match bias.map(AutodiffTensor::into_parts) {
        Some((bias, node)) => (Some(bias), Some(node)),
        None => (None, None),
    };
    let output = forward(&x, &weight, bias.as_ref());
    let state = LinearState {
        x_shape: x.layout().shape().to_vec(),
        x: weight_tracked.then_some(x),
        weight: x_tracked.then_some(weight),
    };
    match bias_node {
        Some(bias_node) => record([x_node, weight_node, bias_node], state, output),
        None => record([x_node, weight_node], state, output),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_difference;
    use burn::nn::LinearConfig;
    use burn::tensor::Distribution;

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec().unwrap()
    }

    /// Output, and the gradients of `sum(y * w)` for x, the weight and the bias, through
    /// `f`.
    fn run(
        layer: &Linear,
        x: &Tensor<3>,
        w: &Tensor<3>,
        f: impl Fn(&Linear, Tensor<3>) -> Tensor<3>,
    ) -> [Vec<f32>; 4] {
        let x = x.clone().require_grad();
        let y = f(layer, x.clone());
        let grads = (y.clone() * w.clone()).sum().backward();
        let flat = |t: Tensor<3>| t.into_data().try_to_vec::<f32>().unwrap();
        [
            flat(y),
            flat(x.grad(&grads).unwrap()),
            values(layer.weight.val().grad(&grads).unwrap()),
            layer
                .bias
                .as_ref()
                .map(|b| {
                    b.val()
                        .grad(&grads)
                        .unwrap()
                        .into_data()
                        .try_to_vec()
                        .unwrap()
                })
                .unwrap_or_default(),
        ]
    }

    #[test]
    fn matches_burns_linear_and_its_gradients() {
        let device = Device::flex().autodiff();
        // 520 inputs: more than one of gemm's depth blocks, accumulated onto the bias.
        for (d_input, bias) in [(24, true), (24, false), (520, true)] {
            let layer = LinearConfig::new(d_input, 40).with_bias(bias).init(&device);
            // A transposed view, so the fused path's contiguous copy is exercised too.
            let x = Tensor::<3>::random([5, d_input, 7], Distribution::Normal(0.0, 1.0), &device)
                .swap_dims(1, 2);
            assert_eq!(route(&x), Route::FusedAutodiff);
            assert_eq!(route(&layer.weight.val()), Route::FusedAutodiff);
            let w = Tensor::<3>::random([5, 7, 40], Distribution::Normal(0.0, 1.0), &device);
            let ours = run(&layer, &x, &w, linear);
            let burns = run(&layer, &x, &w, |l, x| l.forward(x));
            for (name, (a, b)) in ["y", "dx", "dW", "db"].iter().zip(ours.iter().zip(&burns)) {
                assert_eq!(a.len(), b.len(), "{name} (bias {bias})");
                let scale = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
                let error = max_abs_difference(a, b);
                println!(
                    "{d_input} inputs, bias {bias}: {name} max |difference| {error:e} (scale {scale})"
                );
                assert!(
                    error / scale < 1e-5,
                    "{name} differs by {error} (bias {bias})"
                );
            }
        }
    }

    #[test]
    fn a_frozen_layer_passes_the_input_gradient_only() {
        let device = Device::flex().autodiff();
        let layer = LinearConfig::new(3, 2).init(&device).no_grad();
        let x = Tensor::<2>::from_floats([[1.0, 2.0, 3.0]], &device).require_grad();
        let y = linear(&layer, x.clone());
        let grads = y.sum().backward();
        let expected = values(layer.weight.val().sum_dim(1).reshape([1, 3]));
        assert!(max_abs_difference(&values(x.grad(&grads).unwrap()), &expected) < 1e-6);
        assert!(layer.weight.val().grad(&grads).is_none());
    }

    #[test]
    fn inference_matches_and_takes_the_fused_route() {
        let device = Device::flex();
        let layer = LinearConfig::new(16, 9).init(&device);
        let x = Tensor::<2>::random([11, 16], Distribution::Normal(0.0, 1.0), &device);
        assert_eq!(route(&x), Route::Fused);
        let error = max_abs_difference(
            &values(linear(&layer, x.clone())),
            &values(layer.forward(x)),
        );
        assert!(error < 1e-5, "differs by {error}");
    }
}
