//! Block-causal attention masks (pi0's prefix-LM layout). Every position carries a block
//! number that never decreases along the sequence; a query may attend to a key exactly
//! when the key's block is not later than its own. One block for all positions is full
//! bidirectional attention (image + text prefix); a new block per position is causal.

use burn::prelude::*;

/// The mask for queries at `query_start..query_start + n_queries` over all `blocks.len()`
/// keys, `true` where attention is forbidden, as `[batch, 1, n_queries, keys]`. Returns
/// `None` when nothing is masked.
pub fn block_causal_mask(
    blocks: &[u32],
    query_start: usize,
    n_queries: usize,
    batch: usize,
    device: &Device,
) -> Option<Tensor<4, Bool>> {
    let keys = blocks.len();
    let mut masked = Vec::with_capacity(n_queries * keys);
    for q in query_start..query_start + n_queries {
        for k in 0..keys {
            masked.push(blocks[k] > blocks[q]);
        }
    }
    if !masked.iter().any(|&m| m) {
        return None;
    }
    let mask = Tensor::<1, Bool>::from_bool(TensorData::new(masked, [n_queries * keys]), device);
    Some(mask.reshape([1, 1, n_queries, keys]).repeat_dim(0, batch))
}

/// Positions `start..start + len` for every row of a batch, `[batch, len]`.
pub fn positions(batch: usize, start: usize, len: usize, device: &Device) -> Tensor<2, Int> {
    Tensor::<1, Int>::arange(start as i64..(start + len) as i64, device)
        .reshape([1, len])
        .repeat_dim(0, batch)
}
