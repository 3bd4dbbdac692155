//! A Gemma-style decoder: token embedding scaled by sqrt(width), pre-norm blocks of
//! grouped-query attention with rotate-half RoPE and a GeGLU MLP, Gemma RMSNorm, and an
//! lm_head tied to the embedding. Reads like HF `modeling_gemma.py`, one block per
//! screen.

use crate::fused::gelu::gelu_tanh;
use burn::nn::{Embedding, EmbeddingConfig, Linear, LinearConfig};
use burn::prelude::*;

use crate::attention::{attend_grouped, merge_heads, split_heads};
use crate::fused::linear::linear;
use crate::kv_cache::{KvCache, LayerCache};
use crate::rms_norm::{GemmaRmsNorm, GemmaRmsNormConfig};
use crate::rotary::Rotary;

/// Sizes of a Gemma decoder.
#[derive(Config, Debug, PartialEq)]
pub struct GemmaConfig {
    pub vocab_size: usize,
    /// Hidden width.
    pub width: usize,
    /// Number of blocks.
    pub depth: usize,
    /// Inner width of the GeGLU MLP.
    pub mlp_dim: usize,
    pub num_heads: usize,
    /// Key/value heads (1 = multi-query attention).
    pub num_kv_heads: usize,
    pub head_dim: usize,
    #[config(default = 10000.0)]
    pub rope_base: f64,
    #[config(default = 1e-6)]
    pub norm_eps: f64,
}

/// Initial embedding rows of std 1/sqrt(width): the decoder multiplies its inputs by
/// sqrt(width), so text (and intention) tokens enter the first block at RMS ~1, the scale
/// of the projected image tokens. Burn's default N(0, 1) would put them at sqrt(width)
/// (8 at width 64) and drown the image. Gemma's own init (std 0.02 at width 2048) gives
/// RMS 0.9, about the same.
pub fn embedding_initializer(width: usize) -> burn::nn::Initializer {
    burn::nn::Initializer::Normal {
        mean: 0.0,
        std: embedding_std(width),
    }
}

/// The std of [`embedding_initializer`].
pub fn embedding_std(width: usize) -> f64 {
    1.0 / (width.max(1) as f64).sqrt()
}

impl GemmaConfig {
    pub fn init(&self, device: &Device) -> Gemma {
        let norm = GemmaRmsNormConfig::new(self.width).with_epsilon(self.norm_eps);
        Gemma {
            embed_tokens: EmbeddingConfig::new(self.vocab_size, self.width)
                .with_initializer(embedding_initializer(self.width))
                .init(device),
            layers: (0..self.depth).map(|_| self.init_layer(device)).collect(),
            norm: norm.init(device),
            width: self.width,
        }
    }

    fn init_layer(&self, device: &Device) -> GemmaLayer {
        let linear = |i, o| LinearConfig::new(i, o).with_bias(false).init(device);
        let norm = GemmaRmsNormConfig::new(self.width).with_epsilon(self.norm_eps);
        GemmaLayer {
            input_layernorm: norm.init(device),
            attention: GemmaAttention {
                q_proj: linear(self.width, self.num_heads * self.head_dim),
                k_proj: linear(self.width, self.num_kv_heads * self.head_dim),
                v_proj: linear(self.width, self.num_kv_heads * self.head_dim),
                o_proj: linear(self.num_heads * self.head_dim, self.width),
                num_heads: self.num_heads,
                num_kv_heads: self.num_kv_heads,
                head_dim: self.head_dim,
                rope_base: self.rope_base,
            },
            post_attention_layernorm: norm.init(device),
            mlp: GemmaMlp {
                gate_proj: linear(self.width, self.mlp_dim),
                up_proj: linear(self.width, self.mlp_dim),
                down_proj: linear(self.mlp_dim, self.width),
            },
        }
    }
}

/// Grouped-query self-attention with RoPE.
#[derive(Module, Debug)]
pub struct GemmaAttention {
    pub q_proj: Linear,
    pub k_proj: Linear,
    pub v_proj: Linear,
    pub o_proj: Linear,
    pub num_heads: usize,
    pub num_kv_heads: usize,
    pub head_dim: usize,
    pub rope_base: f64,
}

impl GemmaAttention {
    /// The rotations of `positions` `[batch, seq]` for this attention's heads.
    pub fn rotary(&self, positions: Tensor<2, Int>) -> Rotary {
        Rotary::new(positions, self.head_dim, self.rope_base)
    }

    /// Queries, keys and values of `x` (keys and values before head repetition), queries
    /// and keys rotated by `rotary` (of `x`'s positions).
    ///
    /// # Shapes
    /// - x: `[batch, seq, width]`
    /// - output: q `[batch, heads, seq, head_dim]`, k and v `[batch, kv_heads, seq, head_dim]`
    pub fn qkv(&self, x: Tensor<3>, rotary: &Rotary) -> (Tensor<4>, Tensor<4>, Tensor<4>) {
        let q = split_heads(
            linear(&self.q_proj, x.clone()),
            self.num_heads,
            self.head_dim,
        );
        let k = split_heads(
            linear(&self.k_proj, x.clone()),
            self.num_kv_heads,
            self.head_dim,
        );
        let v = split_heads(linear(&self.v_proj, x), self.num_kv_heads, self.head_dim);
        (rotary.apply(q), rotary.apply(k), v)
    }

    /// Attends `q` to `k`, `v` (appended to the cache by the caller) and projects out.
    ///
    /// # Shapes
    /// - q: `[batch, heads, seq_q, head_dim]`; k, v: `[batch, kv_heads, seq_k, head_dim]`
    /// - mask: `[batch, 1, seq_q, seq_k]`, `true` = may not attend
    /// - output: `[batch, seq_q, width]`
    pub fn attend(
        &self,
        q: Tensor<4>,
        k: Tensor<4>,
        v: Tensor<4>,
        mask: Option<Tensor<4, Bool>>,
    ) -> Tensor<3> {
        let out = attend_grouped(q, k, v, mask);
        linear(&self.o_proj, merge_heads(out))
    }
}

/// The GeGLU MLP: `down(gelu_tanh(gate(x)) * up(x))`.
#[derive(Module, Debug)]
pub struct GemmaMlp {
    pub gate_proj: Linear,
    pub up_proj: Linear,
    pub down_proj: Linear,
}

impl GemmaMlp {
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let gate = gelu_tanh(linear(&self.gate_proj, x.clone()));
        linear(&self.down_proj, gate * linear(&self.up_proj, x))
    }
}

/// One pre-norm decoder block.
#[derive(Module, Debug)]
pub struct GemmaLayer {
    pub input_layernorm: GemmaRmsNorm,
    pub attention: GemmaAttention,
    pub post_attention_layernorm: GemmaRmsNorm,
    pub mlp: GemmaMlp,
}

impl GemmaLayer {
    /// # Shapes
    /// - x: `[batch, seq, width]`; `rotary` of its positions
    /// - mask: `[batch, 1, seq, cached + seq]`
    pub fn forward(
        &self,
        x: Tensor<3>,
        rotary: &Rotary,
        mask: Option<Tensor<4, Bool>>,
        cache: Option<LayerCache>,
    ) -> (Tensor<3>, LayerCache) {
        let (q, k, v) = self
            .attention
            .qkv(self.input_layernorm.forward(x.clone()), rotary);
        let (k, v) = match cache {
            Some(c) => (
                Tensor::cat(vec![c.keys, k], 2),
                Tensor::cat(vec![c.values, v], 2),
            ),
            None => (k, v),
        };
        let h = x + self.attention.attend(q, k.clone(), v.clone(), mask);
        let out = h.clone() + self.mlp.forward(self.post_attention_layernorm.forward(h));
        (out, LayerCache { keys: k, values: v })
    }
}

/// The decoder.
#[derive(Module, Debug)]
pub struct Gemma {
    pub embed_tokens: Embedding,
    pub layers: Vec<GemmaLayer>,
    pub norm: GemmaRmsNorm,
    pub width: usize,
}

impl Gemma {
    /// Raw token embeddings (not yet scaled).
    ///
    /// # Shapes
    /// - ids: `[batch, seq]` -> `[batch, seq, width]`
    pub fn embed(&self, ids: Tensor<2, Int>) -> Tensor<3> {
        self.embed_tokens.forward(ids)
    }

    /// Runs the blocks over `embeds` (multiplied by sqrt(width) first, as Gemma does for
    /// every input embedding), continuing `cache`, and returns the final-normed hidden
    /// states with the extended cache.
    ///
    /// # Shapes
    /// - embeds: `[batch, seq, width]`; positions: `[batch, seq]`
    /// - mask: `[batch, 1, seq, cache.len() + seq]` (`None` = attend to everything)
    /// - output: `[batch, seq, width]`
    pub fn forward(
        &self,
        embeds: Tensor<3>,
        positions: Tensor<2, Int>,
        mask: Option<Tensor<4, Bool>>,
        cache: Option<KvCache>,
    ) -> (Tensor<3>, KvCache) {
        let mut x = embeds * (self.width as f64).sqrt();
        let mut old = cache
            .map(|c| c.layers.into_iter().map(Some).collect::<Vec<_>>())
            .unwrap_or_default();
        old.resize_with(self.layers.len(), || None);
        let mut layers = Vec::with_capacity(self.layers.len());
        // Every layer has the same head size and RoPE base: one rotation for all.
        let rotary = self.layers.first().map(|l| l.attention.rotary(positions));
        for (layer, cached) in self.layers.iter().zip(old) {
            let rotary = rotary.as_ref().expect("a layer exists");
            let (out, c) = layer.forward(x, rotary, mask.clone(), cached);
            x = out;
            layers.push(c);
        }
        (self.norm.forward(x), KvCache { layers })
    }

    /// Logits through the tied embedding.
    ///
    /// # Shapes
    /// - hidden: `[batch, seq, width]` -> `[batch, seq, vocab]`
    pub fn logits(&self, hidden: Tensor<3>) -> Tensor<3> {
        let [b, s, w] = hidden.dims();
        let embedding = self.embed_tokens.weight.val(); // [vocab, width]
        let vocab = embedding.dims()[0];
        hidden
            .reshape([b * s, w])
            .matmul(embedding.transpose())
            .reshape([b, s, vocab])
    }
}
