//! Bad input through the `vlia` binary, one class at a time, as a user meets it: every
//! case must exit with status 1 (an error, never a panic's 101 or a signal) and a
//! message that names the file, key, tensor or parameter to fix.
//!
//! (Here rather than in `tests/`: only this package's tests can run its binary.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The `[model.size]` keys of a micro model.
const MICRO_MODEL_SIZE: &str = include_str!("fixtures/micro_model_size.toml");

/// A micro model and world: training and evaluation take a second or two.
fn micro_config(out: &Path, name: &str, extra: &str) -> String {
    format!(
        r#"
[run]
name = "{name}"
seed = 5
output_dir = "{}"

[model]
preset = "tiny"
horizon = 8

[model.size]
{MICRO_MODEL_SIZE}

[train]
steps = 4
batch_size = 2
warmup_steps = 1
ema_decay = 0.9
checkpoint_every = 2

[eval]
trials_id = 1
trials_ood = 1
held_out_clips = 1
counterfactual_scenes = 1

[world]
image_size = 16
human_on_task_clips = 1
human_wild_clips = 1
robot_demos = 1
{extra}
"#,
        out.display()
    )
}

struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("vlia-bad-input-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    fn write(&self, name: &str, content: impl AsRef<[u8]>) -> PathBuf {
        let path = self.0.join(name);
        std::fs::write(&path, content).unwrap();
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn vlia(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(args)
        .output()
        .expect("the vlia binary runs")
}

/// Asserts a clean refusal: exit status 1 and every one of `names` in the message.
fn refused(out: &Output, names: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(1),
        "expected a clean error (exit 1), got {:?}:\n{stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "a panic:\n{stderr}");
    for name in names {
        assert!(
            stderr.contains(name),
            "the message does not name `{name}`:\n{stderr}"
        );
    }
    stderr
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Trains the micro config for `steps` and returns (config path, checkpoint path).
fn trained(dir: &Scratch, name: &str, steps: usize) -> (PathBuf, PathBuf) {
    let config = dir.write(&format!("{name}.toml"), micro_config(&dir.0, name, ""));
    let out = vlia(&[
        "train",
        "--config",
        s(&config),
        "--stop-after",
        &steps.to_string(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let checkpoint = dir
        .0
        .join(format!("{name}/checkpoints/step_{steps:07}.safetensors"));
    assert!(checkpoint.exists());
    (config, checkpoint)
}

/// The header JSON of a safetensors file and the offset where its data starts.
fn header(bytes: &[u8]) -> (serde_json::Map<String, serde_json::Value>, usize) {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let json: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    (json.as_object().unwrap().clone(), 8 + n)
}

/// Writes `bytes` back with a new header and the same data.
fn with_header(bytes: &[u8], json: &serde_json::Map<String, serde_json::Value>) -> Vec<u8> {
    let (_, data_start) = header(bytes);
    let mut text = serde_json::to_vec(json).unwrap();
    while !text.len().is_multiple_of(8) {
        text.push(b' ');
    }
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[data_start..]);
    out
}

#[test]
fn config_files_missing_unparsable_misspelt_or_invalid() {
    let dir = Scratch::new("config");
    let missing = dir.0.join("nope.toml");
    for command in ["check-config", "train"] {
        let args: Vec<&str> = if command == "train" {
            vec!["train", "--config", s(&missing)]
        } else {
            vec!["check-config", s(&missing)]
        };
        refused(&vlia(&args), &["nope.toml"]);
    }
    let syntax = dir.write("syntax.toml", "[model\npreset = 'tiny'\n");
    refused(&vlia(&["check-config", s(&syntax)]), &["syntax.toml:1"]);
    let typo = dir.write(
        "typo.toml",
        micro_config(&dir.0, "typo", "").replace("batch_size = 2", "batchsize = 2"),
    );
    refused(
        &vlia(&["train", "--config", s(&typo)]),
        &["typo.toml", "batchsize", "batch_size"],
    );
    let wrong_type = dir.write(
        "type.toml",
        micro_config(&dir.0, "type", "").replace("batch_size = 2", "batch_size = \"two\""),
    );
    refused(
        &vlia(&["train", "--config", s(&wrong_type)]),
        &["type.toml", "batch_size"],
    );
    // check-config and train refuse the same invalid configs with the same first problem.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/invalid");
    let mut checked = 0;
    for entry in std::fs::read_dir(&root).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let check = refused(&vlia(&["check-config", s(&path)]), &[]);
        let train = refused(&vlia(&["train", "--config", s(&path)]), &[]);
        let first = check.lines().next().unwrap();
        assert!(
            train.contains(first),
            "{}: check-config says\n{check}\ntrain says\n{train}",
            path.display()
        );
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} invalid configs found");
}

#[test]
fn ablation_files_without_variants_with_duplicates_or_an_unknown_preset() {
    let dir = Scratch::new("ablation");
    refused(
        &vlia(&["ablate", "--config", s(&dir.0.join("none.toml"))]),
        &["none.toml"],
    );
    let head = "[ablation]\nname = \"a\"\ndefault_preset = \"quick\"\noutput_dir = \"runs\"\n[base.run]\nseed = 0\n[presets.quick]\n";
    let empty = dir.write("empty.toml", format!("{head}variants = []\n"));
    refused(
        &vlia(&["ablate", "--config", s(&empty)]),
        &["empty.toml", "variants"],
    );
    let twice = dir.write(
        "twice.toml",
        format!("{head}[[variants]]\nname = \"ours\"\npretrain = false\n[[variants]]\nname = \"Ours\"\npretrain = false\n"),
    );
    refused(
        &vlia(&["ablate", "--config", s(&twice)]),
        &["twice.toml", "Ours"],
    );
    let one = dir.write(
        "one.toml",
        format!("{head}[[variants]]\nname = \"ours\"\npretrain = false\n"),
    );
    refused(
        &vlia(&["ablate", "--config", s(&one), "--preset", "huge"]),
        &["huge", "quick"],
    );
}

#[test]
fn damaged_or_mismatched_checkpoints() {
    let dir = Scratch::new("checkpoint");
    let (config, checkpoint) = trained(&dir, "ckpt", 2);
    let bytes = std::fs::read(&checkpoint).unwrap();
    let eval = |path: &Path, config: &Path| {
        vlia(&["eval", "--checkpoint", s(path), "--config", s(config)])
    };

    refused(
        &eval(&dir.0.join("absent.safetensors"), &config),
        &["absent.safetensors"],
    );
    let garbage = dir.write("garbage.safetensors", b"definitely not a checkpoint");
    refused(
        &eval(&garbage, &config),
        &["garbage.safetensors", "safetensors"],
    );
    let truncated = dir.write("truncated.safetensors", &bytes[..bytes.len() / 2]);
    refused(&eval(&truncated, &config), &["truncated.safetensors"]);

    // A NaN in one weight: named, with its index.
    let (json, data_start) = header(&bytes);
    let name = "model.expert.action_out.weight";
    let start = json[name]["data_offsets"][0].as_u64().unwrap() as usize;
    let mut nan = bytes.clone();
    nan[data_start + start..data_start + start + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let nan = dir.write("nan.safetensors", nan);
    refused(
        &eval(&nan, &config),
        &["nan.safetensors", "expert.action_out.weight", "not finite"],
    );

    // A config that changes what the weights mean: both values named.
    let quantile = dir.write(
        "quantile.toml",
        micro_config(&dir.0, "ckpt", "\n[data]\nnormalization = \"quantile\"\n"),
    );
    refused(
        &eval(&checkpoint, &quantile),
        &["normalization", "z_score", "quantile"],
    );
}

#[test]
fn resume_from_a_mis_shaped_optimiser_moment_names_the_parameter() {
    let dir = Scratch::new("resume");
    let (config, checkpoint) = trained(&dir, "resume", 2);
    let bytes = std::fs::read(&checkpoint).unwrap();
    let (mut json, _) = header(&bytes);
    // A moment of a 2-D weight, transposed: same bytes, wrong shape.
    let key = json
        .iter()
        .find(|(k, v)| {
            k.starts_with("optim.")
                && v["shape"]
                    .as_array()
                    .is_some_and(|s| s.len() == 2 && s[0] != s[1])
        })
        .map(|(k, _)| k.clone())
        .expect("a 2-D optimiser moment");
    let shape = json[&key]["shape"].as_array().unwrap().clone();
    json[&key]["shape"] = serde_json::json!([shape[1], shape[0]]);
    std::fs::write(&checkpoint, with_header(&bytes, &json)).unwrap();
    let stderr = refused(
        &vlia(&["train", "--config", s(&config), "--resume"]),
        &["step_0000002.safetensors"],
    );
    assert!(
        stderr.contains("has shape") && stderr.contains("of parameter `"),
        "{stderr}"
    );
}

#[test]
fn a_locked_run_folder_and_an_impossible_batch() {
    let dir = Scratch::new("lock");
    let long = dir.write(
        "long.toml",
        micro_config(&dir.0, "long", "")
            .replace("steps = 4", "steps = 1000000")
            .replace("checkpoint_every = 2", "checkpoint_every = 100000"),
    );
    let mut first = Command::new(env!("CARGO_BIN_EXE_vlia"))
        .args(["train", "--config", s(&long)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the first training holds the lock (its metrics file appears).
    let metrics = dir.0.join("long/metrics.jsonl");
    for _ in 0..600 {
        if metrics.exists() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(metrics.exists(), "the first training did not start");
    let second = vlia(&["train", "--config", s(&long), "--resume"]);
    first.kill().unwrap();
    let _ = first.wait();
    refused(&second, &["long", &first.id().to_string()]);

    let huge = dir.write(
        "huge.toml",
        micro_config(&dir.0, "huge", "").replace("batch_size = 2", "batch_size = 100000000"),
    );
    refused(
        &vlia(&["train", "--config", s(&huge)]),
        &["train.batch_size", "GiB", "at most"],
    );
}

#[test]
fn hf_logits_with_a_missing_folder_or_bad_inputs() {
    let dir = Scratch::new("hf");
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../vlia-backbones/fixtures/tiny_paligemma");
    let out = dir.0.join("logits.safetensors");
    refused(
        &vlia(&[
            "hf-logits",
            "--checkpoint",
            s(&dir.0.join("nowhere")),
            "--inputs",
            s(&fixture.join("inputs.safetensors")),
            "--out",
            s(&out),
        ]),
        &["nowhere"],
    );
    // A valid safetensors file with no tensors at all.
    let empty = dir.write(
        "inputs.safetensors",
        b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ",
    );
    refused(
        &vlia(&[
            "hf-logits",
            "--checkpoint",
            s(&fixture),
            "--inputs",
            s(&empty),
            "--out",
            s(&out),
        ]),
        &["pixel_values"],
    );
    assert!(!out.exists(), "no output may be written on error");
}

/// What `train` refuses before its first step, `check-config` refuses too, with the same
/// key: the two run one set of checks.
#[test]
fn check_config_refuses_what_train_refuses() {
    let dir = Scratch::new("parity");
    let nowhere = dir.0.join("nowhere");
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "dataset",
            micro_config(&dir.0, "dataset", "")
                + &format!(
                    "\n[data.sources.robot]\npath = \"{}\"\nembodiment = \"aloha\"\n",
                    nowhere.display()
                ),
            vec!["data.sources.robot", "nowhere"],
        ),
        (
            "init-from",
            micro_config(&dir.0, "init-from", "").replace(
                "[train]\n",
                &format!("[train]\ninit_from = \"{}\"\n", nowhere.display()),
            ),
            vec!["train.init_from", "nowhere"],
        ),
        (
            "init-vlm-from",
            micro_config(&dir.0, "init-vlm-from", "").replace(
                "[train]\n",
                &format!("[train]\ninit_vlm_from = \"{}\"\n", nowhere.display()),
            ),
            vec!["train.init_vlm_from", "nowhere"],
        ),
        (
            "batch",
            micro_config(&dir.0, "batch", "").replace("batch_size = 2", "batch_size = 100000000"),
            vec!["train.batch_size", "GiB", "at most"],
        ),
        (
            "lora-rank",
            micro_config(
                &dir.0,
                "lora-rank",
                "\n[train.lora]\nrank = 1000000000\ntargets = [\"decoder_attention\"]\n",
            ),
            vec!["lora.rank", "4096"],
        ),
        (
            "wild-clips",
            micro_config(&dir.0, "wild-clips", "")
                .replace("human_wild_clips = 1", "human_wild_clips = 100000000"),
            vec!["human_wild_clips", "100000000"],
        ),
        (
            "euler-steps",
            micro_config(&dir.0, "euler-steps", "")
                .replace("horizon = 8\n", "horizon = 8\neuler_steps = 1000000000\n"),
            vec!["euler_steps", "1000"],
        ),
        (
            "dataset-fps",
            micro_config(&dir.0, "dataset-fps", "")
                + &format!(
                    "\n[data.sources.robot]\npath = \"{}\"\nembodiment = \"aloha\"\nimage_key = \"observation.images.head\"\n",
                    Path::new(env!("CARGO_MANIFEST_DIR"))
                        .join("../vlia-data/tests/fixtures/lerobot/images_v30")
                        .display()
                ),
            vec!["data.sources.robot", "25 frames per second", "data.fps"],
        ),
        (
            "world-fps",
            micro_config(&dir.0, "world-fps", "\n[data]\nfps = 25\n"),
            vec!["data.fps", "GazeWorld"],
        ),
        (
            "lora-warm-up",
            micro_config(
                &dir.0,
                "lora-warm-up",
                "\n[train.lora]\nrank = 2\ntargets = [\"decoder_attention\"]\nfully_trained = [\"intention\"]\n",
            )
            .replace("[train]\n", "[train]\nfrozen_backbone_steps = 1\n"),
            vec!["frozen_backbone_steps", "expert"],
        ),
        (
            "shared-normalization-zero-pad",
            micro_config(&dir.0, "shared-normalization-zero-pad", "")
                .replace("[train]\n", "[data]\nshared_normalization = true\n\n[train]\n"),
            vec!["data.shared_normalization", "aligned"],
        ),
        (
            "devices-without-burn",
            micro_config(&dir.0, "devices-without-burn", "")
                + "\n[train.distributed]\nengine = \"threads\"\ndevices = [0, 1]\n",
            vec!["distributed.devices", "engine = \"burn\""],
        ),
    ];
    for (name, text, names) in cases {
        let config = dir.write(&format!("{name}.toml"), text);
        refused(&vlia(&["check-config", s(&config)]), &names);
        refused(&vlia(&["train", "--config", s(&config)]), &names);
    }
}

/// Burn's collectives need the CUDA backend: a build without it says how to get it, and
/// writes nothing.
#[cfg(not(feature = "cuda"))]
#[test]
fn the_burn_engine_without_the_cuda_backend() {
    let dir = Scratch::new("burn-engine");
    let config = dir.write(
        "burn.toml",
        micro_config(&dir.0, "burn", "") + "\n[train.distributed]\nengine = \"burn\"\n",
    );
    refused(
        &vlia(&["train", "--config", s(&config)]),
        &["engine = \"burn\"", "--features cuda"],
    );
    refused(
        &vlia(&["train", "--config", s(&config), "--device", "cuda"]),
        &["cuda"],
    );
    assert!(
        !dir.0.join("burn").exists(),
        "a refused run wrote its folder"
    );
}

/// Outputs must be regular files or absent, never an input, and an existing file is
/// replaced only with `--force`.
#[test]
fn writers_refuse_special_files_inputs_and_existing_outputs() {
    let dir = Scratch::new("writers");
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../vlia-backbones/fixtures/tiny_paligemma");
    let checkpoint = dir.0.join("hf");
    std::fs::create_dir_all(&checkpoint).unwrap();
    for file in ["config.json", "model.safetensors"] {
        std::fs::copy(fixture.join(file), checkpoint.join(file)).unwrap();
    }
    let inputs = fixture.join("inputs.safetensors");
    let logits = |out: &Path, force: bool| {
        let mut args = vec![
            "hf-logits",
            "--checkpoint",
            s(&checkpoint),
            "--inputs",
            s(&inputs),
            "--out",
            s(out),
        ];
        if force {
            args.push("--force");
        }
        vlia(&args)
    };
    refused(
        &logits(Path::new("/dev/null"), true),
        &["/dev/null", "special file"],
    );
    let weights = checkpoint.join("model.safetensors");
    let before = std::fs::read(&weights).unwrap();
    refused(&logits(&weights, true), &["--out", "input"]);
    assert_eq!(
        std::fs::read(&weights).unwrap(),
        before,
        "the checkpoint changed"
    );
    let existing = dir.write("old.safetensors", "keep me");
    refused(&logits(&existing, false), &["--out", "--force"]);
    assert_eq!(std::fs::read(&existing).unwrap(), b"keep me");
    let out = logits(&existing, true);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_ne!(std::fs::read(&existing).unwrap(), b"keep me");

    let (_, trained) = trained(&dir, "merged", 2);
    refused(
        &vlia(&[
            "export",
            "--checkpoint",
            s(&trained),
            "--merge-lora",
            "--out",
            s(&dir.0.join("weights.toml")),
        ]),
        &["--out", ".safetensors"],
    );
    refused(
        &vlia(&[
            "export",
            "--checkpoint",
            s(&trained),
            "--out",
            s(&dir.0.join("weights.safetensors")),
        ]),
        &["--merge-lora", "--eval-weights"],
    );
    refused(
        &vlia(&[
            "gen",
            "--config",
            s(&dir.0.join("merged.toml")),
            "--out",
            "/dev/null",
        ]),
        &["/dev/null", "special file"],
    );
}

/// A checkpoint trained with EMA but stripped of its EMA weights is refused, not
/// evaluated on the raw weights.
#[test]
fn a_checkpoint_stripped_of_its_ema_is_refused() {
    let dir = Scratch::new("ema");
    let (config, checkpoint) = trained(&dir, "ema", 2);
    let bytes = std::fs::read(&checkpoint).unwrap();
    let (json, data_start) = header(&bytes);
    // The remaining tensors' bytes, packed again (safetensors wants no gaps).
    let mut kept = serde_json::Map::new();
    let mut data = Vec::new();
    for (key, value) in json {
        if key.starts_with("ema.") {
            continue;
        }
        let mut value = value;
        if let Some(offsets) = value.get("data_offsets").cloned() {
            let [begin, end] = [0, 1].map(|i| offsets[i].as_u64().unwrap() as usize);
            let start = data.len();
            data.extend_from_slice(&bytes[data_start + begin..data_start + end]);
            value["data_offsets"] = serde_json::json!([start, data.len()]);
        }
        kept.insert(key, value);
    }
    assert!(
        data.len() < bytes.len() - data_start,
        "no EMA tensors to strip"
    );
    let mut packed = with_header(&bytes[..data_start], &kept);
    packed.extend_from_slice(&data);
    let stripped = dir.write("stripped.safetensors", packed);
    refused(
        &vlia(&["eval", "--checkpoint", s(&stripped), "--config", s(&config)]),
        &["stripped.safetensors", "ema"],
    );
}
