//! The ablation's results page: `results.md` in the paper's table layout (rows =
//! variants, columns = ID and the OOD splits, successes/trials with a 95% interval, plus
//! intention transfer and counterfactual following), `results.json` with everything
//! measured, and `figures/success_rates.png`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vlia_heads::config::IntentionHeadConfig;
use vlia_train::config::ActionLossAverage;

use crate::ablation::comparisons::{self, Comparison};
use crate::ablation::config::AblationConfig;
use crate::ablation::gates::{self, Gate};
use crate::ablation::variant::VariantResult;
use vlia_eval::closed_loop::TransferSummary;
use vlia_eval::figures::{RateBar, grouped_rates};
use vlia_train::error::{Result, RunError};

/// How long one training took (`None` when a finished run was reused).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JobTiming {
    pub dir: PathBuf,
    pub used_by: Vec<String>,
    pub steps: usize,
    pub seconds: Option<f64>,
}

/// `results.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AblationResults {
    pub name: String,
    pub preset: String,
    pub finished_utc: String,
    pub machine: String,
    pub wall_seconds: f64,
    /// Runs at once (`--jobs`).
    pub jobs: usize,
    pub trainings: Vec<JobTiming>,
    pub variants: Vec<VariantResult>,
    /// The `[[ablation.gates]]`, each passed or missed.
    pub gates: Vec<Gate>,
    /// The `[[ablation.comparisons]]`, each with its one-sided Fisher exact p-value.
    #[serde(default)]
    pub comparisons: Vec<Comparison>,
}

const COLUMNS: [&str; 4] = ["ID", "OOD-Position", "OOD-Object", "OOD-Scene"];

/// CPU model and core count, for the record.
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{cpu}, {cores} cores usable, {}", std::env::consts::OS)
}

fn describe(v: &VariantResult) -> String {
    let c = &v.config;
    let head = match c.model.intention_head {
        IntentionHeadConfig::None => "no intention".to_string(),
        IntentionHeadConfig::AxisBins { bins } => format!("axis bins {bins}"),
        IntentionHeadConfig::GridBins { bins } => format!("grid {bins}x{bins}"),
        IntentionHeadConfig::LocTokens => "loc tokens".to_string(),
    };
    let layout = c
        .embodiments
        .iter()
        .find(|e| e.name == vlia_embodiments::aloha::NAME)
        .map_or("?", |e| e.layout.as_str());
    let oracle = if c.eval.oracle_intention {
        "; closed loop with the oracle intention as CoT tokens"
    } else {
        ""
    };
    let wild = if c.data.human_fraction > 0.0 && c.data.posttrain_wild_share > 0.0 {
        format!(" ({} of it in the wild)", c.data.posttrain_wild_share)
    } else {
        String::new()
    };
    let weight = c.train.posttrain_human_action_weight;
    let human_actions = if c.data.human_fraction > 0.0 && weight != 1.0 {
        format!("; human actions weighted {weight}")
    } else {
        String::new()
    };
    let per_sample = if c.train.action_loss_average == ActionLossAverage::PerSample {
        "; action loss per sample"
    } else {
        ""
    };
    format!(
        "{}; post-train human share {}{wild}{human_actions}{per_sample}; {head}; CoT {}; ALOHA {layout}{oracle}",
        if v.pretrained {
            "pre-trained on human data"
        } else {
            "no pre-training"
        },
        c.data.human_fraction,
        if c.model.cot { "on" } else { "off" },
    )
}

/// `results.md`; links are relative to `root`, the folder it is written in.
fn markdown(results: &AblationResults, config: &AblationConfig, root: &Path) -> String {
    let mut s = format!(
        "# Ablation `{}` (preset `{}`)\n\n{}\n\nFinished {} on {}; wall time {:.1} min with {} run(s) at a time (trainings and evaluations, world generation included).\n\n",
        results.name,
        results.preset,
        config.ablation.description,
        results.finished_utc,
        results.machine,
        results.wall_seconds / 60.0,
        results.jobs
    );
    s.push_str("Closed-loop successes / trials (success rate, 95% Wilson interval). Every variant faces the same seeded scenes.\n\n");
    s.push_str("| variant | ID | OOD-Position | OOD-Object | OOD-Scene | ID: grasped the object / median closest approach (cm, grasp < 3) | intention transfer (median % of diagonal) | counterfactual following |\n|---|---|---|---|---|---|---|---|\n");
    for v in &results.variants {
        let cells: Vec<String> = v
            .report
            .closed_loop
            .iter()
            .map(|s| s.success.cell())
            .collect();
        let transfer = v
            .report
            .intention_transfer
            .as_ref()
            .map_or("n/a".to_string(), |t| {
                format!("{:.1}%", t.median_error_percent)
            });
        let counterfactual = v
            .report
            .counterfactual
            .as_ref()
            .map_or("n/a".to_string(), |c| {
                format!("{} (chance {:.0}%)", c.followed.cell(), 100.0 * c.chance)
            });
        let reach = v
            .report
            .closed_loop
            .iter()
            .find(|s| s.split == vlia_sim::scene::Split::Id.name())
            .map_or("n/a".to_string(), |s| {
                format!("{} / {:.1}", s.grasp.cell(), s.median_closest_approach_cm)
            });
        s.push_str(&format!(
            "| {} | {} | {reach} | {transfer} | {counterfactual} |\n",
            v.name,
            cells.join(" | ")
        ));
    }
    transfer_by_split(&mut s, results);
    s.push_str("\nOffline, on held-out on-task human clips: gaze error in % of the image diagonal on the labelled *intention* frames (eyes on the named object, hand not yet moving) and on all labelled frames, next to two guesses that never read the instruction (the image centre; the object nearest to the hand). The model column uses the variant's `model.intention_decode` (argmax / expected value in brackets). *Named object chosen*: the share of intention frames whose predicted point is nearer to the named object than to any other object or the plate, next to a random pick among the scene's objects.\n\n| variant | gaze, intention frames | centre guess | nearest object | named object chosen (chance) | gaze, all frames | centre guess | fingertip | wrist | wrist rotation |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for v in &results.variants {
        let o = &v.report.offline;
        let m = &v.summary;
        let pct = |x: Option<f64>| x.map_or("n/a".to_string(), |x| format!("{x:.1}%"));
        let both = match (
            m.gaze_error_intention_argmax_pct,
            m.gaze_error_intention_expected_pct,
        ) {
            (Some(a), Some(e)) => format!(" ({a:.1} / {e:.1})"),
            _ => String::new(),
        };
        s.push_str(&format!(
            "| {} | {}{both} | {} | {} | {} | {} | {} | {:.2} cm | {:.2} cm | {:.1} deg |\n",
            v.name,
            pct(m.gaze_error_intention_pct),
            pct(m.centre_guess_intention_pct),
            pct(m.nearest_object_intention_pct),
            match (m.intention_choice, m.intention_choice_chance) {
                (Some(c), Some(chance)) => format!("{:.0}% ({:.0}%)", 100.0 * c, 100.0 * chance),
                _ => "n/a".to_string(),
            },
            pct(m.gaze_error_all_pct),
            pct(m.centre_guess_all_pct),
            o.fingertip_error_cm,
            o.wrist_error_cm,
            o.wrist_rotation_error_deg
        ));
    }
    if !results.gates.is_empty() {
        s.push_str("\nLearning gates (`[[ablation.gates]]`):\n\n| variant | gate | measured | target | |\n|---|---|---|---|---|\n");
        for g in &results.gates {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} |\n",
                g.variant,
                g.what,
                g.measured.map_or("n/a".to_string(), |v| format!("{v:.3}")),
                g.target,
                if g.passed { "passed" } else { "missed" }
            ));
        }
    }
    if !results.comparisons.is_empty() {
        s.push_str("\nComparisons (`[[ablation.comparisons]]`): successes / trials pooled over the named splits, one-sided Fisher exact test that the first variant succeeds more often.\n\n| claim | variant | than | splits | successes | than | p |\n|---|---|---|---|---|---|---|\n");
        for c in &results.comparisons {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {}/{} | {}/{} | {} |\n",
                c.claim,
                c.better,
                c.than,
                c.splits.join(" + "),
                c.better_rate.successes,
                c.better_rate.trials,
                c.than_rate.successes,
                c.than_rate.trials,
                c.p_value.map_or("n/a".to_string(), |p| format!("{p:.2e}"))
            ));
        }
    }
    s.push_str("\nVariants:\n\n");
    for v in &results.variants {
        s.push_str(&format!(
            "- **{}**: {}. Evaluated `{}`; figure `{}`.\n",
            v.name,
            describe(v),
            v.checkpoint.display(),
            v.figure_dir.join("predictions.png").display()
        ));
    }
    let with_videos: Vec<_> = results
        .variants
        .iter()
        .filter(|v| !v.videos.files.is_empty() || v.videos.error.is_some())
        .collect();
    if !with_videos.is_empty() {
        s.push_str("\nRollout videos (`eval.videos`; the yellow ring is the predicted intention, the cyan square the named object, magenta / orange the left / right gripper's path and the chunk ahead; docs/evaluation.md):\n\n");
        for v in with_videos {
            let links: Vec<String> = v
                .videos
                .files
                .iter()
                .map(|f| {
                    let link = f.path.strip_prefix(root).unwrap_or(&f.path);
                    format!("[{}]({})", f.label, link.display())
                })
                .collect();
            match &v.videos.error {
                Some(e) => s.push_str(&format!("- **{}**: not written: {e}\n", v.name)),
                None => s.push_str(&format!("- **{}**: {}\n", v.name, links.join(", "))),
            }
        }
    }
    s.push_str("\nTrainings (shared where variants share a phase; each folder has `metrics.jsonl` and `loss_curve.png`):\n\n| run | used by | steps | wall time |\n|---|---|---|---|\n");
    for t in &results.trainings {
        s.push_str(&format!(
            "| `{}` | {} | {} | {} |\n",
            t.dir.display(),
            t.used_by.join(", "),
            t.steps,
            t.seconds
                .map_or("reused".to_string(), |x| format!("{:.0} s", x))
        ));
    }
    s.push_str("\n![success rates](figures/success_rates.png)\n");
    s
}

/// Writes `results.md`, `results.json` and the success-rate chart under `root`.
pub fn write(
    root: &Path,
    config: &AblationConfig,
    preset: &str,
    rows: &[VariantResult],
    timing: &[JobTiming],
    wall_seconds: f64,
    jobs: usize,
) -> Result<(PathBuf, PathBuf)> {
    let results = AblationResults {
        name: config.ablation.name.clone(),
        preset: preset.to_string(),
        finished_utc: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        machine: machine_description(),
        wall_seconds,
        jobs,
        trainings: timing.to_vec(),
        variants: rows.to_vec(),
        gates: gates::evaluate(&config.ablation.gates, rows),
        comparisons: comparisons::evaluate(&config.ablation.comparisons, rows),
    };
    let md_path = root.join("results.md");
    let json_path = root.join("results.json");
    vlia_core::io::atomic_write(&md_path, markdown(&results, config, root).as_bytes())?;
    let json = serde_json::to_vec_pretty(&results).map_err(|e| RunError::Invalid(e.to_string()))?;
    vlia_core::io::atomic_write(&json_path, &json)?;
    let bars: Vec<(String, Vec<RateBar>)> = rows
        .iter()
        .map(|v| {
            (
                v.name.clone(),
                v.report
                    .closed_loop
                    .iter()
                    .map(|s| RateBar {
                        rate: s.success.rate,
                        low: s.success.low,
                        high: s.success.high,
                    })
                    .collect(),
            )
        })
        .collect();
    let figures = root.join("figures");
    std::fs::create_dir_all(&figures).map_err(|e| RunError::file(&figures, e))?;
    grouped_rates(
        "closed-loop success (95% intervals)",
        &bars,
        &COLUMNS,
        &figures.join("success_rates.png"),
    )?;
    Ok((md_path, json_path))
}

/// The intention transfer of each split's episodes, for the variants that predict a gaze:
/// whether the intention holds where a split moves the scene (a new position, object or
/// background), and what it looks at where it misses.
fn transfer_by_split(s: &mut String, results: &AblationResults) {
    let predicting: Vec<_> = results
        .variants
        .iter()
        .filter(|v| v.report.closed_loop.iter().any(|c| c.transfer.is_some()))
        .collect();
    let Some(first) = predicting.first() else {
        return;
    };
    let splits: Vec<&str> = first
        .report
        .closed_loop
        .iter()
        .map(|c| c.split.as_str())
        .collect();
    let table =
        |s: &mut String, caption: &str, cell: &dyn Fn(&TransferSummary) -> Option<String>| {
            s.push_str(&format!("\n{caption}\n\n| variant |"));
            for split in &splits {
                s.push_str(&format!(" {split} |"));
            }
            s.push_str(&format!("\n|---|{}\n", "---|".repeat(splits.len())));
            for v in &predicting {
                s.push_str(&format!("| {} |", v.name));
                for c in &v.report.closed_loop {
                    let text = c.transfer.as_ref().and_then(cell);
                    s.push_str(&format!(" {} |", text.as_deref().unwrap_or("n/a")));
                }
                s.push('\n');
            }
        };
    table(
        s,
        "Intention transfer by split: the median error of the gaze predicted on each episode's first robot frame (% of the diagonal; the share within 10% in brackets).",
        &|t| {
            Some(format!(
                "{:.1}% ({:.0}%)",
                t.median_error_percent,
                100.0 * t.within_10_percent
            ))
        },
    );
    table(
        s,
        "What the first predicted gaze looks at, by split: the share of episodes in which it lies nearest to the named object / another object / the plate.",
        &|t| {
            t.looked_at.map(|l| {
                format!(
                    "{:.0}% / {:.0}% / {:.0}%",
                    100.0 * l.named_object,
                    100.0 * l.other_object,
                    100.0 * l.plate
                )
            })
        },
    );
}
