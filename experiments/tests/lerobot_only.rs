//! A run on a LeRobot dataset alone (`experiments/configs/lerobot_robot.toml`, on the ALOHA
//! fixture the real `lerobot` package wrote): no GazeWorld world, one embodiment, a word
//! vocabulary from the dataset's tasks; the checkpoint then loads and acts on its own.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use vlia_core::sample_source::SampleSource;
use vlia_core::{Observation, data_sources::DatasetSourceConfig};
use vlia_data::lerobot::LeRobotSource;
use vlia_train::TrainedPolicy;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shipped config with its dataset path made absolute and its runs under `out`.
fn shipped_config(out: &Path) -> String {
    let text =
        std::fs::read_to_string(repo().join("experiments/configs/lerobot_robot.toml")).unwrap();
    let fixture = repo().join("vlia-data/tests/fixtures/lerobot/images_v30");
    assert!(text.contains("path = \"vlia-data/tests/fixtures/lerobot/images_v30\""));
    text.replace(
        "path = \"vlia-data/tests/fixtures/lerobot/images_v30\"",
        &format!("path = \"{}\"", fixture.display()),
    )
    .replace(
        "[run]\n",
        &format!("[run]\noutput_dir = \"{}\"\n", out.display()),
    )
}

#[test]
fn a_lerobot_only_config_trains_without_a_world_and_its_checkpoint_acts() {
    let dir = common::fresh_dir("lerobot-only");
    let config = dir.join("lerobot_robot.toml");
    std::fs::write(&config, shipped_config(&dir.join("runs"))).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(["train", "--config", config.to_str().unwrap()])
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "training failed:\n{log}");
    assert!(
        log.contains("GazeWorld: not generated"),
        "the run generated a world:\n{log}"
    );

    let run = dir.join("runs/lerobot-robot");
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let losses: Vec<f64> = metrics
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["loss"]
                .as_f64()
                .unwrap()
        })
        .collect();
    assert_eq!(losses.len(), 8, "{metrics}");
    assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");

    // The checkpoint alone: its config carries the tasks' words.
    let checkpoint = run.join("checkpoints/step_0000008.safetensors");
    let device = burn::prelude::Device::flex();
    let trained = TrainedPolicy::load(&checkpoint, &device).unwrap();
    let vocabulary = trained.setup.config.model.vocabulary.clone().unwrap();
    for word in ["pick", "the", "red", "cube", "blue", "ball"] {
        assert!(
            vocabulary.iter().any(|w| w == word),
            "{word} not in {vocabulary:?}"
        );
    }
    assert_eq!(trained.setup.robot.name(), "aloha");

    let mut dataset = LeRobotSource::open(
        &DatasetSourceConfig {
            image_key: "observation.images.head".into(),
            ..DatasetSourceConfig::new(
                repo().join("vlia-data/tests/fixtures/lerobot/images_v30"),
                "aloha",
            )
        },
        trained.setup.robot.clone(),
    )
    .unwrap();
    let sample = dataset.sample(0, 0, 8).unwrap();
    let output = trained
        .infer(&Observation {
            image: sample.image.clone(),
            views: Default::default(),
            instruction: sample.instruction.clone(),
            embodiment: "aloha".into(),
            state: trained
                .setup
                .robot
                .from_unified(&sample.state, None)
                .unwrap(),
            intention: None,
        })
        .unwrap();
    assert_eq!(output.actions.len(), 8);
    assert!(output.actions.iter().all(|a| a.len() == 14));
    assert!(output.actions.iter().flatten().all(|v| v.is_finite()));
}
