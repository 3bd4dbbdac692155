//! The frames of one human source and how a training draw picks one: uniformly, or with
//! a fixed share from the *intention frames* (`data.intention_share`).

use rand::{Rng, RngExt};
use vlia_core::mixture::MixtureSampler;
use vlia_core::sample_source::{SampleSource, all_frames};

use crate::error::{Result, RunError};

/// A (clip index, frame) pair.
pub type Frame = (usize, usize);

/// Every frame of a human source, with its intention frames set apart (as the source
/// marks them).
#[derive(Debug)]
pub struct HumanFrames {
    /// Every frame in clip order; uniform draws index it.
    all: Vec<Frame>,
    intention: Vec<Frame>,
    rest: Vec<Frame>,
    /// Intention frames vs the rest, when a share is asked for.
    by_share: Option<MixtureSampler>,
}

impl HumanFrames {
    /// The frames of `source`.
    pub fn new(source: &dyn SampleSource, intention_share: Option<f64>) -> Result<Self> {
        let all = all_frames(source);
        let (intention, rest): (Vec<Frame>, Vec<Frame>) = all
            .iter()
            .copied()
            .partition(|&(episode, t)| source.is_intention_frame(episode, t));
        let by_share = match intention_share {
            None => None,
            Some(share) => Some(
                MixtureSampler::new(&[(share, intention.len()), (1.0 - share, rest.len())])
                    .map_err(|e| {
                        RunError::Invalid(format!(
                            "data.intention_share = {share} over {}: {} intention and {} other frames: {e}",
                            source.describe(),
                            intention.len(),
                            rest.len()
                        ))
                    })?,
            ),
        };
        Ok(HumanFrames {
            all,
            intention,
            rest,
            by_share,
        })
    }

    pub fn is_empty(&self) -> bool {
        self.all.is_empty()
    }

    /// Number of frames.
    pub fn all_len(&self) -> usize {
        self.all.len()
    }

    /// Number of intention frames.
    pub fn intention_len(&self) -> usize {
        self.intention.len()
    }

    /// The intention frames' share of all frames (what uniform draws give).
    pub fn natural_intention_share(&self) -> f64 {
        self.intention.len() as f64 / self.all.len().max(1) as f64
    }

    /// One frame; `self` must not be empty.
    pub fn draw<R: Rng>(&self, rng: &mut R) -> Frame {
        match &self.by_share {
            None => self.all[rng.random_range(0..self.all.len())],
            Some(sampler) => match sampler.draw(rng) {
                (0, i) => self.intention[i],
                (_, i) => self.rest[i],
            },
        }
    }

    /// One intention frame, uniformly (`None` if the source has none).
    pub fn draw_intention<R: Rng>(&self, rng: &mut R) -> Option<Frame> {
        (!self.intention.is_empty())
            .then(|| self.intention[rng.random_range(0..self.intention.len())])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use std::sync::Arc;
    use vlia_core::LayoutKind;
    use vlia_embodiments::aloha::Aloha;
    use vlia_sim::config::WorldConfig;
    use vlia_sim::world::GazeWorld;

    /// GazeWorld's in-the-wild clips, `n` of them.
    fn wild_clips(n: usize) -> Box<dyn SampleSource> {
        let config = WorldConfig {
            human_wild_clips: n,
            human_on_task_clips: 0,
            robot_demos: 0,
            ..WorldConfig::default()
        };
        let world = GazeWorld::generate(&config, |_, _| {}).unwrap();
        let robot = Arc::new(Aloha::new(LayoutKind::ZeroPad));
        world.into_sources(robot).pretrain_human
    }

    fn intention_share_of_draws(frames: &HumanFrames, source: &dyn SampleSource) -> f64 {
        let mut rng = StdRng::seed_from_u64(3);
        let n = 20_000;
        let hits = (0..n)
            .filter(|_| {
                let (i, t) = frames.draw(&mut rng);
                source.is_intention_frame(i, t)
            })
            .count();
        hits as f64 / n as f64
    }

    #[test]
    fn a_share_sets_how_often_intention_frames_are_drawn() {
        let clips = wild_clips(6);
        let uniform = HumanFrames::new(clips.as_ref(), None).unwrap();
        let natural = uniform.natural_intention_share();
        assert!(natural > 0.05 && natural < 0.5, "natural share {natural}");
        // Uniform draws follow the natural share, a share overrides it (binomial sd at
        // 20,000 draws is < 0.004).
        assert!((intention_share_of_draws(&uniform, clips.as_ref()) - natural).abs() < 0.015);
        for share in [0.0, 0.5, 1.0] {
            let shared = HumanFrames::new(clips.as_ref(), Some(share)).unwrap();
            let got = intention_share_of_draws(&shared, clips.as_ref());
            assert!((got - share).abs() < 0.015, "share {share}: drew {got}");
        }
    }

    #[test]
    fn grounding_draws_only_intention_frames() {
        let clips = wild_clips(6);
        let frames = HumanFrames::new(clips.as_ref(), None).unwrap();
        let mut rng = StdRng::seed_from_u64(4);
        let drawn: Vec<Frame> = (0..2_000)
            .map(|_| frames.draw_intention(&mut rng).unwrap())
            .collect();
        assert!(drawn.iter().all(|&(i, t)| clips.is_intention_frame(i, t)));
        // Uniform over all of them: with ~100 intention frames, 2,000 draws miss one with
        // probability ~100 * exp(-20).
        let distinct: std::collections::HashSet<_> = drawn.iter().collect();
        assert!(frames.intention.len() < 200, "{}", frames.intention.len());
        assert_eq!(distinct.len(), frames.intention.len());
        let none = wild_clips(0);
        assert_eq!(
            HumanFrames::new(none.as_ref(), None)
                .unwrap()
                .draw_intention(&mut rng),
            None
        );
    }

    #[test]
    fn a_share_without_intention_frames_is_refused_by_name() {
        let none = wild_clips(0);
        let err = HumanFrames::new(none.as_ref(), Some(0.5)).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("data.intention_share = 0.5") && text.contains("in-the-wild clips"));
    }
}
