//! A step-by-step record of a closed-loop episode, kept for the episodes a person will
//! look at (rollout videos, recordings). It holds what is needed to render every step
//! again at any size: the bodies, the state and the world positions that overlays mark.

use nalgebra::Point3;
use vlia_core::GazePoint;

use crate::render::Body;
use crate::scene::Scene;

/// The world after one step (the first entry is the start, before any action).
#[derive(Clone, Debug, PartialEq)]
pub struct TraceStep {
    /// Everything the head camera sees.
    pub bodies: Vec<Body>,
    /// The robot's state (ALOHA's 14 joint values).
    pub state: Vec<f32>,
    /// Each arm's pinch point in the world, left then right.
    pub pinch: [Point3<f64>; 2],
    /// The instructed object's centre in the world (it moves once held).
    pub target: Point3<f64>,
    pub holds_target: bool,
}

/// One question to the policy: when it was asked and what it answered.
#[derive(Clone, Debug, PartialEq)]
pub struct ChunkQuery {
    /// Index into [`EpisodeTrace::steps`] of the observation the chunk was predicted from.
    pub step: usize,
    /// The gaze the policy predicted (head-camera pixels of the model's world size).
    pub gaze: Option<GazePoint>,
    /// The intention the policy was given instead (oracle evaluation).
    pub given_intention: Option<GazePoint>,
    /// The whole predicted chunk (the first `execute_steps` of it were executed).
    pub actions: Vec<Vec<f32>>,
}

/// Every step of one episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeTrace {
    pub scene: Scene,
    pub steps: Vec<TraceStep>,
    pub queries: Vec<ChunkQuery>,
    /// The command executed after each step (one fewer than `steps`).
    pub actions: Vec<Vec<f32>>,
}

impl EpisodeTrace {
    /// The query whose chunk was being executed at `step`.
    pub fn query_at(&self, step: usize) -> Option<&ChunkQuery> {
        let i = self.queries.partition_point(|q| q.step <= step);
        i.checked_sub(1).map(|i| &self.queries[i])
    }
}
