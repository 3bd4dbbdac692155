//! `vlia gen`: generate GazeWorld demonstrations, optionally write a preview and the
//! samples.

use std::path::Path;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use vlia_core::output_path::check_output_file;
use vlia_core::sample_store::write_samples;
use vlia_core::{Registry, load_config};
use vlia_sim::preview::save_png;
use vlia_sim::world::{GazeWorld, Source};
use vlia_sim::world_preview::world_preview;
use vlia_train::config::ExperimentConfig;

pub fn run(
    registry: &Registry,
    config_path: &Path,
    preview: Option<&Path>,
    out: Option<&Path>,
    stride: usize,
    force: bool,
) -> Result<(), String> {
    for (path, flag) in [(preview, "--preview"), (out, "--out")] {
        if let Some(path) = path {
            check_output_file(path, flag, &[config_path], force).map_err(|e| e.to_string())?;
        }
    }
    if preview.is_some() && preview == out {
        return Err("--preview and --out name the same file: give each its own".into());
    }
    let config: ExperimentConfig = load_config(config_path, registry).map_err(|e| e.to_string())?;
    let world_config = &config.world;
    let started = Instant::now();
    let total = world_config.demonstrations();
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("generating {bar:40} {pos}/{len} demos [{elapsed_precise}]")
            .map_err(|e| e.to_string())?,
    );
    let mut world = GazeWorld::generate(world_config, |done, _| bar.set_position(done as u64))
        .map_err(|e| e.to_string())?;
    bar.finish_and_clear();

    let frames = |s: Source| world.frames(s).iter().sum::<usize>();
    let valid_gaze: usize = world
        .on_task
        .iter()
        .chain(&world.wild)
        .map(|c| c.clip.frames.iter().filter(|f| f.gaze.valid).count())
        .sum();
    let human_frames = frames(Source::HumanOnTask) + frames(Source::HumanWild);
    println!(
        "generated {} on-task + {} wild human clips ({human_frames} frames, {:.1}% with a valid gaze label) and {} robot demos ({} frames) in {:.1} s",
        world.on_task.len(),
        world.wild.len(),
        100.0 * valid_gaze as f64 / human_frames.max(1) as f64,
        world.robot.len(),
        frames(Source::Robot),
        started.elapsed().as_secs_f64()
    );

    let robot_spec = config
        .embodiments
        .iter()
        .find(|e| e.name == vlia_embodiments::aloha::NAME)
        .ok_or("the config lists no `aloha` embodiment, which GazeWorld's robot demos need")?;
    let robot = registry
        .build(&robot_spec.name, robot_spec.layout)
        .map_err(|e| e.to_string())?;

    if let Some(path) = preview {
        let mut renderer = GazeWorld::renderer(world_config).map_err(|e| e.to_string())?;
        let closed_loop = GazeWorld::closed_loop(world_config);
        let sheet = world_preview(
            &world.on_task,
            &world.wild,
            config.eval.seed,
            &closed_loop,
            &mut renderer,
        )
        .map_err(|e| e.to_string())?;
        save_png(&sheet, path).map_err(|e| e.to_string())?;
        println!("preview written to {}", path.display());
    }
    if let Some(path) = out {
        let mut samples = Vec::new();
        for source in [Source::HumanOnTask, Source::HumanWild, Source::Robot] {
            samples.extend(
                world
                    .samples(source, config.model.horizon, stride, robot.as_ref())
                    .map_err(|e| e.to_string())?,
            );
        }
        write_samples(path, &samples).map_err(|e| e.to_string())?;
        println!("{} samples written to {}", samples.len(), path.display());
    }
    Ok(())
}
