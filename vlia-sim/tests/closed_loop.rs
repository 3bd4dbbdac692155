//! The closed-loop evaluator with the scripted expert (must succeed) and a random policy
//! (must not), on seeded scenes of every split, and what it records of the intention.

use vlia_core::{GazePoint, ImageSize, LayoutKind, Policy, PolicyError, PolicyOutput};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::{ClosedLoopConfig, LookedAt, evaluate_split, project_oracle};
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::random_policy::RandomPolicy;
use vlia_sim::render::Renderer;
use vlia_sim::scene::{Scene, Split};
use vlia_sim::sim::RobotSim;

const TRIALS: usize = 20;

fn renderer() -> Renderer {
    Renderer::new(ImageSize::new(64, 64).unwrap(), vlia_sim::CAMERA_FOV_DEG).unwrap()
}

#[test]
fn scripted_expert_succeeds_in_every_split() {
    let config = ClosedLoopConfig::default();
    let mut renderer = renderer();
    let mut report = Vec::new();
    for split in Split::ALL {
        let result = evaluate_split(split, TRIALS, 500, &config, &mut renderer, &mut |scene| {
            let expert =
                ScriptedExpert::plan(scene, &Aloha::new(LayoutKind::ZeroPad), &config.sim, 16)?;
            Ok(Box::new(expert) as Box<dyn Policy>)
        })
        .unwrap();
        let failures: Vec<_> = result
            .episodes
            .iter()
            .filter_map(|e| e.failure.clone())
            .collect();
        report.push(format!(
            "{}: {}/{} {failures:?}",
            split.name(),
            result.successes,
            result.trials()
        ));
        assert!(
            result.successes * 100 >= 95 * TRIALS,
            "{}",
            report.join("\n")
        );
        // A success passes through a grasp, which needs the pinch within the grasp radius.
        for e in result.episodes.iter().filter(|e| e.success) {
            assert!(e.grasped_target, "{}", split.name());
            assert!(
                e.closest_approach_m < config.sim.grasp_radius,
                "{}: closest approach {} m",
                split.name(),
                e.closest_approach_m
            );
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn random_policy_fails() {
    let config = ClosedLoopConfig::default();
    let mut renderer = renderer();
    let mut seed = 0;
    for split in [Split::Id, Split::OodPosition] {
        let result = evaluate_split(split, TRIALS, 900, &config, &mut renderer, &mut |_| {
            seed += 1;
            Ok(
                Box::new(RandomPolicy::new(Aloha::new(LayoutKind::ZeroPad), 16, seed))
                    as Box<dyn Policy>,
            )
        })
        .unwrap();
        assert_eq!(result.successes, 0, "{}", split.name());
        assert!(result.episodes.iter().all(|e| e.failure.is_some()));
    }
}

#[test]
fn a_policy_that_holds_still_keeps_its_start_distance() {
    // The arm stays at its start pose: the closest approach is the start distance, and
    // nothing is grasped.
    struct Still;
    impl Policy for Still {
        fn infer(&mut self, o: &vlia_core::Observation) -> Result<PolicyOutput, PolicyError> {
            Ok(PolicyOutput {
                actions: vec![o.state.clone(); 16],
                gaze: None,
            })
        }
    }
    let config = ClosedLoopConfig::default();
    let mut renderer = renderer();
    let result = evaluate_split(Split::Id, 3, 40, &config, &mut renderer, &mut |_| {
        Ok(Box::new(Still) as Box<dyn Policy>)
    })
    .unwrap();
    for (i, e) in result.episodes.iter().enumerate() {
        let scene = Scene::robot(40 + i as u64, Split::Id);
        let sim = RobotSim::new(scene, Aloha::new(LayoutKind::ZeroPad), config.sim);
        let start = sim.pinch_to_target().unwrap();
        assert!(!e.grasped_target);
        assert!(start > 0.1, "start distance {start} m");
        assert!((e.closest_approach_m - start).abs() < 1e-9);
    }
}

#[test]
fn an_episode_records_which_object_its_first_gaze_looks_at() {
    // A still policy that gazes at one chosen point of its scene's first frame: the
    // named object, another object or the plate, each projected independently here.
    struct LooksAt(GazePoint);
    impl Policy for LooksAt {
        fn infer(&mut self, o: &vlia_core::Observation) -> Result<PolicyOutput, PolicyError> {
            Ok(PolicyOutput {
                actions: vec![o.state.clone(); 16],
                gaze: Some(self.0),
            })
        }
    }
    let config = ClosedLoopConfig {
        max_steps: 8,
        ..ClosedLoopConfig::default()
    };
    let mut renderer = renderer();
    let aloha = Aloha::new(LayoutKind::ZeroPad);
    let mut kinds = Vec::new();
    for split in [Split::Id, Split::OodPosition] {
        for seed in 60..66 {
            let scene = Scene::robot(seed, split);
            let project = |p| project_oracle(&aloha, &renderer, p, scene.plate).target;
            let objects: Vec<_> = scene.objects.iter().map(|o| project(o.position)).collect();
            let other = (0..objects.len()).find(|&i| i != scene.target);
            let mut looks = vec![(objects[scene.target], LookedAt::NamedObject)];
            looks.push((project(scene.plate), LookedAt::Plate));
            if let Some(i) = other {
                looks.push((objects[i], LookedAt::OtherObject));
            }
            for (point, expected) in looks {
                let point = point.expect("every object projects into the head camera");
                let result = evaluate_split(split, 1, seed, &config, &mut renderer, &mut |_| {
                    Ok(Box::new(LooksAt(point)) as Box<dyn Policy>)
                })
                .unwrap();
                let layout = &result.episodes[0].first_frame;
                assert_eq!(layout.objects, objects, "{split:?} scene {seed}");
                assert_eq!(layout.target, scene.target);
                let first = result.episodes[0].intention[0].predicted;
                assert_eq!(layout.looked_at(first), Some(expected), "{split:?} {seed}");
                kinds.push(expected);
            }
        }
    }
    assert!(
        kinds.contains(&LookedAt::OtherObject),
        "no scene with two objects"
    );
}
