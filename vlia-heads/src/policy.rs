//! A trained VLIA model as a [`Policy`]: observation in, gaze point and native action
//! chunk out. Image fitting, normalisation, tokenisation and the embodiment's layout
//! conversion happen here, so simulators, servers and robots only ever see their own
//! camera pixels and native vectors.

use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;

use vlia_core::sample_transform::SampleTransform;
use vlia_core::{
    Image, Observation, Policy, PolicyError, PolicyOutput, UNIFIED_DIM, UnifiedVector,
};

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
        // Intentions are given and reported in the camera's pixels, predicted in the model's.
        let size = observation.image.size();
        let (image, letterbox) = self.transform.model_image(&observation.image);
        let model_size = image.size();
        let (images, image_present) = self.camera_tensor(&image, observation)?;
        let (text, text_valid) = self
            .builder
            .text(std::slice::from_ref(&observation.instruction), &self.device)?;
        let (embodiments, action_dims) = self
            .builder
            .embodiment_tensors(std::slice::from_ref(&observation.embodiment), &self.device)?;
        let inputs = VliaInputs {
            images,
            image_present: vec![image_present],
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
                let point = letterbox.to_model(point);
                IntentionChoice::Given(vec![self.builder.head.encode(point, model_size)?])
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
                let point = match (observation.intention, self.intention_decode) {
                    (None, IntentionDecode::Expected) => {
                        self.builder.head.decode_expected(probs, model_size)?
                    }
                    _ => self.builder.head.decode(tokens, model_size)?,
                };
                Some(letterbox.to_source(point))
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

    /// `[1, C, 3, H, W]`: the fitted gaze-camera `image`, then each of the model's other
    /// cameras from `observation.views` (fitted; zeros and masked where absent).
    fn camera_tensor(
        &self,
        image: &Image,
        observation: &Observation,
    ) -> crate::error::Result<(Tensor<5>, Vec<bool>)> {
        if let Some(name) = observation
            .views
            .keys()
            .find(|name| !self.builder.views.contains(name))
        {
            return Err(crate::error::HeadsError::Invalid(format!(
                "the observation has camera `{name}`, which the model does not take (it takes {:?} besides the gaze camera)",
                self.builder.views
            )));
        }
        let size = image.size();
        let pixels = 3 * size.width as usize * size.height as usize;
        let mut values = image.to_chw_signed();
        let mut present = vec![true];
        for name in &self.builder.views {
            match observation.views.get(name) {
                Some(view) => {
                    values.extend(
                        self.transform
                            .letterbox(view.size())
                            .apply(view)
                            .to_chw_signed(),
                    );
                    present.push(true);
                }
                None => {
                    values.extend(std::iter::repeat_n(0.0, pixels));
                    present.push(false);
                }
            }
        }
        let tensor = Tensor::<1>::from_floats(values.as_slice(), &self.device).reshape([
            1,
            present.len(),
            3,
            size.height as usize,
            size.width as usize,
        ]);
        Ok((tensor, present))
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
