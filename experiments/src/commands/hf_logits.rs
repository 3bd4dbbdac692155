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
use vlia_core::output_path::check_output_file;

/// The reference logits `vlia hf-logits --expect` compares with, and how closely.
pub struct Expected<'a> {
    pub path: &'a Path,
    pub tolerance: f32,
}

pub fn run(
    checkpoint: &Path,
    inputs: &Path,
    out: &Path,
    force: bool,
    device: DeviceChoice,
    expected: Option<Expected>,
) -> Result<(), String> {
    let mut reads = vec![checkpoint, inputs];
    reads.extend(expected.as_ref().map(|e| e.path));
    check_output_file(out, "--out", &reads, force).map_err(|e| e.to_string())?;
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
    let logits =
        paligemma_logits(&model, &config, pixel_values, input_ids).map_err(|e| e.to_string())?;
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
    match expected {
        Some(expected) => compare(&shape, &values, &expected),
        None => Ok(()),
    }
}

/// The largest absolute difference between `values` and the `logits` of
/// `expected.path`, printed; an error past the tolerance or for another shape.
fn compare(shape: &[usize], values: &[f32], expected: &Expected) -> Result<(), String> {
    let path = expected.path.display();
    let bytes = std::fs::read(expected.path).map_err(|e| format!("{path}: {e}"))?;
    let file = SafeTensors::deserialize(&bytes)
        .map_err(|e| format!("{path}: not a safetensors file: {e}"))?;
    let reference = file
        .tensor("logits")
        .map_err(|_| format!("{path}: no tensor `logits`"))?;
    if reference.dtype() != Dtype::F32 || reference.shape() != shape {
        return Err(format!(
            "{path}: `logits` is {:?} {:?}, but these logits are F32 {shape:?}",
            reference.dtype(),
            reference.shape()
        ));
    }
    let reference = reference
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
    // NaN anywhere counts as an infinite difference.
    let worst = values
        .iter()
        .zip(reference)
        .map(|(a, b)| {
            if (a - b).is_nan() {
                f32::INFINITY
            } else {
                (a - b).abs()
            }
        })
        .fold(0.0f32, f32::max);
    println!(
        "max |difference| to {path}: {worst:.3e} (tolerance {:.1e})",
        expected.tolerance
    );
    if worst <= expected.tolerance {
        Ok(())
    } else {
        Err(format!(
            "the logits differ from {path} by up to {worst:.3e}, more than the tolerance {:.1e}",
            expected.tolerance
        ))
    }
}
