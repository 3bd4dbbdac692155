//! The one way from a checkpoint to a policy: its weights, its run's set-up (embodiments,
//! tokenizer, intention head, model settings) and its sample transform, read from the
//! checkpoint alone. Evaluation, learning curves, serving, the ablation and export all
//! load through here.

use std::path::Path;

use crate::config::ExperimentConfig;
use burn::prelude::Device;
use vlia_core::normalization::DatasetStats;
use vlia_core::sample_transform::SampleTransform;
use vlia_core::{Observation, PolicyOutput, Registry};
use vlia_heads::policy::VliaPolicy;
use vlia_heads::vlia::Vlia;

use crate::checkpoint;
use crate::error::{Mismatch, Result, RunError};
use crate::run_setup::RunSetup;

/// A trained model ready to act.
#[derive(Debug, Clone)]
pub struct TrainedPolicy {
    /// The set-up of the run the checkpoint belongs to.
    pub setup: RunSetup,
    /// The weights it acts with: the EMA copy when the run kept one and `eval.use_ema`.
    pub model: Vlia,
    /// The normalisation statistics it was trained with.
    pub stats: DatasetStats,
    /// Training steps the checkpoint had completed.
    pub step: usize,
    pub device: Device,
}

impl TrainedPolicy {
    /// The checkpoint at `path` with its own config and the built-in embodiments.
    pub fn load(path: &Path, device: &Device) -> Result<Self> {
        Self::load_with(path, None, &vlia_embodiments::builtin_registry(), device)
    }

    /// The checkpoint at `path`, under `config` when given (refused when it changes what
    /// the weights mean: see [`meaning_mismatches`]) and with `registry`'s embodiments
    /// (a user's own robots).
    pub fn load_with(
        path: &Path,
        config: Option<&ExperimentConfig>,
        registry: &Registry,
        device: &Device,
    ) -> Result<Self> {
        let meta = checkpoint::read_meta(path)?;
        let setup = RunSetup::new(config.unwrap_or(&meta.config), registry)?;
        Self::load_into(path, setup, device)
    }

    /// The checkpoint at `path` under `setup`, the set-up of a config at hand (refused when
    /// it changes what the weights mean: see [`meaning_mismatches`]).
    pub fn load_into(path: &Path, setup: RunSetup, device: &Device) -> Result<Self> {
        let meta = checkpoint::read_meta(path)?;
        let mismatches = meaning_mismatches(&meta.config, &setup.config);
        if !mismatches.is_empty() {
            return Err(RunError::ConfigMismatch {
                checkpoint: path.to_path_buf(),
                purpose: Mismatch::Meaning,
                differences: mismatches,
            });
        }
        let loaded = checkpoint::load_for(path, &setup, device)?;
        let model = eval_weights(setup.config.eval.use_ema, loaded.model, loaded.ema);
        Ok(TrainedPolicy {
            setup,
            model,
            stats: loaded.meta.stats,
            step: loaded.meta.step,
            device: device.clone(),
        })
    }

    /// The transform between dataset samples and the model's inputs and outputs.
    pub fn transform(&self) -> SampleTransform {
        self.setup.transform(self.stats.clone())
    }

    /// A policy that predicts intention first when `cot`, with its flow noise seeded by
    /// `seed`.
    pub fn policy(&self, cot: bool, seed: u64) -> VliaPolicy {
        make_policy(
            &self.setup,
            &self.model,
            &self.stats,
            cot,
            &self.device,
            seed,
        )
    }

    /// One observation's gaze point and native action chunk, with the run's own
    /// chain-of-thought setting and noise seed 0.
    pub fn infer(&self, observation: &Observation) -> Result<PolicyOutput> {
        let mut policy = self.policy(self.setup.config.model.cot, 0);
        Ok(policy.act(observation)?.output)
    }
}

/// A policy around an inference copy of `model` of `setup`'s run, trained with `stats`.
pub fn make_policy(
    setup: &RunSetup,
    model: &Vlia,
    stats: &DatasetStats,
    cot: bool,
    device: &Device,
    seed: u64,
) -> VliaPolicy {
    let mut policy = VliaPolicy::new(
        model.clone(),
        setup.settings,
        setup.builder.clone(),
        setup.transform(stats.clone()),
        device.clone(),
        seed,
    );
    policy.cot = cot;
    policy.intention_decode = setup.config.model.intention_decode;
    policy
}

/// The weights to act with: the EMA copy when the run kept one and `use_ema` asks for it.
pub fn eval_weights(use_ema: bool, model: Vlia, ema: Option<Vlia>) -> Vlia {
    match (use_ema, ema) {
        (true, Some(ema)) => ema,
        _ => model,
    }
}

/// Keys that fix the meaning of a model's inputs and outputs: its shapes, tokens,
/// normalisation, action representation and camera. Everything else (training, [eval],
/// the closed loop's pacing, `model.cot`, `model.euler_steps`, the loss weights) may
/// differ between training and use.
const MEANING_KEYS: [&str; 14] = [
    "model.preset",
    "model.size",
    "model.horizon",
    "model.intention_head",
    "model.intention_decode",
    "model.image_size",
    "model.cameras",
    "model.gaze_camera",
    "embodiments",
    "data.normalization",
    "data.delta_actions",
    "data.fps",
    "world.image_size",
    "world.fov_deg",
];

/// The meaning keys on which `trained` and `using` differ, as `key: a vs b`.
pub fn meaning_mismatches(trained: &ExperimentConfig, using: &ExperimentConfig) -> Vec<String> {
    let found = vlia_core::config_diff::differences(trained, using);
    MEANING_KEYS
        .iter()
        .flat_map(|key| vlia_core::config_diff::under(&found, key))
        .map(ToString::to_string)
        .collect()
}
