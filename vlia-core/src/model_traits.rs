//! The model-side plug-in points. `vlia-core` only declares them; `vlia-backbones` and
//! `vlia-heads` implement them. They are deliberately small: each names the one job a
//! variant must do so that variants can be swapped by config.

use burn::tensor::{Int, Tensor};

use crate::gaze::{GazePoint, ImageSize};
use crate::sample::Observation;

/// Turns a gaze point into intention tokens and back (spatial binning), and scores the
/// VLM's predictions of those tokens.
pub trait IntentionHead: Send + Sync + std::fmt::Debug {
    /// Tokens per intention (0 for "no intention").
    fn tokens_per_intention(&self) -> usize;

    /// Classes per token (the size of the classifier over intention tokens).
    fn num_classes(&self) -> usize;

    /// Token ids (each in `0..num_classes()`) of a gaze point. Points outside the image
    /// are clamped to its border.
    fn encode(&self, gaze: GazePoint, image: ImageSize) -> crate::Result<Vec<u32>>;

    /// The pixel at the centre of the bin the tokens name.
    fn decode(&self, tokens: &[u32], image: ImageSize) -> crate::Result<GazePoint>;

    /// The expected point under per-token distributions: `probs` holds one row of
    /// `num_classes()` probabilities per token. Each token's expectation moves the
    /// most likely point along what that token decides (an axis bin: one coordinate; a
    /// grid cell: both), so any head whose tokens decode independently gets it for free.
    fn decode_expected(&self, probs: &[Vec<f32>], image: ImageSize) -> crate::Result<GazePoint> {
        let classes = self.num_classes();
        if probs.len() != self.tokens_per_intention()
            || probs.iter().any(|row| row.len() != classes)
        {
            return Err(crate::CoreError::invalid(format!(
                "expected {} rows of {classes} probabilities, got {} rows",
                self.tokens_per_intention(),
                probs.len()
            )));
        }
        let mode: Vec<u32> = probs
            .iter()
            .map(|row| {
                (0..classes)
                    .max_by(|&a, &b| row[a].total_cmp(&row[b]))
                    .unwrap_or(0) as u32
            })
            .collect();
        let base = self.decode(&mode, image)?;
        let mut point = base;
        for (position, row) in probs.iter().enumerate() {
            let (mut x, mut y, mut total) = (0.0f64, 0.0f64, 0.0f64);
            let mut tokens = mode.clone();
            for (class, &p) in row.iter().enumerate() {
                tokens[position] = class as u32;
                let q = self.decode(&tokens, image)?;
                x += f64::from(p) * f64::from(q.x);
                y += f64::from(p) * f64::from(q.y);
                total += f64::from(p);
            }
            if total > 0.0 {
                point.x += (x / total) as f32 - base.x;
                point.y += (y / total) as f32 - base.y;
            }
        }
        Ok(point)
    }

    /// Training targets with Gaussian label smoothing, as SimCC does for coordinate bins:
    /// one distribution over `num_classes()` per token, class `c` weighted by
    /// `exp(-d^2 / 2 sigma^2)`, where `d` is the pixel distance from `gaze` to the point
    /// decoded when that token alone takes class `c` (the others keep `gaze`'s bins).
    /// Near misses then cost less than far ones, which a one-hot target cannot say.
    /// `sigma_px <= 0` gives the one-hot encoding of `encode`.
    fn soft_targets(
        &self,
        gaze: GazePoint,
        image: ImageSize,
        sigma_px: f32,
    ) -> crate::Result<Vec<Vec<f32>>> {
        let tokens = self.encode(gaze, image)?;
        let classes = self.num_classes();
        (0..tokens.len())
            .map(|position| {
                if sigma_px <= 0.0 {
                    let mut row = vec![0.0; classes];
                    row[tokens[position] as usize] = 1.0;
                    return Ok(row);
                }
                let mut probe = tokens.clone();
                let squared: Vec<f64> = (0..classes)
                    .map(|class| {
                        probe[position] = class as u32;
                        let q = self.decode(&probe, image)?;
                        Ok(f64::from(q.distance(gaze)).powi(2))
                    })
                    .collect::<crate::Result<_>>()?;
                // Relative to the nearest class, so no weight underflows to all zeros.
                let nearest = squared.iter().copied().fold(f64::INFINITY, f64::min);
                let two_var = 2.0 * f64::from(sigma_px).powi(2);
                let weights: Vec<f64> = squared
                    .iter()
                    .map(|d| (-(d - nearest) / two_var).exp())
                    .collect();
                let total: f64 = weights.iter().sum();
                Ok(weights.iter().map(|w| (w / total) as f32).collect())
            })
            .collect()
    }

    /// Next-token cross-entropy of `logits` `[B, tokens, classes]` against `targets`
    /// `[B, tokens]`, averaged over the samples whose `gaze_mask` `[B]` is 1; samples with
    /// mask 0 contribute exactly nothing (value or gradient). Returns a scalar `[1]`.
    fn loss(&self, logits: Tensor<3>, targets: Tensor<2, Int>, gaze_mask: Tensor<1>) -> Tensor<1>;
}

/// The VLM side: encodes the prefix (image + text) once into a cache that later stages
/// attend to.
pub trait Backbone {
    /// Whatever the intention decoder and the action expert need from the prefix (a
    /// per-layer KV cache for transformer backbones).
    type Cache;

    /// Runs the prefix: `images` `[B, C, 3, H, W]` in [-1, 1] (C cameras), per sample
    /// which of the C cameras are present, `tokens` `[B, T]`, and per sample which of
    /// the T tokens are real. Absent cameras and padding are never attended to.
    fn encode_prefix(
        &self,
        images: Tensor<5>,
        image_present: &[Vec<bool>],
        tokens: Tensor<2, Int>,
        token_valid: &[Vec<bool>],
    ) -> Self::Cache;

    /// Width of the backbone's hidden states.
    fn width(&self) -> usize;
}

/// Generates an action chunk conditioned on a backbone's cache.
pub trait ActionExpert {
    /// What the expert attends to and is conditioned on besides the state (the backbone's
    /// cache with the intention tokens, masks, positions, the embodiment).
    type Context;

    /// Action horizon H.
    fn horizon(&self) -> usize;

    /// Flow-matching loss for `actions` `[B, H, 48]` at times `time` `[B]` with `noise`
    /// like `actions`, weighted by `loss_mask` `[B, H, 48]`: masked dimensions contribute
    /// nothing. Noise and times are inputs so that every random draw stays with the
    /// caller's seeded RNG. Returns a scalar `[1]`.
    fn loss(
        &self,
        context: &Self::Context,
        state: Tensor<2>,
        actions: Tensor<3>,
        loss_mask: Tensor<3>,
        noise: Tensor<3>,
        time: Tensor<1>,
    ) -> Tensor<1>;

    /// Integrates the learned flow from `noise` `[B, H, 48]` in `steps` Euler steps without
    /// recomputing `context`.
    fn sample(
        &self,
        context: &Self::Context,
        state: Tensor<2>,
        noise: Tensor<3>,
        steps: usize,
    ) -> Tensor<3>;
}

/// What a policy returns for one observation.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyOutput {
    /// Predicted gaze point, when the policy predicts intention.
    pub gaze: Option<GazePoint>,
    /// Action chunk in the embodiment's native space, `[H][native dims]`.
    pub actions: Vec<Vec<f32>>,
}

/// Errors a policy can raise (its own crates' error types box into this).
pub type PolicyError = Box<dyn std::error::Error + Send + Sync>;

/// Anything that maps observations to action chunks: learned models, scripted experts,
/// random baselines. Simulators and the policy server talk to this trait only.
pub trait Policy {
    /// One inference call.
    fn infer(&mut self, observation: &Observation) -> Result<PolicyOutput, PolicyError>;

    /// Called at the start of every episode.
    fn reset(&mut self) {}
}
