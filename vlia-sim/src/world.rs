//! GazeWorld as a data source: the configured human and robot demonstrations, turned into
//! training [`Sample`]s through the embodiments' `to_unified`. Demonstrations are kept as
//! compact records and frames are rendered when a sample is asked for (~0.1 ms at 64x64),
//! so memory stays small and training is never data-bound.

use crate::config::WorldConfig;
use vlia_core::camera::PinholeIntrinsics;
use vlia_core::{CoreError, Embodiment, GazePoint, ImageSize, Result, Sample, UnifiedVector};
use vlia_embodiments::aloha::Aloha;

use crate::eval::ClosedLoopConfig;
use crate::human_demo::{HumanClip, HumanDemoConfig, generate_clip_in};
use crate::render::Renderer;
use crate::robot_demo::{RobotDemo, record_expert_episode};
use crate::scene::{Audience, Scene, Split};
use crate::sim::SimConfig;

/// Which demonstrations a sample comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    HumanOnTask,
    HumanWild,
    Robot,
}

/// A human clip with its unified hand vectors (computed once).
#[derive(Clone, Debug)]
pub struct PreparedClip {
    pub clip: HumanClip,
    pub unified: Vec<UnifiedVector>,
}

/// The generated demonstrations of one `[world]` config.
#[derive(Clone, Debug)]
pub struct GazeWorld {
    pub config: WorldConfig,
    pub on_task: Vec<PreparedClip>,
    pub wild: Vec<PreparedClip>,
    pub robot: Vec<RobotDemo>,
    pub(crate) renderer: Renderer,
    pub(crate) aloha: Aloha,
}

/// Seeds of the two human sources are offset so that they never share a scene.
const WILD_SEED_OFFSET: u64 = 1 << 32;

/// The first seed of `audience`'s human clips.
fn human_seed(config: &WorldConfig, audience: Audience) -> u64 {
    match audience {
        Audience::HumanWild => config.seed + WILD_SEED_OFFSET,
        _ => config.seed,
    }
}

/// The scene of human clip `i` of `audience` (on-task or in the wild): scene
/// `i / tasks_per_scene` of the audience's seed range, naming the scene's
/// `i % tasks_per_scene`-th object (the scene's own target first). With one task per
/// scene, clip `i` is scene `i`.
pub fn human_clip_scene(config: &WorldConfig, audience: Audience, i: usize) -> Scene {
    let first = human_seed(config, audience);
    let tasks = config.tasks_per_scene.max(1);
    let scene = Scene::sample(first + (i / tasks) as u64, Split::Id, audience);
    match i % tasks {
        0 => scene,
        task => scene
            .with_target_for(task % scene.objects.len(), audience, first + i as u64)
            .unwrap_or(scene),
    }
}

/// Human clip `i` of `audience`: the scene of [`human_clip_scene`], with the hand, timing
/// and eyes of the `i`-th seed of the audience's range, gaze in pixels of `camera`.
pub fn human_clip(
    config: &WorldConfig,
    audience: Audience,
    i: usize,
    camera: &PinholeIntrinsics,
    demo_config: &HumanDemoConfig,
) -> Result<HumanClip> {
    let scene = human_clip_scene(config, audience, i);
    generate_clip_in(
        scene,
        human_seed(config, audience) + i as u64,
        camera,
        demo_config,
    )
}

/// The scene of robot demonstration `i`: the in-distribution ones first, then
/// `robot_demos_ood_position` on OOD-position scenes.
pub fn robot_demo_scene(config: &WorldConfig, i: usize) -> Scene {
    let split = if i < config.robot_demos {
        Split::Id
    } else {
        Split::OodPosition
    };
    Scene::robot(config.seed + i as u64, split)
}

/// The human-clip settings `config` sets (the rest are the defaults).
pub fn human_demo_config(config: &WorldConfig) -> HumanDemoConfig {
    HumanDemoConfig {
        first_look_s: (config.first_look_s[0], config.first_look_s[1]),
        eye_hand_latency_s: (config.eye_hand_latency_s[0], config.eye_hand_latency_s[1]),
        ..HumanDemoConfig::default()
    }
}

impl GazeWorld {
    /// The closed-loop settings of `config`.
    pub fn closed_loop(config: &WorldConfig) -> ClosedLoopConfig {
        ClosedLoopConfig {
            execute_steps: config.execute_steps,
            max_steps: config.max_steps,
            sim: SimConfig::default(),
            oracle_intention: false,
            cameras: config.cameras.clone(),
            trace_episodes: 0,
        }
    }

    /// A renderer for `config`'s images.
    pub fn renderer(config: &WorldConfig) -> Result<Renderer> {
        Renderer::new(
            ImageSize::new(config.image_size, config.image_size)?,
            config.fov_deg,
        )
    }

    /// Generates every demonstration; `progress` is called after each one with
    /// (done, total).
    pub fn generate(config: &WorldConfig, mut progress: impl FnMut(usize, usize)) -> Result<Self> {
        let mut renderer = Self::renderer(config)?;
        let camera: PinholeIntrinsics = *renderer.intrinsics();
        let demo_config = human_demo_config(config);
        let total = config.demonstrations();
        let mut done = 0;
        let prepare = |i: usize, audience: Audience| -> Result<PreparedClip> {
            let clip = human_clip(config, audience, i, &camera, &demo_config)?;
            let unified = clip.unified()?;
            Ok(PreparedClip { clip, unified })
        };
        let mut on_task = Vec::with_capacity(config.human_on_task_clips);
        for i in 0..config.human_on_task_clips {
            let audience = Audience::HumanOnTask;
            on_task.push(prepare(i, audience)?);
            done += 1;
            progress(done, total);
        }
        let mut wild = Vec::with_capacity(config.human_wild_clips);
        for i in 0..config.human_wild_clips {
            let audience = Audience::HumanWild;
            wild.push(prepare(i, audience)?);
            done += 1;
            progress(done, total);
        }
        let closed_loop = Self::closed_loop(config);
        let mut robot = Vec::with_capacity(config.robot_demo_count());
        for i in 0..config.robot_demo_count() {
            let demo =
                record_expert_episode(robot_demo_scene(config, i), &closed_loop, &mut renderer)?;
            if !demo.success {
                let (seed, split) = (config.seed + i as u64, demo.scene.split);
                return Err(CoreError::invalid(format!(
                    "the scripted expert failed robot demo {i} (seed {seed}, {}): {} steps were not enough",
                    split.name(),
                    config.max_steps
                )));
            }
            robot.push(demo);
            done += 1;
            progress(done, total);
        }
        Ok(GazeWorld {
            config: config.clone(),
            on_task,
            wild,
            robot,
            renderer,
            aloha: Aloha::new(vlia_core::LayoutKind::ZeroPad),
        })
    }

    /// Number of frames (= samples) a source holds, per demonstration.
    pub fn frames(&self, source: Source) -> Vec<usize> {
        match source {
            Source::HumanOnTask => self.on_task.iter().map(|c| c.clip.frames.len()).collect(),
            Source::HumanWild => self.wild.iter().map(|c| c.clip.frames.len()).collect(),
            Source::Robot => self.robot.iter().map(|d| d.frames.len()).collect(),
        }
    }

    /// The sample at frame `t` of demonstration `index` of `source`. Robot samples use
    /// `robot` for their layout (zero padding or aligned).
    pub fn sample(
        &mut self,
        source: Source,
        index: usize,
        t: usize,
        horizon: usize,
        robot: &dyn Embodiment,
    ) -> Result<Sample> {
        let missing = || CoreError::invalid(format!("{source:?} has no demonstration {index}"));
        match source {
            Source::HumanOnTask | Source::HumanWild => {
                let clips = if source == Source::HumanOnTask {
                    &self.on_task
                } else {
                    &self.wild
                };
                let c = clips.get(index).ok_or_else(missing)?;
                c.clip.sample(t, horizon, &c.unified, &mut self.renderer)
            }
            Source::Robot => {
                let demo = self.robot.get(index).ok_or_else(missing)?;
                demo.sample(
                    t,
                    horizon,
                    robot,
                    &mut self.renderer,
                    &self.aloha,
                    &self.config.cameras,
                )
            }
        }
    }

    /// The oracle intention of robot demo `index` at frame `t` (see
    /// [`RobotDemo::oracle_intention`]).
    pub fn robot_oracle(&self, index: usize, t: usize) -> Option<GazePoint> {
        self.robot
            .get(index)?
            .oracle_intention(t, &self.aloha, &self.renderer)
    }

    /// Every `stride`-th sample of a source, in order.
    pub fn samples(
        &mut self,
        source: Source,
        horizon: usize,
        stride: usize,
        robot: &dyn Embodiment,
    ) -> Result<Vec<Sample>> {
        let stride = stride.max(1);
        let lengths = self.frames(source);
        let mut out = Vec::new();
        for (index, n) in lengths.into_iter().enumerate() {
            for t in (0..n).step_by(stride) {
                out.push(self.sample(source, index, t, horizon, robot)?);
            }
        }
        Ok(out)
    }
}
