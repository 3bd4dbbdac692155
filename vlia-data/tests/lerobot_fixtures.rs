//! Datasets written by the real `lerobot` package (0.4.4, `LeRobotDataset.create` /
//! `add_frame` / `save_episode`; `tests/fixtures/lerobot/make_fixtures.py`), read back
//! through `LeRobotSource` and compared with the formulas that generated them.
//!
//! `images_v30`: 16x16 PNGs embedded in the data parquet (lossless: exact).
//! `video_v30`: 32x32 AV1 video (libsvtav1, crf 30), decoded with ffmpeg by timestamp:
//! within `VIDEO_TOLERANCE` of the original pixels (lerobot's own decoder: 5 / 255).
//! `images_v21` / `video_v21`: the same rows in lerobot 0.3's v2.1 layout
//! (`make_v21_fixtures.py`, pyarrow; the video one H.264, one file per episode).

mod common;

use common::{aloha_config, embodiment, fixture};
use vlia_core::sample_source::SampleSource;
use vlia_data::lerobot::{CodebaseVersion, LeRobotDataset, LeRobotSource};

/// The largest difference, in 8-bit levels, accepted between a decoded AV1 frame and the
/// frame that was encoded.
const VIDEO_TOLERANCE: u8 = 8;

const TASKS: [&str; 2] = ["pick the red cube", "pick the blue ball"];
const LENGTHS: [usize; 2] = [5, 3];

/// make_fixtures.py's `frame_values`, in the same f32 arithmetic as numpy's.
fn state(ep: usize, frame: usize) -> Vec<f32> {
    (0..14)
        .map(|d| (100 * ep + frame) as f32 + 0.1f32 * d as f32)
        .collect()
}
fn action(ep: usize, frame: usize) -> Vec<f32> {
    (0..14)
        .map(|d| (100 * ep + frame) as f32 + 0.5 + 0.1f32 * d as f32)
        .collect()
}
fn pixel(ep: usize, frame: usize, size: usize, y: usize, x: usize, c: usize) -> u8 {
    let scale = 64 / size;
    (scale * y + scale * x + 8 * frame + 40 * c + 20 * ep).min(255) as u8
}

fn check(name: &str, size: usize, tolerance: u8) {
    let mut source = LeRobotSource::open(
        &aloha_config(&fixture(name)),
        embodiment(vlia_embodiments::aloha::NAME),
    )
    .unwrap();
    assert_eq!(source.episode_lengths(), LENGTHS);
    assert_eq!(source.fps(), 25);
    assert_eq!(source.invalid_gaze_frames, 0);
    let mut worst = 0u8;
    for (ep, &len) in LENGTHS.iter().enumerate() {
        for frame in 0..len {
            let s = source.sample(ep, frame, 4).unwrap();
            // The statistics' sample is the same but for the frame, which it never decodes.
            let mut without = source.sample_without_image(ep, frame, 4).unwrap();
            without.image = s.image.clone();
            assert_eq!(
                without, s,
                "sample_without_image, episode {ep}, frame {frame}"
            );
            assert_eq!(s.instruction, TASKS[ep]);
            assert_eq!(&s.state[..14], state(ep, frame).as_slice());
            assert!(s.state[14..].iter().all(|&v| v == 0.0), "zero padding");
            for (k, a) in s.actions.iter().enumerate() {
                // Past the episode's end the last action repeats (LeRobot's pad).
                assert_eq!(&a[..14], action(ep, (frame + k).min(len - 1)).as_slice());
            }
            let g = s.gaze;
            assert!(g.valid);
            let want = [0.25 * frame as f32, -0.5 * ep as f32];
            let px = [
                (want[0] + 1.0) / 2.0 * size as f32,
                (want[1] + 1.0) / 2.0 * size as f32,
            ];
            assert!(
                (g.point.x - px[0]).abs() < 1e-5 && (g.point.y - px[1]).abs() < 1e-5,
                "{g:?}"
            );
            assert_eq!(s.image.size().width as usize, size);
            for (i, &v) in s.image.data().iter().enumerate() {
                let (y, x, c) = (i / (3 * size), (i / 3) % size, i % 3);
                worst = worst.max(v.abs_diff(pixel(ep, frame, size, y, x, c)));
            }
        }
    }
    assert!(
        worst <= tolerance,
        "{name}: largest pixel difference {worst} > {tolerance}"
    );
    eprintln!("{name}: largest pixel difference {worst} (tolerance {tolerance})");
}

#[test]
fn reads_lerobots_embedded_image_dataset_exactly() {
    let dataset = LeRobotDataset::open(&fixture("images_v30")).unwrap();
    assert_eq!(dataset.version, CodebaseVersion::V30);
    assert_eq!(dataset.tasks, TASKS);
    check("images_v30", 16, 0);
}

#[test]
fn reads_lerobots_av1_video_dataset_by_timestamp() {
    check("video_v30", 32, VIDEO_TOLERANCE);
}

#[test]
fn reads_the_v21_layout_of_the_same_rows() {
    let dataset = LeRobotDataset::open(&fixture("images_v21")).unwrap();
    assert_eq!(dataset.version, CodebaseVersion::V21);
    assert_eq!(dataset.tasks, TASKS);
    check("images_v21", 16, 0);
    check("video_v21", 32, VIDEO_TOLERANCE);
}
