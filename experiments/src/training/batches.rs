//! Training batches from the run's [`TrainingSources`]: which source a phase draws from,
//! the human:robot mixture of post-training, synchronised augmentation and normalisation.

use rand::Rng;
use vlia_core::augment::{AugmentConfig, Augmentation};
use vlia_core::config::RobotIntention;
use vlia_core::mixture::MixtureSampler;
use vlia_core::normalization::DatasetStats;
use vlia_core::sample_source::{Role, TrainingSources, all_frames};
use vlia_core::sample_transform::SampleTransform;
use vlia_core::{Batch, GazeLabel};

use crate::error::{ExperimentError, Result};
use crate::run_setup::RunSetup;
use crate::training::Phase;
use crate::training::human_frames::HumanFrames;

/// Draws normalised, augmented training batches.
#[derive(Debug)]
pub struct TrainingData {
    sources: TrainingSources,
    pub stats: DatasetStats,
    horizon: usize,
    augment: Option<AugmentConfig>,
    transform: SampleTransform,
    wild: HumanFrames,
    on_task: HumanFrames,
    robot_frames: Vec<(usize, usize)>,
    posttrain_mixture: Option<MixtureSampler>,
    /// Condition robot samples on the simulator's oracle intention.
    oracle_for_robot: bool,
    /// `train.mask_padded_actions`.
    mask_padded_actions: bool,
}

impl TrainingData {
    /// The batches of `setup`'s config from `sources`, normalised with `stats`.
    pub fn new(setup: &RunSetup, sources: TrainingSources, stats: DatasetStats) -> Result<Self> {
        let config = &setup.config;
        let human_fraction = config.data.human_fraction;
        let needs_posttrain = config.train.steps > 0;
        let share = config.data.intention_share;
        let wild = HumanFrames::new(sources.pretrain_human.as_ref(), share)?;
        let on_task = HumanFrames::new(sources.posttrain_human.as_ref(), share)?;
        let robot_frames = all_frames(sources.robot.as_ref());
        let posttrain_mixture = if needs_posttrain {
            Some(
                MixtureSampler::new(&[
                    // The mixture picks the source; `on_task` draws its own frame.
                    (human_fraction, on_task.all_len()),
                    (1.0 - human_fraction, robot_frames.len()),
                ])
                .map_err(|e| {
                    ExperimentError::Invalid(format!(
                        "post-training mixes {} frames of {} and {} of {} at data.human_fraction = {human_fraction}: {e}",
                        on_task.all_len(),
                        sources.posttrain_human.describe(),
                        robot_frames.len(),
                        sources.robot.describe()
                    ))
                })?,
            )
        } else {
            None
        };
        Ok(TrainingData {
            sources,
            transform: setup.transform(stats.clone()),
            stats,
            horizon: config.model.horizon,
            augment: config.data.augment,
            wild,
            on_task,
            robot_frames,
            posttrain_mixture,
            oracle_for_robot: config.model.robot_intention == RobotIntention::Oracle,
            mask_padded_actions: config.train.mask_padded_actions,
        })
    }

    /// A line for the log: how often human draws land on intention frames.
    pub fn intention_share_summary(&self, intention_share: Option<f64>) -> String {
        let share = |frames: &HumanFrames, what: &str| {
            if frames.is_empty() {
                format!("no {what} frames")
            } else {
                format!(
                    "{:.1}% of {what} frames",
                    100.0 * frames.natural_intention_share()
                )
            }
        };
        let natural = format!(
            "intention frames are {} and {}",
            share(&self.wild, "in-the-wild"),
            share(&self.on_task, "on-task human")
        );
        match intention_share {
            None => format!("{natural}; drawn at that rate (data.intention_share unset)"),
            Some(s) => format!(
                "{natural}; drawn at {:.1}% of human samples (data.intention_share)",
                100.0 * s
            ),
        }
    }

    /// A line for the log: what the grounding phase draws from.
    pub fn grounding_summary(&self, steps: usize) -> String {
        format!(
            "grounding: {steps} steps of the intention loss alone on the {} intention frames of the in-the-wild clips (train.grounding_steps)",
            self.wild.intention_len()
        )
    }

    /// One batch of `phase`, every draw from `rng`.
    pub fn batch<R: Rng>(&mut self, phase: Phase, size: usize, rng: &mut R) -> Result<Batch> {
        let mut samples = Vec::with_capacity(size);
        let mut given = Vec::with_capacity(size);
        for _ in 0..size {
            let (role, (index, t)) = match phase {
                Phase::Grounding => {
                    let frame = self.wild.draw_intention(rng).ok_or_else(|| {
                        ExperimentError::Invalid(
                            "grounding (train.grounding_steps) learns from the intention frames of the pre-training human data, and it has none: raise world.human_wild_clips, or give data.sources.pretrain_human a dataset that marks them (`vlia.intention_frame`)".into(),
                        )
                    })?;
                    (Role::PretrainHuman, frame)
                }
                Phase::Pretrain => {
                    if self.wild.is_empty() {
                        return Err(ExperimentError::Invalid(
                            "pre-training needs in-the-wild human clips: set world.human_wild_clips above 0 or data.sources.pretrain_human".into(),
                        ));
                    }
                    (Role::PretrainHuman, self.wild.draw(rng))
                }
                Phase::Posttrain => {
                    let mixture = self.posttrain_mixture.as_ref().ok_or_else(|| {
                        ExperimentError::Invalid("this run has no post-training data".into())
                    })?;
                    match mixture.draw(rng) {
                        (0, _) => (Role::PosttrainHuman, self.on_task.draw(rng)),
                        (_, i) => (Role::Robot, self.robot_frames[i]),
                    }
                }
            };
            let source = self.sources.get_mut(role);
            let mut sample = source.sample(index, t, self.horizon)?;
            // Robot frames have no gaze label, so a given (oracle) intention takes the
            // label's slot through the augmentation's geometry and is moved out after.
            let hint = (role == Role::Robot && self.oracle_for_robot)
                .then(|| source.oracle_intention(index, t))
                .flatten();
            if let Some(point) = hint {
                sample.gaze = GazeLabel::valid(point);
            }
            if let Some(config) = &self.augment {
                let augmentation = Augmentation::sample(config, sample.image.size(), rng);
                let (image, gaze) = augmentation.apply(&sample.image, sample.gaze);
                sample.image = image;
                sample.gaze = gaze;
            }
            let hint = hint.and_then(|_| sample.gaze.valid.then_some(sample.gaze.point));
            if role == Role::Robot {
                sample.gaze = GazeLabel::MISSING;
            }
            given.push(hint);
            self.transform.apply(&mut sample)?;
            samples.push(sample);
        }
        let mut batch = Batch::collate(&samples)?;
        if self.mask_padded_actions {
            batch.mask_padded_actions();
        }
        batch.given_intention = given;
        Ok(batch)
    }
}
