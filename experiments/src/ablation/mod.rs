//! `vlia ablate`: one TOML names the shared settings, presets and a list of variants; the
//! runner trains what is needed (variants that share a pre-training, or a whole training,
//! share it), evaluates every variant on the same seeded trials and writes the table.

pub mod comparisons;
pub mod config;
pub mod gates;
pub mod metrics;
pub mod plan;
pub mod results;
pub mod runner;
pub mod scheduler;
pub mod variant;

pub use config::{AblationConfig, Variant};
pub use runner::{AblationOptions, AblationOutcome, run};
