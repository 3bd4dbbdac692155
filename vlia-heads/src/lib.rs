//! # vlia-heads
//!
//! Intention heads (gaze binning variants, [`intention`]), the flow-matching action
//! expert and the composed VLIA model, with its `[model]` config section ([`config`]).

pub mod config;
pub mod error;
pub mod flow_expert;
pub mod flow_matching;
pub mod intention;
pub mod intention_point;
pub mod memory_estimate;
pub mod model_config;
pub mod model_inputs;
pub mod pi0_import;
pub mod policy;
pub mod time_embedding;
pub mod vlia;
