//! The decoder's key/value cache: per layer, the keys (after RoPE) and values of every
//! position seen so far, before grouped-query heads are repeated.

use burn::prelude::*;

/// Keys and values of one layer, `[batch, kv_heads, seq, head_dim]` each.
#[derive(Clone, Debug)]
pub struct LayerCache {
    pub keys: Tensor<4>,
    pub values: Tensor<4>,
}

/// The cache of every layer.
#[derive(Clone, Debug, Default)]
pub struct KvCache {
    pub layers: Vec<LayerCache>,
}

impl KvCache {
    /// Number of cached positions (0 when empty).
    pub fn len(&self) -> usize {
        self.layers.first().map_or(0, |l| l.keys.dims()[2])
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
