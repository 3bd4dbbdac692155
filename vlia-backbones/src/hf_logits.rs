//! Language-model logits of a HF PaliGemma checkpoint, computed by VLIA's modules: the
//! conversion check behind `vlia hf-logits`.

use std::path::Path;

use burn::prelude::*;

use crate::error::{BackboneError, Result};
use crate::hf_config::HfPaliGemmaConfig;
use crate::hf_import::load_hf_paligemma;
use crate::mask::positions;
use crate::paligemma::PaliGemma;

/// Logits `[B, S, vocab]` for `pixel_values` `[B, 3, H, W]` (already in [-1, 1]) and
/// `input_ids` `[B, S]` whose image positions hold the config's `image_token_index`, at
/// most `max_position_embeddings` long. As HF does without `token_type_ids`, the whole
/// input is one bidirectional prefix. Non-finite logits (from non-finite weights) are an
/// error.
pub fn paligemma_logits(
    model: &PaliGemma,
    config: &HfPaliGemmaConfig,
    pixel_values: Tensor<4>,
    input_ids: Tensor<2, Int>,
) -> Result<Tensor<3>> {
    model.vision.check_pixels(&pixel_values)?;
    let [b, s] = input_ids.dims();
    let pixel_batch = pixel_values.dims()[0];
    if b != pixel_batch || s == 0 {
        return Err(BackboneError::Invalid(format!(
            "input_ids of shape [{b}, {s}] for {pixel_batch} images: give one non-empty id row per image"
        )));
    }
    if s > config.max_positions {
        return Err(BackboneError::Invalid(format!(
            "input_ids rows of {s} tokens; the checkpoint takes at most max_position_embeddings = {}",
            config.max_positions
        )));
    }
    let image_token_index = config.image_token_index;
    let device = input_ids.device();
    let ids: Vec<i64> = input_ids
        .to_data()
        .convert::<i64>()
        .try_to_vec()
        .map_err(|e| BackboneError::Invalid(format!("input_ids: {e:?}")))?;
    let image = model.image_embeddings(pixel_values); // [b, n, w]
    let n = image.dims()[1];
    let vocab = model.decoder.embed_tokens.weight.val().dims()[0] as i64;
    // Text embeddings everywhere (image positions read token 0, then get replaced), and a
    // gather that picks, per position, a text row or the next image row.
    let mut text_ids = Vec::with_capacity(b * s);
    let mut gather = Vec::with_capacity(b * s);
    for (row, chunk) in ids.chunks(s).enumerate() {
        let mut next_image = 0usize;
        for (pos, &id) in chunk.iter().enumerate() {
            if id == image_token_index {
                text_ids.push(0);
                gather.push((s + next_image) as i64);
                next_image += 1;
            } else {
                if id < 0 || id >= vocab {
                    return Err(BackboneError::Invalid(format!(
                        "input_ids[{row}][{pos}] = {id} is outside the vocabulary (0..{vocab})"
                    )));
                }
                text_ids.push(id);
                gather.push(pos as i64);
            }
        }
        if next_image != n {
            return Err(BackboneError::Invalid(format!(
                "row {row} of input_ids has {next_image} image tokens; the image gives {n}"
            )));
        }
    }
    let text = model
        .decoder
        .embed(Tensor::<1, Int>::from_ints(text_ids.as_slice(), &device).reshape([b, s]));
    let width = text.dims()[2];
    let all = Tensor::cat(vec![text, image], 1); // [b, s + n, w]
    let index = Tensor::<1, Int>::from_ints(gather.as_slice(), &device)
        .reshape([b, s, 1])
        .repeat_dim(2, width);
    let embeds = all.gather(1, index);
    let (hidden, _) = model.decode(embeds, positions(b, 0, s, &device), None, None);
    let logits = model.decoder.logits(hidden);
    if !logits.clone().is_finite().all().into_scalar::<bool>() {
        return Err(BackboneError::Invalid(
            "the logits hold NaN or infinite values: the checkpoint's weights are not all finite"
                .into(),
        ));
    }
    Ok(logits)
}

/// Loads `checkpoint_dir` and computes [`paligemma_logits`].
pub fn hf_logits(
    checkpoint_dir: &Path,
    pixel_values: Tensor<4>,
    input_ids: Tensor<2, Int>,
) -> Result<Tensor<3>> {
    let (model, config) = load_hf_paligemma(checkpoint_dir, &pixel_values.device())?;
    paligemma_logits(&model, &config, pixel_values, input_ids)
}
