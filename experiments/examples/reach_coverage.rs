//! Diagnostic: whether the reaches an OOD-position trial needs appear in the training
//! data, in two frames of reference. For every reach (from the start to the moment the
//! grip closes) it takes the acting hand's grasp point at each step: the scripted
//! expert's plan for robot demonstrations and trials, the hand of the human clips'
//! reaching phase. It then measures how far each trial's points lie from the nearest
//! point of a source, in the table's frame (absolute) and relative to the instructed
//! object (what a policy that reaches towards a known target point would need).
//!
//! `cargo run --release -p experiments --example reach_coverage -- CONFIG [OUT.png]`
//! (the figure: every reach's grasp points from above).

mod coverage;

use coverage::{config_and_figure, summary};
use std::path::Path;

use nalgebra::Point3;
use plotters::style::RGBColor;

use vlia_embodiments::aloha::Aloha;
use vlia_eval::figures::{TablePoints, table_map};
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::human_demo::ClipPhase;
use vlia_sim::scene::{Audience, Scene, Split};
use vlia_sim::sim::SimConfig;
use vlia_sim::world::{GazeWorld, human_clip, human_demo_config, robot_demo_scene};

/// One reach: the grasp point at each step, in the table's frame, and the object's place.
struct Reach {
    points: Vec<Point3<f64>>,
    target: Point3<f64>,
}

impl Reach {
    fn relative(&self) -> Vec<Point3<f64>> {
        self.points
            .iter()
            .map(|p| Point3::from(p - self.target))
            .collect()
    }
}

/// The scripted expert's reach on `scene`: the pinch of the arm that closes first, up to
/// the step where its gripper starts to close.
fn robot_reach(scene: &Scene, aloha: &Aloha, sim: &SimConfig) -> Result<Reach, String> {
    let plan = ScriptedExpert::plan(scene, aloha, sim, 1).map_err(|e| e.to_string())?;
    let trajectory = plan.trajectory();
    let gripper = |state: &[f32; 14], hand: vlia_core::Hand| match hand {
        vlia_core::Hand::Left => state[6],
        vlia_core::Hand::Right => state[13],
    };
    let closes = |hand| {
        trajectory
            .iter()
            .position(|s| gripper(s, hand) < sim.grasp_below)
    };
    let (hand, end) = vlia_core::Hand::BOTH
        .iter()
        .filter_map(|&h| closes(h).map(|t| (h, t)))
        .min_by_key(|&(_, t)| t)
        .ok_or("the expert's plan never closes a gripper")?;
    let points = trajectory[..end]
        .iter()
        .map(|s| {
            aloha
                .gripper_in_world(s, hand)
                .map(|(pose, _)| Point3::from(pose.translation.vector))
                .map_err(|e| e.to_string())
        })
        .collect::<Result<_, _>>()?;
    Ok(Reach {
        points,
        target: scene.target_object().position,
    })
}

/// Distance in centimetres from `p` to the nearest of `points`.
fn nearest_cm(p: &Point3<f64>, points: &[Point3<f64>]) -> f64 {
    points
        .iter()
        .map(|q| (p - q).norm_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt()
        * 100.0
}

fn main() -> Result<(), String> {
    let (config, config_path, out) = config_and_figure("reach_coverage", "reach_coverage.png")?;
    let out = out.as_str();
    let world = &config.world;
    let aloha = Aloha::new(vlia_core::LayoutKind::ZeroPad);
    let sim = GazeWorld::closed_loop(world).sim;
    let reaches = |seeds: std::ops::Range<u64>, split: Split| -> Result<Vec<Reach>, String> {
        seeds
            .map(|seed| robot_reach(&Scene::robot(seed, split), &aloha, &sim))
            .collect()
    };
    let demos: Vec<Reach> = (0..world.robot_demo_count())
        .map(|i| robot_reach(&robot_demo_scene(world, i), &aloha, &sim))
        .collect::<Result<_, _>>()?;
    let eval_seeds = |n: usize| config.eval.seed..config.eval.seed + n as u64;
    let id = reaches(eval_seeds(config.eval.trials_id), Split::Id)?;
    let ood = reaches(eval_seeds(config.eval.trials_ood), Split::OodPosition)?;

    let camera = *GazeWorld::renderer(world)
        .map_err(|e| e.to_string())?
        .intrinsics();
    let demo_config = human_demo_config(world);
    let human = |audience: Audience, n: usize| -> Result<Vec<Reach>, String> {
        (0..n)
            .map(|i| {
                let clip = human_clip(world, audience, i, &camera, &demo_config)
                    .map_err(|e| e.to_string())?;
                let points = (0..clip.frames.len())
                    .filter(|&t| clip.phase(t) == ClipPhase::Reaching)
                    .map(|t| clip.frames[t].grasp_point())
                    .collect();
                Ok(Reach {
                    points,
                    target: clip.scene.target_object().position,
                })
            })
            .collect()
    };
    let on_task = human(Audience::HumanOnTask, world.human_on_task_clips)?;
    let wild = human(Audience::HumanWild, world.human_wild_clips)?;

    let count = |r: &[Reach]| r.iter().map(|r| r.points.len()).sum::<usize>();
    println!(
        "{config_path}: reach points of {} robot demonstrations ({}), {} on-task ({}) and {} in-the-wild human clips ({}); {} ID and {} OOD-position trials",
        demos.len(),
        count(&demos),
        on_task.len(),
        count(&on_task),
        wild.len(),
        count(&wild),
        id.len(),
        ood.len()
    );
    println!(
        "distance from a trial's reach to the nearest point of a source (cm), min / median / max over trials, of the reach's median point and of its farthest"
    );
    let pool = |r: &[Reach], relative: bool| -> Vec<Point3<f64>> {
        r.iter()
            .flat_map(|r| {
                if relative {
                    r.relative()
                } else {
                    r.points.clone()
                }
            })
            .collect()
    };
    for relative in [false, true] {
        println!(
            "  {}",
            if relative {
                "relative to the instructed object"
            } else {
                "in the table's frame"
            }
        );
        let sources = [
            ("robot demos", pool(&demos, relative)),
            ("on-task human", pool(&on_task, relative)),
            ("in-the-wild human", pool(&wild, relative)),
        ];
        for (name, trials) in [("ID", &id), ("OOD position", &ood)] {
            for (source, points) in &sources {
                if points.is_empty() {
                    continue;
                }
                let (mut typical, mut worst): (Vec<f64>, Vec<f64>) = trials
                    .iter()
                    .filter(|trial| !trial.points.is_empty())
                    .map(|trial| {
                        let points_of_trial = if relative {
                            trial.relative()
                        } else {
                            trial.points.clone()
                        };
                        let mut d: Vec<f64> = points_of_trial
                            .iter()
                            .map(|p| nearest_cm(p, points))
                            .collect();
                        let (_, median, max) = summary(&mut d);
                        (median, max)
                    })
                    .unzip();
                let (lo, mid, hi) = summary(&mut typical);
                let (wlo, wmid, whi) = summary(&mut worst);
                println!(
                    "    {name:<13} to {source:<18} {lo:5.1} / {mid:5.1} / {hi:5.1}    farthest {wlo:5.1} / {wmid:5.1} / {whi:5.1}"
                );
            }
        }
    }
    // How much of an OOD-position reach leaves the robot data: points farther from every
    // demonstration's reach than the farthest point of any ID trial is.
    let demo_points = pool(&demos, false);
    let id_farthest = pool(&id, false)
        .iter()
        .map(|p| nearest_cm(p, &demo_points))
        .fold(0.0, f64::max);
    let ood_points = pool(&ood, false);
    let outside = ood_points
        .iter()
        .filter(|p| nearest_cm(p, &demo_points) > id_farthest)
        .count();
    println!(
        "  {outside} of {} OOD-position reach points lie farther than {id_farthest:.1} cm (the farthest ID trial point's distance) from every robot demonstration's reach",
        ood_points.len()
    );

    let from_above = |r: &[Reach], every: usize| -> Vec<(f64, f64)> {
        pool(r, false)
            .iter()
            .step_by(every)
            .map(|p| (p.x, p.y))
            .collect()
    };
    let (wild_xy, on_task_xy) = (from_above(&wild, 25), from_above(&on_task, 1));
    let (demos_xy, id_xy, ood_xy) = (
        from_above(&demos, 1),
        from_above(&id, 1),
        from_above(&ood, 1),
    );
    let set = |label, points, colour, size| TablePoints {
        label,
        points,
        colour,
        size,
        cross: false,
    };
    table_map(
        "grasp points while reaching, from above",
        &[
            set(
                "in-the-wild human clips (1 in 25)",
                &wild_xy,
                RGBColor(190, 190, 190),
                1,
            ),
            set("on-task human clips", &on_task_xy, RGBColor(40, 160, 60), 1),
            set("robot demonstrations", &demos_xy, RGBColor(31, 119, 180), 1),
            set("ID trials", &id_xy, RGBColor(0, 0, 0), 1),
            set("OOD-position trials", &ood_xy, RGBColor(214, 39, 40), 2),
        ],
        Path::new(out),
    )
    .map_err(|e| e.to_string())?;
    println!("figure: {out}");
    Ok(())
}
