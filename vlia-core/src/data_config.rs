//! `[data]`: how samples are processed (normalisation, deltas, augmentation, gaze
//! filtering) and mixed, and the datasets on disk each role reads.

use std::path::PathBuf;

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
    /// Where the normalisation statistics come from: `"recompute"` (from this run's
    /// data, every 4th frame), `"from_checkpoint"` (the `train.init_from` checkpoint's,
    /// to fine-tune in the base model's units), or the path of a LeRobot
    /// `meta/stats.json`, whose `state_key` and `action_key` statistics replace those of
    /// the robot dataset's embodiment (the others are recomputed). Every checkpoint
    /// stores the statistics it was trained with.
    pub norm_stats: NormStatsChoice,
    /// One set of recomputed statistics for every embodiment, pooled over all their
    /// samples, instead of one per embodiment (pi0's convention). Only where layouts
    /// share dimensions (a robot in the `aligned` layout): per embodiment, the same
    /// 5 cm reach of a wrist and of a gripper becomes different normalised values.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub shared_normalization: bool,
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
            norm_stats: NormStatsChoice::default(),
            shared_normalization: false,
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

/// `data.norm_stats`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum NormStatsChoice {
    #[default]
    Recompute,
    FromCheckpoint,
    /// A LeRobot `meta/stats.json`.
    File(PathBuf),
}

impl From<String> for NormStatsChoice {
    fn from(text: String) -> Self {
        match text.as_str() {
            "recompute" => NormStatsChoice::Recompute,
            "from_checkpoint" => NormStatsChoice::FromCheckpoint,
            _ => NormStatsChoice::File(PathBuf::from(text)),
        }
    }
}

impl From<NormStatsChoice> for String {
    fn from(choice: NormStatsChoice) -> Self {
        match choice {
            NormStatsChoice::Recompute => "recompute".into(),
            NormStatsChoice::FromCheckpoint => "from_checkpoint".into(),
            NormStatsChoice::File(path) => path.display().to_string(),
        }
    }
}

impl schemars::JsonSchema for NormStatsChoice {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "NormStatsChoice".into()
    }

    fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        String::json_schema(generator)
    }
}

/// The highest frame rate a config may state.
pub const MAX_FPS: f64 = 1000.0;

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
        // Frame rates past any camera's (1,000 fps) only come from typos, and 1e308
        // would turn a clip into two frames.
        c.positive("fps", self.fps);
        c.check(self.fps <= MAX_FPS, "fps", || {
            format!(
                "{} is past the {MAX_FPS} frames per second any camera records",
                self.fps
            )
        });
        for (role, source) in self.sources.entries() {
            if let Some(fps) = source.fps {
                let key = format!("sources.{}.fps", role.as_str());
                c.positive(&key, fps);
                c.check(fps <= MAX_FPS, &key, || {
                    format!("{fps} is past the {MAX_FPS} frames per second any camera records")
                });
            }
        }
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
