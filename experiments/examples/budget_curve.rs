//! Success against post-training budget for several runs evaluated by `vlia curves`: ID
//! success (share of episodes) and the ID median closest approach at each kept
//! checkpoint, one line per run, on one figure. Drew docs/acting_budget_curve.png from
//! experiments/configs/ablation_acting_budget.toml's `ours` and `pi0-like` runs.
//!
//! `cargo run --release -p experiments --example budget_curve -- OUT.png NAME=RUN_DIR...`

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use vlia_eval::figures::{CurveLine, CurvePanel, learning_curves};

/// (step, ID success rate, ID median closest approach in cm) of every report in
/// `<run>/curves/`.
fn points(run: &Path) -> Result<Vec<(usize, f64, f64)>, String> {
    let dir = run.join("curves");
    let mut out = Vec::new();
    let entries = std::fs::read_dir(&dir)
        .map_err(|e| format!("{}: {e} (run `vlia curves` first)", dir.display()))?;
    for entry in entries {
        let path = entry.map_err(|e| e.to_string())?.path();
        if path.extension().is_none_or(|e| e != "json") {
            continue;
        }
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let id = value["report"]["closed_loop"]
            .as_array()
            .and_then(|splits| splits.iter().find(|s| s["split"] == "id"))
            .ok_or_else(|| format!("{}: no ID split in the report", path.display()))?;
        match (
            value["step"].as_u64(),
            id["success"]["rate"].as_f64(),
            id["median_closest_approach_cm"].as_f64(),
        ) {
            (Some(step), Some(rate), Some(cm)) => out.push((step as usize, rate, cm)),
            _ => return Err(format!("{}: not a `vlia curves` report", path.display())),
        }
    }
    out.sort_by_key(|p| p.0);
    Ok(out)
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((out, runs)) = args.split_first().filter(|(_, runs)| !runs.is_empty()) else {
        return Err("usage: budget_curve OUT.png NAME=RUN_DIR...".into());
    };
    let colours = [
        RGBColor(30, 110, 200),
        RGBColor(220, 90, 30),
        RGBColor(40, 160, 70),
    ];
    let mut success = Vec::new();
    let mut approach = Vec::new();
    for (k, run) in runs.iter().enumerate() {
        let (name, dir) = run
            .split_once('=')
            .ok_or_else(|| format!("`{run}`: give NAME=RUN_DIR"))?;
        let points = points(&PathBuf::from(dir))?;
        let colour = colours[k % colours.len()];
        success.push(CurveLine {
            name: name.to_string(),
            colour,
            points: points.iter().map(|&(s, r, _)| (s, 100.0 * r)).collect(),
        });
        approach.push(CurveLine {
            name: name.to_string(),
            colour,
            points: points.iter().map(|&(s, _, cm)| (s, cm)).collect(),
        });
        for (step, rate, cm) in points {
            println!("{name}\t{step}\t{:.0}%\t{cm:.1} cm", 100.0 * rate);
        }
    }
    learning_curves(
        &[
            CurvePanel {
                title: "ID success against post-training steps".into(),
                y_desc: "ID success (%)".into(),
                lines: success,
            },
            CurvePanel {
                title: "ID median closest approach (grasp < 3 cm)".into(),
                y_desc: "cm".into(),
                lines: approach,
            },
        ],
        Path::new(out),
    )
    .map_err(|e| e.to_string())?;
    println!("written: {out}");
    Ok(())
}
