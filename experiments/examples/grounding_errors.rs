//! What the wrong intention predictions pick. On held-out intention frames (eyes on the
//! named object, hand at rest), each predicted point is assigned to the nearest object
//! or the plate, and the wrong picks are sorted by how the picked object relates to the
//! named one: same colour (shape confused), same shape (colour confused), neither, or
//! the plate. Shape confusions point at perception (objects are a few pixels wide),
//! "neither" at the instruction being ignored.
//!
//! `cargo run --release -p experiments --example grounding_errors -- CHECKPOINT CONFIG`

use vlia_core::config_load::load_config;
use vlia_core::gaze::nearest_candidate;
use vlia_eval::offline::{held_out_world, predict};
use vlia_sim::human_demo::ClipPhase;
use vlia_train::RunSetup;
use vlia_train::TrainedPolicy;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(checkpoint), Some(config_path)) = (args.first(), args.get(1)) else {
        return Err("usage: grounding_errors CHECKPOINT CONFIG".into());
    };
    let registry = vlia_embodiments::builtin_registry();
    let config = load_config(config_path.as_ref(), &registry).map_err(|e| e.to_string())?;
    let setup = RunSetup::new(&config, &registry).map_err(|e| e.to_string())?;
    let device = burn::prelude::Device::flex();
    let (model, stats) = TrainedPolicy::load_into(checkpoint.as_ref(), setup.clone(), &device)
        .map(|t| (t.model, t.stats))
        .map_err(|e| e.to_string())?;
    let mut world = held_out_world(&setup).map_err(|e| e.to_string())?;
    let predictions =
        predict(&setup, &model, &stats, &mut world, true, &device).map_err(|e| e.to_string())?;
    let (mut right, mut same_colour, mut same_shape, mut neither, mut plate) = (0, 0, 0, 0, 0);
    let (mut with_same_colour, mut right_with_same_colour) = (0, 0);
    // The ceiling: how often the recorded label itself is nearest to the named object.
    let mut label_right = 0;
    for p in predictions
        .iter()
        .filter(|p| p.phase == ClipPhase::Intention && p.sample.gaze.valid)
    {
        let Some(gaze) = p.gaze else { continue };
        let objects = &world.on_task[p.clip].clip.scene.objects;
        let named = objects[p.named_object].kind;
        let picked = nearest_candidate(gaze, &p.candidates);
        label_right += usize::from(
            nearest_candidate(p.sample.gaze.point, &p.candidates) == Some(p.named_object),
        );
        let has_twin = objects
            .iter()
            .enumerate()
            .any(|(i, o)| i != p.named_object && o.kind.colour == named.colour);
        with_same_colour += usize::from(has_twin);
        match picked {
            Some(i) if i == p.named_object => {
                right += 1;
                right_with_same_colour += usize::from(has_twin);
            }
            Some(i) if i == objects.len() => plate += 1,
            Some(i) if objects[i].kind.colour == named.colour => same_colour += 1,
            Some(i) if objects[i].kind.shape == named.shape => same_shape += 1,
            _ => neither += 1,
        }
    }
    let total = right + same_colour + same_shape + neither + plate;
    let pct = |n: usize| 100.0 * n as f64 / total.max(1) as f64;
    println!(
        "{total} held-out intention frames; the recorded label is nearest to the named object in {:.1}% (the ceiling); the predicted point is nearest to:",
        pct(label_right)
    );
    println!(
        "  the named object                         {:5.1}%",
        pct(right)
    );
    println!(
        "  another object of its colour (shape)     {:5.1}%",
        pct(same_colour)
    );
    println!(
        "  another object of its shape (colour)     {:5.1}%",
        pct(same_shape)
    );
    println!(
        "  an object sharing neither                {:5.1}%",
        pct(neither)
    );
    println!(
        "  the plate                                {:5.1}%",
        pct(plate)
    );
    println!(
        "  frames whose scene has a same-colour twin: {:.1}% (named object chosen in {right_with_same_colour} of {with_same_colour})",
        pct(with_same_colour)
    );
    Ok(())
}
