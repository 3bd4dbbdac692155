//! `vlia check-config FILE`: parse and validate an experiment config.

use std::path::Path;

use vlia_core::{ExperimentConfig, Registry, load_config};

pub fn run(registry: &Registry, file: &Path) -> Result<(), String> {
    let config: ExperimentConfig = load_config(file, registry).map_err(|e| {
        let n = e.problems.len();
        format!(
            "{e}\n{n} problem{} found in {}",
            if n == 1 { "" } else { "s" },
            file.display()
        )
    })?;
    // What `vlia train` derives before its first step (model sizes against the image,
    // the embodiments GazeWorld needs), so that "ok" here means train accepts it too.
    experiments::run_setup::RunSetup::new(&config, registry)
        .map_err(|e| format!("{}: {e}", file.display()))?;
    println!(
        "{}: ok (run `{}`, preset {:?}, horizon {}, {} embodiment{}, {} training steps)",
        file.display(),
        config.run.name,
        config.model.preset,
        config.model.horizon,
        config.embodiments.len(),
        if config.embodiments.len() == 1 {
            ""
        } else {
            "s"
        },
        config.train.steps
    );
    Ok(())
}
