//! `vlia serve`: a trained checkpoint behind openpi's websocket policy protocol, so
//! openpi-client (`WebsocketClientPolicy`) and the robots and simulators built on it
//! drive a VLIA model unchanged, plus intention steering: a request's `gaze` pixel
//! becomes the CoT intention tokens the expert acts on.

pub mod numpy_msgpack;
pub mod request;
pub mod server;

use std::path::Path;

use burn::prelude::Device;
use vlia_core::{ImageSize, Registry};
use vlia_train::TrainedPolicy;
use vlia_train::error::{Result, RunError};

use request::{ServeSpec, ServedEmbodiment};
use server::ServeInfo;

/// How `vlia serve` is asked to run a checkpoint.
#[derive(Clone, Debug, Default)]
pub struct ServeOptions {
    /// Key of the gaze camera under the request's `images` (absent: the model's
    /// `gaze_camera`). The model's other cameras are read under their own names.
    pub image_key: Option<String>,
    /// Override the run's chain-of-thought setting.
    pub cot: Option<bool>,
    /// Seed of the flow's noise, the same for every request.
    pub seed: u64,
}

/// Everything `server::start` needs, read from a checkpoint: its own config and
/// normalisation statistics, or `config` when given (refused when it changes what the
/// weights mean).
pub fn open(
    registry: &Registry,
    checkpoint_path: &Path,
    config_path: Option<&Path>,
    device: &Device,
    options: &ServeOptions,
) -> Result<(vlia_heads::policy::VliaPolicy, ServeSpec, ServeInfo)> {
    let config = match config_path {
        Some(path) => {
            Some(vlia_core::load_config(path, registry).map_err(|e| RunError::file(path, e))?)
        }
        None => None,
    };
    let trained = TrainedPolicy::load_with(checkpoint_path, config.as_ref(), registry, device)?;
    serving(&trained, options, &checkpoint_path.display().to_string())
}

/// The policy, spec and metadata that serve `trained` (`label` names it in the metadata).
pub fn serving(
    trained: &TrainedPolicy,
    options: &ServeOptions,
    label: &str,
) -> Result<(vlia_heads::policy::VliaPolicy, ServeSpec, ServeInfo)> {
    let setup = &trained.setup;
    let config = &setup.config;
    let cot = options.cot.unwrap_or(config.model.cot);
    let policy = trained.policy(cot, options.seed);
    let size = config.image_size();
    let intention_tokens = if cot {
        setup.builder.head.tokens_per_intention()
    } else {
        0
    };
    let spec = ServeSpec {
        image_size: ImageSize::new(size, size)?,
        image_key: options
            .image_key
            .clone()
            .unwrap_or_else(|| config.model.gaze_camera.clone()),
        views: setup.builder.views.clone(),
        embodiments: setup
            .builder
            .embodiments
            .iter()
            .map(|e| ServedEmbodiment {
                name: e.name().to_string(),
                state_dim: e.state_dim(),
                action_dim: e.action_dim(),
            })
            .collect(),
        default_embodiment: setup.robot.name().to_string(),
        steerable: intention_tokens > 0,
    };
    let info = ServeInfo {
        horizon: config.model.horizon,
        cot,
        intention_tokens,
        checkpoint: label.to_string(),
        seed: options.seed,
    };
    Ok((policy, spec, info))
}
