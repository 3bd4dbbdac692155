//! A training source written outside the simulator: recorded ALOHA frames replayed as
//! the run's robot demonstrations. The trainer's batches, the mixture and the
//! normalisation statistics work over it as over GazeWorld's own sources.

mod common;

use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_core::action_chunk::ChunkSteps;
use vlia_core::sample_source::{SampleSource, TrainingSources};
use vlia_core::{
    Embodiment, GazeLabel, GazePoint, HandMask, Image, ImageSize, Result, Sample, UnifiedVector,
};
use vlia_train::Phase;
use vlia_train::batches::TrainingData;

const INSTRUCTION: &str = "put the recorded block on the plate";
const ORACLE: GazePoint = GazePoint { x: 10.5, y: 20.5 };
/// The config's `model.horizon`.
const HORIZON: usize = 8;

/// One recorded episode of native 14-D ALOHA states, replayed frame by frame; the
/// action at a frame is the next frame's state, the last one repeated past the end.
#[derive(Debug)]
struct Replay {
    states: Vec<UnifiedVector>,
    robot: std::sync::Arc<dyn Embodiment>,
}

impl Replay {
    fn new(robot: std::sync::Arc<dyn Embodiment>, frames: usize) -> Self {
        let states = (0..frames)
            .map(|t| {
                let mut native = [0.0f32; 14];
                for (j, v) in native.iter_mut().enumerate() {
                    *v = 0.05 * (t as f32 + 1.0) * if j % 2 == 0 { 1.0 } else { -0.5 };
                }
                robot.to_unified(&native).unwrap()
            })
            .collect();
        Replay { states, robot }
    }
}

impl SampleSource for Replay {
    fn describe(&self) -> String {
        format!("a replay of {} recorded frames", self.states.len())
    }

    fn episode_lengths(&self) -> Vec<usize> {
        vec![self.states.len()]
    }

    fn sample(&mut self, episode: usize, frame: usize, horizon: usize) -> Result<Sample> {
        if episode != 0 || frame >= self.states.len() {
            return Err(vlia_core::CoreError::invalid(format!(
                "{} has no frame ({episode}, {frame})",
                self.describe()
            )));
        }
        let steps = ChunkSteps::new(frame + 1, horizon, self.states.len() - 1);
        Ok(Sample {
            image: Image::black(ImageSize::new(32, 32)?),
            views: Default::default(),
            instruction: INSTRUCTION.into(),
            embodiment: "aloha".into(),
            state: self.states[frame],
            actions: steps.frames.iter().map(|&f| self.states[f]).collect(),
            action_mask: self.robot.action_mask(),
            hand_masks: vec![HandMask::BOTH; horizon],
            action_is_pad: steps.is_pad,
            gaze: GazeLabel::MISSING,
        })
    }

    fn oracle_intention(&self, _: usize, _: usize) -> Option<GazePoint> {
        Some(ORACLE)
    }
}

#[test]
fn batches_and_statistics_come_from_a_custom_robot_source() {
    let text = r#"
[run]
name = "custom-source"
[model]
preset = "tiny"
horizon = 8
robot_intention = "oracle"
[[embodiments]]
name = "human_hands"
[[embodiments]]
name = "aloha"
[data]
human_fraction = 0.0
[train]
steps = 10
warmup_steps = 1
[world]
image_size = 32
human_on_task_clips = 2
human_wild_clips = 0
robot_demos = 1
"#;
    // The config checks ask for a robot demo; the world's one is replaced by the replay.
    let (setup, world, _) = common::gazeworld_run(text);
    let from_world = setup.sources(world);
    let mut sources = TrainingSources {
        robot: Box::new(Replay::new(setup.robot.clone(), 6)),
        ..from_world
    };
    let stats = setup.norm_stats(&mut sources).unwrap();
    // Every 4th frame of the replay's one episode: frames 0 and 4, on ALOHA's 14 dims.
    let aloha = stats.get("aloha").unwrap();
    assert_eq!(aloha.state.count[..14], [2; 14]);
    assert!(aloha.state.count[14..].iter().all(|&c| c == 0));

    let transform = setup.transform(stats.clone());
    let stats_kept = stats.clone();
    let mut data = TrainingData::new(&setup, sources, stats).unwrap();
    let batch = data
        .batch(Phase::Posttrain, 8, &mut StdRng::seed_from_u64(1))
        .unwrap();
    assert!(batch.instructions.iter().all(|i| i == INSTRUCTION));
    assert!(batch.embodiments.iter().all(|e| e == "aloha"));
    assert!(batch.given_intention.iter().all(|g| *g == Some(ORACLE)));
    assert!(batch.gaze_mask.iter().all(|&m| m == 0.0));
    // Each row is one replayed frame through the run's transform, state and actions.
    let mut replay = Replay::new(setup.robot.clone(), 6);
    let expected: Vec<Sample> = (0..6)
        .map(|t| {
            let mut s = replay.sample(0, t, HORIZON).unwrap();
            transform.apply(&mut s).unwrap();
            s
        })
        .collect();
    let dim = vlia_core::UNIFIED_DIM;
    let mut pads = Vec::new();
    for row in 0..batch.size {
        let state = &batch.states[row * dim..(row + 1) * dim];
        let frame = expected
            .iter()
            .find(|s| s.state.as_slice() == state)
            .unwrap_or_else(|| panic!("row {row} is no replayed frame"));
        pads.push(frame.action_is_pad.clone());
        let actions: Vec<f32> = frame
            .actions
            .iter()
            .flat_map(|a| a.iter().copied())
            .collect();
        let chunk = HORIZON * dim;
        assert_eq!(
            &batch.actions[row * chunk..(row + 1) * chunk],
            actions.as_slice()
        );
    }
    // With `train.mask_padded_actions` the same draws lose exactly their padded steps
    // (past the replay's last frame) from the action loss.
    let masking = text.replace("[train]\n", "[train]\nmask_padded_actions = true\n");
    let (masked_setup, world, _) = common::gazeworld_run(&masking);
    let sources = TrainingSources {
        robot: Box::new(Replay::new(masked_setup.robot.clone(), 6)),
        ..masked_setup.sources(world)
    };
    let mut masked = TrainingData::new(&masked_setup, sources, stats_kept).unwrap();
    let masked_batch = masked
        .batch(Phase::Posttrain, 8, &mut StdRng::seed_from_u64(1))
        .unwrap();
    assert_eq!(masked_batch.actions, batch.actions);
    let mut padded_steps = 0;
    for (row, row_pads) in pads.iter().enumerate() {
        for (step, &pad) in row_pads.iter().enumerate() {
            let at = (row * HORIZON + step) * dim;
            let (kept, full) = (
                &masked_batch.action_loss_mask[at..at + dim],
                &batch.action_loss_mask[at..at + dim],
            );
            assert_eq!(batch.action_is_pad[row * HORIZON + step], pad);
            if pad {
                padded_steps += 1;
                assert!(kept.iter().all(|&m| m == 0.0), "row {row} step {step}");
                assert!(full.iter().any(|&m| m > 0.0), "row {row} step {step}");
            } else {
                assert_eq!(kept, full, "row {row} step {step}");
            }
        }
    }
    assert!(padded_steps > 0);

    // A draw past the source's frames is an error naming it, not a panic.
    let mut short = Replay::new(setup.robot.clone(), 2);
    let err = short.sample(0, 5, HORIZON).unwrap_err().to_string();
    assert!(err.contains("a replay of 2 recorded frames"), "{err}");
}
