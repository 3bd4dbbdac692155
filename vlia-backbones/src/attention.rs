//! Multi-head attention pieces shared by the vision tower and the decoder.

use burn::prelude::*;

use crate::fused::matmul::scaled_matmul;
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

/// Grouped-query attention: query head `h` attends with key / value head
/// `h / (heads / kv_heads)`. The query heads that share a key head are stacked along the
/// query axis, so each key head is one matrix product and keys and values are never
/// repeated (repeating them was 2.4% of a training step in copies, the lab notebook,
/// 2026-12-15). The same attention as [`attend`] on keys and values repeated per query head.
///
/// # Shapes
/// - q: `[batch, heads, seq_q, head_dim]`; k, v: `[batch, kv_heads, seq_k, head_dim]`
/// - mask: `[batch or 1, 1, seq_q, seq_k]`
pub fn attend_grouped(
    q: Tensor<4>,
    k: Tensor<4>,
    v: Tensor<4>,
    mask: Option<Tensor<4, Bool>>,
) -> Tensor<4> {
    let [b, heads, seq_q, head_dim] = q.dims();
    let kv_heads = k.dims()[1];
    if kv_heads == heads {
        return attend(q, k, v, mask);
    }
    let group = heads / kv_heads;
    // Head-major rows: row (g, i) of key head j is query i of head j * group + g.
    let q = q.reshape([b, kv_heads, group * seq_q, head_dim]);
    let mask = mask.map(|mask| {
        let [mb, _, mq, mk] = mask.dims();
        mask.reshape([mb, 1, 1, mq, mk])
            .repeat_dim(2, group)
            .reshape([mb, 1, group * mq, mk])
    });
    attend(q, k, v, mask).reshape([b, heads, seq_q, head_dim])
}

/// The score a masked key gets: finite, so that a row masked everywhere cannot produce
/// NaN, and so negative that its exponential is exactly zero beside any real score.
const MASKED_SCORE: f32 = f32::MIN;

/// Scaled dot-product attention with an optional boolean mask (`true` = may not attend)
/// broadcast over heads.
///
/// Written out rather than Burn's `attention` module op: on autodiff backends that op is
/// composed of a dozen primitive operations on the `[batch, heads, seq_q, seq_k]` scores
/// (a tracked max with indices, clamps, exp, sum, div), while here the two products are
/// fused with the scale inside the first ([`scaled_matmul`]; elsewhere the scale goes on
/// the smaller queries) and so is the softmax: on flex the mask goes into the softmax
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
    let scale = (q.dims()[3] as f64).sqrt().recip() as f32;
    let scores = scaled_matmul(q, k.swap_dims(2, 3), scale);
    let weights = match mask {
        Some(mask) => masked_softmax_last(scores, mask, |scores, mask| {
            let bias =
                Tensor::<4>::zeros(mask.dims(), &mask.device()).mask_fill(mask, MASKED_SCORE);
            softmax_last(scores + bias)
        }),
        None => softmax_last(scores),
    };
    scaled_matmul(weights, v, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_difference;
    use burn::tensor::Distribution;
    use burn::tensor::module::attention;
    use burn::tensor::ops::AttentionModuleOptions;

    /// An attention `f` of `(q, k, v)`: its output and the gradients of `q`, `k` and `v`
    /// under the loss `sum(f(q, k, v) * w)`, flattened.
    fn output_and_grads(
        [q, k, v, w]: [&Tensor<4>; 4],
        f: &dyn Fn(Tensor<4>, Tensor<4>, Tensor<4>) -> Tensor<4>,
    ) -> [Vec<f32>; 4] {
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
    }

    /// Output and gradients agree within 1e-5.
    fn assert_close(ours: &[Vec<f32>; 4], reference: &[Vec<f32>; 4], case: &str) {
        for (name, (a, b)) in ["output", "dq", "dk", "dv"]
            .iter()
            .zip(ours.iter().zip(reference))
        {
            let diff = max_abs_difference(a, b);
            println!("{case} {name}: max |difference| {diff:e}");
            assert!(diff < 1e-5, "{case}: {name} differs by {diff}");
        }
    }

    /// The written-out attention against Burn's module op, values and gradients of all
    /// three inputs, with a block-causal mask.
    #[test]
    fn matches_burns_attention_op() {
        let device = Device::flex().autodiff();
        let shape = [2, 3, 7, 8];
        let input = || Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
        let (q, k, v, w) = (input(), input(), input(), input());
        let blocks = [0u32, 0, 0, 1, 1, 2, 2];
        let mask = crate::mask::block_causal_mask(&blocks, 0, 7, 2, &device).unwrap();
        let inputs = [&q, &k, &v, &w];
        let ours = output_and_grads(inputs, &|q, k, v| attend(q, k, v, Some(mask.clone())));
        let burns = output_and_grads(inputs, &|q, k, v| {
            let mask = mask.clone().repeat_dim(1, 3);
            attention(q, k, v, Some(mask), None, AttentionModuleOptions::default())
        });
        assert_close(&ours, &burns, "Burn's attention");
    }

    /// Grouped-query attention equals attention on keys and values repeated per query
    /// head (values and gradients), for one and for two key heads, with a mask.
    #[test]
    fn grouped_attention_equals_attention_on_repeated_keys() {
        let device = Device::flex().autodiff();
        let (b, heads, seq, d) = (2, 4, 7, 8);
        let blocks = [0u32, 0, 0, 1, 1, 2, 2];
        let mask = crate::mask::block_causal_mask(&blocks, 0, 7, b, &device).unwrap();
        let normal =
            |shape: [usize; 4]| Tensor::<4>::random(shape, Distribution::Normal(0.0, 1.0), &device);
        for kv_heads in [1, 2] {
            let (q, w) = (normal([b, heads, seq, d]), normal([b, heads, seq, d]));
            let (k, v) = (normal([b, kv_heads, seq, d]), normal([b, kv_heads, seq, d]));
            let repeat = |x: Tensor<4>| {
                x.reshape([b, kv_heads, 1, seq, d])
                    .repeat_dim(2, heads / kv_heads)
                    .reshape([b, heads, seq, d])
            };
            let inputs = [&q, &k, &v, &w];
            let grouped = output_and_grads(inputs, &|q, k, v| {
                attend_grouped(q, k, v, Some(mask.clone()))
            });
            let repeated = output_and_grads(inputs, &|q, k, v| {
                attend(q, repeat(k), repeat(v), Some(mask.clone()))
            });
            assert_close(&grouped, &repeated, &format!("{kv_heads} key heads"));
        }
    }
}
