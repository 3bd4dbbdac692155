//! `[data]`: how samples are processed (normalisation, deltas, augmentation, gaze
//! filtering) and mixed, and the datasets on disk each role reads.

use serde::{Deserialize, Serialize};

use crate::augment::AugmentConfig;
use crate::config::{ConfigChecker, ConfigProblem};
use crate::data_sources::DataSourcesConfig;
use crate::gaze_filter::GazeFilterConfig;
use crate::normalization::NormMode;

/// `[data]`: processing and mixing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    pub normalization: NormMode,
    /// Share of human samples in post-training batches (0.5 is the paper's 1:1).
    pub human_fraction: f64,
    /// Video frame rate that gaze streams are resampled to.
    pub fps: f64,
    pub gaze_filter: GazeFilterConfig,
    /// Synchronised image + gaze augmentation of training samples; absent = none.
    pub augment: Option<AugmentConfig>,
    /// Learn actions relative to the current state on each embodiment's `delta_mask`
    /// (the authors' convention); false = absolute actions.
    pub delta_actions: bool,
    /// Share of human draws (both phases) taken from *intention frames*: the eyes on the
    /// named object while the hand still rests, the only frames where the gaze can be
    /// known from the instruction alone. Absent = every frame equally likely (intention
    /// frames are then about a fifth of GazeWorld's clips; training prints the figure).
    pub intention_share: Option<f64>,
    /// Share of post-training's human draws taken from the pre-training human data (the
    /// in-the-wild clips, or `data.sources.pretrain_human`) instead of the on-task clips.
    /// The paper post-trains on "a small amount of robot data and large-scale human data"
    /// that gives "diverse supervision across object categories, object positions, and
    /// scenes"; 0 = on-task clips only (50 scenes in the ablation, which 400 steps fit at
    /// the cost of the held-out intention: the lab notebook, 2026-12-17).
    pub posttrain_wild_share: f64,
    /// Datasets on disk in place of GazeWorld's demonstrations, per role (absent roles
    /// keep GazeWorld's).
    pub sources: DataSourcesConfig,
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            normalization: NormMode::default(),
            human_fraction: 0.5,
            fps: crate::gaze_resample::DEFAULT_FPS,
            gaze_filter: GazeFilterConfig::default(),
            augment: None,
            delta_actions: true,
            intention_share: None,
            posttrain_wild_share: 0.0,
            sources: DataSourcesConfig::default(),
        }
    }
}

impl DataConfig {
    pub fn check(&self, problems: &mut Vec<ConfigProblem>) {
        let mut c = ConfigChecker {
            prefix: "data",
            problems,
        };
        c.in_range("human_fraction", self.human_fraction, 0.0, 1.0);
        c.in_range("posttrain_wild_share", self.posttrain_wild_share, 0.0, 1.0);
        if let Some(share) = self.intention_share {
            c.in_range("intention_share", share, 0.0, 1.0);
        }
        c.positive("fps", self.fps);
        c.positive(
            "gaze_filter.saccade_velocity_deg_s",
            self.gaze_filter.saccade_velocity_deg_s,
        );
        c.in_range(
            "gaze_filter.min_confidence",
            f64::from(self.gaze_filter.min_confidence),
            0.0,
            1.0,
        );
        if let Some(augment) = &self.augment
            && let Err(e) = augment.validate()
        {
            c.check(false, "augment", || e.to_string());
        }
    }
}
