//! The error type of runs: training, checkpoints, evaluation and serving.

use std::path::PathBuf;

/// What can go wrong in a run; every message says what to fix.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Core(#[from] vlia_core::CoreError),
    #[error(transparent)]
    Heads(#[from] vlia_heads::error::HeadsError),
    #[error(transparent)]
    Config(#[from] vlia_core::config_load::ConfigError),
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("{0}")]
    Invalid(String),
}

impl RunError {
    pub fn file(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        RunError::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

pub type Result<T, E = RunError> = std::result::Result<T, E>;
