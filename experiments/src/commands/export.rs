//! `vlia export`: a checkpoint rewritten for use (LoRA merged, or its eval weights only).

use std::path::Path;

use vlia_core::output_path::check_output_file;
use vlia_core::{DeviceChoice, Registry};
use vlia_train::export::{ExportOptions, export};

pub fn run(
    registry: &Registry,
    checkpoint: &Path,
    out: &Path,
    options: ExportOptions,
    force: bool,
    device: DeviceChoice,
) -> Result<(), String> {
    options.check().map_err(|e| e.to_string())?;
    if out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(format!(
            "--out {}: name a `.safetensors` file; the exported config is written beside it with the extension `.toml`",
            out.display()
        ));
    }
    let config_out = out.with_extension("toml");
    check_output_file(out, "--out", &[checkpoint], force).map_err(|e| e.to_string())?;
    check_output_file(&config_out, "the config beside --out", &[checkpoint], force)
        .map_err(|e| e.to_string())?;
    let device = device.device().map_err(|e| e.to_string())?;
    let config = export(checkpoint, out, options, registry, &device).map_err(|e| e.to_string())?;
    println!(
        "exported weights written to {}, their config to {}",
        out.display(),
        config.display()
    );
    Ok(())
}
