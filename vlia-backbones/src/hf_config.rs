//! The parts of a Hugging Face PaliGemma `config.json` that define the architecture.
//! Fields Google's published configs leave out take the defaults transformers uses for
//! them; anything this implementation does not support is an error, not a silent
//! approximation.

use std::path::Path;

use serde::Deserialize;

use crate::error::{BackboneError, Result};
use crate::gemma::GemmaConfig;
use crate::paligemma::PaliGemmaConfig;
use crate::siglip::SiglipConfig;

#[derive(Debug, Deserialize)]
struct RawConfig {
    text_config: RawText,
    vision_config: RawVision,
    image_token_index: Option<i64>,
    image_token_id: Option<i64>,
}

#[derive(Debug, Deserialize)]
struct RawText {
    model_type: Option<String>,
    hidden_size: usize,
    intermediate_size: usize,
    num_hidden_layers: usize,
    num_attention_heads: usize,
    num_key_value_heads: usize,
    #[serde(default = "default_head_dim")]
    head_dim: usize,
    vocab_size: usize,
    #[serde(default = "default_eps")]
    rms_norm_eps: f64,
    rope_theta: Option<f64>,
    rope_parameters: Option<RawRope>,
    hidden_activation: Option<String>,
    #[serde(default = "default_max_positions")]
    max_position_embeddings: usize,
}

#[derive(Debug, Deserialize)]
struct RawRope {
    rope_theta: Option<f64>,
    rope_type: Option<String>,
}

#[derive(Debug, Deserialize)]
struct RawVision {
    hidden_size: usize,
    intermediate_size: usize,
    num_hidden_layers: usize,
    num_attention_heads: usize,
    #[serde(default = "default_image_size")]
    image_size: usize,
    patch_size: usize,
    #[serde(default = "default_eps")]
    layer_norm_eps: f64,
    hidden_act: Option<String>,
    #[serde(default)]
    vision_use_head: bool,
}

fn default_head_dim() -> usize {
    256
}
fn default_eps() -> f64 {
    1e-6
}
fn default_image_size() -> usize {
    224
}
fn default_max_positions() -> usize {
    8192
}

/// The largest width, depth, head count or vocabulary a `config.json` may state: about
/// 16x the largest PaliGemma and Gemma configs (width 2,304-4,096, 27-46 blocks, 257,216
/// tokens, 448x448 pixels); past them a value is a typo that would allocate terabytes.
const MAX_WIDTH: usize = 1 << 16;
const MAX_DEPTH: usize = 1024;
const MAX_HEADS: usize = 1024;
const MAX_VOCAB: usize = 1 << 22;
const MAX_IMAGE_SIDE: usize = 8192;
const MAX_POSITIONS: usize = 1 << 20;

/// Every size the modules divide by or allocate from, named by its `config.json` key:
/// zero or past its limit, heads that do not split the width, patches that do not fit
/// the image, epsilons and RoPE bases that are not positive and finite.
fn size_problems(t: &RawText, v: &RawVision, rope_base: f64) -> Vec<String> {
    let mut problems = Vec::new();
    let sizes = [
        ("text_config.hidden_size", t.hidden_size, MAX_WIDTH),
        (
            "text_config.intermediate_size",
            t.intermediate_size,
            4 * MAX_WIDTH,
        ),
        (
            "text_config.num_hidden_layers",
            t.num_hidden_layers,
            MAX_DEPTH,
        ),
        (
            "text_config.num_attention_heads",
            t.num_attention_heads,
            MAX_HEADS,
        ),
        (
            "text_config.num_key_value_heads",
            t.num_key_value_heads,
            MAX_HEADS,
        ),
        ("text_config.head_dim", t.head_dim, MAX_WIDTH),
        ("text_config.vocab_size", t.vocab_size, MAX_VOCAB),
        (
            "text_config.max_position_embeddings",
            t.max_position_embeddings,
            MAX_POSITIONS,
        ),
        ("vision_config.hidden_size", v.hidden_size, MAX_WIDTH),
        (
            "vision_config.intermediate_size",
            v.intermediate_size,
            4 * MAX_WIDTH,
        ),
        (
            "vision_config.num_hidden_layers",
            v.num_hidden_layers,
            MAX_DEPTH,
        ),
        (
            "vision_config.num_attention_heads",
            v.num_attention_heads,
            MAX_HEADS,
        ),
        ("vision_config.image_size", v.image_size, MAX_IMAGE_SIDE),
        ("vision_config.patch_size", v.patch_size, MAX_IMAGE_SIDE),
    ];
    for (key, value, max) in sizes {
        if value == 0 || value > max {
            problems.push(format!("{key} = {value} (must be 1..={max})"));
        }
    }
    if v.num_attention_heads > 0 && !v.hidden_size.is_multiple_of(v.num_attention_heads) {
        problems.push(format!(
            "vision_config.hidden_size = {} is not a multiple of vision_config.num_attention_heads = {}",
            v.hidden_size, v.num_attention_heads
        ));
    }
    if v.patch_size > 0
        && (v.patch_size > v.image_size || !v.image_size.is_multiple_of(v.patch_size))
    {
        problems.push(format!(
            "vision_config.image_size = {} is not a multiple of vision_config.patch_size = {}",
            v.image_size, v.patch_size
        ));
    }
    if t.num_key_value_heads > 0 && !t.num_attention_heads.is_multiple_of(t.num_key_value_heads) {
        problems.push(
            "text_config.num_attention_heads must be a multiple of text_config.num_key_value_heads"
                .into(),
        );
    }
    for (key, value) in [
        ("text_config.rms_norm_eps", t.rms_norm_eps),
        ("vision_config.layer_norm_eps", v.layer_norm_eps),
        ("text_config.rope_theta", rope_base),
    ] {
        if !(value.is_finite() && value > 0.0) {
            problems.push(format!("{key} = {value} (must be positive and finite)"));
        }
    }
    problems
}

/// Architecture and special tokens of a checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct HfPaliGemmaConfig {
    pub model: PaliGemmaConfig,
    /// The id HF puts at image positions of `input_ids`.
    pub image_token_index: i64,
    /// `text_config.max_position_embeddings`: the longest sequence the checkpoint takes.
    pub max_positions: usize,
}

/// Reads `config.json`.
pub fn read_hf_config(path: &Path) -> Result<HfPaliGemmaConfig> {
    let bad = |message: String| BackboneError::BadFile {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|source| BackboneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let raw: RawConfig = serde_json::from_str(&text)
        .map_err(|e| bad(format!("not a PaliGemma config.json: {e}")))?;
    let t = &raw.text_config;
    if let Some(kind) = t.model_type.as_deref().filter(|k| *k != "gemma") {
        return Err(bad(format!(
            "text_config.model_type `{kind}` is not supported (only Gemma 1, as in PaliGemma 1)"
        )));
    }
    let tanh_gelu = |a: &Option<String>| {
        a.as_deref()
            .is_none_or(|a| a == "gelu_pytorch_tanh" || a == "gelu_tanh")
    };
    if !tanh_gelu(&t.hidden_activation) || !tanh_gelu(&raw.vision_config.hidden_act) {
        return Err(bad(
            "only the tanh-approximate GELU activation (`gelu_pytorch_tanh`) is supported".into(),
        ));
    }
    if raw.vision_config.vision_use_head {
        return Err(bad(
            "vision_config.vision_use_head = true is not supported (PaliGemma has no vision head)"
                .into(),
        ));
    }
    if let Some(kind) = t
        .rope_parameters
        .as_ref()
        .and_then(|r| r.rope_type.as_deref())
        .filter(|k| *k != "default")
    {
        return Err(bad(format!("rope_type `{kind}` is not supported")));
    }
    let rope_base = t
        .rope_parameters
        .as_ref()
        .and_then(|r| r.rope_theta)
        .or(t.rope_theta)
        .unwrap_or(10000.0);
    let v = &raw.vision_config;
    let problems = size_problems(t, v, rope_base);
    if !problems.is_empty() {
        return Err(bad(format!(
            "an architecture VLIA cannot build: {}",
            problems.join("; ")
        )));
    }
    let model = PaliGemmaConfig {
        vision: SiglipConfig::new(
            v.image_size,
            v.patch_size,
            v.hidden_size,
            v.num_hidden_layers,
            v.intermediate_size,
            v.num_attention_heads,
        )
        .with_layer_norm_eps(v.layer_norm_eps),
        decoder: GemmaConfig::new(
            t.vocab_size,
            t.hidden_size,
            t.num_hidden_layers,
            t.intermediate_size,
            t.num_attention_heads,
            t.num_key_value_heads,
            t.head_dim,
        )
        .with_rope_base(rope_base)
        .with_norm_eps(t.rms_norm_eps),
    };
    let image_token_index = raw
        .image_token_index
        .or(raw.image_token_id)
        .ok_or_else(|| bad("no image_token_index".into()))?;
    Ok(HfPaliGemmaConfig {
        model,
        image_token_index,
        max_positions: t.max_position_embeddings,
    })
}
