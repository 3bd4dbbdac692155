//! The human-data path across crates: per-frame hand poses from a moving head camera ->
//! first-frame camera frame -> unified vectors through the `human_hands` embodiment ->
//! normalisation statistics; and raw gaze -> mask -> 30 fps labels.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use vlia_core::camera::PinholeIntrinsics;
use vlia_core::frames::{SourceFrame, to_first_camera_frame};
use vlia_core::gaze_filter::{GazeFilterConfig, GazeSample, gaze_mask};
use vlia_core::gaze_resample::resample_gaze;
use vlia_core::normalization::{NormMode, NormStatsBuilder};
use vlia_core::{GazePoint, Hand, HandPose, ImageSize, LayoutKind, UNIFIED_DIM};

#[test]
fn a_static_hand_seen_by_a_moving_camera_is_static_in_the_first_frame() {
    // The hand stays still in the world while the head pans; a hand tracker reports it in
    // each frame's camera coordinates.
    let world_hand = HandPose {
        wrist_position: Point3::new(0.1, 0.2, 0.6),
        wrist_rotation: Rotation3::from_euler_angles(0.1, 0.2, 0.3),
        fingertips: [0.0, 1.0, 2.0, 3.0, 4.0].map(|i| Point3::new(0.1 + 0.01 * i, 0.25, 0.62)),
    };
    let cameras: Vec<Isometry3<f64>> = (0..30)
        .map(|t| {
            let yaw = 0.01 * t as f64;
            Isometry3::from_parts(
                Translation3::new(0.002 * t as f64, 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw),
            )
        })
        .collect();
    let per_frame: Vec<HandPose> = cameras
        .iter()
        .map(|c| world_hand.transformed(&c.inverse()))
        .collect();
    let aligned =
        to_first_camera_frame(&cameras, &per_frame, SourceFrame::CameraOfEachFrame).unwrap();

    let human = vlia_embodiments::builtin_registry()
        .build("human_hands", LayoutKind::ZeroPad)
        .unwrap();
    let mut stats = NormStatsBuilder::new(UNIFIED_DIM);
    for pose in &aligned {
        let mut native = [0.0f32; UNIFIED_DIM];
        pose.write(Hand::Left, &mut native);
        pose.write(Hand::Right, &mut native);
        let unified = human.to_unified(&native).unwrap();
        stats.push(&unified, &[true; UNIFIED_DIM]).unwrap();
    }
    let stats = stats.finish();
    // Static in the first frame: every dimension has (numerically) zero spread, and the
    // near-constant guard keeps normalisation finite.
    assert!(stats.std.iter().all(|&s| s < 1e-5), "{:?}", stats.std);
    let mut v = [0.0f32; UNIFIED_DIM];
    aligned[10].write(Hand::Left, &mut v);
    aligned[10].write(Hand::Right, &mut v);
    stats.normalize(NormMode::ZScore, &mut v).unwrap();
    assert!(v.iter().all(|x| x.abs() < 1e-3));
}

#[test]
fn a_fixation_trace_becomes_valid_video_labels() {
    let size = ImageSize::new(224, 224).unwrap();
    let camera = PinholeIntrinsics::from_horizontal_fov(size, 90.0).unwrap();
    // 200 Hz: fixation, a saccade at 0.5 s, fixation.
    let samples: Vec<GazeSample> = (0..200)
        .map(|i| {
            let t = i as f64 / 200.0;
            let x = if t < 0.5 {
                50.0
            } else if t < 0.52 {
                50.0 + (t - 0.5) as f32 * 5000.0
            } else {
                150.0
            };
            GazeSample {
                t,
                point: GazePoint::new(x, 100.0),
                confidence: 0.9,
            }
        })
        .collect();
    let mask = gaze_mask(&samples, &camera, &GazeFilterConfig::default()).unwrap();
    let labels = resample_gaze(&samples, &mask, 30.0, 0.0, 30, 0.02).unwrap();
    let valid: Vec<bool> = labels.iter().map(|l| l.valid).collect();
    // Frame 15 lies at 0.5 s, inside the saccade; the frames around it are fixations.
    assert!(!valid[15], "{valid:?}");
    assert!(
        valid[..15].iter().all(|&v| v) && valid[16..].iter().all(|&v| v),
        "{valid:?}"
    );
    assert!((labels[20].point.x - 150.0).abs() < 1e-4);
}
