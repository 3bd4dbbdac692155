#![cfg(feature = "hdf5")]
//! Human clips in the GazeVLA authors' HDF5 layout, written with h5py as their
//! `save_vlia_hdf5` writes them (`tests/fixtures/gazevla/make_fixture.py`), read through
//! `GazeVlaClipSource` and compared with what NumPy computed in the same script
//! (`expected.json`): the 48-D unified vectors in the first camera's OpenCV frame within
//! 1e-5 m (float32 inputs), hand masks and gaze validity (mask and I-VT filter) exactly.

use std::path::PathBuf;

use vlia_core::data_sources::{DatasetFormat, DatasetSourceConfig};
use vlia_core::gaze_filter::GazeFilterConfig;
use vlia_core::sample_source::SampleSource;
use vlia_data::gazevla_hdf5::GazeVlaClipSource;

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/gazevla")
}

fn config(fps: Option<f64>) -> DatasetSourceConfig {
    DatasetSourceConfig {
        format: DatasetFormat::GazevlaHdf5,
        fps,
        ..DatasetSourceConfig::new(fixture().join("clips"), vlia_embodiments::human_hands::NAME)
    }
}

struct Expected {
    text: String,
    unified: Vec<Vec<f64>>,
    hand_mask: Vec<[bool; 2]>,
    gaze_valid: Vec<bool>,
    gaze: Vec<[f64; 2]>,
}

fn expected() -> Vec<Expected> {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture().join("expected.json")).unwrap())
            .unwrap();
    let mut names: Vec<&String> = json.as_object().unwrap().keys().collect();
    names.sort();
    names
        .into_iter()
        .map(|name| {
            let c = &json[name];
            let rows = |key: &str| -> Vec<Vec<f64>> {
                c[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| {
                        r.as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_f64().unwrap())
                            .collect()
                    })
                    .collect()
            };
            Expected {
                text: c["text"].as_str().unwrap().to_string(),
                unified: rows("unified"),
                hand_mask: c["hand_mask"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| [r[0].as_bool().unwrap(), r[1].as_bool().unwrap()])
                    .collect(),
                gaze_valid: c["gaze_valid"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_bool().unwrap())
                    .collect(),
                gaze: rows("gaze").into_iter().map(|g| [g[0], g[1]]).collect(),
            }
        })
        .collect()
}

fn close(a: &[f32], b: &[f64], at: &str) {
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (f64::from(*x) - y).abs() < 1e-5,
            "{at}, value {i}: {x} vs {y}"
        );
    }
}

#[test]
fn clips_convert_as_numpy_computes_them() {
    let mut source =
        GazeVlaClipSource::open(&config(None), 30.0, &GazeFilterConfig::default()).unwrap();
    let want = expected();
    assert_eq!(source.episode_lengths(), [10, 8]);
    let mut valid_gaze = 0;
    for (episode, e) in want.iter().enumerate() {
        let n = e.unified.len();
        for t in 0..n {
            let s = source.sample(episode, t, 3).unwrap();
            let at = format!("clip {episode}, frame {t}");
            // The statistics' sample is the same but for the frame, which it never decodes.
            let mut without = source.sample_without_image(episode, t, 3).unwrap();
            without.image = s.image.clone();
            assert_eq!(without, s, "sample_without_image, {at}");
            assert_eq!(s.instruction, e.text);
            assert_eq!(s.embodiment, vlia_embodiments::human_hands::NAME);
            close(&s.state, &e.unified[t], &format!("{at}: state"));
            for (k, a) in s.actions.iter().enumerate() {
                let step = (t + k + 1).min(n - 1);
                close(a, &e.unified[step], &format!("{at}: action {k}"));
                let m = s.hand_masks[k];
                assert_eq!(
                    [m.left, m.right],
                    e.hand_mask[step],
                    "{at}: hands of action {k}"
                );
            }
            assert_eq!(s.gaze.valid, e.gaze_valid[t], "{at}: gaze validity");
            if s.gaze.valid {
                valid_gaze += 1;
                let got = [f64::from(s.gaze.point.x), f64::from(s.gaze.point.y)];
                // The float32 pixels as JSON wrote them.
                assert!(
                    (got[0] - e.gaze[t][0]).abs() < 1e-6 && (got[1] - e.gaze[t][1]).abs() < 1e-6,
                    "{at}: {got:?} vs {:?}",
                    e.gaze[t]
                );
            }
            assert_eq!(s.image.size().width, 16, "{at}");
        }
    }
    // Frame 3 is masked and frames 6-7 are a saccade in both clips.
    assert_eq!(valid_gaze, 7 + 5);
}

#[test]
fn clips_of_another_rate_are_resampled_to_the_training_rate() {
    // Declared 15 fps, trained at 30: twice the frames, each the nearest source frame.
    let mut source =
        GazeVlaClipSource::open(&config(Some(15.0)), 30.0, &GazeFilterConfig::default()).unwrap();
    let want = expected();
    assert_eq!(source.episode_lengths(), [19, 15]);
    for (episode, e) in want.iter().enumerate() {
        for t in 0..source.episode_lengths()[episode] {
            let nearest = ((t as f64) / 2.0).round() as usize;
            let s = source.sample(episode, t, 1).unwrap();
            close(
                &s.state,
                &e.unified[nearest],
                &format!("clip {episode}, frame {t}"),
            );
        }
    }
}

#[test]
fn a_folder_without_clips_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let c = DatasetSourceConfig {
        path: dir.path().to_path_buf(),
        ..config(None)
    };
    let e = GazeVlaClipSource::open(&c, 30.0, &GazeFilterConfig::default()).unwrap_err();
    assert!(e.to_string().contains("no *.hdf5 or *.h5 files"), "{e}");
}

fn broken(name: &str) -> String {
    let c = DatasetSourceConfig {
        path: fixture().join("broken").join(name),
        ..config(None)
    };
    match GazeVlaClipSource::open(&c, 30.0, &GazeFilterConfig::default()) {
        Ok(_) => panic!("{name} opened, but should not"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_missing_key_names_the_clip_and_the_key() {
    let e = broken("missing_extrinsic");
    assert!(
        e.contains("missing_extrinsic/00000000.hdf5") && e.contains("camera/extrinsic"),
        "{e}"
    );
}

#[test]
fn chunked_images_are_refused_by_name() {
    let e = broken("chunked_images");
    assert!(
        e.contains("images") && e.contains("chunked or compressed"),
        "{e}"
    );
}
