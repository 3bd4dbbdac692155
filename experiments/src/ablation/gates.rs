//! Learning gates: `[[ablation.gates]]` names a variant, a metric and a bound the metric
//! must meet; `vlia ablate` reports each as passed or missed.

use serde::{Deserialize, Serialize};

use super::metrics::{Better, metric};
use super::variant::VariantResult;

/// One `[[ablation.gates]]` entry: `metric` of `variant` at most `at_most` or at least
/// `at_least` (one of the two), named in the table by `label` or the metric's own label.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateSpec {
    pub variant: String,
    pub metric: String,
    #[serde(default)]
    pub at_most: Option<f64>,
    #[serde(default)]
    pub at_least: Option<f64>,
    #[serde(default)]
    pub label: Option<String>,
}

impl GateSpec {
    /// What is wrong with this gate for an ablation with these variant names.
    pub fn problem(&self, variants: &[&str]) -> Option<String> {
        if !variants.contains(&self.variant.as_str()) {
            return Some(format!(
                "gate on `{}`: no variant of that name (variants: {})",
                self.variant,
                variants.join(", ")
            ));
        }
        let m = match metric(&self.metric) {
            Ok(m) => m,
            Err(e) => return Some(format!("gate on `{}`: {e}", self.variant)),
        };
        match (self.at_most, self.at_least) {
            (Some(_), None) | (None, Some(_)) => {}
            _ => {
                let hint = match m.better {
                    Better::Lower => "at_most",
                    Better::Higher => "at_least",
                };
                return Some(format!(
                    "gate `{}` of `{}`: give exactly one of at_most and at_least (this metric is better {}: {hint})",
                    self.metric,
                    self.variant,
                    if m.better == Better::Lower {
                        "lower"
                    } else {
                        "higher"
                    }
                ));
            }
        }
        None
    }
}

/// A gate's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gate {
    pub variant: String,
    pub metric: String,
    pub what: String,
    pub measured: Option<f64>,
    /// "<= 5" or ">= 0.8".
    pub target: String,
    pub passed: bool,
}

/// Every gate's outcome; an unmeasured figure (or a missing variant) fails its gate.
pub fn evaluate(specs: &[GateSpec], rows: &[VariantResult]) -> Vec<Gate> {
    specs
        .iter()
        .map(|spec| {
            let found = metric(&spec.metric).ok();
            let measured = rows
                .iter()
                .find(|v| v.name == spec.variant)
                .zip(found)
                .and_then(|(v, m)| (m.value)(&v.summary));
            let (target, passed) = match (spec.at_most, spec.at_least) {
                (Some(limit), _) => (format!("<= {limit}"), measured.is_some_and(|v| v <= limit)),
                (None, Some(limit)) => {
                    (format!(">= {limit}"), measured.is_some_and(|v| v >= limit))
                }
                (None, None) => ("no bound".to_string(), false),
            };
            Gate {
                variant: spec.variant.clone(),
                metric: spec.metric.clone(),
                what: spec
                    .label
                    .clone()
                    .or_else(|| found.map(|m| m.label.to_string()))
                    .unwrap_or_else(|| spec.metric.clone()),
                measured,
                target,
                passed,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate(variant: &str, metric: &str, at_most: Option<f64>, at_least: Option<f64>) -> GateSpec {
        GateSpec {
            variant: variant.into(),
            metric: metric.into(),
            at_most,
            at_least,
            label: None,
        }
    }

    #[test]
    fn bad_gates_are_named_with_what_to_fix() {
        let variants = ["ours", "pi0-like"];
        let ok = gate("ours", "success_id", None, Some(0.5));
        assert_eq!(ok.problem(&variants), None);
        let unknown = gate("theirs", "success_id", None, Some(0.5));
        assert!(
            unknown
                .problem(&variants)
                .unwrap()
                .contains("variants: ours, pi0-like")
        );
        let metric = gate("ours", "sucess_id", None, Some(0.5));
        assert!(metric.problem(&variants).unwrap().contains("known: "));
        let both = gate("ours", "success_id", Some(0.9), Some(0.5));
        assert!(both.problem(&variants).unwrap().contains("at_least"));
        let neither = gate("ours", "transfer_median_pct", None, None);
        assert!(
            neither
                .problem(&variants)
                .unwrap()
                .contains("better lower: at_most")
        );
    }

    #[test]
    fn a_missing_variant_fails_its_gate() {
        let outcome = evaluate(&[gate("ours", "success_id", None, Some(0.5))], &[]);
        assert_eq!(outcome.len(), 1);
        assert!(!outcome[0].passed);
        assert_eq!(outcome[0].measured, None);
        assert_eq!(outcome[0].target, ">= 0.5");
        assert_eq!(outcome[0].what, "ID success rate");
    }
}
