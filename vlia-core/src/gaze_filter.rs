//! The gaze mask: a velocity-threshold saccade filter (I-VT, Salvucci & Goldberg 2000) plus
//! a confidence threshold. A sample is kept only when the eye is fixating (angular velocity
//! below the threshold) and the tracker is confident; the paper removes "saccades and
//! low-confidence samples" the same way.

use crate::camera::PinholeIntrinsics;
use crate::error::{CoreError, Result};
use crate::gaze::GazePoint;

/// One raw sample of an eye tracker.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GazeSample {
    /// Time in seconds; strictly increasing within a stream.
    pub t: f64,
    /// Gaze point in pixels of the scene camera.
    pub point: GazePoint,
    /// Tracker confidence in [0, 1].
    pub confidence: f32,
}

/// Settings of the gaze filter.
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(deny_unknown_fields)]
pub struct GazeFilterConfig {
    /// Angular velocity (degrees per second) above which a sample belongs to a saccade.
    /// 30 deg/s is the common I-VT default (e.g. Tobii's I-VT fixation filter).
    #[serde(default = "default_velocity")]
    pub saccade_velocity_deg_s: f64,
    /// Samples with a confidence below this are dropped.
    #[serde(default = "default_confidence")]
    pub min_confidence: f32,
}

fn default_velocity() -> f64 {
    30.0
}

fn default_confidence() -> f32 {
    0.6
}

impl Default for GazeFilterConfig {
    fn default() -> Self {
        GazeFilterConfig {
            saccade_velocity_deg_s: default_velocity(),
            min_confidence: default_confidence(),
        }
    }
}

/// Angular velocity of each sample in degrees per second: the angle between the camera
/// rays of its neighbours divided by their time difference (central differences, one-sided
/// at the ends). A stream of one sample has velocity 0.
pub fn angular_velocities(samples: &[GazeSample], camera: &PinholeIntrinsics) -> Result<Vec<f64>> {
    validate_stream(samples)?;
    let n = samples.len();
    let rays: Vec<_> = samples.iter().map(|s| camera.ray(s.point)).collect();
    Ok((0..n)
        .map(|i| {
            if n < 2 {
                return 0.0;
            }
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let angle = rays[a].dot(&rays[b]).clamp(-1.0, 1.0).acos().to_degrees();
            angle / (samples[b].t - samples[a].t)
        })
        .collect())
}

/// The gaze mask: `true` where a sample is a confident fixation sample.
pub fn gaze_mask(
    samples: &[GazeSample],
    camera: &PinholeIntrinsics,
    config: &GazeFilterConfig,
) -> Result<Vec<bool>> {
    // Written so that NaN is rejected too.
    let positive = config.saccade_velocity_deg_s > 0.0;
    if !positive {
        return Err(CoreError::invalid(format!(
            "saccade_velocity_deg_s must be positive, got {}",
            config.saccade_velocity_deg_s
        )));
    }
    let velocities = angular_velocities(samples, camera)?;
    Ok(samples
        .iter()
        .zip(velocities)
        .map(|(s, v)| s.confidence >= config.min_confidence && v <= config.saccade_velocity_deg_s)
        .collect())
}

/// Checks timestamps are finite and strictly increasing and points are finite.
pub(crate) fn validate_stream(samples: &[GazeSample]) -> Result<()> {
    for (i, s) in samples.iter().enumerate() {
        if !s.t.is_finite() || !s.point.is_finite() || !s.confidence.is_finite() {
            return Err(CoreError::invalid(format!(
                "gaze sample {i} has a non-finite value: {s:?}"
            )));
        }
        if i > 0 && s.t <= samples[i - 1].t {
            return Err(CoreError::invalid(format!(
                "gaze timestamps must increase strictly: sample {i} at {} s follows {} s",
                s.t,
                samples[i - 1].t
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaze::ImageSize;

    fn camera() -> PinholeIntrinsics {
        PinholeIntrinsics::from_horizontal_fov(ImageSize::new(224, 224).unwrap(), 90.0).unwrap()
    }

    /// 200 Hz trace: fixation at A with jitter, a 30 ms saccade to B, fixation at B, then
    /// a second saccade back; two low-confidence blinks inside fixations.
    fn synthetic_trace() -> (Vec<GazeSample>, Vec<bool>) {
        let dt = 0.005;
        let a = GazePoint::new(60.0, 80.0);
        let b = GazePoint::new(170.0, 120.0);
        let mut samples = Vec::new();
        let mut expected = Vec::new();
        let mut push = |i: usize, p: GazePoint, conf: f32, keep: bool| {
            // Deterministic fixation jitter of +-0.1 px (about 14 deg/s at most between
            // neighbours here, below the 30 deg/s threshold).
            let j = ((i * 7919) % 13) as f32 / 13.0 * 0.2 - 0.1;
            samples.push(GazeSample {
                t: i as f64 * dt,
                point: GazePoint::new(p.x + j, p.y - j),
                confidence: conf,
            });
            expected.push(keep);
        };
        let lerp = |p: GazePoint, q: GazePoint, s: f32| {
            GazePoint::new(p.x + (q.x - p.x) * s, p.y + (q.y - p.y) * s)
        };
        let mut i = 0;
        for k in 0..60 {
            push(i, a, if k == 20 { 0.1 } else { 0.95 }, k != 20 && k != 59);
            i += 1;
        }
        for k in 1..=6 {
            push(i, lerp(a, b, k as f32 / 7.0), 0.95, false);
            i += 1;
        }
        for k in 0..60 {
            push(
                i,
                b,
                if k == 30 { 0.2 } else { 0.95 },
                k != 0 && k != 30 && k != 59,
            );
            i += 1;
        }
        for k in 1..=6 {
            push(i, lerp(b, a, k as f32 / 7.0), 0.95, false);
            i += 1;
        }
        for k in 0..30 {
            push(i, a, 0.95, k != 0);
            i += 1;
        }
        (samples, expected)
    }

    #[test]
    fn saccades_and_low_confidence_samples_are_masked() {
        let (samples, expected) = synthetic_trace();
        let mask = gaze_mask(&samples, &camera(), &GazeFilterConfig::default()).unwrap();
        // Samples adjacent to a saccade see its velocity through the central difference,
        // which is why the last sample of each fixation is expected masked as well.
        let wrong: Vec<usize> = (0..mask.len())
            .filter(|&i| mask[i] != expected[i])
            .collect();
        assert!(wrong.is_empty(), "mismatches at {wrong:?}");
        assert!(mask.iter().filter(|&&m| m).count() > 130);
    }

    #[test]
    fn bad_streams_are_errors() {
        let s = |t: f64| GazeSample {
            t,
            point: GazePoint::new(1.0, 1.0),
            confidence: 1.0,
        };
        let cfg = GazeFilterConfig::default();
        assert!(gaze_mask(&[s(0.0), s(0.0)], &camera(), &cfg).is_err());
        assert!(gaze_mask(&[s(f64::NAN)], &camera(), &cfg).is_err());
        let bad = GazeFilterConfig {
            saccade_velocity_deg_s: 0.0,
            ..cfg
        };
        assert!(gaze_mask(&[s(0.0)], &camera(), &bad).is_err());
        assert_eq!(gaze_mask(&[s(0.0)], &camera(), &cfg).unwrap(), vec![true]);
    }
}
