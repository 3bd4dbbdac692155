//! GazeWorld throughput on one core: rendering frames/s at 64x64 and 224x224, demos/s of
//! generation, samples/s of the data path. Run with
//! `cargo bench -p vlia-sim --bench gazeworld`.
//!
//! The target for rendering is 5,000 frames/s at 64x64; the ratio against it is printed.

use std::hint::black_box;
use std::time::{Duration, Instant};

use vlia_core::{ImageSize, LayoutKind};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::ClosedLoopConfig;
use vlia_sim::human_demo::{HumanDemoConfig, generate_clip};
use vlia_sim::render::Renderer;
use vlia_sim::robot_demo::record_robot_demo;
use vlia_sim::scene::Audience;

const RENDER_TARGET_FPS: f64 = 5000.0;

/// Runs `f` repeatedly for at least `min` and returns calls per second.
fn rate(min: Duration, mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let start = Instant::now();
    let mut n = 0u64;
    while start.elapsed() < min {
        f();
        n += 1;
    }
    n as f64 / start.elapsed().as_secs_f64()
}

fn main() -> vlia_core::Result<()> {
    let min = Duration::from_secs(2);
    let closed_loop = ClosedLoopConfig::default();
    let aloha = Aloha::new(LayoutKind::ZeroPad);
    println!("GazeWorld benchmark (one thread)");
    for side in [64u32, 224] {
        let mut r = Renderer::new(ImageSize::new(side, side)?, vlia_sim::CAMERA_FOV_DEG)?;
        let demo = record_robot_demo(0, &closed_loop, &mut r)?;
        let clip = generate_clip(
            0,
            Audience::HumanOnTask,
            r.intrinsics(),
            &HumanDemoConfig::default(),
        )?;
        let n_robot = demo.frames.len();
        let n_human = clip.frames.len();
        let mut k = 0usize;
        let robot_fps = rate(min, || {
            k += 1;
            black_box(demo.render(k % n_robot, &mut r, &aloha));
        });
        let human_fps = rate(min, || {
            k += 1;
            black_box(clip.render(k % n_human, &mut r));
        });
        let note = if side == 64 {
            format!(
                "  ({:.2}x the {RENDER_TARGET_FPS} frames/s target)",
                robot_fps.min(human_fps) / RENDER_TARGET_FPS
            )
        } else {
            String::new()
        };
        println!(
            "render {side}x{side}: robot {robot_fps:>8.0} frames/s, human {human_fps:>8.0} frames/s{note}"
        );
    }
    let mut r = Renderer::new(ImageSize::new(64, 64)?, vlia_sim::CAMERA_FOV_DEG)?;
    let camera = *r.intrinsics();
    let mut seed = 0u64;
    let human_demos = rate(min, || {
        seed += 1;
        black_box(
            generate_clip(
                seed,
                Audience::HumanWild,
                &camera,
                &HumanDemoConfig::default(),
            )
            .ok(),
        );
    });
    let robot_demos = rate(min, || {
        seed += 1;
        black_box(record_robot_demo(seed, &closed_loop, &mut r).ok());
    });
    println!(
        "generate: human clips {human_demos:>8.1} demos/s (records; frames render on demand), robot demos {robot_demos:>8.1} demos/s (scripted expert, observation rendered every step)"
    );
    let clip = generate_clip(
        1,
        Audience::HumanOnTask,
        &camera,
        &HumanDemoConfig::default(),
    )?;
    let unified = clip.unified()?;
    let mut t = 0;
    let samples = rate(min, || {
        t = (t + 1) % clip.frames.len();
        black_box(clip.sample(t, 16, &unified, &mut r).ok());
    });
    println!("samples: {samples:>8.0} human samples/s (render + 16-step chunk)");
    Ok(())
}
