//! Offline metrics on held-out on-task human clips, the paper's three numbers: gaze error
//! (pixels and % of the image diagonal), fingertip and wrist position error (cm) and
//! wrist rotation error (degrees), each over the whole predicted chunk.
//!
//! Gaze error is also given per clip phase, next to two baselines that never read the
//! instruction: the image centre, and the object nearest to the hand. The headline is
//! the *intention* phase (eyes on the named object, hand not yet moving), where only the
//! instruction can tell where the gaze is.

use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use vlia_core::action_layout::{
    Fingertip, fingertip_range, wrist_position_range, wrist_rotation_range,
};
use vlia_core::gaze::{gaze_error_percent, nearest_candidate};
use vlia_core::normalization::DatasetStats;
use vlia_core::rotation::{Rot6d, geodesic_angle_deg};
use vlia_core::{Batch, GazePoint, Hand, Sample, UNIFIED_DIM, UnifiedVector};
use vlia_heads::vlia::{IntentionChoice, Vlia, normal_tensor};
use vlia_sim::human_demo::ClipPhase;
use vlia_sim::world::{GazeWorld, Source};

use vlia_train::error::{Result, RunError};
use vlia_train::run_setup::RunSetup;

/// One held-out frame with the model's prediction.
#[derive(Clone, Debug)]
pub struct FramePrediction {
    pub clip: usize,
    pub frame: usize,
    pub sample: Sample,
    pub phase: ClipPhase,
    /// The instruction-free guess: the object nearest to the hand.
    pub nearest_object: Option<GazePoint>,
    /// Pixels of the scene's objects (the named one at `named_object`), then the plate.
    pub candidates: Vec<Option<GazePoint>>,
    pub named_object: usize,
    /// The predicted gaze: the argmax tokens' bin centre, and the expected point.
    pub gaze: Option<GazePoint>,
    pub gaze_expected: Option<GazePoint>,
    /// Unnormalised unified action chunk.
    pub actions: Vec<UnifiedVector>,
}

/// Gaze error over the labelled frames of one phase (or of all frames), in % of the
/// image diagonal, with the instruction-free baselines on the same frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseGaze {
    /// A phase name, or "all".
    pub phase: String,
    pub frames: usize,
    /// The model, argmax decoding.
    pub argmax_pct: Option<f64>,
    /// The model, expected-value decoding.
    pub expected_pct: Option<f64>,
    pub centre_pct: Option<f64>,
    pub nearest_object_pct: Option<f64>,
    /// Object choice: the share of frames whose predicted point (argmax) is nearer to the
    /// named object than to any other object or the plate. It separates "looks at the
    /// right object" from "looks at an object"; `choice_chance` is what picking one of
    /// the scene's objects at random scores (the mean of 1 / objects).
    #[serde(default)]
    pub named_object_choice: Option<f64>,
    #[serde(default)]
    pub choice_chance: Option<f64>,
}

/// Means over held-out frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OfflineMetrics {
    pub frames: usize,
    /// Frames with a valid gaze label that the gaze means are taken over.
    pub gaze_frames: usize,
    pub gaze_error_px: Option<f64>,
    pub gaze_error_percent: Option<f64>,
    /// The same error for always answering the image centre (the baseline to beat).
    pub centre_gaze_error_percent: Option<f64>,
    /// Per phase (those with labelled frames), then "all".
    pub gaze_by_phase: Vec<PhaseGaze>,
    pub fingertip_error_cm: f64,
    pub wrist_error_cm: f64,
    pub wrist_rotation_error_deg: f64,
}

/// Held-out clips: the scenes never overlap training's (their own seed range).
pub fn held_out_world(setup: &RunSetup) -> Result<GazeWorld> {
    let config = &setup.config;
    let world = vlia_sim::config::WorldConfig {
        seed: config.eval.seed + HELD_OUT_SEED_OFFSET,
        human_on_task_clips: config.eval.held_out_clips,
        human_wild_clips: 0,
        robot_demos: 0,
        robot_demos_ood_position: 0,
        tasks_per_scene: 1,
        ..config.world.clone()
    };
    Ok(GazeWorld::generate(&world, |_, _| {})?)
}

/// Held-out clip seeds start here above `eval.seed` (robot trial scenes use `eval.seed..`).
const HELD_OUT_SEED_OFFSET: u64 = 1 << 20;

/// Every 4th frame of every held-out clip.
const FRAME_STRIDE: usize = 4;

/// Predicts every held-out frame.
pub fn predict(
    setup: &RunSetup,
    model: &Vlia,
    stats: &DatasetStats,
    world: &mut GazeWorld,
    cot: bool,
    device: &Device,
) -> Result<Vec<FramePrediction>> {
    let config = &setup.config;
    let mut frames = Vec::new();
    for (clip, n) in world.frames(Source::HumanOnTask).into_iter().enumerate() {
        for t in (0..n).step_by(FRAME_STRIDE) {
            let sample = world.sample(
                Source::HumanOnTask,
                clip,
                t,
                config.model.horizon,
                setup.robot.as_ref(),
            )?;
            frames.push((clip, t, sample));
        }
    }
    let camera = *GazeWorld::renderer(&config.world)?.intrinsics();
    let mut rng = StdRng::seed_from_u64(config.eval.seed);
    let transform = setup.transform(stats.clone());
    let mut out = Vec::with_capacity(frames.len());
    for chunk in frames.chunks(32) {
        let normalized: Vec<Sample> = chunk
            .iter()
            .map(|(_, _, s)| {
                let mut s = s.clone();
                transform.apply(&mut s).map(|()| s)
            })
            .collect::<vlia_core::Result<_>>()?;
        let batch = Batch::collate_views(&normalized, &setup.builder.views)?;
        let inputs = setup.builder.inputs(&batch, device)?;
        let noise = normal_tensor(
            &mut rng,
            [chunk.len(), config.model.horizon, UNIFIED_DIM],
            device,
        );
        let result = model.infer(
            &inputs,
            &setup.settings,
            cot,
            noise,
            &IntentionChoice::Greedy,
            &mut rng,
        );
        let values: Vec<f32> = result
            .actions
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .map_err(|e| RunError::Invalid(format!("{e:?}")))?;
        let per_sample = config.model.horizon * UNIFIED_DIM;
        for (i, (clip, t, sample)) in chunk.iter().enumerate() {
            // Decoded in the model's pixels, reported in the camera's.
            let (head, model_size) = (&setup.builder.head, transform.image_size);
            let to_source = |p| transform.gaze_to_source(sample.image.size(), p);
            let (gaze, gaze_expected) =
                match (result.intention.get(i), result.intention_probs.get(i)) {
                    (Some(tokens), Some(probs)) if !tokens.is_empty() => (
                        Some(to_source(head.decode(tokens, model_size)?)),
                        Some(to_source(head.decode_expected(probs, model_size)?)),
                    ),
                    _ => (None, None),
                };
            let clip_data = &world.on_task[*clip].clip;
            let mut actions: Vec<UnifiedVector> = values[i * per_sample..(i + 1) * per_sample]
                .chunks_exact(UNIFIED_DIM)
                .map(|step| std::array::from_fn(|d| step[d]))
                .collect();
            transform.invert_chunk(&sample.embodiment, &sample.state, &mut actions)?;
            out.push(FramePrediction {
                clip: *clip,
                frame: *t,
                sample: sample.clone(),
                phase: clip_data.phase(*t),
                nearest_object: clip_data.nearest_object_pixel(*t, &camera),
                candidates: clip_data.candidate_pixels(*t, &camera),
                named_object: clip_data.scene.target,
                gaze,
                gaze_expected,
                actions,
            });
        }
    }
    Ok(out)
}

fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Gaze errors over the labelled frames of `predictions`, for the model and baselines.
fn phase_gaze(name: &str, predictions: &[&FramePrediction]) -> PhaseGaze {
    let labelled: Vec<&&FramePrediction> =
        predictions.iter().filter(|p| p.sample.gaze.valid).collect();
    let mean_of = |guess: &dyn Fn(&FramePrediction) -> Option<GazePoint>| -> Option<f64> {
        mean(labelled.iter().filter_map(|p| {
            guess(p).map(|g| {
                f64::from(gaze_error_percent(
                    g,
                    p.sample.gaze.point,
                    p.sample.image.size(),
                ))
            })
        }))
    };
    PhaseGaze {
        phase: name.to_string(),
        frames: labelled.len(),
        argmax_pct: mean_of(&|p| p.gaze),
        expected_pct: mean_of(&|p| p.gaze_expected),
        centre_pct: mean_of(&|p| {
            let size = p.sample.image.size();
            Some(GazePoint::new(
                size.width as f32 / 2.0,
                size.height as f32 / 2.0,
            ))
        }),
        nearest_object_pct: mean_of(&|p| p.nearest_object),
        named_object_choice: share(labelled.iter().filter_map(|p| {
            p.gaze
                .map(|g| nearest_candidate(g, &p.candidates) == Some(p.named_object))
        })),
        choice_chance: mean(
            labelled
                .iter()
                .filter(|p| p.gaze.is_some())
                .map(|p| 1.0 / (p.candidates.len() - 1).max(1) as f64),
        ),
    }
}

/// The share of `true`s (None for no values).
fn share(values: impl Iterator<Item = bool>) -> Option<f64> {
    mean(values.map(|v| if v { 1.0 } else { 0.0 }))
}

/// The mean (None for no values).
fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// The metrics of a set of predictions (positions are in metres in the unified layout;
/// hand errors over the present hands of the chunk steps inside the clip).
pub fn metrics(predictions: &[FramePrediction]) -> Result<OfflineMetrics> {
    let (mut tips, mut wrists, mut rotations) = (Vec::new(), Vec::new(), Vec::new());
    for p in predictions {
        for (step, (pred, truth)) in p.actions.iter().zip(&p.sample.actions).enumerate() {
            // A padded step repeats the clip's last pose: no real future to compare with.
            if p.sample.action_is_pad[step] {
                continue;
            }
            let hands = p.sample.hand_masks[step];
            for hand in Hand::BOTH.into_iter().filter(|&h| hands.is_present(h)) {
                let w = wrist_position_range(hand);
                wrists.push(100.0 * distance(&pred[w.clone()], &truth[w]));
                for finger in Fingertip::ALL {
                    let r = fingertip_range(hand, finger);
                    tips.push(100.0 * distance(&pred[r.clone()], &truth[r]));
                }
                let r = wrist_rotation_range(hand);
                let a = Rot6d::from_f32(&pred[r.clone()])?.to_matrix()?;
                let b = Rot6d::from_f32(&truth[r])?.to_matrix()?;
                rotations.push(geodesic_angle_deg(&a, &b));
            }
        }
    }
    let mut gaze_by_phase: Vec<PhaseGaze> = ClipPhase::ALL
        .iter()
        .map(|&phase| {
            let frames: Vec<&FramePrediction> =
                predictions.iter().filter(|p| p.phase == phase).collect();
            phase_gaze(phase.name(), &frames)
        })
        .filter(|g| g.frames > 0)
        .collect();
    let all = phase_gaze("all", &predictions.iter().collect::<Vec<_>>());
    let gaze_px: Vec<f64> = predictions
        .iter()
        .filter(|p| p.sample.gaze.valid)
        .filter_map(|p| p.gaze.map(|g| f64::from(g.distance(p.sample.gaze.point))))
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (gaze_frames, gaze_error_percent, centre_gaze_error_percent) =
        (all.frames, all.argmax_pct, all.centre_pct);
    gaze_by_phase.push(all);
    Ok(OfflineMetrics {
        frames: predictions.len(),
        gaze_frames,
        gaze_error_px: (!gaze_px.is_empty()).then(|| mean(&gaze_px)),
        gaze_error_percent,
        centre_gaze_error_percent,
        gaze_by_phase,
        fingertip_error_cm: mean(&tips),
        wrist_error_cm: mean(&wrists),
        wrist_rotation_error_deg: mean(&rotations),
    })
}

impl OfflineMetrics {
    /// The gaze figures of `phase` ("all" for every frame).
    pub fn phase(&self, phase: &str) -> Option<&PhaseGaze> {
        self.gaze_by_phase.iter().find(|g| g.phase == phase)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_and_means_of_nothing_are_none() {
        assert_eq!(share([true, false, true, true].into_iter()), Some(0.75));
        assert_eq!(share(std::iter::empty()), None);
        assert_eq!(mean([1.0, 2.0].into_iter()), Some(1.5));
    }
}
