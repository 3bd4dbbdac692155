//! A collated batch of samples as flat host arrays, ready to become tensors.

use crate::action_layout::UNIFIED_DIM;
use crate::error::{CoreError, Result};
use crate::gaze::{GazePoint, ImageSize};
use crate::sample::Sample;

/// `B` samples with equal image size and horizon, stacked row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// Number of samples B.
    pub size: usize,
    /// Action horizon H.
    pub horizon: usize,
    pub image_size: ImageSize,
    /// Cameras per sample C: the gaze camera, then the views [`Batch::collate_views`]
    /// was given, in that order.
    pub cameras: usize,
    /// `[B, C, 3, height, width]` in [-1, 1]; an absent camera's block is zeros.
    pub images: Vec<f32>,
    /// `[B, C]`: whether the sample has each camera (the gaze camera always).
    pub camera_present: Vec<bool>,
    pub instructions: Vec<String>,
    pub embodiments: Vec<String>,
    /// `[B, 48]`.
    pub states: Vec<f32>,
    /// `[B, H, 48]`.
    pub actions: Vec<f32>,
    /// `[B, H, 48]`, each action value's weight in the loss: 1.0 where it counts (action
    /// mask and hand masks; padded steps too, unless [`Batch::mask_padded_actions`] takes
    /// them out), 0.0 elsewhere, unless [`Batch::weigh_action_loss_per_sample`] rescales
    /// each sample's weights.
    pub action_loss_mask: Vec<f32>,
    /// `[B, H]`, true for chunk steps past their episode's end ([`Sample::action_is_pad`]).
    pub action_is_pad: Vec<bool>,
    /// `[B, 2]` gaze points in pixels (x, y).
    pub gaze: Vec<f32>,
    /// `[B]`, 1.0 where the gaze label is valid.
    pub gaze_mask: Vec<f32>,
    /// `B` intentions to condition the expert on where no gaze label exists (the
    /// simulator's oracle for robot frames); never a loss target. `collate` leaves them
    /// `None`.
    pub given_intention: Vec<Option<GazePoint>>,
}

impl Batch {
    /// Stacks samples of one camera (see [`Batch::collate_views`]).
    pub fn collate(samples: &[Sample]) -> Result<Batch> {
        Self::collate_views(samples, &[])
    }

    /// Stacks samples: the gaze camera, then the cameras `views` in order. Errors on an
    /// empty slice, an invalid sample, samples whose image size or horizon differ from
    /// the first one's, and a sample holding a camera that `views` does not list.
    pub fn collate_views(samples: &[Sample], views: &[String]) -> Result<Batch> {
        let Some(first) = samples.first() else {
            return Err(CoreError::invalid("cannot collate an empty batch"));
        };
        let (image_size, horizon) = (first.image.size(), first.horizon());
        let b = samples.len();
        let cameras = 1 + views.len();
        let pixels = 3 * image_size.width as usize * image_size.height as usize;
        let mut batch = Batch {
            size: b,
            horizon,
            image_size,
            cameras,
            images: Vec::with_capacity(b * cameras * pixels),
            camera_present: Vec::with_capacity(b * cameras),
            instructions: Vec::with_capacity(b),
            embodiments: Vec::with_capacity(b),
            states: Vec::with_capacity(b * UNIFIED_DIM),
            actions: Vec::with_capacity(b * horizon * UNIFIED_DIM),
            action_loss_mask: Vec::with_capacity(b * horizon * UNIFIED_DIM),
            action_is_pad: Vec::with_capacity(b * horizon),
            gaze: Vec::with_capacity(b * 2),
            gaze_mask: Vec::with_capacity(b),
            given_intention: vec![None; b],
        };
        for (i, s) in samples.iter().enumerate() {
            s.validate()
                .map_err(|e| CoreError::invalid(format!("sample {i} of the batch: {e}")))?;
            if s.image.size() != image_size || s.horizon() != horizon {
                return Err(CoreError::invalid(format!(
                    "sample {i} has image {}x{} and horizon {}, but sample 0 has {}x{} and {}",
                    s.image.size().width,
                    s.image.size().height,
                    s.horizon(),
                    image_size.width,
                    image_size.height,
                    horizon
                )));
            }
            if let Some(name) = s.views.keys().find(|name| !views.contains(name)) {
                return Err(CoreError::invalid(format!(
                    "sample {i} has camera `{name}`, which the model does not take (it takes the gaze camera and {views:?})"
                )));
            }
            batch.images.extend(s.image.to_chw_signed());
            batch.camera_present.push(true);
            for name in views {
                match s.views.get(name) {
                    Some(view) if view.size() == image_size => {
                        batch.images.extend(view.to_chw_signed());
                        batch.camera_present.push(true);
                    }
                    Some(view) => {
                        return Err(CoreError::invalid(format!(
                            "sample {i}: camera `{name}` is {}x{}, the gaze camera {}x{} (fit every camera to the model's input first)",
                            view.size().width,
                            view.size().height,
                            image_size.width,
                            image_size.height
                        )));
                    }
                    None => {
                        batch.images.extend(std::iter::repeat_n(0.0, pixels));
                        batch.camera_present.push(false);
                    }
                }
            }
            batch.instructions.push(s.instruction.clone());
            batch.embodiments.push(s.embodiment.clone());
            batch.states.extend_from_slice(&s.state);
            for (step, action) in s.actions.iter().enumerate() {
                batch.actions.extend_from_slice(action);
                batch
                    .action_loss_mask
                    .extend(s.loss_mask(step).as_weights());
            }
            batch.action_is_pad.extend_from_slice(&s.action_is_pad);
            batch.gaze.extend([s.gaze.point.x, s.gaze.point.y]);
            batch.gaze_mask.push(if s.gaze.valid { 1.0 } else { 0.0 });
        }
        Ok(batch)
    }

    /// Takes the padded chunk steps out of the action loss, as LeRobot's policies do with
    /// `action_is_pad` (`train.mask_padded_actions`; openpi, like VLIA's default, trains
    /// on the repeated last action).
    pub fn mask_padded_actions(&mut self) {
        let steps = self.action_loss_mask.chunks_exact_mut(UNIFIED_DIM);
        for (mask, _) in steps.zip(&self.action_is_pad).filter(|(_, pad)| **pad) {
            mask.fill(0.0);
        }
    }

    /// Rescales each sample's action-loss weights to sum to one (a sample without counted
    /// values keeps none), so that the loss's weighted mean averages each sample first and
    /// then the samples (`train.action_loss_average = "per_sample"`). Apply after any
    /// other masking.
    pub fn weigh_action_loss_per_sample(&mut self) {
        let factors: Vec<f32> = self
            .action_loss_mask
            .chunks_exact(self.horizon * UNIFIED_DIM)
            .map(|weights| {
                let total: f32 = weights.iter().sum();
                if total > 0.0 { 1.0 / total } else { 0.0 }
            })
            .collect();
        self.scale_rows(&factors);
    }

    /// Multiplies each sample's action-loss weights by its factor in `factors` (one per
    /// sample): the loss's weighted mean then weighs the samples relative to each other.
    /// Errors when `factors` has another length or a negative or non-finite factor.
    pub fn scale_action_loss(&mut self, factors: &[f32]) -> Result<()> {
        if factors.len() != self.size {
            return Err(CoreError::invalid(format!(
                "{} action-loss factors for a batch of {} samples",
                factors.len(),
                self.size
            )));
        }
        if let Some(bad) = factors.iter().find(|f| !f.is_finite() || **f < 0.0) {
            return Err(CoreError::invalid(format!(
                "action-loss factor {bad}: factors must be finite and >= 0"
            )));
        }
        self.scale_rows(factors);
        Ok(())
    }

    /// Multiplies each sample's action-loss weights by its factor (checked by callers).
    fn scale_rows(&mut self, factors: &[f32]) {
        let per_sample = self.horizon * UNIFIED_DIM;
        for (weights, &factor) in self
            .action_loss_mask
            .chunks_exact_mut(per_sample)
            .zip(factors)
        {
            weights.iter_mut().for_each(|w| *w *= factor);
        }
    }

    /// Samples `rows` of the batch as a batch of their own (a data-parallel shard).
    /// Errors on an empty or out-of-range `rows`.
    pub fn rows(&self, rows: std::ops::Range<usize>) -> Result<Batch> {
        if rows.is_empty() || rows.end > self.size {
            return Err(CoreError::invalid(format!(
                "rows {rows:?} of a batch of {} samples",
                self.size
            )));
        }
        let per = |width: usize| rows.start * width..rows.end * width;
        let pixels =
            self.cameras * 3 * self.image_size.width as usize * self.image_size.height as usize;
        let steps = self.horizon * UNIFIED_DIM;
        Ok(Batch {
            size: rows.len(),
            horizon: self.horizon,
            image_size: self.image_size,
            cameras: self.cameras,
            images: self.images[per(pixels)].to_vec(),
            camera_present: self.camera_present[per(self.cameras)].to_vec(),
            instructions: self.instructions[rows.clone()].to_vec(),
            embodiments: self.embodiments[rows.clone()].to_vec(),
            states: self.states[per(UNIFIED_DIM)].to_vec(),
            actions: self.actions[per(steps)].to_vec(),
            action_loss_mask: self.action_loss_mask[per(steps)].to_vec(),
            action_is_pad: self.action_is_pad[per(self.horizon)].to_vec(),
            gaze: self.gaze[per(2)].to_vec(),
            gaze_mask: self.gaze_mask[rows.clone()].to_vec(),
            given_intention: self.given_intention[rows].to_vec(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::action_layout::{ActionMask, HandMask};
    use crate::gaze::{GazeLabel, GazePoint};
    use crate::image::Image;

    fn sample(horizon: usize, hands: HandMask, gaze: GazeLabel) -> Sample {
        Sample {
            image: Image::black(ImageSize::new(4, 2).unwrap()),
            views: Default::default(),
            instruction: "put the red cube on the plate".into(),
            embodiment: "human_hands".into(),
            state: [0.5; UNIFIED_DIM],
            actions: vec![[1.0; UNIFIED_DIM]; horizon],
            action_mask: ActionMask::ALL,
            hand_masks: vec![hands; horizon],
            action_is_pad: vec![false; horizon],
            gaze,
        }
    }

    #[test]
    fn collate_stacks_and_masks() {
        let left_only = HandMask {
            left: true,
            right: false,
        };
        let a = sample(
            3,
            HandMask::BOTH,
            GazeLabel::valid(GazePoint::new(1.0, 2.0)),
        );
        let b = sample(3, left_only, GazeLabel::MISSING);
        let batch = Batch::collate(&[a, b]).unwrap();
        assert_eq!(batch.images.len(), 2 * 3 * 8);
        assert_eq!(batch.actions.len(), 2 * 3 * UNIFIED_DIM);
        assert_eq!(batch.gaze, vec![1.0, 2.0, 0.0, 0.0]);
        assert_eq!(batch.gaze_mask, vec![1.0, 0.0]);
        let second: f32 = batch.action_loss_mask[3 * UNIFIED_DIM..].iter().sum();
        assert_eq!(second, (3 * 24) as f32);
    }

    #[test]
    fn per_sample_weights_make_every_counted_sample_weigh_one() {
        let left_only = HandMask {
            left: true,
            right: false,
        };
        let both = sample(2, HandMask::BOTH, GazeLabel::MISSING);
        let one_hand = sample(2, left_only, GazeLabel::MISSING);
        let mut none = sample(2, HandMask::BOTH, GazeLabel::MISSING);
        none.action_mask = ActionMask::NONE;
        let mut batch = Batch::collate(&[both, one_hand, none]).unwrap();
        let before = batch.action_loss_mask.clone();
        batch.weigh_action_loss_per_sample();
        let per_sample = 2 * UNIFIED_DIM;
        let sums: Vec<f32> = batch
            .action_loss_mask
            .chunks_exact(per_sample)
            .map(|w| w.iter().sum())
            .collect();
        assert!((sums[0] - 1.0).abs() < 1e-6 && (sums[1] - 1.0).abs() < 1e-6);
        assert_eq!(sums[2], 0.0);
        // The same values count, each sample's equally: 1/96 for two hands, 1/48 for one.
        for (w, b) in batch.action_loss_mask.iter().zip(&before) {
            assert_eq!(*w > 0.0, *b > 0.0);
        }
        assert_eq!(batch.action_loss_mask[0], 1.0 / 96.0);
        assert_eq!(batch.action_loss_mask[per_sample], 1.0 / 48.0);
    }

    #[test]
    fn scaling_the_action_loss_weighs_each_sample_by_its_factor() {
        let samples = [
            sample(2, HandMask::BOTH, GazeLabel::MISSING),
            sample(2, HandMask::BOTH, GazeLabel::MISSING),
        ];
        let mut batch = Batch::collate(&samples).unwrap();
        batch.scale_action_loss(&[0.0, 2.5]).unwrap();
        let per_sample = 2 * UNIFIED_DIM;
        assert!(
            batch.action_loss_mask[..per_sample]
                .iter()
                .all(|&w| w == 0.0)
        );
        assert!(
            batch.action_loss_mask[per_sample..]
                .iter()
                .all(|&w| w == 2.5)
        );
        let err = batch.scale_action_loss(&[1.0]).unwrap_err().to_string();
        assert!(
            err.contains("1 action-loss factors for a batch of 2"),
            "{err}"
        );
        let err = batch
            .scale_action_loss(&[1.0, -1.0])
            .unwrap_err()
            .to_string();
        assert!(err.contains("-1"), "{err}");
    }

    #[test]
    fn masking_padded_actions_clears_only_the_padded_steps() {
        let mut padded = sample(3, HandMask::BOTH, GazeLabel::MISSING);
        padded.action_is_pad = vec![false, true, true];
        let full = sample(3, HandMask::BOTH, GazeLabel::MISSING);
        let mut batch = Batch::collate(&[padded, full]).unwrap();
        assert_eq!(
            batch.action_is_pad,
            [false, true, true, false, false, false]
        );
        let before = batch.action_loss_mask.clone();
        batch.mask_padded_actions();
        let step_sum = |mask: &[f32], step: usize| -> f32 {
            mask[step * UNIFIED_DIM..(step + 1) * UNIFIED_DIM]
                .iter()
                .sum()
        };
        for step in 0..6 {
            let want = if [1, 2].contains(&step) {
                0.0
            } else {
                step_sum(&before, step)
            };
            assert_eq!(step_sum(&batch.action_loss_mask, step), want, "step {step}");
        }
        assert!(step_sum(&before, 1) > 0.0);
    }

    #[test]
    fn rows_of_a_batch_are_the_batch_of_those_samples() {
        let samples: Vec<Sample> = (0..5)
            .map(|i| {
                let mut s = sample(
                    2,
                    HandMask::BOTH,
                    GazeLabel::valid(GazePoint::new(i as f32, 1.0)),
                );
                s.state[0] = i as f32;
                s.instruction = format!("sample {i}");
                s
            })
            .collect();
        let batch = Batch::collate(&samples).unwrap();
        let tail = batch.rows(2..5).unwrap();
        assert_eq!(tail, Batch::collate(&samples[2..]).unwrap());
        assert_eq!(batch.rows(0..5).unwrap(), batch);
        assert!(batch.rows(3..6).is_err());
        assert!(batch.rows(2..2).is_err());
    }

    #[test]
    fn collate_rejects_inconsistent_samples() {
        let a = sample(3, HandMask::BOTH, GazeLabel::MISSING);
        let b = sample(4, HandMask::BOTH, GazeLabel::MISSING);
        let err = Batch::collate(&[a.clone(), b]).unwrap_err().to_string();
        assert!(err.contains("sample 1"), "{err}");
        assert!(Batch::collate(&[]).is_err());
        let mut bad = a;
        bad.hand_masks.pop();
        assert!(Batch::collate(&[bad]).is_err());
        let mut bad = sample(3, HandMask::BOTH, GazeLabel::MISSING);
        bad.action_is_pad.push(true);
        let err = Batch::collate(&[bad]).unwrap_err().to_string();
        assert!(err.contains("padding flags"), "{err}");
    }
}
