//! Human demonstrations: the eyes land on the instructed object and lead the hand by the
//! configured time; generation is deterministic down to the bytes.

use vlia_core::{GazePoint, ImageSize, LayoutKind};
use vlia_sim::eval::ClosedLoopConfig;
use vlia_sim::human_demo::{ClipPhase, HumanClip, HumanDemoConfig, generate_clip};
use vlia_sim::render::Renderer;
use vlia_sim::robot_demo::record_robot_demo;
use vlia_sim::scene::Audience;

fn renderer() -> Renderer {
    Renderer::new(ImageSize::new(64, 64).unwrap(), vlia_sim::CAMERA_FOV_DEG).unwrap()
}

fn calm() -> HumanDemoConfig {
    // No blinks: they mask frames at random and are tested on their own.
    HumanDemoConfig {
        blink_rate_hz: 0.0,
        ..HumanDemoConfig::default()
    }
}

fn clips(audience: Audience, config: &HumanDemoConfig, n: u64) -> Vec<HumanClip> {
    let r = renderer();
    (0..n)
        .map(|seed| generate_clip(seed, audience, r.intrinsics(), config).unwrap())
        .collect()
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len().max(1) as f32
}

#[test]
fn intention_frames_show_the_named_object_and_no_instruction_free_guess_matches() {
    let r = renderer();
    let camera = r.intrinsics();
    let centre = GazePoint::new(32.0, 32.0);
    for audience in [Audience::HumanOnTask, Audience::HumanWild] {
        let (mut named, mut nearest, mut middle) = (Vec::new(), Vec::new(), Vec::new());
        let (mut frames, mut nearest_is_named) = (0, 0);
        for clip in clips(audience, &HumanDemoConfig::default(), 100) {
            for k in 0..clip.frames.len() {
                if clip.phase(k) != ClipPhase::Intention {
                    continue;
                }
                frames += 1;
                let g = clip.frames[k].gaze;
                if !g.valid {
                    continue;
                }
                let (object, guess) = (
                    clip.named_object_pixel(k, camera).unwrap(),
                    clip.nearest_object_pixel(k, camera).unwrap(),
                );
                nearest_is_named += usize::from(object == guess);
                named.push(g.point.distance(object));
                nearest.push(g.point.distance(guess));
                middle.push(g.point.distance(centre));
            }
        }
        let valid = named.len() as f32 / frames as f32;
        let lucky = nearest_is_named as f32 / named.len() as f32;
        let close = named.iter().filter(|&&d| d <= 3.0).count() as f32 / named.len() as f32;
        let (named, nearest, middle) = (mean(&named), mean(&nearest), mean(&middle));
        println!(
            "{audience:?}: {frames} intention frames, {:.1}% with a label, {:.1}% of those within 3 px \
             of the named object; mean distance to the label: named object {named:.2} px, \
             nearest object to the hand {nearest:.2} px (it is the named one in {:.1}%), \
             image centre {middle:.2} px",
            100.0 * valid,
            100.0 * close,
            100.0 * lucky
        );
        assert!(
            close >= 0.9,
            "{audience:?}: only {close} of intention labels on the object"
        );
        assert!(
            nearest >= 3.0 * named && middle >= 3.0 * named,
            "{audience:?}: an instruction-free guess is too good: nearest {nearest}, centre {middle}, named {named}"
        );
    }
}

#[test]
fn the_eyes_wait_on_the_object_and_reach_it_before_a_third_of_the_hand_path() {
    let r = renderer();
    let camera = r.intrinsics();
    let config = calm();
    for clip in clips(Audience::HumanOnTask, &config, 40) {
        let tl = clip.timeline;
        let first_on_object = (0..clip.frames.len())
            .find(|&k| {
                let g = clip.frames[k].gaze;
                g.valid
                    && g.point
                        .distance(clip.named_object_pixel(k, camera).unwrap())
                        <= 3.0
            })
            .expect("the eyes reach the object");
        let t_eyes = first_on_object as f64 / config.fps;
        // The label lands one saccade (40 ms), one eye-tracker sample (the I-VT filter's
        // velocity looks at neighbours) and at most a video frame after the eyes leave.
        assert!(
            t_eyes <= tl.gaze_to_target_s + 0.04 + 1.0 / config.gaze_hz + 1.0 / config.fps + 1e-9,
            "the label lands {} s after the saccade starts",
            t_eyes - tl.gaze_to_target_s
        );
        let latency = tl.movement_onset_s - tl.gaze_to_target_s;
        assert!(
            (config.eye_hand_latency_s.0..=config.eye_hand_latency_s.1).contains(&latency),
            "{latency}"
        );
        // How far the wrist has gone along its reach when the eyes are on the object.
        let rest = clip.frames[0].hand.wrist_position;
        let at_target = (tl.hand_at_target_s * config.fps).round() as usize;
        let path = (clip.frames[at_target].hand.wrist_position - rest).norm();
        let covered = (clip.frames[first_on_object].hand.wrist_position - rest).norm();
        assert!(covered < path / 3.0, "covered {covered} of {path}");
        // No label before the eyes are on the task.
        for k in 0..clip.frames.len() {
            if clip.phase(k) == ClipPhase::FirstLook {
                assert!(
                    !clip.frames[k].gaze.valid,
                    "first-look frame {k} has a label"
                );
            }
        }
    }
}

#[test]
fn the_eyes_leave_at_lift_off_for_the_plate_and_arrive_before_the_object() {
    let r = renderer();
    let camera = r.intrinsics();
    let config = calm();
    for clip in clips(Audience::HumanOnTask, &config, 30) {
        let tl = clip.timeline;
        let lift = (tl.lift_off_s * config.fps).ceil() as usize;
        let arrive = (tl.hand_at_plate_s.expect("on-task clips place") * config.fps) as usize;
        // From two frames after lift-off (past the saccade) to the release, the valid
        // labels are on the plate.
        for k in lift + 2..clip.frames.len() {
            let g = clip.frames[k].gaze;
            if g.valid {
                let plate = clip.project(k, camera, clip.scene.plate).unwrap();
                assert!(
                    g.point.distance(plate) < 1.5,
                    "frame {k}: {:?} vs {plate:?}",
                    g.point
                );
            }
        }
        assert!(lift + 2 < arrive, "the eyes arrive before the object");
    }
}

#[test]
fn no_label_points_at_the_empty_start_spot_of_a_carried_object() {
    let r = renderer();
    let camera = r.intrinsics();
    let mut carried_frames = 0;
    for audience in [Audience::HumanOnTask, Audience::HumanWild] {
        for clip in clips(audience, &calm(), 60) {
            let start = clip.scene.target_object().position;
            for k in 0..clip.frames.len() {
                if !matches!(clip.phase(k), ClipPhase::Carrying | ClipPhase::Placing) {
                    continue;
                }
                let g = clip.frames[k].gaze;
                let spot = clip.project(k, camera, start).unwrap();
                let object = clip.named_object_pixel(k, camera).unwrap();
                if !g.valid || object.distance(spot) < 6.0 {
                    continue; // the object has not left its spot yet
                }
                carried_frames += 1;
                assert!(
                    g.point.distance(spot) > 3.0,
                    "{audience:?} seed {:?} frame {k}: the label points at the empty spot",
                    clip.scene.instruction
                );
            }
        }
    }
    assert!(carried_frames > 500, "{carried_frames}");
}

#[test]
fn in_a_pick_up_the_eyes_follow_the_lifted_object() {
    let r = renderer();
    let camera = r.intrinsics();
    let mut checked = 0;
    for clip in clips(Audience::HumanWild, &calm(), 40) {
        if clip.timeline.placing_s.is_some() {
            continue;
        }
        let lift = (clip.timeline.lift_off_s * clip.fps).ceil() as usize;
        for k in lift + 2..clip.frames.len() {
            let g = clip.frames[k].gaze;
            if g.valid {
                let object = clip.named_object_pixel(k, camera).unwrap();
                assert!(g.point.distance(object) < 2.0, "frame {k}");
                checked += 1;
            }
        }
    }
    assert!(checked > 50, "{checked}");
}

#[test]
fn blinks_and_saccades_are_masked_out() {
    let r = renderer();
    let blinky = HumanDemoConfig {
        blink_rate_hz: 2.0,
        ..HumanDemoConfig::default()
    };
    let invalid = |config: &HumanDemoConfig| -> usize {
        (0..10)
            .map(|seed| generate_clip(seed, Audience::HumanOnTask, r.intrinsics(), config).unwrap())
            .map(|c| {
                (0..c.frames.len())
                    .filter(|&k| c.phase(k) != ClipPhase::FirstLook && !c.frames[k].gaze.valid)
                    .count()
            })
            .sum()
    };
    let (with_blinks, without) = (invalid(&blinky), invalid(&calm()));
    // Without blinks only the frames at the one or two saccades after the first look drop
    // out.
    assert!(without > 0 && without <= 10 * 2 * 2, "{without}");
    assert!(with_blinks > 2 * without, "{with_blinks} vs {without}");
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
