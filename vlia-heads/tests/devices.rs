//! The same weights on two Burn devices (flex and ndarray) give the same intention
//! tokens and actions: the model code is device-independent.

use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_backbones::PaliGemmaConfig;
use vlia_heads::flow_expert::FlowExpertConfig;
use vlia_heads::vlia::{
    IntentionChoice, Vlia, VliaConfig, VliaInputs, VliaSettings, normal_tensor,
};

fn inputs(device: &Device) -> (VliaInputs, Tensor<3>) {
    let mut rng = StdRng::seed_from_u64(4);
    let inputs = VliaInputs {
        images: normal_tensor(&mut rng, [2, 1, 3, 32, 32], device).clamp(-1.0, 1.0),
        image_present: vec![vec![true]; 2],
        text: Tensor::<2, Int>::from_ints([[2, 3, 4, 0], [5, 6, 7, 8]], device),
        text_valid: vec![vec![true, true, true, false], vec![true; 4]],
        states: normal_tensor(&mut rng, [2, 48], device),
        embodiments: Tensor::<1, Int>::from_ints([0, 1], device),
        action_dims: Tensor::<2>::ones([2, 48], device),
    };
    (inputs, normal_tensor(&mut rng, [2, 4, 48], device))
}

#[test]
#[allow(deprecated)] // ndarray is deprecated upstream but still a second, independent backend
fn flex_and_ndarray_agree() {
    let flex = Device::flex();
    let ndarray = Device::ndarray();
    let config = VliaConfig::new(
        PaliGemmaConfig::tiny(20),
        FlowExpertConfig::tiny(4, 2),
        2,
        16,
        4,
    );
    let model: Vlia = config.init(&flex).unwrap();
    let moved = model.clone().to_device(&ndarray);
    let settings = VliaSettings {
        euler_steps: 10,
        ..VliaSettings::default()
    };
    let run = |m: &Vlia, device: &Device| {
        let (inputs, noise) = inputs(device);
        let out = m.infer(
            &inputs,
            &settings,
            true,
            noise,
            &IntentionChoice::Greedy,
            &mut StdRng::seed_from_u64(0),
        );
        let actions: Vec<f32> = out
            .actions
            .into_data()
            .convert::<f32>()
            .try_to_vec()
            .unwrap();
        (out.intention, actions)
    };
    let (tokens_a, actions_a) = run(&model, &flex);
    let (tokens_b, actions_b) = run(&moved, &ndarray);
    assert_eq!(tokens_a, tokens_b);
    let worst = actions_a
        .iter()
        .zip(&actions_b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    println!("flex vs ndarray: max |action difference| = {worst:e}");
    assert!(worst < 1e-4, "{worst}");
}
