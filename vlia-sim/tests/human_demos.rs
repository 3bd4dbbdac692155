//! Human demonstrations: the eyes land on the instructed object and lead the hand by the
//! configured time; generation is deterministic down to the bytes.

use vlia_core::{GazePoint, ImageSize, LayoutKind};
use vlia_sim::eval::ClosedLoopConfig;
use vlia_sim::human_demo::{HumanClip, HumanDemoConfig, generate_clip};
use vlia_sim::render::Renderer;
use vlia_sim::robot_demo::record_robot_demo;
use vlia_sim::scene::Audience;

fn renderer() -> Renderer {
    Renderer::new(ImageSize::new(64, 64).unwrap(), vlia_sim::CAMERA_FOV_DEG).unwrap()
}

/// Projected centre of the instructed object's starting position in frame `k`.
fn target_pixel(clip: &HumanClip, k: usize, r: &Renderer) -> GazePoint {
    let camera_from_world = clip.frames[k].world_from_camera.inverse();
    r.intrinsics()
        .project(&(camera_from_world * clip.scene.target_object().position))
        .unwrap()
}

/// Seconds from the first frame whose valid gaze is within 2 px of the target to the
/// hand's arrival, and the mean gaze error over the fixation.
fn measured_lead(clip: &HumanClip, r: &Renderer, fps: f64) -> (f64, f32) {
    let arrive = (clip.hand_at_target_s * fps).round() as usize;
    let first = (0..clip.frames.len())
        .find(|&k| {
            let g = clip.frames[k].gaze;
            k as f64 / fps >= clip.gaze_to_target_s
                && g.valid
                && g.point.distance(target_pixel(clip, k, r)) < 2.0
        })
        .expect("the eyes reach the target");
    let errors: Vec<f32> = (first..=arrive)
        .filter(|&k| clip.frames[k].gaze.valid)
        .map(|k| clip.frames[k].gaze.point.distance(target_pixel(clip, k, r)))
        .collect();
    // Without blinks, every label of the fixation survives the filter.
    assert_eq!(
        errors.len(),
        arrive - first + 1,
        "labels masked during the fixation ({first}..={arrive})"
    );
    (
        clip.hand_at_target_s - first as f64 / fps,
        errors.iter().sum::<f32>() / errors.len() as f32,
    )
}

#[test]
fn gaze_fixates_the_target_before_the_hand_arrives() {
    let r = renderer();
    for lead in [(0.3, 0.5), (0.8, 0.9)] {
        // No blinks here: they mask frames at random and are tested on their own.
        let config = HumanDemoConfig {
            gaze_lead_s: lead,
            blink_rate_hz: 0.0,
            ..HumanDemoConfig::default()
        };
        for seed in 0..20 {
            let clip = generate_clip(seed, Audience::HumanOnTask, r.intrinsics(), &config).unwrap();
            let (measured, error) = measured_lead(&clip, &r, config.fps);
            // The label arrives one saccade (40 ms) plus at most a frame after the eyes
            // start moving, and the lead is measured in whole frames.
            assert!(
                measured >= lead.0 - 0.1 && measured <= lead.1 + 0.04,
                "seed {seed}: lead {measured} for {lead:?}"
            );
            assert!(error < 1.0, "seed {seed}: mean fixation error {error} px");
        }
    }
}

#[test]
fn blinks_and_saccades_are_masked_out() {
    let r = renderer();
    let blinky = HumanDemoConfig {
        blink_rate_hz: 2.0,
        ..HumanDemoConfig::default()
    };
    let calm = HumanDemoConfig {
        blink_rate_hz: 0.0,
        ..HumanDemoConfig::default()
    };
    let invalid = |config: &HumanDemoConfig| -> usize {
        (0..10)
            .map(|seed| generate_clip(seed, Audience::HumanOnTask, r.intrinsics(), config).unwrap())
            .map(|c| c.frames.iter().filter(|f| !f.gaze.valid).count())
            .sum()
    };
    let (with_blinks, without) = (invalid(&blinky), invalid(&calm));
    // Without blinks only the frames at the (two or three) saccades of each clip drop out.
    assert!(without > 0 && without <= 10 * 3 * 2, "{without}");
    assert!(with_blinks > 2 * without, "{with_blinks} vs {without}");
}

#[test]
fn gaze_moves_to_the_plate_before_placing() {
    let r = renderer();
    let config = HumanDemoConfig::default();
    for seed in 0..10 {
        let clip = generate_clip(seed, Audience::HumanOnTask, r.intrinsics(), &config).unwrap();
        let at_plate = clip.hand_at_plate_s.expect("on-task clips place");
        let k = (at_plate * config.fps).floor() as usize;
        let camera_from_world = clip.frames[k].world_from_camera.inverse();
        let plate = r
            .intrinsics()
            .project(&(camera_from_world * clip.scene.plate))
            .unwrap();
        let g = (k.saturating_sub(3)..=k)
            .map(|j| clip.frames[j].gaze)
            .find(|g| g.valid)
            .expect("a valid label near placing");
        assert!(
            g.point.distance(plate) < 1.5,
            "seed {seed}: {:?} vs plate {plate:?}",
            g.point
        );
        assert!(clip.gaze_to_plate_s.unwrap() < at_plate);
    }
}

#[test]
fn the_same_seed_gives_byte_identical_frames_and_actions() {
    let mut r = renderer();
    let config = HumanDemoConfig::default();
    let a = generate_clip(7, Audience::HumanWild, r.intrinsics(), &config).unwrap();
    let b = generate_clip(7, Audience::HumanWild, r.intrinsics(), &config).unwrap();
    assert_eq!(a, b);
    let (ua, ub) = (a.unified().unwrap(), b.unified().unwrap());
    assert_eq!(ua, ub);
    for t in [0, a.frames.len() / 2, a.frames.len() - 1] {
        assert_eq!(a.render(t, &mut r).data(), b.render(t, &mut r).data());
    }
    assert_ne!(
        a,
        generate_clip(8, Audience::HumanWild, r.intrinsics(), &config).unwrap()
    );

    let closed_loop = ClosedLoopConfig::default();
    let da = record_robot_demo(3, &closed_loop, &mut r).unwrap();
    let db = record_robot_demo(3, &closed_loop, &mut r).unwrap();
    assert_eq!(da, db);
    let aloha = vlia_embodiments::aloha::Aloha::new(LayoutKind::ZeroPad);
    assert_eq!(
        da.render(20, &mut r, &aloha).data(),
        db.render(20, &mut r, &aloha).data()
    );
}

#[test]
fn human_samples_are_valid_and_in_the_first_camera_frame() {
    let mut r = renderer();
    let clip = generate_clip(
        2,
        Audience::HumanOnTask,
        r.intrinsics(),
        &HumanDemoConfig::default(),
    )
    .unwrap();
    let unified = clip.unified().unwrap();
    let s = clip.sample(10, 16, &unified, &mut r).unwrap();
    s.validate().unwrap();
    assert_eq!(s.horizon(), 16);
    assert_eq!(s.embodiment, "human_hands");
    // The acting hand is real, the other is masked out of the loss.
    assert_eq!(s.loss_mask(0).count(), 24);
    // Frame 0's wrist, in frame 0's camera, equals the world wrist moved into that camera.
    let camera_from_world = clip.frames[0].world_from_camera.inverse();
    let expected = camera_from_world * clip.frames[0].hand.wrist_position;
    let offset = clip.hand.offset();
    for (i, e) in [expected.x, expected.y, expected.z].into_iter().enumerate() {
        assert!((f64::from(unified[0][offset + i]) - e).abs() < 1e-5);
    }
}

#[test]
fn every_wild_and_on_task_clip_generates() {
    let r = renderer();
    for seed in 0..300 {
        for audience in [Audience::HumanWild, Audience::HumanOnTask] {
            let clip = generate_clip(seed, audience, r.intrinsics(), &HumanDemoConfig::default())
                .unwrap_or_else(|e| panic!("seed {seed} {audience:?}: {e}"));
            assert!(
                clip.frames.len() > 60,
                "seed {seed}: {} frames",
                clip.frames.len()
            );
        }
    }
}
