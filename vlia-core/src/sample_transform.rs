//! The one transform between samples as the data holds them and as the model sees them,
//! both ways: the image is resized with padding to the model's input (its gaze label
//! with it), on each embodiment's delta mask the actions become `action - state`, then
//! state and actions are normalised; a predicted chunk is unnormalised and gets the state
//! back, a predicted gaze point goes back to the camera's pixels. Training, evaluation
//! and serving all go through it, so the two directions can never drift apart.

use std::collections::BTreeMap;

use crate::action_layout::{ActionMask, UnifiedVector};
use crate::delta_actions::{from_delta, to_delta};
use crate::error::Result;
use crate::gaze::{GazePoint, ImageSize};
use crate::image::Image;
use crate::letterbox::Letterbox;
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

/// Image size, deltas and normalisation of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleTransform {
    pub mode: NormMode,
    pub stats: DatasetStats,
    pub delta_masks: DeltaMasks,
    /// The model's input image size (`model.image_size`).
    pub image_size: ImageSize,
}

impl SampleTransform {
    pub fn new(
        mode: NormMode,
        stats: DatasetStats,
        delta_masks: DeltaMasks,
        image_size: ImageSize,
    ) -> Self {
        SampleTransform {
            mode,
            stats,
            delta_masks,
            image_size,
        }
    }

    /// Data to model: the image fitted to the model's input, deltas on the embodiment's
    /// mask, then state and actions normalised.
    pub fn apply(&self, sample: &mut Sample) -> Result<()> {
        self.fit_image(sample);
        apply_deltas(&self.delta_masks, sample);
        self.stats.normalize_sample(self.mode, sample)
    }

    /// The first step of [`SampleTransform::apply`] on its own: the image resized with
    /// padding to the model's input and the gaze label moved with it (nothing to do when
    /// the sizes match). Training runs it before augmenting, which is cheaper on the
    /// smaller image.
    pub fn fit_image(&self, sample: &mut Sample) {
        if sample.image.size() != self.image_size {
            let letterbox = self.letterbox(sample.image.size());
            sample.image = letterbox.apply(&sample.image);
            sample.gaze = letterbox.label_to_model(sample.gaze);
        }
        for view in sample.views.values_mut() {
            if view.size() != self.image_size {
                *view = self.letterbox(view.size()).apply(view);
            }
        }
    }

    /// Where an image of `source` size lands in the model's input.
    pub fn letterbox(&self, source: ImageSize) -> Letterbox {
        Letterbox::new(source, self.image_size)
    }

    /// An observation's image as the model takes it, with the mapping between the two.
    pub fn model_image(&self, image: &Image) -> (Image, Letterbox) {
        let letterbox = self.letterbox(image.size());
        (letterbox.apply(image), letterbox)
    }

    /// A point predicted in the model's input, in the pixels of a `source`-sized image.
    pub fn gaze_to_source(&self, source: ImageSize, point: GazePoint) -> GazePoint {
        self.letterbox(source).to_source(point)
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
    use crate::gaze::GazePoint;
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
            ImageSize::new(4, 4).unwrap(),
        );
        let state: UnifiedVector = std::array::from_fn(|i| (i as f32).sin());
        let actions: Vec<UnifiedVector> = (0..3)
            .map(|t| std::array::from_fn(|i| (i as f32 * 0.3 + t as f32).cos()))
            .collect();
        let mut sample = Sample {
            image: Image::black(ImageSize::new(4, 4).unwrap()),
            views: Default::default(),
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

    /// A wide frame is fitted to the model's square input, its gaze label with it, its
    /// other cameras too; a point predicted in the model's pixels maps back.
    #[test]
    fn images_and_gaze_are_fitted_to_the_model_and_back() {
        let transform = SampleTransform::new(
            NormMode::ZScore,
            DatasetStats::default(),
            DeltaMasks::new(),
            ImageSize::new(32, 32).unwrap(),
        );
        let wide = ImageSize::new(64, 48).unwrap();
        let mut sample = Sample {
            image: Image::new(wide, vec![200; 64 * 48 * 3]).unwrap(),
            views: [(
                "wrist".to_string(),
                Image::black(ImageSize::new(20, 40).unwrap()),
            )]
            .into(),
            instruction: String::new(),
            embodiment: "arm".into(),
            state: [0.0; UNIFIED_DIM],
            actions: vec![[0.0; UNIFIED_DIM]],
            action_mask: ActionMask::ALL,
            hand_masks: vec![HandMask::BOTH],
            action_is_pad: vec![false],
            gaze: GazeLabel::valid(GazePoint::new(32.0, 24.0)),
        };
        transform.fit_image(&mut sample);
        assert_eq!(sample.image.size(), transform.image_size);
        assert_eq!(sample.views["wrist"].size(), transform.image_size);
        // 64x48 scales by 0.5 to 32x24, with 4 rows of padding above: the centre stays.
        let g = sample.gaze.point;
        assert!(
            (g.x - 16.0).abs() < 1e-5 && (g.y - 16.0).abs() < 1e-5,
            "{g:?}"
        );
        assert_eq!(sample.image.data()[(2 * 32 + 5) * 3], 0, "padding is black");
        assert_eq!(sample.image.data()[(16 * 32 + 5) * 3], 200);
        let back = transform.gaze_to_source(wide, GazePoint::new(8.0, 4.0));
        assert!(back.distance(GazePoint::new(16.0, 0.0)) < 1e-4, "{back:?}");
    }
}
