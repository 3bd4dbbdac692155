//! Evaluating VLIA models: offline metrics on held-out human clips, closed-loop success in
//! the GazeWorld splits, intention transfer to robot observations, counterfactual
//! instruction following, success-rate intervals, and the figures.

pub mod closed_loop;
pub mod counterfactual;
pub mod figures;
pub mod interval;
pub mod offline;
pub mod prediction_figure;
pub mod recording;
pub mod report;
pub mod rollout_recording;
pub mod significance;
pub mod video;

pub use report::{EvalOptions, EvalReport, evaluate, evaluate_with_rollouts};
