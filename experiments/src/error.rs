//! The error type of the experiment layer.

use std::path::PathBuf;

/// What can go wrong in a run; every message says what to fix.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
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

impl ExperimentError {
    pub fn file(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        ExperimentError::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

pub type Result<T, E = ExperimentError> = std::result::Result<T, E>;
