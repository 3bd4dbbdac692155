//! A rough estimate of the memory one training step takes, so that a batch far beyond the
//! machine can be refused before any work instead of aborting mid-run (an allocation
//! failure kills the process without a checkpoint).
//!
//! Activations kept for the backward pass dominate: per block about `T * (12 d + 4 m)`
//! floats (the inputs of every projection, norm and activation) plus `3 h T_q T_k` for the
//! attention scores and probabilities, summed over the vision tower, the decoder and the
//! action expert (which attends to the prefix too). Parameters cost weights, gradients, two
//! AdamW moments and the EMA copy. On this project's presets that sum falls 25-35% short
//! of the measured growth of peak RSS per sample (tiny: 2.7 MB, small: 23.6 MB at 64x64,
//! `/usr/bin/time -v`), so it is scaled by [`MEASURED_SCALE`].

use crate::vlia::VliaConfig;

/// Measured peak RSS per sample over the formula's count (see the module docs).
pub const MEASURED_SCALE: f64 = 1.35;

/// Process overhead besides the model: code, generated data, allocator slack (measured
/// ~100 MB for a tiny run at batch 32).
const BASE_BYTES: f64 = 100e6;

/// One transformer block's kept activations, in floats.
fn block(tokens: usize, keys: usize, width: usize, mlp: usize, heads: usize) -> f64 {
    let (t, k) = (tokens as f64, keys as f64);
    t * (12.0 * width as f64 + 4.0 * mlp as f64) + 3.0 * heads as f64 * t * k
}

/// Estimated peak bytes of one training step of `config` at `batch` samples, with
/// `parameters` model parameters.
pub fn training_step_bytes(config: &VliaConfig, batch: usize, parameters: usize) -> f64 {
    let v = &config.vlm.vision;
    let d = &config.vlm.decoder;
    let e = &config.expert;
    let patches = v.num_patches();
    let prefix = patches + config.text_len + config.intention_tokens + 1;
    // The expert's tokens: the state, then the action chunk.
    let suffix = config.expert.horizon + 1;
    let per_sample = v.depth as f64 * block(patches, patches, v.width, v.mlp_dim, v.num_heads)
        + d.depth as f64 * block(prefix, prefix, d.width, d.mlp_dim, d.num_heads)
        + e.depth as f64 * block(suffix, prefix + suffix, e.width, e.mlp_dim, e.num_heads);
    let activations = 4.0 * per_sample * batch as f64 * MEASURED_SCALE;
    // Weights, gradients, two AdamW moments and the EMA, in f32.
    let state = 5.0 * 4.0 * parameters as f64;
    BASE_BYTES + activations + state
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow_expert::FlowExpertConfig;
    use vlia_backbones::paligemma::PaliGemmaConfig;

    fn config(vlm: PaliGemmaConfig, expert: FlowExpertConfig) -> VliaConfig {
        let mut vlm = vlm;
        vlm.vision.image_size = 64;
        VliaConfig {
            vlm,
            expert,
            intention_tokens: 2,
            intention_classes: 32,
            intention_points: Vec::new(),
            text_len: 12,
        }
    }

    #[test]
    fn the_estimate_tracks_the_measured_growth_per_sample() {
        // Measured growth of peak RSS per sample (module docs): tiny 2.7 MB, small 23.6 MB.
        let tiny = config(PaliGemmaConfig::tiny(64), FlowExpertConfig::tiny(16, 2));
        let small = config(PaliGemmaConfig::small(64), FlowExpertConfig::small(16, 2));
        for (c, measured) in [(tiny, 2.7e6), (small, 23.6e6)] {
            let slope = training_step_bytes(&c, 2, 0) - training_step_bytes(&c, 1, 0);
            let ratio = slope / measured;
            println!(
                "estimated {slope:.0} bytes per sample, measured {measured}: ratio {ratio:.2}"
            );
            assert!((0.75..1.33).contains(&ratio), "slope {slope} vs {measured}");
        }
    }
}
