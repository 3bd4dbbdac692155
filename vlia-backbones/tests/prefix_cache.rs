//! The prefix-LM layout and the KV cache: a cached continuation equals one full forward
//! pass, and the prefix never sees what follows it.

use burn::prelude::*;
use burn::tensor::Distribution;
use vlia_backbones::mask::{block_causal_mask, positions};
use vlia_backbones::{KvCache, PaliGemma, PaliGemmaConfig};

fn max_abs_diff(a: Tensor<3>, b: Tensor<3>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

struct Setup {
    model: PaliGemma,
    prefix: Tensor<3>,
    suffix_ids: Tensor<2, Int>,
    blocks: Vec<u32>,
    device: Device,
}

fn setup() -> Setup {
    let device = Device::flex();
    let config = PaliGemmaConfig::tiny(50);
    let model = config.init(&device);
    let pixels = Tensor::<4>::random([2, 3, 32, 32], Distribution::Uniform(-1.0, 1.0), &device);
    let text = Tensor::<2, Int>::from_ints([[3, 4, 5], [6, 7, 8]], &device);
    let prefix = model.prefix_embeddings(pixels, text);
    let suffix_ids = Tensor::<2, Int>::from_ints([[10, 11, 12, 13], [20, 21, 22, 23]], &device);
    let p = prefix.dims()[1];
    // The prefix is one bidirectional block; each suffix token opens a causal block.
    let blocks: Vec<u32> = (0..p).map(|_| 0).chain((1..=4).map(|i| i as u32)).collect();
    Setup {
        model,
        prefix,
        suffix_ids,
        blocks,
        device,
    }
}

#[test]
fn cached_continuation_equals_a_full_forward() {
    let s = setup();
    let (b, p) = (2, s.prefix.dims()[1]);
    let suffix = s.model.decoder.embed(s.suffix_ids.clone());
    let all = Tensor::cat(vec![s.prefix.clone(), suffix.clone()], 1);
    let total = all.dims()[1];
    let mask = block_causal_mask(&s.blocks, 0, total, b, &s.device);
    let (full, _) = s
        .model
        .decode(all, positions(b, 0, total, &s.device), mask, None);

    let (prefix_out, cache): (Tensor<3>, KvCache) = s.model.decode(
        s.prefix.clone(),
        positions(b, 0, p, &s.device),
        block_causal_mask(&s.blocks[..p], 0, p, b, &s.device),
        None,
    );
    assert_eq!(cache.len(), p);
    // Continue one token at a time, as autoregressive decoding does.
    let mut cache = cache;
    let mut steps = Vec::new();
    for i in 0..4 {
        let token = suffix.clone().narrow(1, i, 1);
        let mask = block_causal_mask(&s.blocks[..p + i + 1], p + i, 1, b, &s.device);
        let (out, next) =
            s.model
                .decode(token, positions(b, p + i, 1, &s.device), mask, Some(cache));
        cache = next;
        steps.push(out);
    }
    let cached = Tensor::cat(steps, 1);
    let diff = max_abs_diff(full.clone().narrow(1, p, 4), cached);
    assert!(diff < 1e-4, "cached vs full: {diff}");
    let diff = max_abs_diff(full.narrow(1, 0, p), prefix_out);
    assert!(diff < 1e-4, "prefix alone vs in the full pass: {diff}");
}

#[test]
fn prefix_outputs_do_not_depend_on_the_suffix() {
    let s = setup();
    let (b, p) = (2, s.prefix.dims()[1]);
    let run = |ids: Tensor<2, Int>| {
        let all = Tensor::cat(vec![s.prefix.clone(), s.model.decoder.embed(ids)], 1);
        let total = all.dims()[1];
        s.model
            .decode(
                all,
                positions(b, 0, total, &s.device),
                block_causal_mask(&s.blocks, 0, total, b, &s.device),
                None,
            )
            .0
    };
    let other = Tensor::<2, Int>::from_ints([[40, 41, 42, 43], [1, 2, 3, 4]], &s.device);
    let (a, c) = (run(s.suffix_ids.clone()), run(other));
    assert!(max_abs_diff(a.clone().narrow(1, 0, p), c.clone().narrow(1, 0, p)) < 1e-6);
    // The suffix itself does change: the test would catch a mask that hides everything.
    assert!(max_abs_diff(a.narrow(1, p, 4), c.narrow(1, p, 4)) > 1e-3);
}

#[test]
fn presets_have_the_documented_sizes() {
    let small = PaliGemmaConfig::small(100);
    assert_eq!(
        (
            small.vision.image_size,
            small.vision.patch_size,
            small.vision.num_patches()
        ),
        (64, 8, 64)
    );
    assert_eq!(
        (
            small.vision.width,
            small.vision.depth,
            small.vision.num_heads,
            small.vision.mlp_dim
        ),
        (192, 4, 3, 768)
    );
    let d = &small.decoder;
    assert_eq!(
        (
            d.width,
            d.depth,
            d.num_heads,
            d.num_kv_heads,
            d.head_dim,
            d.mlp_dim
        ),
        (256, 4, 4, 1, 64, 1024)
    );
    let big = PaliGemmaConfig::paligemma_3b_224();
    assert_eq!(big.vision.num_patches(), 256);
    assert_eq!(
        (
            big.decoder.width,
            big.decoder.mlp_dim,
            big.decoder.vocab_size
        ),
        (2048, 16384, 257_216)
    );
}
