//! Fuzz targets: each takes arbitrary bytes and feeds them to one of VLIA's input
//! readers the way the CLI does. A target may return an error (that is the point of the
//! readers) but must never panic, abort or hang.
//!
//! The same functions run in two places: under libFuzzer through `cargo fuzz` (the
//! `fuzz/` crate, nightly), and on stable over the committed corpora in
//! `tests/tests/fuzz_corpora.rs`, so every input that once found a defect stays a test.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use burn::prelude::Device;
use experiments::ablation::config::AblationConfig;
use vlia_core::{Registry, parse_config};
use vlia_train::RunSetup;
use vlia_train::checkpoint;
use vlia_train::config::ExperimentConfig;
use vlia_train::trained_policy::meaning_mismatches;

/// The config whose model the checkpoint target loads into (and that wrote its seeds).
pub const CHECKPOINT_CONFIG: &str = concat!(
    r#"
[run]
name = "fuzz"
seed = 3
output_dir = "/tmp/vlia-fuzz-unused"

[model]
preset = "tiny"
horizon = 8

[model.size]
"#,
    include_str!("../../experiments/tests/fixtures/micro_model_size.toml"),
    r#"
[train]
steps = 2
batch_size = 2
warmup_steps = 1
ema_decay = 0.9
checkpoint_every = 1

[world]
image_size = 16
human_on_task_clips = 1
human_wild_clips = 1
robot_demos = 1
"#
);

fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(vlia_embodiments::builtin_registry)
}

/// A folder of this process for the files the readers take by path.
fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("vlia-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a writable temp dir");
        dir
    })
}

fn write_scratch(name: &str, data: &[u8]) -> PathBuf {
    let path = scratch().join(name);
    std::fs::write(&path, data).expect("a writable temp dir");
    path
}

/// An experiment config and an ablation file: parse, validate, derive the run's
/// settings, and merge every variant of every preset.
pub fn config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(config) = parse_config::<ExperimentConfig>(text, "fuzz.toml", registry()) {
        let _ = RunSetup::new(&config, registry());
    }
    if let Ok(ablation) = AblationConfig::parse(text, Path::new("fuzz_ablation.toml")) {
        for preset in ablation.presets.keys() {
            if let Ok((_, table)) = ablation.preset(Some(preset)) {
                for variant in &ablation.variants {
                    let _ = ablation.variant_config(variant, table, registry());
                }
            }
        }
    }
}

/// A checkpoint file as `vlia eval` and `--resume` read it: header, metadata, records.
pub fn checkpoint(data: &[u8]) {
    static SETUP: OnceLock<RunSetup> = OnceLock::new();
    let setup = SETUP.get_or_init(|| {
        let config = parse_config::<ExperimentConfig>(CHECKPOINT_CONFIG, "fuzz", registry())
            .expect("the fuzz config is valid");
        RunSetup::new(&config, registry()).expect("the fuzz config sets up")
    });
    let path = write_scratch("checkpoint.safetensors", data);
    // What `load_for_eval` does (header, the meaning check, every record) with the
    // records loaded whatever the check says, as `--resume` does: one model build per
    // input, which is most of this target's time.
    if let Ok(meta) = checkpoint::read_meta(&path) {
        let _ = meaning_mismatches(&meta.config, &setup.config);
    }
    if let Ok(model) = setup.init_model(&Device::flex()) {
        let _ = checkpoint::load(&path, model);
    }
}

/// A sample store file.
pub fn sample_store(data: &[u8]) {
    let path = write_scratch("samples.safetensors", data);
    let _ = vlia_core::sample_store::read_samples(&path);
}

/// A Hugging Face PaliGemma folder: the first two bytes give the length of
/// `config.json`, the rest is `model.safetensors`.
pub fn hf_import(data: &[u8]) {
    let Some((length, rest)) = data.split_first_chunk::<2>() else {
        return;
    };
    let split = usize::from(u16::from_le_bytes(*length)).min(rest.len());
    let (config, weights) = rest.split_at(split);
    let dir = scratch().join("hf");
    std::fs::create_dir_all(&dir).expect("a writable temp dir");
    std::fs::write(dir.join("config.json"), config).expect("a writable temp dir");
    std::fs::write(dir.join("model.safetensors"), weights).expect("a writable temp dir");
    let _ = vlia_backbones::hf_import::load_hf_paligemma(&dir, &Device::flex());
}

/// A fuzz target: arbitrary bytes in, no panic out.
pub type Target = fn(&[u8]);

/// The targets by name, for the corpus replay.
pub const TARGETS: [(&str, Target); 4] = [
    ("config", config),
    ("checkpoint", checkpoint),
    ("sample_store", sample_store),
    ("hf_import", hf_import),
];
