//! `vlia export --merge-lora`: a LoRA-trained checkpoint with its adapters merged.

use std::path::Path;

use vlia_core::output_path::check_output_file;
use vlia_core::{DeviceChoice, Registry};
use vlia_train::lora_export::export_merged;

pub fn run(
    registry: &Registry,
    checkpoint: &Path,
    out: &Path,
    merge_lora: bool,
    force: bool,
    device: DeviceChoice,
) -> Result<(), String> {
    if !merge_lora {
        return Err(
            "say what to export: --merge-lora (merge a LoRA checkpoint's adapters into its weights) is the one export there is".into(),
        );
    }
    if out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(format!(
            "--out {}: name a `.safetensors` file; the merged config is written beside it with the extension `.toml`",
            out.display()
        ));
    }
    let config_out = out.with_extension("toml");
    check_output_file(out, "--out", &[checkpoint], force).map_err(|e| e.to_string())?;
    check_output_file(&config_out, "the config beside --out", &[checkpoint], force)
        .map_err(|e| e.to_string())?;
    let device = device.device().map_err(|e| e.to_string())?;
    let config = export_merged(checkpoint, out, registry, &device).map_err(|e| e.to_string())?;
    println!(
        "merged weights written to {}, their config to {}",
        out.display(),
        config.display()
    );
    Ok(())
}
