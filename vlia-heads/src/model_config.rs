//! From an experiment's `[model]` section to model sizes and settings.

use vlia_backbones::PaliGemmaConfig;
use vlia_core::IntentionHead;
use vlia_core::config::{ModelConfig, ModelPreset, RobotIntention};

use crate::error::{HeadsError, Result};
use crate::flow_expert::FlowExpertConfig;
use crate::vlia::{VliaConfig, VliaSettings};

/// Text positions of each preset (the issue's `small`: 16).
pub fn text_len(preset: ModelPreset) -> usize {
    match preset {
        ModelPreset::Tiny => 12,
        ModelPreset::Small => 16,
        ModelPreset::PaliGemma3b224 => 48,
    }
}

/// Model sizes for `config`: the preset, with the vision tower resized to `image_size`
/// (tiny and small), a vocabulary of `vocab_size`, and one embodiment embedding per entry
/// of the run's embodiment list.
pub fn vlia_config(
    config: &ModelConfig,
    head: &dyn IntentionHead,
    vocab_size: usize,
    num_embodiments: usize,
    image_size: usize,
) -> Result<VliaConfig> {
    let mut vlm = PaliGemmaConfig::from_preset(config.preset, vocab_size);
    let expert = match config.preset {
        ModelPreset::Tiny => FlowExpertConfig::tiny(config.horizon, num_embodiments),
        ModelPreset::Small => FlowExpertConfig::small(config.horizon, num_embodiments),
        ModelPreset::PaliGemma3b224 => {
            FlowExpertConfig::gemma_300m(config.horizon, num_embodiments)
        }
    };
    if config.preset == ModelPreset::PaliGemma3b224 {
        if image_size != vlm.vision.image_size {
            return Err(HeadsError::Invalid(format!(
                "paligemma-3b-224 takes 224x224 images, the data has {image_size}x{image_size}"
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
    Ok(VliaConfig::new(
        vlm,
        expert,
        head.tokens_per_intention(),
        head.num_classes(),
        text_len(config.preset),
    ))
}

/// The non-weight settings of `config`.
pub fn vlia_settings(config: &ModelConfig) -> VliaSettings {
    VliaSettings {
        lambda_action: config.lambda_action,
        lambda_intent: config.lambda_intent,
        intention_dropout: config.intention_dropout,
        robot_intention_predicted: config.robot_intention == RobotIntention::Predicted,
        euler_steps: config.euler_steps,
    }
}
