//! End-to-end tests of the `vlia` binary as a user runs it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vlia_backbones::hf_import::canonical_key;
use vlia_backbones::safetensors_checkpoint::SafetensorsCheckpoint;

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
        // A probe that starts from another run's checkpoint checks only once that run
        // exists: until then it is refused like `train` refuses it, naming the key.
        let text_of = std::fs::read_to_string(workspace_root().join(config)).unwrap();
        let base = text_of.lines().find_map(|l| {
            l.strip_prefix("init_from = \"")
                .and_then(|rest| rest.strip_suffix('"'))
        });
        match base {
            Some(base) if !workspace_root().join(base).exists() => {
                assert_eq!(
                    out.status.code(),
                    Some(1),
                    "{config}: {}",
                    text(&out.stderr)
                );
                assert!(
                    text(&out.stderr).contains("train.init_from"),
                    "{config}: {}",
                    text(&out.stderr)
                );
            }
            _ => {
                assert!(out.status.success(), "{config}: {}", text(&out.stderr));
                assert!(text(&out.stdout).contains(": ok"));
            }
        }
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
        (
            "posttrain_wild_share_without_wild_clips.toml",
            vec![
                ":12:1: `world.human_wild_clips`",
                "or data.posttrain_wild_share = 0.0",
            ],
        ),
        (
            "human_only_posttraining_without_action_weight.toml",
            vec![
                ":10:1: `train.posttrain_human_action_weight`",
                "Raise the weight, or lower data.human_fraction",
            ],
        ),
        (
            "init_from_and_init_vlm_from.toml",
            vec![":7:1: `train.init_vlm_from`", "not both"],
        ),
        (
            "intention_point_without_intention.toml",
            vec![":7:1: `model.intention_point`", "intention_point = false"],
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
    let expected = fixture.join("logits.safetensors");
    let run = |tolerance: &str| {
        vlia(&[
            "hf-logits",
            "--checkpoint",
            fixture.to_str().unwrap(),
            "--inputs",
            fixture.join("inputs.safetensors").to_str().unwrap(),
            "--out",
            out_path.to_str().unwrap(),
            "--expect",
            expected.to_str().unwrap(),
            "--tolerance",
            tolerance,
            "--force",
        ])
    };
    let out = run("1e-4");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("max |difference| to"),
        "{}",
        text(&out.stdout)
    );
    // The same logits against a tolerance below their rounding: a failure that says so.
    let strict = run("1e-12");
    assert!(!strict.status.success());
    assert!(
        text(&strict.stderr).contains("more than the tolerance"),
        "{}",
        text(&strict.stderr)
    );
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
fn a_paligemma_folder_of_other_sizes_is_refused_before_training() {
    // The tiny HF fixture is a real PaliGemma folder, but not of the `tiny` preset's sizes:
    // `vlia train` must name the differences and write nothing.
    let dir = common::fresh_dir("cli-init-vlm");
    let smoke =
        std::fs::read_to_string(workspace_root().join("experiments/configs/smoke.toml")).unwrap();
    let fixture = workspace_root().join("vlia-backbones/fixtures/tiny_paligemma_sharded_bf16");
    let config = smoke.replace(
        "[train]\n",
        &format!("[train]\ninit_vlm_from = {:?}\n", fixture.to_str().unwrap()),
    );
    assert_ne!(config, smoke);
    std::fs::write(dir.join("init_vlm.toml"), config).unwrap();
    let out = vlia_in(&dir, &["train", "--config", "init_vlm.toml"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("train.init_vlm_from"), "{err}");
    assert!(err.contains("decoder.width: 48 vs 64"), "{err}");
    assert!(
        !dir.join("runs/smoke/checkpoints/step_0000010.safetensors")
            .exists()
    );
}

/// The f32 values of tensor `name` of a safetensors file.
fn tensor_values(file: &SafetensorsCheckpoint, name: &str) -> Vec<f32> {
    file.read_f32(name)
        .unwrap_or_else(|| panic!("no tensor `{name}` in {}", file.path().display()))
        .unwrap()
        .try_to_vec::<f32>()
        .unwrap()
}

/// The values of the tensor a Hugging Face folder stores under the canonical name
/// `canonical`, whichever key layout it uses.
fn paligemma_values(folder: &SafetensorsCheckpoint, canonical: &str) -> Vec<f32> {
    let name = folder
        .names()
        .find(|n| canonical_key(n) == canonical)
        .unwrap_or_else(|| panic!("the folder has no `{canonical}`"));
    tensor_values(folder, name)
}

/// Checks, bit for bit, that the Linear weight `name` of a VLIA checkpoint (Burn's
/// `[in, out]`) is `torch_weight` (PyTorch's `[out, in]`).
fn assert_same_linear(trained: &SafetensorsCheckpoint, name: &str, torch_weight: &[f32]) {
    let ours = tensor_values(trained, name);
    let shape = trained.shape(name).unwrap().to_vec();
    let (d_in, d_out) = (shape[0], shape[1]);
    assert_eq!(ours.len(), torch_weight.len(), "{name}");
    for i in 0..d_in {
        for o in 0..d_out {
            assert_eq!(ours[i * d_out + o], torch_weight[o * d_in + i], "{name}");
        }
    }
}

#[test]
fn training_starts_from_a_paligemma_folder_with_its_tokenizer() {
    // A random PaliGemma of the `tiny` preset's sizes, in bf16 shards as transformers
    // writes them, with the Gemma-type tokenizer it was made for
    // (vlia-backbones/fixtures/make_vlia_tiny_paligemma.py). The backbone stays frozen
    // for every step, so the checkpoint must hold the folder's weights exactly, and the
    // intention embedding the vocabulary's last rows in reverse order.
    let fixtures = workspace_root().join("vlia-backbones/fixtures");
    let hf_dir = fixtures.join("vlia_tiny_paligemma");
    let tokenizer = fixtures.join("gemma_tokenizer/tokenizer.json");
    let dir = common::fresh_dir("cli-from-hf");
    let config = format!(
        r#"[run]
name = "from_paligemma"

[model]
preset = "tiny"
horizon = 16
tokenizer = {tokenizer:?}
intention_embedding = "vocabulary_tail"

[train]
init_vlm_from = {hf_dir:?}
steps = 4
batch_size = 4
warmup_steps = 1
frozen_backbone_steps = 4
checkpoint_every = 4

[world]
human_on_task_clips = 4
human_wild_clips = 4
robot_demos = 3
"#
    );
    std::fs::write(dir.join("from_hf.toml"), config).unwrap();
    let out = vlia_in(&dir, &["train", "--config", "from_hf.toml"]);
    assert!(out.status.success(), "{}", text(&out.stderr));

    let trained = SafetensorsCheckpoint::open_file(
        &dir.join("runs/from_paligemma/checkpoints/step_0000004.safetensors"),
    )
    .unwrap();
    let hf = SafetensorsCheckpoint::open_dir(&hf_dir).unwrap();
    let embed = paligemma_values(&hf, "language_model.embed_tokens.weight");
    assert_eq!(
        tensor_values(&trained, "model.vlm.decoder.embed_tokens.weight"),
        embed
    );
    assert_eq!(
        tensor_values(&trained, "model.vlm.vision.position_embedding"),
        paligemma_values(&hf, "vision_tower.embeddings.position_embedding.weight")
    );
    assert_same_linear(
        &trained,
        "model.vlm.decoder.layers.1.mlp.up_proj.weight",
        &paligemma_values(&hf, "language_model.layers.1.mlp.up_proj.weight"),
    );
    let embed_shape = trained
        .shape("model.vlm.decoder.embed_tokens.weight")
        .unwrap()
        .to_vec();
    let (rows, width) = (embed_shape[0], embed_shape[1]);
    let intention = tensor_values(&trained, "model.intention_embed.weight");
    let shape = trained
        .shape("model.intention_embed.weight")
        .unwrap()
        .to_vec();
    assert_eq!(shape[1], width);
    for class in 0..shape[0] {
        let row = rows - 1 - class;
        assert_eq!(
            intention[class * width..(class + 1) * width],
            embed[row * width..(row + 1) * width],
            "intention class {class} is not vocabulary row {row}"
        );
    }
}

#[test]
fn lora_trains_the_adapters_alone_and_export_merges_them() {
    let fixtures = workspace_root().join("vlia-backbones/fixtures");
    let hf_dir = fixtures.join("vlia_tiny_paligemma");
    let tokenizer = fixtures.join("gemma_tokenizer/tokenizer.json");
    let dir = common::fresh_dir("cli-lora");
    let config = format!(
        r#"[run]
name = "lora"

[model]
preset = "tiny"
horizon = 16
tokenizer = {tokenizer:?}

[train]
init_vlm_from = {hf_dir:?}
steps = 4
batch_size = 4
warmup_steps = 1
learning_rate = 1e-2
checkpoint_every = 4

[train.lora]
rank = 2
alpha = 4.0
targets = ["decoder_attention"]
fully_trained = ["expert", "intention"]

[eval]
trials_id = 1
trials_ood = 1
held_out_clips = 2
counterfactual_scenes = 2

[world]
human_on_task_clips = 4
human_wild_clips = 4
robot_demos = 3
"#
    );
    std::fs::write(dir.join("lora.toml"), config).unwrap();
    let out = vlia_in(&dir, &["train", "--config", "lora.toml"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let trained_path = dir.join("runs/lora/checkpoints/step_0000004.safetensors");
    let trained = SafetensorsCheckpoint::open_file(&trained_path).unwrap();
    let hf = SafetensorsCheckpoint::open_dir(&hf_dir).unwrap();
    // The adapted weight and an untouched tower stay the folder's, bit for bit.
    let q = "model.vlm.decoder.layers.0.attention.q_proj.weight";
    assert_same_linear(
        &trained,
        q,
        &paligemma_values(&hf, "language_model.layers.0.self_attn.q_proj.weight"),
    );
    let base = tensor_values(&trained, q);
    let shape = trained.shape(q).unwrap().to_vec();
    let (d_in, d_out) = (shape[0], shape[1]);
    assert_eq!(
        tensor_values(&trained, "model.vlm.vision.position_embedding"),
        paligemma_values(&hf, "vision_tower.embeddings.position_embedding.weight")
    );
    let a = tensor_values(&trained, &format!("{q}.lora.a"));
    let b = tensor_values(&trained, &format!("{q}.lora.b"));
    assert!(b.iter().any(|v| *v != 0.0), "the adapter did not train");

    let merged_path = dir.join("merged.safetensors");
    let out = vlia_in(
        &dir,
        &[
            "export",
            "--checkpoint",
            trained_path.to_str().unwrap(),
            "--out",
            merged_path.to_str().unwrap(),
            "--merge-lora",
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let merged = SafetensorsCheckpoint::open_file(&merged_path).unwrap();
    assert!(merged.names().all(|n| !n.contains(".lora.")));
    // W + alpha / rank * A B, with A [in, rank] and B [rank, out].
    let got = tensor_values(&merged, q);
    let mut worst = 0.0f32;
    for i in 0..d_in {
        for o in 0..d_out {
            let delta: f32 = (0..2).map(|r| a[i * 2 + r] * b[r * d_out + o]).sum();
            worst = worst.max((got[i * d_out + o] - (base[i * d_out + o] + 2.0 * delta)).abs());
        }
    }
    assert!(worst < 1e-5, "merged weight off by {worst}");
    // The merged checkpoint evaluates with the config written beside it.
    let merged_config = dir.join("merged.toml");
    assert!(
        !std::fs::read_to_string(&merged_config)
            .unwrap()
            .contains("[train.lora]")
    );
    let out = eval_in(&dir, merged_config.to_str().unwrap(), &merged_path);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // Its eval weights alone would keep the adapters: refused without --merge-lora, and
    // with it the adapters are merged into a plain model.
    let eval_weights = |extra: &[&str], name: &str| {
        let out = dir.join(name);
        let mut args = vec![
            "export",
            "--checkpoint",
            trained_path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--eval-weights",
        ];
        args.extend_from_slice(extra);
        (vlia_in(&dir, &args), out)
    };
    let (out, _) = eval_weights(&[], "adapted.safetensors");
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("--merge-lora"),
        "{}",
        text(&out.stderr)
    );
    let (out, plain) = eval_weights(&["--merge-lora"], "plain.safetensors");
    assert!(out.status.success(), "{}", text(&out.stderr));
    let plain = SafetensorsCheckpoint::open_file(&plain).unwrap();
    assert!(
        plain
            .names()
            .all(|n| n.starts_with("model.") && !n.contains(".lora."))
    );
    // A checkpoint without adapters has nothing to merge.
    let out = vlia_in(
        &dir,
        &[
            "export",
            "--checkpoint",
            merged_path.to_str().unwrap(),
            "--out",
            dir.join("again.safetensors").to_str().unwrap(),
            "--merge-lora",
        ],
    );
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("no adapters to merge"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn training_starts_from_a_lerobot_pi0_checkpoint() {
    // vlia-backbones/fixtures/make_tiny_pi0.py: LeRobot's pi0 layout at the `tiny` sizes.
    // LoRA with nothing but the intention head trained in full keeps every imported
    // weight frozen, so the checkpoint must hold pi0's expert exactly.
    let fixtures = workspace_root().join("vlia-backbones/fixtures");
    let pi0 = fixtures.join("tiny_pi0");
    let tokenizer = fixtures.join("gemma_tokenizer/tokenizer.json");
    let dir = common::fresh_dir("cli-pi0");
    let config = format!(
        r#"[run]
name = "from_pi0"

[model]
preset = "tiny"
horizon = 16
tokenizer = {tokenizer:?}

[train]
init_pi0_from = {pi0:?}
steps = 2
batch_size = 4
warmup_steps = 1
checkpoint_every = 2

[train.lora]
rank = 2
targets = ["decoder_attention"]
fully_trained = ["intention"]

[world]
human_on_task_clips = 4
human_wild_clips = 4
robot_demos = 3
"#
    );
    std::fs::write(dir.join("from_pi0.toml"), config).unwrap();
    let out = vlia_in(&dir, &["train", "--config", "from_pi0.toml"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let said = text(&out.stderr);
    assert!(
        said.contains("left out (VLIA's own, fresh): model.action_in_proj.bias"),
        "{said}"
    );
    let trained = SafetensorsCheckpoint::open_file(
        &dir.join("runs/from_pi0/checkpoints/step_0000002.safetensors"),
    )
    .unwrap();
    let source = SafetensorsCheckpoint::open_dir(&pi0).unwrap();
    assert_same_linear(
        &trained,
        "model.expert.layers.0.mlp.down_proj.weight",
        &tensor_values(
            &source,
            "model.paligemma_with_expert.gemma_expert.model.layers.0.mlp.down_proj.weight",
        ),
    );
    assert_eq!(
        tensor_values(&trained, "model.vlm.decoder.embed_tokens.weight"),
        tensor_values(
            &source,
            "model.paligemma_with_expert.paligemma.lm_head.weight"
        )
    );
}

#[test]
fn train_then_eval_the_smoke_config() {
    let dir = common::fresh_dir("cli-train");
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

    // The eval weights alone, as published: about half a finished run's checkpoint (no
    // training copy beside the EMA one), evaluated under the config it carries, with the
    // same report.
    let published = dir.join("published.safetensors");
    let full = run.join("checkpoints/step_0000040.safetensors");
    let out = vlia_in(
        &dir,
        &[
            "export",
            "--checkpoint",
            full.to_str().unwrap(),
            "--out",
            published.to_str().unwrap(),
            "--eval-weights",
        ],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    assert!(
        size(&published) < size(&full) * 55 / 100,
        "{} of {} bytes",
        size(&published),
        size(&full)
    );
    let names = |p: &Path| -> Vec<String> {
        let file = SafetensorsCheckpoint::open_file(p).unwrap();
        file.names().map(str::to_string).collect()
    };
    assert!(names(&full).iter().any(|n| n.starts_with("ema.")));
    assert!(
        names(&published).iter().all(|n| n.starts_with("model.")),
        "{:?}",
        names(&published)
    );
    let beside = std::fs::read_to_string(dir.join("published.toml")).unwrap();
    assert!(
        beside.contains("[model]") && !beside.contains("ema_decay"),
        "{beside}"
    );
    let out = vlia_in(&dir, &["eval", "--checkpoint", published.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(text(&out.stdout), report);

    // Videos: one per split and a counterfactual pair. A folder that cannot be made
    // fails the command, naming it, after the numbers are written.
    let checkpoint = run.join("checkpoints/step_0000040.safetensors");
    let checkpoint = checkpoint.to_str().unwrap();
    std::fs::remove_file(run.join("eval/eval.json")).unwrap();
    std::fs::write(dir.join("blocked"), b"a file where a folder should be").unwrap();
    let blocked = dir.join("blocked/videos");
    let video_eval = |videos: &str, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--config",
            config,
            "--checkpoint",
            checkpoint,
            "--videos",
            videos,
        ];
        args.extend_from_slice(extra);
        vlia_in(&dir, &args)
    };
    let out = video_eval("1", &["--video-dir", blocked.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("blocked/videos") && err.contains("numbers are written"),
        "{err}"
    );
    assert!(
        run.join("eval/eval.json").exists(),
        "the numbers survive a failed video"
    );
    let out = video_eval("1", &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let videos = run.join("eval/videos");
    for name in ["id_01.mp4", "lighting_01.mp4", "counterfactual_01.mp4"] {
        assert!(
            videos.join(name).is_file(),
            "{name} missing: {}",
            text(&out.stdout)
        );
    }
    assert_eq!(
        text(&out.stdout).matches("video: ").count(),
        7,
        "{}",
        text(&out.stdout)
    );
    let out = video_eval("3", &[]);
    assert!(!out.status.success(), "more videos than trials");
    assert!(
        text(&out.stderr).contains("eval.videos"),
        "{}",
        text(&out.stderr)
    );
    // Without the `rerun` feature, a recording says how to get one.
    if !cfg!(feature = "rerun") {
        let out = vlia_in(
            &dir,
            &[
                "eval",
                "--config",
                config,
                "--checkpoint",
                checkpoint,
                "--record",
                "x.rrd",
            ],
        );
        assert!(!out.status.success());
        assert!(
            text(&out.stderr).contains("--features rerun"),
            "{}",
            text(&out.stderr)
        );
    }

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
}

/// A checkpoint trained on human data alone (the ablation's shared pre-training) has no
/// robot statistics: `vlia eval` reports its offline human metrics and says why the robot
/// evaluations did not run, instead of failing after computing them.
#[test]
fn eval_of_a_pretraining_checkpoint_gives_the_human_metrics() {
    let dir = common::fresh_dir("cli-pretrain");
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
}
