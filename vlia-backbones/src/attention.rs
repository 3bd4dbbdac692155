//! Multi-head attention pieces shared by the vision tower and the decoder.

use burn::prelude::*;

use crate::fused::softmax::{masked_softmax_last, softmax_last};

/// `[batch, seq, heads * head_dim]` -> `[batch, heads, seq, head_dim]`.
pub fn split_heads(x: Tensor<3>, heads: usize, head_dim: usize) -> Tensor<4> {
    let [b, s, _] = x.dims();
    x.reshape([b, s, heads, head_dim]).swap_dims(1, 2)
}

/// `[batch, heads, seq, head_dim]` -> `[batch, seq, heads * head_dim]`.
pub fn merge_heads(x: Tensor<4>) -> Tensor<3> {
    let [b, h, s, d] = x.dims();
    x.swap_dims(1, 2).reshape([b, s, h * d])
}

/// Repeats each of `kv_heads` heads `heads / kv_heads` times (grouped-query attention):
/// query head `h` uses key head `h / (heads / kv_heads)`.
pub fn repeat_kv(x: Tensor<4>, heads: usize) -> Tensor<4> {
    let [b, kv, s, d] = x.dims();
    if kv == heads {
        return x;
    }
    let rep = heads / kv;
    x.reshape([b, kv, 1, s, d])
        .repeat_dim(2, rep)
        .reshape([b, heads, s, d])
}

/// The score a masked key gets: finite, so that a row masked everywhere cannot produce
/// NaN, and so negative that its exponential is exactly zero beside any real score.
const MASKED_SCORE: f32 = f32::MIN;

/// Scaled dot-product attention with an optional boolean mask (`true` = may not attend)
/// broadcast over heads.
///
/// Written out rather than Burn's `attention` module op: on autodiff backends that op is
/// composed of a dozen primitive operations on the `[batch, heads, seq_q, seq_k]` scores
/// (a tracked max with indices, clamps, exp, sum, div), while here the scale goes on the
/// smaller queries and the softmax is fused: on flex the mask goes into the softmax
/// ([`masked_softmax_last`]), elsewhere it is one broadcast addition of a bias.
///
/// # Shapes
/// - q: `[batch, heads, seq_q, head_dim]`; k, v: `[batch, heads, seq_k, head_dim]`
/// - mask: `[batch or 1, 1, seq_q, seq_k]`
pub fn attend(
    q: Tensor<4>,
    k: Tensor<4>,
    v: Tensor<4>,
    mask: Option<Tensor<4, Bool>>,
) -> Tensor<4> {
    let scale = (q.dims()[3] as f64).sqrt().recip();
    let scores = (q * scale).matmul(k.swap_dims(2, 3));
    let weights = match mask {
        Some(mask) => masked_softmax_last(scores, mask, |scores, mask| {
            let bias =
                Tensor::<4>::zeros(mask.dims(), &mask.device()).mask_fill(mask, MASKED_SCORE);
            softmax_last(scores + bias)
        }),
        None => softmax_last(scores),
    };
    weights.matmul(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_difference;
    use burn::tensor::Distribution;
    use burn::tensor::module::attention;
    use burn::tensor::ops::AttentionModuleOptions;

    /// The written-out attention against Burn's module op, values and gradients of all
    /// three inputs, with a block-causal mask.
    #[test]
    fn matches_burns_attention_op() {
        let device = Device::flex().autodiff();
        let shape = [2, 3, 7, 8];
        let input = || Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
        let (q, k, v) = (input(), input(), input());
        let blocks = [0u32, 0, 0, 1, 1, 2, 2];
        let mask = crate::mask::block_causal_mask(&blocks, 0, 7, 2, &device).unwrap();
        let w = Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
        let run = |f: &dyn Fn(Tensor<4>, Tensor<4>, Tensor<4>) -> Tensor<4>| {
            let (q, k, v) = (
                q.clone().require_grad(),
                k.clone().require_grad(),
                v.clone().require_grad(),
            );
            let y = f(q.clone(), k.clone(), v.clone());
            let grads = (y.clone() * w.clone()).sum().backward();
            let flat = |t: Tensor<4>| -> Vec<f32> { t.into_data().try_to_vec().unwrap() };
            [
                flat(y),
                flat(q.grad(&grads).unwrap()),
                flat(k.grad(&grads).unwrap()),
                flat(v.grad(&grads).unwrap()),
            ]
        };
        let ours = run(&|q, k, v| attend(q, k, v, Some(mask.clone())));
        let burns = run(&|q, k, v| {
            let mask = mask.clone().repeat_dim(1, 3);
            attention(q, k, v, Some(mask), None, AttentionModuleOptions::default())
        });
        for (name, (a, b)) in ["output", "dq", "dk", "dv"]
            .iter()
            .zip(ours.iter().zip(&burns))
        {
            let diff = max_abs_difference(a, b);
            println!("{name}: max |difference| {diff:e}");
            assert!(diff < 1e-5, "{name} differs by {diff}");
        }
    }
}
