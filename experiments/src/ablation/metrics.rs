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

/// Every metric a gate may name.
pub const METRICS: &[Metric] = &[
    Metric {
        key: "gaze_error_intention_pct",
        label: "gaze error on intention frames, % of the diagonal",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.gaze_error_intention_pct,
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
        key: "gaze_error_all_pct",
        label: "gaze error on all labelled frames, % of the diagonal",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.gaze_error_all_pct,
    },
    Metric {
        key: "intention_choice",
        label: "intention frames whose point is nearest the named object, share",
        unit: "share",
        better: Better::Higher,
        value: |m| m.intention_choice,
    },
    Metric {
        key: "counterfactual_following",
        label: "counterfactual following, share of scenes",
        unit: "share",
        better: Better::Higher,
        value: |m| m.counterfactual_following,
    },
    Metric {
        key: "transfer_median_pct",
        label: "intention transfer median, % of the diagonal",
        unit: "% of the diagonal",
        better: Better::Lower,
        value: |m| m.transfer_median_pct,
    },
    Metric {
        key: "success_id",
        label: "ID success rate",
        unit: "share",
        better: Better::Higher,
        value: |m| m.success_id(),
    },
    Metric {
        key: "grasp_id",
        label: "ID episodes that held the instructed object, share",
        unit: "share",
        better: Better::Higher,
        value: |m| m.grasp_id(),
    },
    Metric {
        key: "closest_approach_cm_id",
        label: "ID median closest approach to the instructed object, cm",
        unit: "cm",
        better: Better::Lower,
        value: |m| m.closest_approach_cm_id(),
    },
];

/// The metric with `key`, or an error listing the known keys.
pub fn metric(key: &str) -> Result<&'static Metric, String> {
    METRICS.iter().find(|m| m.key == key).ok_or_else(|| {
        let known: Vec<_> = METRICS.iter().map(|m| m.key).collect();
        format!("unknown metric `{key}`; known: {}", known.join(", "))
    })
}
