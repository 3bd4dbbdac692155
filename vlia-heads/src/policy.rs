//! A trained VLIA model as a [`Policy`]: observation in, gaze point and native action
//! chunk out. Normalisation, tokenisation and the embodiment's layout conversion happen
//! here, so simulators, servers and robots only ever see native vectors.

use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;

use vlia_core::sample_transform::SampleTransform;
use vlia_core::{Observation, Policy, PolicyError, PolicyOutput, UNIFIED_DIM, UnifiedVector};

use crate::config::IntentionDecode;
use crate::model_inputs::InputBuilder;
use crate::vlia::{IntentionChoice, Vlia, VliaInputs, VliaSettings, normal_tensor};

/// One answer of [`VliaPolicy::act`].
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyAnswer {
    pub output: PolicyOutput,
    /// The intention tokens the expert acted on (given or predicted).
    pub intention_tokens: Vec<u32>,
}

/// The policy.
#[derive(Debug)]
pub struct VliaPolicy {
    pub model: Vlia,
    pub settings: VliaSettings,
    pub builder: InputBuilder,
    /// The run's deltas and normalisation, inverted on the output.
    pub transform: SampleTransform,
    /// Predict intention before acting.
    pub cot: bool,
    /// Sample intention tokens at this temperature (`None` = greedy).
    pub temperature: Option<f32>,
    /// How the reported gaze point is read from the predicted distribution.
    pub intention_decode: IntentionDecode,
    pub device: Device,
    rng: StdRng,
}

impl VliaPolicy {
    /// A policy with CoT on and greedy intention decoding; `seed` drives the flow's
    /// initial noise (and intention sampling).
    pub fn new(
        model: Vlia,
        settings: VliaSettings,
        builder: InputBuilder,
        transform: SampleTransform,
        device: Device,
        seed: u64,
    ) -> Self {
        VliaPolicy {
            model,
            settings,
            builder,
            transform,
            cot: true,
            temperature: None,
            intention_decode: IntentionDecode::Argmax,
            device,
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// Restarts the noise (and intention sampling) generator from `seed`: a server that
    /// reseeds before each request answers the same observation with the same chunk.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = StdRng::seed_from_u64(seed);
    }

    /// One inference with the intention tokens the expert acted on (empty when CoT is
    /// off or the head has none): what a server reports next to the gaze point.
    pub fn act(&mut self, observation: &Observation) -> crate::error::Result<PolicyAnswer> {
        let index = self.builder.embodiment_index(&observation.embodiment)?;
        let body = self.builder.embodiments[index].clone();
        let unified_state = body.to_unified(&observation.state)?;
        let state = self
            .transform
            .model_state(&observation.embodiment, &unified_state)?;
        let size = observation.image.size();
        let images =
            Tensor::<1>::from_floats(observation.image.to_chw_signed().as_slice(), &self.device)
                .reshape([1, 3, size.height as usize, size.width as usize]);
        let (text, text_valid) = self
            .builder
            .text(std::slice::from_ref(&observation.instruction), &self.device)?;
        let (embodiments, action_dims) = self
            .builder
            .embodiment_tensors(std::slice::from_ref(&observation.embodiment), &self.device)?;
        let inputs = VliaInputs {
            images,
            text,
            text_valid,
            states: Tensor::<1>::from_floats(state.as_slice(), &self.device)
                .reshape([1, UNIFIED_DIM]),
            embodiments,
            action_dims,
        };
        let noise = normal_tensor(
            &mut self.rng,
            [1, self.model.expert.horizon, UNIFIED_DIM],
            &self.device,
        );
        // A given intention becomes the CoT tokens; otherwise the model predicts them.
        let choice = match (observation.intention, self.temperature) {
            (Some(point), _) => {
                if !point.is_finite() || !size.contains(point) {
                    return Err(crate::error::HeadsError::Invalid(format!(
                        "the given intention {point:?} is not a pixel of the {}x{} image",
                        size.width, size.height
                    )));
                }
                IntentionChoice::Given(vec![self.builder.head.encode(point, size)?])
            }
            (None, Some(temperature)) => IntentionChoice::Sample { temperature },
            (None, None) => IntentionChoice::Greedy,
        };
        let out = self.model.infer(
            &inputs,
            &self.settings,
            self.cot,
            noise,
            &choice,
            &mut self.rng,
        );
        // A given intention is reported as given; a predicted one as `intention_decode` says.
        let gaze = match (out.intention.first(), out.intention_probs.first()) {
            (Some(tokens), Some(probs)) if !tokens.is_empty() => {
                Some(match (observation.intention, self.intention_decode) {
                    (None, IntentionDecode::Expected) => {
                        self.builder.head.decode_expected(probs, size)?
                    }
                    _ => self.builder.head.decode(tokens, size)?,
                })
            }
            _ => None,
        };
        let values: Vec<f32> = out
            .actions
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .map_err(|e| crate::error::HeadsError::Invalid(format!("{e:?}")))?;
        let chunk: Vec<UnifiedVector> = values
            .chunks_exact(UNIFIED_DIM)
            .map(|step| {
                let mut v = [0.0f32; UNIFIED_DIM];
                v.copy_from_slice(step);
                v
            })
            .collect();
        let actions = self.native_chunk(chunk, observation)?;
        Ok(PolicyAnswer {
            output: PolicyOutput { gaze, actions },
            intention_tokens: out.intention.into_iter().next().unwrap_or_default(),
        })
    }

    /// The model's output chunk (normalised, unified, deltas where the run learns them)
    /// as native actions of `observation`'s embodiment: the transform inverted, then the
    /// embodiment's own layout.
    pub fn native_chunk(
        &self,
        mut chunk: Vec<UnifiedVector>,
        observation: &Observation,
    ) -> crate::error::Result<Vec<Vec<f32>>> {
        let index = self.builder.embodiment_index(&observation.embodiment)?;
        let body = self.builder.embodiments[index].clone();
        let unified_state = body.to_unified(&observation.state)?;
        self.transform
            .invert_chunk(&observation.embodiment, &unified_state, &mut chunk)?;
        Ok(body.chunk_from_unified(&chunk, &observation.state)?)
    }
}

impl Policy for VliaPolicy {
    fn infer(&mut self, observation: &Observation) -> Result<PolicyOutput, PolicyError> {
        self.act(observation)
            .map(|answer| answer.output)
            .map_err(|e| Box::new(e) as PolicyError)
    }
}
