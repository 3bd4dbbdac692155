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

/// A LeRobot `meta/info.json` as `vlia dataset info` and training open it, then each of
/// its path templates filled as the reader fills them (huge indices included).
pub fn lerobot_info(data: &[u8]) {
    use vlia_data::lerobot::template::{Arg, fill};
    let root = scratch().join("lerobot");
    std::fs::create_dir_all(root.join("meta")).expect("a writable temp dir");
    std::fs::write(root.join("meta/info.json"), data).expect("a writable temp dir");
    if let Ok((info, _)) = vlia_data::lerobot::Info::load(&root) {
        let templates = [Some(&info.data_path), info.video_path.as_ref()];
        for template in templates.into_iter().flatten() {
            for index in [0, 7, usize::MAX] {
                let args = [
                    ("episode_chunk", Arg::Int(index)),
                    ("episode_index", Arg::Int(index)),
                    ("chunk_index", Arg::Int(index)),
                    ("file_index", Arg::Int(index)),
                    ("video_key", Arg::Text("observation.images.cam_high")),
                ];
                let _ = fill(template, &args, &root);
            }
        }
        for key in info.features.keys() {
            let _ = info.feature(&root, key);
        }
    }
    let _ = vlia_data::lerobot::LeRobotDataset::open(&root);
}

/// One websocket request frame as `vlia serve` reads it: msgpack, then the observation
/// checks, against an ALOHA server with two cameras that can be steered.
pub fn serve_request(data: &[u8]) {
    use vlia_serve::request::{ServeSpec, ServedEmbodiment, parse};
    static SPEC: OnceLock<ServeSpec> = OnceLock::new();
    let spec = SPEC.get_or_init(|| ServeSpec {
        image_size: vlia_core::ImageSize::new(16, 16).expect("a valid size"),
        image_key: "cam_high".into(),
        views: vec!["cam_left_wrist".into()],
        embodiments: vec![ServedEmbodiment {
            name: "aloha".into(),
            state_dim: 14,
            action_dim: 14,
        }],
        default_embodiment: "aloha".into(),
        steerable: true,
    });
    if let Ok(value) = vlia_serve::numpy_msgpack::decode(data) {
        let _ = parse(&value, spec);
    }
}

/// One GazeVLA HDF5 clip's arrays, as libhdf5 hands them to the converter: the bytes
/// choose the frame count, which hands are present, the gaze order, shape faults and
/// every stored number (read as raw f64s, so NaN, infinities and 1e308 all occur). What
/// libhdf5 itself parses is its own; everything the file's contents control is VLIA's.
pub fn hdf5_clip(data: &[u8]) {
    use vlia_data::gazevla_hdf5::clip_arrays::{ClipArrays, HandArrays, StoredArray, convert};
    static JPEG: OnceLock<Vec<u8>> = OnceLock::new();
    let jpeg = JPEG.get_or_init(|| {
        let mut bytes = std::io::Cursor::new(Vec::new());
        image::RgbImage::from_pixel(16, 12, image::Rgb([90, 120, 200]))
            .write_to(&mut bytes, image::ImageFormat::Jpeg)
            .expect("an in-memory JPEG");
        bytes.into_inner()
    });
    let [frames, flags, faults, rest @ ..] = data else {
        return;
    };
    let n = usize::from(frames % 12);
    let mut numbers = rest
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .cycle();
    let mut next = move || numbers.next().unwrap_or(0.5);
    // A fault bit takes one frame off a shape, so each check sees a mismatch.
    let mut array = |shape: Vec<usize>, fault: u8| {
        let mut shape = shape;
        if faults & fault != 0 {
            shape[0] = shape[0].saturating_sub(1);
        }
        let count: usize = shape.iter().product();
        StoredArray {
            values: (0..count).map(|_| next()).collect(),
            shape,
        }
    };
    let intrinsic = array(vec![3, 3], 1);
    let extrinsic = array(vec![n, 4, 4], 2);
    let mut hand_mask = array(vec![n, 2], 4);
    hand_mask.values.iter_mut().enumerate().for_each(|(i, v)| {
        *v = f64::from(flags >> (i % 4) & 1);
    });
    let gaze_mask = array(vec![n, 1], 8);
    let gaze = array(vec![n, 2], 16);
    let mut hand = |fault: u8| {
        Some(HandArrays {
            wrist: array(vec![n, 4, 4], fault),
            tips: std::array::from_fn(|_| array(vec![n, 4, 4], 0)),
        })
    };
    let hands = [
        if flags & 0x10 != 0 { hand(32) } else { None },
        if flags & 0x20 != 0 { hand(64) } else { None },
    ];
    let image = if faults & 128 != 0 {
        rest.get(..rest.len().min(64)).unwrap_or_default().to_vec()
    } else {
        jpeg.clone()
    };
    let arrays = ClipArrays {
        jpegs: vec![image; n],
        instruction: "pick up the cup".into(),
        intrinsic,
        extrinsic,
        hand_mask,
        gaze_mask,
        gaze,
        hands,
    };
    let order = if flags & 0x40 != 0 {
        vlia_core::data_sources::GazeOrder::Yx
    } else {
        vlia_core::data_sources::GazeOrder::Xy
    };
    let source_fps =
        [30.0, 25.0, 1.0, 1000.0][usize::from(flags >> 6 & 1) * 2 + usize::from(faults & 1)];
    let filter = vlia_core::gaze_filter::GazeFilterConfig::default();
    let path = Path::new("fuzz.hdf5");
    let _ = convert(path, &arrays, order, source_fps, 30.0, &filter);
}

/// A fuzz target: arbitrary bytes in, no panic out.
pub type Target = fn(&[u8]);

/// The targets by name, for the corpus replay.
pub const TARGETS: [(&str, Target); 7] = [
    ("config", config),
    ("checkpoint", checkpoint),
    ("sample_store", sample_store),
    ("hf_import", hf_import),
    ("lerobot_info", lerobot_info),
    ("serve_request", serve_request),
    ("hdf5_clip", hdf5_clip),
];
