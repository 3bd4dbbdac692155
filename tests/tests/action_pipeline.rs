//! The action pipeline loses nothing: the scripted expert's own chunks, taken through
//! the training-side transform (unified layout, deltas, normalisation) and back through
//! `VliaPolicy`'s output path (denormalise, add the state, native layout), still solve
//! in-distribution scenes in closed loop. If this failed, no trained model could succeed.

use burn::prelude::Device;
use vlia_train::trained_policy::make_policy;
mod common;

use vlia_core::{
    GazeLabel, HandMask, Observation, Policy, PolicyError, PolicyOutput, UnifiedVector,
};
use vlia_heads::policy::VliaPolicy;
use vlia_sim::eval::evaluate_split;
use vlia_sim::expert::ScriptedExpert;
use vlia_sim::scene::Split;
use vlia_sim::world::GazeWorld;
use vlia_train::RunSetup;

/// The expert, answered through the model's input and output transforms.
struct ThroughPipeline {
    expert: ScriptedExpert,
    output: VliaPolicy,
    setup: RunSetup,
}

impl Policy for ThroughPipeline {
    fn infer(&mut self, observation: &Observation) -> Result<PolicyOutput, PolicyError> {
        let fail = |e: String| -> PolicyError { e.into() };
        let native = self.expert.infer(observation)?.actions;
        let robot = self.setup.robot.as_ref();
        let to_unified = |v: &[f32]| robot.to_unified(v).map_err(|e| fail(e.to_string()));
        let sample = vlia_core::Sample {
            image: observation.image.clone(),
            views: Default::default(),
            instruction: observation.instruction.clone(),
            embodiment: observation.embodiment.clone(),
            state: to_unified(&observation.state)?,
            actions: native
                .iter()
                .map(|a| to_unified(a))
                .collect::<Result<Vec<UnifiedVector>, _>>()?,
            action_mask: robot.action_mask(),
            hand_masks: vec![HandMask::BOTH; native.len()],
            action_is_pad: vec![false; native.len()],
            gaze: GazeLabel::MISSING,
        };
        let mut model_side = sample;
        self.output
            .transform
            .apply(&mut model_side)
            .map_err(|e| fail(e.to_string()))?;
        let actions = self
            .output
            .native_chunk(model_side.actions, observation)
            .map_err(|e| fail(e.to_string()))?;
        Ok(PolicyOutput {
            gaze: None,
            actions,
        })
    }

    fn reset(&mut self) {
        self.expert.reset();
    }
}

fn check(delta_actions: bool) {
    let text = format!(
        r#"
[run]
name = "pipeline"
[model]
preset = "tiny"
horizon = 16
[[embodiments]]
name = "human_hands"
[[embodiments]]
name = "aloha"
[data]
delta_actions = {delta_actions}
[world]
human_on_task_clips = 4
human_wild_clips = 0
robot_demos = 10
"#
    );
    let (setup, _world, stats) = common::gazeworld_run(&text);
    let config = setup.config.clone();
    let device = Device::default();
    let model = setup.init_model(&device).unwrap();
    let closed_loop = GazeWorld::closed_loop(&config.world);
    let mut renderer = GazeWorld::renderer(&config.world).unwrap();
    let trials = 40;
    let result = evaluate_split(
        Split::Id,
        trials,
        config.eval.seed,
        &closed_loop,
        &mut renderer,
        &mut |scene| {
            let expert = ScriptedExpert::plan(
                scene,
                &vlia_embodiments::aloha::Aloha::new(vlia_core::LayoutKind::ZeroPad),
                &closed_loop.sim,
                config.model.horizon,
            )?;
            Ok(Box::new(ThroughPipeline {
                expert,
                output: make_policy(&setup, &model, &stats, false, &device, 0),
                setup: setup.clone(),
            }) as Box<dyn Policy>)
        },
    )
    .unwrap();
    println!(
        "delta_actions = {delta_actions}: {}/{trials} ID successes through the pipeline",
        result.successes
    );
    assert!(
        result.successes as f64 >= 0.95 * trials as f64,
        "only {}/{trials}: {:?}",
        result.successes,
        result
            .episodes
            .iter()
            .filter_map(|e| e.failure.clone())
            .collect::<Vec<_>>()
    );
}

#[test]
fn scripted_chunks_survive_the_model_side_transforms_with_delta_actions() {
    check(true);
}

#[test]
fn scripted_chunks_survive_the_model_side_transforms_with_absolute_actions() {
    check(false);
}
