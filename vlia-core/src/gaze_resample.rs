//! Resampling an eye tracker's stream (often 200 Hz) to the video frame rate (30 fps by
//! default), keeping the gaze mask honest: a frame gets a valid label only when both
//! tracker samples around its timestamp are valid and close together in time.

use crate::error::{CoreError, Result};
use crate::gaze::{GazeLabel, GazePoint};
use crate::gaze_filter::{GazeSample, validate_stream};

/// The paper's frame rate for all data.
pub const DEFAULT_FPS: f64 = 30.0;

/// Gaze labels for `n_frames` video frames at times `t0 + k / fps`.
///
/// Each frame's point is the linear interpolation of the two samples that bracket its
/// timestamp (or the sample itself on an exact hit). The label is invalid when the frame
/// lies outside the stream, when either bracketing sample is masked out, or when the two
/// are more than `max_gap_s` apart (a tracker dropout).
pub fn resample_gaze(
    samples: &[GazeSample],
    mask: &[bool],
    fps: f64,
    t0: f64,
    n_frames: usize,
    max_gap_s: f64,
) -> Result<Vec<GazeLabel>> {
    validate_stream(samples)?;
    if mask.len() != samples.len() {
        return Err(CoreError::invalid(format!(
            "gaze mask has {} entries for {} samples",
            mask.len(),
            samples.len()
        )));
    }
    // Written so that NaN fails every check.
    let usable = fps > 0.0 && fps.is_finite() && t0.is_finite() && max_gap_s >= 0.0;
    if !usable {
        return Err(CoreError::invalid(format!(
            "resample_gaze needs fps > 0, a finite t0 and max_gap_s >= 0 (got fps={fps}, t0={t0}, max_gap_s={max_gap_s})"
        )));
    }
    let mut labels = Vec::with_capacity(n_frames);
    // Both the samples and the frame times increase: walk them together.
    let mut j = 0usize;
    for k in 0..n_frames {
        let t = t0 + k as f64 / fps;
        while j + 1 < samples.len() && samples[j + 1].t <= t {
            j += 1;
        }
        labels.push(label_at(samples, mask, j, t, max_gap_s));
    }
    Ok(labels)
}

fn label_at(samples: &[GazeSample], mask: &[bool], j: usize, t: f64, max_gap_s: f64) -> GazeLabel {
    let Some(a) = samples.get(j) else {
        return GazeLabel::MISSING;
    };
    if t < a.t {
        return GazeLabel::MISSING;
    }
    if t == a.t {
        return if mask[j] {
            GazeLabel::valid(a.point)
        } else {
            GazeLabel::MISSING
        };
    }
    let Some(b) = samples.get(j + 1) else {
        return GazeLabel::MISSING;
    };
    if !(mask[j] && mask[j + 1]) || b.t - a.t > max_gap_s {
        return GazeLabel::MISSING;
    }
    let s = ((t - a.t) / (b.t - a.t)) as f32;
    GazeLabel::valid(GazePoint::new(
        a.point.x + (b.point.x - a.point.x) * s,
        a.point.y + (b.point.y - a.point.y) * s,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(hz: f64, n: usize) -> Vec<GazeSample> {
        (0..n)
            .map(|i| GazeSample {
                t: i as f64 / hz,
                point: GazePoint::new(i as f32, 2.0 * i as f32),
                confidence: 1.0,
            })
            .collect()
    }

    #[test]
    fn interpolates_linear_motion_exactly() {
        let s = stream(200.0, 201); // 1 s of samples moving 200 px/s in x.
        let mask = vec![true; s.len()];
        let labels = resample_gaze(&s, &mask, DEFAULT_FPS, 0.0, 30, 0.02).unwrap();
        for (k, l) in labels.iter().enumerate() {
            assert!(l.valid);
            let expected = 200.0 * k as f32 / 30.0;
            assert!(
                (l.point.x - expected).abs() < 1e-3,
                "frame {k}: {} vs {expected}",
                l.point.x
            );
            assert!((l.point.y - 2.0 * expected).abs() < 2e-3);
        }
    }

    #[test]
    fn masked_samples_gaps_and_out_of_range_frames_are_invalid() {
        let s = stream(200.0, 201);
        let mut mask = vec![true; s.len()];
        // Masking sample 20 (t = 0.1 s) invalidates the frame at 0.1 s and the frames whose
        // bracket includes it (none other at 30 fps: 0.0667 s and 0.1333 s are far away).
        mask[20] = false;
        let labels = resample_gaze(&s, &mask, 30.0, 0.0, 40, 0.02).unwrap();
        assert!(!labels[3].valid);
        assert!(labels[2].valid && labels[4].valid);
        // Frames after the stream ends (> 1 s) are invalid.
        assert!(labels[30].valid && !labels[31].valid);
        // A gap larger than max_gap_s invalidates frames inside it.
        let sparse = stream(10.0, 11);
        let labels = resample_gaze(&sparse, &[true; 11], 30.0, 0.0, 30, 0.05).unwrap();
        assert!(labels[0].valid && !labels[1].valid && labels[3].valid);
        assert!(resample_gaze(&s, &mask[..3], 30.0, 0.0, 1, 0.1).is_err());
        assert!(resample_gaze(&s, &mask, 0.0, 0.0, 1, 0.1).is_err());
    }
}
