//! `vlia train`: phases, batches, checkpoints, the EMA, metrics and the training loop.

pub mod batches;
pub mod checkpoint;
pub mod data_parallel;
pub mod ema;
pub mod human_frames;
pub mod lora;
pub mod metrics_log;
pub mod phase;
pub mod prefetch;
pub mod run_lock;
pub mod step_rng;
pub mod trainer;

pub use phase::Phase;
pub use trainer::{TrainOptions, TrainOutcome, train};
