//! One module per subcommand. Each `run` returns `Err(message)` for the CLI to print.

pub mod ablate;
pub mod check_config;
pub mod curves;
pub mod embodiments;
pub mod eval;
pub mod eval_scripted;
pub mod gen_data;
pub mod hf_logits;
pub mod train;
