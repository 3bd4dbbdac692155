//! Loading Hugging Face PaliGemma safetensors checkpoints into the Burn modules.
//!
//! Three key layouts are accepted (see REFERENCE.md 5): Google's published names
//! (`vision_tower.vision_model.*`, `language_model.model.*`), the names transformers 5.x
//! writes (`vision_tower.embeddings.*`, ...) and its in-memory names (`model.*`,
//! `lm_head.weight`), from one file or from shards (see [`crate::safetensors_checkpoint`]).
//! All are reduced to one canonical form first. Every problem is
//! collected, so one error lists all missing, unexpected and mis-shaped keys.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use burn::module::Param;
use burn::prelude::*;
use vlia_core::config_diff::differences;

use crate::error::{BackboneError, Result};
use crate::gemma::{Gemma, GemmaAttention, GemmaMlp};
use crate::hf_config::{HfPaliGemmaConfig, read_hf_config};
use crate::paligemma::{PaliGemma, PaliGemmaConfig};
use crate::rms_norm::GemmaRmsNorm;
use crate::safetensors_checkpoint::SafetensorsCheckpoint;
use crate::siglip::Siglip;

/// The canonical name of a checkpoint key: without `model.`, `vision_model.` or the
/// language model's inner `model.`.
pub fn canonical_key(key: &str) -> String {
    let k = key.strip_prefix("model.").unwrap_or(key);
    let k = k.replacen("vision_tower.vision_model.", "vision_tower.", 1);
    let k = k.replacen("language_model.model.", "language_model.", 1);
    if k == "language_model.lm_head.weight" {
        "lm_head.weight".to_string()
    } else {
        k
    }
}

/// The tensors of a checkpoint under the names a loader asks for, each handed out once,
/// with every problem recorded and reported together by [`WeightSource::finish`].
pub struct WeightSource {
    checkpoint: SafetensorsCheckpoint,
    /// Loader name -> the name in the checkpoint.
    names: BTreeMap<String, String>,
    /// Checkpoint names the renaming left out on purpose.
    skipped: Vec<String>,
    used: BTreeSet<String>,
    missing: Vec<String>,
    mis_shaped: Vec<(String, Vec<usize>, Vec<usize>)>,
    /// The first read that failed (the load stops with it).
    read_error: Option<BackboneError>,
    device: Device,
}

/// The embedding PaliGemma ties its `lm_head` to.
const EMBED: &str = "language_model.embed_tokens.weight";
const LM_HEAD: &str = "lm_head.weight";

impl WeightSource {
    /// The tensors of `checkpoint` under Hugging Face PaliGemma's canonical names.
    pub fn paligemma(checkpoint: SafetensorsCheckpoint, device: &Device) -> Result<Self> {
        Self::renamed(checkpoint, device, |key| Some(canonical_key(key)))
    }

    /// The tensors of `checkpoint` under `rename(key)`; keys it maps to `None` are left
    /// out on purpose (listed by [`WeightSource::skipped`], not reported as unexpected).
    pub fn renamed(
        checkpoint: SafetensorsCheckpoint,
        device: &Device,
        rename: impl Fn(&str) -> Option<String>,
    ) -> Result<Self> {
        let mut names = BTreeMap::new();
        let mut skipped = Vec::new();
        for key in checkpoint.names() {
            let Some(name) = rename(key) else {
                skipped.push(key.to_string());
                continue;
            };
            if let Some(previous) = names.insert(name, key.to_string()) {
                return Err(BackboneError::BadFile {
                    path: checkpoint.path().to_path_buf(),
                    message: format!("keys `{previous}` and `{key}` name the same weight"),
                });
            }
        }
        // A tied embedding may be stored under its lm_head alone (safetensors'
        // save_model keeps one name of shared tensors, as LeRobot's checkpoints show).
        if !names.contains_key(EMBED)
            && let Some(head) = names.get(LM_HEAD).cloned()
        {
            names.insert(EMBED.to_string(), head);
        }
        Ok(WeightSource {
            checkpoint,
            names,
            skipped,
            used: BTreeSet::new(),
            missing: Vec::new(),
            mis_shaped: Vec::new(),
            read_error: None,
            device: device.clone(),
        })
    }

    /// The checkpoint's keys that were left out on purpose.
    pub fn skipped(&self) -> &[String] {
        &self.skipped
    }

    /// The tensor `name` with the PyTorch shape `shape`, or `None` (recorded) if absent or
    /// mis-shaped.
    pub fn take<const D: usize>(&mut self, name: &str, shape: [usize; D]) -> Option<Tensor<D>> {
        let Some(original) = self.names.get(name).cloned() else {
            self.missing.push(name.to_string());
            return None;
        };
        self.used.insert(name.to_string());
        let stored = self.checkpoint.shape(&original).unwrap_or_default();
        if stored != shape {
            self.mis_shaped
                .push((original, shape.to_vec(), stored.to_vec()));
            return None;
        }
        if self.read_error.is_some() {
            return None;
        }
        match self.checkpoint.read_f32(&original)? {
            Ok(data) => {
                // A NaN weight would only show as a NaN loss many steps later.
                let bad = data
                    .as_slice::<f32>()
                    .ok()
                    .and_then(|v| v.iter().position(|x| !x.is_finite()));
                if let Some(i) = bad {
                    self.read_error = Some(BackboneError::BadFile {
                        path: self.checkpoint.path().to_path_buf(),
                        message: format!(
                            "`{original}` holds a NaN or infinite value (element {i}): the checkpoint is damaged"
                        ),
                    });
                    return None;
                }
                Some(Tensor::<D>::from_data(data, &self.device))
            }
            Err(e) => {
                self.read_error = Some(e);
                None
            }
        }
    }

    /// Sets `param` from `name` (PyTorch shape of the current parameter). The shape is
    /// read without initialising the parameter: a model built for loading never fills
    /// its weights with random values first.
    pub fn set<const D: usize>(&mut self, param: &mut Param<Tensor<D>>, name: &str) {
        let shape = param.lazy_shape().dims::<D>();
        if let Some(t) = self.take(name, shape) {
            *param = Param::from_tensor(t);
        }
    }

    /// A Linear's weight (stored `[out, in]` by PyTorch, `[in, out]` by Burn) and bias.
    pub fn linear(&mut self, linear: &mut burn::nn::Linear, prefix: &str) {
        let [d_in, d_out] = linear.weight.lazy_shape().dims::<2>();
        if let Some(w) = self.take(&format!("{prefix}.weight"), [d_out, d_in]) {
            linear.weight = Param::from_tensor(w.transpose());
        }
        if let Some(bias) = linear.bias.as_mut() {
            self.set(bias, &format!("{prefix}.bias"));
        }
    }

    pub fn layer_norm(&mut self, norm: &mut burn::nn::LayerNorm, prefix: &str) {
        self.set(&mut norm.gamma, &format!("{prefix}.weight"));
        if let Some(beta) = norm.beta.as_mut() {
            self.set(beta, &format!("{prefix}.bias"));
        }
    }

    /// Fails with every missing, unexpected and mis-shaped key, or the first read error.
    pub fn finish(self) -> Result<()> {
        if let Some(e) = self.read_error {
            return Err(e);
        }
        // A tied lm_head may be stored or not; it is never a separate weight here.
        let unexpected: Vec<String> = self
            .names
            .iter()
            .filter(|(name, _)| !self.used.contains(*name) && name.as_str() != LM_HEAD)
            .map(|(_, original)| original.clone())
            .collect();
        if self.missing.is_empty() && unexpected.is_empty() && self.mis_shaped.is_empty() {
            return Ok(());
        }
        Err(BackboneError::WeightMismatch {
            path: self.checkpoint.path().to_path_buf(),
            missing: self.missing,
            unexpected,
            mis_shaped: self.mis_shaped,
        })
    }
}

fn load_vision(w: &mut WeightSource, v: &mut Siglip) {
    w.set(
        &mut v.patch_embedding.weight,
        "vision_tower.embeddings.patch_embedding.weight",
    );
    if let Some(bias) = v.patch_embedding.bias.as_mut() {
        w.set(bias, "vision_tower.embeddings.patch_embedding.bias");
    }
    w.set(
        &mut v.position_embedding,
        "vision_tower.embeddings.position_embedding.weight",
    );
    for (i, layer) in v.layers.iter_mut().enumerate() {
        let p = format!("vision_tower.encoder.layers.{i}");
        w.layer_norm(&mut layer.layer_norm1, &format!("{p}.layer_norm1"));
        w.linear(&mut layer.q_proj, &format!("{p}.self_attn.q_proj"));
        w.linear(&mut layer.k_proj, &format!("{p}.self_attn.k_proj"));
        w.linear(&mut layer.v_proj, &format!("{p}.self_attn.v_proj"));
        w.linear(&mut layer.out_proj, &format!("{p}.self_attn.out_proj"));
        w.layer_norm(&mut layer.layer_norm2, &format!("{p}.layer_norm2"));
        w.linear(&mut layer.fc1, &format!("{p}.mlp.fc1"));
        w.linear(&mut layer.fc2, &format!("{p}.mlp.fc2"));
    }
    w.layer_norm(&mut v.post_layernorm, "vision_tower.post_layernorm");
}

fn load_decoder(w: &mut WeightSource, d: &mut Gemma) {
    w.set(&mut d.embed_tokens.weight, EMBED);
    for (i, layer) in d.layers.iter_mut().enumerate() {
        w.gemma_block(
            GemmaBlock {
                input_layernorm: &mut layer.input_layernorm,
                attention: &mut layer.attention,
                post_attention_layernorm: &mut layer.post_attention_layernorm,
                mlp: &mut layer.mlp,
            },
            &format!("language_model.layers.{i}"),
        );
    }
    w.set(&mut d.norm.weight, "language_model.norm.weight");
}

/// The parts of one Gemma block (the decoder's, or an action expert's of the same shape).
pub struct GemmaBlock<'a> {
    pub input_layernorm: &'a mut GemmaRmsNorm,
    pub attention: &'a mut GemmaAttention,
    pub post_attention_layernorm: &'a mut GemmaRmsNorm,
    pub mlp: &'a mut GemmaMlp,
}

impl WeightSource {
    /// A Gemma block stored as Hugging Face names it under `prefix`
    /// (`input_layernorm`, `self_attn.{q,k,v,o}_proj`, `post_attention_layernorm`,
    /// `mlp.{gate,up,down}_proj`).
    pub fn gemma_block(&mut self, block: GemmaBlock<'_>, prefix: &str) {
        let p = prefix;
        self.set(
            &mut block.input_layernorm.weight,
            &format!("{p}.input_layernorm.weight"),
        );
        let attention = block.attention;
        for (linear, name) in [
            (&mut attention.q_proj, "q_proj"),
            (&mut attention.k_proj, "k_proj"),
            (&mut attention.v_proj, "v_proj"),
            (&mut attention.o_proj, "o_proj"),
        ] {
            self.linear(linear, &format!("{p}.self_attn.{name}"));
        }
        self.set(
            &mut block.post_attention_layernorm.weight,
            &format!("{p}.post_attention_layernorm.weight"),
        );
        let mlp = block.mlp;
        for (linear, name) in [
            (&mut mlp.gate_proj, "gate_proj"),
            (&mut mlp.up_proj, "up_proj"),
            (&mut mlp.down_proj, "down_proj"),
        ] {
            self.linear(linear, &format!("{p}.mlp.{name}"));
        }
    }

    /// Every weight of the PaliGemma `model` (vision tower, projector, decoder).
    pub fn load_paligemma(&mut self, model: &mut PaliGemma) {
        load_vision(self, &mut model.vision);
        self.linear(&mut model.projector, "multi_modal_projector.linear");
        load_decoder(self, &mut model.decoder);
    }
}

/// Sets every weight of `model` (built with the checkpoint's sizes) from `checkpoint`.
/// All problems are reported together: missing, unexpected and mis-shaped keys.
pub fn load_paligemma_into(
    mut model: PaliGemma,
    checkpoint: SafetensorsCheckpoint,
    device: &Device,
) -> Result<PaliGemma> {
    let mut weights = WeightSource::paligemma(checkpoint, device)?;
    weights.load_paligemma(&mut model);
    weights.finish()?;
    Ok(model)
}

/// Loads `checkpoint` with the architecture of `config`.
pub fn load_paligemma_weights(
    checkpoint: SafetensorsCheckpoint,
    config: &HfPaliGemmaConfig,
    device: &Device,
) -> Result<PaliGemma> {
    // The freshly built model's weights are lazy: the ones loaded are never initialised.
    load_paligemma_into(config.model.init(device), checkpoint, device)
}

/// Loads the Hugging Face PaliGemma folder `dir` into `model`, which was built with
/// `sizes` (as VLIA builds its VLM). The folder's `config.json` must describe the same
/// sizes: each difference is named, rather than hundreds of mis-shaped weights.
pub fn load_hf_paligemma_into(
    model: PaliGemma,
    sizes: &PaliGemmaConfig,
    dir: &Path,
    device: &Device,
) -> Result<PaliGemma> {
    load_paligemma_into(model, open_hf_paligemma_for(sizes, dir)?, device)
}

/// Opens the Hugging Face PaliGemma folder `dir` for a model of `sizes`: its
/// `config.json` must describe those sizes and its weight files' headers must read. Cheap
/// (no tensor is read), so a run can check its starting point before any work.
pub fn open_hf_paligemma_for(sizes: &PaliGemmaConfig, dir: &Path) -> Result<SafetensorsCheckpoint> {
    let config_path = dir.join("config.json");
    let config = read_hf_config(&config_path)?;
    let differences = differences(&config.model, sizes);
    if !differences.is_empty() {
        let listed: Vec<String> = differences.iter().map(ToString::to_string).collect();
        return Err(BackboneError::BadFile {
            path: config_path,
            message: format!(
                "this checkpoint's VLM has other sizes than the model (checkpoint vs model): {}; choose model.preset and [model.size] (and the image size and tokenizer) to match it",
                listed.join(", ")
            ),
        });
    }
    SafetensorsCheckpoint::open_dir(dir)
}

/// Loads a checkpoint folder as Hugging Face writes it: `config.json` with
/// `model.safetensors`, or with `model.safetensors.index.json` and its shards. f16 and
/// bf16 weights are converted to f32.
pub fn load_hf_paligemma(dir: &Path, device: &Device) -> Result<(PaliGemma, HfPaliGemmaConfig)> {
    let config = read_hf_config(&dir.join("config.json"))?;
    let checkpoint = SafetensorsCheckpoint::open_dir(dir)?;
    let model = load_paligemma_weights(checkpoint, &config, device)?;
    Ok((model, config))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_three_key_layouts_reduce_to_one_name() {
        for key in [
            "vision_tower.vision_model.encoder.layers.3.mlp.fc1.weight",
            "vision_tower.encoder.layers.3.mlp.fc1.weight",
            "model.vision_tower.encoder.layers.3.mlp.fc1.weight",
        ] {
            assert_eq!(
                canonical_key(key),
                "vision_tower.encoder.layers.3.mlp.fc1.weight"
            );
        }
        for key in [
            "language_model.model.layers.0.mlp.up_proj.weight",
            "model.language_model.layers.0.mlp.up_proj.weight",
        ] {
            assert_eq!(
                canonical_key(key),
                "language_model.layers.0.mlp.up_proj.weight"
            );
        }
        assert_eq!(
            canonical_key("model.multi_modal_projector.linear.bias"),
            "multi_modal_projector.linear.bias"
        );
        assert_eq!(
            canonical_key("language_model.lm_head.weight"),
            "lm_head.weight"
        );
    }
}
