//! The paper's comparisons as tests: `[[ablation.comparisons]]` names a variant expected
//! to succeed more often than another over some splits (pooled); `vlia ablate` writes
//! each with its one-sided Fisher exact p-value.

use serde::{Deserialize, Serialize};
use vlia_eval::interval::Rate;
use vlia_eval::significance::fisher_greater;

use super::variant::{VariantResult, split_key};

/// One `[[ablation.comparisons]]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComparisonSpec {
    /// The variant expected to succeed more often.
    pub better: String,
    pub than: String,
    /// Splits pooled into one table (`id`, `ood_position`, `ood_object`, `ood_scene`).
    pub splits: Vec<String>,
    /// The claim, for the results page.
    #[serde(default)]
    pub claim: String,
}

/// The split keys a comparison may name.
pub const SPLIT_KEYS: [&str; 4] = ["id", "ood_position", "ood_object", "ood_scene"];

impl ComparisonSpec {
    /// What is wrong with this comparison for an ablation with these variant names.
    pub fn problem(&self, variants: &[&str]) -> Option<String> {
        for name in [&self.better, &self.than] {
            if !variants.contains(&name.as_str()) {
                return Some(format!(
                    "comparison `{}` > `{}`: no variant `{name}` (variants: {})",
                    self.better,
                    self.than,
                    variants.join(", ")
                ));
            }
        }
        if self.better == self.than {
            return Some(format!("comparison `{}` > itself", self.better));
        }
        if self.splits.is_empty() {
            return Some(format!(
                "comparison `{}` > `{}`: name the splits to pool ({})",
                self.better,
                self.than,
                SPLIT_KEYS.join(", ")
            ));
        }
        if let Some(bad) = self
            .splits
            .iter()
            .find(|s| !SPLIT_KEYS.contains(&s.as_str()))
        {
            return Some(format!(
                "comparison `{}` > `{}`: unknown split `{bad}` (known: {})",
                self.better,
                self.than,
                SPLIT_KEYS.join(", ")
            ));
        }
        None
    }
}

/// A comparison's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub better: String,
    pub than: String,
    pub splits: Vec<String>,
    pub claim: String,
    pub better_rate: Rate,
    pub than_rate: Rate,
    /// One-sided Fisher exact p-value of "`better` succeeds more often" (`None` when a
    /// side ran no trial in these splits).
    pub p_value: Option<f64>,
}

/// Successes and trials of `row` pooled over `splits`.
fn pooled(row: &VariantResult, splits: &[String]) -> Rate {
    let (successes, trials) = row
        .report
        .closed_loop
        .iter()
        .filter(|s| splits.contains(&split_key(&s.split)))
        .fold((0, 0), |(k, n), s| {
            (k + s.success.successes, n + s.success.trials)
        });
    Rate::wilson(successes, trials)
}

/// Every comparison whose two variants were evaluated.
pub fn evaluate(specs: &[ComparisonSpec], rows: &[VariantResult]) -> Vec<Comparison> {
    specs
        .iter()
        .filter_map(|spec| {
            let better = rows.iter().find(|v| v.name == spec.better)?;
            let than = rows.iter().find(|v| v.name == spec.than)?;
            let better_rate = pooled(better, &spec.splits);
            let than_rate = pooled(than, &spec.splits);
            Some(Comparison {
                better: spec.better.clone(),
                than: spec.than.clone(),
                splits: spec.splits.clone(),
                claim: spec.claim.clone(),
                p_value: fisher_greater(&better_rate, &than_rate),
                better_rate,
                than_rate,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(better: &str, than: &str, splits: &[&str]) -> ComparisonSpec {
        ComparisonSpec {
            better: better.into(),
            than: than.into(),
            splits: splits.iter().map(ToString::to_string).collect(),
            claim: String::new(),
        }
    }

    #[test]
    fn bad_comparisons_are_named_with_what_to_fix() {
        let variants = ["ours", "pi0-like"];
        assert_eq!(spec("ours", "pi0-like", &["id"]).problem(&variants), None);
        let unknown = spec("ours", "pi1", &["id"]).problem(&variants).unwrap();
        assert!(unknown.contains("no variant `pi1`"), "{unknown}");
        let itself = spec("ours", "ours", &["id"]).problem(&variants).unwrap();
        assert!(itself.contains("itself"), "{itself}");
        let none = spec("ours", "pi0-like", &[]).problem(&variants).unwrap();
        assert!(none.contains("ood_scene"), "{none}");
        let split = spec("ours", "pi0-like", &["ID"])
            .problem(&variants)
            .unwrap();
        assert!(split.contains("unknown split `ID`"), "{split}");
    }
}
