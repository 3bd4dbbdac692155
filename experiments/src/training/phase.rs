//! The two training phases and where each step of a run falls.

use serde::{Deserialize, Serialize};
use vlia_core::config::TrainConfig;

/// Pre-training (in-the-wild human clips) or post-training (robot + on-task human).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Pretrain,
    Posttrain,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Pretrain => "pretrain",
            Phase::Posttrain => "posttrain",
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

/// Steps of a whole run (both phases).
pub fn total_steps(train: &TrainConfig) -> usize {
    train.pretrain_steps + train.steps
}

/// The phase of global step `step` (`None` past the end).
pub fn phase_of(train: &TrainConfig, step: usize) -> Option<PhaseStep> {
    if step < train.pretrain_steps {
        Some(PhaseStep {
            phase: Phase::Pretrain,
            local: step,
            length: train.pretrain_steps,
        })
    } else if step < total_steps(train) {
        Some(PhaseStep {
            phase: Phase::Posttrain,
            local: step - train.pretrain_steps,
            length: train.steps,
        })
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    }
}
