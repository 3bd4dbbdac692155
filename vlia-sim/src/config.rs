//! `[world]`: GazeWorld's data generation (scenes, clips, demonstrations, the eye-hand
//! timing of its human clips) and its closed-loop settings.

use std::ops::Range;

use serde::{Deserialize, Serialize};
use vlia_core::config::{ConfigChecker, ConfigProblem};

use crate::wrist_camera::WristCamera;

/// `[world]`: the embedded GazeWorld benchmark's data generation and closed-loop settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    /// Side of the square head-camera images, pixels.
    pub image_size: u32,
    /// Horizontal field of view of the head camera, degrees.
    pub fov_deg: f64,
    /// First scene seed of generated demonstrations (robot demos use `seed .. seed +
    /// robot_demos + robot_demos_ood_position`).
    pub seed: u64,
    /// On-task human demonstrations (post-training).
    pub human_on_task_clips: usize,
    /// In-the-wild human clips (pre-training).
    pub human_wild_clips: usize,
    /// Robot (ALOHA) demonstrations, in distribution only (the paper: 10 robot vs 50 human).
    pub robot_demos: usize,
    /// A diagnostic, not a benchmark setting: robot demonstrations on OOD-position scenes,
    /// recorded after the `robot_demos` (seeds `seed + robot_demos ..`). It puts robot
    /// data where the OOD-position split is meant to be out of its range, so a run with
    /// it measures what robot data there would buy (an oracle), not generalisation. Absent: none.
    #[serde(skip_serializing_if = "is_zero")]
    pub robot_demos_ood_position: usize,
    /// Human clips per scene, each naming another of its objects (1 = every clip has a
    /// scene of its own). Above 1, the same table is seen with different instructions,
    /// as a real kitchen is, so a model cannot tell the gaze target from the scene
    /// alone and must read the instruction. Held-out clips always use 1.
    pub tasks_per_scene: usize,
    /// Range of the first look's length in human clips, seconds (its labels are invalid).
    pub first_look_s: [f64; 2],
    /// Range of the time from the eyes' landing on the named object to the hand's
    /// movement onset, seconds (Land, Mennie & Rusted 1999: 0.56 s mean lead).
    pub eye_hand_latency_s: [f64; 2],
    /// Actions of each chunk executed before the policy is queried again.
    pub execute_steps: usize,
    /// Step budget of a closed-loop episode (30 steps per second).
    pub max_steps: usize,
    /// Wrist cameras rendered besides the head camera for robot frames (demonstrations
    /// and closed-loop episodes), for a model whose `model.cameras` lists them; human
    /// clips have the egocentric camera only.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<WristCamera>,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            image_size: 64,
            fov_deg: 60.0,
            seed: 0,
            human_on_task_clips: 50,
            human_wild_clips: 200,
            robot_demos: 10,
            robot_demos_ood_position: 0,
            tasks_per_scene: 1,
            first_look_s: [0.1, 0.2],
            eye_hand_latency_s: [0.4, 0.7],
            execute_steps: 8,
            max_steps: 300,
            cameras: Vec::new(),
        }
    }
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The most demonstrations of one kind GazeWorld generates.
const MAX_DEMONSTRATIONS: usize = 100_000;

impl WorldConfig {
    /// Every robot demonstration: in distribution, then at OOD positions.
    pub fn robot_demo_count(&self) -> usize {
        self.robot_demos + self.robot_demos_ood_position
    }

    /// Every clip and demonstration generation makes (for progress bars).
    pub fn demonstrations(&self) -> usize {
        self.human_on_task_clips + self.human_wild_clips + self.robot_demo_count()
    }

    /// No robot demonstrations (a run whose robot data comes from elsewhere, or none).
    pub fn without_robot_demos(mut self) -> Self {
        self.robot_demos = 0;
        self.robot_demos_ood_position = 0;
        self
    }

    /// `horizon` is the model's action horizon; `eval_seeds` the scene seeds evaluation
    /// draws (none may be a demonstration's).
    pub fn check(&self, horizon: usize, eval_seeds: Range<u64>, problems: &mut Vec<ConfigProblem>) {
        let mut c = ConfigChecker {
            prefix: "world",
            problems,
        };
        c.check((16..=1024).contains(&self.image_size), "image_size", || {
            format!("must be in [16, 1024] pixels, got {}", self.image_size)
        });
        c.in_range("fov_deg", self.fov_deg, 10.0, 120.0);
        for (key, [lo, hi]) in [
            ("first_look_s", self.first_look_s),
            ("eye_hand_latency_s", self.eye_hand_latency_s),
        ] {
            c.check(
                lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 2.0,
                key,
                || {
                    format!(
                        "must be [min, max] with 0 <= min <= max <= 2 seconds, got [{lo}, {hi}]"
                    )
                },
            );
        }
        // Demonstrations are generated and kept in memory (tens of KB each): a bound well
        // above the ablation's thousands, refused before generation starts.
        for (key, count) in [
            ("human_on_task_clips", self.human_on_task_clips),
            ("human_wild_clips", self.human_wild_clips),
            ("robot_demos", self.robot_demos),
            ("robot_demos_ood_position", self.robot_demos_ood_position),
        ] {
            c.check(count <= MAX_DEMONSTRATIONS, key, || {
                format!("must be at most {MAX_DEMONSTRATIONS}, got {count}")
            });
        }
        c.at_least("execute_steps", self.execute_steps, 1);
        c.at_least("tasks_per_scene", self.tasks_per_scene, 1);
        // Only meaningful with a valid horizon (a zero horizon is reported on its own).
        c.check(
            horizon == 0 || self.execute_steps <= horizon,
            "execute_steps",
            || {
                format!(
                    "cannot exceed model.horizon ({}), got {}",
                    horizon, self.execute_steps
                )
            },
        );
        c.at_least("max_steps", self.max_steps, 1);
        for (i, camera) in self.cameras.iter().enumerate() {
            c.check(!self.cameras[..i].contains(camera), "cameras", || {
                format!("`{}` is listed twice", camera.name())
            });
        }
        // Evaluation scenes must never be the scenes robot demonstrations were recorded on.
        let demos = self.seed..self.seed.saturating_add(self.robot_demo_count() as u64);
        let trials = eval_seeds;
        c.check(demos.end <= trials.start || trials.end <= demos.start, "seed", || {
            format!(
                "robot demo seeds {demos:?} overlap the evaluation seeds {trials:?} (eval.seed): move one of them"
            )
        });
    }
}
