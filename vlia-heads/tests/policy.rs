//! From samples and observations to the model and back: the input builder, the config
//! factory and the policy, on the `tiny` preset.

use std::sync::Arc;

use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_backbones::tokenizer::WordTokenizer;
use vlia_core::config::EmbodimentSpec;
use vlia_core::normalization::{DatasetStats, EmbodimentStats, NormMode, NormStats};
use vlia_core::sample_transform::SampleTransform;
use vlia_core::{
    ActionMask, Batch, GazeLabel, GazePoint, HandMask, Image, ImageSize, LayoutKind, Observation,
    Policy, Sample, UNIFIED_DIM,
};
use vlia_heads::config::{IntentionHeadConfig, ModelConfig, ModelPreset};
use vlia_heads::model_config::{vlia_config, vlia_settings};
use vlia_heads::model_inputs::InputBuilder;
use vlia_heads::policy::VliaPolicy;

fn setup() -> (ModelConfig, InputBuilder) {
    let mut model = ModelConfig {
        preset: ModelPreset::Tiny,
        horizon: 4,
        ..ModelConfig::default()
    };
    model.intention_head = IntentionHeadConfig::AxisBins { bins: 16 };
    let specs: Vec<EmbodimentSpec> = ["human_hands", "aloha"]
        .iter()
        .map(|n| EmbodimentSpec {
            name: n.to_string(),
            layout: LayoutKind::ZeroPad,
        })
        .collect();
    let builder = InputBuilder::new(
        &model,
        &specs,
        &vlia_embodiments::builtin_registry(),
        Arc::new(WordTokenizer::new(&[
            "put", "the", "red", "cube", "on", "plate",
        ])),
    )
    .unwrap();
    (model, builder)
}

fn tiny_model(
    model_config: &ModelConfig,
    builder: &InputBuilder,
    device: &Device,
) -> vlia_heads::vlia::Vlia {
    let config = vlia_config(
        model_config,
        builder.head.as_ref(),
        builder.tokenizer.vocab_size(),
        2,
        32,
    )
    .unwrap();
    config.init(device).unwrap()
}

fn sample(human: bool) -> Sample {
    let size = ImageSize::new(32, 32).unwrap();
    let aloha_dims = ActionMask::first(14).unwrap();
    Sample {
        image: Image::new(size, (0..32 * 32 * 3).map(|i| (i % 251) as u8).collect()).unwrap(),
        views: Default::default(),
        instruction: "put the red cube on the plate".into(),
        embodiment: if human {
            "human_hands".into()
        } else {
            "aloha".into()
        },
        state: [0.1; UNIFIED_DIM],
        actions: vec![[0.2; UNIFIED_DIM]; 4],
        action_mask: if human { ActionMask::ALL } else { aloha_dims },
        hand_masks: vec![HandMask::BOTH; 4],
        action_is_pad: vec![false; 4],
        gaze: if human {
            GazeLabel::valid(GazePoint::new(20.0, 9.0))
        } else {
            GazeLabel::MISSING
        },
    }
}

#[test]
fn batches_become_inputs_and_a_finite_loss() {
    let (model_config, builder) = setup();
    let device = Device::flex();
    let model = tiny_model(&model_config, &builder, &device);
    let batch = Batch::collate(&[sample(true), sample(false)]).unwrap();
    let inputs = builder.inputs(&batch, &device).unwrap();
    let targets = builder.targets(&batch, &device).unwrap();
    assert_eq!(targets.intention[0], vec![10, 4]);
    assert_eq!(targets.gaze_valid, vec![true, false]);
    let dims: Vec<f32> = inputs
        .action_dims
        .clone()
        .narrow(0, 1, 1)
        .into_data()
        .try_to_vec()
        .unwrap();
    assert_eq!(dims.iter().sum::<f32>(), 14.0);
    let loss = model.loss(
        &inputs,
        &targets,
        &vlia_settings(&model_config),
        &mut StdRng::seed_from_u64(1),
    );
    let total = loss.total.into_scalar::<f32>();
    assert!(total.is_finite() && total > 0.0);
    // An instruction longer than the text positions is an error, not a silent cut.
    let mut long = sample(true);
    long.instruction = "put the red cube on the plate ".repeat(3);
    let err = builder
        .inputs(&Batch::collate(&[long]).unwrap(), &device)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("more than the model's 12 text positions"),
        "{err}"
    );
}

#[test]
fn the_policy_returns_a_gaze_point_and_native_actions() {
    let (model_config, builder) = setup();
    let device = Device::flex();
    let model = tiny_model(&model_config, &builder, &device);
    let mut stats = DatasetStats::default();
    for name in ["human_hands", "aloha"] {
        stats.embodiments.insert(
            name.into(),
            EmbodimentStats {
                state: NormStats::identity(UNIFIED_DIM),
                action: NormStats::identity(UNIFIED_DIM),
            },
        );
    }
    let mut policy = VliaPolicy::new(
        model,
        vlia_settings(&model_config),
        builder,
        SampleTransform::new(
            NormMode::ZScore,
            stats,
            Default::default(),
            ImageSize::new(32, 32).unwrap(),
        ),
        device,
        3,
    );
    let observation = Observation {
        image: sample(false).image,
        views: Default::default(),
        instruction: "put the red cube on the plate".into(),
        embodiment: "aloha".into(),
        state: vec![0.0; 14],
        intention: None,
    };
    let out = policy.infer(&observation).unwrap();
    let gaze = out.gaze.expect("CoT predicts a gaze point");
    assert!(ImageSize::new(32, 32).unwrap().contains(gaze));
    assert_eq!(out.actions.len(), 4);
    assert!(
        out.actions
            .iter()
            .all(|a| a.len() == 14 && a.iter().all(|v| v.is_finite()))
    );
    // A given intention (steering, or the oracle) becomes the CoT tokens: the reported
    // gaze is its bin centre, whatever the model would have predicted.
    let steered = Observation {
        intention: Some(GazePoint::new(3.2, 28.9)),
        ..observation.clone()
    };
    let given = policy.infer(&steered).unwrap().gaze.unwrap();
    assert!(
        given.distance(GazePoint::new(3.2, 28.9)) <= 1.0,
        "{given:?}"
    );
    let outside = Observation {
        intention: Some(GazePoint::new(40.0, 5.0)),
        ..observation.clone()
    };
    let err = policy.infer(&outside).unwrap_err().to_string();
    assert!(err.contains("not a pixel of the 32x32 image"), "{err}");
    // Expected-value decoding still reports a point in the image.
    policy.intention_decode = vlia_heads::config::IntentionDecode::Expected;
    let expected = policy.infer(&observation).unwrap().gaze.unwrap();
    assert!(ImageSize::new(32, 32).unwrap().contains(expected));
    policy.cot = false;
    assert!(policy.infer(&observation).unwrap().gaze.is_none());
    let unknown = Observation {
        embodiment: "unitree_g1".into(),
        state: vec![0.0; 26],
        ..observation
    };
    let err = policy.infer(&unknown).unwrap_err().to_string();
    assert!(err.contains("not `unitree_g1`"), "{err}");
}
