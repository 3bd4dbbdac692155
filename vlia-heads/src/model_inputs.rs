//! From a collated [`Batch`] to model tensors: text through the tokenizer, gaze through
//! the intention head, embodiments to indices and their real dimensions.

use std::sync::Arc;

use burn::prelude::*;

use crate::config::ModelConfig;
use vlia_backbones::tokenizer::TextTokenizer;
use vlia_core::config::EmbodimentSpec;
use vlia_core::{Batch, Embodiment, GazePoint, IntentionHead, Registry, UNIFIED_DIM};

use crate::error::{HeadsError, Result};
use crate::vlia::{VliaInputs, VliaTargets};

/// Everything needed to turn batches into tensors for one model.
#[derive(Clone, Debug)]
pub struct InputBuilder {
    pub tokenizer: Arc<dyn TextTokenizer>,
    pub head: Arc<dyn IntentionHead>,
    /// Index = the embodiment id the model's embedding uses.
    pub embodiments: Vec<Arc<dyn Embodiment>>,
    /// Text positions (instructions are padded to this many tokens).
    pub text_len: usize,
    /// `model.intention_label_sigma_px`: > 0 gives soft intention targets.
    pub label_sigma_px: f32,
    /// The cameras after the gaze camera, in prefix order (`model.cameras`).
    pub views: Vec<String>,
}

impl InputBuilder {
    /// The builder a run needs: the intention head and text length of `model`, and the
    /// embodiments of `specs` (in that order: their index is the model's embodiment id)
    /// built from `registry`.
    pub fn new(
        model: &ModelConfig,
        specs: &[EmbodimentSpec],
        registry: &Registry,
        tokenizer: Arc<dyn TextTokenizer>,
    ) -> Result<Self> {
        let embodiments = specs
            .iter()
            .map(|spec| registry.build(&spec.name, spec.layout))
            .collect::<vlia_core::Result<Vec<_>>>()?;
        Ok(InputBuilder {
            tokenizer,
            head: crate::intention::intention_head(&model.intention_head),
            embodiments,
            text_len: crate::model_config::text_len(model.preset),
            label_sigma_px: model.intention_label_sigma_px as f32,
            views: model.views(),
        })
    }

    /// The id of embodiment `name`.
    pub fn embodiment_index(&self, name: &str) -> Result<usize> {
        self.embodiments
            .iter()
            .position(|e| e.name() == name)
            .ok_or_else(|| {
                let known: Vec<&str> = self.embodiments.iter().map(|e| e.name()).collect();
                HeadsError::Invalid(format!(
                    "the model knows embodiments [{}], not `{name}`",
                    known.join(", ")
                ))
            })
    }

    /// Text ids `[B, T]` and their validity.
    pub fn text(
        &self,
        instructions: &[String],
        device: &Device,
    ) -> Result<(Tensor<2, Int>, Vec<Vec<bool>>)> {
        let mut ids = Vec::with_capacity(instructions.len() * self.text_len);
        let mut valid = Vec::with_capacity(instructions.len());
        for text in instructions {
            let (row, ok) = self.tokenizer.encode_padded(text, self.text_len)?;
            ids.extend(row.into_iter().map(i64::from));
            valid.push(ok);
        }
        let b = instructions.len();
        Ok((
            Tensor::<1, Int>::from_ints(ids.as_slice(), device).reshape([b, self.text_len]),
            valid,
        ))
    }

    /// Embodiment ids `[B]` and real dimensions `[B, 48]`.
    pub fn embodiment_tensors(
        &self,
        names: &[String],
        device: &Device,
    ) -> Result<(Tensor<1, Int>, Tensor<2>)> {
        let mut ids = Vec::with_capacity(names.len());
        let mut dims = Vec::with_capacity(names.len() * UNIFIED_DIM);
        for name in names {
            let i = self.embodiment_index(name)?;
            ids.push(i as i64);
            dims.extend(self.embodiments[i].action_mask().as_weights());
        }
        let b = names.len();
        Ok((
            Tensor::<1, Int>::from_ints(ids.as_slice(), device),
            Tensor::<1>::from_floats(dims.as_slice(), device).reshape([b, UNIFIED_DIM]),
        ))
    }

    /// Model inputs of `batch` (whose states are already normalised).
    pub fn inputs(&self, batch: &Batch, device: &Device) -> Result<VliaInputs> {
        let b = batch.size;
        let (h, w) = (
            batch.image_size.height as usize,
            batch.image_size.width as usize,
        );
        let cameras = 1 + self.views.len();
        if batch.cameras != cameras {
            return Err(HeadsError::Invalid(format!(
                "the batch holds {} cameras per sample, the model takes {cameras} (the gaze camera and {:?}): collate it with the model's views",
                batch.cameras, self.views
            )));
        }
        let images = Tensor::<1>::from_floats(batch.images.as_slice(), device)
            .reshape([b, cameras, 3, h, w]);
        let image_present = batch
            .camera_present
            .chunks_exact(cameras)
            .map(<[bool]>::to_vec)
            .collect();
        let (text, text_valid) = self.text(&batch.instructions, device)?;
        let states =
            Tensor::<1>::from_floats(batch.states.as_slice(), device).reshape([b, UNIFIED_DIM]);
        let (embodiments, action_dims) = self.embodiment_tensors(&batch.embodiments, device)?;
        Ok(VliaInputs {
            images,
            image_present,
            text,
            text_valid,
            states,
            embodiments,
            action_dims,
        })
    }

    /// Training targets of `batch` (actions already normalised).
    pub fn targets(&self, batch: &Batch, device: &Device) -> Result<VliaTargets> {
        let (b, h) = (batch.size, batch.horizon);
        let actions =
            Tensor::<1>::from_floats(batch.actions.as_slice(), device).reshape([b, h, UNIFIED_DIM]);
        let action_mask = Tensor::<1>::from_floats(batch.action_loss_mask.as_slice(), device)
            .reshape([b, h, UNIFIED_DIM]);
        let k = self.head.tokens_per_intention();
        let mut intention = Vec::with_capacity(b);
        let mut gaze_valid = Vec::with_capacity(b);
        let given = batch
            .given_intention
            .iter()
            .map(|g| match g {
                Some(point) if k > 0 => self.head.encode(*point, batch.image_size).map(Some),
                _ => Ok(None),
            })
            .collect::<vlia_core::Result<Vec<_>>>()?;
        let soft = self.label_sigma_px > 0.0 && k > 0;
        let classes = self.head.num_classes();
        let mut soft_rows = Vec::with_capacity(if soft { b * k * classes } else { 0 });
        for i in 0..b {
            let valid = batch.gaze_mask[i] > 0.5 && k > 0;
            let gaze = GazePoint::new(batch.gaze[2 * i], batch.gaze[2 * i + 1]);
            let tokens = if valid {
                self.head.encode(gaze, batch.image_size)?
            } else {
                vec![0; k]
            };
            if soft {
                if valid {
                    let rows =
                        self.head
                            .soft_targets(gaze, batch.image_size, self.label_sigma_px)?;
                    soft_rows.extend(rows.into_iter().flatten());
                } else {
                    // Masked out of the loss; any distribution will do.
                    soft_rows.extend(std::iter::repeat_n(1.0 / classes as f32, k * classes));
                }
            }
            intention.push(tokens);
            gaze_valid.push(valid);
        }
        let intention_soft = soft.then(|| {
            Tensor::<1>::from_floats(soft_rows.as_slice(), device).reshape([b, k, classes])
        });
        Ok(VliaTargets {
            actions,
            action_mask,
            intention,
            intention_soft,
            gaze_valid,
            given,
        })
    }
}
