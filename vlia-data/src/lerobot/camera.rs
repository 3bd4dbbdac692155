//! One camera feature of a dataset, frame by frame: PNG / JPEG bytes embedded in the data
//! parquet (`image`), or frames of mp4 files found by timestamp (`video`).

use std::path::{Path, PathBuf};

use vlia_core::{Image, ImageSize};

use super::dataset::{EpisodeMeta, LeRobotDataset, VideoSpan};
use super::info::INFO_PATH;
use super::video::VideoCache;
use crate::error::{DataError, Result};

#[derive(Debug, Clone)]
enum Frames {
    /// Encoded bytes per row.
    Encoded(Vec<Vec<u8>>),
    /// Each episode's span of a video file, decoded on first use.
    Video {
        spans: Vec<VideoSpan>,
        timestamps: Vec<f64>,
        cache: VideoCache,
    },
}

/// The frames of one camera.
#[derive(Debug, Clone)]
pub struct Camera {
    data_dir: PathBuf,
    key: String,
    size: ImageSize,
    /// (first row, length) per episode, to name an episode and frame in errors.
    episodes: Vec<(usize, usize)>,
    frames: Frames,
}

impl Camera {
    /// The camera feature `key` of `dataset`.
    pub fn open(dataset: &LeRobotDataset, key: &str) -> Result<Self> {
        let info_path = dataset.root.join(INFO_PATH);
        let feature = dataset.info.feature(&dataset.root, key)?;
        let size = match feature.shape.as_slice() {
            [h, w, 3] => {
                let side = |v: usize| {
                    u32::try_from(v).map_err(|_| {
                        DataError::invalid(
                            &info_path,
                            format!("features.{key}.shape"),
                            format!("a side of {v} pixels is past any camera's"),
                        )
                    })
                };
                ImageSize::new(side(*w)?, side(*h)?)?
            }
            other => {
                return Err(DataError::invalid(
                    &info_path,
                    format!("features.{key}"),
                    format!("a camera's shape is [height, width, 3], got {other:?}"),
                ));
            }
        };
        let frames = match feature.dtype.as_str() {
            "image" => Frames::Encoded(dataset.column(|t| t.image_bytes(key))?),
            "video" => Frames::Video {
                spans: dataset
                    .episodes
                    .iter()
                    .map(|e| video_span(&dataset.root, e, key))
                    .collect::<Result<_>>()?,
                timestamps: frame_timestamps(dataset)?,
                cache: VideoCache::default(),
            },
            other => {
                return Err(DataError::invalid(
                    &info_path,
                    format!("features.{key}"),
                    format!("dtype `{other}` is not a camera (`image` or `video`)"),
                ));
            }
        };
        Ok(Camera {
            data_dir: dataset.root.join("data"),
            key: key.to_string(),
            size,
            episodes: dataset
                .episodes
                .iter()
                .map(|e| (e.first_row, e.length))
                .collect(),
            frames,
        })
    }

    /// The feature's name.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The frame size the feature declares.
    pub fn size(&self) -> ImageSize {
        self.size
    }

    /// The image of frame `frame` of `episode`, checked against the declared size.
    pub fn frame(&mut self, episode: usize, frame: usize) -> Result<Image> {
        let (first_row, length) = *self.episodes.get(episode).ok_or_else(|| {
            DataError::invalid(
                &self.data_dir,
                format!("episode {episode}"),
                "no such episode",
            )
        })?;
        let at = format!("episode {episode}, frame {frame}, `{}`", self.key);
        if frame >= length {
            return Err(DataError::invalid(
                &self.data_dir,
                at,
                format!("the episode has {length} frames"),
            ));
        }
        let row = first_row + frame;
        let image = match &mut self.frames {
            Frames::Encoded(bytes) => {
                decode_image(&bytes[row]).map_err(|m| DataError::invalid(&self.data_dir, &at, m))?
            }
            Frames::Video {
                spans,
                timestamps,
                cache,
            } => {
                let span = &spans[episode];
                let t = span.from_timestamp + timestamps[row];
                cache
                    .get(&span.file)?
                    .frame_at(t)
                    .map_err(|m| DataError::invalid(&span.file, &at, m))?
            }
        };
        if image.size() != self.size {
            let s = image.size();
            return Err(DataError::invalid(
                &self.data_dir,
                at,
                format!(
                    "the image is {}x{}, the feature's shape says {}x{}",
                    s.width, s.height, self.size.width, self.size.height
                ),
            ));
        }
        Ok(image)
    }
}

fn video_span(root: &Path, episode: &EpisodeMeta, key: &str) -> Result<VideoSpan> {
    episode.videos.get(key).cloned().ok_or_else(|| {
        DataError::invalid(
            &root.join("meta"),
            format!("episode {}", episode.index),
            format!("no video file listed for `{key}`"),
        )
    })
}

/// PNG or JPEG bytes as an RGB image.
pub(crate) fn decode_image(bytes: &[u8]) -> std::result::Result<Image, String> {
    let decoded =
        image::load_from_memory(bytes).map_err(|e| format!("cannot decode the image: {e}"))?;
    let rgb = decoded.to_rgb8();
    let size = ImageSize::new(rgb.width(), rgb.height()).map_err(|e| e.to_string())?;
    Image::new(size, rgb.into_raw()).map_err(|e| e.to_string())
}

/// The per-frame `timestamp` column, each a finite, non-negative time: a NaN would find
/// the episode's first frame for every frame it stands for.
fn frame_timestamps(dataset: &LeRobotDataset) -> Result<Vec<f64>> {
    let timestamps = dataset.column(|t| t.f64_scalars("timestamp"))?;
    match timestamps
        .iter()
        .position(|t| !(t.is_finite() && *t >= 0.0))
    {
        Some(row) => {
            let (episode, frame) = super::dataset::locate_row(&dataset.episodes, row);
            Err(DataError::invalid(
                &dataset.root.join("data"),
                format!("episode {episode}, frame {frame}"),
                format!(
                    "timestamp is {}; it must be a finite time in seconds",
                    timestamps[row]
                ),
            ))
        }
        None => Ok(timestamps),
    }
}
