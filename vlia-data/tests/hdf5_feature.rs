//! The HDF5 clip reader is a cargo feature (`hdf5`, linking libhdf5): with it the fixture
//! clips open (`gazevla_hdf5.rs` checks what they hold); without it opening them, or
//! reading their instructions, is refused with a message that names the feature.

use std::path::PathBuf;

use vlia_core::data_sources::{DatasetFormat, DatasetSourceConfig};
use vlia_core::gaze_filter::GazeFilterConfig;
use vlia_data::gazevla_hdf5::{GazeVlaClipSource, READER_BUILT};

#[test]
fn the_reader_is_there_exactly_when_the_feature_is() {
    assert_eq!(READER_BUILT, cfg!(feature = "hdf5"));
    let clips = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gazevla/clips");
    let config = DatasetSourceConfig {
        format: DatasetFormat::GazevlaHdf5,
        ..DatasetSourceConfig::new(&clips, vlia_embodiments::human_hands::NAME)
    };
    let opened = GazeVlaClipSource::open(&config, 30.0, &GazeFilterConfig::default());
    let instructions = vlia_data::dataset_instructions(&config);
    if READER_BUILT {
        assert!(opened.is_ok(), "{:?}", opened.err());
        assert_eq!(instructions.unwrap().len(), 2);
    } else {
        for message in [
            opened.unwrap_err().to_string(),
            instructions.unwrap_err().to_string(),
        ] {
            assert!(message.contains("`hdf5` cargo feature"), "{message}");
            assert!(message.contains("libhdf5-dev"), "{message}");
            assert!(message.contains(clips.to_str().unwrap()), "{message}");
        }
    }
}
