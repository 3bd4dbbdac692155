//! End-to-end tests of the `vlia` binary as a user runs it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn vlia(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("the vlia binary runs")
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("experiments/ has a parent")
        .to_path_buf()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn help_lists_the_commands() {
    let out = vlia(&["--help"]);
    assert!(out.status.success());
    let help = text(&out.stdout);
    assert!(
        help.contains("embodiments") && help.contains("check-config"),
        "{help}"
    );
}

#[test]
fn embodiments_lists_every_builtin() {
    let out = vlia(&["embodiments", "--joints"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let listing = text(&out.stdout);
    for (name, dim) in [
        ("aloha", "14"),
        ("av_aloha", "21"),
        ("human_hands", "48"),
        ("unitree_g1", "26"),
    ] {
        let line = listing
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name} missing:\n{listing}"));
        assert!(line.split_whitespace().nth(1) == Some(dim), "{line}");
    }
    assert!(listing.contains("left_wrist_angle"));
}

#[test]
fn good_configs_pass() {
    let mut configs = vec!["experiments/configs/example.toml".to_string()];
    for entry in std::fs::read_dir(workspace_root().join("experiments/configs/probes")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        configs.push(format!("experiments/configs/probes/{name}"));
    }
    assert!(configs.len() >= 3, "{configs:?}");
    for config in &configs {
        let out = vlia(&["check-config", config]);
        assert!(out.status.success(), "{config}: {}", text(&out.stderr));
        assert!(text(&out.stdout).contains(": ok"));
    }
}

#[test]
fn bad_configs_fail_naming_key_and_line() {
    let cases = [
        (
            "misspelt_key.toml",
            vec![
                "misspelt_key.toml:5:1: `model.horizn`",
                "did you mean `horizon`?",
            ],
        ),
        (
            "zero_horizon.toml",
            vec![
                ":5:1: `model.horizon`: must be at least 1",
                ":9:1: `train.warmup_steps`",
                "2 problems",
            ],
        ),
        (
            "unknown_embodiment.toml",
            vec![
                ":8:1: `embodiments[1].name`: unknown embodiment `alhoa`",
                "did you mean `aloha`?",
                ":12:1: `embodiments[2].layout`",
            ],
        ),
        (
            "image_not_multiple_of_patch.toml",
            vec!["image size 17 is not a multiple of the patch size 8"],
        ),
        (
            "no_robot_demos.toml",
            vec![":9:1: `world.robot_demos`", "data.human_fraction = 1.0"],
        ),
        (
            "dataset_embodiment_not_listed.toml",
            vec![
                ":7:1: `data.sources.robot.embodiment`",
                "not in [[embodiments]]",
            ],
        ),
        (
            "grounding_without_intention.toml",
            vec!["`train.grounding_steps`", "set train.grounding_steps = 0"],
        ),
        (
            "grounding_floor_above_peak.toml",
            vec![
                "`train.grounding_min_learning_rate`",
                "must be in [0, train.learning_rate = 0.001], got 0.01",
                "`train.grounding_batch_size`",
                "must be at least 1, got 0",
            ],
        ),
    ];
    for (file, expected) in cases {
        let path = format!("experiments/configs/invalid/{file}");
        let out = vlia(&["check-config", &path]);
        assert!(!out.status.success(), "{file} should fail");
        let err = text(&out.stderr);
        for e in expected {
            assert!(err.contains(e), "{file}: expected `{e}` in:\n{err}");
        }
    }
    // Every shipped invalid config fails.
    for entry in std::fs::read_dir(workspace_root().join("experiments/configs/invalid")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            assert!(
                !vlia(&["check-config", path.to_str().unwrap()])
                    .status
                    .success(),
                "{}",
                path.display()
            );
        }
    }
}

#[test]
fn missing_file_is_a_clear_error() {
    let out = vlia(&["check-config", "does/not/exist.toml"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("does/not/exist.toml: cannot read the file"));
}

#[test]
fn gen_writes_a_preview_and_samples_that_read_back() {
    let dir = std::env::temp_dir().join(format!("vlia-gen-test-{}", std::process::id()));
    let preview = dir.join("preview.png");
    let samples = dir.join("samples.safetensors");
    let out = vlia(&[
        "gen",
        "--config",
        "experiments/configs/gen_small.toml",
        "--preview",
        preview.to_str().unwrap(),
        "--out",
        samples.to_str().unwrap(),
        "--stride",
        "5",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("6 on-task + 6 wild human clips") && stdout.contains("3 robot demos"),
        "{stdout}"
    );
    let png = std::fs::read(&preview).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let read = vlia_core::sample_store::read_samples(&samples).unwrap();
    let written: usize = stdout
        .lines()
        .find_map(|l| l.strip_suffix(&format!(" samples written to {}", samples.display())))
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert_eq!(read.len(), written);
    assert!(read.iter().any(|s| s.embodiment == "aloha") && read.iter().any(|s| s.gaze.valid));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn hf_logits_reproduces_the_transformers_fixture() {
    let fixture = workspace_root().join("vlia-backbones/fixtures/tiny_paligemma");
    let out_path =
        std::env::temp_dir().join(format!("vlia-hf-logits-{}.safetensors", std::process::id()));
    let out = vlia(&[
        "hf-logits",
        "--checkpoint",
        fixture.to_str().unwrap(),
        "--inputs",
        fixture.join("inputs.safetensors").to_str().unwrap(),
        "--out",
        out_path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let read = |path: &Path| -> Vec<f32> {
        let bytes = std::fs::read(path).unwrap();
        let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        file.tensor("logits")
            .unwrap()
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let (got, expected) = (read(&out_path), read(&fixture.join("logits.safetensors")));
    assert_eq!(got.len(), expected.len());
    assert!(got.iter().zip(&expected).all(|(a, b)| (a - b).abs() < 1e-4));
    std::fs::remove_file(&out_path).unwrap();
    // A missing checkpoint is an error naming the file.
    let out = vlia(&[
        "hf-logits",
        "--checkpoint",
        "nowhere",
        "--inputs",
        "x",
        "--out",
        "y",
    ]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("x:"), "{}", text(&out.stderr));
}

/// Runs `vlia` in `dir` (so relative `runs/` outputs land there).
fn vlia_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the vlia binary runs")
}

/// `vlia eval` of `checkpoint` with `config`, run in `dir`.
fn eval_in(dir: &Path, config: &str, checkpoint: &Path) -> Output {
    let checkpoint = checkpoint.to_str().unwrap();
    vlia_in(
        dir,
        &["eval", "--config", config, "--checkpoint", checkpoint],
    )
}

#[test]
fn train_then_eval_the_smoke_config() {
    let dir = std::env::temp_dir().join(format!("vlia-cli-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = workspace_root().join("experiments/configs/smoke.toml");
    let config = config.to_str().unwrap();

    let out = vlia_in(&dir, &["train", "--config", config, "--stop-after", "25"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let run = dir.join("runs/smoke");
    assert!(run.join("checkpoints/step_0000025.safetensors").exists());
    // Training again into the same folder without --resume refuses and loses nothing.
    let out = vlia_in(&dir, &["train", "--config", config]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("--resume"),
        "{}",
        text(&out.stderr)
    );
    let out = vlia_in(&dir, &["train", "--config", config, "--resume"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let lines = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 40);
    assert!(run.join("loss_curve.png").exists());

    let out = eval_in(
        &dir,
        config,
        &run.join("checkpoints/step_0000040.safetensors"),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let report = text(&out.stdout);
    for needle in [
        "gaze error",
        "fingertip",
        "| id |",
        "| lighting |",
        "Intention transfer",
        "Counterfactual",
    ] {
        assert!(report.contains(needle), "no `{needle}` in\n{report}");
    }
    assert!(run.join("eval/eval.json").exists() && run.join("eval/predictions.png").exists());

    // A file that is not a checkpoint is a clear error.
    let out = vlia_in(&dir, &["eval", "--config", config, "--checkpoint", config]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("not a safetensors file"),
        "{}",
        text(&out.stderr)
    );

    // Learning curves over the kept checkpoints (the end of pre-training and the last),
    // then again: the reports are reused, so the table is identical.
    let curves = |dir: &Path| {
        let out = vlia_in(dir, &["curves", "--config", config]);
        assert!(out.status.success(), "{}", text(&out.stderr));
        (text(&out.stdout), text(&out.stderr))
    };
    let (first, log) = curves(&dir);
    assert_eq!(log.matches("evaluating step").count(), 2, "{log}");
    let rows: Vec<&str> = first
        .lines()
        .filter(|l| l.starts_with("| 20 |") || l.starts_with("| 40 |"))
        .collect();
    assert_eq!(rows.len(), 2, "{first}");
    assert!(run.join("learning_curves.png").exists());
    assert!(run.join("curves/step_0000040.json").exists());
    let (second, log) = curves(&dir);
    assert_eq!(log.matches("evaluating step").count(), 0, "{log}");
    assert_eq!(first, second);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A checkpoint trained on human data alone (the ablation's shared pre-training) has no
/// robot statistics: `vlia eval` reports its offline human metrics and says why the robot
/// evaluations did not run, instead of failing after computing them.
#[test]
fn eval_of_a_pretraining_checkpoint_gives_the_human_metrics() {
    let dir = std::env::temp_dir().join(format!("vlia-cli-pretrain-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let smoke = std::fs::read_to_string(workspace_root().join("experiments/configs/smoke.toml"))
        .unwrap()
        .replace("name = \"smoke\"", "name = \"smoke-pretrain\"")
        .replace("\nsteps = 20", "\nsteps = 0")
        .replace("pretrain_steps = 20", "pretrain_steps = 10")
        .replace("robot_demos = 3", "robot_demos = 0");
    assert!(
        smoke.contains("\nsteps = 0"),
        "the smoke config changed shape"
    );
    let config = dir.join("pretrain.toml");
    std::fs::write(&config, smoke).unwrap();
    let config = config.to_str().unwrap();
    let out = vlia_in(&dir, &["train", "--config", config]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let run = dir.join("runs/smoke-pretrain");
    let out = eval_in(
        &dir,
        config,
        &run.join("checkpoints/step_0000010.safetensors"),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let report = text(&out.stdout);
    assert!(report.contains("| intention |"), "{report}");
    assert!(report.contains("not run"), "{report}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("eval/eval.json")).unwrap()).unwrap();
    assert!(json["offline"]["fingertip_error_cm"].as_f64().unwrap() > 0.0);
    assert_eq!(json["closed_loop"].as_array().unwrap().len(), 0);
    assert!(json["counterfactual"].is_null());
    let reason = json["robot_skipped"].as_str().unwrap();
    assert!(reason.contains("`aloha`"), "{reason}");
    let _ = std::fs::remove_dir_all(&dir);
}
