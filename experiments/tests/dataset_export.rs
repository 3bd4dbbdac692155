//! `vlia dataset export` end to end: GazeWorld written as LeRobot v3.0 datasets reads back
//! frame for frame, the real `lerobot` package loads them, and `vlia train` on them
//! learns as it does on GazeWorld rendered on the fly.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use vlia_core::data_sources::DatasetSourceConfig;
use vlia_core::sample_source::SampleSource;
use vlia_core::{Embodiment, LayoutKind, parse_config};
use vlia_data::lerobot::LeRobotSource;
use vlia_sim::world::GazeWorld;
use vlia_train::config::ExperimentConfig;

/// A smoke-sized run: 2 + 3 + 2 demonstrations, 8 + 8 steps.
fn config_text(name: &str, out: &Path, sources: &str) -> String {
    format!(
        r#"
[run]
name = "{name}"
output_dir = "{}"

[model]
preset = "tiny"
horizon = 8

[train]
pretrain_steps = 8
steps = 8
batch_size = 4
learning_rate = 1e-3
warmup_steps = 2
frozen_backbone_steps = 2
checkpoint_every = 8

[world]
human_on_task_clips = 2
human_wild_clips = 3
robot_demos = 2
{sources}
"#,
        out.display()
    )
}

fn vlia(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(args)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "vlia {args:?} failed: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// Writes the config and exports its world; returns (config, export folder, `[data.sources]`
/// tables as printed by the export).
fn export(dir: &Path) -> (ExperimentConfig, PathBuf, String) {
    let registry = vlia_embodiments::builtin_registry();
    let text = config_text("onthefly", &dir.join("runs"), "");
    let path = dir.join("onthefly.toml");
    std::fs::write(&path, &text).unwrap();
    let out = dir.join("export");
    let printed = vlia(&[
        "dataset",
        "export",
        "--config",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let sources = printed[printed
        .find("[data.sources")
        .expect("the export prints the tables")..]
        .to_string();
    (
        parse_config(&text, "onthefly.toml", &registry).unwrap(),
        out,
        sources,
    )
}

fn build(name: &str, layout: LayoutKind) -> Arc<dyn Embodiment> {
    vlia_embodiments::builtin_registry()
        .build(name, layout)
        .unwrap()
}

fn open(root: PathBuf, embodiment: &str, gaze: bool) -> LeRobotSource {
    let config = DatasetSourceConfig {
        gaze_key: gaze.then(|| "left_eye".into()),
        ..DatasetSourceConfig::new(root, embodiment)
    };
    LeRobotSource::open(&config, build(embodiment, LayoutKind::ZeroPad)).unwrap()
}

/// The exported datasets equal GazeWorld's sources frame for frame: images, states,
/// action chunks (past the end too), instructions, hands and intention frames exactly;
/// gaze points within 1e-4 px (the [-1, 1] convention's f32 rounding) where valid.
#[test]
fn an_exported_world_reads_back_frame_for_frame() {
    let dir = common::fresh_dir("export-round-trip");
    let (config, out, _) = export(&dir);
    let world = GazeWorld::generate(&config.world, |_, _| {}).unwrap();
    let mut world_sources =
        world.into_sources(build(vlia_embodiments::aloha::NAME, LayoutKind::ZeroPad));
    let hands = vlia_embodiments::human_hands::NAME;
    let pairs: [(&mut dyn SampleSource, LeRobotSource); 3] = [
        (
            world_sources.pretrain_human.as_mut(),
            open(out.join("human_wild"), hands, true),
        ),
        (
            world_sources.posttrain_human.as_mut(),
            open(out.join("human_on_task"), hands, true),
        ),
        (
            world_sources.robot.as_mut(),
            open(out.join("robot"), vlia_embodiments::aloha::NAME, false),
        ),
    ];
    let mut frames = 0;
    let mut intention_frames = 0;
    for (world, mut read) in pairs {
        assert_eq!(
            world.episode_lengths(),
            read.episode_lengths(),
            "{}",
            read.describe()
        );
        for (episode, &length) in world.episode_lengths().iter().enumerate() {
            for frame in 0..length {
                let (a, b) = (
                    world.sample(episode, frame, 8).unwrap(),
                    read.sample(episode, frame, 8).unwrap(),
                );
                let at = format!("{} episode {episode} frame {frame}", read.describe());
                assert_eq!(a.image, b.image, "{at}: image");
                assert_eq!(a.instruction, b.instruction, "{at}");
                assert_eq!(a.embodiment, b.embodiment, "{at}");
                assert_eq!(a.state, b.state, "{at}: state");
                assert_eq!(a.actions, b.actions, "{at}: actions");
                assert_eq!(a.action_mask, b.action_mask, "{at}");
                assert_eq!(a.hand_masks, b.hand_masks, "{at}: hands");
                assert_eq!(a.gaze.valid, b.gaze.valid, "{at}: gaze validity");
                if a.gaze.valid {
                    assert!(
                        a.gaze.point.distance(b.gaze.point) < 1e-4,
                        "{at}: {:?} vs {:?}",
                        a.gaze,
                        b.gaze
                    );
                }
                let intention = world.is_intention_frame(episode, frame);
                assert_eq!(intention, read.is_intention_frame(episode, frame), "{at}");
                intention_frames += usize::from(intention);
                frames += 1;
            }
        }
    }
    assert!(
        frames > 500 && intention_frames > 20,
        "{frames} frames, {intention_frames} intention frames"
    );
}

/// lerobot's `LeRobotDataset(repo_id, root=DIR)` loads each exported dataset offline and
/// gives back the values VLIA wrote: state, action, gaze, task, image, padding flags.
#[test]
fn the_lerobot_package_loads_the_export() {
    let dir = common::fresh_dir("export-lerobot");
    let (_, out, _) = export(&dir);
    let python = common::lerobot_python();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/lerobot_load_check.py");
    let hands = vlia_embodiments::human_hands::NAME;
    for (folder, embodiment, gaze) in [
        ("human_on_task", hands, true),
        ("robot", vlia_embodiments::aloha::NAME, false),
    ] {
        let root = out.join(folder);
        let output = Command::new(&python)
            .arg(&script)
            .arg(&root)
            .env("HF_HUB_OFFLINE", "1")
            .env("HF_DATASETS_CACHE", dir.join("hf-cache"))
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "lerobot could not load {}: {}",
            root.display(),
            String::from_utf8_lossy(&output.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        let mut source = open(root.clone(), embodiment, gaze);
        assert_eq!(
            report["len"],
            source.episode_lengths().iter().sum::<usize>()
        );
        assert_eq!(report["episodes"], source.episode_lengths().len());
        for item in report["items"].as_array().unwrap() {
            let (episode, frame) = (
                item["episode"].as_u64().unwrap() as usize,
                item["frame"].as_u64().unwrap() as usize,
            );
            let s = source.sample(episode, frame, 16).unwrap();
            let at = format!("{folder} episode {episode} frame {frame}");
            let floats = |v: &serde_json::Value| -> Vec<f32> {
                v.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap() as f32)
                    .collect()
            };
            let dim = floats(&item["state"]).len();
            assert_eq!(floats(&item["state"]), s.state[..dim], "{at}: state");
            let chunk = item["action"].as_array().unwrap();
            for (k, a) in chunk.iter().enumerate() {
                assert_eq!(floats(a), s.actions[k][..dim], "{at}: action {k}");
            }
            let length = source.episode_lengths()[episode];
            let pads: Vec<bool> = (0..16).map(|k| frame + k >= length).collect();
            let got: Vec<bool> = item["action_is_pad"]
                .as_array()
                .unwrap()
                .iter()
                .map(|b| b.as_bool().unwrap())
                .collect();
            assert_eq!(got, pads, "{at}: action_is_pad");
            assert_eq!(s.action_is_pad, pads, "{at}: VLIA's padding flags");
            assert_eq!(item["task"], s.instruction.as_str(), "{at}");
            // The image: float CHW in [0, 1], summed as bytes.
            let bytes: u64 = s.image.data().iter().map(|&b| u64::from(b)).sum();
            assert_eq!(
                item["image_byte_sum"].as_u64().unwrap(),
                bytes,
                "{at}: image"
            );
            if gaze {
                let valid = item["gaze_valid"].as_bool().unwrap();
                assert_eq!(valid, s.gaze.valid, "{at}");
                if valid {
                    let size = s.image.size();
                    let want = s.gaze.point.to_centered(size);
                    let eye = floats(&item["left_eye"]);
                    assert!(
                        (eye[0] - want[0]).abs() < 1e-6 && (eye[1] - want[1]).abs() < 1e-6,
                        "{at}: {eye:?} vs {want:?}"
                    );
                }
            }
        }
    }
}

fn losses(run: &Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["loss"].as_f64())
        .collect()
}

/// `vlia train` with every role read from the export follows the same losses as the
/// same config on GazeWorld rendered on the fly: the samples are the same but for the
/// gaze's f32 rounding in [-1, 1].
#[test]
fn training_on_the_export_follows_gazeworld() {
    let dir = common::fresh_dir("export-train");
    let (_, out, sources) = export(&dir);
    let runs = dir.join("runs");
    common::train(&dir, "onthefly", &config_text("onthefly", &runs, ""));
    // A run on datasets alone builds its words from their tasks unless told: give it
    // GazeWorld's vocabulary, so both runs tokenise the instructions alike.
    let words: Vec<String> = vlia_sim::language::vocabulary()
        .iter()
        .map(|w| format!("{w:?}"))
        .collect();
    let fromdisk = config_text("fromdisk", &runs, &sources).replace(
        "horizon = 8\n",
        &format!("horizon = 8\nvocabulary = [{}]\n", words.join(", ")),
    );
    common::train(&dir, "fromdisk", &fromdisk);
    let (a, b) = (
        losses(&runs.join("onthefly")),
        losses(&runs.join("fromdisk")),
    );
    assert_eq!(a.len(), 16);
    assert_eq!(a.len(), b.len());
    for (step, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-3 * x.abs(),
            "step {step}: loss {x} on the fly, {y} from disk"
        );
    }
    assert!(out.join("robot/meta/info.json").is_file());
}

/// `vlia train` pre-trains on the GazeVLA authors' HDF5 clips (vlia-data's fixture: two
/// 16x16 clips) named in `[data.sources]`, the other roles from GazeWorld.
#[test]
fn training_reads_gazevla_hdf5_clips() {
    let dir = common::fresh_dir("hdf5-train");
    let clips =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../vlia-data/tests/fixtures/gazevla/clips");
    let sources = format!(
        "image_size = 16\n\n[data.sources.pretrain_human]\nformat = \"gazevla_hdf5\"\npath = \"{}\"\nembodiment = \"human_hands\"\n",
        clips.display()
    );
    let runs = dir.join("runs");
    if !vlia_data::gazevla_hdf5::READER_BUILT {
        // A build without the `hdf5` feature refuses the config before any training.
        let path = dir.join("hdf5.toml");
        std::fs::write(&path, config_text("hdf5", &runs, &sources)).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_vlia"))
            .args(["train", "--config", path.to_str().unwrap()])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains("data.sources.pretrain_human"), "{stderr}");
        assert!(stderr.contains("`hdf5` cargo feature"), "{stderr}");
        assert!(!runs.join("hdf5/metrics.jsonl").exists());
        return;
    }
    common::train(&dir, "hdf5", &config_text("hdf5", &runs, &sources));
    let l = losses(&runs.join("hdf5"));
    assert_eq!(l.len(), 16);
    assert!(l.iter().all(|v| v.is_finite()), "{l:?}");
}

/// `vlia dataset info` on a dataset written by lerobot and on GazeVLA HDF5 clips (the
/// vlia-data fixtures), with preview sheets.
#[test]
fn dataset_info_describes_lerobot_and_hdf5_data() {
    let dir = common::fresh_dir("dataset-info");
    let fixtures = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../vlia-data/tests/fixtures");
    for (path, expected) in [
        (
            fixtures.join("lerobot/images_v30"),
            vec![
                "LeRobot v3.0",
                "episodes  2",
                "frames    8",
                "left_eye",
                "8 of 8 frames valid",
                "pick the blue ball",
            ],
        ),
        (
            fixtures.join("gazevla/clips"),
            vec![
                "GazeVLA HDF5 clips",
                "clips     2",
                "frames    18",
                "right in 14",
                "12 of 18 frames valid",
                "put the spoon in the bowl",
            ],
        ),
    ]
    .into_iter()
    // Without the `hdf5` feature, the clips are refused by name (checked below).
    .filter(|(path, _)| vlia_data::gazevla_hdf5::READER_BUILT || !path.ends_with("gazevla/clips"))
    {
        let preview = dir.join("preview.png");
        let _ = std::fs::remove_file(&preview);
        let out = vlia(&[
            "dataset",
            "info",
            path.to_str().unwrap(),
            "--preview",
            preview.to_str().unwrap(),
        ]);
        for e in expected {
            assert!(out.contains(e), "`{e}` missing from:\n{out}");
        }
        let png = std::fs::read(&preview).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{}", preview.display());
    }
    if !vlia_data::gazevla_hdf5::READER_BUILT {
        let clips = fixtures.join("gazevla/clips");
        let out = Command::new(env!("CARGO_BIN_EXE_vlia"))
            .args(["dataset", "info", clips.to_str().unwrap()])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains("`hdf5` cargo feature"), "{stderr}");
    }
}

/// An export never mixes with another or with what a killed one left: a second export to
/// a folder being written is refused, a stale `<out>.partial` is cleared by the rerun,
/// and an existing export is replaced only with `--force`.
#[test]
fn exports_are_locked_staged_and_replaced_only_with_force() {
    let dir = common::fresh_dir("export-lock");
    let config = dir.join("smoke.toml");
    std::fs::write(&config, config_text("smoke", &dir.join("runs"), "")).unwrap();
    let out = dir.join("export");
    let export = |extra: &[&str]| {
        let mut args = vec![
            "dataset",
            "export",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        Command::new(env!("CARGO_BIN_EXE_vlia"))
            .args(&args)
            .output()
            .unwrap()
    };
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();

    // Another export holds the lock.
    let held = vlia_core::file_lock::FileLock::acquire(&dir.join("export.lock")).unwrap();
    let refused = export(&[]);
    assert_eq!(refused.status.code(), Some(1), "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("another export"),
        "{}",
        stderr(&refused)
    );
    assert!(!out.exists());
    drop(held);

    // A killed export's staging folder, half written.
    let staging = dir.join("export.partial");
    std::fs::create_dir_all(staging.join("robot/meta")).unwrap();
    std::fs::write(staging.join("robot/meta/info.json"), "{ torn").unwrap();
    let first = export(&[]);
    assert!(first.status.success(), "{}", stderr(&first));
    assert!(!staging.exists(), "the staging folder is left behind");
    let robot = out.join("robot/meta/info.json");
    let written = std::fs::read(&robot).unwrap();
    assert!(serde_json::from_slice::<serde_json::Value>(&written).is_ok());

    let again = export(&[]);
    assert_eq!(again.status.code(), Some(1), "{}", stderr(&again));
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
    let forced = export(&["--force"]);
    assert!(forced.status.success(), "{}", stderr(&forced));
    assert_eq!(
        std::fs::read(&robot).unwrap(),
        written,
        "the same world, exported again"
    );
    let left: Vec<_> = std::fs::read_dir(&*dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("export.") && n != "export.lock")
        .collect();
    assert!(left.is_empty(), "left beside the export: {left:?}");
}

/// `vlia dataset view` writes one episode as a Rerun recording: every frame of the
/// camera, the recorded gaze, state and action per dimension and the task (read back
/// with Rerun's decoder); a missing episode is named. Without the `rerun` feature the
/// command says how to build it and writes nothing.
#[test]
fn dataset_view_records_an_episode() {
    let dir = common::fresh_dir("dataset-view");
    let (_, out, _) = export(&dir);
    let human = out.join("human_on_task");
    let recording = dir.join("episode.rrd");
    let run = |episode: &str| {
        Command::new(env!("CARGO_BIN_EXE_vlia"))
            .args([
                "dataset",
                "view",
                human.to_str().unwrap(),
                "--episode",
                episode,
            ])
            .args(["--out", recording.to_str().unwrap()])
            .output()
            .unwrap()
    };
    if !cfg!(feature = "rerun") {
        let result = run("0");
        assert!(!result.status.success());
        let err = String::from_utf8_lossy(&result.stderr);
        assert!(err.contains("--features rerun"), "{err}");
        assert!(!recording.exists());
        return;
    }
    let not_a_dataset = Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(["dataset", "view", out.to_str().unwrap(), "--out"])
        .arg(dir.join("not.rrd"))
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&not_a_dataset.stderr).contains("not a LeRobot dataset"),
        "{}",
        String::from_utf8_lossy(&not_a_dataset.stderr)
    );
    let result = run("9");
    assert!(!result.status.success());
    assert!(
        String::from_utf8_lossy(&result.stderr).contains("--episode 9"),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let result = run("1");
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    #[cfg(feature = "rerun")]
    {
        let dataset = vlia_data::lerobot::LeRobotDataset::open(&human).unwrap();
        let frames = dataset.episodes[1].length;
        let summary = vlia_eval::recording::summary(&recording).unwrap();
        let rows = |entity: &str| summary.entities.get(entity).copied().unwrap_or(0);
        let camera = "/camera/observation.images.head";
        assert_eq!(rows(camera), frames, "{:?}", summary.entities.keys());
        assert_eq!(rows(&format!("{camera}/gaze/recorded")), frames);
        assert_eq!(rows("/task"), 1);
        let state = summary
            .entities
            .keys()
            .filter(|k| k.starts_with("/state/"))
            .count();
        let action = summary
            .entities
            .keys()
            .filter(|k| k.starts_with("/action/"))
            .count();
        assert_eq!((state, action), (48, 48), "the 48-D hand layout");
        assert_eq!(summary.steps, (0..frames as i64).collect());
    }
    // An existing recording is replaced only with --force.
    let again = run("1");
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}
