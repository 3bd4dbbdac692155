//! A learning probe, not the trainer: does the `tiny` model learn to predict the gaze of
//! GazeWorld's human clips? Trains on in-the-wild and on-task human samples and reports
//! the held-out gaze error (percent of the image diagonal) as it goes.
//!
//! `cargo run --release -p experiments --example gaze_probe -- [steps] [batch] [wild clips]`

use std::sync::Arc;
use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use vlia_backbones::tokenizer::WordTokenizer;
use vlia_core::config::{
    EmbodimentSpec, IntentionHeadConfig, ModelConfig, ModelPreset, WorldConfig,
};
use vlia_core::grad_clip::clip_global_norm;
use vlia_core::lr_schedule::warmup_cosine;
use vlia_core::normalization::{DatasetStats, NormMode};
use vlia_core::{Batch, LayoutKind, Sample, UNIFIED_DIM};
use vlia_embodiments::aloha::Aloha;
use vlia_heads::model_config::{vlia_config, vlia_settings};
use vlia_heads::model_inputs::InputBuilder;
use vlia_heads::vlia::normal_tensor;
use vlia_sim::world::{GazeWorld, Source};

fn normalised(mut s: Sample, stats: &DatasetStats) -> Sample {
    stats
        .normalize_sample(NormMode::ZScore, &mut s)
        .expect("stats for every embodiment");
    s
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let steps = args.first().copied().unwrap_or(1500);
    let batch_size = args.get(1).copied().unwrap_or(32);
    let wild_clips = args.get(2).copied().unwrap_or(200);
    let horizon = 16;
    let world_config = WorldConfig {
        human_on_task_clips: 50,
        human_wild_clips: wild_clips,
        robot_demos: 10,
        ..WorldConfig::default()
    };
    let mut world = GazeWorld::generate(&world_config, |_, _| {}).expect("world");
    let robot = Aloha::new(LayoutKind::ZeroPad);
    let stats = world
        .norm_stats(&robot, horizon, 4, true, &|_| {})
        .expect("stats");

    let mut model_config = ModelConfig {
        preset: ModelPreset::Tiny,
        horizon,
        ..ModelConfig::default()
    };
    model_config.intention_head = IntentionHeadConfig::AxisBins { bins: 32 };
    let specs: Vec<EmbodimentSpec> = ["human_hands", "aloha"]
        .iter()
        .map(|n| EmbodimentSpec {
            name: n.to_string(),
            layout: LayoutKind::ZeroPad,
        })
        .collect();
    let builder = InputBuilder::new(
        &model_config,
        &specs,
        &vlia_embodiments::builtin_registry(),
        Arc::new(WordTokenizer::new(&vlia_sim::language::vocabulary())),
    )
    .unwrap();
    let config = vlia_config(
        &model_config,
        builder.head.as_ref(),
        builder.tokenizer.vocab_size(),
        2,
        64,
    )
    .unwrap();
    let device = Device::flex().autodiff();
    // Burn draws initial weights from its own RNG: seed it, or runs differ.
    device.seed(0);
    let mut model = config.init(&device).unwrap();
    let settings = vlia_settings(&model_config);
    let mut optim = AdamWConfig::new()
        .with_beta_2(0.95)
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();

    // Held out: the last 5 on-task clips, every 4th frame with a valid gaze label, once
    // the eyes have left their unpredictable first look for the target (then the plate).
    let on_task = world.frames(Source::HumanOnTask);
    let wild = world.frames(Source::HumanWild);
    let fps = vlia_core::gaze_resample::DEFAULT_FPS;
    let held_out: Vec<(usize, usize)> = (45..50)
        .flat_map(|c| {
            let fixating = ((world.on_task[c].clip.gaze_to_target_s + 0.1) * fps).ceil() as usize;
            (fixating..on_task[c]).step_by(4).map(move |t| (c, t))
        })
        .collect();
    let eval: Vec<Sample> = held_out
        .iter()
        .map(|&(c, t)| {
            normalised(
                world
                    .sample(Source::HumanOnTask, c, t, horizon, &robot)
                    .unwrap(),
                &stats,
            )
        })
        .filter(|s| s.gaze.valid)
        .collect();
    let mut rng = StdRng::seed_from_u64(0);
    let started = Instant::now();
    println!(
        "step | loss | action | intent | held-out gaze error (% of diagonal, {} frames) | s",
        eval.len()
    );
    for step in 0..steps {
        let samples: Vec<Sample> = (0..batch_size)
            .map(|_| {
                let (source, clip, n) = if rng.random_bool(0.5) {
                    let c = rng.random_range(0..wild.len());
                    (Source::HumanWild, c, wild[c])
                } else {
                    let c = rng.random_range(0..45);
                    (Source::HumanOnTask, c, on_task[c])
                };
                normalised(
                    world
                        .sample(source, clip, rng.random_range(0..n), horizon, &robot)
                        .unwrap(),
                    &stats,
                )
            })
            .collect();
        let batch = Batch::collate(&samples).unwrap();
        let inputs = builder.inputs(&batch, &device).unwrap();
        let targets = builder.targets(&batch, &device).unwrap();
        let loss = model.loss(&inputs, &targets, &settings, &mut rng);
        let (total, action, intent) = (
            loss.total.clone().into_scalar::<f32>(),
            loss.action.clone().into_scalar::<f32>(),
            loss.intent.clone().into_scalar::<f32>(),
        );
        let mut grads = GradientsParams::from_grads(loss.total.backward(), &model);
        clip_global_norm(&model, &mut grads, 1.0);
        model = optim.step(warmup_cosine(step, 100, steps, 1e-3, 1e-4), model, grads);
        if step % 250 == 0 || step + 1 == steps {
            let inference = model.valid();
            let cpu = Device::flex();
            let mut errors = Vec::new();
            for chunk in eval.chunks(64) {
                let batch = Batch::collate(chunk).unwrap();
                let inputs = builder.inputs(&batch, &cpu).unwrap();
                let noise = normal_tensor(&mut rng, [chunk.len(), horizon, UNIFIED_DIM], &cpu);
                let out = inference.infer(&inputs, &settings, true, noise, None, &mut rng);
                for (s, tokens) in chunk.iter().zip(&out.intention) {
                    let p = builder.head.decode(tokens, s.image.size()).unwrap();
                    errors.push(vlia_core::gaze::gaze_error_percent(
                        p,
                        s.gaze.point,
                        s.image.size(),
                    ));
                }
            }
            let mean = errors.iter().sum::<f32>() / errors.len().max(1) as f32;
            println!(
                "{step:>5} | {total:.3} | {action:.3} | {intent:.3} | {mean:.2} | {:.0}",
                started.elapsed().as_secs_f64()
            );
        }
    }
}
