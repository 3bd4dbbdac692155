//! Training batches from the run's [`TrainingSources`]: which source a phase draws from,
//! the human:robot mixture of post-training, synchronised augmentation and normalisation.

use crate::config::ActionLossAverage;
use rand::Rng;
use vlia_core::augment::{AugmentConfig, Augmentation};
use vlia_core::mixture::MixtureSampler;
use vlia_core::normalization::DatasetStats;
use vlia_core::sample_source::{Role, TrainingSources, all_frames};
use vlia_core::sample_transform::SampleTransform;
use vlia_core::{Batch, GazeLabel};
use vlia_heads::config::RobotIntention;

use crate::Phase;
use crate::RunSetup;
use crate::error::{Result, RunError};
use crate::human_frames::HumanFrames;

/// Draws normalised, augmented training batches.
#[derive(Debug)]
pub struct TrainingData {
    sources: TrainingSources,
    pub stats: DatasetStats,
    horizon: usize,
    augment: Option<AugmentConfig>,
    transform: SampleTransform,
    /// The model's cameras after the gaze camera (`model.cameras`).
    views: Vec<String>,
    wild: HumanFrames,
    on_task: HumanFrames,
    robot_frames: Vec<(usize, usize)>,
    posttrain_mixture: Option<MixtureSampler>,
    /// Condition robot samples on the simulator's oracle intention.
    oracle_for_robot: bool,
    /// `train.mask_padded_actions`.
    mask_padded_actions: bool,
    /// `train.action_loss_average`.
    action_loss_average: ActionLossAverage,
    /// `train.posttrain_human_action_weight`.
    posttrain_human_action_weight: f32,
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
        let wild_share = config.data.posttrain_wild_share;
        let posttrain_mixture = if needs_posttrain {
            Some(
                MixtureSampler::new(&[
                    // The mixture picks the source; the human sources draw their own frame.
                    // With no wild share this is the two-source mixture it always was: the
                    // same random numbers, the same draws.
                    (human_fraction * (1.0 - wild_share), on_task.all_len()),
                    (human_fraction * wild_share, wild.all_len()),
                    (1.0 - human_fraction, robot_frames.len()),
                ])
                .map_err(|e| {
                    RunError::Invalid(format!(
                        "post-training mixes {} frames of {}, {} of {} and {} of {} at data.human_fraction = {human_fraction} and data.posttrain_wild_share = {wild_share}: {e}",
                        on_task.all_len(),
                        sources.posttrain_human.describe(),
                        wild.all_len(),
                        sources.pretrain_human.describe(),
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
            views: setup.builder.views.clone(),
            stats,
            horizon: config.model.horizon,
            augment: config.data.augment,
            wild,
            on_task,
            robot_frames,
            posttrain_mixture,
            oracle_for_robot: config.model.robot_intention == RobotIntention::Oracle,
            mask_padded_actions: config.train.mask_padded_actions,
            action_loss_average: config.train.action_loss_average,
            posttrain_human_action_weight: config.train.posttrain_human_action_weight as f32,
        })
    }

    /// A line for the log: how often human draws land on intention frames.
    pub fn intention_share_summary(&self, intention_share: Option<f64>) -> String {
        if self.wild.is_empty() && self.on_task.is_empty() {
            return "no human frames: the run draws robot samples only".into();
        }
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

    /// Which source and frame a draw of `phase` reads.
    fn draw_frame<R: Rng>(&self, phase: Phase, rng: &mut R) -> Result<(Role, (usize, usize))> {
        Ok(match phase {
            Phase::Grounding => {
                let frame = self.wild.draw_intention(rng).ok_or_else(|| {
                    RunError::Invalid(
                        "grounding (train.grounding_steps) learns from the intention frames of the pre-training human data, and it has none: raise world.human_wild_clips, or give data.sources.pretrain_human a dataset that marks them (`vlia.intention_frame`)".into(),
                    )
                })?;
                (Role::PretrainHuman, frame)
            }
            Phase::Pretrain => {
                if self.wild.is_empty() {
                    return Err(RunError::Invalid(
                        "pre-training needs in-the-wild human clips: set world.human_wild_clips above 0 or data.sources.pretrain_human".into(),
                    ));
                }
                (Role::PretrainHuman, self.wild.draw(rng))
            }
            Phase::Posttrain => {
                let mixture = self.posttrain_mixture.as_ref().ok_or_else(|| {
                    RunError::Invalid("this run has no post-training data".into())
                })?;
                match mixture.draw(rng) {
                    (0, _) => (Role::PosttrainHuman, self.on_task.draw(rng)),
                    (1, _) => (Role::PretrainHuman, self.wild.draw(rng)),
                    (_, i) => (Role::Robot, self.robot_frames[i]),
                }
            }
        })
    }

    /// One batch of `phase`, every draw from `rng`.
    pub fn batch<R: Rng>(&mut self, phase: Phase, size: usize, rng: &mut R) -> Result<Batch> {
        let mut samples = Vec::with_capacity(size);
        let mut given = Vec::with_capacity(size);
        let mut roles = Vec::with_capacity(size);
        for _ in 0..size {
            let (role, (index, t)) = self.draw_frame(phase, rng)?;
            roles.push(role);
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
            // Fitted to the model's size first: augmenting the smaller image is cheaper.
            self.transform.fit_image(&mut sample);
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
        let mut batch = Batch::collate_views(&samples, &self.views)?;
        if self.mask_padded_actions {
            batch.mask_padded_actions();
        }
        if self.action_loss_average == ActionLossAverage::PerSample {
            batch.weigh_action_loss_per_sample();
        }
        let human_weight = self.posttrain_human_action_weight;
        if phase == Phase::Posttrain && human_weight != 1.0 {
            let factors: Vec<f32> = roles
                .iter()
                .map(|&role| {
                    if role == Role::Robot {
                        1.0
                    } else {
                        human_weight
                    }
                })
                .collect();
            batch.scale_action_loss(&factors)?;
        }
        batch.given_intention = given;
        Ok(batch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ProgressOutput;
    use crate::config::ExperimentConfig;
    use rand::SeedableRng;
    use rand::rngs::StdRng;
    use vlia_core::config_load::parse_config;

    fn data(wild_share: f64) -> TrainingData {
        data_with(wild_share, "")
    }

    /// `data(wild_share)` with `train_keys` added to its `[train]` table.
    fn data_with(wild_share: f64, train_keys: &str) -> TrainingData {
        let registry = vlia_embodiments::builtin_registry();
        let text = format!(
            "[run]\nname = \"wild-share\"\n[model]\npreset = \"tiny\"\nhorizon = 8\n[[embodiments]]\nname = \"human_hands\"\n[[embodiments]]\nname = \"aloha\"\n[data]\nposttrain_wild_share = {wild_share}\n[train]\nsteps = 10\nwarmup_steps = 1\n{train_keys}\n[world]\nimage_size = 32\nhuman_on_task_clips = 2\nhuman_wild_clips = 3\nrobot_demos = 2\n"
        );
        let config: ExperimentConfig = parse_config(&text, "test config", &registry).unwrap();
        let setup = RunSetup::new(&config, &registry).unwrap();
        let mut sources = setup.training_sources(&ProgressOutput::Hidden).unwrap();
        let stats = setup.norm_stats(&mut sources).unwrap();
        TrainingData::new(&setup, sources, stats).unwrap()
    }

    /// The share of each role among 20,000 post-training draws.
    fn role_shares(data: &TrainingData) -> [f64; 3] {
        let mut rng = StdRng::seed_from_u64(5);
        let mut counts = [0usize; 3];
        let n = 20_000;
        for _ in 0..n {
            let (role, _) = data.draw_frame(Phase::Posttrain, &mut rng).unwrap();
            counts[Role::ALL.iter().position(|&r| r == role).unwrap()] += 1;
        }
        counts.map(|c| c as f64 / n as f64)
    }

    #[test]
    fn posttraining_takes_the_wild_share_of_its_human_draws_from_the_wild_clips() {
        // Role::ALL is [pretrain human (wild), post-train human (on-task), robot]; the
        // binomial sd at 20,000 draws is < 0.004.
        for (share, expected) in [
            (0.0, [0.0, 0.5, 0.5]),
            (0.5, [0.25, 0.25, 0.5]),
            (1.0, [0.5, 0.0, 0.5]),
        ] {
            let got = role_shares(&data(share));
            for (g, e) in got.iter().zip(expected) {
                assert!(
                    (g - e).abs() < 0.015,
                    "share {share}: {got:?}, expected {expected:?}"
                );
            }
        }
    }

    #[test]
    fn no_wild_share_draws_what_the_two_source_mixture_drew() {
        // Runs from before `data.posttrain_wild_share` must train on the same samples.
        let data = data(0.0);
        let two = MixtureSampler::new(&[
            (0.5, data.on_task.all_len()),
            (0.5, data.robot_frames.len()),
        ])
        .unwrap();
        let (mut a, mut b) = (StdRng::seed_from_u64(9), StdRng::seed_from_u64(9));
        for _ in 0..2_000 {
            let expected = match two.draw(&mut b) {
                (0, _) => (Role::PosttrainHuman, data.on_task.draw(&mut b)),
                (_, i) => (Role::Robot, data.robot_frames[i]),
            };
            assert_eq!(data.draw_frame(Phase::Posttrain, &mut a).unwrap(), expected);
        }
    }

    #[test]
    fn the_human_action_weight_scales_only_post_training_human_rows() {
        let mut plain = data(0.5);
        let mut weighted = data_with(0.5, "posttrain_human_action_weight = 0.25");
        let per_sample = 8 * vlia_core::UNIFIED_DIM;
        let draw = |data: &mut TrainingData, phase| {
            data.batch(phase, 16, &mut StdRng::seed_from_u64(3))
                .unwrap()
        };
        let (a, b) = (
            draw(&mut plain, Phase::Posttrain),
            draw(&mut weighted, Phase::Posttrain),
        );
        assert_eq!(a.embodiments, b.embodiments);
        let humans = a.embodiments.iter().filter(|e| *e == "human_hands").count();
        assert!(humans > 0 && humans < 16, "{humans} human rows of 16");
        let rows = a.action_loss_mask.chunks_exact(per_sample);
        for ((embodiment, x), y) in a
            .embodiments
            .iter()
            .zip(rows)
            .zip(b.action_loss_mask.chunks_exact(per_sample))
        {
            let factor = if embodiment == "human_hands" {
                0.25
            } else {
                1.0
            };
            assert!(x.iter().any(|&w| w > 0.0));
            for (w, v) in x.iter().zip(y) {
                assert_eq!(w * factor, *v, "{embodiment}");
            }
        }
        // Pre-training has human samples alone: its weights stay as they were.
        let (a, b) = (
            draw(&mut plain, Phase::Pretrain),
            draw(&mut weighted, Phase::Pretrain),
        );
        assert_eq!(a.action_loss_mask, b.action_loss_mask);
    }
}
