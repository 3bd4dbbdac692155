//! The stand-in for `reader.rs` in a build without the `hdf5` feature: never called,
//! since opening clips is refused first with a message naming the feature.

use std::path::Path;

use vlia_core::data_sources::DatasetSourceConfig;
use vlia_core::gaze_filter::GazeFilterConfig;

use super::{Clip, check_reader_built};
use crate::error::Result;

pub(super) fn read_instruction(path: &Path) -> Result<String> {
    check_reader_built(path)?;
    unreachable!("check_reader_built refuses every path in a build without the reader")
}

pub(super) fn read_clip(
    path: &Path,
    _config: &DatasetSourceConfig,
    _source_fps: f64,
    _fps: f64,
    _filter: &GazeFilterConfig,
) -> Result<Clip> {
    check_reader_built(path)?;
    unreachable!("check_reader_built refuses every path in a build without the reader")
}
