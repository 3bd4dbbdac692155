//! Multi-head attention pieces shared by the vision tower and the decoder.

use burn::prelude::*;
use burn::tensor::module::attention;
use burn::tensor::ops::AttentionModuleOptions;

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

/// Scaled dot-product attention with an optional boolean mask (`true` = may not attend)
/// broadcast over heads.
///
/// # Shapes
/// - q: `[batch, heads, seq_q, head_dim]`; k, v: `[batch, heads, seq_k, head_dim]`
/// - mask: `[batch, 1, seq_q, seq_k]`
pub fn attend(
    q: Tensor<4>,
    k: Tensor<4>,
    v: Tensor<4>,
    mask: Option<Tensor<4, Bool>>,
) -> Tensor<4> {
    let heads = q.dims()[1];
    let mask = mask.map(|m| m.repeat_dim(1, heads));
    attention(q, k, v, mask, None, AttentionModuleOptions::default())
}
