//! PaliGemma: a SigLIP vision tower, a linear projector into the decoder's width, and a
//! Gemma decoder. Image tokens and text tokens form a prefix with bidirectional
//! attention; what follows is causal.

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;

use crate::camera_groups::{camera_groups, merge_rows, pad_to_layout, union};
use crate::fused::linear::linear;
use crate::gemma::{Gemma, GemmaConfig};
use crate::kv_cache::KvCache;
use crate::siglip::{Siglip, SiglipConfig};

/// Sizes of a PaliGemma-style VLM.
#[derive(Config, Debug, PartialEq)]
pub struct PaliGemmaConfig {
    pub vision: SiglipConfig,
    pub decoder: GemmaConfig,
}

impl PaliGemmaConfig {
    /// For unit tests: about a second per forward pass on one core at most.
    pub fn tiny(vocab_size: usize) -> Self {
        PaliGemmaConfig {
            vision: SiglipConfig::new(32, 8, 48, 2, 96, 2),
            decoder: GemmaConfig::new(vocab_size, 64, 2, 128, 2, 1, 32),
        }
    }

    /// Between tiny and small: 64x64 images in 8x8 patches; vision width 96, depth 3,
    /// 3 heads, MLP 384; decoder width 128, depth 3, 4 heads, 1 KV head, head_dim 32,
    /// MLP 512.
    pub fn base(vocab_size: usize) -> Self {
        PaliGemmaConfig {
            vision: SiglipConfig::new(64, 8, 96, 3, 384, 3),
            decoder: GemmaConfig::new(vocab_size, 128, 3, 512, 4, 1, 32),
        }
    }

    /// The embedded default: 64x64 images in 8x8 patches; vision width 192, depth 4,
    /// 3 heads, MLP 768; decoder width 256, depth 4, 4 heads, 1 KV head, head_dim 64,
    /// MLP 1024.
    pub fn small(vocab_size: usize) -> Self {
        PaliGemmaConfig {
            vision: SiglipConfig::new(64, 8, 192, 4, 768, 3),
            decoder: GemmaConfig::new(vocab_size, 256, 4, 1024, 4, 1, 64),
        }
    }

    /// PaliGemma-3B-224: SigLIP So400m/14 and Gemma-2B.
    pub fn paligemma_3b_224() -> Self {
        PaliGemmaConfig {
            vision: SiglipConfig::new(224, 14, 1152, 27, 4304, 16),
            decoder: GemmaConfig::new(257_216, 2048, 18, 16384, 8, 1, 256),
        }
    }

    pub fn init(&self, device: &Device) -> PaliGemma {
        PaliGemma {
            vision: self.vision.init(device),
            projector: LinearConfig::new(self.vision.width, self.decoder.width).init(device),
            decoder: self.decoder.init(device),
        }
    }
}

/// The VLM.
#[derive(Module, Debug)]
pub struct PaliGemma {
    pub vision: Siglip,
    pub projector: Linear,
    pub decoder: Gemma,
}

impl PaliGemma {
    /// Image tokens as decoder input embeddings. They are divided by sqrt(width) here
    /// because the decoder multiplies every input embedding by sqrt(width), which leaves
    /// the projector's output itself entering the first block (as HF does).
    ///
    /// # Shapes
    /// - pixels: `[batch, 3, H, W]` in [-1, 1] -> `[batch, patches, width]`
    pub fn image_embeddings(&self, pixels: Tensor<4>) -> Tensor<3> {
        let width = self.decoder.width as f64;
        linear(&self.projector, self.vision.forward(pixels)) / width.sqrt()
    }

    /// [`PaliGemma::image_embeddings`] of `pixels` `[N, 3, H, W]` (N = B x C cameras),
    /// running the vision tower only on the images `present` (`B` rows of `C`) marks:
    /// an absent camera's rows are zeros, which its masked keys never show.
    fn present_image_embeddings(&self, pixels: Tensor<4>, present: &[Vec<bool>]) -> Tensor<3> {
        let flags: Vec<bool> = present.iter().flatten().copied().collect();
        let kept: Vec<i64> = (0..flags.len() as i64)
            .filter(|&i| flags[i as usize])
            .collect();
        if kept.len() == flags.len() || kept.is_empty() {
            return self.image_embeddings(pixels);
        }
        let device = pixels.device();
        let encoded = self.image_embeddings(
            pixels.select(0, Tensor::<1, Int>::from_ints(kept.as_slice(), &device)),
        );
        let [n, patches, width] = encoded.dims();
        // Row n of the table is zeros: every absent image gathers it.
        let table = Tensor::cat(
            vec![encoded, Tensor::zeros([1, patches, width], &device)],
            0,
        );
        let mut next = 0;
        let rows: Vec<i64> = flags
            .iter()
            .map(|&here| {
                if here {
                    next += 1;
                    next - 1
                } else {
                    n as i64
                }
            })
            .collect();
        table.select(0, Tensor::<1, Int>::from_ints(rows.as_slice(), &device))
    }

    /// The prefix `[image tokens][text tokens]` as input embeddings.
    ///
    /// # Shapes
    /// - pixels: `[batch, 3, H, W]`; text: `[batch, T]` -> `[batch, patches + T, width]`
    pub fn prefix_embeddings(&self, pixels: Tensor<4>, text: Tensor<2, Int>) -> Tensor<3> {
        Tensor::cat(
            vec![self.image_embeddings(pixels), self.decoder.embed(text)],
            1,
        )
    }

    /// Runs `embeds` through the decoder (see [`Gemma::forward`]).
    pub fn decode(
        &self,
        embeds: Tensor<3>,
        positions: Tensor<2, Int>,
        mask: Option<Tensor<4, Bool>>,
        cache: Option<KvCache>,
    ) -> (Tensor<3>, KvCache) {
        self.decoder.forward(embeds, positions, mask, cache)
    }
}

/// The prefix of a batch in the VLM: its KV cache and which keys are real.
#[derive(Clone, Debug)]
pub struct PrefixCache {
    pub kv: KvCache,
    /// Per sample, per key in the cache (each kept camera's image tokens, then text
    /// tokens).
    pub valid: Vec<Vec<bool>>,
    /// The position after the prefix in the full layout (every camera's block, then the
    /// text): where the tokens fed after it continue, whether or not blocks were dropped.
    pub next_position: usize,
}

impl PaliGemma {
    /// [`vlia_core::Backbone::encode_prefix`] over the camera blocks `kept` marks (every
    /// camera a sample has must be kept). Each kept token keeps the position it has in the
    /// full layout, so dropping a block that every sample lacks changes no attention score:
    /// its keys were masked, and rotary positions depend only on position differences.
    fn encode_prefix_blocks(
        &self,
        images: Tensor<5>,
        image_present: &[Vec<bool>],
        kept: &[bool],
        tokens: Tensor<2, Int>,
        token_valid: &[Vec<bool>],
    ) -> PrefixCache {
        let [b, cameras, channels, h, w] = images.dims();
        let device = images.device();
        let kept_cameras: Vec<usize> = (0..cameras).filter(|&c| kept[c]).collect();
        let present: Vec<Vec<bool>> = image_present
            .iter()
            .map(|row| kept_cameras.iter().map(|&c| row[c]).collect())
            .collect();
        let images = if kept_cameras.len() == cameras {
            images
        } else {
            let ids: Vec<i64> = kept_cameras.iter().map(|&c| c as i64).collect();
            images.select(1, Tensor::<1, Int>::from_ints(ids.as_slice(), &device))
        };
        let n = kept_cameras.len();
        let image =
            self.present_image_embeddings(images.reshape([b * n, channels, h, w]), &present);
        let [_, patches, width] = image.dims();
        let text_len = tokens.dims()[1];
        let embeds = Tensor::cat(
            vec![
                image.reshape([b, n * patches, width]),
                self.decoder.embed(tokens),
            ],
            1,
        );
        let p = embeds.dims()[1];
        let full = cameras * patches;
        let layout: Vec<i64> = kept_cameras
            .iter()
            .flat_map(|&c| (c * patches..(c + 1) * patches).map(|i| i as i64))
            .chain((full..full + text_len).map(|i| i as i64))
            .collect();
        let positions = Tensor::<1, Int>::from_ints(layout.as_slice(), &device)
            .reshape([1, p])
            .repeat_dim(0, b);
        let valid = key_validity(image_present, kept, token_valid, patches);
        let masked: Vec<bool> = valid
            .iter()
            .flat_map(|v| (0..p).flat_map(move |_| v.iter().map(|&ok| !ok)))
            .collect();
        let mask = masked.iter().any(|&m| m).then(|| {
            Tensor::<1, Bool>::from_bool(TensorData::new(masked, [b * p * p]), &device)
                .reshape([b, 1, p, p])
        });
        let (_, kv) = self.decode(embeds, positions, mask, None);
        PrefixCache {
            kv,
            valid,
            next_position: full + text_len,
        }
    }
}

/// Per sample, which keys of a prefix over the camera blocks `kept` are real: each kept
/// camera's `patches` keys where the sample has it, then its text tokens' validity.
fn key_validity(
    image_present: &[Vec<bool>],
    kept: &[bool],
    token_valid: &[Vec<bool>],
    patches: usize,
) -> Vec<Vec<bool>> {
    image_present
        .iter()
        .zip(token_valid)
        .map(|(present, text)| {
            (0..kept.len())
                .filter(|&c| kept[c])
                .flat_map(|c| std::iter::repeat_n(present[c], patches))
                .chain(text.iter().copied())
                .collect()
        })
        .collect()
}

impl vlia_core::Backbone for PaliGemma {
    type Cache = PrefixCache;

    /// `[camera 1 tokens] .. [camera C tokens][text tokens]` in one bidirectional block,
    /// every camera through the same vision tower (as pi0 does); absent cameras' and
    /// padded text positions are masked out as keys. Samples are run in groups of the
    /// same camera set, each over its own cameras' blocks only (a human clip lacks the
    /// wrist views: its prefix costs what one camera costs, in a batch of robot frames
    /// too); a camera that no sample has is left out of the cache, and the blocks a group
    /// lacks are zeros there, never attended to. The result is that of the full layout.
    fn encode_prefix(
        &self,
        images: Tensor<5>,
        image_present: &[Vec<bool>],
        tokens: Tensor<2, Int>,
        token_valid: &[Vec<bool>],
    ) -> PrefixCache {
        let groups = camera_groups(image_present);
        let kept = union(&groups);
        if let [group] = groups.as_slice() {
            return self.encode_prefix_blocks(
                images,
                image_present,
                &group.cameras,
                tokens,
                token_valid,
            );
        }
        let device = images.device();
        let patches = self.vision.position_embedding.val().dims()[0];
        let mut caches = Vec::with_capacity(groups.len());
        let mut next_position = 0;
        for group in &groups {
            let rows: Vec<i64> = group.rows.iter().map(|&r| r as i64).collect();
            let rows = Tensor::<1, Int>::from_ints(rows.as_slice(), &device);
            let present: Vec<Vec<bool>> = group
                .rows
                .iter()
                .map(|&r| image_present[r].clone())
                .collect();
            let valid: Vec<Vec<bool>> =
                group.rows.iter().map(|&r| token_valid[r].clone()).collect();
            let prefix = self.encode_prefix_blocks(
                images.clone().select(0, rows.clone()),
                &present,
                &group.cameras,
                tokens.clone().select(0, rows),
                &valid,
            );
            next_position = prefix.next_position;
            caches.push(pad_to_layout(prefix.kv, &group.cameras, &kept, patches));
        }
        PrefixCache {
            kv: merge_rows(caches, &groups),
            valid: key_validity(image_present, &kept, token_valid, patches),
            next_position,
        }
    }

    fn width(&self) -> usize {
        self.decoder.width
    }
}
