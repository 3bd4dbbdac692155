//! Set-up shared by integration tests that run GazeWorld through an experiment config.

use vlia_core::config_load::parse_config;
use vlia_core::normalization::DatasetStats;
use vlia_sim::world::GazeWorld;
use vlia_train::config::ExperimentConfig;
use vlia_train::{ProgressOutput, RunSetup};

/// The run of config `text`: its setup, its generated world and the normalisation
/// statistics of the world's training sources, as `vlia train` derives them.
pub fn gazeworld_run(text: &str) -> (RunSetup, GazeWorld, DatasetStats) {
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(text, "test config", &registry).unwrap();
    let setup = RunSetup::new(&config, &registry).unwrap();
    let world = setup.generate_world(&ProgressOutput::Hidden).unwrap();
    let stats = setup.norm_stats(&mut setup.sources(world.clone())).unwrap();
    (setup, world, stats)
}
