//! `vlia serve`: a checkpoint behind openpi's websocket protocol.

use std::path::Path;

use vlia_core::{DeviceChoice, Registry};
use vlia_serve::{ServeOptions, open, server};

pub fn run(
    registry: &Registry,
    checkpoint: &Path,
    config: Option<&Path>,
    addr: &str,
    options: &ServeOptions,
    device: DeviceChoice,
) -> Result<(), String> {
    let device = device.device().map_err(|e| e.to_string())?;
    let (policy, spec, info) =
        open(registry, checkpoint, config, &device, options).map_err(|e| e.to_string())?;
    let embodiments: Vec<_> = spec
        .embodiments
        .iter()
        .map(|e| {
            format!(
                "{} (state {}, actions {})",
                e.name, e.state_dim, e.action_dim
            )
        })
        .collect();
    let cameras = std::iter::once(&spec.image_key)
        .chain(&spec.views)
        .map(|key| format!("`images/{key}`"))
        .collect::<Vec<_>>()
        .join(", ");
    let size = spec.image_size;
    let running = server::start(policy, spec, info, addr).map_err(|e| e.to_string())?;
    eprintln!(
        "serving {} on ws://{} (GET /healthz answers OK): {}; cameras {cameras} (gaze camera first), any size, fitted to {}x{}",
        checkpoint.display(),
        running.addr,
        embodiments.join(", "),
        size.width,
        size.height
    );
    running.wait();
    Ok(())
}
