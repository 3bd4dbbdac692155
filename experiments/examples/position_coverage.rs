//! Diagnostic: where the instructed object stands in each data source of a config's
//! world (robot demonstrations, on-task and in-the-wild human clips) and in its
//! evaluation trials, seen from above, with how far each OOD-position trial's object
//! lies from the nearest object of each source. Tells whether the OOD-position split is
//! out of the robot data's reach while inside the human data's.
//!
//! `cargo run --release -p experiments --example position_coverage -- CONFIG [OUT.png]`

mod coverage;

use coverage::{config_and_figure, summary};
use std::path::Path;

use plotters::style::RGBColor;
use vlia_eval::figures::{TablePoints, table_map};
use vlia_sim::scene::{Audience, Scene, Split};
use vlia_sim::world::human_clip_scene;

/// (x, y) of a scene's instructed object, in metres on the table.
fn target(scene: &Scene) -> (f64, f64) {
    let p = scene.target_object().position;
    (p.x, p.y)
}

/// Distance from `p` to the nearest of `points`, in centimetres.
fn nearest_cm(p: (f64, f64), points: &[(f64, f64)]) -> f64 {
    points
        .iter()
        .map(|q| ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt() * 100.0)
        .fold(f64::INFINITY, f64::min)
}

fn main() -> Result<(), String> {
    let (config, config_path, out) =
        config_and_figure("position_coverage", "position_coverage.png")?;
    let out = out.as_str();
    let world = &config.world;
    let robot: Vec<_> = (0..world.robot_demos as u64)
        .map(|i| target(&Scene::robot(world.seed + i, Split::Id)))
        .collect();
    let human = |audience: Audience, n: usize| -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| target(&human_clip_scene(world, audience, i)))
            .collect()
    };
    let on_task = human(Audience::HumanOnTask, world.human_on_task_clips);
    let wild = human(Audience::HumanWild, world.human_wild_clips);
    let trials = |split: Split, n: usize| -> Vec<(f64, f64)> {
        (0..n as u64)
            .map(|i| target(&Scene::robot(config.eval.seed + i, split)))
            .collect()
    };
    let id = trials(Split::Id, config.eval.trials_id);
    let ood = trials(Split::OodPosition, config.eval.trials_ood);

    println!(
        "{config_path}: {} robot demonstrations, {} on-task and {} in-the-wild human clips; {} ID and {} OOD-position trials",
        robot.len(),
        on_task.len(),
        wild.len(),
        id.len(),
        ood.len()
    );
    println!(
        "distance from each trial's object to the nearest object of a source (cm): min / median / max"
    );
    for (name, trial) in [("ID", &id), ("OOD position", &ood)] {
        for (source, points) in [
            ("robot demos", &robot),
            ("on-task human", &on_task),
            ("in-the-wild human", &wild),
        ] {
            if trial.is_empty() || points.is_empty() {
                continue;
            }
            let mut d: Vec<f64> = trial.iter().map(|&p| nearest_cm(p, points)).collect();
            let (lo, mid, hi) = summary(&mut d);
            println!("  {name:<13} to {source:<18} {lo:5.1} / {mid:5.1} / {hi:5.1}");
        }
    }
    // How much human data stands where the robot demonstrations do not: objects farther
    // from every robot-demonstration object than the farthest ID trial is.
    let id_reach = id
        .iter()
        .map(|&p| nearest_cm(p, &robot))
        .fold(0.0, f64::max);
    for (source, points) in [("on-task human", &on_task), ("in-the-wild human", &wild)] {
        let outside = points
            .iter()
            .filter(|&&p| nearest_cm(p, &robot) > id_reach)
            .count();
        let near_ood = points
            .iter()
            .filter(|&&p| nearest_cm(p, &ood) <= 2.0)
            .count();
        println!(
            "  {source}: {outside} of {} objects farther than {id_reach:.1} cm (the farthest ID trial's distance) from every robot-demonstration object; {near_ood} within 2 cm of an OOD-position trial's",
            points.len()
        );
    }
    let set = |label, points, colour, size, cross| TablePoints {
        label,
        points,
        colour,
        size,
        cross,
    };
    table_map(
        "instructed object positions, from above",
        &[
            set(
                "in-the-wild human clips",
                &wild,
                RGBColor(175, 175, 175),
                2,
                false,
            ),
            set(
                "on-task human clips",
                &on_task,
                RGBColor(40, 160, 60),
                2,
                false,
            ),
            set(
                "robot demonstrations",
                &robot,
                RGBColor(31, 119, 180),
                3,
                false,
            ),
            set("ID trials", &id, RGBColor(0, 0, 0), 5, true),
            set("OOD-position trials", &ood, RGBColor(214, 39, 40), 6, true),
        ],
        Path::new(out),
    )
    .map_err(|e| e.to_string())?;
    println!("figure: {out}");
    Ok(())
}
