//! VLIA's PaliGemma against Hugging Face transformers on a tiny random checkpoint made by
//! `fixtures/make_tiny_paligemma.py` (committed with its outputs). Tolerance: 1e-4
//! absolute on every logit.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use safetensors::SafeTensors;
use vlia_backbones::hf_import::{canonical_key, load_hf_paligemma, load_hf_paligemma_into};
use vlia_backbones::hf_logits::{hf_logits, paligemma_logits};
use vlia_backbones::safetensors_checkpoint::SafetensorsCheckpoint;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/tiny_paligemma")
}

fn read_f32(path: &Path, name: &str) -> (Vec<f32>, Vec<usize>) {
    let bytes = std::fs::read(path).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let t = file.tensor(name).unwrap();
    let values = t
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    (values, t.shape().to_vec())
}

fn inputs(device: &Device) -> (Tensor<4>, Tensor<2, Int>) {
    let path = fixture().join("inputs.safetensors");
    let (pixels, shape) = read_f32(&path, "pixel_values");
    let pixels = Tensor::<1>::from_floats(pixels.as_slice(), device)
        .reshape([shape[0], shape[1], shape[2], shape[3]]);
    let bytes = std::fs::read(&path).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let ids = file.tensor("input_ids").unwrap();
    let shape = ids.shape().to_vec();
    let values: Vec<i64> = ids
        .data()
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (
        pixels,
        Tensor::<1, Int>::from_ints(values.as_slice(), device).reshape([shape[0], shape[1]]),
    )
}

#[test]
fn logits_match_transformers() {
    let worst = max_logit_difference(&fixture(), &fixture().join("logits.safetensors"));
    println!("max |logit difference| vs transformers = {worst:e}");
    assert!(worst < 1e-4, "max |logit difference| = {worst}");
}

fn max_logit_difference(dir: &Path, expected: &Path) -> f32 {
    let (pixels, ids) = inputs(&Device::flex());
    let logits = hf_logits(dir, pixels, ids).unwrap();
    let (expected, shape) = read_f32(expected, "logits");
    assert_eq!(logits.dims().to_vec(), shape);
    largest_difference(&logits.into_data().try_to_vec().unwrap(), &expected)
}

fn largest_difference(got: &[f32], expected: &[f32]) -> f32 {
    got.iter()
        .zip(expected)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max)
}

#[test]
fn a_sharded_bf16_checkpoint_gives_the_logits_of_transformers() {
    // `fixtures/make_sharded_bf16.py`: the same model cast to bf16 and saved by
    // transformers in shards; its logits computed in f32 from the bf16 weights.
    let dir = fixture().with_file_name("tiny_paligemma_sharded_bf16");
    let checkpoint = SafetensorsCheckpoint::open_dir(&dir).unwrap();
    assert!(checkpoint.path().ends_with("model.safetensors.index.json"));
    let shards = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            let name = name.to_string_lossy();
            name.starts_with("model-") && name.ends_with(".safetensors")
        })
        .count();
    assert!(shards >= 2, "{shards} shard(s)");
    let embed = "language_model.model.embed_tokens.weight";
    let name = checkpoint
        .names()
        .find(|n| canonical_key(n) == canonical_key(embed))
        .unwrap()
        .to_string();
    assert_eq!(
        checkpoint.stored_dtype(&name),
        Some(safetensors::Dtype::BF16)
    );
    let worst = max_logit_difference(&dir, &dir.join("logits.safetensors"));
    println!("sharded bf16: max |logit difference| vs transformers = {worst:e}");
    assert!(worst < 1e-4, "max |logit difference| = {worst}");
    // bf16 rounding moves the logits well past that tolerance, so the comparison above
    // could not pass with the f32 weights by accident.
    let rounding = max_logit_difference(&fixture(), &dir.join("logits.safetensors"));
    assert!(
        rounding > 1e-3,
        "bf16 changed the logits by only {rounding}"
    );
}

#[test]
fn a_vlm_of_other_sizes_is_refused_with_each_difference_named() {
    let device = Device::flex();
    let (_, config) = load_hf_paligemma(&fixture(), &device).unwrap();
    let mut sizes = config.model.clone();
    sizes.decoder.width = 64;
    sizes.vision.image_size = 32;
    let err = load_hf_paligemma_into(sizes.init(&device), &sizes, &fixture(), &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("decoder.width: 48 vs 64"), "{err}");
    assert!(err.contains("vision.image_size: 28 vs 32"), "{err}");
    // With the checkpoint's own sizes the same call loads it.
    let model = load_hf_paligemma_into(
        config.model.init(&device),
        &config.model,
        &fixture(),
        &device,
    )
    .unwrap();
    let (pixels, ids) = inputs(&device);
    let got: Vec<f32> = paligemma_logits(&model, &config, pixels, ids)
        .unwrap()
        .into_data()
        .try_to_vec()
        .unwrap();
    let (expected, _) = read_f32(&fixture().join("logits.safetensors"), "logits");
    let worst = largest_difference(&got, &expected);
    assert!(worst < 1e-4, "max |logit difference| = {worst}");
}

#[test]
fn every_key_layout_loads_to_the_same_logits() {
    // Rewrite the fixture's keys into Google's published layout and into transformers'
    // in-memory layout; both must load and agree with the original.
    let device = Device::flex();
    let dir = std::env::temp_dir().join(format!("vlia-hf-layouts-{}", std::process::id()));
    let bytes = std::fs::read(fixture().join("model.safetensors")).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let google = |k: &str| {
        let c = canonical_key(k);
        c.replacen("vision_tower.", "vision_tower.vision_model.", 1)
            .replacen("language_model.", "language_model.model.", 1)
    };
    let in_memory = |k: &str| {
        let c = canonical_key(k);
        format!("model.{c}")
    };
    let (pixels, ids) = inputs(&device);
    let (reference, config) = load_hf_paligemma(&fixture(), &device).unwrap();
    let expected: Vec<f32> = paligemma_logits(&reference, &config, pixels.clone(), ids.clone())
        .unwrap()
        .into_data()
        .try_to_vec()
        .unwrap();
    for (name, rename) in [
        ("google", &google as &dyn Fn(&str) -> String),
        ("in_memory", &in_memory),
    ] {
        let layout_dir = dir.join(name);
        std::fs::create_dir_all(&layout_dir).unwrap();
        std::fs::copy(
            fixture().join("config.json"),
            layout_dir.join("config.json"),
        )
        .unwrap();
        let tensors: Vec<(String, safetensors::tensor::TensorView)> = file
            .tensors()
            .into_iter()
            .map(|(k, v)| (rename(&k), v))
            .collect();
        std::fs::write(
            layout_dir.join("model.safetensors"),
            safetensors::serialize(tensors, None).unwrap(),
        )
        .unwrap();
        let got: Vec<f32> = hf_logits(&layout_dir, pixels.clone(), ids.clone())
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(got, expected, "{name}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_mismatched_checkpoint_lists_every_problem() {
    let device = Device::flex();
    let dir = std::env::temp_dir().join(format!("vlia-hf-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(fixture().join("config.json"), dir.join("config.json")).unwrap();
    let bytes = std::fs::read(fixture().join("model.safetensors")).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let wrong_shape = vec![0u8; 4 * 7];
    let mut tensors: Vec<(String, safetensors::tensor::TensorView)> = file
        .tensors()
        .into_iter()
        .filter(|(k, _)| !k.ends_with("layers.1.mlp.up_proj.weight"))
        .map(|(k, v)| {
            if k.ends_with("multi_modal_projector.linear.bias") {
                (
                    k,
                    safetensors::tensor::TensorView::new(
                        safetensors::Dtype::F32,
                        vec![7],
                        &wrong_shape,
                    )
                    .unwrap(),
                )
            } else {
                (k, v)
            }
        })
        .collect();
    tensors.push((
        "vision_tower.head.probe.weight".into(),
        safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![7], &wrong_shape)
            .unwrap(),
    ));
    std::fs::write(
        dir.join("model.safetensors"),
        safetensors::serialize(tensors, None).unwrap(),
    )
    .unwrap();
    let err = load_hf_paligemma(&dir, &device).unwrap_err().to_string();
    assert!(
        err.contains("missing keys (1): language_model.layers.1.mlp.up_proj.weight"),
        "{err}"
    );
    assert!(
        err.contains("unexpected keys (1): vision_tower.head.probe.weight"),
        "{err}"
    );
    assert!(err.contains("mis-shaped: multi_modal_projector.linear.bias is [7] in the file, the config needs [48]"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn inputs_the_model_cannot_read_are_refused_before_it_runs() {
    // Each of these once crashed or silently misread: a zero batch segfaulted
    // in the GEMM, other sizes panicked, NaN gave NaN logits, a larger image lost its border.
    let device = Device::flex();
    let (pixels, ids) = inputs(&device);
    let [b, _, side, _] = pixels.dims();
    let (model, config) = load_hf_paligemma(&fixture(), &device).unwrap();
    let run = |pixels: Tensor<4>, ids: Tensor<2, Int>| {
        paligemma_logits(&model, &config, pixels, ids)
            .err()
            .map(|e| e.to_string())
    };
    let zeros = |b, c, h, w| Tensor::<4>::zeros([b, c, h, w], &device);
    let cases = [
        (zeros(0, 3, side, side), ids.clone(), "the batch is empty"),
        (zeros(b, 3, side + 7, side + 7), ids.clone(), "resize them"),
        (zeros(b, 3, side + 4, side + 4), ids.clone(), "resize them"),
        (zeros(b, 4, side, side), ids.clone(), "4 channels"),
        (zeros(b, 3, 3, 3), ids.clone(), "resize them"),
        (
            zeros(b + 1, 3, side, side),
            ids.clone(),
            "one non-empty id row per image",
        ),
        (
            pixels.clone(),
            Tensor::<2, Int>::zeros([b, 0], &device),
            "one non-empty id row per image",
        ),
        (
            pixels
                .clone()
                .slice_fill([0..1, 0..1, 0..1, 0..1], f32::NAN),
            ids.clone(),
            "NaN",
        ),
        // 0-255 pixels instead of [-1, 1].
        (
            pixels.clone().add_scalar(1.0).mul_scalar(127.5),
            ids.clone(),
            "scaled to [-1, 1]",
        ),
        (
            pixels.clone(),
            Tensor::<2, Int>::zeros([b, config.max_positions + 1], &device),
            "max_position_embeddings",
        ),
    ];
    for (i, (p, t, expected)) in cases.into_iter().enumerate() {
        let shape = p.dims();
        let err = run(p, t).unwrap_or_else(|| panic!("case {i} ({shape:?}) was accepted"));
        assert!(err.contains(expected), "case {i}: {err}");
    }
    assert!(
        run(pixels, ids).is_none(),
        "the fixture's own inputs still run"
    );
}

/// Sizes a config.json states that the modules would divide by, allocate from or scale
/// with: every problem named by its key in one error, before any weight is read.
#[test]
fn an_architecture_that_cannot_be_built_is_refused_naming_each_key() {
    let text = std::fs::read_to_string(fixture().join("config.json")).unwrap();
    let mut config: serde_json::Value = serde_json::from_str(&text).unwrap();
    config["vision_config"]["patch_size"] = 0.into();
    config["vision_config"]["num_attention_heads"] = 0.into();
    config["text_config"]["rms_norm_eps"] = (-1.0).into();
    config["text_config"]["rope_parameters"]["rope_theta"] = 0.0.into();
    config["text_config"]["vocab_size"] = 1_000_000_000_000u64.into();
    let dir = std::env::temp_dir().join(format!("vlia-hf-sizes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("config.json");
    std::fs::write(&path, config.to_string()).unwrap();
    let err = vlia_backbones::hf_config::read_hf_config(&path)
        .unwrap_err()
        .to_string();
    for key in [
        "vision_config.patch_size = 0",
        "vision_config.num_attention_heads = 0",
        "text_config.rms_norm_eps = -1",
        "text_config.rope_theta = 0",
        "text_config.vocab_size = 1000000000000",
    ] {
        assert!(err.contains(key), "`{key}` not in: {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
