//! `[data.sources]`: datasets on disk that replace GazeWorld's demonstrations, one per
//! training role. A role without an entry keeps GazeWorld's (generated from `[world]`).
//!
//! ```toml
//! [data.sources.robot]
//! path = "datasets/gazeworld/robot"   # a LeRobot v2.1 or v3.0 root (meta/info.json)
//! embodiment = "aloha"                # listed in [[embodiments]]; its layout is used
//! image_key = "observation.images.head"   # the gaze camera (model.gaze_camera)
//! [data.sources.robot.cameras]             # the model's other cameras, if any
//! cam_left_wrist = "observation.images.left_wrist"
//!
//! [data.sources.posttrain_human]
//! path = "datasets/gazeworld/human_on_task"
//! embodiment = "human_hands"
//! gaze_key = "left_eye"
//! gaze_convention = "centered"
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::gaze::{GazePoint, ImageSize};
use crate::sample_source::Role;

/// The datasets of one run, by role (see [`crate::sample_source::TrainingSources`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DataSourcesConfig {
    /// Human demonstrations of grounding and pre-training (GazeWorld: in-the-wild clips).
    #[serde(default)]
    pub pretrain_human: Option<DatasetSourceConfig>,
    /// Human demonstrations mixed into post-training (GazeWorld: on-task clips).
    #[serde(default)]
    pub posttrain_human: Option<DatasetSourceConfig>,
    /// Robot demonstrations of post-training.
    #[serde(default)]
    pub robot: Option<DatasetSourceConfig>,
}

impl DataSourcesConfig {
    /// The dataset of `role`, if one is configured.
    pub fn get(&self, role: Role) -> Option<&DatasetSourceConfig> {
        match role {
            Role::PretrainHuman => self.pretrain_human.as_ref(),
            Role::PosttrainHuman => self.posttrain_human.as_ref(),
            Role::Robot => self.robot.as_ref(),
        }
    }

    /// The configured roles with their datasets.
    pub fn entries(&self) -> impl Iterator<Item = (Role, &DatasetSourceConfig)> {
        Role::ALL
            .into_iter()
            .filter_map(|role| self.get(role).map(|s| (role, s)))
    }
}

/// One dataset on disk and how its keys map to VLIA's inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DatasetSourceConfig {
    /// The dataset's root folder (relative paths are taken from the working directory);
    /// for `gazevla_hdf5`, a folder of per-clip `.hdf5` files (or one file).
    pub path: PathBuf,
    /// How it is stored.
    #[serde(default)]
    pub format: DatasetFormat,
    /// Registry name of the embodiment that recorded it; it must be listed in
    /// `[[embodiments]]`, whose layout the samples are written in.
    pub embodiment: String,
    /// The gaze camera's feature (an `image` or `video` feature): the head camera of a
    /// robot, the egocentric camera of human clips.
    #[serde(default = "default_image_key")]
    pub image_key: String,
    /// The model's other cameras (`model.cameras`) in this dataset: camera name =
    /// feature. A camera the model takes and this map leaves out is absent from every
    /// frame of the dataset, and masked out of the model's prefix.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub cameras: BTreeMap<String, String>,
    /// The native state feature (the embodiment's state dimension).
    #[serde(default = "default_state_key")]
    pub state_key: String,
    /// The native action feature; the chunk at frame t is the actions of frames
    /// t .. t+H, the last frame's repeated past the episode's end.
    #[serde(default = "default_action_key")]
    pub action_key: String,
    /// A 2-D gaze feature (x, y); absent = no gaze labels.
    #[serde(default)]
    pub gaze_key: Option<String>,
    /// How `gaze_key` is written.
    #[serde(default)]
    pub gaze_convention: GazeConvention,
    /// Which stored gaze coordinate comes first.
    #[serde(default)]
    pub gaze_order: GazeOrder,
    /// Frame rate of `gazevla_hdf5` clips, which do not store one (absent: 30, EgoDex's);
    /// LeRobot datasets give theirs in info.json.
    #[serde(default)]
    pub fps: Option<f64>,
}

impl DatasetSourceConfig {
    /// A LeRobot dataset at `path` recorded by `embodiment`, every other key its default.
    pub fn new(path: impl Into<PathBuf>, embodiment: impl Into<String>) -> Self {
        DatasetSourceConfig {
            path: path.into(),
            format: DatasetFormat::default(),
            embodiment: embodiment.into(),
            image_key: default_image_key(),
            cameras: BTreeMap::new(),
            state_key: default_state_key(),
            action_key: default_action_key(),
            gaze_key: None,
            gaze_convention: GazeConvention::default(),
            gaze_order: GazeOrder::default(),
            fps: None,
        }
    }
}

/// The on-disk formats.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DatasetFormat {
    /// LeRobot v2.1 or v3.0 (the version is read from `meta/info.json`).
    #[default]
    Lerobot,
    /// Egocentric human clips in the GazeVLA authors' per-clip HDF5 layout
    /// (`lichy2004/GazeVLA-Data`, `save_vlia_hdf5`).
    GazevlaHdf5,
}

/// The order of a stored gaze point's coordinates.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum GazeOrder {
    /// (x, y): column, then row.
    #[default]
    Xy,
    /// (y, x): row, then column.
    Yx,
}

impl GazeOrder {
    /// A stored pair as (x, y).
    pub fn xy(self, stored: [f32; 2]) -> [f32; 2] {
        match self {
            GazeOrder::Xy => stored,
            GazeOrder::Yx => [stored[1], stored[0]],
        }
    }
}

/// The default feature names: LeRobot's state and action, and a head camera (what
/// `vlia dataset export` writes).
pub const DEFAULT_IMAGE_KEY: &str = "observation.images.head";
pub const DEFAULT_STATE_KEY: &str = "observation.state";
pub const DEFAULT_ACTION_KEY: &str = "action";

fn default_image_key() -> String {
    DEFAULT_IMAGE_KEY.into()
}
fn default_state_key() -> String {
    DEFAULT_STATE_KEY.into()
}
fn default_action_key() -> String {
    DEFAULT_ACTION_KEY.into()
}

/// Coordinates of a stored gaze point.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum GazeConvention {
    /// [-1, 1] with the image centre at (0, 0), as AV-ALOHA's `left_eye`.
    #[default]
    Centered,
    /// [0, 1] from the top-left corner.
    Unit,
    /// Pixels of the stored image.
    Pixels,
}

impl GazeConvention {
    /// The name used in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            GazeConvention::Centered => "centered",
            GazeConvention::Unit => "unit",
            GazeConvention::Pixels => "pixels",
        }
    }

    /// The range a stored coordinate must lie in, for an image of `size` (x, then y).
    pub fn range(self, size: ImageSize) -> [(f32, f32); 2] {
        match self {
            GazeConvention::Centered => [(-1.0, 1.0); 2],
            GazeConvention::Unit => [(0.0, 1.0); 2],
            GazeConvention::Pixels => [(0.0, size.width as f32), (0.0, size.height as f32)],
        }
    }

    /// A stored point as pixels of an image of `size`.
    pub fn to_pixels(self, stored: [f32; 2], size: ImageSize) -> Result<GazePoint> {
        match self {
            GazeConvention::Centered => GazePoint::from_centered(stored, size),
            GazeConvention::Unit => GazePoint::from_unit(stored, size),
            GazeConvention::Pixels => Ok(GazePoint::new(stored[0], stored[1])),
        }
    }

    /// Pixels of an image of `size` in this convention.
    pub fn from_pixels(self, point: GazePoint, size: ImageSize) -> [f32; 2] {
        match self {
            GazeConvention::Centered => point.to_centered(size),
            GazeConvention::Unit => point.to_unit(size),
            GazeConvention::Pixels => [point.x, point.y],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions_round_trip_a_pixel() {
        let size = ImageSize::new(64, 48).unwrap();
        let p = GazePoint::new(10.25, 40.5);
        for c in [
            GazeConvention::Centered,
            GazeConvention::Unit,
            GazeConvention::Pixels,
        ] {
            let stored = c.from_pixels(p, size);
            let [(x0, x1), (y0, y1)] = c.range(size);
            assert!((x0..=x1).contains(&stored[0]) && (y0..=y1).contains(&stored[1]));
            let back = c.to_pixels(stored, size).unwrap();
            assert!(back.distance(p) < 1e-5, "{c:?}: {back:?}");
        }
        assert_eq!(
            GazeConvention::Centered.from_pixels(GazePoint::new(32.0, 24.0), size),
            [0.0, 0.0]
        );
    }

    #[test]
    fn sources_parse_with_defaults_and_reject_unknown_keys() {
        let parsed: DataSourcesConfig = toml::from_str(
            "[robot]\npath = \"d/robot\"\nembodiment = \"aloha\"\n[posttrain_human]\npath = \"d/h\"\nembodiment = \"human_hands\"\ngaze_key = \"left_eye\"\ngaze_convention = \"pixels\"\n",
        )
        .unwrap();
        let robot = parsed.robot.as_ref().unwrap();
        assert_eq!(robot.image_key, "observation.images.head");
        assert_eq!(robot.gaze_key, None);
        let human = parsed.posttrain_human.as_ref().unwrap();
        assert_eq!(human.gaze_convention, GazeConvention::Pixels);
        let roles: Vec<_> = parsed.entries().map(|(r, _)| r.as_str()).collect();
        assert_eq!(roles, ["posttrain_human", "robot"]);
        assert!(
            toml::from_str::<DataSourcesConfig>(
                "[robot]\npath = \"d\"\nembodiment = \"aloha\"\nimage = \"x\"\n"
            )
            .is_err()
        );
    }
}
