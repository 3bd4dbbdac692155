//! What every config section shares: problems located by key path, the [`Validate`]
//! trait, the checker each section validates with, and the embodiment list every run
//! names. Each crate declares its own section beside the code that reads it (`[model]` in
//! vlia-heads, `[world]` in vlia-sim, `[train]` and the whole experiment in vlia-train);
//! [`crate::config_load`] turns parse and validation problems into messages that name the
//! file, the line and the key path.
//!
//! Every section rejects unknown keys (`deny_unknown_fields`), so a misspelt key is an
//! error, not a silently ignored setting.

use serde::{Deserialize, Serialize};

use crate::embodiment::LayoutKind;
use crate::registry::Registry;

/// One problem found in a config, located by its key path (`model.horizon`,
/// `embodiments[1].name`). The loader adds line and column.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigProblem {
    pub key_path: String,
    pub message: String,
}

impl ConfigProblem {
    pub fn new(key_path: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigProblem {
            key_path: key_path.into(),
            message: message.into(),
        }
    }
}

/// Config types that can check themselves beyond what their types already enforce.
pub trait Validate {
    /// Every problem found (empty when the config is valid).
    fn validate(&self, registry: &Registry) -> Vec<ConfigProblem>;
}

/// `[[embodiments]]`: a registered body and its layout.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EmbodimentSpec {
    pub name: String,
    #[serde(default)]
    pub layout: LayoutKind,
}

/// Collects problems with a key-path prefix: the one validation helper every config
/// section's `check` uses.
pub struct ConfigChecker<'a> {
    pub prefix: &'a str,
    pub problems: &'a mut Vec<ConfigProblem>,
}

impl ConfigChecker<'_> {
    pub fn check(&mut self, ok: bool, key: &str, message: impl FnOnce() -> String) {
        if !ok {
            let path = if self.prefix.is_empty() {
                key.to_string()
            } else {
                format!("{}.{key}", self.prefix)
            };
            self.problems.push(ConfigProblem::new(path, message()));
        }
    }

    pub fn at_least(&mut self, key: &str, value: usize, min: usize) {
        self.check(value >= min, key, || {
            format!("must be at least {min}, got {value}")
        });
    }

    pub fn in_range(&mut self, key: &str, value: f64, lo: f64, hi: f64) {
        self.check(value.is_finite() && value >= lo && value <= hi, key, || {
            format!("must be in [{lo}, {hi}], got {value}")
        });
    }

    pub fn positive(&mut self, key: &str, value: f64) {
        self.check(value.is_finite() && value > 0.0, key, || {
            format!("must be a positive number, got {value}")
        });
    }
}

/// Checks a list of embodiment specs against the registry.
pub fn check_embodiments(
    specs: &[EmbodimentSpec],
    registry: &Registry,
    key: &str,
    problems: &mut Vec<ConfigProblem>,
) {
    if specs.is_empty() {
        problems.push(ConfigProblem::new(key, "needs at least one embodiment"));
    }
    for (i, spec) in specs.iter().enumerate() {
        let path = format!("{key}[{i}]");
        match registry.entry(&spec.name) {
            Err(_) => problems.push(ConfigProblem::new(
                format!("{path}.name"),
                format!(
                    "unknown embodiment `{}`{}; registered: {}",
                    spec.name,
                    did_you_mean(&spec.name, &registry.names()),
                    registry.names().join(", ")
                ),
            )),
            Ok(entry) if !entry.layouts.contains(&spec.layout) => {
                problems.push(ConfigProblem::new(
                    format!("{path}.layout"),
                    format!(
                        "embodiment `{}` offers layouts [{}], not `{}`",
                        spec.name,
                        entry.layout_names(),
                        spec.layout.as_str()
                    ),
                ))
            }
            Ok(_) => {}
        }
        if specs[..i].iter().any(|s| s.name == spec.name) {
            problems.push(ConfigProblem::new(
                format!("{path}.name"),
                format!("embodiment `{}` is listed twice", spec.name),
            ));
        }
    }
}

/// " (did you mean `x`?)" when one of `candidates` is close to `name`, else "".
pub fn did_you_mean(name: &str, candidates: &[String]) -> String {
    candidates
        .iter()
        .map(|c| (strsim::damerau_levenshtein(name, c), c))
        .filter(|(d, c)| *d <= 2.max(c.len() / 4) && *d > 0)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| format!(" (did you mean `{c}`?)"))
        .unwrap_or_default()
}
