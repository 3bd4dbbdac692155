//! The composed VLIA model: PaliGemma predicts intention tokens after the image and
//! instruction prefix, then the flow-matching expert generates an action chunk attending
//! to the VLM's cached keys and values.
//!
//! Sequence layout and attention blocks (a query sees keys of its own or earlier blocks):
//!
//! ```text
//! [image N] x C [text T] | [start] [tok 1] .. [tok K] | [state] | [action 1 .. action H]
//!        block 0            block 1  block 2 .. K+1      K+2        K+3
//! ```
//!
//! C cameras (the gaze camera's first) each give N image tokens. Padded text positions
//! and the tokens of a camera a sample lacks are never attended to. Positions (RoPE) are the same whether or
//! not the intention tokens are present, so CoT off at inference matches intention
//! dropout in training exactly: the expert's keys simply lack the intention slots.

use std::time::{Duration, Instant};

use burn::module::Param;
use burn::nn::{Embedding, EmbeddingConfig, Linear, LinearConfig};
use burn::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

use vlia_backbones::fused::linear::linear;
use vlia_backbones::gemma::{embedding_initializer, embedding_std};
use vlia_backbones::mask::positions;
use vlia_backbones::{KvCache, PaliGemma, PaliGemmaConfig, PrefixCache};

use crate::flow_expert::ExpertContext;
use crate::flow_expert::{FlowExpert, FlowExpertConfig};
use crate::intention_point::IntentionPoints;
use vlia_core::{ActionExpert, Backbone};

/// Sizes of a VLIA model.
#[derive(Config, Debug, PartialEq)]
pub struct VliaConfig {
    pub vlm: PaliGemmaConfig,
    pub expert: FlowExpertConfig,
    /// Intention tokens per sample K (0 = no intention).
    pub intention_tokens: usize,
    /// Classes per intention token.
    pub intention_classes: usize,
    /// Text positions T (instructions are padded to this length).
    pub text_len: usize,
    /// With `expert.intention_point`: each intention token's share of the point, row
    /// `step * intention_classes + class` (see [`IntentionPoints`]).
    #[config(default = "Vec::new()")]
    pub intention_points: Vec<[f32; 2]>,
}

impl VliaConfig {
    /// The intention point table, checked against the expert that reads it.
    fn points(&self) -> Result<IntentionPoints, String> {
        if self.expert.intention_point == self.intention_points.is_empty() {
            return Err(format!(
                "the expert {} an intention point and the model has {} table for it: set both or neither",
                if self.expert.intention_point {
                    "takes"
                } else {
                    "takes no"
                },
                if self.intention_points.is_empty() {
                    "no"
                } else {
                    "a"
                },
            ));
        }
        IntentionPoints::new(
            self.intention_points.clone(),
            self.intention_tokens,
            self.intention_classes.max(1),
        )
    }

    pub fn init(&self, device: &Device) -> Result<Vlia, String> {
        self.expert.check_compatible(&self.vlm.decoder)?;
        // Checked before any weight is drawn.
        self.points()?;
        let width = self.vlm.decoder.width;
        // Intention tokens enter the decoder at the scale of text tokens (see
        // `embedding_initializer`).
        Ok(Vlia {
            vlm: self.vlm.init(device),
            intention_start: Param::from_tensor(Tensor::random(
                [width],
                burn::tensor::Distribution::Normal(0.0, embedding_std(width)),
                device,
            )),
            intention_embed: EmbeddingConfig::new(self.intention_classes.max(1), width)
                .with_initializer(embedding_initializer(width))
                .init(device),
            intention_classifier: LinearConfig::new(width, self.intention_classes.max(1))
                .init(device),
            expert: self.expert.init(device),
            intention_tokens: self.intention_tokens,
            intention_points: self.points()?,
        })
    }
}

/// Run-time choices that are not weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VliaSettings {
    pub lambda_action: f64,
    pub lambda_intent: f64,
    /// Probability that a training sample's expert sees no intention tokens.
    pub intention_dropout: f64,
    /// Condition the expert of gaze-less (robot) samples on the model's own intention
    /// tokens; `false` = on none.
    pub robot_intention_predicted: bool,
    pub euler_steps: usize,
}

impl VliaSettings {
    /// Whether the loss trains the action expert (an action loss without weight has no
    /// gradient, so the expert is not run: grounding).
    pub fn trains_actions(&self) -> bool {
        self.lambda_action != 0.0
    }
}

/// Model inputs of a batch (states normalised, text padded).
#[derive(Clone, Debug)]
pub struct VliaInputs {
    /// `[B, C, 3, H, W]` in [-1, 1]: the gaze camera, then the model's other cameras.
    pub images: Tensor<5>,
    /// `B` rows of `C`: whether the sample has each camera (an absent one is masked).
    pub image_present: Vec<Vec<bool>>,
    /// `[B, T]`.
    pub text: Tensor<2, Int>,
    /// `B` rows of `T`: `true` for real (not padding) text tokens.
    pub text_valid: Vec<Vec<bool>>,
    /// `[B, 48]`.
    pub states: Tensor<2>,
    /// `[B]` embodiment indices.
    pub embodiments: Tensor<1, Int>,
    /// `[B, 48]`: 1 on the dimensions the embodiment has. Padded dimensions stay exactly
    /// zero in the noisy actions the expert sees, in training and sampling alike.
    pub action_dims: Tensor<2>,
}

/// Training targets of a batch.
#[derive(Clone, Debug)]
pub struct VliaTargets {
    /// `[B, H, 48]` normalised.
    pub actions: Tensor<3>,
    /// `[B, H, 48]`, 1 where the loss counts.
    pub action_mask: Tensor<3>,
    /// `B` rows of K intention tokens (anything where the gaze is invalid).
    pub intention: Vec<Vec<u32>>,
    /// `[B, K, classes]` smoothed target distributions that replace the one-hot
    /// `intention` in the loss (`model.intention_label_sigma_px`), or `None`.
    pub intention_soft: Option<Tensor<3>>,
    /// `B` flags: whether the gaze label is valid.
    pub gaze_valid: Vec<bool>,
    /// `B` rows of K tokens the expert is conditioned on where there is no gaze label
    /// (an oracle for robot frames), or `None`; never a loss target.
    pub given: Vec<Option<Vec<u32>>>,
}

/// The losses of a batch.
#[derive(Clone, Debug)]
pub struct VliaLoss {
    pub action: Tensor<1>,
    pub intent: Tensor<1>,
    pub total: Tensor<1>,
}

/// The random draws of one training loss, per sample. They are drawn for the whole
/// batch and split across data-parallel shards, so a sample's draws do not depend on how
/// the batch is split.
#[derive(Clone, Debug, PartialEq)]
pub struct LossDraws {
    /// `B` flags: this sample's expert sees no intention tokens (intention dropout).
    pub dropped: Vec<bool>,
    /// `[B, H, 48]` flow-matching noise, row-major.
    pub noise: Vec<f32>,
    /// `B` flow times in [0, 1).
    pub times: Vec<f32>,
}

impl LossDraws {
    /// Draws for `batch` samples of `per_sample` noise values each: the dropout flags
    /// first (none drawn when `dropout` is 0), then the noise, then the times.
    pub fn draw(rng: &mut StdRng, batch: usize, per_sample: usize, dropout: f64) -> Self {
        let dropped = (0..batch)
            .map(|_| dropout > 0.0 && rng.random_bool(dropout.min(1.0)))
            .collect();
        let noise = (0..batch * per_sample)
            .map(|_| StandardNormal.sample(rng))
            .collect();
        let times = (0..batch).map(|_| rng.random::<f32>()).collect();
        LossDraws {
            dropped,
            noise,
            times,
        }
    }

    /// The draws of samples `rows`.
    pub fn rows(&self, rows: std::ops::Range<usize>) -> Self {
        let per_sample = self.noise.len() / self.times.len().max(1);
        LossDraws {
            dropped: self.dropped[rows.clone()].to_vec(),
            noise: self.noise[rows.start * per_sample..rows.end * per_sample].to_vec(),
            times: self.times[rows].to_vec(),
        }
    }
}

/// The weight of a shard's losses in the whole batch's: each loss is a mean over its
/// counted elements (gaze-labelled samples; unmasked action values), so a shard's mean
/// counts `shard count / batch count` of the batch's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossShare {
    pub action: f64,
    pub intent: f64,
}

impl LossShare {
    /// The whole batch (losses unscaled).
    pub const WHOLE: LossShare = LossShare {
        action: 1.0,
        intent: 1.0,
    };

    /// The share of a shard from its counted elements (unmasked action values, labelled
    /// samples) and the batch's. Counts are clamped to 1 as the losses' means clamp
    /// them, so an empty shard (whose sum is 0) and an empty batch stay consistent.
    pub fn of(shard_action: f64, batch_action: f64, shard_intent: f64, batch_intent: f64) -> Self {
        let ratio = |shard: f64, batch: f64| shard.max(1.0) / batch.max(1.0);
        LossShare {
            action: ratio(shard_action, batch_action),
            intent: ratio(shard_intent, batch_intent),
        }
    }
}

/// How inference picks the intention tokens the expert acts on.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum IntentionChoice {
    /// The most likely token at each step.
    #[default]
    Greedy,
    /// Sampled from softmax(logits / temperature).
    Sample { temperature: f32 },
    /// These tokens, one row of K per sample (an oracle or a person's choice); the
    /// model's own distribution is still returned.
    Given(Vec<Vec<u32>>),
}

/// What inference returns, with the time of each stage.
#[derive(Clone, Debug)]
pub struct VliaOutput {
    /// Intention tokens per sample that the expert acted on (empty when CoT is off or
    /// K = 0).
    pub intention: Vec<Vec<u32>>,
    /// The model's distribution over each intention token, `[B][K][classes]` (empty
    /// when CoT is off or K = 0).
    pub intention_probs: Vec<Vec<Vec<f32>>>,
    /// `[B, H, 48]` normalised actions.
    pub actions: Tensor<3>,
    pub prefix_time: Duration,
    pub intention_time: Duration,
    pub expert_time: Duration,
}

/// The model.
#[derive(Module, Debug)]
pub struct Vlia {
    pub vlm: PaliGemma,
    /// Learned embedding of the "intention starts here" position.
    pub intention_start: Param<Tensor<1>>,
    pub intention_embed: Embedding,
    /// Separate classifier over intention classes (not the tied lm_head).
    pub intention_classifier: Linear,
    pub expert: FlowExpert,
    pub intention_tokens: usize,
    /// How chosen intention tokens become the expert's intention point (a fixed table,
    /// not a weight).
    #[module(skip)]
    pub intention_points: IntentionPoints,
}

/// Builds `[batch, 1, queries, keys]` from a predicate `masked(b, q, k)`.
fn mask_from(
    batch: usize,
    queries: usize,
    keys: usize,
    device: &Device,
    masked: impl Fn(usize, usize, usize) -> bool,
) -> Option<Tensor<4, Bool>> {
    let mut values = Vec::with_capacity(batch * queries * keys);
    for b in 0..batch {
        for q in 0..queries {
            for k in 0..keys {
                values.push(masked(b, q, k));
            }
        }
    }
    if !values.iter().any(|&m| m) {
        return None;
    }
    Some(
        Tensor::<1, Bool>::from_bool(TensorData::new(values, [batch * queries * keys]), device)
            .reshape([batch, 1, queries, keys]),
    )
}

/// Draws a `shape` tensor of standard normal values from `rng`.
pub fn normal_tensor<const D: usize>(
    rng: &mut StdRng,
    shape: [usize; D],
    device: &Device,
) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n).map(|_| StandardNormal.sample(rng)).collect();
    Tensor::<1>::from_floats(values.as_slice(), device).reshape(shape)
}

impl Vlia {
    fn width(&self) -> usize {
        self.vlm.decoder.width
    }

    /// Intention slots in the sequence: the start token plus K tokens, or none.
    fn slots(&self) -> usize {
        if self.intention_tokens == 0 {
            0
        } else {
            self.intention_tokens + 1
        }
    }

    /// Runs the prefix once: its cache, per sample which keys are real, and the position
    /// the tokens after it continue from.
    fn prefix(&self, inputs: &VliaInputs) -> PrefixCache {
        self.vlm.encode_prefix(
            inputs.images.clone(),
            &inputs.image_present,
            inputs.text.clone(),
            &inputs.text_valid,
        )
    }

    /// Feeds one token per sample at `position`; returns its hidden state.
    fn step(
        &self,
        embed: Tensor<3>,
        position: usize,
        cache: KvCache,
        valid: &[Vec<bool>],
    ) -> (Tensor<3>, KvCache) {
        let b = embed.dims()[0];
        let device = embed.device();
        let keys = cache.len() + 1;
        // Only prefix keys can be padding; intention tokens and the new token are real.
        let mask = mask_from(b, 1, keys, &device, |b, _, k| {
            k < valid[b].len() && !valid[b][k]
        });
        self.vlm
            .decode(embed, positions(b, position, 1, &device), mask, Some(cache))
    }

    /// Decodes the intention tokens after the prefix, from position `start`.
    /// `choose(step, logits)` picks each
    /// step's tokens from its logits `[B, classes]`. Returns the logits `[B, K, classes]`,
    /// the chosen tokens and the cache over prefix + intention; with `feed_last` false the
    /// last token is not fed (its keys and values are only for the expert), and the cache
    /// ends before it.
    fn intention(
        &self,
        mut cache: KvCache,
        valid: &[Vec<bool>],
        start: usize,
        feed_last: bool,
        mut choose: impl FnMut(usize, Tensor<2>) -> Vec<u32>,
    ) -> (Option<Tensor<3>>, Vec<Vec<u32>>, KvCache) {
        let b = valid.len();
        let k = self.intention_tokens;
        if k == 0 {
            return (None, vec![Vec::new(); b], cache);
        }
        let w = self.width();
        let device = self.intention_start.val().device();
        let mut input = self
            .intention_start
            .val()
            .reshape([1, 1, w])
            .repeat_dim(0, b);
        let mut logits = Vec::with_capacity(k);
        let mut tokens = vec![Vec::with_capacity(k); b];
        for step in 0..k + usize::from(feed_last) {
            let (hidden, next) = self.step(input, start + step, cache, valid);
            cache = next;
            if step == k {
                break; // the last token is fed only for its keys and values
            }
            let step_logits = linear(&self.intention_classifier, hidden.reshape([b, w]));
            let chosen = choose(step, step_logits.clone());
            for (row, t) in tokens.iter_mut().zip(&chosen) {
                row.push(*t);
            }
            logits.push(step_logits.reshape([
                b,
                1,
                self.intention_classifier.weight.val().dims()[1],
            ]));
            let ids = Tensor::<1, Int>::from_ints(
                chosen
                    .iter()
                    .map(|&t| t as i64)
                    .collect::<Vec<_>>()
                    .as_slice(),
                &device,
            );
            input = self.intention_embed.forward(ids.reshape([b, 1]));
        }
        (Some(Tensor::cat(logits, 1)), tokens, cache)
    }

    /// The expert's mask over `context` keys (per sample validity) plus its own tokens:
    /// the state token sees the context and itself, action tokens see everything.
    fn expert_mask(&self, context_valid: &[Vec<bool>], device: &Device) -> Option<Tensor<4, Bool>> {
        let b = context_valid.len();
        let c = context_valid[0].len();
        let h = self.expert.horizon;
        mask_from(b, 1 + h, c + 1 + h, device, |b, q, k| {
            if k < c {
                !context_valid[b][k]
            } else {
                q == 0 && k > c
            }
        })
    }

    /// The expert's conditioning: the cache, its mask, positions after the intention
    /// slots (present or not) that follow the prefix's `prefix_end`, the embodiment and
    /// its real dimensions.
    fn expert_context(
        &self,
        cache: KvCache,
        context_valid: &[Vec<bool>],
        prefix_end: usize,
        inputs: &VliaInputs,
        intention_point: Option<Tensor<2>>,
    ) -> ExpertContext {
        let b = context_valid.len();
        let device = inputs.states.device();
        ExpertContext {
            intention_point,
            cache,
            mask: self.expert_mask(context_valid, &device),
            positions: positions(
                b,
                prefix_end + self.slots(),
                1 + self.expert.horizon,
                &device,
            ),
            embodiments: inputs.embodiments.clone(),
            action_dims: inputs
                .action_dims
                .clone()
                .reshape([b, 1, vlia_core::UNIFIED_DIM]),
        }
    }

    /// A copy of the model for one data-parallel shard of a training step: fresh autodiff
    /// leaves over the same weights (`Module::fork`) for the modules that `settings`' loss
    /// trains; the expert is shared unforked when the action loss has no weight. Burn's
    /// fork records a `to_device` node on each parameter, and on a parameter that never
    /// takes part in a backward pass (the expert's, in grounding) these nodes pile up:
    /// each grounding step was slower than the last (123 down to 44 samples/s over 500
    /// steps on two threads, the lab notebook, 2026-12-15).
    pub fn fork_for_loss(&self, settings: &VliaSettings, device: &Device) -> Vlia {
        if settings.trains_actions() {
            return self.clone().fork(device);
        }
        Vlia {
            vlm: self.vlm.clone().fork(device),
            intention_start: self.intention_start.clone().fork(device),
            intention_embed: self.intention_embed.clone().fork(device),
            intention_classifier: self.intention_classifier.clone().fork(device),
            expert: self.expert.clone(),
            intention_tokens: self.intention_tokens,
            intention_points: self.intention_points.clone(),
        }
    }

    /// The training losses. Noise, flow times and intention dropout are drawn from `rng`.
    pub fn loss(
        &self,
        inputs: &VliaInputs,
        targets: &VliaTargets,
        settings: &VliaSettings,
        rng: &mut StdRng,
    ) -> VliaLoss {
        let [b, h, d] = targets.actions.dims();
        let draws = LossDraws::draw(rng, b, h * d, settings.intention_dropout);
        self.loss_with(inputs, targets, settings, &draws, LossShare::WHOLE)
    }

    /// The training losses with the random draws given: the losses of a data-parallel
    /// shard scaled by `share`, so that the shards' losses (and gradients) add up to those
    /// of the whole batch.
    pub fn loss_with(
        &self,
        inputs: &VliaInputs,
        targets: &VliaTargets,
        settings: &VliaSettings,
        draws: &LossDraws,
        share: LossShare,
    ) -> VliaLoss {
        let device = inputs.states.device();
        let b = inputs.text_valid.len();
        let PrefixCache {
            kv: cache,
            valid,
            next_position,
        } = self.prefix(inputs);
        // An action loss without weight has no gradient: the expert is not run
        // (grounding), and neither is the last intention token, whose keys and values only
        // the expert reads.
        let trains_actions = settings.trains_actions();
        let (logits, tokens, cache) = self.intention(
            cache,
            &valid,
            next_position,
            trains_actions,
            |step, logits| {
                let predicted: Vec<u32> = argmax_rows(logits);
                (0..b)
                    .map(|i| match &targets.given[i] {
                        _ if targets.gaze_valid[i] => targets.intention[i][step],
                        Some(given) => given[step],
                        None => predicted[i],
                    })
                    .collect()
            },
        );
        let intent = match logits {
            Some(logits) => {
                let k = self.intention_tokens;
                let flat: Vec<i64> = targets
                    .intention
                    .iter()
                    .flat_map(|row| row.iter().map(|&t| t as i64))
                    .collect();
                let tgt = Tensor::<1, Int>::from_ints(flat.as_slice(), &device).reshape([b, k]);
                let mask = Tensor::<1>::from_floats(
                    targets
                        .gaze_valid
                        .iter()
                        .map(|&v| if v { 1.0 } else { 0.0 })
                        .collect::<Vec<f32>>()
                        .as_slice(),
                    &device,
                );
                match &targets.intention_soft {
                    Some(soft) => {
                        crate::intention::masked_soft_cross_entropy(logits, soft.clone(), mask)
                    }
                    None => crate::intention::masked_cross_entropy(logits, tgt, mask),
                }
            }
            None => Tensor::<1>::zeros([1], &device),
        };
        let action = if trains_actions {
            self.action_loss(
                cache,
                &valid,
                next_position,
                inputs,
                targets,
                &tokens,
                settings,
                draws,
            )
        } else {
            Tensor::<1>::zeros([1], &device)
        };
        // Scaling by the whole batch's share (1.0) is exact, so one-thread losses and
        // gradients are unchanged by it.
        let (action, intent) = (action * share.action, intent * share.intent);
        let total =
            action.clone() * settings.lambda_action + intent.clone() * settings.lambda_intent;
        VliaLoss {
            action,
            intent,
            total,
        }
    }

    /// The flow-matching loss of the expert on `cache`: the prefix, whose keys' validity
    /// is `valid` and whose layout ends at `prefix_end`, then the intention tokens.
    #[allow(clippy::too_many_arguments)]
    fn action_loss(
        &self,
        cache: KvCache,
        valid: &[Vec<bool>],
        prefix_end: usize,
        inputs: &VliaInputs,
        targets: &VliaTargets,
        tokens: &[Vec<u32>],
        settings: &VliaSettings,
        draws: &LossDraws,
    ) -> Tensor<1> {
        let device = inputs.states.device();
        let b = valid.len();
        // Which samples' experts see the intention tokens.
        let use_intention: Vec<bool> = (0..b)
            .map(|i| {
                let allowed = targets.gaze_valid[i]
                    || targets.given[i].is_some()
                    || settings.robot_intention_predicted;
                allowed && !draws.dropped[i]
            })
            .collect();
        let context_valid: Vec<Vec<bool>> = (0..b)
            .map(|i| {
                valid[i]
                    .iter()
                    .copied()
                    .chain(std::iter::repeat_n(use_intention[i], self.slots()))
                    .collect()
            })
            .collect();
        let [_, h, d] = targets.actions.dims();
        let noise = Tensor::<1>::from_floats(draws.noise.as_slice(), &device).reshape([b, h, d]);
        let time = Tensor::<1>::from_floats(draws.times.as_slice(), &device);
        let point = self
            .intention_points
            .tensor(tokens, &use_intention, &device);
        let context = self.expert_context(cache, &context_valid, prefix_end, inputs, point);
        self.expert.loss(
            &context,
            inputs.states.clone(),
            targets.actions.clone(),
            targets.action_mask.clone(),
            noise,
            time,
        )
    }

    /// Inference: the prefix once into the cache, then (with `cot`) the intention tokens
    /// as `choice` says, then `settings.euler_steps` Euler steps of the flow from `noise`
    /// `[B, H, 48]`, all against the same cache.
    pub fn infer(
        &self,
        inputs: &VliaInputs,
        settings: &VliaSettings,
        cot: bool,
        noise: Tensor<3>,
        choice: &IntentionChoice,
        rng: &mut impl Rng,
    ) -> VliaOutput {
        let device = inputs.states.device();
        let b = inputs.text_valid.len();
        let started = Instant::now();
        let PrefixCache {
            kv: cache,
            valid,
            next_position,
        } = self.prefix(inputs);
        let _ = device.sync();
        let prefix_time = started.elapsed();

        let started = Instant::now();
        let (cache, intention, intention_probs, context_valid) = if cot && self.intention_tokens > 0
        {
            let (logits, tokens, cache) = self.intention(
                cache,
                &valid,
                next_position,
                true,
                |step, logits| match choice {
                    IntentionChoice::Sample { temperature } if *temperature > 0.0 => {
                        sample_rows(logits, *temperature, rng)
                    }
                    IntentionChoice::Given(rows) => rows
                        .iter()
                        .map(|row| row.get(step).copied().unwrap_or(0))
                        .collect(),
                    _ => argmax_rows(logits),
                },
            );
            let probs = logits.map(probabilities).unwrap_or_default();
            let context: Vec<Vec<bool>> = valid
                .iter()
                .map(|v| {
                    v.iter()
                        .copied()
                        .chain(std::iter::repeat_n(true, self.slots()))
                        .collect()
                })
                .collect();
            (cache, tokens, probs, context)
        } else {
            (cache, vec![Vec::new(); b], Vec::new(), valid)
        };
        let seen = vec![cot && self.intention_tokens > 0; b];
        let point = self.intention_points.tensor(&intention, &seen, &device);
        let _ = device.sync();
        let intention_time = started.elapsed();

        let started = Instant::now();
        let context = self.expert_context(cache, &context_valid, next_position, inputs, point);
        let actions =
            self.expert
                .sample(&context, inputs.states.clone(), noise, settings.euler_steps);
        let _ = device.sync();
        VliaOutput {
            intention,
            intention_probs,
            actions,
            prefix_time,
            intention_time,
            expert_time: started.elapsed(),
        }
    }
}

/// Softmax of `[B, K, C]` logits over C, as host rows `[B][K][C]`.
fn probabilities(logits: Tensor<3>) -> Vec<Vec<Vec<f32>>> {
    let [b, k, c] = logits.dims();
    let flat: Vec<f32> = burn::tensor::activation::softmax(logits, 2)
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .unwrap_or_default();
    (0..b)
        .map(|i| {
            (0..k)
                .map(|j| flat[(i * k + j) * c..(i * k + j + 1) * c].to_vec())
                .collect()
        })
        .collect()
}

/// Row-wise argmax of `[B, C]` logits, as host ids (no gradient flows through a choice).
fn argmax_rows(logits: Tensor<2>) -> Vec<u32> {
    let ids: Vec<i64> = logits
        .argmax(1)
        .into_data()
        .convert::<i64>()
        .try_to_vec()
        .unwrap_or_default();
    ids.into_iter().map(|i| i as u32).collect()
}

/// Row-wise samples from softmax(logits / temperature).
fn sample_rows(logits: Tensor<2>, temperature: f32, rng: &mut impl Rng) -> Vec<u32> {
    let [b, c] = logits.dims();
    let probs: Vec<f32> = burn::tensor::activation::softmax(logits / temperature as f64, 1)
        .into_data()
        .try_to_vec()
        .unwrap_or_default();
    (0..b)
        .map(|row| {
            let mut u: f32 = rng.random();
            for (k, p) in probs[row * c..(row + 1) * c].iter().enumerate() {
                u -= p;
                if u <= 0.0 {
                    return k as u32;
                }
            }
            (c - 1) as u32
        })
        .collect()
}
