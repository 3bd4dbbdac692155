//! GazeWorld as a data source: samples from every source and normalisation statistics
//! that only count real dimensions.

use std::sync::Arc;

use vlia_core::normalization::DatasetStats;
use vlia_core::sample_source::SampleSource;
use vlia_core::{Embodiment, Image, LayoutKind, Sample};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::config::WorldConfig;
use vlia_sim::human_demo::ClipPhase;
use vlia_sim::world::{GazeWorld, Source};

fn small_world() -> GazeWorld {
    let config = WorldConfig {
        human_on_task_clips: 3,
        human_wild_clips: 2,
        robot_demos: 2,
        ..WorldConfig::default()
    };
    let mut progress = Vec::new();
    let world = GazeWorld::generate(&config, |done, total| progress.push((done, total))).unwrap();
    assert_eq!(progress.last(), Some(&(7, 7)));
    world
}

#[test]
fn statistics_count_only_real_dimensions() {
    let mut sources = small_world().into_sources(Arc::new(Aloha::new(LayoutKind::ZeroPad)));
    let stats = DatasetStats::of_sources(
        &mut [
            sources.posttrain_human.as_mut(),
            sources.robot.as_mut(),
            sources.pretrain_human.as_mut(),
        ],
        16,
        3,
        &|_| {},
        false,
    )
    .unwrap();
    let aloha = stats.get("aloha").unwrap();
    assert!(aloha.action.count[..14].iter().all(|&c| c > 0));
    assert!(aloha.action.count[14..].iter().all(|&c| c == 0));
    // The gripper opens and closes: its statistics have a real spread.
    assert!(
        aloha.action.std[6] > 0.1 || aloha.action.std[13] > 0.1,
        "{:?}",
        &aloha.action.std[..14]
    );
    let human = stats.get("human_hands").unwrap();
    assert!(human.action.count.iter().any(|&c| c > 0));
    // Wrist positions are metres in front of the camera.
    let z = human.action.mean[2].max(human.action.mean[24 + 2]);
    assert!(z > 0.2 && z < 1.0, "{z}");
}

/// Pooled statistics are those of every embodiment's samples together: each embodiment
/// gets the same, with the counts added and the means count-weighted.
#[test]
fn pooled_statistics_are_every_embodiments_together() {
    let stats = |pooled: bool| {
        let mut sources = small_world().into_sources(Arc::new(Aloha::new(LayoutKind::Aligned)));
        DatasetStats::of_sources(
            &mut [sources.posttrain_human.as_mut(), sources.robot.as_mut()],
            16,
            3,
            &|_| {},
            pooled,
        )
        .unwrap()
    };
    let (apart, pooled) = (stats(false), stats(true));
    let names: Vec<&String> = pooled.embodiments.keys().collect();
    assert_eq!(names, apart.embodiments.keys().collect::<Vec<_>>());
    assert_eq!(
        pooled.get("aloha").unwrap(),
        pooled.get("human_hands").unwrap()
    );
    let (human, robot) = (
        apart.get("human_hands").unwrap(),
        apart.get("aloha").unwrap(),
    );
    let all = pooled.get("aloha").unwrap();
    let mut shared = 0;
    for (which, all, h, r) in [
        ("state", &all.state, &human.state, &robot.state),
        ("action", &all.action, &human.action, &robot.action),
    ] {
        for d in 0..all.dim() {
            assert_eq!(all.count[d], h.count[d] + r.count[d], "{which}[{d}]");
            if all.count[d] == 0 {
                continue;
            }
            let mean = (h.mean[d] as f64 * h.count[d] as f64
                + r.mean[d] as f64 * r.count[d] as f64)
                / all.count[d] as f64;
            assert!(
                (all.mean[d] as f64 - mean).abs() < 1e-4,
                "{which}[{d}]: {} vs {mean}",
                all.mean[d]
            );
            shared += usize::from(h.count[d] > 0 && r.count[d] > 0);
        }
    }
    // The aligned layout shares the wrists' and two fingertips' dimensions.
    assert!(shared >= 18, "{shared} dimensions shared");
}

/// The statistics' samples are the training samples but for the frame, which is never
/// rendered for them (most of a run's start-up time before).
#[test]
fn samples_without_images_are_the_samples_but_for_the_frame() {
    let mut sources = small_world().into_sources(Arc::new(Aloha::new(LayoutKind::ZeroPad)));
    for source in [
        sources.posttrain_human.as_mut(),
        sources.robot.as_mut(),
        sources.pretrain_human.as_mut(),
    ] {
        for (episode, frames) in source.episode_lengths().into_iter().enumerate() {
            for t in (0..frames).step_by(7) {
                let full = source.sample(episode, t, 8).unwrap();
                let without = source.sample_without_image(episode, t, 8).unwrap();
                assert_eq!(without.image, Image::placeholder());
                assert_ne!(full.image, without.image, "{}", source.describe());
                assert_eq!(
                    Sample {
                        image: full.image.clone(),
                        ..without
                    },
                    full
                );
            }
        }
    }
}

#[test]
fn every_source_yields_valid_samples_in_both_robot_layouts() {
    let mut world = small_world();
    for layout in [LayoutKind::ZeroPad, LayoutKind::Aligned] {
        let robot = Aloha::new(layout);
        for source in [Source::HumanOnTask, Source::HumanWild, Source::Robot] {
            let samples = world.samples(source, 8, 10, &robot).unwrap();
            assert!(!samples.is_empty());
            for s in &samples {
                s.validate().unwrap();
                assert_eq!(s.horizon(), 8);
                if source == Source::Robot {
                    assert!(!s.gaze.valid);
                    assert_eq!(s.action_mask, robot.action_mask());
                }
            }
        }
    }
    assert!(
        world
            .sample(Source::Robot, 99, 0, 8, &Aloha::new(LayoutKind::ZeroPad))
            .is_err()
    );
}

/// Chunks that run past a demonstration's end flag those steps as padding and repeat the
/// last real action; human chunks start at the next frame, robot chunks at this one.
#[test]
fn chunks_flag_the_steps_past_an_episode_end() {
    let mut world = small_world();
    let robot = Aloha::new(LayoutKind::ZeroPad);
    for (source, first_step) in [(Source::HumanOnTask, 1), (Source::Robot, 0)] {
        let n = world.frames(source)[0];
        let t = n - 3;
        let s = world.sample(source, 0, t, 8, &robot).unwrap();
        let real = n - t - first_step;
        let want: Vec<bool> = (0..8).map(|k| k >= real).collect();
        assert_eq!(s.action_is_pad, want, "{source:?}");
        assert!(s.actions[real..].iter().all(|a| *a == s.actions[real - 1]));
        let early = world.sample(source, 0, 0, 8, &robot).unwrap();
        assert_eq!(early.action_is_pad, [false; 8], "{source:?}");
    }
}

/// The training sources are the world's demonstrations, frame for frame: the same
/// samples, intention frames and robot oracle.
#[test]
fn training_sources_yield_the_worlds_samples() {
    let mut world = small_world();
    let robot = Aloha::new(LayoutKind::Aligned);
    let mut sources = world.clone().into_sources(Arc::new(robot.clone()));
    let pairs: [(&mut dyn SampleSource, Source); 3] = [
        (sources.pretrain_human.as_mut(), Source::HumanWild),
        (sources.posttrain_human.as_mut(), Source::HumanOnTask),
        (sources.robot.as_mut(), Source::Robot),
    ];
    for (source, which) in pairs {
        assert_eq!(source.episode_lengths(), world.frames(which), "{which:?}");
        let mut intention_frames = 0;
        for (episode, n) in world.frames(which).into_iter().enumerate() {
            for t in (0..n).step_by(7) {
                let ours = source.sample(episode, t, 8).unwrap();
                let theirs = world.sample(which, episode, t, 8, &robot).unwrap();
                assert_eq!(ours, theirs, "{which:?} episode {episode} frame {t}");
                let intention = match which {
                    Source::HumanWild => world.wild[episode].clip.phase(t) == ClipPhase::Intention,
                    Source::HumanOnTask => {
                        world.on_task[episode].clip.phase(t) == ClipPhase::Intention
                    }
                    Source::Robot => false,
                };
                assert_eq!(source.is_intention_frame(episode, t), intention);
                intention_frames += usize::from(intention);
                let oracle = (which == Source::Robot)
                    .then(|| world.robot_oracle(episode, t))
                    .flatten();
                assert_eq!(source.oracle_intention(episode, t), oracle);
            }
        }
        if which != Source::Robot {
            assert!(intention_frames > 0, "{which:?} has intention frames");
        }
        assert!(source.sample(99, 0, 8).is_err(), "{}", source.describe());
    }
}

#[test]
fn scenes_shared_by_several_tasks_name_each_of_their_objects() {
    let one = |tasks: usize| {
        GazeWorld::generate(
            &WorldConfig {
                human_on_task_clips: 3,
                human_wild_clips: 6,
                robot_demos: 1,
                tasks_per_scene: tasks,
                ..WorldConfig::default()
            },
            |_, _| {},
        )
        .unwrap()
    };
    let (single, shared) = (one(1), one(3));
    // Three tasks per scene: clips 0-2 and 3-5 of a source share their scene (objects,
    // plate, table, light) and each names another object, in the source's phrasing.
    for clips in [&shared.wild, &shared.on_task] {
        let scenes: Vec<_> = clips.iter().map(|c| &c.clip.scene).collect();
        for group in scenes.chunks(3) {
            let first = group[0];
            let mut named = Vec::new();
            for scene in group {
                assert_eq!(scene.objects, first.objects);
                assert_eq!((scene.plate, scene.table), (first.plate, first.table));
                let kind = scene.target_object().kind;
                assert!(
                    scene.instruction.contains(&kind.name()),
                    "{}",
                    scene.instruction
                );
                named.push(scene.target);
            }
            let distinct: std::collections::BTreeSet<_> = named.iter().collect();
            assert_eq!(
                distinct.len(),
                group.len().min(first.objects.len()),
                "{named:?}"
            );
        }
    }
    assert_ne!(
        shared.wild[0].clip.scene.objects,
        shared.wild[3].clip.scene.objects
    );
    // Each clip's first task is the scene's own: one task per scene reproduces the
    // clips of scenes 0, 1, ... exactly.
    assert_eq!(shared.wild[0].clip, single.wild[0].clip);
    assert_eq!(shared.wild[3].clip.scene, single.wild[1].clip.scene);
    assert_ne!(
        single.wild[0].clip.scene.objects,
        single.wild[1].clip.scene.objects
    );
}

/// The diagnostic robot demonstrations at OOD positions come after the in-distribution
/// ones, on the OOD-position scenes of their seeds, and count in every total.
#[test]
fn robot_demos_at_ood_positions_follow_the_in_distribution_ones() {
    use vlia_sim::scene::{Scene, Split};
    let config = WorldConfig {
        human_on_task_clips: 0,
        human_wild_clips: 0,
        robot_demos: 2,
        robot_demos_ood_position: 2,
        seed: 40,
        ..WorldConfig::default()
    };
    assert_eq!((config.robot_demo_count(), config.demonstrations()), (4, 4));
    let world = GazeWorld::generate(&config, |_, _| {}).unwrap();
    let splits: Vec<Split> = world.robot.iter().map(|d| d.scene.split).collect();
    assert_eq!(
        splits,
        [Split::Id, Split::Id, Split::OodPosition, Split::OodPosition]
    );
    for (i, demo) in world.robot.iter().enumerate() {
        assert_eq!(demo.scene, Scene::robot(40 + i as u64, splits[i]));
        assert!(demo.success, "demo {i}");
    }
    assert_eq!(world.frames(Source::Robot).len(), 4);
    // They are demonstrations: their seeds may not be evaluation seeds either.
    let mut problems = Vec::new();
    config.check(16, 43..100, &mut problems);
    assert!(
        problems.iter().any(|p| p.message.contains("overlap")),
        "{problems:?}"
    );
    // Left out of a serialised config when unused, so existing configs hash as before.
    let text = toml::to_string(&WorldConfig::default()).unwrap();
    assert!(!text.contains("robot_demos_ood_position"), "{text}");
}
