//! The one transform between samples as the data holds them and as the model sees them,
//! both ways: on each embodiment's delta mask the actions become `action - state`, then
//! state and actions are normalised; a predicted chunk is unnormalised and gets the state
//! back. Training, evaluation and serving all go through it, so the two directions can
//! never drift apart.

use std::collections::BTreeMap;

use crate::action_layout::{ActionMask, UnifiedVector};
use crate::delta_actions::{from_delta, to_delta};
use crate::error::Result;
use crate::normalization::{DatasetStats, NormMode};
use crate::sample::Sample;

/// Each embodiment's delta-action dimensions, by name (a missing name = absolute
/// actions).
pub type DeltaMasks = BTreeMap<String, ActionMask>;

/// Subtracts the state on `sample`'s embodiment's delta mask: the first half of
/// [`SampleTransform::apply`], also what statistics are computed over.
pub fn apply_deltas(masks: &DeltaMasks, sample: &mut Sample) {
    if let Some(mask) = masks.get(&sample.embodiment) {
        to_delta(sample, mask);
    }
}

/// Deltas and normalisation of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleTransform {
    pub mode: NormMode,
    pub stats: DatasetStats,
    pub delta_masks: DeltaMasks,
}

impl SampleTransform {
    pub fn new(mode: NormMode, stats: DatasetStats, delta_masks: DeltaMasks) -> Self {
        SampleTransform {
            mode,
            stats,
            delta_masks,
        }
    }

    /// Data to model: deltas on the embodiment's mask, then state and actions normalised.
    pub fn apply(&self, sample: &mut Sample) -> Result<()> {
        apply_deltas(&self.delta_masks, sample);
        self.stats.normalize_sample(self.mode, sample)
    }

    /// An observation's unified state as the model takes it.
    pub fn model_state(&self, embodiment: &str, state: &UnifiedVector) -> Result<UnifiedVector> {
        let mut out = *state;
        self.stats
            .get(embodiment)?
            .state
            .normalize(self.mode, &mut out)?;
        Ok(out)
    }

    /// Model to data: a predicted chunk unnormalised, then `state` (unified, as observed)
    /// added back on the embodiment's delta mask.
    pub fn invert_chunk(
        &self,
        embodiment: &str,
        state: &UnifiedVector,
        chunk: &mut [UnifiedVector],
    ) -> Result<()> {
        let stats = self.stats.get(embodiment)?;
        for action in chunk.iter_mut() {
            stats.action.unnormalize(self.mode, action)?;
        }
        if let Some(mask) = self.delta_masks.get(embodiment) {
            from_delta(chunk, state, mask);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action_layout::{HandMask, UNIFIED_DIM};
    use crate::gaze::{GazeLabel, ImageSize};
    use crate::image::Image;
    use crate::normalization::{EmbodimentStats, NormStats};

    #[test]
    fn invert_undoes_apply_on_every_dimension() {
        let mut stats = DatasetStats::default();
        let mut norm = NormStats::identity(UNIFIED_DIM);
        for i in 0..UNIFIED_DIM {
            norm.mean[i] = 0.1 * i as f32;
            norm.std[i] = 0.5 + 0.01 * i as f32;
        }
        stats.embodiments.insert(
            "arm".into(),
            EmbodimentStats {
                state: norm.clone(),
                action: norm,
            },
        );
        let mut mask = ActionMask::NONE;
        mask.0[..7].fill(true);
        let transform = SampleTransform::new(
            NormMode::ZScore,
            stats,
            DeltaMasks::from([("arm".to_string(), mask)]),
        );
        let state: UnifiedVector = std::array::from_fn(|i| (i as f32).sin());
        let actions: Vec<UnifiedVector> = (0..3)
            .map(|t| std::array::from_fn(|i| (i as f32 * 0.3 + t as f32).cos()))
            .collect();
        let mut sample = Sample {
            image: Image::black(ImageSize::new(4, 4).unwrap()),
            instruction: String::new(),
            embodiment: "arm".into(),
            state,
            actions: actions.clone(),
            action_mask: ActionMask::ALL,
            hand_masks: vec![HandMask::BOTH; 3],
            action_is_pad: vec![false; 3],
            gaze: GazeLabel::MISSING,
        };
        transform.apply(&mut sample).unwrap();
        assert_eq!(sample.state, transform.model_state("arm", &state).unwrap());
        transform
            .invert_chunk("arm", &state, &mut sample.actions)
            .unwrap();
        for (got, want) in sample.actions.iter().zip(&actions) {
            for i in 0..UNIFIED_DIM {
                assert!(
                    (got[i] - want[i]).abs() < 1e-5,
                    "dim {i}: {} vs {}",
                    got[i],
                    want[i]
                );
            }
        }
    }
}
