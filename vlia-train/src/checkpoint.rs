//! Checkpoints: one safetensors file per checkpoint holding the model, the EMA weights,
//! the AdamW moments, and in its metadata the step, the config, the normalisation
//! statistics and each parameter's id. Written atomically (temporary file, then rename),
//! so a crash never leaves a half-written checkpoint.
//!
//! Burn keys optimiser state by parameter id, and ids are random per process, so the
//! checkpoint records the id of every model parameter and loading hands the same ids back
//! to the fresh model: the restored optimiser state then finds its parameters.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::config::ExperimentConfig;
use burn::optim::{ModuleOptimizer, OptimizerRecord};
use burn::store::ModuleSnapshot;
use burn::store::burn_pack::{Reader, Scalar, Tensor as PackTensor, Writer};
use burn::tensor::{Bytes, DType};
use safetensors::{Dtype, SafeTensors, View};
use serde::{Deserialize, Serialize};
use vlia_core::normalization::DatasetStats;
use vlia_heads::vlia::Vlia;

use crate::Phase;
use crate::RunSetup;
use crate::error::{Result, RunError};

/// Tag of the format, checked on load.
const FORMAT: &str = "vlia-checkpoint-1";

/// What a checkpoint says about itself besides its tensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Steps completed (the next step to run).
    pub step: usize,
    /// The phase the next step belongs to (`None` when training is complete).
    pub phase: Option<Phase>,
    /// The run's seed: with `step` it fixes every later random draw (see `step_rng`).
    pub seed: u64,
    pub config: ExperimentConfig,
    pub stats: DatasetStats,
}

/// A loaded checkpoint.
#[derive(Debug)]
pub struct Checkpoint {
    pub meta: CheckpointMeta,
    pub model: Vlia,
    pub ema: Option<Vlia>,
    /// The optimiser state (absent at a phase boundary, where it restarts).
    pub optimizer: Option<OptimizerRecord>,
}

fn safetensors_dtype(dtype: DType) -> Result<Dtype> {
    Ok(match dtype {
        DType::F32 => Dtype::F32,
        DType::F64 => Dtype::F64,
        DType::I64 => Dtype::I64,
        DType::I32 => Dtype::I32,
        DType::U8 => Dtype::U8,
        other => {
            return Err(RunError::Invalid(format!(
                "checkpoints hold f32/f64/i64/i32/u8 tensors, not {other:?}"
            )));
        }
    })
}

fn burn_dtype(dtype: Dtype) -> Result<DType> {
    Ok(match dtype {
        Dtype::F32 => DType::F32,
        Dtype::F64 => DType::F64,
        Dtype::I64 => DType::I64,
        Dtype::I32 => DType::I32,
        Dtype::U8 => DType::U8,
        other => {
            return Err(RunError::Invalid(format!(
                "unexpected tensor type {other:?} in a checkpoint"
            )));
        }
    })
}

/// One tensor ready for safetensors.
struct Entry {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl View for &Entry {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> std::borrow::Cow<'_, [u8]> {
        std::borrow::Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// Adds `tensors` under `prefix.` and returns their parameter ids by name.
fn add_tensors(
    entries: &mut BTreeMap<String, Entry>,
    prefix: &str,
    tensors: Vec<PackTensor>,
) -> Result<BTreeMap<String, u64>> {
    let mut ids = BTreeMap::new();
    for tensor in tensors {
        let dtype = safetensors_dtype(tensor.dtype)?;
        let shape = tensor.shape.to_vec();
        let name = tensor.name.clone();
        if let Some(id) = tensor.param_id {
            ids.insert(name.clone(), id);
        }
        let bytes = tensor
            .into_bytes()
            .map_err(|e| RunError::Invalid(format!("reading tensor `{name}`: {e:?}")))?;
        entries.insert(
            format!("{prefix}.{name}"),
            Entry {
                dtype,
                shape,
                bytes: bytes.to_vec(),
            },
        );
    }
    Ok(ids)
}

fn json<T: Serialize>(value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(|e| RunError::Invalid(e.to_string()))
}

/// Writes a checkpoint atomically.
pub fn save(
    path: &Path,
    meta: &CheckpointMeta,
    model: &Vlia,
    ema: Option<&Vlia>,
    optimizer: Option<&ModuleOptimizer>,
) -> Result<()> {
    let mut entries = BTreeMap::new();
    let model_ids = add_tensors(&mut entries, "model", model.collect(None, None, false))?;
    if let Some(ema) = ema {
        add_tensors(&mut entries, "ema", ema.collect(None, None, false))?;
    }
    let mut metadata = std::collections::HashMap::new();
    metadata.insert("format".to_string(), FORMAT.to_string());
    metadata.insert("meta".to_string(), json(meta)?);
    metadata.insert("model_param_ids".to_string(), json(&model_ids)?);
    if let Some(optimizer) = optimizer {
        // Burn writes optimiser state as burnpack; its tensors go into the same file.
        let bytes = optimizer
            .to_record()
            .into_bytes()
            .map_err(|e| RunError::Invalid(format!("optimiser state: {e:?}")))?;
        let reader = Reader::from_bytes(bytes)
            .map_err(|e| RunError::Invalid(format!("optimiser state: {e:?}")))?;
        let scalars: BTreeMap<String, Scalar> = reader.scalars().clone();
        let paths: BTreeMap<String, String> = reader.metadata().clone();
        let tensors = reader
            .into_tensors()
            .map_err(|e| RunError::Invalid(format!("optimiser state: {e:?}")))?;
        let ids = add_tensors(&mut entries, "optim", tensors)?;
        metadata.insert("optim_param_ids".to_string(), json(&ids)?);
        metadata.insert("optim_scalars".to_string(), json(&scalars)?);
        metadata.insert("optim_paths".to_string(), json(&paths)?);
    }
    let bytes =
        safetensors::serialize(entries.iter().map(|(k, v)| (k.as_str(), v)), Some(metadata))
            .map_err(|e| RunError::file(path, format!("cannot serialise checkpoint: {e}")))?;
    vlia_core::io::atomic_write(path, &bytes)?;
    Ok(())
}

fn meta_field<'a>(
    metadata: &'a std::collections::HashMap<String, String>,
    key: &str,
    path: &Path,
) -> Result<&'a str> {
    metadata.get(key).map(String::as_str).ok_or_else(|| {
        RunError::file(
            path,
            format!("not a VLIA checkpoint: no `{key}` in its metadata"),
        )
    })
}

fn parse<T: serde::de::DeserializeOwned>(text: &str, what: &str, path: &Path) -> Result<T> {
    serde_json::from_str(text)
        .map_err(|e| RunError::file(path, format!("corrupt `{what}` metadata: {e}")))
}

/// Fails on a NaN or infinite value, naming the tensor and the first bad index.
fn check_finite(path: &Path, key: &str, view: &safetensors::tensor::TensorView<'_>) -> Result<()> {
    let bad = match view.dtype() {
        Dtype::F32 => view
            .data()
            .chunks_exact(4)
            .position(|b| !f32::from_le_bytes([b[0], b[1], b[2], b[3]]).is_finite()),
        Dtype::F64 => view
            .data()
            .chunks_exact(8)
            .position(|b| !f64::from_le_bytes(b.try_into().expect("8-byte chunk")).is_finite()),
        _ => None,
    };
    match bad {
        None => Ok(()),
        Some(index) => Err(RunError::file(
            path,
            format!(
                "the checkpoint's weights are not finite: tensor `{key}` holds a NaN or infinity at flat index {index} (the training diverged before it was written, or the file was altered)"
            ),
        )),
    }
}

/// Checks that every optimiser tensor belongs to a parameter of this model and has its
/// shape (AdamW's moments are parameter-shaped), and that the recorded ranks agree, so a
/// damaged or foreign record is refused with the parameter named instead of panicking
/// inside the optimiser.
fn check_optimizer_record(
    file: &SafeTensors<'_>,
    model_ids: &BTreeMap<String, u64>,
    optim_ids: &BTreeMap<String, u64>,
    scalars: &BTreeMap<String, Scalar>,
) -> std::result::Result<(), String> {
    let mut parameters = BTreeMap::new();
    for (name, id) in model_ids {
        let view = file
            .tensor(&format!("model.{name}"))
            .map_err(|_| format!("parameter id recorded for `{name}`, which has no tensor"))?;
        parameters.insert(*id, (name.as_str(), view.shape().to_vec()));
    }
    for (key, view) in file.tensors() {
        let Some(name) = key.strip_prefix("optim.") else {
            continue;
        };
        let id = optim_ids
            .get(name)
            .ok_or_else(|| format!("optimiser tensor `{name}` has no parameter id"))?;
        let (parameter, shape) = parameters.get(id).ok_or_else(|| {
            format!("optimiser tensor `{name}` belongs to no parameter of this model")
        })?;
        if view.shape() != shape.as_slice() {
            return Err(format!(
                "optimiser tensor `{name}` of parameter `{parameter}` has shape {:?}, the parameter {shape:?}",
                view.shape()
            ));
        }
        let rank = scalars.get(&format!("{id}.__rank"));
        if let Some(Scalar::UInt(rank)) = rank
            && *rank as usize != shape.len()
        {
            return Err(format!(
                "optimiser state of parameter `{parameter}` records rank {rank}, the parameter has {}",
                shape.len()
            ));
        }
    }
    Ok(())
}

/// The tensors under `prefix.` with the ids recorded for them.
fn tensors_under(
    file: &SafeTensors<'_>,
    prefix: &str,
    ids: &BTreeMap<String, u64>,
    path: &Path,
) -> Result<Vec<PackTensor>> {
    let mut out = Vec::new();
    let start = format!("{prefix}.");
    for (key, view) in file.tensors() {
        let Some(name) = key.strip_prefix(&start) else {
            continue;
        };
        check_finite(path, &key, &view)?;
        out.push(PackTensor::new(
            name.to_string(),
            burn_dtype(view.dtype())?,
            view.shape().to_vec(),
            ids.get(name).copied(),
            Bytes::from_bytes_vec(view.data().to_vec()),
        ));
    }
    Ok(out)
}

/// Applies `tensors` to `model`, failing on anything missing, unused or mis-shaped.
fn apply_all(model: &mut Vlia, tensors: Vec<PackTensor>, what: &str, path: &Path) -> Result<()> {
    let result = model.apply(tensors, None, None, false);
    if !result.missing.is_empty() || !result.unused.is_empty() || !result.errors.is_empty() {
        return Err(RunError::file(
            path,
            format!(
                "the {what} weights do not fit this model config (missing {:?}, unexpected {:?}, errors {:?}): was the checkpoint written with another [model] section?",
                result
                    .missing
                    .iter()
                    .map(|m| &m.0)
                    .take(5)
                    .collect::<Vec<_>>(),
                result.unused.iter().take(5).collect::<Vec<_>>(),
                result.errors.iter().take(3).collect::<Vec<_>>()
            ),
        ));
    }
    Ok(())
}

/// Reads only the metadata of a checkpoint (cheap: the header, not the tensors).
pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    let file = vlia_backbones::safetensors_checkpoint::SafetensorsCheckpoint::open_file(path)
        .map_err(|e| match e {
            vlia_backbones::BackboneError::BadFile { message, .. } => RunError::file(path, message),
            vlia_backbones::BackboneError::Io { source, .. } => RunError::file(path, source),
            other => RunError::file(path, other),
        })?;
    let metadata = file.header_metadata().clone();
    check_format(&metadata, path)?;
    parse(meta_field(&metadata, "meta", path)?, "meta", path)
}

fn check_format(metadata: &std::collections::HashMap<String, String>, path: &Path) -> Result<()> {
    let format = meta_field(metadata, "format", path)?;
    if format != FORMAT {
        return Err(RunError::file(
            path,
            format!("checkpoint format `{format}`, this build reads `{FORMAT}`"),
        ));
    }
    Ok(())
}

/// Loads a checkpoint into `fresh` (a model built from the checkpoint's config), and
/// `fresh_ema` when the checkpoint has EMA weights.
pub fn load(path: &Path, fresh: Vlia) -> Result<Checkpoint> {
    let bytes = std::fs::read(path).map_err(|e| RunError::file(path, e))?;
    let file = SafeTensors::deserialize(&bytes)
        .map_err(|e| RunError::file(path, format!("not a safetensors file: {e}")))?;
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| RunError::file(path, format!("not a safetensors file: {e}")))?;
    let metadata = header.metadata().clone().unwrap_or_default();
    check_format(&metadata, path)?;
    let meta: CheckpointMeta = parse(meta_field(&metadata, "meta", path)?, "meta", path)?;
    let model_ids: BTreeMap<String, u64> = parse(
        meta_field(&metadata, "model_param_ids", path)?,
        "model_param_ids",
        path,
    )?;
    let has_ema = file.names().iter().any(|n| n.starts_with("ema."));
    if let (Some(decay), false) = (meta.config.train.ema_decay, has_ema) {
        // Evaluating or resuming on the raw weights instead would change results silently.
        return Err(RunError::file(
            path,
            format!(
                "the run kept EMA weights (train.ema_decay = {decay}) but the file holds none: it is damaged or was stripped"
            ),
        ));
    }
    let mut ema = has_ema.then(|| fresh.clone());
    let mut model = fresh;
    apply_all(
        &mut model,
        tensors_under(&file, "model", &model_ids, path)?,
        "model",
        path,
    )?;
    if let Some(ema) = ema.as_mut() {
        // The EMA copy gets no ids of its own: it is never optimised.
        apply_all(
            ema,
            tensors_under(&file, "ema", &BTreeMap::new(), path)?,
            "EMA",
            path,
        )?;
    }
    let optimizer = match metadata.get("optim_param_ids") {
        None => None,
        Some(ids) => {
            let ids: BTreeMap<String, u64> = parse(ids, "optim_param_ids", path)?;
            let scalars: BTreeMap<String, Scalar> = parse(
                meta_field(&metadata, "optim_scalars", path)?,
                "optim_scalars",
                path,
            )?;
            let paths: BTreeMap<String, String> = parse(
                meta_field(&metadata, "optim_paths", path)?,
                "optim_paths",
                path,
            )?;
            check_optimizer_record(&file, &model_ids, &ids, &scalars).map_err(|problem| {
                RunError::file(
                    path,
                    format!("the optimiser state cannot be restored: {problem}"),
                )
            })?;
            let mut writer = Writer::new(tensors_under(&file, "optim", &ids, path)?);
            for (key, value) in &scalars {
                writer = writer.with_scalar(key, *value);
            }
            for (key, value) in &paths {
                writer = writer.with_metadata(key, value);
            }
            let packed = writer
                .into_bytes()
                .map_err(|e| RunError::file(path, format!("optimiser state: {e:?}")))?;
            Some(
                OptimizerRecord::from_bytes(packed)
                    .map_err(|e| RunError::file(path, format!("optimiser state: {e:?}")))?,
            )
        }
    };
    Ok(Checkpoint {
        meta,
        model,
        ema,
        optimizer,
    })
}

/// Loads `path` into a model `setup` builds, with the LoRA adapters the checkpoint was
/// trained with (its own `train.lora`, whatever the config at hand says).
pub fn load_for(
    path: &Path,
    setup: &RunSetup,
    device: &burn::prelude::Device,
) -> Result<Checkpoint> {
    let meta = read_meta(path)?;
    let fresh = setup.init_model(device)?;
    load(
        path,
        crate::lora::attach(fresh, meta.config.train.lora.as_ref()),
    )
}

/// The checkpoint file of step `step` in `dir`.
pub fn path_for(dir: &Path, step: usize) -> PathBuf {
    dir.join(format!("step_{step:07}.safetensors"))
}

/// The step of a checkpoint named by [`path_for`] (`None` for other names).
pub fn step_of_path(path: &Path) -> Option<usize> {
    path.file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix("step_"))
        .and_then(|n| n.strip_suffix(".safetensors"))
        .and_then(|n| n.parse::<usize>().ok())
}

/// The checkpoint with the highest step in `dir`, if any.
pub fn latest(dir: &Path) -> Result<Option<PathBuf>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(RunError::file(dir, e)),
    };
    let mut best: Option<(usize, PathBuf)> = None;
    for entry in entries {
        let path = entry.map_err(|e| RunError::file(dir, e))?.path();
        if let Some(step) = step_of_path(&path)
            && best.as_ref().is_none_or(|(s, _)| step > *s)
        {
            best = Some((step, path));
        }
    }
    Ok(best.map(|(_, p)| p))
}
