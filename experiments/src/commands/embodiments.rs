//! `vlia embodiments`: what the registry holds.

use vlia_core::{LayoutKind, Registry};

pub fn run(registry: &Registry, joints: bool) -> Result<(), String> {
    println!(
        "{:<12} {:>6} {:>6} {:>6}  {:<18} description",
        "name", "action", "state", "mask", "layouts"
    );
    for entry in registry.entries() {
        let body = registry
            .build(&entry.name, LayoutKind::ZeroPad)
            .or_else(|_| registry.build(&entry.name, entry.layouts[0]))
            .map_err(|e| format!("cannot build `{}`: {e}", entry.name))?;
        println!(
            "{:<12} {:>6} {:>6} {:>6}  {:<18} {}",
            entry.name,
            body.action_dim(),
            body.state_dim(),
            body.action_mask().count(),
            entry.layout_names(),
            entry.description
        );
        if joints {
            for (i, j) in body.joints().iter().enumerate() {
                println!(
                    "    {i:>2} {:<28} [{:>9.4}, {:>9.4}] {}",
                    j.name, j.lower, j.upper, j.unit
                );
            }
        }
    }
    Ok(())
}
