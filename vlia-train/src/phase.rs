//! The training phases and where each step of a run falls.

use crate::config::TrainConfig;
use serde::{Deserialize, Serialize};
use vlia_heads::vlia::VliaSettings;

/// Grounding (the intention alone, on in-the-wild intention frames), pre-training
/// (in-the-wild human clips) or post-training (robot + on-task human), in that order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Grounding,
    Pretrain,
    Posttrain,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Grounding => "grounding",
            Phase::Pretrain => "pretrain",
            Phase::Posttrain => "posttrain",
        }
    }

    /// The model settings of this phase, from the run's `base` settings: grounding trains
    /// the intention alone (weight 1, no action loss); pre-training may weigh the
    /// intention loss differently (`train.pretrain_lambda_intent`).
    pub fn settings(self, base: VliaSettings, train: &TrainConfig) -> VliaSettings {
        match (self, train.pretrain_lambda_intent) {
            (Phase::Grounding, _) => VliaSettings {
                lambda_action: 0.0,
                lambda_intent: 1.0,
                ..base
            },
            (Phase::Pretrain, Some(lambda_intent)) => VliaSettings {
                lambda_intent,
                ..base
            },
            _ => base,
        }
    }
}

/// Where global step `step` of a run falls: its phase, the step within the phase and the
/// phase's length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PhaseStep {
    pub phase: Phase,
    pub local: usize,
    pub length: usize,
}

/// Steps of a whole run (every phase).
pub fn total_steps(train: &TrainConfig) -> usize {
    train.grounding_steps + train.pretrain_steps + train.steps
}

/// The steps that come before post-training (grounding and pre-training): a post-training
/// that starts from another run's weights starts from its checkpoint at this step.
pub fn steps_before_posttraining(train: &TrainConfig) -> usize {
    train.grounding_steps + train.pretrain_steps
}

/// The first step that trains actions (the frozen-backbone warm-up starts there).
pub fn first_action_step(train: &TrainConfig) -> usize {
    train.grounding_steps
}

/// The batch size of `phase` (grounding may have its own).
pub fn batch_size(train: &TrainConfig, phase: Phase) -> usize {
    match phase {
        Phase::Grounding => train.grounding_batch_size.unwrap_or(train.batch_size),
        Phase::Pretrain | Phase::Posttrain => train.batch_size,
    }
}

/// The learning rate `phase`'s cosine decays to (grounding may have its own).
pub fn min_learning_rate(train: &TrainConfig, phase: Phase) -> f64 {
    match phase {
        Phase::Grounding => train
            .grounding_min_learning_rate
            .unwrap_or(train.min_learning_rate),
        Phase::Pretrain | Phase::Posttrain => train.min_learning_rate,
    }
}

/// The largest batch of any phase that has steps (what a step's memory must fit).
pub fn largest_batch_size(train: &TrainConfig) -> usize {
    let grounding = if train.grounding_steps > 0 {
        batch_size(train, Phase::Grounding)
    } else {
        0
    };
    grounding.max(train.batch_size)
}

/// The phase of global step `step` (`None` past the end).
pub fn phase_of(train: &TrainConfig, step: usize) -> Option<PhaseStep> {
    let phases = [
        (Phase::Grounding, train.grounding_steps),
        (Phase::Pretrain, train.pretrain_steps),
        (Phase::Posttrain, train.steps),
    ];
    let mut start = 0;
    for (phase, length) in phases {
        if step < start + length {
            return Some(PhaseStep {
                phase,
                local: step - start,
                length,
            });
        }
        start += length;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grounding_has_its_own_batch_size_when_set() {
        let mut train = TrainConfig {
            grounding_steps: 4,
            batch_size: 32,
            ..TrainConfig::default()
        };
        assert_eq!(batch_size(&train, Phase::Grounding), 32);
        train.grounding_batch_size = Some(16);
        assert_eq!(batch_size(&train, Phase::Grounding), 16);
        assert_eq!(batch_size(&train, Phase::Pretrain), 32);
        assert_eq!(batch_size(&train, Phase::Posttrain), 32);
        assert_eq!(largest_batch_size(&train), 32);
        train.grounding_batch_size = Some(64);
        assert_eq!(largest_batch_size(&train), 64);
        train.grounding_steps = 0;
        assert_eq!(largest_batch_size(&train), 32);
    }

    #[test]
    fn grounding_has_its_own_learning_rate_floor_when_set() {
        let mut train = TrainConfig {
            learning_rate: 1e-3,
            min_learning_rate: 1e-4,
            ..TrainConfig::default()
        };
        assert_eq!(min_learning_rate(&train, Phase::Grounding), 1e-4);
        train.grounding_min_learning_rate = Some(1e-3);
        assert_eq!(min_learning_rate(&train, Phase::Grounding), 1e-3);
        assert_eq!(min_learning_rate(&train, Phase::Pretrain), 1e-4);
        assert_eq!(min_learning_rate(&train, Phase::Posttrain), 1e-4);
    }

    #[test]
    fn steps_fall_into_phases_in_order() {
        let train = TrainConfig {
            pretrain_steps: 3,
            steps: 2,
            ..TrainConfig::default()
        };
        let phases: Vec<_> = (0..6).map(|s| phase_of(&train, s)).collect();
        assert_eq!(phases[0].unwrap().phase, Phase::Pretrain);
        assert_eq!(phases[2].unwrap().local, 2);
        assert_eq!(
            phases[3],
            Some(PhaseStep {
                phase: Phase::Posttrain,
                local: 0,
                length: 2
            })
        );
        assert_eq!(phases[5], None);
        let no_pretrain = TrainConfig {
            steps: 2,
            ..TrainConfig::default()
        };
        assert_eq!(phase_of(&no_pretrain, 0).unwrap().phase, Phase::Posttrain);
        let grounded = TrainConfig {
            grounding_steps: 2,
            pretrain_steps: 3,
            steps: 1,
            ..TrainConfig::default()
        };
        let at: Vec<_> = (0..7)
            .map(|s| phase_of(&grounded, s).map(|p| (p.phase, p.local, p.length)))
            .collect();
        assert_eq!(
            at,
            vec![
                Some((Phase::Grounding, 0, 2)),
                Some((Phase::Grounding, 1, 2)),
                Some((Phase::Pretrain, 0, 3)),
                Some((Phase::Pretrain, 1, 3)),
                Some((Phase::Pretrain, 2, 3)),
                Some((Phase::Posttrain, 0, 1)),
                None,
            ]
        );
        assert_eq!(steps_before_posttraining(&grounded), 5);
        assert_eq!(first_action_step(&grounded), 2);
    }
}
