//! # vlia-core
//!
//! The vocabulary every VLIA crate speaks, with no concrete model, robot or simulator:
//!
//! - the unified 48-D action layout and its masks ([`action_layout`], [`hand_pose`]);
//! - rotations in 6-D form and the geodesic angle ([`rotation`]); first-frame camera
//!   alignment of clips ([`frames`]); pinhole cameras ([`camera`]);
//! - gaze coordinates, metrics, the saccade/confidence filter and resampling
//!   ([`gaze`], [`gaze_filter`], [`gaze_resample`]);
//! - samples, observations and batches ([`sample`], [`batch`], [`image`]), and the
//!   frames an action chunk reads, padding included ([`action_chunk`]);
//! - normalisation statistics ([`normalization`]); training building blocks: synchronised
//!   image + gaze augmentation ([`augment`]), the human:robot mixture ([`mixture`]), the
//!   learning-rate schedule ([`lr_schedule`]), global-norm clipping ([`grad_clip`]);
//! - where training samples come from ([`sample_source`]) and samples on disk
//!   ([`sample_store`]);
//! - the plug-in traits: [`Embodiment`] with its [`Registry`], and the model-side
//!   [`IntentionHead`], [`Backbone`], [`ActionExpert`], [`Policy`] ([`model_traits`]);
//! - what config sections share and the loader with located, actionable errors
//!   ([`config`], [`config_load`]), the `[data]` section ([`data_config`]), and the keys
//!   two configs differ on ([`config_diff`]);
//! - the compute device, chosen at run time ([`device`]).

pub mod action_chunk;
pub mod action_layout;
pub mod augment;
pub mod batch;
pub mod camera;
pub mod config;
pub mod config_diff;
pub mod config_load;
pub mod data_config;
pub mod data_sources;
pub mod delta_actions;
pub mod device;
pub mod embodiment;
pub mod error;
pub mod excerpt;
pub mod file_lock;
pub mod frames;
pub mod gaze;
pub mod gaze_filter;
pub mod gaze_resample;
pub mod grad_clip;
pub mod grad_sum;
pub mod hand_pose;
pub mod image;
pub mod io;
pub mod letterbox;
pub mod lr_schedule;
pub mod mixture;
pub mod model_traits;
pub mod normalization;
pub mod output_path;
pub mod registry;
pub mod rotation;
pub mod sample;
pub mod sample_source;
pub mod sample_store;
pub mod sample_transform;

pub use action_layout::{ActionMask, Hand, HandMask, UNIFIED_DIM, UnifiedVector};
pub use batch::Batch;
pub use config::Validate;
pub use config_load::{ConfigError, load_config, parse_config};
pub use device::DeviceChoice;
pub use embodiment::{Embodiment, JointSpec, LayoutKind};
pub use error::{CoreError, Result};
pub use gaze::{GazeLabel, GazePoint, ImageSize};
pub use hand_pose::HandPose;
pub use image::Image;
pub use model_traits::{ActionExpert, Backbone, IntentionHead, Policy, PolicyError, PolicyOutput};
pub use registry::Registry;
pub use sample::{Observation, Sample};
pub use sample_source::{SampleSource, TrainingSources};
