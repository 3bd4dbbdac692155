//! Datasets on disk for VLIA, as [`vlia_core::SampleSource`]s: LeRobot v2.1 / v3.0
//! readers (parquet, embedded images or mp4 video) and a v3.0 writer, so that GazeWorld
//! can be exported and real robot data trained on; and egocentric human clips in the
//! GazeVLA authors' HDF5 layout (libhdf5).

pub mod error;
pub mod gazevla_hdf5;
pub mod lerobot;

pub use error::{DataError, Result};

use vlia_core::data_sources::{DatasetFormat, DatasetSourceConfig};

/// The instructions a dataset holds (LeRobot's tasks, or each HDF5 clip's text), read from
/// its metadata alone: what a word vocabulary for a run on datasets is built from.
pub fn dataset_instructions(dataset: &DatasetSourceConfig) -> Result<Vec<String>> {
    match dataset.format {
        DatasetFormat::Lerobot => Ok(lerobot::LeRobotDataset::open(&dataset.path)?.tasks),
        DatasetFormat::GazevlaHdf5 => gazevla_hdf5::instructions(&dataset.path),
    }
}
