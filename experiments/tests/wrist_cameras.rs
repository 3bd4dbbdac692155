//! GazeWorld's wrist cameras through the binary: a model with three cameras trains on
//! human clips (head camera only, wrist blocks masked) and robot demonstrations (all
//! three rendered), then acts in closed loop from rendered wrist views; a config whose
//! world renders cameras the model does not take, or whose model takes cameras no source
//! has, is refused before any work.

use std::path::Path;
use std::process::{Command, Output};

mod common;

const MICRO_MODEL_SIZE: &str = include_str!("fixtures/micro_model_size.toml");

fn config(dir: &Path, model_cameras: &str, world_cameras: &str) -> String {
    format!(
        r#"
[run]
name = "wrist"
output_dir = "{}"
[model]
preset = "tiny"
horizon = 8
{model_cameras}
[model.size]
{MICRO_MODEL_SIZE}
[train]
pretrain_steps = 2
steps = 4
batch_size = 4
warmup_steps = 1
checkpoint_every = 6
[eval]
trials_id = 1
trials_ood = 1
held_out_clips = 1
counterfactual_scenes = 1
[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 2
robot_demos = 2
{world_cameras}
"#,
        dir.join("runs").display()
    )
}

fn vlia(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(args)
        .output()
        .unwrap()
}

const THREE: &str = r#"cameras = ["cam_high", "cam_left_wrist", "cam_right_wrist"]"#;
const WRISTS: &str = r#"cameras = ["cam_left_wrist", "cam_right_wrist"]"#;

#[test]
fn a_three_camera_model_trains_and_acts_on_rendered_wrist_views() {
    let dir = common::fresh_dir("wrist");
    let path = dir.join("wrist.toml");
    std::fs::write(&path, config(&dir, THREE, WRISTS)).unwrap();
    let path = path.to_str().unwrap();
    let out = vlia(&["train", "--config", path]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let checkpoint = dir.join("runs/wrist/checkpoints/step_0000006.safetensors");
    let out = vlia(&[
        "eval",
        "--config",
        path,
        "--checkpoint",
        checkpoint.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("runs/wrist/eval/eval.json")).unwrap(),
    )
    .unwrap();
    let splits = report["closed_loop"].as_array().unwrap();
    assert!(!splits.is_empty(), "{report}");
    for split in splits {
        assert_eq!(split["success"]["trials"], 1, "{split}");
        assert!(split["mean_steps"].as_f64().unwrap() > 0.0, "{split}");
    }
}

#[test]
fn cameras_without_a_source_or_a_taker_are_refused() {
    let dir = common::fresh_dir("wrist-bad");
    for (name, model, world, wanted) in [
        ("untaken", "", WRISTS, "world.cameras"),
        (
            "unsourced",
            THREE,
            "",
            "no source has camera `cam_left_wrist`",
        ),
    ] {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, config(&dir, model, world)).unwrap();
        let out = vlia(&["check-config", path.to_str().unwrap()]);
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name} passed:\n{said}");
        assert!(
            said.contains(wanted),
            "{name}: `{wanted}` missing from:\n{said}"
        );
    }
}
