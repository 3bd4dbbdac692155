//! Success against training steps on gym-aloha: every `results.json` that
//! experiments/scripts/gym_aloha/evaluate.py wrote under the folders given (one per
//! checkpoint, each naming its step), one line per policy: the share of episodes that
//! succeed and the share that lift the cube (gym-aloha's reward 2). Drew
//! docs/gym_aloha_curve.png.
//!
//! `cargo run --release -p experiments --example gym_aloha_curve -- OUT.png NAME=EVAL_DIR...`

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use vlia_eval::figures::{CurveLine, CurvePanel, learning_curves};

/// One evaluated checkpoint: (step, successes, episodes lifting the cube, episodes).
fn points(dir: &Path) -> Result<Vec<(usize, u64, u64, u64)>, String> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for entry in entries {
        let path = entry
            .map_err(|e| e.to_string())?
            .path()
            .join("results.json");
        if !path.is_file() {
            continue;
        }
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        match (
            value["step"].as_u64(),
            value["successes"].as_u64(),
            value["episodes_reaching_reward"]["2"].as_u64(),
            value["episodes"].as_u64(),
        ) {
            (Some(step), Some(successes), Some(lifted), Some(n)) if n > 0 => {
                out.push((step as usize, successes, lifted, n))
            }
            _ => {
                return Err(format!(
                    "{}: not an evaluation of a `vlia train` checkpoint (step, successes, reward levels)",
                    path.display()
                ));
            }
        }
    }
    if out.is_empty() {
        return Err(format!(
            "{}: no <folder>/results.json (run evaluate.py --out {}/<step> per checkpoint)",
            dir.display(),
            dir.display()
        ));
    }
    out.sort_by_key(|p| p.0);
    Ok(out)
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((out, runs)) = args.split_first().filter(|(_, runs)| !runs.is_empty()) else {
        return Err("usage: gym_aloha_curve OUT.png NAME=EVAL_DIR...".into());
    };
    let colours = [
        RGBColor(30, 110, 200),
        RGBColor(220, 90, 30),
        RGBColor(40, 160, 70),
    ];
    let (mut success, mut lifted) = (Vec::new(), Vec::new());
    for (k, run) in runs.iter().enumerate() {
        let (name, dir) = run
            .split_once('=')
            .ok_or_else(|| format!("`{run}`: give NAME=EVAL_DIR"))?;
        let points = points(&PathBuf::from(dir))?;
        let colour = colours[k % colours.len()];
        let share = |count: u64, n: u64| 100.0 * count as f64 / n as f64;
        success.push(CurveLine {
            name: name.to_string(),
            colour,
            points: points
                .iter()
                .map(|&(s, w, _, n)| (s, share(w, n)))
                .collect(),
        });
        lifted.push(CurveLine {
            name: name.to_string(),
            colour,
            points: points
                .iter()
                .map(|&(s, _, l, n)| (s, share(l, n)))
                .collect(),
        });
        for (step, wins, lifts, n) in points {
            println!("{name}\t{step}\t{wins}/{n} succeed\t{lifts}/{n} lift the cube");
        }
    }
    learning_curves(
        &[
            CurvePanel {
                title: "transfer-cube success against training steps".into(),
                y_desc: "success (%)".into(),
                lines: success,
            },
            CurvePanel {
                title: "episodes that lift the cube (reward >= 2)".into(),
                y_desc: "lifted (%)".into(),
                lines: lifted,
            },
        ],
        Path::new(out),
    )
    .map_err(|e| e.to_string())?;
    println!("written: {out}");
    Ok(())
}
