//! `vlia hf-logits`: language-model logits of a HF PaliGemma checkpoint computed by
//! VLIA, for checking a conversion against transformers.

use std::collections::HashMap;
use std::path::Path;

use burn::prelude::*;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use vlia_backbones::hf_import::load_hf_paligemma;
use vlia_backbones::hf_logits::paligemma_logits;
use vlia_core::DeviceChoice;
use vlia_core::io::atomic_write;

pub fn run(
    checkpoint: &Path,
    inputs: &Path,
    out: &Path,
    device: DeviceChoice,
) -> Result<(), String> {
    let device = device.device().map_err(|e| e.to_string())?;
    let bytes = std::fs::read(inputs).map_err(|e| format!("{}: {e}", inputs.display()))?;
    let file = SafeTensors::deserialize(&bytes)
        .map_err(|e| format!("{}: not a safetensors file: {e}", inputs.display()))?;
    let get = |name: &str, dtype: Dtype, rank: usize| -> Result<TensorView<'_>, String> {
        let t = file
            .tensor(name)
            .map_err(|_| format!("{}: no tensor `{name}`", inputs.display()))?;
        if t.dtype() != dtype || t.shape().len() != rank {
            return Err(format!(
                "{}: `{name}` must be {dtype:?} with {rank} dimensions, got {:?} {:?}",
                inputs.display(),
                t.dtype(),
                t.shape()
            ));
        }
        Ok(t)
    };
    let pixels = get("pixel_values", Dtype::F32, 4)?;
    let ids = get("input_ids", Dtype::I64, 2)?;
    let pixel_values: Tensor<4> = Tensor::from_data(
        TensorData::from_bytes_vec(
            pixels.data().to_vec(),
            pixels.shape().to_vec(),
            burn::tensor::DType::F32,
        ),
        &device,
    );
    let input_ids: Tensor<2, Int> = Tensor::from_data(
        TensorData::from_bytes_vec(
            ids.data().to_vec(),
            ids.shape().to_vec(),
            burn::tensor::DType::I64,
        ),
        &device,
    );
    // Loading and the forward pass are timed apart: at real size (3B) both take a while.
    let started = std::time::Instant::now();
    let (model, config) = load_hf_paligemma(checkpoint, &device).map_err(|e| e.to_string())?;
    let loaded = started.elapsed().as_secs_f64();
    let started = std::time::Instant::now();
    let logits = paligemma_logits(&model, config.image_token_index, pixel_values, input_ids)
        .map_err(|e| e.to_string())?;
    let shape = logits.dims().to_vec();
    let values: Vec<f32> = logits
        .into_data()
        .convert::<f32>()
        .try_to_vec()
        .map_err(|e| format!("{e:?}"))?;
    println!(
        "loaded {} parameters in {loaded:.1} s; logits in {:.1} s",
        model.num_params(),
        started.elapsed().as_secs_f64()
    );
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let view = TensorView::new(Dtype::F32, shape.clone(), &raw).map_err(|e| e.to_string())?;
    let bytes = safetensors::serialize(
        [("logits", view)],
        Some(HashMap::from([(
            "producer".to_string(),
            "vlia hf-logits".to_string(),
        )])),
    )
    .map_err(|e| e.to_string())?;
    atomic_write(out, &bytes).map_err(|e| e.to_string())?;
    println!("logits {shape:?} written to {}", out.display());
    Ok(())
}
