//! Synchronised augmentation on real GazeWorld frames: after a random crop, scale and
//! rotation, the transformed gaze label still points at the same image content (the
//! colour around it matches the colour around the original label), while the
//! untransformed label on the augmented image does not.

use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_core::augment::{AugmentConfig, Augmentation};
use vlia_core::{GazePoint, Image, LayoutKind};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::config::WorldConfig;
use vlia_sim::world::{GazeWorld, Source};

/// Mean RGB of the 3x3 pixels around `p`.
fn colour_around(image: &Image, p: GazePoint) -> [f32; 3] {
    let size = image.size();
    let (cx, cy) = (p.x.floor() as i64, p.y.floor() as i64);
    let mut sum = [0.0f32; 3];
    let mut n = 0.0;
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (x, y) = (cx + dx, cy + dy);
            if x < 0 || y < 0 || x >= i64::from(size.width) || y >= i64::from(size.height) {
                continue;
            }
            let i = 3 * (y as usize * size.width as usize + x as usize);
            for (s, &v) in sum.iter_mut().zip(&image.data()[i..i + 3]) {
                *s += f32::from(v);
            }
            n += 1.0;
        }
    }
    sum.map(|s| s / n)
}

fn difference(a: [f32; 3], b: [f32; 3]) -> f32 {
    a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f32>() / 3.0
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

#[test]
fn the_transformed_gaze_stays_on_the_same_content() {
    let world_config = WorldConfig {
        human_on_task_clips: 4,
        human_wild_clips: 0,
        robot_demos: 0,
        ..WorldConfig::default()
    };
    let mut world = GazeWorld::generate(&world_config, |_, _| {}).unwrap();
    let robot = Aloha::new(LayoutKind::ZeroPad);
    // Geometry only (colour jitter would change the colours we compare), and stronger
    // than the training default so that a wrong mapping cannot hide.
    let config = AugmentConfig {
        crop_scale: [0.75, 0.9],
        max_rotation_deg: 10.0,
        brightness: [1.0, 1.0],
        contrast: [1.0, 1.0],
        saturation: [1.0, 1.0],
    };
    let mut rng = StdRng::seed_from_u64(11);
    let (mut followed, mut ignored) = (Vec::new(), Vec::new());
    for (clip, n) in world.frames(Source::HumanOnTask).into_iter().enumerate() {
        for t in (0..n).step_by(9) {
            let sample = world
                .sample(Source::HumanOnTask, clip, t, 2, &robot)
                .unwrap();
            if !sample.gaze.valid {
                continue;
            }
            let before = colour_around(&sample.image, sample.gaze.point);
            let augmentation = Augmentation::sample(&config, sample.image.size(), &mut rng);
            let (image, label) = augmentation.apply(&sample.image, sample.gaze);
            if !label.valid {
                continue;
            }
            followed.push(difference(before, colour_around(&image, label.point)));
            ignored.push(difference(before, colour_around(&image, sample.gaze.point)));
        }
    }
    assert!(
        followed.len() >= 20,
        "only {} labelled frames",
        followed.len()
    );
    let n = followed.len();
    let (with, without) = (median(followed), median(ignored));
    eprintln!(
        "{n} frames: median colour change {with:.1} at the transformed label, {without:.1} at the untransformed one"
    );
    assert!(
        with < 8.0,
        "median colour change at the transformed label: {with}"
    );
    assert!(
        without > 2.0 * with,
        "the untransformed label should land elsewhere: {without} vs {with}"
    );
}
