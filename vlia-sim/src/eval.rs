//! Closed-loop evaluation: a [`Policy`] drives the simulated ALOHA from rendered
//! observations, executing the first `execute_steps` actions of each chunk before asking
//! again, until success, failure or the step limit. The scripted expert, random baselines
//! and learned models all go through this same code.

use nalgebra::Point3;

use vlia_core::gaze::nearest_candidate;
use vlia_core::{CoreError, GazePoint, Observation, Policy, Result};
use vlia_embodiments::aloha::Aloha;

use crate::render::Renderer;
use crate::scene::{Scene, Split};
use crate::sim::{Outcome, RobotSim, SimConfig, check_chunk};
use crate::trace::{ChunkQuery, EpisodeTrace, TraceStep};
use crate::wrist_camera::{WristCamera, render_wrist_views};

/// Settings of closed-loop episodes.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedLoopConfig {
    /// Actions of each chunk executed before the policy is asked again.
    pub execute_steps: usize,
    /// Step budget of an episode (at 30 fps, 300 steps are 10 s).
    pub max_steps: usize,
    pub sim: SimConfig,
    /// Give the policy the oracle intention with each observation (the instructed
    /// object's projection, the plate's once the object is held), as a human's eyes
    /// would show it; the policy acts on it instead of predicting one.
    pub oracle_intention: bool,
    /// Wrist cameras the policy sees besides the head camera.
    pub cameras: Vec<WristCamera>,
    /// Episodes of each split, from the first, that keep an [`EpisodeTrace`] (for videos
    /// and recordings).
    pub trace_episodes: usize,
}

impl Default for ClosedLoopConfig {
    fn default() -> Self {
        ClosedLoopConfig {
            execute_steps: 8,
            max_steps: 300,
            sim: SimConfig::default(),
            oracle_intention: false,
            cameras: Vec::new(),
            trace_episodes: 0,
        }
    }
}

/// The "oracle intention" of a frame: where the instructed object and the plate appear in
/// the image. For scoring, and as the given intention of oracle evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OracleIntention {
    pub target: Option<GazePoint>,
    pub plate: Option<GazePoint>,
}

/// A predicted gaze point and the oracle of the same frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntentionRecord {
    pub predicted: GazePoint,
    pub oracle: OracleIntention,
}

/// Where the scene's objects and the plate appear in the head camera on an episode's
/// first frame, before anything has moved: which of them the first predicted gaze
/// points at.
#[derive(Clone, Debug, PartialEq)]
pub struct FirstFrameLayout {
    /// Each object's projection, in the scene's order (`None` behind the camera).
    pub objects: Vec<Option<GazePoint>>,
    /// The instructed object's index in `objects`.
    pub target: usize,
    pub plate: Option<GazePoint>,
}

/// What a gaze point is taken to look at: the nearest of the scene's objects and the
/// plate, as the offline *named object chosen* scores human frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LookedAt {
    NamedObject,
    OtherObject,
    Plate,
}

impl FirstFrameLayout {
    pub fn of(sim: &RobotSim, renderer: &Renderer) -> Self {
        let project = head_camera_projection(sim.aloha(), renderer);
        FirstFrameLayout {
            objects: sim.object_positions().iter().map(|&p| project(p)).collect(),
            target: sim.scene().target,
            plate: project(sim.scene().plate),
        }
    }

    /// What `gaze` looks at (`None` when nothing projects into the image plane).
    pub fn looked_at(&self, gaze: GazePoint) -> Option<LookedAt> {
        let mut candidates = self.objects.clone();
        candidates.push(self.plate);
        nearest_candidate(gaze, &candidates).map(|i| {
            if i == self.target {
                LookedAt::NamedObject
            } else if i == self.objects.len() {
                LookedAt::Plate
            } else {
                LookedAt::OtherObject
            }
        })
    }
}

/// How one episode went.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeResult {
    pub success: bool,
    pub steps: usize,
    pub failure: Option<String>,
    /// Whether a gripper held the instructed object at some step.
    pub grasped_target: bool,
    /// The closest the nearer pinch point came to the instructed object's centre before
    /// it was held, metres (dense progress where successes are rare).
    pub closest_approach_m: f64,
    /// Every gaze the policy predicted, with the oracle of that frame.
    pub intention: Vec<IntentionRecord>,
    /// The objects and the plate in the head camera at the start.
    pub first_frame: FirstFrameLayout,
    /// Every step, where it was asked for.
    pub trace: Option<EpisodeTrace>,
}

/// The episodes of one split.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitResult {
    pub split: Split,
    pub successes: usize,
    pub episodes: Vec<EpisodeResult>,
}

impl SplitResult {
    pub fn trials(&self) -> usize {
        self.episodes.len()
    }
}

impl OracleIntention {
    /// Where a person's eyes would be: on the instructed object until it is taken, then
    /// on the plate.
    pub fn looked_at(&self, object_taken: bool) -> Option<GazePoint> {
        if object_taken {
            self.plate
        } else {
            self.target
        }
    }
}

/// Projects the instructed object at `target` and the `plate` into `aloha`'s head camera.
pub fn project_oracle(
    aloha: &Aloha,
    renderer: &Renderer,
    target: Point3<f64>,
    plate: Point3<f64>,
) -> OracleIntention {
    let project = head_camera_projection(aloha, renderer);
    OracleIntention {
        target: project(target),
        plate: project(plate),
    }
}

/// World points into the robot's head-camera pixels.
fn head_camera_projection<'a>(
    aloha: &Aloha,
    renderer: &'a Renderer,
) -> impl Fn(Point3<f64>) -> Option<GazePoint> + 'a {
    let camera_from_world = aloha.rig().world_from_camera.inverse();
    move |p| renderer.intrinsics().project(&(camera_from_world * p))
}

/// Projects the target object and the plate into the robot's head camera.
pub fn oracle_intention(sim: &RobotSim, renderer: &Renderer) -> OracleIntention {
    project_oracle(
        sim.aloha(),
        renderer,
        sim.object_positions()[sim.scene().target],
        sim.scene().plate,
    )
}

/// Renders the robot's current observation: the head camera and `cameras`.
pub fn observe(
    sim: &RobotSim,
    renderer: &mut Renderer,
    cameras: &[WristCamera],
) -> Result<Observation> {
    let scene = sim.scene();
    let (stage, bodies) = (scene.stage(), sim.bodies());
    let image = renderer.render(&stage, &bodies, &sim.aloha().rig().world_from_camera);
    let views = render_wrist_views(cameras, renderer, &stage, &bodies, sim.aloha(), sim.state())?;
    Ok(Observation {
        image,
        views,
        instruction: scene.instruction.clone(),
        embodiment: vlia_embodiments::aloha::NAME.into(),
        state: sim.state().to_vec(),
        intention: None,
    })
}

fn trace_step(sim: &RobotSim) -> Result<TraceStep> {
    let pinch = |hand| {
        sim.aloha()
            .gripper_in_world(sim.state(), hand)
            .map(|(pose, _)| Point3::from(pose.translation.vector))
    };
    Ok(TraceStep {
        bodies: sim.bodies(),
        state: sim.state().to_vec(),
        pinch: [
            pinch(vlia_core::Hand::Left)?,
            pinch(vlia_core::Hand::Right)?,
        ],
        target: sim.object_positions()[sim.scene().target],
        holds_target: sim.holds_target(),
    })
}

/// Runs one episode of `scene` under `policy`, keeping its [`EpisodeTrace`] when `traced`.
pub fn run_episode(
    scene: &Scene,
    policy: &mut dyn Policy,
    renderer: &mut Renderer,
    config: &ClosedLoopConfig,
    traced: bool,
) -> Result<EpisodeResult> {
    if config.execute_steps == 0 {
        return Err(CoreError::invalid("execute_steps must be at least 1"));
    }
    let mut sim = RobotSim::new(
        scene.clone(),
        Aloha::new(vlia_core::LayoutKind::ZeroPad),
        config.sim,
    );
    policy.reset();
    let first_frame = FirstFrameLayout::of(&sim, renderer);
    let mut intention = Vec::new();
    let mut grasped_target = false;
    let mut closest_approach_m = sim.pinch_to_target()?;
    let mut trace = if traced {
        Some(EpisodeTrace {
            scene: scene.clone(),
            steps: vec![trace_step(&sim)?],
            queries: Vec::new(),
            actions: Vec::new(),
        })
    } else {
        None
    };
    while *sim.outcome() == Outcome::Running {
        if sim.steps() >= config.max_steps {
            sim.fail("ran out of steps");
            break;
        }
        let mut observation = observe(&sim, renderer, &config.cameras)?;
        if config.oracle_intention {
            observation.intention = oracle_intention(&sim, renderer).looked_at(sim.holds_target());
        }
        let output = policy
            .infer(&observation)
            .map_err(|e| CoreError::invalid(format!("the policy failed: {e}")))?;
        check_chunk(&output.actions, observation.state.len())?;
        if let Some(predicted) = output.gaze {
            intention.push(IntentionRecord {
                predicted,
                oracle: oracle_intention(&sim, renderer),
            });
        }
        if let Some(trace) = &mut trace {
            trace.queries.push(ChunkQuery {
                step: sim.steps(),
                gaze: output.gaze,
                given_intention: observation.intention,
                actions: output.actions.clone(),
            });
        }
        for action in output.actions.iter().take(config.execute_steps) {
            sim.step(action)?;
            if let Some(trace) = &mut trace {
                trace.actions.push(action.clone());
                trace.steps.push(trace_step(&sim)?);
            }
            if !grasped_target {
                closest_approach_m = closest_approach_m.min(sim.pinch_to_target()?);
            }
            grasped_target |= sim.holds_target();
            if *sim.outcome() != Outcome::Running || sim.steps() >= config.max_steps {
                break;
            }
        }
    }
    let (success, failure) = match sim.outcome() {
        Outcome::Success => (true, None),
        Outcome::Failure(reason) => (false, Some(reason.clone())),
        Outcome::Running => (false, Some("still running".into())),
    };
    Ok(EpisodeResult {
        success,
        steps: sim.steps(),
        failure,
        grasped_target,
        closest_approach_m,
        intention,
        first_frame,
        trace,
    })
}

/// Evaluates `trials` seeded scenes of `split` (scene seeds `seed`, `seed + 1`, ...).
/// `make_policy` builds the policy for each scene; learned policies ignore the scene,
/// the privileged scripted expert plans from it.
pub fn evaluate_split(
    split: Split,
    trials: usize,
    seed: u64,
    config: &ClosedLoopConfig,
    renderer: &mut Renderer,
    make_policy: &mut dyn FnMut(&Scene) -> Result<Box<dyn Policy>>,
) -> Result<SplitResult> {
    let mut episodes = Vec::with_capacity(trials);
    for i in 0..trials {
        let scene = Scene::robot(seed + i as u64, split);
        let mut policy = make_policy(&scene)?;
        let traced = i < config.trace_episodes;
        episodes.push(run_episode(
            &scene,
            policy.as_mut(),
            renderer,
            config,
            traced,
        )?);
    }
    let successes = episodes.iter().filter(|e| e.success).count();
    Ok(SplitResult {
        split,
        successes,
        episodes,
    })
}
