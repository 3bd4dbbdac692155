//! Samples on disk: one safetensors file per dataset, so that a generated (or converted)
//! dataset can be written once and read back by any tool that reads safetensors.
//!
//! Tensors: `images` u8 `[N, H, W, 3]`, `states` f32 `[N, 48]`, `actions` f32
//! `[N, T, 48]`, `action_mask` u8 `[N, 48]`, `hand_masks` u8 `[N, T, 2]`,
//! `action_is_pad` u8 `[N, T]`, `gaze` f32 `[N, 2]`, `gaze_valid` u8 `[N]`. Metadata:
//! `instructions` and `embodiments` as JSON arrays, `format` = `vlia-samples-v2`.
//!
//! `vlia-samples-v1` files (before padding flags) are read with no step padded: the way
//! every model of their time trained on them.

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::action_layout::{ActionMask, HandMask, UNIFIED_DIM, UnifiedVector};
use crate::error::{CoreError, Result};
use crate::gaze::{GazeLabel, GazePoint, ImageSize};
use crate::image::Image;
use crate::io::atomic_write;
use crate::sample::Sample;

const FORMAT: &str = "vlia-samples-v2";
/// The format before `action_is_pad`.
const FORMAT_V1: &str = "vlia-samples-v1";

fn f32_bytes(values: impl Iterator<Item = f32>) -> Vec<u8> {
    values.flat_map(f32::to_le_bytes).collect()
}

/// Writes samples (all with one image size and horizon) to `path`, atomically.
pub fn write_samples(path: &Path, samples: &[Sample]) -> Result<()> {
    let Some(first) = samples.first() else {
        return Err(CoreError::invalid(format!(
            "{}: refusing to write an empty dataset",
            path.display()
        )));
    };
    let size = first.image.size();
    let horizon = first.horizon();
    for (i, s) in samples.iter().enumerate() {
        s.validate()
            .map_err(|e| CoreError::invalid(format!("sample {i}: {e}")))?;
        if let Some(name) = s.views.keys().next() {
            return Err(CoreError::invalid(format!(
                "sample {i} has camera `{name}`: this format holds one camera per sample (write a LeRobot dataset to keep several)"
            )));
        }
        if s.image.size() != size || s.horizon() != horizon {
            return Err(CoreError::invalid(format!(
                "sample {i} differs in image size or horizon from sample 0"
            )));
        }
    }
    let n = samples.len();
    let (h, w) = (size.height as usize, size.width as usize);
    let images: Vec<u8> = samples
        .iter()
        .flat_map(|s| s.image.data().iter().copied())
        .collect();
    let states = f32_bytes(samples.iter().flat_map(|s| s.state));
    let actions = f32_bytes(
        samples
            .iter()
            .flat_map(|s| s.actions.iter().flat_map(|a| *a)),
    );
    let mask: Vec<u8> = samples
        .iter()
        .flat_map(|s| s.action_mask.0.map(u8::from))
        .collect();
    let hands: Vec<u8> = samples
        .iter()
        .flat_map(|s| {
            s.hand_masks
                .iter()
                .flat_map(|m| [u8::from(m.left), u8::from(m.right)])
        })
        .collect();
    let gaze = f32_bytes(
        samples
            .iter()
            .flat_map(|s| [s.gaze.point.x, s.gaze.point.y]),
    );
    let gaze_valid: Vec<u8> = samples.iter().map(|s| u8::from(s.gaze.valid)).collect();
    let padding: Vec<u8> = samples
        .iter()
        .flat_map(|s| s.action_is_pad.iter().map(|&p| u8::from(p)))
        .collect();

    fn view<'a>(
        path: &Path,
        dtype: Dtype,
        shape: Vec<usize>,
        data: &'a [u8],
    ) -> Result<TensorView<'a>> {
        TensorView::new(dtype, shape, data)
            .map_err(|e| CoreError::invalid(format!("{}: {e}", path.display())))
    }
    let tensors = vec![
        ("images", view(path, Dtype::U8, vec![n, h, w, 3], &images)?),
        (
            "states",
            view(path, Dtype::F32, vec![n, UNIFIED_DIM], &states)?,
        ),
        (
            "actions",
            view(path, Dtype::F32, vec![n, horizon, UNIFIED_DIM], &actions)?,
        ),
        (
            "action_mask",
            view(path, Dtype::U8, vec![n, UNIFIED_DIM], &mask)?,
        ),
        (
            "hand_masks",
            view(path, Dtype::U8, vec![n, horizon, 2], &hands)?,
        ),
        (
            "action_is_pad",
            view(path, Dtype::U8, vec![n, horizon], &padding)?,
        ),
        ("gaze", view(path, Dtype::F32, vec![n, 2], &gaze)?),
        ("gaze_valid", view(path, Dtype::U8, vec![n], &gaze_valid)?),
    ];
    let json = |v: Vec<&String>| serde_json::to_string(&v).unwrap_or_default();
    let metadata = HashMap::from([
        ("format".to_string(), FORMAT.to_string()),
        (
            "instructions".to_string(),
            json(samples.iter().map(|s| &s.instruction).collect()),
        ),
        (
            "embodiments".to_string(),
            json(samples.iter().map(|s| &s.embodiment).collect()),
        ),
    ]);
    let bytes = safetensors::serialize(tensors, Some(metadata))
        .map_err(|e| CoreError::invalid(format!("{}: {e}", path.display())))?;
    atomic_write(path, &bytes)
}

/// Reads samples written by [`write_samples`], checking every shape.
pub fn read_samples(path: &Path) -> Result<Vec<Sample>> {
    let bad = |what: String| CoreError::invalid(format!("{}: {what}", path.display()));
    let bytes = std::fs::read(path).map_err(|source| CoreError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| bad(format!("not a safetensors file: {e}")))?;
    let meta = header.metadata().clone().unwrap_or_default();
    let has_padding = match meta.get("format").map(String::as_str) {
        Some(FORMAT) => true,
        Some(FORMAT_V1) => false,
        _ => {
            return Err(bad(format!(
                "not a VLIA sample file (metadata `format` is neither `{FORMAT}` nor `{FORMAT_V1}`)"
            )));
        }
    };
    let strings = |key: &str| -> Result<Vec<String>> {
        serde_json::from_str(meta.get(key).map_or("", String::as_str))
            .map_err(|e| bad(format!("metadata `{key}`: {e}")))
    };
    let (instructions, embodiments) = (strings("instructions")?, strings("embodiments")?);
    let tensors = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
    let get = |name: &str, dtype: Dtype| -> Result<TensorView<'_>> {
        let t = tensors
            .tensor(name)
            .map_err(|_| bad(format!("missing tensor `{name}`")))?;
        if t.dtype() != dtype {
            return Err(bad(format!(
                "tensor `{name}` is {:?}, expected {dtype:?}",
                t.dtype()
            )));
        }
        Ok(t)
    };
    let images = get("images", Dtype::U8)?;
    let [n, h, w, 3] = images.shape()[..] else {
        return Err(bad(format!(
            "`images` has shape {:?}, expected [N, H, W, 3]",
            images.shape()
        )));
    };
    let actions = get("actions", Dtype::F32)?;
    let horizon = actions.shape().get(1).copied().unwrap_or(0);
    let expect = |t: &TensorView, shape: &[usize], name: &str| -> Result<()> {
        if t.shape() != shape {
            return Err(bad(format!(
                "`{name}` has shape {:?}, expected {shape:?}",
                t.shape()
            )));
        }
        Ok(())
    };
    let states = get("states", Dtype::F32)?;
    let mask = get("action_mask", Dtype::U8)?;
    let hands = get("hand_masks", Dtype::U8)?;
    let gaze = get("gaze", Dtype::F32)?;
    let gaze_valid = get("gaze_valid", Dtype::U8)?;
    expect(&states, &[n, UNIFIED_DIM], "states")?;
    expect(&actions, &[n, horizon, UNIFIED_DIM], "actions")?;
    expect(&mask, &[n, UNIFIED_DIM], "action_mask")?;
    expect(&hands, &[n, horizon, 2], "hand_masks")?;
    expect(&gaze, &[n, 2], "gaze")?;
    expect(&gaze_valid, &[n], "gaze_valid")?;
    let padding = if has_padding {
        let padding = get("action_is_pad", Dtype::U8)?;
        expect(&padding, &[n, horizon], "action_is_pad")?;
        padding.data().iter().map(|&b| b != 0).collect()
    } else {
        vec![false; n * horizon]
    };
    if instructions.len() != n || embodiments.len() != n {
        return Err(bad(format!(
            "{n} samples but {} instructions and {} embodiments",
            instructions.len(),
            embodiments.len()
        )));
    }
    let floats = |t: &TensorView| -> Vec<f32> {
        t.data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let (states, actions, gaze) = (floats(&states), floats(&actions), floats(&gaze));
    let size = ImageSize::new(w as u32, h as u32)?;
    let image_len = h * w * 3;
    let unified = |v: &[f32]| -> UnifiedVector {
        let mut u = [0.0; UNIFIED_DIM];
        u.copy_from_slice(v);
        u
    };
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut action_mask = [false; UNIFIED_DIM];
        for (m, &b) in action_mask
            .iter_mut()
            .zip(&mask.data()[i * UNIFIED_DIM..(i + 1) * UNIFIED_DIM])
        {
            *m = b != 0;
        }
        let sample = Sample {
            image: Image::new(
                size,
                images.data()[i * image_len..(i + 1) * image_len].to_vec(),
            )?,
            views: Default::default(),
            instruction: instructions[i].clone(),
            embodiment: embodiments[i].clone(),
            state: unified(&states[i * UNIFIED_DIM..(i + 1) * UNIFIED_DIM]),
            actions: (0..horizon)
                .map(|k| {
                    unified(
                        &actions
                            [(i * horizon + k) * UNIFIED_DIM..(i * horizon + k + 1) * UNIFIED_DIM],
                    )
                })
                .collect(),
            action_mask: ActionMask(action_mask),
            hand_masks: (0..horizon)
                .map(|k| {
                    let j = 2 * (i * horizon + k);
                    HandMask {
                        left: hands.data()[j] != 0,
                        right: hands.data()[j + 1] != 0,
                    }
                })
                .collect(),
            action_is_pad: padding[i * horizon..(i + 1) * horizon].to_vec(),
            gaze: GazeLabel {
                point: GazePoint::new(gaze[2 * i], gaze[2 * i + 1]),
                valid: gaze_valid.data()[i] != 0,
            },
        };
        sample
            .validate()
            .map_err(|e| bad(format!("sample {i}: {e}")))?;
        out.push(sample);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(i: usize) -> Sample {
        let size = ImageSize::new(3, 2).unwrap();
        Sample {
            image: Image::new(size, (0..18).map(|b| (b * 7 + i) as u8).collect()).unwrap(),
            views: Default::default(),
            instruction: format!("put the red cube on the plate {i}"),
            embodiment: if i.is_multiple_of(2) {
                "human_hands".into()
            } else {
                "aloha".into()
            },
            state: std::array::from_fn(|d| (d + i) as f32 * 0.1),
            actions: (0..4)
                .map(|k| std::array::from_fn(|d| (d * k + i) as f32 - 3.5))
                .collect(),
            action_mask: ActionMask::first(14 + i).unwrap(),
            hand_masks: vec![
                HandMask {
                    left: i.is_multiple_of(2),
                    right: true
                };
                4
            ],
            action_is_pad: (0..4).map(|k| k + i >= 4).collect(),
            gaze: if i == 0 {
                GazeLabel::valid(GazePoint::new(1.25, 0.5))
            } else {
                GazeLabel::MISSING
            },
        }
    }

    #[test]
    fn samples_round_trip_through_a_file() {
        let dir = std::env::temp_dir().join(format!("vlia-store-{}", std::process::id()));
        let path = dir.join("samples.safetensors");
        let samples: Vec<Sample> = (0..3).map(sample).collect();
        write_samples(&path, &samples).unwrap();
        assert_eq!(read_samples(&path).unwrap(), samples);
        // Garbage and foreign files are clear errors.
        std::fs::write(&path, b"not safetensors").unwrap();
        assert!(
            read_samples(&path)
                .unwrap_err()
                .to_string()
                .contains("not a safetensors file")
        );
        let foreign = safetensors::serialize(Vec::<(&str, TensorView)>::new(), None).unwrap();
        std::fs::write(&path, foreign).unwrap();
        assert!(
            read_samples(&path)
                .unwrap_err()
                .to_string()
                .contains("not a VLIA sample file")
        );
        assert!(write_samples(&path, &[]).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A file of the format before padding flags reads with no step padded.
    #[test]
    fn version_one_files_read_without_padding() {
        let dir = std::env::temp_dir().join(format!("vlia-store-v1-{}", std::process::id()));
        let path = dir.join("samples.safetensors");
        let samples: Vec<Sample> = (0..3).map(sample).collect();
        write_samples(&path, &samples).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
        let mut meta = header.metadata().clone().unwrap();
        meta.insert("format".into(), FORMAT_V1.into());
        let tensors = SafeTensors::deserialize(&bytes).unwrap();
        let kept: Vec<(String, TensorView)> = tensors
            .tensors()
            .into_iter()
            .filter(|(name, _)| name != "action_is_pad")
            .collect();
        std::fs::write(&path, safetensors::serialize(kept, Some(meta)).unwrap()).unwrap();
        let read = read_samples(&path).unwrap();
        let mut want = samples;
        for s in &mut want {
            s.action_is_pad.fill(false);
        }
        assert_eq!(read, want);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
