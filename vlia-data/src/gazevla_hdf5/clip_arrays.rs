//! One clip's arrays as the GazeVLA tool stores them, and their conversion to a VLIA clip.
//! Every shape and value a file controls is checked here, whatever read the file:
//! libhdf5 in `reader.rs` (the `hdf5` feature), or the fuzz target, which builds the
//! arrays from arbitrary bytes without a file.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion};
use vlia_core::camera::PinholeIntrinsics;
use vlia_core::data_sources::GazeOrder;
use vlia_core::frames::{SourceFrame, to_first_camera_frame};
use vlia_core::gaze_filter::{GazeFilterConfig, GazeSample, gaze_mask};
use vlia_core::gaze_resample::resample_gaze;
use vlia_core::{GazePoint, Hand, HandMask, HandPose, UNIFIED_DIM};

use super::Clip;
use crate::error::{DataError, Result};
use crate::lerobot::camera::decode_image;

/// The tips in VLIA's fingertip order (thumb, index, middle, ring, little), as the tool
/// names their keypoints.
pub const TIPS: [&str; 5] = ["thumb4", "index4", "middle4", "ring4", "pinky4"];

/// The most frames one clip may hold (about 15 minutes at 30 fps; the tool's clips are
/// seconds long): bounds every per-frame allocation a file can ask for.
pub const MAX_CLIP_FRAMES: usize = 30_000;

/// An array with the shape it was stored with (row-major values).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StoredArray {
    pub shape: Vec<usize>,
    pub values: Vec<f64>,
}

/// One hand's keypoints: the wrist and the five tips (in [`TIPS`] order), each [N, 4, 4]
/// world-frame transforms.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HandArrays {
    pub wrist: StoredArray,
    pub tips: [StoredArray; 5],
}

/// Everything one clip file holds (see the module docs of `gazevla_hdf5`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ClipArrays {
    /// `images`: one JPEG per frame.
    pub jpegs: Vec<Vec<u8>>,
    /// The root attribute `text`.
    pub instruction: String,
    /// `camera/intrinsic` [3, 3].
    pub intrinsic: StoredArray,
    /// `camera/extrinsic` [N, 4, 4], world_from_camera in the tool's camera axes.
    pub extrinsic: StoredArray,
    /// `mask/hand` [N, 2] (left, right; non-zero = present).
    pub hand_mask: StoredArray,
    /// `mask/gaze` [N, 1].
    pub gaze_mask: StoredArray,
    /// `gaze` [N, 2] pixels.
    pub gaze: StoredArray,
    /// `hand/keypoint/{left,right}/*`; `None` where the file has none for that hand.
    pub hands: [Option<HandArrays>; 2],
}

impl ClipArrays {
    /// Whether hand `h` (0 left, 1 right) is present in any frame, as far as `mask/hand`
    /// can say before its shape is checked (a reader asks, to know which keypoints to read).
    pub fn hand_ever_present(&self, h: usize) -> bool {
        self.hand_mask
            .values
            .iter()
            .skip(h)
            .step_by(2)
            .any(|&v| v != 0.0)
    }
}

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

/// Converts the arrays of the clip at `path` (named in errors): hands to the first
/// camera frame, gaze through the saccade filter, everything resampled from the clip's
/// `source_fps` to `fps` (both checked by the config to lie in (0, 1000]).
pub fn convert(
    path: &Path,
    arrays: &ClipArrays,
    gaze_order: GazeOrder,
    source_fps: f64,
    fps: f64,
    filter: &GazeFilterConfig,
) -> Result<Clip> {
    let bad = |key: &str, message: String| DataError::invalid(path, key, message);
    let n = arrays.jpegs.len();
    if n == 0 {
        return Err(bad("images", "the clip has no frames".into()));
    }
    if n > MAX_CLIP_FRAMES {
        return Err(bad(
            "images",
            format!("{n} frames, more than the {MAX_CLIP_FRAMES} a clip may hold"),
        ));
    }
    let shaped = |key: &str, array: &StoredArray, shape: &[usize]| -> Result<()> {
        let count: usize = shape.iter().product();
        if array.shape != shape || array.values.len() != count {
            return Err(bad(
                key,
                format!(
                    "shape {:?} ({} values), expected {shape:?}",
                    array.shape,
                    array.values.len()
                ),
            ));
        }
        Ok(())
    };
    shaped("camera/intrinsic", &arrays.intrinsic, &[3, 3])?;
    shaped("camera/extrinsic", &arrays.extrinsic, &[n, 4, 4])?;
    shaped("mask/hand", &arrays.hand_mask, &[n, 2])?;
    shaped("mask/gaze", &arrays.gaze_mask, &[n, 1])?;
    shaped("gaze", &arrays.gaze, &[n, 2])?;

    let k = &arrays.intrinsic.values;
    if !(k[0] > 0.0 && k[4] > 0.0 && k.iter().all(|v| v.is_finite())) {
        return Err(bad(
            "camera/intrinsic",
            format!(
                "fx = {}, fy = {}: focal lengths must be positive and every entry finite",
                k[0], k[4]
            ),
        ));
    }
    let intrinsics = PinholeIntrinsics {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        size: decode_image(&arrays.jpegs[0])
            .map_err(|m| bad("images", format!("frame 0: {m}")))?
            .size(),
    };
    let world_from_camera: Vec<Isometry3<f64>> = arrays
        .extrinsic
        .values
        .chunks_exact(16)
        .enumerate()
        .map(|(t, m)| {
            isometry(m)
                .map(|iso| iso * cv_from_tool().inverse())
                .map_err(|e| bad("camera/extrinsic", format!("frame {t}: {e}")))
        })
        .collect::<Result<_>>()?;
    let hand_present: Vec<bool> = arrays.hand_mask.values.iter().map(|&v| v != 0.0).collect();
    let gaze_present: Vec<bool> = arrays.gaze_mask.values.iter().map(|&v| v != 0.0).collect();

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
        let key = |name: &str| format!("hand/keypoint/{side}/{name}");
        let joints = arrays.hands[h].as_ref().ok_or_else(|| {
            bad(
                &key("wrist"),
                "missing, but mask/hand says the hand is present".into(),
            )
        })?;
        let named =
            std::iter::once(("wrist", &joints.wrist)).chain(TIPS.into_iter().zip(&joints.tips));
        for (name, joint) in named {
            shaped(&key(name), joint, &[n, 4, 4])?;
            // Where the hand is present its pose must be finite (a NaN would surface
            // steps later in training, far from this file).
            if let Some(t) = (0..n).find(|&t| {
                present[t]
                    && joint.values[16 * t..16 * (t + 1)]
                        .iter()
                        .any(|v| !v.is_finite())
            }) {
                return Err(bad(
                    &key(name),
                    format!("frame {t}: not finite where mask/hand says the hand is present"),
                ));
            }
        }
        let mut poses = Vec::with_capacity(n);
        for t in 0..n {
            let m = Matrix4::from_row_slice(&joints.wrist.values[16 * t..16 * (t + 1)]);
            let tip = |i: usize| {
                let m = &joints.tips[i].values[16 * t..16 * (t + 1)];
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
    let gaze = &arrays.gaze.values;
    let samples: Vec<GazeSample> = (0..n)
        .map(|t| {
            let xy = gaze_order.xy([gaze[2 * t] as f32, gaze[2 * t + 1] as f32]);
            // A masked sample keeps its stored point (the filter's velocities are those of
            // the stream as recorded) but no confidence; a non-finite one sits at 0.
            // A point off the image (eyes outside the camera's view, or a bad row) is no
            // label either.
            let finite = xy.iter().all(|v| v.is_finite());
            let on_image = finite && intrinsics.size.contains(GazePoint::new(xy[0], xy[1]));
            GazeSample {
                t: t as f64 / source_fps,
                point: if finite {
                    GazePoint::new(xy[0], xy[1])
                } else {
                    GazePoint::new(0.0, 0.0)
                },
                confidence: if gaze_present[t] && on_image {
                    1.0
                } else {
                    0.0
                },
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
        instruction: arrays.instruction.clone(),
        jpegs: nearest.iter().map(|&s| arrays.jpegs[s].clone()).collect(),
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
    // A rotation block far from orthonormal (all zeros, a scaled matrix) has no nearest
    // rotation worth the name.
    let block = m.fixed_view::<3, 3>(0, 0).into_owned();
    let off = (block.transpose() * block - Matrix3::identity())
        .abs()
        .max();
    if off > 1e-2 || (block.determinant() - 1.0).abs() > 1e-2 {
        return Err(format!(
            "the rotation block is not a rotation (|R^T R - I| = {off:.3}, det = {:.3})",
            block.determinant()
        ));
    }
    let r = Rotation3::from_matrix(&block);
    Ok(Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    const IDENTITY: [f64; 16] = [
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    ];

    fn array(shape: Vec<usize>, values: Vec<f64>) -> StoredArray {
        StoredArray { shape, values }
    }

    fn poses(n: usize) -> StoredArray {
        array(vec![n, 4, 4], IDENTITY.repeat(n))
    }

    /// A clip of `n` 16x12 frames, both hands present, gaze at the image centre.
    fn clip(n: usize) -> ClipArrays {
        let mut jpeg = std::io::Cursor::new(Vec::new());
        image::RgbImage::from_pixel(16, 12, image::Rgb([90, 120, 200]))
            .write_to(&mut jpeg, image::ImageFormat::Jpeg)
            .unwrap();
        let hand = || HandArrays {
            wrist: poses(n),
            tips: std::array::from_fn(|_| poses(n)),
        };
        ClipArrays {
            jpegs: vec![jpeg.into_inner(); n],
            instruction: "pick up the cup".into(),
            intrinsic: array(
                vec![3, 3],
                vec![10.0, 0.0, 8.0, 0.0, 10.0, 6.0, 0.0, 0.0, 1.0],
            ),
            extrinsic: poses(n),
            hand_mask: array(vec![n, 2], vec![1.0; 2 * n]),
            gaze_mask: array(vec![n, 1], vec![1.0; n]),
            gaze: array(vec![n, 2], [8.0, 6.0].repeat(n)),
            hands: [Some(hand()), Some(hand())],
        }
    }

    fn converted(arrays: &ClipArrays) -> Result<Clip> {
        let filter = GazeFilterConfig::default();
        convert(
            Path::new("clip.hdf5"),
            arrays,
            GazeOrder::Xy,
            30.0,
            30.0,
            &filter,
        )
    }

    #[test]
    fn a_valid_clip_converts_frame_for_frame() {
        let clip = converted(&clip(5)).unwrap();
        assert_eq!(clip.len(), 5);
        assert!(clip.hands.iter().all(|h| h.left && h.right));
    }

    #[test]
    fn a_gaze_point_off_the_image_is_no_label() {
        let mut arrays = clip(5);
        arrays.gaze.values = [500.0, 500.0].repeat(5);
        let clip = converted(&arrays).unwrap();
        assert!(clip.gaze.iter().all(|g| !g.valid), "{:?}", clip.gaze);
    }

    #[test]
    fn bad_contents_are_refused_naming_the_array() {
        type Spoil = fn(&mut ClipArrays);
        let cases: [(&str, Spoil); 5] = [
            ("camera/intrinsic", |a| a.intrinsic.values = vec![0.0; 9]),
            ("camera/extrinsic", |a| {
                a.extrinsic.values = vec![0.0; 16 * 5]
            }),
            ("hand/keypoint/right/pinky4", |a| {
                a.hands[1].as_mut().unwrap().tips[4].values[20] = f64::NAN;
            }),
            ("mask/gaze", |a| a.gaze_mask.shape = vec![4, 1]),
            ("hand/keypoint/left/wrist", |a| a.hands[0] = None),
        ];
        for (key, spoil) in cases {
            let mut arrays = clip(5);
            spoil(&mut arrays);
            let message = converted(&arrays).unwrap_err().to_string();
            assert!(message.contains(key), "{key}: {message}");
            assert!(message.contains("clip.hdf5"), "{message}");
        }
    }
}
