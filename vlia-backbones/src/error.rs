//! The error type of `vlia-backbones`.

use std::path::PathBuf;

/// What can go wrong loading or running a backbone.
#[derive(Debug, thiserror::Error)]
pub enum BackboneError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    BadFile { path: PathBuf, message: String },
    /// The checkpoint does not fit the architecture its config describes.
    #[error("{path}: the checkpoint does not fit the model (built from its config.json, or from the experiment's [model] sizes):{}", format_weight_problems(.missing, .unexpected, .mis_shaped))]
    WeightMismatch {
        path: PathBuf,
        missing: Vec<String>,
        unexpected: Vec<String>,
        /// (key, expected shape, shape in the file)
        mis_shaped: Vec<(String, Vec<usize>, Vec<usize>)>,
    },
    #[error("{0}")]
    Invalid(String),
}

fn format_weight_problems(
    missing: &[String],
    unexpected: &[String],
    mis_shaped: &[(String, Vec<usize>, Vec<usize>)],
) -> String {
    let mut out = String::new();
    if !missing.is_empty() {
        out.push_str(&format!(
            "\n  missing keys ({}): {}",
            missing.len(),
            missing.join(", ")
        ));
    }
    if !unexpected.is_empty() {
        out.push_str(&format!(
            "\n  unexpected keys ({}): {}",
            unexpected.len(),
            unexpected.join(", ")
        ));
    }
    for (key, expected, got) in mis_shaped {
        out.push_str(&format!(
            "\n  mis-shaped: {key} is {got:?} in the file, the config needs {expected:?}"
        ));
    }
    out
}

pub type Result<T, E = BackboneError> = std::result::Result<T, E>;
