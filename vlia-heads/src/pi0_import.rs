//! LeRobot's PyTorch pi0 checkpoints (`PI0Policy.save_pretrained`: one
//! `model.safetensors`) as the starting point of a VLIA model.
//!
//! What maps where (VLIA's expert is pi0's action expert with its own input and output
//! projections):
//!
//! | pi0 key | VLIA |
//! |---|---|
//! | `model.paligemma_with_expert.paligemma.*` | the VLM (`vlm.*`), as a Hugging Face PaliGemma |
//! | `model.paligemma_with_expert.gemma_expert.model.layers.N.*` | `expert.layers.N` (norms, attention, MLP) |
//! | `model.paligemma_with_expert.gemma_expert.model.norm.weight` | `expert.norm` |
//! | `model.action_time_mlp_in` / `_out` | `expert.time_in` / `time_out` (both fuse `[action, time]` with a swish between, on the same sine-cosine time features) |
//!
//! Left out on purpose, and new in VLIA: `model.state_proj`, `model.action_in_proj` and
//! `model.action_out_proj` (pi0 pads states and actions to 32 dimensions in its
//! robot's order, VLIA to its unified 48-D layout, so the rows mean other things), and
//! the expert's `lm_head` (pi0 never uses it). The state, action and embodiment
//! embeddings, the intention point's input (`model.intention_point`) and the whole
//! intention head (start embedding, token embedding, classifier) start fresh.

use std::path::Path;

use burn::prelude::*;
use vlia_backbones::hf_import::{GemmaBlock, WeightSource, canonical_key};
use vlia_backbones::safetensors_checkpoint::{SINGLE_FILE, SafetensorsCheckpoint};

use crate::error::Result;
use crate::vlia::Vlia;

const VLM: &str = "model.paligemma_with_expert.paligemma.";
const EXPERT: &str = "model.paligemma_with_expert.gemma_expert.model.";

/// The name VLIA's loader asks for under a pi0 key, or `None` for keys left out.
fn rename(key: &str) -> Option<String> {
    if let Some(rest) = key.strip_prefix(VLM) {
        return Some(canonical_key(rest));
    }
    if let Some(rest) = key.strip_prefix(EXPERT) {
        return Some(format!("expert.{rest}"));
    }
    if let Some(rest) = key.strip_prefix("model.action_time_mlp_in.") {
        return Some(format!("expert.time_in.{rest}"));
    }
    if let Some(rest) = key.strip_prefix("model.action_time_mlp_out.") {
        return Some(format!("expert.time_out.{rest}"));
    }
    // state_proj, action_in_proj, action_out_proj and gemma_expert.lm_head (see above);
    // anything else is reported as unexpected by `finish`.
    let left_out = [
        "model.state_proj.",
        "model.action_in_proj.",
        "model.action_out_proj.",
        "model.paligemma_with_expert.gemma_expert.lm_head.",
    ];
    if left_out.iter().any(|p| key.starts_with(p)) {
        None
    } else {
        Some(key.to_string())
    }
}

/// Opens the LeRobot pi0 checkpoint at `path` (its folder or its `model.safetensors`),
/// reading the header only: cheap enough to check a run's starting point up front.
pub fn open_pi0(path: &Path) -> Result<SafetensorsCheckpoint> {
    let file = if path.is_dir() {
        path.join(SINGLE_FILE)
    } else {
        path.to_path_buf()
    };
    Ok(SafetensorsCheckpoint::open_file(&file)?)
}

/// `model` with its VLM, expert blocks and time MLP from the pi0 checkpoint at `path`
/// (a `pretrained_model` folder or its `model.safetensors`), and the keys left out.
/// The model must have pi0's sizes; every missing, unexpected or mis-shaped key is
/// reported together.
pub fn load_pi0_into(mut model: Vlia, path: &Path, device: &Device) -> Result<(Vlia, Vec<String>)> {
    let mut weights = WeightSource::renamed(open_pi0(path)?, device, rename)?;
    weights.load_paligemma(&mut model.vlm);
    for (i, layer) in model.expert.layers.iter_mut().enumerate() {
        weights.gemma_block(
            GemmaBlock {
                input_layernorm: &mut layer.input_layernorm,
                attention: &mut layer.attention,
                post_attention_layernorm: &mut layer.post_attention_layernorm,
                mlp: &mut layer.mlp,
            },
            &format!("expert.layers.{i}"),
        );
    }
    weights.set(&mut model.expert.norm.weight, "expert.norm.weight");
    weights.linear(&mut model.expert.time_in, "expert.time_in");
    weights.linear(&mut model.expert.time_out, "expert.time_out");
    let skipped = weights.skipped().to_vec();
    weights.finish()?;
    Ok((model, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow_expert::FlowExpertConfig;
    use crate::vlia::VliaConfig;
    use vlia_backbones::PaliGemmaConfig;

    fn fixture() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../vlia-backbones/fixtures/tiny_pi0")
    }

    /// VLIA's `tiny` preset at 64x64 with the fixture's vocabulary (1,413 ids).
    fn tiny(device: &Device) -> Vlia {
        let mut vlm = PaliGemmaConfig::tiny(1413);
        vlm.vision.image_size = 64;
        VliaConfig::new(vlm, FlowExpertConfig::tiny(16, 2), 2, 32, 12)
            .init(device)
            .unwrap()
    }

    fn values(tensor: Tensor<2>) -> Vec<f32> {
        tensor.into_data().try_to_vec::<f32>().unwrap()
    }

    /// The fixture's tensor `key` as f32, transposed when it is a PyTorch Linear weight.
    fn stored(key: &str, transpose: bool) -> Vec<f32> {
        let checkpoint = SafetensorsCheckpoint::open_dir(&fixture()).unwrap();
        let data = checkpoint.read_f32(key).unwrap().unwrap();
        let shape = data.shape().to_vec();
        let t = Tensor::<2>::from_data(data, &Device::flex());
        let t = if transpose { t.transpose() } else { t };
        assert_eq!(shape.len(), 2, "{key}");
        values(t)
    }

    #[test]
    fn a_pi0_checkpoint_fills_the_vlm_the_expert_blocks_and_the_time_mlp() {
        // fixtures/make_tiny_pi0.py: LeRobot's PI0Policy layout, bf16 with f32 norms, the
        // PaliGemma embedding stored as its tied lm_head.
        let device = Device::flex();
        let fresh = tiny(&device);
        let state_in_before = values(fresh.expert.state_in.weight.val());
        let (model, skipped) = load_pi0_into(fresh, &fixture(), &device).unwrap();
        assert_eq!(
            values(model.vlm.decoder.embed_tokens.weight.val()),
            stored(
                "model.paligemma_with_expert.paligemma.lm_head.weight",
                false
            )
        );
        assert_eq!(
            values(model.expert.layers[1].attention.k_proj.weight.val()),
            stored(
                "model.paligemma_with_expert.gemma_expert.model.layers.1.self_attn.k_proj.weight",
                true
            )
        );
        assert_eq!(
            values(model.expert.time_in.weight.val()),
            stored("model.action_time_mlp_in.weight", true)
        );
        // Left out: pi0's 32-D projections stay VLIA's fresh 48-D ones.
        assert_eq!(values(model.expert.state_in.weight.val()), state_in_before);
        let mut skipped = skipped;
        skipped.sort();
        assert_eq!(
            skipped,
            [
                "model.action_in_proj.bias",
                "model.action_in_proj.weight",
                "model.action_out_proj.bias",
                "model.action_out_proj.weight",
                "model.paligemma_with_expert.gemma_expert.lm_head.weight",
                "model.state_proj.bias",
                "model.state_proj.weight",
            ]
        );
    }

    #[test]
    fn a_model_of_other_sizes_names_every_mis_shaped_key() {
        let device = Device::flex();
        let mut vlm = PaliGemmaConfig::tiny(1413);
        vlm.vision.image_size = 64;
        let mut expert = FlowExpertConfig::tiny(16, 2);
        expert.width = 48;
        let wide = VliaConfig::new(vlm, expert, 2, 32, 12)
            .init(&device)
            .unwrap();
        let err = load_pi0_into(wide, &fixture(), &device)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("mis-shaped: model.paligemma_with_expert.gemma_expert.model.norm.weight is [32] in the file, the config needs [48]"), "{err}");
        assert!(err.contains("model.action_time_mlp_in.weight"), "{err}");
        let err = load_pi0_into(tiny(&device), Path::new("/nonexistent/pi0"), &device)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("/nonexistent/pi0"), "{err}");
    }
}
