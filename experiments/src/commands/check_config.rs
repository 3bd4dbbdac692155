//! `vlia check-config FILE`: parse and validate an experiment config, then run the
//! checks `vlia train` runs before its first step (datasets, starting weights, given
//! statistics, memory), so that "ok" here means train accepts it too.

use std::path::Path;

use vlia_core::Registry;
use vlia_train::ProgressOutput;

pub fn run(registry: &Registry, file: &Path) -> Result<(), String> {
    let (config, setup) = super::load_run(registry, file)?;
    let checked = vlia_train::preflight(&setup, false, &ProgressOutput::Hidden)
        .map_err(|e| format!("{}: {e}", file.display()))?;
    for line in checked.summary() {
        println!("{line}");
    }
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
