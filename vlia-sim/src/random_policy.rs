//! A policy that commands uniformly random joint targets within the limits: the floor
//! any learned policy must beat.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

use vlia_core::{Embodiment, Observation, Policy, PolicyError, PolicyOutput};

/// Random targets, a new one per chunk, held for the whole chunk.
#[derive(Debug)]
pub struct RandomPolicy<E: Embodiment> {
    embodiment: E,
    horizon: usize,
    rng: StdRng,
}

impl<E: Embodiment> RandomPolicy<E> {
    pub fn new(embodiment: E, horizon: usize, seed: u64) -> Self {
        RandomPolicy {
            embodiment,
            horizon,
            rng: StdRng::seed_from_u64(seed),
        }
    }
}

impl<E: Embodiment> Policy for RandomPolicy<E> {
    fn infer(&mut self, _observation: &Observation) -> Result<PolicyOutput, PolicyError> {
        let target: Vec<f32> = self
            .embodiment
            .joints()
            .iter()
            .map(|j| self.rng.random_range(j.lower..=j.upper))
            .collect();
        Ok(PolicyOutput {
            gaze: None,
            actions: vec![target; self.horizon],
        })
    }
}
