//! Model speed on the CPU (Burn flex): one training step (forward + backward + AdamW) at
//! batch 8 and 32, and one inference call (CoT + 10 Euler steps) split into prefix,
//! intention decoding and expert steps, for the `tiny` (32x32 and 64x64 images), `base`
//! and `small` presets.
//!
//! `cargo bench -p vlia-heads --bench model` (add `-- tiny`, `-- tiny64`, `-- base` or `-- small` to
//! run one preset). `-- paligemma-3b-224` times inference alone at real size (SigLIP
//! So400m + Gemma-2B with a 300M expert, random weights, ~13 GB).
//!
//! `-- --reference torch_1t.json` (repeatable) reads the figures of the PyTorch reference
//! (`benches/reference/model_reference.py --json`) and prints each Rust figure's ratio to
//! them (Rust / PyTorch: below 1 is faster); `-- --json PATH` writes this run's figures in
//! the same layout. `-- --reps N` times N repetitions of each step instead of the default
//! (10; 3 for `small`'s training steps); training steps also print their fastest
//! repetition, steadier than the median when other work shares the machine.
//! `-- --device wgpu` runs on the GPU (build with `--features wgpu`); the default is flex
//! on one CPU thread.
//!
//! `-- cameras` times `small`'s inference with 1 camera, 3 cameras, and 3 cameras of
//! which the two wrist views are absent (no sample of the batch has them, so their blocks
//! are left out of the sequence), in one run, with the ratios to one camera.

use std::time::{Duration, Instant};

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_backbones::PaliGemmaConfig;
use vlia_core::DeviceChoice;
use vlia_heads::flow_expert::FlowExpertConfig;
use vlia_heads::vlia::{
    IntentionChoice, Vlia, VliaConfig, VliaInputs, VliaSettings, VliaTargets, normal_tensor,
};

const HORIZON: usize = 16;
const TEXT: usize = 16;
const INTENTION_TOKENS: usize = 2;
const BINS: usize = 32;
/// The presets a plain run times.
const PRESETS: [&str; 4] = ["tiny", "tiny64", "base", "small"];
/// PaliGemma-3B-224 with pi0's 300M expert, random weights: inference only, and only when
/// named (a training step with AdamW would need ~50 GB).
const REAL_SIZE: &str = "paligemma-3b-224";

fn config(preset: &str) -> VliaConfig {
    let (vlm, expert) = match preset {
        "tiny" => (
            PaliGemmaConfig::tiny(64),
            FlowExpertConfig::tiny(HORIZON, 2),
        ),
        // `tiny` at GazeWorld's default 64x64 images (64 image tokens instead of 16).
        "tiny64" => {
            let mut vlm = PaliGemmaConfig::tiny(64);
            vlm.vision.image_size = 64;
            (vlm, FlowExpertConfig::tiny(HORIZON, 2))
        }
        "base" => (
            PaliGemmaConfig::base(64),
            FlowExpertConfig::base(HORIZON, 2),
        ),
        REAL_SIZE => (
            PaliGemmaConfig::paligemma_3b_224(),
            FlowExpertConfig::gemma_300m(HORIZON, 2),
        ),
        _ => (
            PaliGemmaConfig::small(64),
            FlowExpertConfig::small(HORIZON, 2),
        ),
    };
    VliaConfig::new(vlm, expert, INTENTION_TOKENS, BINS, TEXT)
}

fn batch(b: usize, image: usize, device: &Device) -> (VliaInputs, VliaTargets) {
    batch_with_cameras(b, image, &[true], device)
}

/// A batch whose samples each have `present.len()` cameras, present as marked.
fn batch_with_cameras(
    b: usize,
    image: usize,
    present: &[bool],
    device: &Device,
) -> (VliaInputs, VliaTargets) {
    let mut rng = StdRng::seed_from_u64(0);
    let cameras = present.len();
    let inputs = VliaInputs {
        images: normal_tensor(&mut rng, [b, cameras, 3, image, image], device).clamp(-1.0, 1.0),
        image_present: vec![present.to_vec(); b],
        text: Tensor::<2, Int>::ones([b, TEXT], device),
        text_valid: vec![(0..TEXT).map(|i| i < 8).collect(); b],
        states: normal_tensor(&mut rng, [b, 48], device),
        embodiments: Tensor::<1, Int>::zeros([b], device),
        action_dims: Tensor::<2>::ones([b, 48], device),
    };
    let targets = VliaTargets {
        actions: normal_tensor(&mut rng, [b, HORIZON, 48], device),
        intention_soft: None,
        action_mask: Tensor::<3>::ones([b, HORIZON, 48], device),
        intention: vec![vec![3, 7]; b],
        gaze_valid: (0..b).map(|i| i % 2 == 0).collect(),
        given: vec![None; b],
    };
    (inputs, targets)
}

fn settings() -> VliaSettings {
    VliaSettings {
        lambda_action: 1.0,
        lambda_intent: 0.1,
        intention_dropout: 0.1,
        robot_intention_predicted: true,
        euler_steps: 10,
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A PyTorch reference run: its label (file name, thread count) and per-preset figures.
struct Reference {
    label: String,
    results: serde_json::Value,
}

impl Reference {
    fn load(path: &str) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
        let json: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{path}: not JSON: {e}"))?;
        let results = json.get("results").cloned().ok_or_else(|| {
            format!("{path}: no `results` object (write it with model_reference.py --json)")
        })?;
        let threads = json.get("threads").and_then(|t| t.as_u64()).unwrap_or(0);
        let version = json
            .get("torch_version")
            .and_then(|v| v.as_str())
            .unwrap_or("?");
        Ok(Reference {
            label: format!("PyTorch {version}, {threads} thread(s)"),
            results,
        })
    }

    /// The reference's figure at `path` (e.g. `["tiny64", "train_ms", "8"]`).
    fn figure(&self, path: &[&str]) -> Option<f64> {
        path.iter()
            .try_fold(&self.results, |v, key| v.get(*key))?
            .as_f64()
    }
}

/// Prints `ours` against every reference that has the figure at `path`; `what` names
/// the statistic where it is not the median.
fn compare(references: &[Reference], path: &[&str], ours: f64, what: &str) {
    for r in references {
        if let Some(theirs) = r.figure(path) {
            println!(
                "        vs {}{what}: {theirs:.1} ms, ratio {:.2}",
                r.label,
                ours / theirs
            );
        }
    }
}

/// Ends the bench on a bad argument or file, with `message`.
fn exit_with(message: &str) -> ! {
    eprintln!("error: {message}");
    std::process::exit(2);
}

/// `--name VALUE` arguments, in order.
fn values_of(args: &[String], name: &str) -> Vec<String> {
    args.windows(2)
        .filter(|w| w[0] == name)
        .map(|w| w[1].clone())
        .collect()
}

/// Median and fastest training-step times at batch 8 and 32, printed and compared.
fn time_training(
    preset: &str,
    cfg: &VliaConfig,
    image: usize,
    reps: Option<usize>,
    device: &Device,
    references: &[Reference],
) -> (
    serde_json::Map<String, serde_json::Value>,
    serde_json::Map<String, serde_json::Value>,
) {
    let device = device.clone().autodiff();
    let mut model: Vlia = cfg.init(&device).expect("compatible preset");
    let mut optim = AdamWConfig::new().with_weight_decay(0.0).init();
    let (mut train_ms, mut train_fastest_ms) = (serde_json::Map::new(), serde_json::Map::new());
    for b in [8usize, 32] {
        let (inputs, targets) = batch(b, image, &device);
        let mut rng = StdRng::seed_from_u64(1);
        let reps = reps.unwrap_or(if preset == "small" { 3 } else { 10 });
        let mut times = Vec::new();
        for i in 0..=reps {
            let start = Instant::now();
            let loss = model.loss(&inputs, &targets, &settings(), &mut rng);
            let grads = GradientsParams::from_grads(loss.total.backward(), &model);
            model = optim.step(1e-4, model, grads);
            let _ = device.sync();
            if i > 0 {
                times.push(ms(start.elapsed())); // the first step warms up
            }
        }
        let fastest = times.iter().copied().fold(f64::INFINITY, f64::min);
        let step = median(times);
        println!("{preset:>5} train step, batch {b:>2}: {step:>9.1} ms (fastest {fastest:.1})");
        compare(references, &[preset, "train_ms", &b.to_string()], step, "");
        let path = [preset, "train_fastest_ms", &b.to_string()];
        compare(references, &path, fastest, ", fastest");
        train_ms.insert(b.to_string(), step.into());
        train_fastest_ms.insert(b.to_string(), fastest.into());
    }
    (train_ms, train_fastest_ms)
}

/// Median inference time (CoT + 10 Euler steps, batch 1) of `model` on `inputs`, with
/// its prefix part.
fn time_inference(model: &Vlia, inputs: &VliaInputs, reps: usize, device: &Device) -> (f64, f64) {
    let mut rng = StdRng::seed_from_u64(2);
    let (mut total, mut prefix) = (Vec::new(), Vec::new());
    for i in 0..=reps {
        let noise = normal_tensor(&mut rng, [1, HORIZON, 48], device);
        let start = Instant::now();
        let out = model.infer(
            inputs,
            &settings(),
            true,
            noise,
            &IntentionChoice::Greedy,
            &mut rng,
        );
        if i > 0 {
            total.push(ms(start.elapsed()));
            prefix.push(ms(out.prefix_time));
        }
    }
    (median(total), median(prefix))
}

/// `-- cameras`: `small`'s inference with one camera and with three, all present or the
/// wrist views absent, interleaved so that the machine's drift falls on all alike.
fn time_cameras(reps: Option<usize>, device: &Device) {
    let cfg = config("small");
    let image = cfg.vlm.vision.image_size;
    let model: Vlia = cfg.init(device).expect("compatible preset");
    let layouts: [(&str, &[bool]); 3] = [
        ("1 camera", &[true]),
        ("3 cameras", &[true, true, true]),
        ("3 cameras, wrists absent", &[true, false, false]),
    ];
    let inputs: Vec<VliaInputs> = layouts
        .iter()
        .map(|(_, present)| batch_with_cameras(1, image, present, device).0)
        .collect();
    let rounds = 5;
    let mut totals = vec![Vec::new(); layouts.len()];
    let mut prefixes = vec![Vec::new(); layouts.len()];
    for _ in 0..rounds {
        for (i, inputs) in inputs.iter().enumerate() {
            let (total, prefix) = time_inference(&model, inputs, reps.unwrap_or(4), device);
            totals[i].push(total);
            prefixes[i].push(prefix);
        }
    }
    let (one_total, one_prefix) = (median(totals[0].clone()), median(prefixes[0].clone()));
    println!(
        "small inference by cameras (CoT + 10 Euler steps, batch 1, median of {rounds} interleaved rounds):"
    );
    for (i, (name, _)) in layouts.iter().enumerate() {
        let (total, prefix) = (median(totals[i].clone()), median(prefixes[i].clone()));
        println!(
            "  {name:<26} {total:>7.1} ms ({:.2}x one camera), prefix {prefix:>6.1} ms ({:.2}x)",
            total / one_total,
            prefix / one_prefix
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let only = args
        .iter()
        .find(|a| PRESETS.contains(&a.as_str()) || a.as_str() == REAL_SIZE)
        .cloned();
    let references: Vec<Reference> = values_of(&args, "--reference")
        .iter()
        .map(|p| Reference::load(p))
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| exit_with(&e));
    let json_out = values_of(&args, "--json").pop();
    let choice = values_of(&args, "--device")
        .pop()
        .map_or(Ok(DeviceChoice::Flex), |d| d.parse::<DeviceChoice>())
        .unwrap_or_else(|e| exit_with(&format!("--device: {e}")));
    let device = choice
        .device()
        .unwrap_or_else(|e| exit_with(&format!("--device: {e}")));
    let reps = values_of(&args, "--reps")
        .pop()
        .map(|n| match n.parse::<usize>() {
            Ok(n) if n > 0 => n,
            _ => exit_with("--reps takes a positive whole number of repetitions"),
        });
    if args.iter().any(|a| a == "cameras") {
        time_cameras(reps, &device);
        return;
    }
    let mut results = serde_json::Map::new();
    let backend = match choice {
        DeviceChoice::Flex => "Burn flex CPU backend".to_string(),
        other => format!("Burn {} backend", other.as_str()),
    };
    println!("VLIA model benchmark, {backend}, median of timed repetitions");
    let presets = match only.as_deref() {
        Some(one) => vec![one],
        None => PRESETS.to_vec(),
    };
    for preset in presets {
        let cfg = config(preset);
        let image = cfg.vlm.vision.image_size;
        let mut entry = serde_json::Map::new();
        let inference: Vlia = if preset == REAL_SIZE {
            let model = cfg.init(&device).expect("compatible preset");
            // Burn draws the weights lazily, in the warm-up call below.
            println!("{preset}: {} parameters", model.num_params());
            model
        } else {
            let (train_ms, fastest) =
                time_training(preset, &cfg, image, reps, &device, &references);
            entry.insert("train_ms".into(), train_ms.into());
            entry.insert("train_fastest_ms".into(), fastest.into());
            cfg.init(&device).expect("compatible preset")
        };
        let (inputs, _) = batch(1, image, &device);
        let mut rng = StdRng::seed_from_u64(2);
        let (mut total, mut prefix, mut intention, mut expert) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // The first call warms up; the real size's calls take seconds each.
        let reps = reps.unwrap_or(if preset == REAL_SIZE { 2 } else { 10 });
        for i in 0..=reps {
            let noise = normal_tensor(&mut rng, [1, HORIZON, 48], &device);
            let start = Instant::now();
            let out = inference.infer(
                &inputs,
                &settings(),
                true,
                noise,
                &IntentionChoice::Greedy,
                &mut rng,
            );
            let elapsed = start.elapsed();
            if i > 0 {
                total.push(ms(elapsed));
                prefix.push(ms(out.prefix_time));
                intention.push(ms(out.intention_time));
                expert.push(ms(out.expert_time));
            }
        }
        let parts = [
            ("total", median(total)),
            ("prefix", median(prefix)),
            ("intention", median(intention)),
            ("expert", median(expert)),
        ];
        println!(
            "{preset:>5} inference (CoT + 10 Euler steps, batch 1): {:>7.1} ms = prefix {:.1} + intention {:.1} + expert {:.1}",
            parts[0].1, parts[1].1, parts[2].1, parts[3].1
        );
        compare(
            &references,
            &[preset, "inference_ms", "total"],
            parts[0].1,
            "",
        );
        let inference: serde_json::Map<String, serde_json::Value> = parts
            .iter()
            .map(|(k, v)| (k.to_string(), (*v).into()))
            .collect();
        entry.insert("inference_ms".into(), inference.into());
        results.insert(preset.to_string(), entry.into());
    }
    if let Some(path) = json_out {
        let out = serde_json::json!({
            "backend": format!("burn {}", choice.as_str()),
            "threads": 1,
            "results": results
        });
        if let Err(e) = std::fs::write(&path, serde_json::to_string_pretty(&out).unwrap()) {
            exit_with(&format!("cannot write {path}: {e}"));
        }
        println!("written: {path}");
    }
}
