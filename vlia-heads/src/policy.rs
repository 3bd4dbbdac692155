//! A trained VLIA model as a [`Policy`]: observation in, gaze point and native action
//! chunk out. Normalisation, tokenisation and the embodiment's layout conversion happen
//! here, so simulators, servers and robots only ever see native vectors.

use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;

use vlia_core::delta_actions::from_delta;
use vlia_core::normalization::{DatasetStats, NormMode};
use vlia_core::{Observation, Policy, PolicyError, PolicyOutput, UNIFIED_DIM, UnifiedVector};

use crate::model_inputs::InputBuilder;
use crate::vlia::{Vlia, VliaInputs, VliaSettings, normal_tensor};

/// The policy.
#[derive(Debug)]
pub struct VliaPolicy {
    pub model: Vlia,
    pub settings: VliaSettings,
    pub builder: InputBuilder,
    pub stats: DatasetStats,
    pub normalization: NormMode,
    /// Predict intention before acting.
    pub cot: bool,
    /// Sample intention tokens at this temperature (`None` = greedy).
    pub temperature: Option<f32>,
    /// The model predicts actions relative to the state on each embodiment's
    /// `delta_mask` (the run's `data.delta_actions`); off by default.
    pub delta_actions: bool,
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
        stats: DatasetStats,
        normalization: NormMode,
        device: Device,
        seed: u64,
    ) -> Self {
        VliaPolicy {
            model,
            settings,
            builder,
            stats,
            normalization,
            cot: true,
            temperature: None,
            delta_actions: false,
            device,
            rng: StdRng::seed_from_u64(seed),
        }
    }

    fn run(&mut self, observation: &Observation) -> crate::error::Result<PolicyOutput> {
        let index = self.builder.embodiment_index(&observation.embodiment)?;
        let body = self.builder.embodiments[index].clone();
        let stats = self.stats.get(&observation.embodiment)?;
        let unified_state = body.to_unified(&observation.state)?;
        let mut state = unified_state;
        stats.state.normalize(self.normalization, &mut state)?;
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
        let out = self.model.infer(
            &inputs,
            &self.settings,
            self.cot,
            noise,
            self.temperature,
            &mut self.rng,
        );
        let gaze = match out.intention.first() {
            Some(tokens) if !tokens.is_empty() => Some(self.builder.head.decode(tokens, size)?),
            _ => None,
        };
        let values: Vec<f32> = out
            .actions
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .map_err(|e| crate::error::HeadsError::Invalid(format!("{e:?}")))?;
        let mut chunk: Vec<UnifiedVector> = Vec::with_capacity(self.model.expert.horizon);
        for step in values.chunks_exact(UNIFIED_DIM) {
            let mut v = [0.0f32; UNIFIED_DIM];
            v.copy_from_slice(step);
            stats.action.unnormalize(self.normalization, &mut v)?;
            chunk.push(v);
        }
        if self.delta_actions {
            from_delta(&mut chunk, &unified_state, &body.delta_mask());
        }
        let actions = body.chunk_from_unified(&chunk, &observation.state)?;
        Ok(PolicyOutput { gaze, actions })
    }
}

impl Policy for VliaPolicy {
    fn infer(&mut self, observation: &Observation) -> Result<PolicyOutput, PolicyError> {
        self.run(observation)
            .map_err(|e| Box::new(e) as PolicyError)
    }
}
