//! The composed model on the `tiny` preset: the cached CoT inference path equals one
//! uncached forward pass (with one camera, and with three of which some samples lack
//! some, or every sample lacks one), a camera no sample has is left out with the same
//! loss, masks cut gradients exactly where they should, a loss without
//! action weight (grounding) skips the expert and nothing else, the intention point
//! (`model.intention_point`) reaches the expert, and the model overfits a batch.

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_backbones::PaliGemmaConfig;
use vlia_backbones::mask::{block_causal_mask, positions};
use vlia_heads::flow_expert::{ExpertContext, FlowExpertConfig};
use vlia_heads::vlia::{
    IntentionChoice, LossDraws, LossShare, Vlia, VliaConfig, VliaInputs, VliaSettings, VliaTargets,
    normal_tensor,
};

const H: usize = 4;
const K: usize = 2;
const T: usize = 5;

fn config() -> VliaConfig {
    VliaConfig::new(
        PaliGemmaConfig::tiny(30),
        FlowExpertConfig::tiny(H, 2),
        K,
        16,
        T,
    )
}

fn settings() -> VliaSettings {
    VliaSettings {
        euler_steps: 5,
        ..VliaSettings::default()
    }
}

/// Which of three cameras each sample of the batch has (the gaze camera always).
type Present = [[bool; 3]; 3];
const PRESENT: Present = [[true, true, true], [true, false, true], [true, true, false]];
/// No sample has the third camera (as a batch of human clips lacks a wrist view).
const NONE_HAS_THE_THIRD: Present = [
    [true, true, false],
    [true, false, false],
    [true, true, false],
];

fn batch(device: &Device, seed: u64) -> (VliaInputs, VliaTargets) {
    batch_with_cameras(device, seed, 1, &PRESENT)
}

/// The test batch with `cameras` cameras, present as `present` says.
fn batch_with_cameras(
    device: &Device,
    seed: u64,
    cameras: usize,
    present: &Present,
) -> (VliaInputs, VliaTargets) {
    let mut rng = StdRng::seed_from_u64(seed);
    let b = 3;
    let images = normal_tensor(&mut rng, [b, cameras, 3, 32, 32], device).clamp(-1.0, 1.0);
    let image_present = present.iter().map(|row| row[..cameras].to_vec()).collect();
    let text = Tensor::<2, Int>::from_ints(
        [[3, 4, 5, 0, 0], [6, 7, 8, 9, 10], [11, 12, 0, 0, 0]],
        device,
    );
    let text_valid = vec![
        vec![true, true, true, false, false],
        vec![true; 5],
        vec![true, true, false, false, false],
    ];
    let states = normal_tensor(&mut rng, [b, 48], device);
    let embodiments = Tensor::<1, Int>::from_ints([0, 1, 0], device);
    let actions = normal_tensor(&mut rng, [b, H, 48], device);
    // Sample 1 is a 14-D robot: only its first 14 dims count.
    let mut mask = vec![1.0f32; b * H * 48];
    for step in 0..H {
        for d in 14..48 {
            mask[(H + step) * 48 + d] = 0.0;
        }
    }
    let action_mask = Tensor::<1>::from_floats(mask.as_slice(), device).reshape([b, H, 48]);
    let dims: Vec<f32> = (0..b)
        .flat_map(|i| (0..48).map(move |d| if i == 1 && d >= 14 { 0.0 } else { 1.0 }))
        .collect();
    let action_dims = Tensor::<1>::from_floats(dims.as_slice(), device).reshape([b, 48]);
    let targets = VliaTargets {
        actions,
        intention_soft: None,
        action_mask,
        intention: vec![vec![3, 9], vec![0, 0], vec![15, 1]],
        gaze_valid: vec![true, false, true],
        given: vec![None; 3],
    };
    (
        VliaInputs {
            images,
            image_present,
            text,
            text_valid,
            states,
            embodiments,
            action_dims,
        },
        targets,
    )
}

#[test]
fn cached_inference_equals_an_uncached_full_forward() {
    for (cameras, present) in [(1, PRESENT), (3, PRESENT), (3, NONE_HAS_THE_THIRD)] {
        cached_equals_uncached(cameras, &present);
    }
}

/// The cached path against one uncached pass over every camera's block in place: with
/// `NONE_HAS_THE_THIRD`, the cached prefix leaves that block out, the reference keeps it
/// masked.
fn cached_equals_uncached(cameras: usize, present: &Present) {
    let device = Device::flex();
    let model: Vlia = config().init(&device).unwrap();
    let (inputs, _) = batch_with_cameras(&device, 1, cameras, present);
    let mut rng = StdRng::seed_from_u64(5);
    let noise = normal_tensor(&mut rng, [3, H, 48], &device);
    let out = model.infer(
        &inputs,
        &settings(),
        true,
        noise.clone(),
        &IntentionChoice::Greedy,
        &mut rng,
    );
    assert!(out.intention.iter().all(|t| t.len() == K));

    // Uncached: one pass over [camera 1 .. camera C][text][start][tok1][tok2] with the
    // block-causal mask; absent cameras' and padded text's keys masked.
    let mut parts: Vec<Tensor<3>> = (0..cameras)
        .map(|c| {
            let [b, _, ch, h, w] = inputs.images.dims();
            let camera = inputs.images.clone().narrow(1, c, 1).reshape([b, ch, h, w]);
            model.vlm.image_embeddings(camera)
        })
        .collect();
    let patches = parts[0].dims()[1];
    parts.push(model.vlm.decoder.embed(inputs.text.clone()));
    let prefix = Tensor::cat(parts, 1);
    let [b, p, w] = prefix.dims();
    let masked_key = |i: usize, k: usize| {
        if k < cameras * patches {
            !present[i][k / patches]
        } else {
            k < p && !inputs_text_valid(i, k - (p - T))
        }
    };
    let ids: Vec<i64> = out
        .intention
        .iter()
        .flat_map(|r| r.iter().map(|&t| t as i64))
        .collect();
    let tokens = model
        .intention_embed
        .forward(Tensor::<1, Int>::from_ints(ids.as_slice(), &device).reshape([b, K]));
    let start = model
        .intention_start
        .val()
        .reshape([1, 1, w])
        .repeat_dim(0, b);
    let all = Tensor::cat(vec![prefix, start, tokens], 1);
    let total = p + K + 1;
    let blocks: Vec<u32> = (0..p)
        .map(|_| 0)
        .chain((1..=K + 1).map(|i| i as u32))
        .collect();
    let causal = block_causal_mask(&blocks, 0, total, b, &device).unwrap();
    let pad: Vec<bool> = (0..b)
        .flat_map(|i| (0..total).map(move |k| masked_key(i, k)))
        .collect();
    let pad = Tensor::<1, Bool>::from_bool(TensorData::new(pad, [b * total]), &device)
        .reshape([b, 1, 1, total])
        .repeat_dim(2, total);
    let (hidden, cache) = model.vlm.decode(
        all,
        positions(b, 0, total, &device),
        Some(causal.bool_or(pad)),
        None,
    );
    // Its intention logits pick the same tokens the cached decoding chose.
    let logits = model.intention_classifier.forward(hidden.narrow(1, p, K));
    let picked: Vec<i64> = logits
        .argmax(2)
        .into_data()
        .convert::<i64>()
        .try_to_vec()
        .unwrap();
    assert_eq!(picked, ids);
    // And the flow, against this cache, gives the same actions.
    let dims = inputs.action_dims.clone().reshape([3, 1, 48]);
    let mut x = noise * dims.clone();
    let context: Vec<bool> = (0..b)
        .flat_map(|i| (0..total).map(move |k| masked_key(i, k)))
        .collect();
    let keys = total + 1 + H;
    let mut m = Vec::new();
    for i in 0..b {
        for q in 0..1 + H {
            for k in 0..keys {
                m.push(if k < total {
                    context[i * total + k]
                } else {
                    q == 0 && k > total
                });
            }
        }
    }
    let mask = Tensor::<1, Bool>::from_bool(TensorData::new(m, [b * (1 + H) * keys]), &device)
        .reshape([b, 1, 1 + H, keys]);
    for s in 0..5 {
        let time = Tensor::<1>::full([b], s as f64 / 5.0, &device);
        let context = ExpertContext {
            cache: cache.clone(),
            mask: Some(mask.clone()),
            positions: positions(b, total, 1 + H, &device),
            embodiments: inputs.embodiments.clone(),
            action_dims: dims.clone(),
            intention_point: None,
        };
        let v = model
            .expert
            .velocity(&context, inputs.states.clone(), x.clone(), time);
        x = (x + v * 0.2) * dims.clone();
    }
    let diff = (x - out.actions).abs().max().into_scalar::<f32>();
    assert!(
        diff < 1e-4,
        "{cameras} cameras present as {present:?}: cached vs uncached actions differ by {diff}"
    );
}

/// An absent camera is masked, not read: whatever its slot holds, the answer is the same.
#[test]
fn an_absent_cameras_pixels_change_nothing() {
    let device = Device::flex();
    let model: Vlia = config().init(&device).unwrap();
    let (inputs, _) = batch_with_cameras(&device, 6, 3, &PRESENT);
    let answer = |images: Tensor<5>| {
        let mut rng = StdRng::seed_from_u64(5);
        let noise = normal_tensor(&mut rng, [3, H, 48], &device);
        let inputs = VliaInputs {
            images,
            ..inputs.clone()
        };
        let out = model.infer(
            &inputs,
            &settings(),
            true,
            noise,
            &IntentionChoice::Greedy,
            &mut rng,
        );
        (
            out.intention,
            out.actions.into_data().try_to_vec::<f32>().unwrap(),
        )
    };
    // Sample 1 lacks camera 1: fill its slot with other pixels.
    let other = normal_tensor(&mut StdRng::seed_from_u64(9), [1, 1, 3, 32, 32], &device);
    let changed = inputs
        .images
        .clone()
        .slice_assign([1..2, 1..2, 0..3, 0..32, 0..32], other);
    assert_eq!(answer(inputs.images.clone()), answer(changed.clone()));
    // A present camera's pixels do matter (sample 0 has camera 1).
    let other = normal_tensor(&mut StdRng::seed_from_u64(9), [1, 1, 3, 32, 32], &device);
    let present = inputs
        .images
        .clone()
        .slice_assign([0..1, 1..2, 0..3, 0..32, 0..32], other);
    assert_ne!(answer(inputs.images.clone()).1, answer(present).1);
}

/// A camera that no sample of a batch has is left out of the prefix, and the losses are
/// those of the layout that keeps it: the same three samples beside a fourth that has
/// the camera (so nothing is left out) but whose losses are masked away.
#[test]
fn a_camera_no_sample_has_is_left_out_with_the_same_loss() {
    let device = Device::flex();
    let model: Vlia = config().init(&device).unwrap();
    let (inputs, targets) = batch_with_cameras(&device, 3, 3, &NONE_HAS_THE_THIRD);
    let mut rng = StdRng::seed_from_u64(4);
    let draws = LossDraws::draw(&mut rng, 4, H * 48, 0.0);
    let first_three = LossDraws {
        dropped: draws.dropped[..3].to_vec(),
        noise: draws.noise[..3 * H * 48].to_vec(),
        times: draws.times[..3].to_vec(),
    };
    let left_out = model.loss_with(
        &inputs,
        &targets,
        &settings(),
        &first_three,
        LossShare::WHOLE,
    );

    let extra = |t: Tensor<3>| Tensor::cat(vec![t.clone(), t.narrow(0, 0, 1)], 0);
    let fourth_images = normal_tensor(&mut rng, [1, 3, 3, 32, 32], &device).clamp(-1.0, 1.0);
    let mut image_present = inputs.image_present.clone();
    image_present.push(vec![true; 3]);
    let mut text_valid = inputs.text_valid.clone();
    text_valid.push(vec![true, false, false, false, false]);
    let inputs4 = VliaInputs {
        images: Tensor::cat(vec![inputs.images.clone(), fourth_images], 0),
        image_present,
        text: Tensor::cat(
            vec![
                inputs.text.clone(),
                Tensor::<2, Int>::from_ints([[3, 0, 0, 0, 0]], &device),
            ],
            0,
        ),
        text_valid,
        states: Tensor::cat(
            vec![inputs.states.clone(), inputs.states.narrow(0, 0, 1)],
            0,
        ),
        embodiments: Tensor::cat(
            vec![
                inputs.embodiments.clone(),
                Tensor::<1, Int>::from_ints([0], &device),
            ],
            0,
        ),
        action_dims: Tensor::cat(
            vec![
                inputs.action_dims.clone(),
                inputs.action_dims.narrow(0, 0, 1),
            ],
            0,
        ),
    };
    let mut intention = targets.intention.clone();
    intention.push(vec![0; K]);
    let mut gaze_valid = targets.gaze_valid.clone();
    gaze_valid.push(false);
    let mut given = targets.given.clone();
    given.push(None);
    let targets4 = VliaTargets {
        actions: extra(targets.actions.clone()),
        action_mask: Tensor::cat(
            vec![
                targets.action_mask.clone(),
                Tensor::zeros([1, H, 48], &device),
            ],
            0,
        ),
        intention_soft: None,
        intention,
        gaze_valid,
        given,
    };
    let kept = model.loss_with(&inputs4, &targets4, &settings(), &draws, LossShare::WHOLE);
    for (what, a, b) in [
        ("action", left_out.action, kept.action),
        ("intention", left_out.intent, kept.intent),
    ] {
        let (a, b) = (a.into_scalar::<f32>(), b.into_scalar::<f32>());
        assert!(a > 0.0, "{what} loss {a}");
        assert!(
            (a - b).abs() <= 1e-5 * a.abs().max(1.0),
            "{what} loss: {a} with the camera left out, {b} with it kept"
        );
    }
}

fn inputs_text_valid(row: usize, k: usize) -> bool {
    [
        [true, true, true, false, false],
        [true; 5],
        [true, true, false, false, false],
    ][row][k]
}

#[test]
fn masks_cut_gradients_and_values_exactly() {
    let device = Device::flex().autodiff();
    let model: Vlia = config().init(&device).unwrap();
    let (inputs, targets) = batch(&device, 2);
    let actions = targets.actions.clone().require_grad();
    let targets = VliaTargets {
        actions: actions.clone(),
        intention_soft: None,
        ..targets
    };
    let loss = model.loss(
        &inputs,
        &targets,
        &settings(),
        &mut StdRng::seed_from_u64(9),
    );
    let grads = loss.total.backward();
    let g = actions.grad(&grads).unwrap();
    let padded = g
        .clone()
        .narrow(0, 1, 1)
        .narrow(2, 14, 34)
        .abs()
        .max()
        .into_scalar::<f32>();
    let real = g
        .narrow(0, 1, 1)
        .narrow(2, 0, 14)
        .abs()
        .max()
        .into_scalar::<f32>();
    assert_eq!(padded, 0.0);
    assert!(real > 0.0);
    // The intention loss ignores the gaze-less sample's tokens entirely.
    let device = Device::flex();
    let model: Vlia = config().init(&device).unwrap();
    let (inputs, targets) = batch(&device, 2);
    let a = model
        .loss(
            &inputs,
            &targets,
            &settings(),
            &mut StdRng::seed_from_u64(9),
        )
        .intent
        .into_scalar::<f32>();
    let mut other = targets.clone();
    other.intention[1] = vec![7, 7];
    let b = model
        .loss(&inputs, &other, &settings(), &mut StdRng::seed_from_u64(9))
        .intent
        .into_scalar::<f32>();
    assert_eq!(a, b);
    other.intention[0] = vec![7, 7];
    let c = model
        .loss(&inputs, &other, &settings(), &mut StdRng::seed_from_u64(9))
        .intent
        .into_scalar::<f32>();
    assert_ne!(a, c);
}

/// The gradients of `model`'s intention classifier and of its expert's action output
/// projection (`None` where there is none).
fn probe_grads(model: &Vlia, grads: &GradientsParams) -> (Vec<f32>, Option<Vec<f32>>) {
    let classifier = grads
        .get::<2>(model.intention_classifier.weight.id)
        .expect("the intention classifier always has a gradient")
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let expert = grads
        .get::<2>(model.expert.action_out.weight.id)
        .map(|g| g.into_data().try_to_vec::<f32>().unwrap());
    (classifier, expert)
}

#[test]
fn a_loss_without_action_weight_skips_the_expert_only() {
    let device = Device::flex().autodiff();
    let model: Vlia = config().init(&device).unwrap();
    let (inputs, targets) = batch(&device, 4);
    let grounding = VliaSettings {
        lambda_action: 0.0,
        lambda_intent: 1.0,
        ..settings()
    };
    let weighted = VliaSettings {
        lambda_action: 1.0,
        lambda_intent: 1.0,
        ..settings()
    };
    let skipped = model.loss(&inputs, &targets, &grounding, &mut StdRng::seed_from_u64(5));
    let full = model.loss(&inputs, &targets, &weighted, &mut StdRng::seed_from_u64(5));
    let (intent_skipped, intent_full) = (
        skipped.intent.clone().into_scalar::<f32>(),
        full.intent.clone().into_scalar::<f32>(),
    );
    assert_eq!(intent_skipped, intent_full);
    assert_eq!(skipped.action.clone().into_scalar::<f32>(), 0.0);
    assert_eq!(skipped.total.clone().into_scalar::<f32>(), intent_skipped);
    // The intention's gradients are those of the intention loss alone; the expert gets
    // none.
    let g_skipped = GradientsParams::from_grads(skipped.total.backward(), &model);
    let g_intent = GradientsParams::from_grads(full.intent.backward(), &model);
    let (classifier_skipped, expert_skipped) = probe_grads(&model, &g_skipped);
    let (classifier_intent, _) = probe_grads(&model, &g_intent);
    assert_eq!(expert_skipped, None);
    let worst = classifier_skipped
        .iter()
        .zip(&classifier_intent)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "classifier gradients differ by {worst:e}");
    assert!(classifier_skipped.iter().any(|&g| g != 0.0));
    // A data-parallel replica for such a loss computes the same loss.
    let replica = model.fork_for_loss(&grounding, &device);
    let loss = replica.loss(&inputs, &targets, &grounding, &mut StdRng::seed_from_u64(5));
    assert_eq!(loss.intent.into_scalar::<f32>(), intent_skipped);
}

/// The shares of the intention point from 16 axis bins on 32x32 images.
fn point_shares() -> Vec<[f32; 2]> {
    let head = vlia_heads::intention::AxisBins::new(16);
    let image = vlia_core::ImageSize::new(32, 32).unwrap();
    vlia_heads::intention_point::point_shares(&head, image).unwrap()
}

/// `config()` with the intention as a point for the expert.
fn config_with_point() -> VliaConfig {
    let mut config = config().with_intention_points(point_shares());
    config.expert.intention_point = true;
    config
}

#[test]
fn the_intention_point_reaches_the_expert() {
    let device = Device::flex().autodiff();
    let model: Vlia = config_with_point().init(&device).unwrap();
    let (inputs, targets) = batch(&device, 6);
    // The same weights, tokens and noise; only the points differ (every share moved, so
    // the same tokens decode elsewhere), so only the point's x and y can move actions.
    let act = |model: &Vlia| {
        let mut rng = StdRng::seed_from_u64(7);
        let noise = normal_tensor(&mut rng, [3, H, 48], &device);
        let given = IntentionChoice::Given(vec![vec![2, 13]; 3]);
        model
            .infer(&inputs, &settings(), true, noise, &given, &mut rng)
            .actions
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()
    };
    let mut moved_points = model.clone();
    let shifted = point_shares()
        .iter()
        .map(|[x, y]| [x + 0.25, y - 0.25])
        .collect();
    moved_points.intention_points =
        vlia_heads::intention_point::IntentionPoints::new(shifted, K, 16).unwrap();
    let (here, there) = (act(&model), act(&moved_points));
    let moved = here
        .iter()
        .zip(&there)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        moved > 1e-3,
        "the point moved no action (at most {moved:e})"
    );
    // Training reaches the point's x and y weights, not only the presence flag's.
    let loss = model.loss(
        &inputs,
        &targets,
        &settings(),
        &mut StdRng::seed_from_u64(8),
    );
    let grads = GradientsParams::from_grads(loss.total.backward(), &model);
    let layer = model.expert.intention_point_in.as_ref().unwrap();
    let grad = grads
        .get::<2>(layer.weight.id)
        .expect("the intention point's layer has a gradient")
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let width = model.expert.width;
    for (input, name) in [(0, "x"), (1, "y")] {
        assert!(
            grad[input * width..(input + 1) * width]
                .iter()
                .any(|&g| g != 0.0),
            "no gradient reaches the point's {name}"
        );
    }
    // A model without the option has no such layer; a table without the layer, or the
    // layer without a table, is refused.
    assert!(
        config()
            .init(&device)
            .unwrap()
            .expert
            .intention_point_in
            .is_none()
    );
    let mut no_table = config();
    no_table.expert.intention_point = true;
    assert!(
        no_table
            .init(&device)
            .unwrap_err()
            .contains("set both or neither")
    );
    let no_layer = config().with_intention_points(point_shares());
    assert!(
        no_layer
            .init(&device)
            .unwrap_err()
            .contains("set both or neither")
    );
}

#[test]
fn tiny_overfits_one_batch() {
    let device = Device::flex().autodiff();
    let mut model: Vlia = config().init(&device).unwrap();
    let (inputs, targets) = batch(&device, 3);
    let mut optim = AdamWConfig::new().with_weight_decay(0.0).init();
    let mut first = None;
    let mut last = f32::INFINITY;
    for step in 0..300 {
        // The same noise and flow times every step: one fixed batch to memorise.
        let loss = model.loss(
            &inputs,
            &targets,
            &settings(),
            &mut StdRng::seed_from_u64(11),
        );
        let value = loss.total.clone().into_scalar::<f32>();
        first.get_or_insert(value);
        // Average the last 20 steps: single flow-matching losses are noisy.
        if step >= 280 {
            last = if step == 280 { value } else { last + value };
        }
        let grads = GradientsParams::from_grads(loss.total.backward(), &model);
        model = optim.step(1e-3, model, grads);
    }
    let last = last / 20.0;
    let first = first.unwrap();
    println!("tiny overfit: loss {first} -> {last} (mean of the last 20 of 300 steps)");
    assert!(last * 10.0 < first, "loss fell from {first} to {last} only");
    let _ = model.valid();
}
