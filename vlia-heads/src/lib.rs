//! # vlia-heads
//!
//! Intention heads (gaze binning variants, [`intention`]), the flow-matching action
//! expert and the composed VLIA model.

pub mod flow_expert;
pub mod flow_matching;
pub mod intention;
pub mod time_embedding;
pub mod vlia;
