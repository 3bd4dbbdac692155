//! `vlia eval`: offline metrics on held-out human clips, closed-loop success in the
//! GazeWorld splits, intention transfer to robot observations, counterfactual
//! instruction following, and the qualitative prediction figure.

pub mod closed_loop;
pub mod counterfactual;
pub mod interval;
pub mod offline;
pub mod prediction_figure;
pub mod report;

pub use report::{EvalOptions, EvalReport, evaluate};
