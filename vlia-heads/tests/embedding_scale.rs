//! At initialisation, image, text and intention tokens enter the decoder's first block at
//! comparable scale, so that no kind of token drowns the others (with Burn's default
//! N(0, 1) embeddings, text tokens entered at ~13x the image tokens' RMS at width 64).

use burn::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;
use vlia_backbones::PaliGemmaConfig;
use vlia_heads::flow_expert::FlowExpertConfig;
use vlia_heads::vlia::{VliaConfig, normal_tensor};

fn rms(t: Tensor<2>) -> f32 {
    t.powf_scalar(2.0).mean().sqrt().into_scalar::<f32>()
}

#[test]
fn token_kinds_enter_the_decoder_at_comparable_rms() {
    for (name, vlm, expert) in [
        (
            "tiny",
            PaliGemmaConfig::tiny(40),
            FlowExpertConfig::tiny(4, 2),
        ),
        (
            "base",
            PaliGemmaConfig::base(40),
            FlowExpertConfig::base(4, 2),
        ),
    ] {
        let device = Device::default();
        device.seed(7);
        let width = vlm.decoder.width;
        let image_size = vlm.vision.image_size;
        let model = VliaConfig::new(vlm, expert, 2, 32, 6)
            .init(&device)
            .unwrap();
        let scale = (width as f64).sqrt();
        let mut rng = StdRng::seed_from_u64(1);
        let pixels =
            normal_tensor(&mut rng, [2, 3, image_size, image_size], &device).clamp(-1.0, 1.0);
        // What the first block sees: every input embedding times sqrt(width).
        let image = model.vlm.image_embeddings(pixels) * scale;
        let image = rms(image.reshape([-1, width as i32]));
        let ids = Tensor::<2, Int>::from_ints([[1, 2, 3, 4, 5, 6]], &device);
        let text = rms(model
            .vlm
            .decoder
            .embed(ids.clone())
            .reshape([-1, width as i32])
            * scale);
        let intention = rms(model
            .intention_embed
            .forward(ids)
            .reshape([-1, width as i32])
            * scale);
        let start = rms(model.intention_start.val().reshape([1, width]) * scale);
        println!(
            "{name}: RMS at the decoder input: image {image:.3}, text {text:.3}, intention {intention:.3}, intention start {start:.3}"
        );
        let all = [image, text, intention, start];
        let (lo, hi) = all
            .iter()
            .fold((f32::MAX, 0.0f32), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        assert!(hi / lo < 4.0, "{name}: RMS spread {all:?}");
        assert!(
            all.iter().all(|&v| (0.1..3.0).contains(&v)),
            "{name}: {all:?}"
        );
    }
}
