//! GazeWorld's demonstrations as [`SampleSource`]s, one per training role: the
//! in-the-wild clips (pre-training), the on-task clips (post-training's human share) and
//! the robot demonstrations. Each owns its demonstrations and a renderer, so the trainer
//! holds sources, not the world.

use std::sync::Arc;

use crate::wrist_camera::WristCamera;

use vlia_core::sample_source::{SampleSource, TrainingSources};
use vlia_core::{CoreError, Embodiment, GazePoint, Result, Sample};
use vlia_embodiments::aloha::Aloha;

use crate::human_demo::ClipPhase;
use crate::render::Renderer;
use crate::robot_demo::RobotDemo;
use crate::world::{GazeWorld, PreparedClip};

/// Human clips rendered on demand.
#[derive(Debug)]
pub struct HumanClipSource {
    what: &'static str,
    clips: Vec<PreparedClip>,
    renderer: Renderer,
}

impl HumanClipSource {
    /// Clip `episode` of `clips` (`self.clips`: borrowing that field alone leaves the
    /// renderer free).
    fn clip<'a>(&self, clips: &'a [PreparedClip], episode: usize) -> Result<&'a PreparedClip> {
        clips
            .get(episode)
            .ok_or_else(|| CoreError::invalid(format!("{} has no clip {episode}", self.describe())))
    }
}

impl SampleSource for HumanClipSource {
    fn describe(&self) -> String {
        format!("GazeWorld {} ({} clips)", self.what, self.clips.len())
    }

    fn episode_lengths(&self) -> Vec<usize> {
        self.clips.iter().map(|c| c.clip.frames.len()).collect()
    }

    fn sample(&mut self, episode: usize, frame: usize, horizon: usize) -> Result<Sample> {
        let c = self.clip(&self.clips, episode)?;
        c.clip
            .sample(frame, horizon, &c.unified, &mut self.renderer)
    }

    fn sample_without_image(
        &mut self,
        episode: usize,
        frame: usize,
        horizon: usize,
    ) -> Result<Sample> {
        let c = self.clip(&self.clips, episode)?;
        c.clip.sample_without_image(frame, horizon, &c.unified)
    }

    fn is_intention_frame(&self, episode: usize, frame: usize) -> bool {
        self.clips
            .get(episode)
            .is_some_and(|c| c.clip.phase(frame) == ClipPhase::Intention)
    }
}

/// Robot demonstrations rendered on demand, in the run's robot layout.
#[derive(Debug)]
pub struct RobotDemoSource {
    demos: Vec<RobotDemo>,
    renderer: Renderer,
    aloha: Aloha,
    /// The layout samples are written in (zero padding or aligned).
    layout: Arc<dyn Embodiment>,
    /// Wrist cameras rendered with each sample (`world.cameras`).
    cameras: Vec<WristCamera>,
}

impl RobotDemoSource {
    /// Demo `episode` of `demos` (`self.demos`: borrowing that field alone leaves the
    /// renderer free).
    fn demo<'a>(&self, demos: &'a [RobotDemo], episode: usize) -> Result<&'a RobotDemo> {
        demos
            .get(episode)
            .ok_or_else(|| CoreError::invalid(format!("{} has no demo {episode}", self.describe())))
    }
}

impl SampleSource for RobotDemoSource {
    fn describe(&self) -> String {
        format!("GazeWorld robot demonstrations ({})", self.demos.len())
    }

    fn episode_lengths(&self) -> Vec<usize> {
        self.demos.iter().map(|d| d.frames.len()).collect()
    }

    fn sample(&mut self, episode: usize, frame: usize, horizon: usize) -> Result<Sample> {
        let demo = self.demo(&self.demos, episode)?;
        demo.sample(
            frame,
            horizon,
            self.layout.as_ref(),
            &mut self.renderer,
            &self.aloha,
            &self.cameras,
        )
    }

    fn sample_without_image(
        &mut self,
        episode: usize,
        frame: usize,
        horizon: usize,
    ) -> Result<Sample> {
        self.demo(&self.demos, episode)?
            .sample_without_image(frame, horizon, self.layout.as_ref())
    }

    fn oracle_intention(&self, episode: usize, frame: usize) -> Option<GazePoint> {
        self.demos
            .get(episode)?
            .oracle_intention(frame, &self.aloha, &self.renderer)
    }
}

impl GazeWorld {
    /// The world's demonstrations as training sources; robot samples are written in
    /// `robot`'s layout.
    pub fn into_sources(self, robot: Arc<dyn Embodiment>) -> TrainingSources {
        let GazeWorld {
            config,
            on_task,
            wild,
            robot: demos,
            renderer,
            aloha,
        } = self;
        let human = |what, clips| -> Box<dyn SampleSource> {
            Box::new(HumanClipSource {
                what,
                clips,
                renderer: renderer.clone(),
            })
        };
        TrainingSources {
            pretrain_human: human("in-the-wild clips", wild),
            posttrain_human: human("on-task clips", on_task),
            robot: Box::new(RobotDemoSource {
                demos,
                renderer,
                aloha,
                layout: robot,
                cameras: config.cameras,
            }),
        }
    }
}
