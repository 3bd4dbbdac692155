//! Where training samples come from. The trainer draws (episode, frame) pairs from three
//! sources, one per role in the paper's recipe: human demonstrations for pre-training,
//! human demonstrations mixed into post-training, robot demonstrations. GazeWorld's
//! rendered clips are one implementation; a dataset on disk is another.

use std::fmt::Debug;

use crate::error::Result;
use crate::gaze::GazePoint;
use crate::sample::Sample;

/// A set of episodes that yields training samples.
pub trait SampleSource: Send + Debug {
    /// What the source is, for messages ("GazeWorld in-the-wild clips", a path).
    fn describe(&self) -> String;

    /// Number of frames (= samples) of each episode, in episode order.
    fn episode_lengths(&self) -> Vec<usize>;

    /// The sample at `frame` of `episode`, with `horizon` actions from that frame on
    /// (past the episode's end, padded as the embodiment pads).
    fn sample(&mut self, episode: usize, frame: usize, horizon: usize) -> Result<Sample>;

    /// [`SampleSource::sample`] for a pass that reads only the state, the actions and
    /// their masks (the normalisation statistics). A source that renders or decodes its
    /// images skips that here, and the sample's `image` is [`crate::Image::placeholder`],
    /// not the frame; by default this is the full sample.
    fn sample_without_image(
        &mut self,
        episode: usize,
        frame: usize,
        horizon: usize,
    ) -> Result<Sample> {
        self.sample(episode, frame, horizon)
    }

    /// Whether the frame is an *intention frame*: the eyes already on the named object,
    /// the hand not yet moving. `false` where the source cannot tell (no gaze, no timing).
    fn is_intention_frame(&self, _episode: usize, _frame: usize) -> bool {
        false
    }

    /// A known intention for a frame without a gaze label, for conditioning robot
    /// samples on it (`model.robot_intention = "oracle"`); `None` where not known.
    fn oracle_intention(&self, _episode: usize, _frame: usize) -> Option<GazePoint> {
        None
    }
}

/// A role a run never draws from: no episodes.
#[derive(Debug, Clone)]
pub struct EmptySource {
    pub what: String,
}

impl SampleSource for EmptySource {
    fn describe(&self) -> String {
        format!("{} (none: the run never draws from it)", self.what)
    }

    fn episode_lengths(&self) -> Vec<usize> {
        Vec::new()
    }

    fn sample(&mut self, episode: usize, frame: usize, _horizon: usize) -> Result<Sample> {
        Err(crate::CoreError::invalid(format!(
            "{}: asked for frame {frame} of episode {episode}, and it has no episodes",
            self.describe()
        )))
    }
}

/// Every (episode, frame) pair of `source`, in order.
pub fn all_frames(source: &dyn SampleSource) -> Vec<(usize, usize)> {
    source
        .episode_lengths()
        .into_iter()
        .enumerate()
        .flat_map(|(episode, n)| (0..n).map(move |t| (episode, t)))
        .collect()
}

/// The sources of one training run, by role.
#[derive(Debug)]
pub struct TrainingSources {
    /// Human demonstrations of pre-training (in-the-wild clips); grounding draws their
    /// intention frames.
    pub pretrain_human: Box<dyn SampleSource>,
    /// Human demonstrations mixed into post-training (on-task clips).
    pub posttrain_human: Box<dyn SampleSource>,
    /// Robot demonstrations of post-training.
    pub robot: Box<dyn SampleSource>,
}

/// The three roles of a run's data (the TOML names are those of `[data.sources]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    PretrainHuman,
    PosttrainHuman,
    Robot,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::PretrainHuman, Role::PosttrainHuman, Role::Robot];

    /// The name used in config files (`[data.sources.<name>]`).
    pub fn as_str(self) -> &'static str {
        match self {
            Role::PretrainHuman => "pretrain_human",
            Role::PosttrainHuman => "posttrain_human",
            Role::Robot => "robot",
        }
    }
}

impl TrainingSources {
    /// The source of `role`.
    pub fn get_mut(&mut self, role: Role) -> &mut dyn SampleSource {
        match role {
            Role::PretrainHuman => self.pretrain_human.as_mut(),
            Role::PosttrainHuman => self.posttrain_human.as_mut(),
            Role::Robot => self.robot.as_mut(),
        }
    }

    /// Replaces the source of `role`.
    pub fn set(&mut self, role: Role, source: Box<dyn SampleSource>) {
        match role {
            Role::PretrainHuman => self.pretrain_human = source,
            Role::PosttrainHuman => self.posttrain_human = source,
            Role::Robot => self.robot = source,
        }
    }
}
