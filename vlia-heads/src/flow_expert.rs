//! The flow-matching action expert, pi0 style: a smaller Gemma-like transformer whose
//! tokens (one state token, then H noisy action tokens) attend, layer by layer, to the
//! VLM's cached keys and values of the prefix and intention tokens ("mixture of
//! transformers": separate weights, one shared softmax). An embodiment embedding lets
//! one expert serve human hands and robots.

use burn::nn::{Embedding, EmbeddingConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::silu;

use vlia_backbones::KvCache;
use vlia_backbones::gemma::{GemmaAttention, GemmaConfig, GemmaMlp};
use vlia_backbones::rms_norm::{GemmaRmsNorm, GemmaRmsNormConfig};

use crate::intention_point::INTENTION_POINT_DIM;
use crate::time_embedding::time_embedding;
use vlia_backbones::fused::linear::linear;

/// Sizes of the action expert. Depth, heads, KV heads and head_dim must equal the VLM's,
/// since both share each layer's attention.
#[derive(Config, Debug, PartialEq)]
pub struct FlowExpertConfig {
    pub width: usize,
    pub depth: usize,
    pub mlp_dim: usize,
    pub num_heads: usize,
    pub num_kv_heads: usize,
    pub head_dim: usize,
    /// Action chunk length H.
    pub horizon: usize,
    /// Number of embodiments the expert can be told apart.
    pub num_embodiments: usize,
    #[config(default = 48)]
    pub action_dim: usize,
    #[config(default = 10000.0)]
    pub rope_base: f64,
    /// Whether the state token also takes the intention as a point (x, y in [-1, 1],
    /// present flag): `model.intention_point`.
    #[config(default = false)]
    pub intention_point: bool,
}

impl FlowExpertConfig {
    /// For unit tests (pairs with the `tiny` VLM).
    pub fn tiny(horizon: usize, num_embodiments: usize) -> Self {
        FlowExpertConfig::new(32, 2, 64, 2, 1, 32, horizon, num_embodiments)
    }

    /// Pairs with the `base` VLM: width 64, depth 3, 4 heads, 1 KV head, head_dim 32,
    /// MLP 256.
    pub fn base(horizon: usize, num_embodiments: usize) -> Self {
        FlowExpertConfig::new(64, 3, 256, 4, 1, 32, horizon, num_embodiments)
    }

    /// The embedded default: width 128, depth 4, 4 heads, 1 KV head, head_dim 64, MLP 512.
    pub fn small(horizon: usize, num_embodiments: usize) -> Self {
        FlowExpertConfig::new(128, 4, 512, 4, 1, 64, horizon, num_embodiments)
    }

    /// openpi's `gemma_300m` (pairs with PaliGemma-3B).
    pub fn gemma_300m(horizon: usize, num_embodiments: usize) -> Self {
        FlowExpertConfig::new(1024, 18, 4096, 8, 1, 256, horizon, num_embodiments)
    }

    /// Checks that this expert can share attention with `vlm`.
    pub fn check_compatible(&self, vlm: &GemmaConfig) -> Result<(), String> {
        let ours = (self.depth, self.num_heads, self.num_kv_heads, self.head_dim);
        let theirs = (vlm.depth, vlm.num_heads, vlm.num_kv_heads, vlm.head_dim);
        if ours != theirs {
            return Err(format!(
                "the action expert (depth, heads, kv heads, head_dim) = {ours:?} must equal the VLM's {theirs:?}"
            ));
        }
        Ok(())
    }

    pub fn init(&self, device: &Device) -> FlowExpert {
        let gemma = GemmaConfig::new(
            1,
            self.width,
            self.depth,
            self.mlp_dim,
            self.num_heads,
            self.num_kv_heads,
            self.head_dim,
        )
        .with_rope_base(self.rope_base);
        // Reuse the decoder's block shapes; the expert owns its own weights.
        let decoder = gemma.init(device);
        let norm = GemmaRmsNormConfig::new(self.width);
        let linear = |i, o| LinearConfig::new(i, o).init(device);
        FlowExpert {
            layers: decoder
                .layers
                .into_iter()
                .map(|l| ExpertLayer {
                    input_layernorm: l.input_layernorm,
                    attention: l.attention,
                    post_attention_layernorm: l.post_attention_layernorm,
                    mlp: l.mlp,
                })
                .collect(),
            norm: norm.init(device),
            state_in: linear(self.action_dim, self.width),
            action_in: linear(self.action_dim, self.width),
            time_in: linear(2 * self.width, self.width),
            time_out: linear(self.width, self.width),
            action_out: linear(self.width, self.action_dim),
            embodiment: EmbeddingConfig::new(self.num_embodiments.max(1), self.width).init(device),
            intention_point_in: self
                .intention_point
                .then(|| linear(INTENTION_POINT_DIM, self.width)),
            width: self.width,
            horizon: self.horizon,
        }
    }
}

/// What the expert is conditioned on besides the state.
#[derive(Clone, Debug)]
pub struct ExpertContext {
    /// The VLM's keys and values of the prefix (and intention tokens).
    pub cache: KvCache,
    /// `[B, 1, 1 + H, cache + 1 + H]`, `true` = may not attend.
    pub mask: Option<Tensor<4, Bool>>,
    /// `[B, 1 + H]` positions of the state and action tokens.
    pub positions: Tensor<2, Int>,
    /// `[B]` embodiment indices.
    pub embodiments: Tensor<1, Int>,
    /// `[B, 1, 48]`: 1 on the embodiment's real dimensions; padded ones stay exactly 0 in
    /// every noisy action the expert sees.
    pub action_dims: Tensor<3>,
    /// `[B, INTENTION_POINT_DIM]`: the intention as a point (x, y in [-1, 1] of the image, then 1 where the
    /// sample's expert sees an intention, 0 and a zero point where not), for an expert
    /// built with `intention_point`; `None` for one without.
    pub intention_point: Option<Tensor<2>>,
}

/// One expert block; its attention keys/values are appended to the VLM's.
#[derive(Module, Debug)]
pub struct ExpertLayer {
    pub input_layernorm: GemmaRmsNorm,
    pub attention: GemmaAttention,
    pub post_attention_layernorm: GemmaRmsNorm,
    pub mlp: GemmaMlp,
}

/// The expert.
#[derive(Module, Debug)]
pub struct FlowExpert {
    pub layers: Vec<ExpertLayer>,
    pub norm: GemmaRmsNorm,
    pub state_in: Linear,
    pub action_in: Linear,
    /// The action/time MLP: concat -> Linear -> swish -> Linear.
    pub time_in: Linear,
    pub time_out: Linear,
    pub action_out: Linear,
    pub embodiment: Embedding,
    /// The intention point into the state token (`model.intention_point`), or none.
    pub intention_point_in: Option<Linear>,
    pub width: usize,
    pub horizon: usize,
}

impl FlowExpert {
    /// The predicted flow velocity of `noisy` actions at `time`.
    ///
    /// # Shapes
    /// - context: the VLM cache over `P` positions, the mask
    ///   `[batch, 1, 1 + H, P + 1 + H]`, positions `[batch, 1 + H]`, embodiments `[batch]`
    /// - state: `[batch, 48]`; noisy: `[batch, H, 48]`; time: `[batch]`
    /// - output: `[batch, H, 48]`
    pub fn velocity(
        &self,
        context: &ExpertContext,
        state: Tensor<2>,
        noisy: Tensor<3>,
        time: Tensor<1>,
    ) -> Tensor<3> {
        let [b, h, _] = noisy.dims();
        let body = self
            .embodiment
            .forward(context.embodiments.clone().reshape([b, 1])); // [b, 1, w]
        let mut state_token = linear(&self.state_in, state) + body.clone().reshape([b, self.width]);
        if let Some(point_in) = &self.intention_point_in {
            let point = context
                .intention_point
                .clone()
                .expect("an expert built with intention_point gets the intention point");
            state_token = state_token + linear(point_in, point);
        }
        let state_token = state_token.reshape([b, 1, self.width]);
        let time = time_embedding(time, self.width)
            .reshape([b, 1, self.width])
            .repeat_dim(1, h);
        let actions = linear(&self.action_in, noisy);
        let fused = linear(
            &self.time_out,
            silu(linear(&self.time_in, Tensor::cat(vec![actions, time], 2))),
        );
        let mut x = Tensor::cat(vec![state_token, fused + body], 1);
        // Every layer has the same head size and RoPE base: one rotation for all.
        let rotary = self
            .layers
            .first()
            .map(|l| l.attention.rotary(context.positions.clone()));
        for (layer, cached) in self.layers.iter().zip(&context.cache.layers) {
            let rotary = rotary.as_ref().expect("a layer exists");
            let (q, k, v) = layer
                .attention
                .qkv(layer.input_layernorm.forward(x.clone()), rotary);
            let keys = Tensor::cat(vec![cached.keys.clone(), k], 2);
            let values = Tensor::cat(vec![cached.values.clone(), v], 2);
            x = x.clone()
                + layer
                    .attention
                    .attend(q, keys, values, context.mask.clone());
            x = x.clone() + layer.mlp.forward(layer.post_attention_layernorm.forward(x));
        }
        linear(&self.action_out, self.norm.forward(x).narrow(1, 1, h))
    }
}
