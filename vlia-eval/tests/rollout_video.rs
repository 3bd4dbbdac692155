//! Rollout videos: one frame per step of the episode, at the drawer's size, with the
//! intention marker where the policy's gaze was; a full disk is a clear error.

use std::path::PathBuf;

use vlia_core::{GazePoint, LayoutKind, Observation, Policy, PolicyError, PolicyOutput};
use vlia_embodiments::aloha::Aloha;
use vlia_eval::video::encoder::{encode_into, probe_mp4, write_mp4};
use vlia_eval::video::overlay::INTENTION;
use vlia_eval::video::rollout::{FrameDrawer, Rollout};
use vlia_sim::config::WorldConfig;
use vlia_sim::eval::{ClosedLoopConfig, run_episode};
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::scene::{Scene, Split};
use vlia_sim::world::GazeWorld;

/// The scripted expert, saying it looks at a fixed point.
struct LookingExpert {
    expert: ScriptedExpert,
    gaze: GazePoint,
}

impl Policy for LookingExpert {
    fn infer(&mut self, observation: &Observation) -> Result<PolicyOutput, PolicyError> {
        let mut out = self.expert.infer(observation)?;
        out.gaze = Some(self.gaze);
        Ok(out)
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vlia-video-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_rollout_video_has_a_frame_per_step_and_the_marker_on_the_gaze() {
    let world = WorldConfig::default();
    let closed_loop = ClosedLoopConfig {
        max_steps: 120,
        ..GazeWorld::closed_loop(&world)
    };
    let scene = Scene::robot(7, Split::Id);
    let gaze = GazePoint::new(20.0, 40.0);
    let mut policy = LookingExpert {
        expert: ScriptedExpert::plan(
            &scene,
            &Aloha::new(LayoutKind::ZeroPad),
            &closed_loop.sim,
            16,
        )
        .unwrap(),
        gaze,
    };
    let mut renderer = GazeWorld::renderer(&world).unwrap();
    let result = run_episode(&scene, &mut policy, &mut renderer, &closed_loop, true).unwrap();
    let trace = result.trace.as_ref().expect("traced");
    assert_eq!(
        trace.steps.len(),
        result.steps + 1,
        "the start and one per step"
    );
    assert_eq!(trace.actions.len(), result.steps);

    let mut drawer = FrameDrawer::new(128, world.image_size, world.fov_deg).unwrap();
    let rollout = Rollout {
        trace,
        result: &result,
        title: "id, episode 1".into(),
    };
    // The ring around the gaze, scaled to the frame: its rightmost point is yellow.
    let frame = drawer.frame(&rollout, 3).unwrap();
    let at = drawer.gaze_in_frame(gaze);
    let radius = 128.0 / 26.0;
    let (x, y) = ((at.x + radius).round() as u32, at.y.round() as u32);
    let i = 3 * (y * frame.size().width + x) as usize;
    assert_eq!(&frame.data()[i..i + 3], &INTENTION, "ring at ({x}, {y})");
    assert_eq!(
        at,
        GazePoint::new(40.0, 80.0),
        "64-pixel world, 128-pixel video"
    );

    let dir = scratch("frames");
    let path = dir.join("id_01.mp4");
    let steps = trace.steps.len();
    let written = write_mp4(
        &path,
        drawer.frame_size(),
        30.0,
        (0..steps).map(|t| drawer.frame(&rollout, t)),
    )
    .unwrap();
    assert_eq!(written, steps);
    let (frames, size) = probe_mp4(&path).unwrap();
    assert_eq!(frames, steps);
    assert_eq!(size, drawer.frame_size());
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_full_disk_or_a_bad_frame_is_a_clear_error_and_leaves_no_file() {
    let size = vlia_core::ImageSize::new(32, 32).unwrap();
    let frames = || (0..5).map(|_| Ok(vlia_core::Image::black(size)));
    let err = encode_into(std::path::Path::new("/dev/full"), size, 30.0, frames())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("/dev/full") && err.contains("No space left"),
        "{err}"
    );

    let dir = scratch("bad");
    let path = dir.join("odd.mp4");
    let odd = vlia_core::ImageSize::new(31, 32).unwrap();
    let err = write_mp4(&path, odd, 30.0, frames())
        .unwrap_err()
        .to_string();
    assert!(err.contains("even"), "{err}");
    let mixed = (0..3).map(|k| Ok(vlia_core::Image::black(if k == 2 { odd } else { size })));
    let err = write_mp4(&path, size, 30.0, mixed).unwrap_err().to_string();
    assert!(err.contains("frame 2") && err.contains("one size"), "{err}");
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing left behind"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
