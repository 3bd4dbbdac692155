//! The error type of `vlia-core`: every fallible API here returns [`CoreError`], with a
//! message that says what was wrong and what to fix.

use std::path::PathBuf;

/// Errors raised by the core data-processing APIs.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// A vector or array had the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    WrongLength {
        what: String,
        expected: usize,
        got: usize,
    },
    /// A value was NaN or infinite where a finite number is required.
    #[error("{what}: value {value} at index {index} is not finite")]
    NotFinite {
        what: String,
        index: usize,
        value: f64,
    },
    /// An argument was outside its valid domain.
    #[error("{0}")]
    InvalidInput(String),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A JSON file could not be parsed or produced.
    #[error("{path}: invalid JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// No embodiment with this name is registered.
    #[error("unknown embodiment `{name}`; registered embodiments: {known}")]
    UnknownEmbodiment { name: String, known: String },
    /// An embodiment with this name is already registered.
    #[error("an embodiment named `{0}` is already registered")]
    DuplicateEmbodiment(String),
}

impl CoreError {
    /// Shorthand for [`CoreError::InvalidInput`].
    pub fn invalid(message: impl Into<String>) -> Self {
        CoreError::InvalidInput(message.into())
    }
}

/// Checks that `values` has `expected` elements, all finite.
pub fn check_finite_len(what: &str, values: &[f32], expected: usize) -> Result<(), CoreError> {
    if values.len() != expected {
        return Err(CoreError::WrongLength {
            what: what.to_string(),
            expected,
            got: values.len(),
        });
    }
    check_finite(what, values)
}

/// Checks that every element of `values` is finite.
pub fn check_finite(what: &str, values: &[f32]) -> Result<(), CoreError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(CoreError::NotFinite {
            what: what.to_string(),
            index,
            value: f64::from(values[index]),
        }),
        None => Ok(()),
    }
}

/// The largest magnitude a state or action value read from a dataset may have. 1e6 is
/// far beyond any joint angle (rad), position (m), gripper width or encoder count a
/// robot or hand tracker reports; a larger value is a unit error or a corrupt row, and
/// it would swamp the normalisation statistics (one action of 3e38 gives a std of 1e37).
pub const MAX_ABS_VALUE: f32 = 1e6;

/// Checks that every element of `values` is finite and at most [`MAX_ABS_VALUE`] in
/// magnitude.
pub fn check_magnitude(what: &str, values: &[f32]) -> Result<(), CoreError> {
    check_finite(what, values)?;
    match values.iter().position(|v| v.abs() > MAX_ABS_VALUE) {
        Some(index) => Err(CoreError::invalid(format!(
            "{what}: value {} at index {index} is beyond +-{MAX_ABS_VALUE:e}; check the dataset's units",
            values[index]
        ))),
        None => Ok(()),
    }
}

pub type Result<T, E = CoreError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magnitudes_past_the_limit_and_non_finite_values_are_refused() {
        assert!(check_magnitude("row", &[0.0, -1e6, 1e6]).is_ok());
        let huge = check_magnitude("row", &[0.0, 3e38])
            .unwrap_err()
            .to_string();
        assert!(huge.contains("index 1") && huge.contains("units"), "{huge}");
        assert!(check_magnitude("row", &[f32::NAN]).is_err());
        assert!(check_magnitude("row", &[f32::NEG_INFINITY]).is_err());
    }
}
