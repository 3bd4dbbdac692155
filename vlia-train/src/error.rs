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
    /// Another training holds the run folder's lock.
    #[error(
        "{}: the run folder is in use by a training of {}: wait for it to finish, stop it, or choose another run.name / run.output_dir",
        run_dir.display(),
        holder.map_or("another process".to_string(), |pid| format!("process {pid}"))
    )]
    RunInUse {
        run_dir: PathBuf,
        /// The holder's process id, when it could be read.
        holder: Option<u32>,
    },
    /// A fresh training found checkpoints in its run folder.
    #[error(
        "{}: the run folder already has checkpoints: pass --resume to continue it, or change run.name / run.output_dir",
        latest.display()
    )]
    AlreadyStarted { latest: PathBuf },
    /// `--resume` found no checkpoint.
    #[error(
        "{}: --resume: no checkpoint to resume from (step_*.safetensors)",
        run_dir.display()
    )]
    NothingToResume { run_dir: PathBuf },
    /// The config at hand differs from the checkpoint's where it may not: in what a
    /// training depends on (resuming) or in what the weights mean (evaluating, serving).
    #[error(
        "{}: {}",
        checkpoint.display(),
        match purpose {
            Mismatch::Resume => format!("this checkpoint was written with a different config ({}; checkpoint vs config; only [eval] may change): resume with the config it was trained with", differences.join(", ")),
            Mismatch::Meaning => format!("this config changes what the checkpoint's inputs or outputs mean ({}; checkpoint vs config): use the config it was trained with", differences.join(", ")),
        }
    )]
    ConfigMismatch {
        checkpoint: PathBuf,
        purpose: Mismatch,
        /// `key: checkpoint's value vs config's value`, one per differing key.
        differences: Vec<String>,
    },
    #[error("{0}")]
    Invalid(String),
}

/// Why a config must agree with a checkpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mismatch {
    /// Resuming: everything a training depends on ([eval] may change).
    Resume,
    /// Evaluating or serving: the keys that fix what the weights' inputs and outputs mean.
    Meaning,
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
