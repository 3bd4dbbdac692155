//! `vlia check-config FILE`: parse and validate an experiment config.

use std::path::Path;

use vlia_core::Registry;

pub fn run(registry: &Registry, file: &Path) -> Result<(), String> {
    // What `vlia train` derives before its first step (model sizes against the image,
    // the embodiments GazeWorld needs), so that "ok" here means train accepts it too.
    let (config, _) = super::load_run(registry, file)?;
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
