//! Robot demonstrations: the scripted expert run through the simulator, step by step, with
//! what a learner needs recorded (state, the command sent, where the objects were).
//! Images are rendered on demand from that record, so a demo costs kilobytes, not
//! megabytes.

use nalgebra::Point3;

use vlia_core::action_chunk::ChunkSteps;
use vlia_core::sample::Views;
use vlia_core::{
    Embodiment, GazeLabel, GazePoint, HandMask, Image, LayoutKind, Policy, Result, Sample,
};
use vlia_embodiments::aloha::Aloha;

use crate::bodies::{aloha_bodies, scene_bodies};
use crate::eval::{ClosedLoopConfig, observe, project_oracle};
use crate::expert::ScriptedExpert;
use crate::render::{Body, Renderer, Stage};
use crate::scene::{Scene, Split};
use crate::sim::{Outcome, RobotSim};
use crate::wrist_camera::{WristCamera, render_wrist_views};

/// One control step of a demonstration.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotFrame {
    /// Native ALOHA state before the step.
    pub state: Vec<f32>,
    /// The command the expert sent at this step.
    pub command: Vec<f32>,
    pub object_positions: Vec<Point3<f64>>,
}

/// A whole demonstration.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDemo {
    pub scene: Scene,
    pub frames: Vec<RobotFrame>,
    pub success: bool,
}

/// Records the expert on the robot scene of `seed` (robot data is in distribution: split
/// [`Split::Id`]).
pub fn record_robot_demo(
    seed: u64,
    config: &ClosedLoopConfig,
    renderer: &mut Renderer,
) -> Result<RobotDemo> {
    record_expert_episode(Scene::robot(seed, Split::Id), config, renderer)
}

/// Records the expert on any scene (previews use other splits).
pub fn record_expert_episode(
    scene: Scene,
    config: &ClosedLoopConfig,
    renderer: &mut Renderer,
) -> Result<RobotDemo> {
    let aloha = Aloha::new(LayoutKind::ZeroPad);
    let mut expert = ScriptedExpert::plan(&scene, &aloha, &config.sim, 1)?;
    let mut sim = RobotSim::new(scene.clone(), aloha, config.sim);
    let mut frames = Vec::new();
    while *sim.outcome() == Outcome::Running && sim.steps() < config.max_steps {
        // The scripted expert plans from the scene, not from wrist images.
        let observation = observe(&sim, renderer, &[])?;
        let output = expert
            .infer(&observation)
            .map_err(|e| vlia_core::CoreError::invalid(e.to_string()))?;
        let command = output.actions[0].clone();
        frames.push(RobotFrame {
            state: sim.state().to_vec(),
            command: command.clone(),
            object_positions: sim.object_positions().to_vec(),
        });
        sim.step(&command)?;
    }
    Ok(RobotDemo {
        scene,
        frames,
        success: *sim.outcome() == Outcome::Success,
    })
}

impl RobotDemo {
    /// The head-camera image of frame `t`.
    pub fn render(&self, t: usize, renderer: &mut Renderer, aloha: &Aloha) -> Image {
        let (stage, bodies, _) = self.stage_and_bodies(t, aloha);
        renderer.render(&stage, &bodies, &aloha.rig().world_from_camera)
    }

    /// The images of `cameras` at frame `t`.
    pub fn wrist_views(
        &self,
        t: usize,
        renderer: &mut Renderer,
        aloha: &Aloha,
        cameras: &[WristCamera],
    ) -> Result<Views> {
        let (stage, bodies, frame) = self.stage_and_bodies(t, aloha);
        render_wrist_views(cameras, renderer, &stage, &bodies, aloha, &frame.state)
    }

    fn stage_and_bodies(&self, t: usize, aloha: &Aloha) -> (Stage, Vec<Body>, &RobotFrame) {
        let frame = &self.frames[t.min(self.frames.len() - 1)];
        let mut bodies = scene_bodies(&self.scene, &frame.object_positions);
        bodies.extend(aloha_bodies(aloha, &frame.state));
        (self.scene.stage(), bodies, frame)
    }

    /// The oracle intention at frame `t`: where the head camera sees the instructed
    /// object, or the plate once the object has left its spot (it is held or placed), as
    /// a person's eyes would look.
    pub fn oracle_intention(
        &self,
        t: usize,
        aloha: &Aloha,
        renderer: &Renderer,
    ) -> Option<GazePoint> {
        let frame = &self.frames[t.min(self.frames.len().saturating_sub(1))];
        let target = self.scene.target;
        let moved =
            (frame.object_positions[target] - self.scene.objects[target].position).norm() > 1e-3;
        project_oracle(
            aloha,
            renderer,
            frame.object_positions[target],
            self.scene.plate,
        )
        .looked_at(moved)
    }

    /// The training sample at frame `t`: state at `t`, the next `horizon` commands (the
    /// last one repeated past the end, flagged as padding), no gaze. `embodiment` chooses the layout.
    pub fn sample(
        &self,
        t: usize,
        horizon: usize,
        embodiment: &dyn Embodiment,
        renderer: &mut Renderer,
        aloha: &Aloha,
        cameras: &[WristCamera],
    ) -> Result<Sample> {
        let mut sample = self.sample_without_image(t, horizon, embodiment)?;
        sample.image = self.render(t, renderer, aloha);
        sample.views = self.wrist_views(t, renderer, aloha, cameras)?;
        Ok(sample)
    }

    /// [`RobotDemo::sample`] without rendering: its image is [`Image::placeholder`].
    pub fn sample_without_image(
        &self,
        t: usize,
        horizon: usize,
        embodiment: &dyn Embodiment,
    ) -> Result<Sample> {
        let last = self.frames.len() - 1;
        let frame = &self.frames[t.min(last)];
        let steps = ChunkSteps::new(t.min(last), horizon, last);
        let actions = steps
            .frames
            .iter()
            .map(|&f| embodiment.to_unified(&self.frames[f].command))
            .collect::<Result<Vec<_>>>()?;
        Ok(Sample {
            image: Image::placeholder(),
            views: Default::default(),
            instruction: self.scene.instruction.clone(),
            embodiment: embodiment.name().to_string(),
            state: embodiment.to_unified(&frame.state)?,
            actions,
            action_mask: embodiment.action_mask(),
            hand_masks: vec![HandMask::BOTH; horizon],
            action_is_pad: steps.is_pad,
            gaze: GazeLabel::MISSING,
        })
    }
}
