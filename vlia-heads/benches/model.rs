//! Model speed on the CPU (Burn flex): one training step (forward + backward + AdamW) at
//! batch 8 and 32, and one inference call (CoT + 10 Euler steps) split into prefix,
//! intention decoding and expert steps, for the `tiny` (32x32 and 64x64 images), `base`
//! and `small` presets.
//!
//! `cargo bench -p vlia-heads --bench model` (add `-- tiny`, `-- tiny64`, `-- base` or `-- small` to
//! run one preset).

use std::time::{Duration, Instant};

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_backbones::PaliGemmaConfig;
use vlia_heads::flow_expert::FlowExpertConfig;
use vlia_heads::vlia::{
    IntentionChoice, Vlia, VliaConfig, VliaInputs, VliaSettings, VliaTargets, normal_tensor,
};

const HORIZON: usize = 16;
const TEXT: usize = 16;
const INTENTION_TOKENS: usize = 2;
const BINS: usize = 32;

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
        _ => (
            PaliGemmaConfig::small(64),
            FlowExpertConfig::small(HORIZON, 2),
        ),
    };
    VliaConfig::new(vlm, expert, INTENTION_TOKENS, BINS, TEXT)
}

fn batch(b: usize, image: usize, device: &Device) -> (VliaInputs, VliaTargets) {
    let mut rng = StdRng::seed_from_u64(0);
    let inputs = VliaInputs {
        images: normal_tensor(&mut rng, [b, 3, image, image], device).clamp(-1.0, 1.0),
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

fn main() {
    let only = std::env::args()
        .skip(1)
        .find(|a| ["tiny", "tiny64", "base", "small"].contains(&a.as_str()));
    println!("VLIA model benchmark, Burn flex CPU backend, median of timed repetitions");
    for preset in ["tiny", "tiny64", "base", "small"] {
        if only.as_deref().is_some_and(|o| o != preset) {
            continue;
        }
        let cfg = config(preset);
        let image = cfg.vlm.vision.image_size;
        let device = Device::flex().autodiff();
        let mut model: Vlia = cfg.init(&device).expect("compatible preset");
        let mut optim = AdamWConfig::new().with_weight_decay(0.0).init();
        for b in [8usize, 32] {
            let (inputs, targets) = batch(b, image, &device);
            let mut rng = StdRng::seed_from_u64(1);
            let reps = if preset == "small" { 3 } else { 10 };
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
            println!(
                "{preset:>5} train step, batch {b:>2}: {:>9.1} ms",
                median(times)
            );
        }
        let inference = model.valid();
        let device = Device::flex();
        let (inputs, _) = batch(1, image, &device);
        let mut rng = StdRng::seed_from_u64(2);
        let (mut total, mut prefix, mut intention, mut expert) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for i in 0..=10 {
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
        println!(
            "{preset:>5} inference (CoT + 10 Euler steps, batch 1): {:>7.1} ms = prefix {:.1} + intention {:.1} + expert {:.1}",
            median(total),
            median(prefix),
            median(intention),
            median(expert)
        );
    }
}
