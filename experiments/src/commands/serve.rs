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
    let image = (spec.image_size, spec.image_key.clone());
    let running = server::start(policy, spec, info, addr).map_err(|e| e.to_string())?;
    eprintln!(
        "serving {} on ws://{} (GET /healthz answers OK): {}; head camera `images/{}` at {}x{}",
        checkpoint.display(),
        running.addr,
        embodiments.join(", "),
        image.1,
        image.0.width,
        image.0.height
    );
    running.wait();
    Ok(())
}
