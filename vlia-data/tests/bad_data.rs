//! Damaged datasets get errors that name the file, the key and the episode: each case
//! copies a fixture written by lerobot, breaks one thing, and checks the message.

mod common;

use std::path::{Path, PathBuf};

use common::{aloha_config as config, embodiment, fixture};
use vlia_core::data_sources::{DatasetSourceConfig, GazeConvention};
use vlia_core::sample_source::SampleSource;
use vlia_data::lerobot::LeRobotSource;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// A writable copy of a fixture.
fn copy_of(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join(name);
    copy_dir(&fixture(name), &root);
    (dir, root)
}

fn open_err(config: &DatasetSourceConfig, body: &str) -> String {
    match LeRobotSource::open(config, embodiment(body)) {
        Ok(_) => panic!("{} opened, but should not", config.path.display()),
        Err(e) => e.to_string(),
    }
}

fn assert_mentions(message: &str, parts: &[&str]) {
    for p in parts {
        assert!(message.contains(p), "`{message}` does not mention `{p}`");
    }
}

fn edit_info(root: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let path = root.join("meta/info.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut info);
    std::fs::write(&path, info.to_string()).unwrap();
}

const ALOHA: &str = vlia_embodiments::aloha::NAME;

#[test]
fn an_unknown_codebase_version_is_refused_by_name() {
    let (_dir, root) = copy_of("images_v30");
    edit_info(&root, |i| i["codebase_version"] = "v2.0".into());
    let e = open_err(&config(&root), ALOHA);
    assert_mentions(
        &e,
        &[
            "meta/info.json",
            "codebase_version",
            "`v2.0`",
            "v2.1 and v3.0",
        ],
    );
}

#[test]
fn a_missing_key_lists_the_features_there_are() {
    let (_dir, root) = copy_of("images_v30");
    let mut c = config(&root);
    c.state_key = "observation.joints".into();
    let e = open_err(&c, ALOHA);
    assert_mentions(
        &e,
        &[
            "features.observation.joints",
            "observation.state",
            "left_eye",
        ],
    );
    c = config(&root);
    c.gaze_key = Some("right_eye".into());
    assert_mentions(&open_err(&c, ALOHA), &["features.right_eye"]);
}

#[test]
fn a_state_of_another_embodiment_is_a_shape_error() {
    let (_dir, root) = copy_of("images_v30");
    let e = open_err(&config(&root), vlia_embodiments::human_hands::NAME);
    assert_mentions(
        &e,
        &["features.observation.state", "[14]", "human_hands", "48"],
    );
}

#[test]
fn a_truncated_parquet_names_its_file() {
    let (_dir, root) = copy_of("images_v30");
    let data = root.join("data/chunk-000/file-000.parquet");
    let bytes = std::fs::read(&data).unwrap();
    std::fs::write(&data, &bytes[..bytes.len() / 2]).unwrap();
    let e = open_err(&config(&root), ALOHA);
    assert_mentions(&e, &["data/chunk-000/file-000.parquet", "parquet"]);
}

#[test]
fn frame_counts_that_disagree_with_the_data_are_refused() {
    let (_dir, root) = copy_of("images_v30");
    edit_info(&root, |i| i["total_frames"] = 9.into());
    let e = open_err(&config(&root), ALOHA);
    assert_mentions(&e, &["total_frames", "says 9 frames", "hold 8"]);
}

#[test]
fn gaze_outside_its_convention_names_the_episode_and_frame() {
    // The fixture's left_eye y is -0.5 in episode 1: valid centred, out of range as unit.
    let (_dir, root) = copy_of("images_v30");
    let mut c = config(&root);
    c.gaze_convention = GazeConvention::Unit;
    let e = open_err(&c, ALOHA);
    assert_mentions(
        &e,
        &[
            "episode 1, frame 0",
            "left_eye",
            "outside [0, 1]",
            "gaze_convention",
        ],
    );
}

#[test]
fn a_corrupt_video_fails_the_frame_that_needs_it_naming_the_file() {
    let (_dir, root) = copy_of("video_v30");
    let video = root.join("videos/observation.images.head/chunk-000/file-000.mp4");
    let mut bytes = std::fs::read(&video).unwrap();
    bytes.truncate(bytes.len() / 3);
    std::fs::write(&video, &bytes).unwrap();
    // Opening reads only the tables; the video is decoded when a frame is asked for.
    let mut source = LeRobotSource::open(&config(&root), embodiment(ALOHA)).unwrap();
    let e = source.sample(1, 2, 1).unwrap_err().to_string();
    assert_mentions(&e, &["file-000.mp4"]);
}

#[test]
fn a_missing_video_file_is_named() {
    let (_dir, root) = copy_of("video_v30");
    std::fs::remove_file(root.join("videos/observation.images.head/chunk-000/file-000.mp4"))
        .unwrap();
    let mut source = LeRobotSource::open(&config(&root), embodiment(ALOHA)).unwrap();
    let e = source.sample(0, 0, 1).unwrap_err().to_string();
    assert_mentions(&e, &["file-000.mp4", "does not exist"]);
}

#[test]
fn a_folder_without_info_is_not_a_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let e = open_err(&config(dir.path()), ALOHA);
    assert_mentions(&e, &["meta/info.json", "not a LeRobot dataset"]);
}

#[test]
fn a_task_count_that_disagrees_with_the_tasks_is_refused() {
    let (_dir, root) = copy_of("images_v30");
    edit_info(&root, |i| i["total_tasks"] = 7.into());
    let e = open_err(&config(&root), ALOHA);
    assert_mentions(&e, &["total_tasks", "says 7 tasks"]);
}

#[test]
fn a_camera_side_past_any_camera_is_refused_not_wrapped() {
    let (_dir, root) = copy_of("images_v30");
    // 2^32 + 64: as a u32 it would wrap to 64.
    edit_info(&root, |i| {
        let shape = &mut i["features"]["observation.images.head"]["shape"];
        shape[0] = 4_294_967_360u64.into();
    });
    let e = open_err(&config(&root), ALOHA);
    assert_mentions(
        &e,
        &["features.observation.images.head.shape", "4294967360"],
    );
}

/// Rewrites the float column `key` of the parquet file at `path` through `edit(row, v)`.
fn edit_float_column(path: &Path, key: &str, edit: impl Fn(usize, f64) -> f64) {
    use arrow_array::{Array, ArrayRef, Float32Array, Float64Array, RecordBatch};
    use parquet::arrow::ArrowWriter;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let file = std::fs::File::open(path).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let batches: Vec<RecordBatch> = reader.map(Result::unwrap).collect();
    let schema = batches[0].schema();
    let index = schema.index_of(key).unwrap();
    let mut row = 0;
    let edited: Vec<RecordBatch> = batches
        .iter()
        .map(|batch| {
            let column = batch.column(index);
            let new: ArrayRef = if let Some(c) = column.as_any().downcast_ref::<Float32Array>() {
                std::sync::Arc::new(Float32Array::from_iter_values(
                    (0..c.len()).map(|i| edit(row + i, f64::from(c.value(i))) as f32),
                ))
            } else {
                let c = column.as_any().downcast_ref::<Float64Array>().unwrap();
                std::sync::Arc::new(Float64Array::from_iter_values(
                    (0..c.len()).map(|i| edit(row + i, c.value(i))),
                ))
            };
            row += batch.num_rows();
            let mut columns = batch.columns().to_vec();
            columns[index] = new;
            RecordBatch::try_new(schema.clone(), columns).unwrap()
        })
        .collect();
    let mut writer =
        ArrowWriter::try_new(std::fs::File::create(path).unwrap(), schema, None).unwrap();
    for batch in &edited {
        writer.write(batch).unwrap();
    }
    writer.close().unwrap();
}

#[test]
fn a_nan_frame_timestamp_is_refused_naming_the_frame() {
    let (_dir, root) = copy_of("video_v30");
    edit_float_column(
        &root.join("data/chunk-000/file-000.parquet"),
        "timestamp",
        |row, t| {
            if row == 3 { f64::NAN } else { t }
        },
    );
    let e = open_err(&config(&root), ALOHA);
    assert_mentions(&e, &["episode 0, frame 3", "timestamp is NaN"]);
}
