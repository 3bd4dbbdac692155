//! Real robot data end to end, on a dataset nobody here wrote the writer for: the real
//! `lerobot` package writes a LeRobot v3.0 dataset with three 480x640 video cameras and
//! 14-D ALOHA state and action, no gaze (tests/write_aloha_dataset.py). `vlia train`
//! fine-tunes the shipped three-camera config on it with no GazeWorld, its statistics
//! from the dataset's `meta/stats.json`; `vlia serve` answers openpi-client's ALOHA
//! request; the human HDF5 clips + robot dataset 1:1 config trains where the HDF5 reader
//! is built. Bad input names the camera or key.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

mod common;

/// The lerobot-written dataset, made once per test process (in a static, so it outlasts
/// every test).
fn dataset() -> &'static Path {
    static DATASET: OnceLock<(common::ScratchDir, PathBuf)> = OnceLock::new();
    let (_, path) = DATASET.get_or_init(|| {
        let dir = common::fresh_dir("robot-dataset");
        let path = dir.join("aloha_three_cameras");
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/write_aloha_dataset.py");
        let out = Command::new(common::lerobot_python())
            .arg(script)
            .arg(&path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "lerobot could not write the dataset:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (dir, path)
    });
    path
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A shipped config with its dataset paths pointed at this test's files and its runs
/// written under `dir`, then `edit`ed.
fn config(dir: &Path, shipped: &str, edit: impl FnOnce(&mut toml_edit::DocumentMut)) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("experiments/configs").join(shipped)).unwrap();
    let text = text
        .replace("datasets/aloha_three_cameras", dataset().to_str().unwrap())
        .replace(
            "\"vlia-data/tests/fixtures",
            &format!("\"{}/vlia-data/tests/fixtures", repo().display()),
        );
    let mut doc: toml_edit::DocumentMut = text.parse().unwrap();
    doc["run"]["output_dir"] = toml_edit::value(dir.join("runs").to_str().unwrap());
    edit(&mut doc);
    let path = dir.join(shipped);
    std::fs::write(&path, doc.to_string()).unwrap();
    path
}

fn vlia(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(args)
        .output()
        .unwrap()
}

fn train(config: &Path) -> Output {
    vlia(&["train", "--config", config.to_str().unwrap()])
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The run's statistics of ALOHA's 14 action means.
fn action_means(run: &Path) -> Vec<f64> {
    let stats = json(&run.join("norm_stats.json"));
    stats["embodiments"]["aloha"]["action"]["mean"]
        .as_array()
        .unwrap()[..14]
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn three_cameras_at_480x640_train_and_serve_to_the_openpi_client() {
    let dir = common::fresh_dir("robot-e2e");
    let out = train(&config(&dir, "aloha_three_cameras.toml", |_| {}));
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("GazeWorld: not generated"), "{log}");
    let run = dir.join("runs/aloha-three-cameras");
    let checkpoint = run.join("checkpoints/step_0000008.safetensors");
    assert!(checkpoint.is_file());

    // The statistics are the dataset's own (stats.json, every frame), not recomputed.
    let stats = json(&dataset().join("meta/stats.json"));
    let want: Vec<f64> = stats["action"]["mean"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (got, want) in action_means(&run).iter().zip(&want) {
        assert!((got - want).abs() < 1e-6, "{got} vs stats.json {want}");
    }

    let served = common::serve(&checkpoint);
    common::openpi_client_check(
        &served,
        "openpi_client_aloha.py",
        "openpi-client ALOHA check passed",
    );
}

/// Fine-tuning from a checkpoint keeps its statistics with "from_checkpoint" and
/// recomputes them (every 4th frame, so they differ from the base's stats.json) by
/// default.
#[test]
fn fine_tuning_keeps_the_base_statistics_or_recomputes_them() {
    let dir = common::fresh_dir("robot-norm-stats");
    assert!(
        train(&config(&dir, "aloha_three_cameras.toml", |_| {}))
            .status
            .success()
    );
    let base = dir.join("runs/aloha-three-cameras");
    let checkpoint = base.join("checkpoints/step_0000008.safetensors");
    for (name, choice) in [("kept", "from_checkpoint"), ("recomputed", "recompute")] {
        let path = config(&dir, "aloha_three_cameras.toml", |doc| {
            doc["run"]["name"] = toml_edit::value(name);
            doc["data"]["norm_stats"] = toml_edit::value(choice);
            doc["train"]["init_from"] = toml_edit::value(checkpoint.to_str().unwrap());
        });
        let out = train(&path);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let (got, base) = (
            action_means(&dir.join("runs").join(name)),
            action_means(&base),
        );
        let same = got.iter().zip(&base).all(|(a, b)| a == b);
        assert_eq!(
            same,
            choice == "from_checkpoint",
            "{choice}: {got:?} vs {base:?}"
        );
    }
}

/// The paper's post-training mixture from recorded data: human HDF5 clips (one camera)
/// and the three-camera robot dataset, 1:1.
#[test]
fn human_hdf5_clips_and_the_robot_dataset_train_one_to_one() {
    let dir = common::fresh_dir("robot-hdf5");
    let out = train(&config(&dir, "human_hdf5_plus_robot.toml", |_| {}));
    let log = String::from_utf8_lossy(&out.stderr);
    if vlia_data::gazevla_hdf5::READER_BUILT {
        assert!(out.status.success(), "{log}");
        assert!(log.contains("GazeVLA HDF5 clips"), "{log}");
        assert!(
            dir.join("runs/human-hdf5-plus-robot/checkpoints/step_0000008.safetensors")
                .is_file()
        );
    } else {
        assert!(!out.status.success());
        assert!(log.contains("`hdf5` cargo feature"), "{log}");
    }
}

#[test]
fn bad_cameras_and_statistics_are_named() {
    let dir = common::fresh_dir("robot-bad");
    let refused = |name: &str, edit: &dyn Fn(&mut toml_edit::DocumentMut), wanted: &[&str]| {
        let path = config(&dir, "aloha_three_cameras.toml", |doc| {
            doc["run"]["name"] = toml_edit::value(name);
            edit(doc);
        });
        let out = train(&path);
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name} trained:\n{log}");
        for w in wanted {
            assert!(log.contains(w), "{name}: `{w}` missing from:\n{log}");
        }
        assert!(
            !dir.join("runs").join(name).join("checkpoints").exists(),
            "{name} wrote checkpoints"
        );
    };
    // A camera feature the dataset lacks.
    refused(
        "absent-camera",
        &|doc| {
            doc["data"]["sources"]["robot"]["cameras"]["cam_right_wrist"] =
                toml_edit::value("observation.images.cam_low");
        },
        &["observation.images.cam_low", "the dataset has"],
    );
    // A dataset camera the model does not take.
    refused(
        "unknown-camera",
        &|doc| {
            doc["data"]["sources"]["robot"]["cameras"]["cam_low"] =
                toml_edit::value("observation.images.cam_high");
        },
        &["cameras.cam_low", "model.cameras"],
    );
    // The model's cameras without the gaze camera.
    refused(
        "no-gaze-camera",
        &|doc| {
            let mut cameras = toml_edit::Array::new();
            cameras.push("cam_left_wrist");
            doc["model"]["cameras"] = toml_edit::value(cameras);
        },
        &["model.cameras", "gaze camera `cam_high`"],
    );
    // A stats.json without the action feature's statistics.
    let stats = dir.join("stats.json");
    let mut partial = json(&dataset().join("meta/stats.json"));
    partial.as_object_mut().unwrap().remove("action");
    std::fs::write(&stats, partial.to_string()).unwrap();
    refused(
        "stats-without-action",
        &|doc| doc["data"]["norm_stats"] = toml_edit::value(stats.to_str().unwrap()),
        &["stats.json", "no statistics of `action`"],
    );
    // A stats.json of absolute actions for a run that learns deltas.
    refused(
        "stats-with-deltas",
        &|doc| doc["data"]["delta_actions"] = toml_edit::value(true),
        &["absolute actions", "data.delta_actions"],
    );
    // "from_checkpoint" without a checkpoint.
    refused(
        "stats-without-checkpoint",
        &|doc| doc["data"]["norm_stats"] = toml_edit::value("from_checkpoint"),
        &["data.norm_stats", "train.init_from"],
    );
}
