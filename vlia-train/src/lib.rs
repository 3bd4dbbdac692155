//! Training VLIA models: what a run derives from its config ([`RunSetup`]), the phases
//! (grounding, pre-training, post-training), the training loop with its data-parallel
//! threads, EMA and metrics log, checkpoints, LoRA, the run lock, and
//! [`TrainedPolicy`], the one way from a checkpoint to a policy.

pub mod batches;
pub mod checkpoint;
pub mod config;
pub mod config_reference;
pub mod data_parallel;
pub mod device_allreduce;
pub mod distributed;
pub mod ema;
pub mod error;
pub mod export;
pub mod grad_allreduce;
pub mod human_frames;
pub mod lora;
pub mod metrics_log;
#[cfg(feature = "mpi")]
pub mod mpi_collective;
pub mod phase;
pub mod prefetch;
pub mod preflight;
pub mod progress;
pub mod run_lock;
pub mod run_setup;
pub mod step_rng;
pub mod trained_policy;
pub mod trainer;

pub use config::ExperimentConfig;
pub use error::{Result, RunError};
pub use phase::Phase;
pub use preflight::{Preflight, preflight};
pub use progress::ProgressOutput;
pub use run_setup::RunSetup;
pub use trained_policy::TrainedPolicy;
pub use trainer::{CheckpointHook, TrainOptions, TrainOutcome, train};

/// The README's examples, compiled by `cargo test --doc`.
#[cfg(doctest)]
#[doc = include_str!("../../README.md")]
pub struct ReadmeExamples;
