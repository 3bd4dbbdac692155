//! From an experiment's `[model]` section to model sizes and settings.

use crate::config::{ModelConfig, ModelPreset, ModelSize, RobotIntention};
use vlia_backbones::PaliGemmaConfig;
use vlia_core::{ImageSize, IntentionHead};

use crate::error::{HeadsError, Result};
use crate::flow_expert::FlowExpertConfig;
use crate::intention_point::point_shares;
use crate::vlia::{VliaConfig, VliaSettings};

/// Text positions of each preset (the issue's `small`: 16).
pub fn text_len(preset: ModelPreset) -> usize {
    match preset {
        ModelPreset::Tiny => 12,
        ModelPreset::Base | ModelPreset::Small => 16,
        ModelPreset::PaliGemma3b224 => 48,
    }
}

/// Model sizes for `config`: the preset with `[model.size]` over it, the vision tower
/// resized to `image_size` (all presets but paligemma-3b-224), a vocabulary of
/// `vocab_size`, and one embodiment embedding per entry of the run's embodiment list.
pub fn vlia_config(
    config: &ModelConfig,
    head: &dyn IntentionHead,
    vocab_size: usize,
    num_embodiments: usize,
    image_size: usize,
) -> Result<VliaConfig> {
    let mut vlm = vlm_preset(config.preset, vocab_size);
    let mut expert = match config.preset {
        ModelPreset::Tiny => FlowExpertConfig::tiny(config.horizon, num_embodiments),
        ModelPreset::Base => FlowExpertConfig::base(config.horizon, num_embodiments),
        ModelPreset::Small => FlowExpertConfig::small(config.horizon, num_embodiments),
        ModelPreset::PaliGemma3b224 => {
            FlowExpertConfig::gemma_300m(config.horizon, num_embodiments)
        }
    };
    apply_size(&config.size, &mut vlm, &mut expert)?;
    if vlm.decoder.vocab_size < vocab_size {
        return Err(HeadsError::Invalid(format!(
            "the decoder's embedding has {} rows, fewer than the tokenizer's {vocab_size} ids: raise model.size.vocab_size or use another tokenizer",
            vlm.decoder.vocab_size
        )));
    }
    if config.preset == ModelPreset::PaliGemma3b224 {
        if image_size != vlm.vision.image_size {
            return Err(HeadsError::Invalid(format!(
                "paligemma-3b-224 takes 224x224 images: set model.image_size = 224 (the model input is {image_size}x{image_size}; cameras of any size are fitted to it)"
            )));
        }
    } else {
        if !image_size.is_multiple_of(vlm.vision.patch_size) {
            return Err(HeadsError::Invalid(format!(
                "image size {image_size} is not a multiple of the patch size {}",
                vlm.vision.patch_size
            )));
        }
        vlm.vision.image_size = image_size;
    }
    let intention_points = if config.intention_point {
        expert.intention_point = true;
        let image = ImageSize::new(vlm.vision.image_size as u32, vlm.vision.image_size as u32)
            .map_err(|e| HeadsError::Invalid(e.to_string()))?;
        point_shares(head, image)?
    } else {
        Vec::new()
    };
    Ok(VliaConfig::new(
        vlm,
        expert,
        head.tokens_per_intention(),
        head.num_classes(),
        text_len(config.preset),
    )
    .with_intention_points(intention_points))
}

/// Writes `[model.size]` over the preset and checks that the result fits together.
fn apply_size(
    size: &ModelSize,
    vlm: &mut PaliGemmaConfig,
    expert: &mut FlowExpertConfig,
) -> Result<()> {
    let set = |field: &mut usize, value: Option<usize>| {
        if let Some(v) = value {
            *field = v;
        }
    };
    set(&mut vlm.vision.patch_size, size.patch_size);
    set(&mut vlm.vision.width, size.vision_width);
    set(&mut vlm.vision.depth, size.vision_depth);
    set(&mut vlm.vision.num_heads, size.vision_heads);
    set(&mut vlm.vision.mlp_dim, size.vision_mlp);
    set(&mut vlm.decoder.width, size.decoder_width);
    set(&mut vlm.decoder.depth, size.decoder_depth);
    set(&mut vlm.decoder.num_heads, size.decoder_heads);
    set(&mut vlm.decoder.num_kv_heads, size.decoder_kv_heads);
    set(&mut vlm.decoder.head_dim, size.decoder_head_dim);
    set(&mut vlm.decoder.mlp_dim, size.decoder_mlp);
    set(&mut vlm.decoder.vocab_size, size.vocab_size);
    set(&mut expert.width, size.expert_width);
    set(&mut expert.mlp_dim, size.expert_mlp);
    // The expert attends jointly with the decoder, layer by layer.
    expert.depth = vlm.decoder.depth;
    expert.num_heads = vlm.decoder.num_heads;
    expert.num_kv_heads = vlm.decoder.num_kv_heads;
    expert.head_dim = vlm.decoder.head_dim;
    let v = &vlm.vision;
    if !v.width.is_multiple_of(v.num_heads) {
        return Err(HeadsError::Invalid(format!(
            "model.size: vision_width {} is not a multiple of vision_heads {}",
            v.width, v.num_heads
        )));
    }
    let d = &vlm.decoder;
    if !d.num_heads.is_multiple_of(d.num_kv_heads) {
        return Err(HeadsError::Invalid(format!(
            "model.size: decoder_heads {} is not a multiple of decoder_kv_heads {}",
            d.num_heads, d.num_kv_heads
        )));
    }
    Ok(())
}

/// The non-weight settings of `config`.
pub fn vlia_settings(config: &ModelConfig) -> VliaSettings {
    VliaSettings {
        lambda_action: config.lambda_action,
        lambda_intent: config.lambda_intent,
        intention_dropout: config.intention_dropout,
        // Robot samples without a given (oracle) intention fall back to the prediction.
        robot_intention_predicted: config.robot_intention != RobotIntention::None,
        euler_steps: config.euler_steps,
    }
}

/// The settings of a default `[model]` section (the paper's loss weights, no intention
/// dropout, 10 Euler steps): what tests and benches start from.
impl Default for VliaSettings {
    fn default() -> Self {
        vlia_settings(&ModelConfig::default())
    }
}

/// The VLM sizes a `model.preset` names (`paligemma-3b-224` keeps its own vocabulary).
pub fn vlm_preset(preset: ModelPreset, vocab_size: usize) -> PaliGemmaConfig {
    match preset {
        ModelPreset::Tiny => PaliGemmaConfig::tiny(vocab_size),
        ModelPreset::Base => PaliGemmaConfig::base(vocab_size),
        ModelPreset::Small => PaliGemmaConfig::small(vocab_size),
        ModelPreset::PaliGemma3b224 => PaliGemmaConfig::paligemma_3b_224(),
    }
}
