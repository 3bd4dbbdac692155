//! What the coverage diagnostics (`position_coverage`, `reach_coverage`) share: reading
//! `CONFIG [OUT.png]` and summing up distances.

use vlia_core::load_config;
use vlia_train::config::ExperimentConfig;

/// The config named on the command line, its path, and the figure's path (`default_out`
/// when none is given).
pub fn config_and_figure(
    name: &str,
    default_out: &str,
) -> Result<(ExperimentConfig, String, String), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (config_path, out) = match args.as_slice() {
        [config] => (config.clone(), default_out.to_string()),
        [config, out] => (config.clone(), out.clone()),
        _ => return Err(format!("usage: {name} CONFIG [OUT.png]")),
    };
    let registry = vlia_embodiments::builtin_registry();
    let config = load_config(config_path.as_ref(), &registry).map_err(|e| e.to_string())?;
    Ok((config, config_path, out))
}

/// (min, median, max) of `values`.
pub fn summary(values: &mut [f64]) -> (f64, f64, f64) {
    values.sort_by(f64::total_cmp);
    (
        values[0],
        values[values.len() / 2],
        values[values.len() - 1],
    )
}
