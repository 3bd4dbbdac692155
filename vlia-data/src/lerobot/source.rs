//! A LeRobot dataset as a [`SampleSource`]: frames in the embodiment's unified layout,
//! action chunks over the dataset's own frames (the last frame's action repeated past
//! an episode's end and flagged in `Sample::action_is_pad`, as LeRobot does), the task as the instruction,
//! gaze from a 2-D feature.
//!
//! VLIA's exports add three optional features this reader uses when present:
//! `vlia.gaze_valid` (bool: the gaze label is usable), `vlia.hand_present` (bool x2:
//! left, right) and `vlia.intention_frame` (bool: eyes on the named object, hand at rest).
//! Without them every finite gaze label is valid, both hands are the embodiment's, and no
//! frame is an intention frame.

use std::sync::Arc;

use vlia_core::action_chunk::ChunkSteps;
use vlia_core::data_sources::{DatasetSourceConfig, GazeConvention, GazeOrder};
use vlia_core::sample_source::SampleSource;
use vlia_core::{
    CoreError, Embodiment, GazeLabel, HandMask, Image, ImageSize, Sample, UnifiedVector,
};

use super::camera::Camera;
use super::dataset::LeRobotDataset;
use crate::error::{DataError, Result};

/// The optional VLIA features.
pub const GAZE_VALID_KEY: &str = "vlia.gaze_valid";
pub const HAND_PRESENT_KEY: &str = "vlia.hand_present";
pub const INTENTION_FRAME_KEY: &str = "vlia.intention_frame";

/// An opened dataset in one embodiment's unified layout.
#[derive(Debug, Clone)]
pub struct LeRobotSource {
    root: std::path::PathBuf,
    embodiment: Arc<dyn Embodiment>,
    episodes: Vec<super::dataset::EpisodeMeta>,
    fps: u32,
    image_size: ImageSize,
    camera: Camera,
    /// The other cameras, by the model's camera name.
    views: Vec<(String, Camera)>,
    state: Vec<UnifiedVector>,
    action: Vec<UnifiedVector>,
    task_of_row: Vec<usize>,
    tasks: Vec<String>,
    gaze: Option<Vec<GazeLabel>>,
    hands: Option<Vec<HandMask>>,
    intention: Option<Vec<bool>>,
    /// Frames whose gaze label was not usable (NaN, or `vlia.gaze_valid` false).
    pub invalid_gaze_frames: usize,
}

impl LeRobotSource {
    /// Opens `config.path` and converts every frame's state and action to `embodiment`'s
    /// unified layout (each row is checked here, so a bad value fails at open, naming its
    /// episode and frame).
    pub fn open(config: &DatasetSourceConfig, embodiment: Arc<dyn Embodiment>) -> Result<Self> {
        let dataset = LeRobotDataset::open(&config.path)?;
        Self::from_dataset(dataset, config, embodiment)
    }

    pub fn from_dataset(
        dataset: LeRobotDataset,
        config: &DatasetSourceConfig,
        embodiment: Arc<dyn Embodiment>,
    ) -> Result<Self> {
        let root = dataset.root.clone();
        let info_path = root.join(super::info::INFO_PATH);
        let vector = |key: &str, want: usize| -> Result<Vec<f32>> {
            let feature = dataset.info.feature(&root, key)?;
            if feature.width() != Some(want) {
                return Err(DataError::invalid(
                    &info_path,
                    format!("features.{key}"),
                    format!(
                        "shape {:?}, but embodiment `{}` has {want} values",
                        feature.shape,
                        embodiment.name()
                    ),
                ));
            }
            checked_vectors(&dataset, key, want)
        };
        let state = vector(&config.state_key, embodiment.state_dim())?;
        let action = vector(&config.action_key, embodiment.action_dim())?;

        let camera = Camera::open(&dataset, &config.image_key)?;
        let image_size = camera.size();
        let views = config
            .cameras
            .iter()
            .map(|(name, key)| Ok((name.clone(), Camera::open(&dataset, key)?)))
            .collect::<Result<Vec<_>>>()?;

        let mut source = LeRobotSource {
            task_of_row: dataset
                .column(|t| t.i64_scalars("task_index"))?
                .into_iter()
                .map(|i| i as usize)
                .collect(),
            fps: dataset.info.fps,
            root: root.clone(),
            embodiment: embodiment.clone(),
            image_size,
            camera,
            views,
            state: Vec::new(),
            action: Vec::new(),
            tasks: dataset.tasks.clone(),
            gaze: None,
            hands: None,
            intention: None,
            invalid_gaze_frames: 0,
            episodes: dataset.episodes.clone(),
        };
        source.state = source.unify(&state, embodiment.state_dim(), &config.state_key)?;
        source.action = source.unify(&action, embodiment.action_dim(), &config.action_key)?;
        if let Some(key) = &config.gaze_key {
            source.read_gaze(&dataset, key, config)?;
        }
        if dataset.has_column(HAND_PRESENT_KEY) {
            let flags = dataset.column(|t| t.bool_vectors(HAND_PRESENT_KEY, 2))?;
            source.hands = Some(
                flags
                    .chunks_exact(2)
                    .map(|f| HandMask {
                        left: f[0],
                        right: f[1],
                    })
                    .collect(),
            );
        }
        if dataset.has_column(INTENTION_FRAME_KEY) {
            source.intention = Some(dataset.column(|t| t.bool_vectors(INTENTION_FRAME_KEY, 1))?);
        }
        Ok(source)
    }

    /// Native rows of `width` values (flattened) of feature `key` in the embodiment's
    /// unified layout; a bad row fails, naming its episode and frame.
    fn unify(&self, values: &[f32], width: usize, key: &str) -> Result<Vec<UnifiedVector>> {
        values
            .chunks_exact(width)
            .enumerate()
            .map(|(row, v)| {
                self.embodiment
                    .to_unified(v)
                    .map_err(|e| self.row_error(row, format!("`{key}`: {e}")))
            })
            .collect()
    }

    fn read_gaze(
        &mut self,
        dataset: &LeRobotDataset,
        key: &str,
        config: &DatasetSourceConfig,
    ) -> Result<()> {
        let labels = gaze_labels(
            dataset,
            key,
            config.gaze_convention,
            config.gaze_order,
            self.image_size,
        )?;
        self.invalid_gaze_frames = labels.iter().filter(|l| !l.valid).count();
        self.gaze = Some(labels);
        Ok(())
    }

    /// Frames per second of the dataset.
    pub fn fps(&self) -> u32 {
        self.fps
    }

    /// The size of its gaze camera's images.
    pub fn image_size(&self) -> ImageSize {
        self.image_size
    }

    /// The other cameras it reads: model camera name, feature, image size.
    pub fn views(&self) -> Vec<(String, String, ImageSize)> {
        self.views
            .iter()
            .map(|(name, camera)| (name.clone(), camera.key().to_string(), camera.size()))
            .collect()
    }

    /// Whether the source carries gaze labels.
    pub fn has_gaze(&self) -> bool {
        self.gaze.is_some()
    }

    /// The (episode, frame) of a global row.
    fn locate(&self, row: usize) -> (usize, usize) {
        super::dataset::locate_row(&self.episodes, row)
    }

    fn row_error(&self, row: usize, message: String) -> DataError {
        let (e, f) = self.locate(row);
        DataError::invalid(
            &self.root.join("data"),
            format!("episode {e}, frame {f}"),
            message,
        )
    }

    fn row(&self, episode: usize, frame: usize) -> std::result::Result<usize, CoreError> {
        let e = self.episodes.get(episode).ok_or_else(|| {
            CoreError::invalid(format!("{} has no episode {episode}", self.describe()))
        })?;
        if frame >= e.length {
            return Err(CoreError::invalid(format!(
                "{}: episode {episode} has {} frames, asked for frame {frame}",
                self.describe(),
                e.length
            )));
        }
        Ok(e.first_row + frame)
    }
}

impl SampleSource for LeRobotSource {
    fn describe(&self) -> String {
        format!(
            "LeRobot dataset {} ({} episodes)",
            self.root.display(),
            self.episodes.len()
        )
    }

    fn episode_lengths(&self) -> Vec<usize> {
        self.episodes.iter().map(|e| e.length).collect()
    }

    fn sample(
        &mut self,
        episode: usize,
        frame: usize,
        horizon: usize,
    ) -> vlia_core::Result<Sample> {
        let mut sample = self.sample_without_image(episode, frame, horizon)?;
        sample.image = self.camera.frame(episode, frame)?;
        for (name, camera) in &mut self.views {
            sample
                .views
                .insert(name.clone(), camera.frame(episode, frame)?);
        }
        Ok(sample)
    }

    fn sample_without_image(
        &mut self,
        episode: usize,
        frame: usize,
        horizon: usize,
    ) -> vlia_core::Result<Sample> {
        let row = self.row(episode, frame)?;
        let last = self.episodes[episode].first_row + self.episodes[episode].length - 1;
        let steps = ChunkSteps::new(row, horizon, last);
        let hands = |r: usize| match &self.hands {
            Some(h) => h[r],
            None => self.embodiment.hand_mask(),
        };
        Ok(Sample {
            image: Image::placeholder(),
            views: Default::default(),
            instruction: self.tasks[self.task_of_row[row]].clone(),
            embodiment: self.embodiment.name().to_string(),
            state: self.state[row],
            actions: steps.frames.iter().map(|&r| self.action[r]).collect(),
            action_mask: self.embodiment.action_mask(),
            hand_masks: steps.frames.iter().map(|&r| hands(r)).collect(),
            action_is_pad: steps.is_pad,
            gaze: self.gaze.as_ref().map_or(GazeLabel::MISSING, |g| g[row]),
        })
    }

    fn is_intention_frame(&self, episode: usize, frame: usize) -> bool {
        match (&self.intention, self.row(episode, frame)) {
            (Some(flags), Ok(row)) => flags[row],
            _ => false,
        }
    }
}

/// The rows of `width` values of feature `key`, flattened, each finite and within
/// `vlia_core::error::MAX_ABS_VALUE` (a larger value is a unit error or a corrupt row that
/// would swamp the statistics); a bad row is named by its episode and frame. Training
/// and `vlia dataset info` read state and action through it.
pub fn checked_vectors(dataset: &LeRobotDataset, key: &str, width: usize) -> Result<Vec<f32>> {
    let values = dataset.column(|t| t.f32_vectors(key, width))?;
    let bad = values
        .chunks_exact(width.max(1))
        .enumerate()
        .find_map(|(row, v)| {
            vlia_core::error::check_magnitude("the row", v)
                .err()
                .map(|e| (row, e))
        });
    match bad {
        Some((row, e)) => {
            let (episode, frame) = super::dataset::locate_row(&dataset.episodes, row);
            Err(DataError::invalid(
                &dataset.root.join("data"),
                format!("episode {episode}, frame {frame}"),
                format!("`{key}`: {e}"),
            ))
        }
        None => Ok(values),
    }
}

/// The gaze label of every frame in pixels of a `image_size` camera, as training reads
/// it: [`GazeLabel::MISSING`] where the stored point is not usable ([`stored_gaze`]), an
/// error naming the episode and frame where a usable one lies outside the convention's
/// range (the convention is then not the dataset's).
pub fn gaze_labels(
    dataset: &LeRobotDataset,
    key: &str,
    convention: GazeConvention,
    order: GazeOrder,
    image_size: ImageSize,
) -> Result<Vec<GazeLabel>> {
    let stored = stored_gaze(dataset, key, order)?;
    let [(x0, x1), (y0, y1)] = convention.range(image_size);
    let mut labels = Vec::with_capacity(stored.len());
    for (row, xy) in stored.into_iter().enumerate() {
        let Some(xy) = xy else {
            labels.push(GazeLabel::MISSING);
            continue;
        };
        if !(x0..=x1).contains(&xy[0]) || !(y0..=y1).contains(&xy[1]) {
            let e = dataset
                .episodes
                .partition_point(|e| e.first_row + e.length <= row);
            let f = row - dataset.episodes.get(e).map_or(0, |e| e.first_row);
            return Err(DataError::invalid(
                &dataset.root.join("data"),
                format!("episode {e}, frame {f}"),
                format!(
                    "gaze `{key}` = ({}, {}) is outside [{x0}, {x1}] x [{y0}, {y1}] of the `{}` convention: set data.sources.*.gaze_convention to how the dataset stores it",
                    xy[0],
                    xy[1],
                    convention.as_str()
                ),
            ));
        }
        labels.push(GazeLabel::valid(convention.to_pixels(xy, image_size)?));
    }
    Ok(labels)
}

/// The gaze feature `key` of every frame as (x, y) in its stored convention, `None`
/// where it is not usable: non-finite, or `vlia.gaze_valid` false where that feature
/// exists. The feature must have shape `[2]`.
pub fn stored_gaze(
    dataset: &LeRobotDataset,
    key: &str,
    order: GazeOrder,
) -> Result<Vec<Option<[f32; 2]>>> {
    let feature = dataset.info.feature(&dataset.root, key)?;
    if feature.width() != Some(2) {
        return Err(DataError::invalid(
            &dataset.root.join(super::info::INFO_PATH),
            format!("features.{key}"),
            format!(
                "a gaze feature has shape [2] (x, y), got {:?}",
                feature.shape
            ),
        ));
    }
    let values = dataset.column(|t| t.f32_vectors(key, 2))?;
    let flags = if dataset.has_column(GAZE_VALID_KEY) {
        Some(dataset.column(|t| t.bool_vectors(GAZE_VALID_KEY, 1))?)
    } else {
        None
    };
    Ok(values
        .chunks_exact(2)
        .enumerate()
        .map(|(row, stored)| {
            let xy = order.xy([stored[0], stored[1]]);
            let usable = flags.as_ref().is_none_or(|f| f[row]) && xy.iter().all(|v| v.is_finite());
            usable.then_some(xy)
        })
        .collect())
}
