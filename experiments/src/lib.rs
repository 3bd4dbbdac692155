//! The experiment layer of VLIA: training runs, evaluation and the TOML-driven ablation
//! runner, as a library so that the `vlia` command, the tests and users' own programs go
//! through the same code.

pub mod ablation;
pub mod error;
pub mod evaluation;
pub mod figures;
pub mod run_setup;
pub mod serve;
pub mod training;

pub use error::{ExperimentError, Result};
