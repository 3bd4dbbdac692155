//! # vlia-backbones
//!
//! The VLM side of VLIA: SigLIP-style vision tower, projector, Gemma-style decoder with a
//! KV cache, PaliGemma composition and checkpoint import. Empty until the model issue
//! lands; the crate exists so the workspace has its final shape.
