//! Diagnostic: runs a checkpoint in closed loop on the very scenes its robot
//! demonstrations were recorded on (which evaluation never uses), to tell "cannot even
//! reproduce its training demos" from "does not generalise".
//!
//! `cargo run --release -p experiments --example demo_scene_probe -- CONFIG CHECKPOINT`

use vlia_core::load_config;
use vlia_sim::eval::run_episode;
use vlia_sim::scene::{Scene, Split};
use vlia_sim::world::GazeWorld;
use vlia_train::RunSetup;
use vlia_train::TrainedPolicy;
use vlia_train::config::ExperimentConfig;
use vlia_train::trained_policy::make_policy;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [config_path, checkpoint] = args.as_slice() else {
        return Err("usage: demo_scene_probe CONFIG CHECKPOINT".into());
    };
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig =
        load_config(config_path.as_ref(), &registry).map_err(|e| e.to_string())?;
    let setup = RunSetup::new(&config, &registry).map_err(|e| e.to_string())?;
    let device = burn::prelude::Device::flex();
    let (model, stats) = TrainedPolicy::load_into(checkpoint.as_ref(), setup.clone(), &device)
        .map(|t| (t.model, t.stats))
        .map_err(|e| e.to_string())?;
    let closed_loop = GazeWorld::closed_loop(&config.world);
    let mut renderer = GazeWorld::renderer(&config.world).map_err(|e| e.to_string())?;
    let mut successes = 0;
    for i in 0..config.world.robot_demos as u64 {
        let scene = Scene::robot(config.world.seed + i, Split::Id);
        let mut p = make_policy(&setup, &model, &stats, config.model.cot, &device, i);
        let result = run_episode(&scene, &mut p, &mut renderer, &closed_loop, false)
            .map_err(|e| e.to_string())?;
        successes += usize::from(result.success);
        println!(
            "demo scene {i}: {} after {} steps{}",
            if result.success { "success" } else { "failure" },
            result.steps,
            result
                .failure
                .map(|f| format!(" ({f})"))
                .unwrap_or_default()
        );
    }
    println!("{successes}/{} demo scenes", config.world.robot_demos);
    Ok(())
}
