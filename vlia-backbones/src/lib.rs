//! # vlia-backbones
//!
//! The VLM side of VLIA, in Burn: a SigLIP-style vision tower ([`siglip`]), a Gemma-style
//! decoder with grouped-query attention, rotate-half RoPE, Gemma RMSNorm and a KV cache
//! ([`gemma`], [`rms_norm`], [`rotary`], [`kv_cache`]), their PaliGemma composition with
//! presets from `tiny` to `paligemma-3b-224` ([`paligemma`]), and block-causal
//! (prefix-LM) masks ([`mask`]), fused flex kernels for the softmax and GELU ([`fused`]), and import of Hugging Face PaliGemma checkpoints,
//! single-file or sharded, f32/f16/bf16 ([`hf_config`], [`safetensors_checkpoint`],
//! [`hf_import`], [`hf_logits`]).

pub mod activation;
pub mod attention;
pub mod camera_groups;
pub mod error;
pub mod fused;
pub mod gemma;
pub mod hf_config;
pub mod hf_import;
pub mod hf_logits;
pub mod kv_cache;
pub mod mask;
pub mod paligemma;
pub mod rms_norm;
pub mod rotary;
pub mod safetensors_checkpoint;
pub mod siglip;
#[cfg(test)]
mod test_util;
pub mod tokenizer;

pub use error::BackboneError;
pub use kv_cache::KvCache;
pub use paligemma::{PaliGemma, PaliGemmaConfig, PrefixCache};
