//! One evaluated variant of an ablation: its config, the checkpoint evaluated, its whole
//! report, and the flat headline figures scripts, gates and comparisons read.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use vlia_eval::EvalReport;
use vlia_eval::closed_loop::SplitSummary;
use vlia_eval::video::VideoOutcome;
use vlia_heads::config::IntentionDecode;
use vlia_sim::human_demo::ClipPhase;
use vlia_train::config::ExperimentConfig;

/// The key of a split's name in summaries and comparisons (`OOD-Object` -> `ood_object`).
pub fn split_key(name: &str) -> String {
    name.to_lowercase().replace('-', "_")
}

/// One evaluated variant.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VariantResult {
    pub name: String,
    pub config: ExperimentConfig,
    pub pretrained: bool,
    /// The checkpoint that was evaluated.
    pub checkpoint: PathBuf,
    pub figure_dir: PathBuf,
    pub report: EvalReport,
    /// The headline figures, flat, for scripts.
    pub summary: VariantSummary,
    /// Rollout videos (`eval.videos`), or why they are missing.
    #[serde(default)]
    pub videos: VideoOutcome,
}

/// A variant's headline figures; `null` where one does not apply (no intention head,
/// CoT off, an oracle intention). Percentages are of the image diagonal, rates are
/// fractions in [0, 1].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VariantSummary {
    /// Held-out human gaze error on intention frames, with the variant's
    /// `model.intention_decode`, and with each decoding.
    pub gaze_error_intention_pct: Option<f64>,
    pub gaze_error_intention_argmax_pct: Option<f64>,
    pub gaze_error_intention_expected_pct: Option<f64>,
    pub centre_guess_intention_pct: Option<f64>,
    pub nearest_object_intention_pct: Option<f64>,
    /// On intention frames: the share whose predicted point is nearest the named object,
    /// and that share for a random pick among the scene's objects.
    #[serde(default)]
    pub intention_choice: Option<f64>,
    #[serde(default)]
    pub intention_choice_chance: Option<f64>,
    pub gaze_error_all_pct: Option<f64>,
    pub centre_guess_all_pct: Option<f64>,
    pub counterfactual_following: Option<f64>,
    pub counterfactual_chance: Option<f64>,
    pub transfer_median_pct: Option<f64>,
    /// `success_id`, `success_ood_position`, ...: one per evaluated split.
    #[serde(flatten)]
    pub success: std::collections::BTreeMap<String, Option<f64>>,
    /// `grasp_id`, ...: the share of episodes that held the instructed object.
    #[serde(flatten)]
    pub grasp: std::collections::BTreeMap<String, Option<f64>>,
    /// `closest_approach_cm_id`, ...: the median closest approach to the instructed object.
    #[serde(flatten)]
    pub closest_approach_cm: std::collections::BTreeMap<String, Option<f64>>,
    /// `transfer_median_pct_id`, ...: the intention transfer on each split's episodes.
    #[serde(flatten)]
    pub transfer_by_split: std::collections::BTreeMap<String, Option<f64>>,
}

impl VariantSummary {
    pub fn of(config: &ExperimentConfig, report: &EvalReport) -> Self {
        let o = &report.offline;
        let intention = o.phase(ClipPhase::Intention.name());
        let all = o.phase("all");
        let decoded = |g: Option<&vlia_eval::offline::PhaseGaze>| {
            g.and_then(|g| match config.model.intention_decode {
                IntentionDecode::Argmax => g.argmax_pct,
                IntentionDecode::Expected => g.expected_pct,
            })
        };
        let per_split = |prefix: &str, value: fn(&SplitSummary) -> Option<f64>| {
            report
                .closed_loop
                .iter()
                .map(|s| {
                    let key = format!("{prefix}_{}", split_key(&s.split));
                    (key, value(s).filter(|v| v.is_finite()))
                })
                .collect()
        };
        VariantSummary {
            gaze_error_intention_pct: decoded(intention),
            gaze_error_intention_argmax_pct: intention.and_then(|g| g.argmax_pct),
            gaze_error_intention_expected_pct: intention.and_then(|g| g.expected_pct),
            centre_guess_intention_pct: intention.and_then(|g| g.centre_pct),
            nearest_object_intention_pct: intention.and_then(|g| g.nearest_object_pct),
            intention_choice: intention.and_then(|g| g.named_object_choice),
            intention_choice_chance: intention.and_then(|g| g.choice_chance),
            gaze_error_all_pct: decoded(all),
            centre_guess_all_pct: all.and_then(|g| g.centre_pct),
            counterfactual_following: report.counterfactual.as_ref().map(|c| c.followed.rate),
            counterfactual_chance: report.counterfactual.as_ref().map(|c| c.chance),
            transfer_median_pct: report
                .intention_transfer
                .as_ref()
                .map(|t| t.median_error_percent),
            success: per_split("success", |s| Some(s.success.rate)),
            grasp: per_split("grasp", |s| Some(s.grasp.rate)),
            closest_approach_cm: per_split("closest_approach_cm", |s| {
                Some(s.median_closest_approach_cm)
            }),
            transfer_by_split: per_split("transfer_median_pct", |s| {
                s.transfer.as_ref().map(|t| t.median_error_percent)
            }),
        }
    }
}

impl VariantSummary {
    /// The ID success rate (`None` when ID was not evaluated).
    pub fn success_id(&self) -> Option<f64> {
        self.success.get("success_id").copied().flatten()
    }

    /// The share of ID episodes that held the instructed object.
    pub fn grasp_id(&self) -> Option<f64> {
        self.grasp.get("grasp_id").copied().flatten()
    }

    /// The median closest approach in ID episodes, cm.
    pub fn closest_approach_cm_id(&self) -> Option<f64> {
        self.closest_approach_cm
            .get("closest_approach_cm_id")
            .copied()
            .flatten()
    }
}
