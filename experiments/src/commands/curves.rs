//! `vlia curves`: learning curves of held-out metrics. Every checkpoint a run kept
//! (`train.keep_every`) is evaluated as `vlia eval` would; reports are written per
//! checkpoint and reused on the next call while the config's evaluation part is unchanged,
//! so adding checkpoints only evaluates the new ones.

use std::path::{Path, PathBuf};

use experiments::ablation::metrics::metric;
use experiments::ablation::variant::VariantSummary;
use plotters::style::RGBColor;
use serde::{Deserialize, Serialize};
use vlia_core::{DeviceChoice, Registry};
use vlia_eval::figures::{CurveLine, CurvePanel, learning_curves};
use vlia_eval::{EvalOptions, EvalReport, evaluate};
use vlia_sim::scene::Split;
use vlia_sim::sim::SimConfig;
use vlia_train::ProgressOutput;
use vlia_train::TrainedPolicy;
use vlia_train::checkpoint;
use vlia_train::config::ExperimentConfig;

/// One evaluated checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Point {
    step: usize,
    /// The config it was evaluated with: a report is reused only under the same one.
    config: ExperimentConfig,
    summary: VariantSummary,
    report: EvalReport,
}

fn checkpoints(dir: &Path) -> Result<Vec<(usize, PathBuf)>, String> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        format!(
            "{}: {e} (train the config first; `train.keep_every` keeps checkpoints for curves)",
            dir.display()
        )
    })?;
    let mut found: Vec<(usize, PathBuf)> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| checkpoint::step_of_path(&p).map(|s| (s, p)))
        .collect();
    found.sort();
    Ok(found)
}

pub fn run(registry: &Registry, config_path: &Path, device: DeviceChoice) -> Result<(), String> {
    let (config, setup) = super::load_run(registry, config_path)?;
    let device = device.device().map_err(|e| e.to_string())?;
    let run_dir = config.run.output_dir.join(&config.run.name);
    let found = checkpoints(&run_dir.join("checkpoints"))?;
    if found.is_empty() {
        return Err(format!(
            "{}: no checkpoints to evaluate",
            run_dir.join("checkpoints").display()
        ));
    }
    let out_dir = run_dir.join("curves");
    let mut points = Vec::new();
    for (i, (step, path)) in found.iter().enumerate() {
        let report_path = out_dir.join(format!("step_{step:07}.json"));
        let reused = std::fs::read(&report_path)
            .ok()
            .and_then(|b| serde_json::from_slice::<Point>(&b).ok())
            .filter(|p| p.config == config);
        let point = match reused {
            Some(p) => p,
            None => {
                eprintln!("[{}/{}] evaluating step {step}", i + 1, found.len());
                let loaded = TrainedPolicy::load_into(path, setup.clone(), &device)
                    .map(|t| (t.model, t.stats));
                // A training still running in the folder prunes its periodic
                // checkpoints; one that vanished since the listing is skipped, not fatal.
                if loaded.is_err() && !path.exists() {
                    eprintln!(
                        "  step {step}: removed since listed (a training is pruning this folder); skipped"
                    );
                    continue;
                }
                let (model, stats) = loaded.map_err(|e| e.to_string())?;
                let report = evaluate(
                    &setup,
                    &model,
                    &stats,
                    &EvalOptions {
                        device: device.clone(),
                        splits: Split::ALL.to_vec(),
                        cot: config.model.cot,
                        figure_dir: None,
                        progress: ProgressOutput::Terminal,
                    },
                )
                .map_err(|e| e.to_string())?;
                let point = Point {
                    step: *step,
                    config: config.clone(),
                    summary: VariantSummary::of(&config, &report),
                    report,
                };
                let json = serde_json::to_vec_pretty(&point).map_err(|e| e.to_string())?;
                vlia_core::io::atomic_write(&report_path, &json).map_err(|e| e.to_string())?;
                point
            }
        };
        points.push(point);
    }
    let figure = run_dir.join("learning_curves.png");
    learning_curves(&panels(&points)?, &figure).map_err(|e| e.to_string())?;
    println!(
        "| step | ID success | ID grasped | ID closest approach, cm | gaze, intention frames % | centre guess % | named object chosen % (chance) | counterfactual following % |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let cell = |v: Option<f64>, scale: f64| v.map_or("n/a".into(), |v| format!("{:.1}", v * scale));
    for p in &points {
        let s = &p.summary;
        println!(
            "| {} | {} | {} | {} | {} | {} | {} ({}) | {} |",
            p.step,
            cell(s.success_id(), 100.0),
            cell(s.grasp_id(), 100.0),
            cell(s.closest_approach_cm_id(), 1.0),
            cell(s.gaze_error_intention_pct, 1.0),
            cell(s.centre_guess_intention_pct, 1.0),
            cell(s.intention_choice, 100.0),
            cell(s.intention_choice_chance, 100.0),
            cell(s.counterfactual_following, 100.0),
        );
    }
    println!(
        "written: {} and {} (success and grasp in %)",
        out_dir.display(),
        figure.display()
    );
    Ok(())
}

/// The curve of metric `key` over the evaluated checkpoints, named by the metric table.
fn curve(key: &str, colour: RGBColor, points: &[Point]) -> Result<CurveLine, String> {
    let m = metric(key)?;
    Ok(CurveLine {
        name: m.label.to_string(),
        colour,
        points: points
            .iter()
            .filter_map(|p| (m.value)(&p.summary).map(|v| (p.step, v)))
            .collect(),
    })
}

fn panels(points: &[Point]) -> Result<Vec<CurvePanel>, String> {
    let grasp_radius_cm = 100.0 * SimConfig::default().grasp_radius;
    let grey = RGBColor(120, 120, 120);
    let (red, green, blue) = (
        RGBColor(200, 0, 0),
        RGBColor(0, 120, 0),
        RGBColor(0, 0, 200),
    );
    let steps: Vec<usize> = points.iter().map(|p| p.step).collect();
    let mut panels = vec![
        CurvePanel {
            title: "closed loop, ID scenes".into(),
            y_desc: metric("success_id")?.unit.into(),
            lines: vec![
                curve("success_id", green, points)?,
                curve("grasp_id", blue, points)?,
            ],
        },
        CurvePanel {
            title: "closest approach of a pinch point to the instructed object (ID median)".into(),
            y_desc: format!("{} (grasp < 3)", metric("closest_approach_cm_id")?.unit),
            lines: vec![
                curve("closest_approach_cm_id", red, points)?,
                CurveLine {
                    name: "grasp radius".into(),
                    colour: grey,
                    points: steps.iter().map(|&s| (s, grasp_radius_cm)).collect(),
                },
            ],
        },
    ];
    if points
        .iter()
        .any(|p| p.summary.gaze_error_intention_pct.is_some())
    {
        panels.push(CurvePanel {
            title: "held-out human gaze error, intention frames".into(),
            y_desc: metric("gaze_error_intention_pct")?.unit.into(),
            lines: vec![
                curve("gaze_error_intention_pct", red, points)?,
                curve("centre_guess_intention_pct", grey, points)?,
                curve("nearest_object_intention_pct", blue, points)?,
            ],
        });
        panels.push(CurvePanel {
            title: "does it look at the named object? (intention frames, counterfactual scenes)"
                .into(),
            y_desc: "share".into(),
            lines: vec![
                curve("intention_choice", red, points)?,
                curve("intention_choice_chance", grey, points)?,
                curve("counterfactual_following", green, points)?,
            ],
        });
    }
    Ok(panels)
}
