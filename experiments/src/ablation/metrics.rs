//! The metrics an ablation reports about a variant, each defined once: its key, what it
//! measures, its unit and which direction is better. Gates and the results page read
//! them from here.

use super::variant::VariantSummary;

/// Which way a metric improves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Better {
    Lower,
    Higher,
}

/// One metric of a variant's [`VariantSummary`].
pub struct Metric {
    /// The key gates name it by (and, for most, its field in `results.json`).
    pub key: &'static str,
    /// What it measures, for tables.
    pub label: &'static str,
    pub unit: &'static str,
    pub better: Better,
    pub value: fn(&VariantSummary) -> Option<f64>,
}

/// A metric read from one of the per-split maps (`success_id`, `grasp_ood_scene`, ...).
macro_rules! per_split {
    ($key:literal, $map:ident, $label:literal, $unit:literal, $better:expr) => {
        Metric {
            key: $key,
            label: $label,
            unit: $unit,
            better: $better,
            value: |m| m.$map.get($key).copied().flatten(),
        }
    };
}

/// Every metric of a variant's summary: the keys of `results.json`'s `summary`, in its
/// order (a test keeps the two equal).
pub const METRICS: &[Metric] = &[
    Metric {
        key: "gaze_error_intention_pct",
        label: "gaze error on intention frames, % of the diagonal",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.gaze_error_intention_pct,
    },
    Metric {
        key: "gaze_error_intention_argmax_pct",
        label: "gaze error on intention frames, argmax decoding",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.gaze_error_intention_argmax_pct,
    },
    Metric {
        key: "gaze_error_intention_expected_pct",
        label: "gaze error on intention frames, expected-value decoding",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.gaze_error_intention_expected_pct,
    },
    Metric {
        key: "centre_guess_intention_pct",
        label: "centre guess on intention frames",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.centre_guess_intention_pct,
    },
    Metric {
        key: "nearest_object_intention_pct",
        label: "nearest object to the hand, on intention frames",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.nearest_object_intention_pct,
    },
    Metric {
        key: "gaze_error_intention_over_centre",
        label: "gaze error on intention frames / centre guess",
        unit: "ratio",
        better: Better::Lower,
        value: |m| match (m.gaze_error_intention_pct, m.centre_guess_intention_pct) {
            (Some(g), Some(c)) if c > 0.0 => Some(g / c),
            _ => None,
        },
    },
    Metric {
        key: "intention_choice",
        label: "named object chosen",
        unit: "share of intention frames",
        better: Better::Higher,
        value: |m| m.intention_choice,
    },
    Metric {
        key: "intention_choice_chance",
        label: "chance (random object)",
        unit: "share of intention frames",
        better: Better::Higher,
        value: |m| m.intention_choice_chance,
    },
    Metric {
        key: "gaze_error_all_pct",
        label: "gaze error on all labelled frames, % of the diagonal",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.gaze_error_all_pct,
    },
    Metric {
        key: "centre_guess_all_pct",
        label: "centre guess on all labelled frames",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.centre_guess_all_pct,
    },
    Metric {
        key: "counterfactual_following",
        label: "counterfactual following, share of scenes",
        unit: "share of scenes",
        better: Better::Higher,
        value: |m| m.counterfactual_following,
    },
    Metric {
        key: "counterfactual_chance",
        label: "counterfactual chance",
        unit: "share of scenes",
        better: Better::Higher,
        value: |m| m.counterfactual_chance,
    },
    Metric {
        key: "transfer_median_pct",
        label: "intention transfer median, % of the diagonal",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.transfer_median_pct,
    },
    per_split!(
        "success_id",
        success,
        "ID success rate",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "success_ood_position",
        success,
        "OOD-position success rate",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "success_ood_object",
        success,
        "OOD-object success rate",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "success_ood_scene",
        success,
        "OOD-scene success rate",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "grasp_id",
        grasp,
        "grasped the instructed object (ID)",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "grasp_ood_position",
        grasp,
        "grasped the instructed object (OOD position)",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "grasp_ood_object",
        grasp,
        "grasped the instructed object (OOD object)",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "grasp_ood_scene",
        grasp,
        "grasped the instructed object (OOD scene)",
        "share of episodes",
        Better::Higher
    ),
    per_split!(
        "closest_approach_cm_id",
        closest_approach_cm,
        "closest approach (ID median)",
        "cm",
        Better::Lower
    ),
    per_split!(
        "closest_approach_cm_ood_position",
        closest_approach_cm,
        "closest approach (OOD-position median)",
        "cm",
        Better::Lower
    ),
    per_split!(
        "closest_approach_cm_ood_object",
        closest_approach_cm,
        "closest approach (OOD-object median)",
        "cm",
        Better::Lower
    ),
    per_split!(
        "closest_approach_cm_ood_scene",
        closest_approach_cm,
        "closest approach (OOD-scene median)",
        "cm",
        Better::Lower
    ),
    per_split!(
        "transfer_median_pct_id",
        transfer_by_split,
        "intention transfer median (ID episodes)",
        "% of the diagonal",
        Better::Lower
    ),
    per_split!(
        "transfer_median_pct_ood_position",
        transfer_by_split,
        "intention transfer median (OOD-position episodes)",
        "% of the diagonal",
        Better::Lower
    ),
    per_split!(
        "transfer_median_pct_ood_object",
        transfer_by_split,
        "intention transfer median (OOD-object episodes)",
        "% of the diagonal",
        Better::Lower
    ),
    per_split!(
        "transfer_median_pct_ood_scene",
        transfer_by_split,
        "intention transfer median (OOD-scene episodes)",
        "% of the diagonal",
        Better::Lower
    ),
];

/// The metric with `key`, or an error listing the known keys.
pub fn metric(key: &str) -> Result<&'static Metric, String> {
    METRICS.iter().find(|m| m.key == key).ok_or_else(|| {
        let known: Vec<_> = METRICS.iter().map(|m| m.key).collect();
        format!("unknown metric `{key}`; known: {}", known.join(", "))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The keys `results.json` writes for a variant that measured everything: each is a
    /// metric, and each metric but the derived ratio is one of them.
    #[test]
    fn every_summary_key_is_a_metric_and_back() {
        let splits = ["id", "ood_position", "ood_object", "ood_scene"];
        let per_split = |prefix: &str| {
            splits
                .iter()
                .map(|s| (format!("{prefix}_{s}"), Some(0.5)))
                .collect()
        };
        let summary = VariantSummary {
            gaze_error_intention_pct: Some(1.0),
            gaze_error_intention_argmax_pct: Some(1.0),
            gaze_error_intention_expected_pct: Some(1.0),
            centre_guess_intention_pct: Some(2.0),
            nearest_object_intention_pct: Some(2.0),
            intention_choice: Some(0.5),
            intention_choice_chance: Some(0.3),
            gaze_error_all_pct: Some(1.0),
            centre_guess_all_pct: Some(2.0),
            counterfactual_following: Some(0.5),
            counterfactual_chance: Some(0.5),
            transfer_median_pct: Some(1.0),
            success: per_split("success"),
            grasp: per_split("grasp"),
            closest_approach_cm: per_split("closest_approach_cm"),
            transfer_by_split: per_split("transfer_median_pct"),
        };
        let json = serde_json::to_value(&summary).unwrap();
        let written: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        for key in &written {
            let m = metric(key).unwrap();
            assert!((m.value)(&summary).is_some(), "{key} reads nothing");
        }
        for m in METRICS {
            let derived = m.key == "gaze_error_intention_over_centre";
            assert_eq!(written.contains(&m.key), !derived, "{}", m.key);
            assert!((m.value)(&summary).is_some(), "{}", m.key);
        }
    }
}
