//! gym-aloha's transfer-cube task end to end, on a simulator nobody here wrote: scripted
//! demonstrations written by the real `lerobot` package, `vlia train` on them with the
//! shipped config (a few steps, a small camera), `vlia serve`, and episodes run against
//! it with openpi-client (experiments/scripts/gym_aloha/). The render-free simulation the
//! scripts use is checked against gym-aloha's own environment step for step. The full
//! benchmark is a command in docs/gym-aloha.md, not a test.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

fn scripts() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/gym_aloha")
}

fn run(python: &Path, script: &str, args: &[&str]) -> Output {
    Command::new(python)
        .arg(scripts().join(script))
        .args(args)
        .output()
        .unwrap()
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_simulation_without_rendering_is_gym_alohas_own() {
    let out = run(&common::gym_aloha_python(), "test_sim.py", &[]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("succeeds at step"), "{log}");
    assert!(log.contains("refused by name"), "{log}");
}

#[test]
fn demonstrations_train_serve_and_evaluate() {
    let dir = common::fresh_dir("gym-aloha");
    let dataset = dir.join("transfer_cube_scripted");
    let dataset_arg = dataset.to_str().unwrap();
    let demos = ["--episodes", "1", "--height", "48", "--width", "64"];
    let lerobot = common::lerobot_gym_aloha_python();
    let out = run(
        &lerobot,
        "make_demos.py",
        &[&[dataset_arg][..], &demos].concat(),
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    let summary = json(&dir.join("transfer_cube_scripted.demos.json"));
    assert_eq!(summary["episodes"], 1, "{summary}");
    let attempts = summary["attempts"].as_u64().unwrap();
    let rate = summary["scripted_success_rate"].as_f64().unwrap();
    assert!((rate - 1.0 / attempts as f64).abs() < 1e-12, "{summary}");
    let info = json(&dataset.join("meta/info.json"));
    assert_eq!(info["codebase_version"], "v3.0", "{info}");
    assert_eq!(info["total_frames"], 300, "{info}");
    assert_eq!(
        info["features"]["observation.images.top"]["shape"],
        serde_json::json!([48, 64, 3]),
        "{info}"
    );
    // An existing dataset is kept unless --force.
    let again = run(
        &lerobot,
        "make_demos.py",
        &[&[dataset_arg][..], &demos].concat(),
    );
    assert!(!again.status.success());
    assert!(text(&again).contains("--force"), "{}", text(&again));
    assert!(dataset.join("meta/info.json").is_file());

    // The shipped config, pointed at this dataset, for a few steps of a small model.
    let shipped =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/gym_aloha_transfer_cube.toml");
    let mut doc: toml_edit::DocumentMut =
        std::fs::read_to_string(shipped).unwrap().parse().unwrap();
    doc["run"]["output_dir"] = toml_edit::value(dir.join("runs").to_str().unwrap());
    doc["data"]["sources"]["robot"]["path"] = toml_edit::value(dataset_arg);
    doc["model"]["image_size"] = toml_edit::value(32);
    for (key, value) in [
        ("steps", 4),
        ("batch_size", 4),
        ("warmup_steps", 1),
        ("checkpoint_every", 4),
        ("keep_every", 4),
    ] {
        doc["train"][key] = toml_edit::value(value);
    }
    let config = dir.join("gym_aloha.toml");
    std::fs::write(&config, doc.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(["train", "--config", config.to_str().unwrap()])
        .output()
        .unwrap();
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("GazeWorld: not generated"), "{log}");
    let checkpoint = dir.join("runs/gym-aloha-transfer-cube/checkpoints/step_0000004.safetensors");
    assert!(checkpoint.is_file(), "{log}");

    // One episode through `vlia serve` (started and stopped by the runner), with a video.
    let eval = dir.join("eval");
    let python = common::gym_aloha_python();
    let evaluate = |extra: &[&str]| {
        let args = [
            "--checkpoint",
            checkpoint.to_str().unwrap(),
            "--vlia",
            env!("CARGO_BIN_EXE_vlia"),
            "--episodes",
            "1",
            "--videos",
            "1",
            "--height",
            "48",
            "--width",
            "64",
            "--out",
            eval.to_str().unwrap(),
        ];
        run(&python, "evaluate.py", &[&args[..], extra].concat())
    };
    let out = evaluate(&[]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    let results = json(&eval.join("results.json"));
    assert_eq!(results["episodes"], 1, "{results}");
    assert_eq!(results["seeds"], serde_json::json!([100000, 100000]));
    let episode = &results["episodes_detail"][0];
    let success = episode["success"].as_bool().unwrap();
    assert_eq!(results["successes"], u64::from(success), "{results}");
    let steps = episode["steps"].as_u64().unwrap();
    // Without a success the episode runs to gym-aloha's limit; queries every 10 steps.
    assert!(success || steps == 300, "{results}");
    assert_eq!(episode["queries"], steps.div_ceil(10), "{results}");
    let wilson = results["wilson_95"].as_array().unwrap();
    assert!(wilson[0].as_f64().unwrap() <= results["success_rate"].as_f64().unwrap());
    let outcome = if success { "success" } else { "failure" };
    let video = eval.join(format!("episode_100000_{outcome}.mp4"));
    assert!(video.metadata().unwrap().len() > 1000, "{log}");
    assert!(log.contains("successes"), "{log}");

    // A replan longer than the served chunk is refused by name.
    let out = evaluate(&["--replan", "26"]);
    assert!(!out.status.success());
    assert!(text(&out).contains("chunk of 25 actions"), "{}", text(&out));
}

#[test]
fn the_runner_refuses_ambiguous_or_missing_policies() {
    let python = common::gym_aloha_python();
    let out = run(&python, "evaluate.py", &["--out", "/tmp/unused"]);
    assert!(!out.status.success());
    assert!(
        text(&out).contains("exactly one of --port"),
        "{}",
        text(&out)
    );
    let out = run(
        &python,
        "evaluate.py",
        &[
            "--checkpoint",
            "/nonexistent.safetensors",
            "--out",
            "/tmp/unused",
        ],
    );
    assert!(!out.status.success());
    assert!(text(&out).contains("no such file"), "{}", text(&out));
}
