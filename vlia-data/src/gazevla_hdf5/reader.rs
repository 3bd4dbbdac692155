//! Reading one clip file with libhdf5 (the `hdf5` feature) and converting it to the
//! unified layout.

use std::fs::File as StdFile;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use hdf5_metno as hdf5;
use hdf5_metno::types::{VarLenAscii, VarLenUnicode};
use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion};
use vlia_core::camera::PinholeIntrinsics;
use vlia_core::data_sources::DatasetSourceConfig;
use vlia_core::frames::{SourceFrame, to_first_camera_frame};
use vlia_core::gaze_filter::{GazeFilterConfig, GazeSample, gaze_mask};
use vlia_core::gaze_resample::resample_gaze;
use vlia_core::{GazePoint, Hand, HandMask, HandPose, UNIFIED_DIM};

use super::Clip;
use crate::error::{DataError, Result};
use crate::lerobot::camera::decode_image;

/// The tips in VLIA's fingertip order (thumb, index, middle, ring, little).
const TIPS: [&str; 5] = ["thumb4", "index4", "middle4", "ring4", "pinky4"];

/// OpenCV camera axes from the tool's (x forward, y left, z up): (-y, -z, x).
fn cv_from_tool() -> Isometry3<f64> {
    let r = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, -1.0, 0.0, //
        0.0, 0.0, -1.0, //
        1.0, 0.0, 0.0,
    ));
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// The clip's instruction (its `text` attribute), without reading its frames.
pub(super) fn read_instruction(path: &Path) -> Result<String> {
    let file =
        hdf5::File::open(path).map_err(|e| DataError::invalid(path, "file", e.to_string()))?;
    read_text(&file).map_err(|m| DataError::invalid(path, "text", m))
}

/// Reads one clip file and converts it.
pub(super) fn read_clip(
    path: &Path,
    config: &DatasetSourceConfig,
    source_fps: f64,
    fps: f64,
    filter: &GazeFilterConfig,
) -> Result<Clip> {
    let bad = |key: &str, message: String| DataError::invalid(path, key, message);
    let h5 = |key: &str| {
        let key = key.to_string();
        move |e: hdf5::Error| DataError::invalid(path, key, e.to_string())
    };
    let file = hdf5::File::open(path).map_err(h5("file"))?;
    let jpegs = read_images(path, &file)?;
    let n = jpegs.len();
    if n == 0 {
        return Err(bad("images", "the clip has no frames".into()));
    }
    let instruction = read_text(&file).map_err(|m| bad("text", m))?;

    // f64 arrays of a known shape.
    let array = |key: &str, shape: &[usize]| -> Result<Vec<f64>> {
        let ds = file.dataset(key).map_err(h5(key))?;
        if ds.shape() != shape {
            return Err(bad(
                key,
                format!("shape {:?}, expected {shape:?}", ds.shape()),
            ));
        }
        let values = ds.read_raw::<f64>().map_err(h5(key))?;
        Ok(values)
    };
    let k = array("camera/intrinsic", &[3, 3])?;
    let intrinsics = PinholeIntrinsics {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        size: decode_image(&jpegs[0])
            .map_err(|m| bad("images", m))?
            .size(),
    };
    let extrinsic = array("camera/extrinsic", &[n, 4, 4])?;
    let world_from_camera: Vec<Isometry3<f64>> = extrinsic
        .chunks_exact(16)
        .enumerate()
        .map(|(t, m)| {
            isometry(m)
                .map(|iso| iso * cv_from_tool().inverse())
                .map_err(|e| bad("camera/extrinsic", format!("frame {t}: {e}")))
        })
        .collect::<Result<_>>()?;
    let ints = |key: &str, width: usize| -> Result<Vec<bool>> {
        let ds = file.dataset(key).map_err(h5(key))?;
        if ds.shape() != [n, width] {
            return Err(bad(
                key,
                format!("shape {:?}, expected [{n}, {width}]", ds.shape()),
            ));
        }
        Ok(ds
            .read_raw::<i64>()
            .map_err(h5(key))?
            .into_iter()
            .map(|v| v != 0)
            .collect())
    };
    let hand_present = ints("mask/hand", 2)?;
    let gaze_present = ints("mask/gaze", 1)?;
    let gaze = array("gaze", &[n, 2])?;

    // Hands: the tool's world frame -> the first camera's OpenCV frame.
    let mut unified = vec![[0.0f32; UNIFIED_DIM]; n];
    for (h, (hand, side)) in [(Hand::Left, "left"), (Hand::Right, "right")]
        .into_iter()
        .enumerate()
    {
        let present: Vec<bool> = (0..n).map(|t| hand_present[2 * t + h]).collect();
        if !present.iter().any(|&p| p) {
            continue;
        }
        let joint = |name: &str| array(&format!("hand/keypoint/{side}/{name}"), &[n, 4, 4]);
        let wrist = joint("wrist")?;
        let tips = TIPS.iter().map(|t| joint(t)).collect::<Result<Vec<_>>>()?;
        let mut poses = Vec::with_capacity(n);
        for t in 0..n {
            let w = &wrist[16 * t..16 * (t + 1)];
            let m = Matrix4::from_row_slice(w);
            let tip = |i: usize| {
                let m = &tips[i][16 * t..16 * (t + 1)];
                Point3::new(m[3], m[7], m[11])
            };
            poses.push(HandPose {
                wrist_position: Point3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
                wrist_rotation: Rotation3::from_matrix_unchecked(
                    m.fixed_view::<3, 3>(0, 0).into_owned(),
                ),
                fingertips: [tip(0), tip(1), tip(2), tip(3), tip(4)],
            });
        }
        let in_first = to_first_camera_frame(&world_from_camera, &poses, SourceFrame::World)?;
        for t in (0..n).filter(|&t| present[t]) {
            in_first[t].write(hand, &mut unified[t]);
        }
    }

    // Gaze: the tool's per-frame points and mask, then the saccade filter.
    let samples: Vec<GazeSample> = (0..n)
        .map(|t| {
            let xy = config
                .gaze_order
                .xy([gaze[2 * t] as f32, gaze[2 * t + 1] as f32]);
            // A masked sample keeps its stored point (the filter's velocities are those of
            // the stream as recorded) but no confidence; a non-finite one sits at 0.
            let finite = xy.iter().all(|v| v.is_finite());
            GazeSample {
                t: t as f64 / source_fps,
                point: if finite {
                    GazePoint::new(xy[0], xy[1])
                } else {
                    GazePoint::new(0.0, 0.0)
                },
                confidence: if gaze_present[t] && finite { 1.0 } else { 0.0 },
            }
        })
        .collect();
    let mask = gaze_mask(&samples, &intrinsics, filter)?;

    // Resampling to the training rate.
    let duration = (n - 1) as f64 / source_fps;
    let frames = (duration * fps + 1e-9).floor() as usize + 1;
    let labels = resample_gaze(&samples, &mask, fps, 0.0, frames, 1.5 / source_fps)?;
    let nearest: Vec<usize> = (0..frames)
        .map(|k| ((k as f64 / fps * source_fps).round() as usize).min(n - 1))
        .collect();
    Ok(Clip {
        instruction,
        jpegs: nearest.iter().map(|&s| jpegs[s].clone()).collect(),
        unified: nearest.iter().map(|&s| unified[s]).collect(),
        hands: nearest
            .iter()
            .map(|&s| HandMask {
                left: hand_present[2 * s],
                right: hand_present[2 * s + 1],
            })
            .collect(),
        gaze: labels,
    })
}

/// A 4x4 row-major rigid transform as an isometry (its rotation re-orthonormalised).
fn isometry(m: &[f64]) -> std::result::Result<Isometry3<f64>, String> {
    let m = Matrix4::from_row_slice(m);
    if m.iter().any(|v| !v.is_finite()) {
        return Err("not finite".into());
    }
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Ok(Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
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
    let mut raw = vec![0u8; n * width];
    let mut f = StdFile::open(path).map_err(DataError::io(path))?;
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
