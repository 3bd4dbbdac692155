//! Reading one clip file's arrays with libhdf5 (the `hdf5` feature); `clip_arrays.rs`
//! checks and converts them.

use std::fs::File as StdFile;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use hdf5_metno as hdf5;
use hdf5_metno::types::{VarLenAscii, VarLenUnicode};
use vlia_core::data_sources::DatasetSourceConfig;
use vlia_core::gaze_filter::GazeFilterConfig;

use super::Clip;
use super::clip_arrays::{ClipArrays, HandArrays, MAX_CLIP_FRAMES, StoredArray, TIPS, convert};
use crate::error::{DataError, Result};

/// The clip's instruction (its `text` attribute), without reading its frames.
pub(super) fn read_instruction(path: &Path) -> Result<String> {
    let file =
        hdf5::File::open(path).map_err(|e| DataError::invalid(path, "file", e.to_string()))?;
    read_text(&file).map_err(|m| DataError::invalid(path, "text", m))
}

/// Reads one clip file and converts it ([`convert`] checks what the file holds).
pub(super) fn read_clip(
    path: &Path,
    config: &DatasetSourceConfig,
    source_fps: f64,
    fps: f64,
    filter: &GazeFilterConfig,
) -> Result<Clip> {
    let arrays = read_arrays(path)?;
    convert(path, &arrays, config.gaze_order, source_fps, fps, filter)
}

/// Every array of the clip file at `path`, as stored.
fn read_arrays(path: &Path) -> Result<ClipArrays> {
    let h5 = |key: &str| {
        let key = key.to_string();
        move |e: hdf5::Error| DataError::invalid(path, key, e.to_string())
    };
    let file = hdf5::File::open(path).map_err(h5("file"))?;
    let array = |key: &str| -> Result<StoredArray> {
        let ds = file.dataset(key).map_err(h5(key))?;
        let shape = ds.shape();
        check_size(path, key, &shape)?;
        Ok(StoredArray {
            values: ds.read_raw::<f64>().map_err(h5(key))?,
            shape,
        })
    };
    let mut arrays = ClipArrays {
        jpegs: read_images(path, &file)?,
        instruction: read_text(&file).map_err(|m| DataError::invalid(path, "text", m))?,
        intrinsic: array("camera/intrinsic")?,
        extrinsic: array("camera/extrinsic")?,
        hand_mask: array("mask/hand")?,
        gaze_mask: array("mask/gaze")?,
        gaze: array("gaze")?,
        hands: [None, None],
    };
    for (h, side) in ["left", "right"].into_iter().enumerate() {
        if arrays.hand_ever_present(h) {
            let joint = |name: &str| array(&format!("hand/keypoint/{side}/{name}"));
            arrays.hands[h] = Some(HandArrays {
                wrist: joint("wrist")?,
                tips: [
                    joint(TIPS[0])?,
                    joint(TIPS[1])?,
                    joint(TIPS[2])?,
                    joint(TIPS[3])?,
                    joint(TIPS[4])?,
                ],
            });
        }
    }
    Ok(arrays)
}

/// Refuses a dataset larger than any clip's (its frames past [`MAX_CLIP_FRAMES`]) before
/// it is read: a damaged header could otherwise ask for any allocation.
fn check_size(path: &Path, key: &str, shape: &[usize]) -> Result<()> {
    let limit = MAX_CLIP_FRAMES * 16;
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .filter(|&c| c <= limit);
    match count {
        Some(_) => Ok(()),
        None => Err(DataError::invalid(
            path,
            key,
            format!(
                "shape {shape:?} holds more than the {limit} values of a {MAX_CLIP_FRAMES}-frame clip"
            ),
        )),
    }
}

/// The root attribute `text` (h5py writes a Python str as variable-length UTF-8).
fn read_text(file: &hdf5::File) -> std::result::Result<String, String> {
    let attr = file.attr("text").map_err(|e| e.to_string())?;
    if let Ok(s) = attr.read_scalar::<VarLenUnicode>() {
        return Ok(s.as_str().to_string());
    }
    attr.read_scalar::<VarLenAscii>()
        .map(|s| s.as_str().to_string())
        .map_err(|e| format!("not a string: {e}"))
}

/// `images`: N fixed-length byte strings. hdf5-metno reads fixed strings only with a
/// compile-time length, HDF5 converts them to nothing that keeps NUL bytes, and the
/// workspace forbids `unsafe`; so the bytes are read from the file at the dataset's
/// offset, which h5py's default (contiguous, unfiltered) layout defines — the tool's.
fn read_images(path: &Path, file: &hdf5::File) -> Result<Vec<Vec<u8>>> {
    let bad = |message: String| DataError::invalid(path, "images", message);
    let ds = file.dataset("images").map_err(|e| bad(e.to_string()))?;
    let width = ds.dtype().map_err(|e| bad(e.to_string()))?.size();
    let shape = ds.shape();
    let [n] = shape.as_slice() else {
        return Err(bad(format!("shape {shape:?}, expected [N]")));
    };
    let offset = ds.offset().ok_or_else(|| {
        bad(
            "stored chunked or compressed; VLIA reads the contiguous layout save_vlia_hdf5 writes"
                .into(),
        )
    })?;
    let mut f = StdFile::open(path).map_err(DataError::io(path))?;
    // The frames lie inside the file: a header that says otherwise is damaged, and
    // would otherwise ask for any allocation.
    let file_len = f.metadata().map_err(DataError::io(path))?.len();
    let bytes = n
        .checked_mul(width)
        .filter(|&b| *n <= MAX_CLIP_FRAMES && offset.saturating_add(b as u64) <= file_len)
        .ok_or_else(|| {
            bad(format!(
                "{n} frames of {width} bytes at offset {offset} do not fit in the file's {file_len} bytes (or exceed {MAX_CLIP_FRAMES} frames)"
            ))
        })?;
    let mut raw = vec![0u8; bytes];
    f.seek(SeekFrom::Start(offset))
        .map_err(DataError::io(path))?;
    f.read_exact(&mut raw).map_err(DataError::io(path))?;
    Ok(raw
        .chunks_exact(width.max(1))
        .map(|frame| {
            let end = frame.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
            frame[..end].to_vec()
        })
        .collect())
}
