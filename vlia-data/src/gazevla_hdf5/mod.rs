//! Egocentric human clips in the GazeVLA authors' per-clip HDF5 layout
//! (`lichy2004/GazeVLA-Data`, `src/utils/data_format.py`, `save_vlia_hdf5`), as a
//! [`SampleSource`] in the unified 48-D layout:
//!
//! - `images` (N,) fixed-length byte strings: JPEG bytes, zero-padded to the longest;
//! - root attribute `text`: the instruction;
//! - `camera/intrinsic` [3, 3]; `camera/extrinsic` [N, 4, 4], world_from_camera, with the
//!   tool's camera axes x forward, y left, z up;
//! - `hand/keypoint/{left,right}/<joint>` [N, 4, 4] in the world frame (joints `wrist`,
//!   `index1..4`, `middle1..4`, `pinky1..4`, `ring1..4`, `thumb1..4`; the tips are `*4`);
//! - `gaze` [N, 2] pixels; `mask/hand` [N, 2] (left, right) and `mask/gaze` [N, 1].
//!
//! Each clip becomes: hands in the first frame's camera frame with OpenCV axes (x right,
//! y down, z forward; vlia-core's `to_first_camera_frame`), the wrist rotation as the
//! tool stores it; gaze labels through vlia-core's gaze filter (`data.gaze_filter`) and
//! resampling to `data.fps`; frames, hands and hand masks at the nearest source frame.

use std::path::{Path, PathBuf};

use vlia_core::action_chunk::ChunkSteps;
use vlia_core::data_sources::DatasetSourceConfig;
use vlia_core::gaze_filter::GazeFilterConfig;
use vlia_core::sample_source::SampleSource;
use vlia_core::{
    ActionMask, CoreError, GazeLabel, HandMask, Image, ImageSize, Sample, UnifiedVector,
};

use crate::error::{DataError, Result};
use crate::lerobot::camera::decode_image;

pub mod clip_arrays;
#[cfg(feature = "hdf5")]
mod reader;
#[cfg(not(feature = "hdf5"))]
#[path = "without_reader.rs"]
mod reader;

/// The frame rate the clips are taken to have when the config gives none (the tool stores
/// none; EgoDex, its first source, is 30 Hz).
pub const DEFAULT_CLIP_FPS: f64 = 30.0;

/// One converted clip, at the training frame rate.
#[derive(Debug, Clone)]
pub struct Clip {
    pub(crate) instruction: String,
    pub(crate) jpegs: Vec<Vec<u8>>,
    pub(crate) unified: Vec<UnifiedVector>,
    pub(crate) hands: Vec<HandMask>,
    pub(crate) gaze: Vec<GazeLabel>,
}

impl Clip {
    /// Its frames.
    pub fn len(&self) -> usize {
        self.jpegs.len()
    }

    /// Whether it has no frames (never, for a converted clip).
    pub fn is_empty(&self) -> bool {
        self.jpegs.is_empty()
    }
}

/// A folder of clips (or one clip file).
#[derive(Debug, Clone)]
pub struct GazeVlaClipSource {
    root: PathBuf,
    files: Vec<PathBuf>,
    clips: Vec<Clip>,
    image_size: ImageSize,
    embodiment: String,
}

impl GazeVlaClipSource {
    /// Reads and converts every `*.hdf5` / `*.h5` clip under `config.path` (sorted by
    /// name), resampled to `fps` with `filter`.
    pub fn open(config: &DatasetSourceConfig, fps: f64, filter: &GazeFilterConfig) -> Result<Self> {
        let root = config.path.clone();
        check_reader_built(&root)?;
        let files = clip_files(&root)?;
        let source_fps = config.fps.unwrap_or(DEFAULT_CLIP_FPS);
        let clips = files
            .iter()
            .map(|f| reader::read_clip(f, config, source_fps, fps, filter))
            .collect::<Result<Vec<_>>>()?;
        let mut image_size = None;
        for (clip, file) in clips.iter().zip(&files) {
            let size = decode_image(&clip.jpegs[0])
                .map_err(|m| DataError::invalid(file, "images", m))?
                .size();
            match image_size {
                None => image_size = Some(size),
                Some(s) if s != size => {
                    return Err(DataError::invalid(
                        file,
                        "images",
                        format!(
                            "frames are {}x{}, earlier clips' {}x{}",
                            size.width, size.height, s.width, s.height
                        ),
                    ));
                }
                Some(_) => {}
            }
        }
        Ok(GazeVlaClipSource {
            root,
            files,
            clips,
            image_size: image_size.expect("clip_files finds at least one clip"),
            embodiment: config.embodiment.clone(),
        })
    }

    pub fn image_size(&self) -> ImageSize {
        self.image_size
    }

    /// The clip files, in episode order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
}

impl SampleSource for GazeVlaClipSource {
    fn describe(&self) -> String {
        format!(
            "GazeVLA HDF5 clips {} ({} clips)",
            self.root.display(),
            self.clips.len()
        )
    }

    fn episode_lengths(&self) -> Vec<usize> {
        self.clips.iter().map(|c| c.unified.len()).collect()
    }

    /// As GazeWorld's human clips: the hands at t as the state, those of t+1 ..= t+H as
    /// the actions (the last repeated past the end), each step's hand presence its frame's.
    fn sample(
        &mut self,
        episode: usize,
        frame: usize,
        horizon: usize,
    ) -> vlia_core::Result<Sample> {
        let mut sample = self.sample_without_image(episode, frame, horizon)?;
        sample.image = decode_image(&self.clips[episode].jpegs[frame]).map_err(|m| {
            CoreError::invalid(format!(
                "{}: images[{frame}]: {m}",
                self.files[episode].display()
            ))
        })?;
        Ok(sample)
    }

    fn sample_without_image(
        &mut self,
        episode: usize,
        frame: usize,
        horizon: usize,
    ) -> vlia_core::Result<Sample> {
        let clip = self.clips.get(episode).ok_or_else(|| {
            CoreError::invalid(format!("{} has no clip {episode}", self.describe()))
        })?;
        let last = clip.unified.len() - 1;
        if frame > last {
            return Err(CoreError::invalid(format!(
                "{}: clip {episode} has {} frames, asked for frame {frame}",
                self.describe(),
                last + 1
            )));
        }
        let steps = ChunkSteps::new(frame + 1, horizon, last);
        Ok(Sample {
            image: Image::placeholder(),
            views: Default::default(),
            instruction: clip.instruction.clone(),
            embodiment: self.embodiment.clone(),
            state: clip.unified[frame],
            actions: steps.frames.iter().map(|&s| clip.unified[s]).collect(),
            action_mask: ActionMask::ALL,
            hand_masks: steps.frames.iter().map(|&s| clip.hands[s]).collect(),
            action_is_pad: steps.is_pad,
            gaze: clip.gaze[frame],
        })
    }
}

/// The instruction of every clip under `root` (a folder of clips or one clip file), read
/// without the frames.
pub fn instructions(root: &Path) -> Result<Vec<String>> {
    check_reader_built(root)?;
    clip_files(root)?
        .iter()
        .map(|path| reader::read_instruction(path))
        .collect()
}

/// Whether this build reads HDF5 clips (the `hdf5` cargo feature, which links libhdf5).
pub const READER_BUILT: bool = cfg!(feature = "hdf5");

/// An error naming the feature to enable, when this build has no HDF5 reader.
fn check_reader_built(path: &Path) -> Result<()> {
    if READER_BUILT {
        return Ok(());
    }
    Err(DataError::invalid(
        path,
        "clips",
        "this build reads no GazeVLA HDF5 clips: build with the `hdf5` cargo feature (`cargo run --release -p experiments --features hdf5 ...`, or `--features vlia-data/hdf5`), which links the system's libhdf5 (Debian: libhdf5-dev and pkg-config)",
    ))
}

fn clip_files(root: &Path) -> Result<Vec<PathBuf>> {
    if root.is_file() {
        return Ok(vec![root.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(root)
        .map_err(DataError::io(root))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "hdf5" || e == "h5"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(DataError::invalid(root, "clips", "no *.hdf5 or *.h5 files"));
    }
    Ok(files)
}
