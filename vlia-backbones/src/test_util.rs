//! Helpers shared by this crate's unit tests.

use burn::prelude::*;

/// The largest `|a_i - b_i|` over two equally long slices.
pub fn max_abs_difference(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "compared slices differ in length");
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max)
}

/// Values of `f(x)` and the gradient of `f(x) . w` with respect to `x`, for a fixed
/// weighting `w` (`x` on an autodiff device).
pub fn value_and_grad<const D: usize>(
    f: impl Fn(Tensor<D>) -> Tensor<D>,
    x: &Tensor<D>,
    w: &Tensor<D>,
) -> (Vec<f32>, Vec<f32>) {
    let x = x.clone().require_grad();
    let y = f(x.clone());
    let grad = x.grad(&(y.clone() * w.clone()).sum().backward()).unwrap();
    (
        y.into_data().try_to_vec().unwrap(),
        grad.into_data().try_to_vec().unwrap(),
    )
}
