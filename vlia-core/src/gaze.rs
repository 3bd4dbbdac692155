//! Gaze points: pixel and normalised coordinates, labels with masks, and the paper's gaze
//! error (Euclidean distance in pixels and in percent of the image diagonal).
//!
//! Pixel coordinates are continuous with (0, 0) at the top-left corner of the image, x to
//! the right and y down; (width, height) is the bottom-right corner.

use crate::error::{CoreError, Result};

/// Width and height of an image in pixels (both non-zero).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ImageSize {
    pub width: u32,
    pub height: u32,
}

impl ImageSize {
    /// Errors on a zero side.
    pub fn new(width: u32, height: u32) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(CoreError::invalid(format!(
                "image size must be non-zero, got {width}x{height}"
            )));
        }
        if width > Self::MAX_SIDE || height > Self::MAX_SIDE {
            return Err(CoreError::invalid(format!(
                "an image of {width}x{height} pixels is past the {} pixel side VLIA reads (16K video)",
                Self::MAX_SIDE
            )));
        }
        Ok(ImageSize { width, height })
    }

    /// The longest side an image may have: 16K video; a larger one is a corrupt header
    /// whose pixels would take gigabytes per frame.
    pub const MAX_SIDE: u32 = 16384;

    /// Length of the diagonal in pixels.
    pub fn diagonal(&self) -> f32 {
        (self.width as f32).hypot(self.height as f32)
    }

    /// Whether a pixel point lies inside the image (edges included).
    pub fn contains(&self, p: GazePoint) -> bool {
        p.x >= 0.0 && p.y >= 0.0 && p.x <= self.width as f32 && p.y <= self.height as f32
    }
}

/// A point on the image plane, in pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GazePoint {
    pub x: f32,
    pub y: f32,
}

impl GazePoint {
    pub const fn new(x: f32, y: f32) -> Self {
        GazePoint { x, y }
    }

    /// Whether both coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    /// Coordinates in [0, 1]: (0, 0) top-left, (1, 1) bottom-right.
    pub fn to_unit(self, size: ImageSize) -> [f32; 2] {
        [self.x / size.width as f32, self.y / size.height as f32]
    }

    /// From [0, 1] coordinates. Values outside [0, 1] are allowed (a point off the image)
    /// but must be finite.
    pub fn from_unit(unit: [f32; 2], size: ImageSize) -> Result<Self> {
        check_finite_point("unit gaze", unit)?;
        Ok(GazePoint::new(
            unit[0] * size.width as f32,
            unit[1] * size.height as f32,
        ))
    }

    /// Coordinates in [-1, 1] with the image centre at (0, 0), as AV-ALOHA stores
    /// `left_eye` / `right_eye`; the axes point the same way as pixel axes.
    pub fn to_centered(self, size: ImageSize) -> [f32; 2] {
        let [u, v] = self.to_unit(size);
        [2.0 * u - 1.0, 2.0 * v - 1.0]
    }

    /// From [-1, 1] centred coordinates.
    pub fn from_centered(centered: [f32; 2], size: ImageSize) -> Result<Self> {
        check_finite_point("centred gaze", centered)?;
        Self::from_unit([(centered[0] + 1.0) / 2.0, (centered[1] + 1.0) / 2.0], size)
    }

    /// Euclidean distance in pixels.
    pub fn distance(self, other: GazePoint) -> f32 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

fn check_finite_point(what: &str, p: [f32; 2]) -> Result<()> {
    crate::error::check_finite(what, &p)
}

/// A gaze label: the point and whether it is valid (the paper's binary gaze mask; robot
/// data and filtered samples are invalid).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GazeLabel {
    pub point: GazePoint,
    pub valid: bool,
}

impl GazeLabel {
    /// A valid label.
    pub fn valid(point: GazePoint) -> Self {
        GazeLabel { point, valid: true }
    }

    /// No gaze (robot data, saccades, low confidence).
    pub const MISSING: GazeLabel = GazeLabel {
        point: GazePoint::new(0.0, 0.0),
        valid: false,
    };
}

/// Gaze error in percent of the image diagonal, as the authors' code computes it.
pub fn gaze_error_percent(pred: GazePoint, truth: GazePoint, size: ImageSize) -> f32 {
    100.0 * pred.distance(truth) / size.diagonal()
}

/// The index of the point of `candidates` nearest to `point` (None when none is given):
/// which object a gaze point is taken to look at.
pub fn nearest_candidate(point: GazePoint, candidates: &[Option<GazePoint>]) -> Option<usize> {
    candidates
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.map(|c| (i, c.distance(point))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Mean gaze error over the valid labels of a set.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GazeErrorSummary {
    pub mean_px: f32,
    pub mean_percent_of_diagonal: f32,
    /// Number of valid labels the means were taken over.
    pub count: usize,
}

/// Summarises predictions against labels, skipping invalid labels. `None` when no label
/// is valid; an error when the lengths differ or a prediction is not finite.
pub fn summarize_gaze_error(
    predictions: &[GazePoint],
    labels: &[GazeLabel],
    size: ImageSize,
) -> Result<Option<GazeErrorSummary>> {
    if predictions.len() != labels.len() {
        return Err(CoreError::invalid(format!(
            "{} gaze predictions for {} labels",
            predictions.len(),
            labels.len()
        )));
    }
    let mut total = 0.0f64;
    let mut count = 0usize;
    for (i, (pred, label)) in predictions.iter().zip(labels).enumerate() {
        if !label.valid {
            continue;
        }
        if !pred.is_finite() {
            return Err(CoreError::invalid(format!(
                "gaze prediction {i} is not finite: {pred:?}"
            )));
        }
        total += f64::from(pred.distance(label.point));
        count += 1;
    }
    if count == 0 {
        return Ok(None);
    }
    let mean_px = (total / count as f64) as f32;
    Ok(Some(GazeErrorSummary {
        mean_px,
        mean_percent_of_diagonal: 100.0 * mean_px / size.diagonal(),
        count,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nearest_candidate_in_view_is_chosen() {
        let candidates = [
            Some(GazePoint::new(10.0, 10.0)),
            None,
            Some(GazePoint::new(40.0, 30.0)),
            Some(GazePoint::new(12.0, 14.0)),
        ];
        assert_eq!(
            nearest_candidate(GazePoint::new(11.0, 13.5), &candidates),
            Some(3)
        );
        assert_eq!(
            nearest_candidate(GazePoint::new(30.0, 30.0), &candidates),
            Some(2)
        );
        assert_eq!(
            nearest_candidate(GazePoint::new(30.0, 30.0), &[None, None]),
            None
        );
    }

    #[test]
    fn coordinate_systems_round_trip() {
        let size = ImageSize::new(224, 112).unwrap();
        let p = GazePoint::new(56.0, 84.0);
        assert_eq!(p.to_unit(size), [0.25, 0.75]);
        assert_eq!(p.to_centered(size), [-0.5, 0.5]);
        assert_eq!(GazePoint::new(112.0, 56.0).to_centered(size), [0.0, 0.0]);
        assert_eq!(GazePoint::from_centered([-0.5, 0.5], size).unwrap(), p);
        assert_eq!(GazePoint::from_unit([0.25, 0.75], size).unwrap(), p);
        assert!(GazePoint::from_unit([f32::NAN, 0.0], size).is_err());
        assert!(ImageSize::new(0, 3).is_err());
    }

    #[test]
    fn percent_is_of_the_diagonal_as_in_the_authors_code() {
        // The authors divide by 224 * sqrt(2). (The paper's "4.8%, 11 px at 224x224" does
        // not match that: 11 px is 3.5% of the diagonal and 4.9% of the side.)
        let size = ImageSize::new(224, 224).unwrap();
        let e = gaze_error_percent(
            GazePoint::new(100.0, 100.0),
            GazePoint::new(111.0, 100.0),
            size,
        );
        assert!(
            (e - 100.0 * 11.0 / (224.0 * 2f32.sqrt())).abs() < 1e-4,
            "{e}"
        );
        assert!((e - 3.47).abs() < 0.01, "{e}");
    }

    #[test]
    fn summary_skips_invalid_labels() {
        let size = ImageSize::new(10, 10).unwrap();
        let preds = [
            GazePoint::new(0.0, 0.0),
            GazePoint::new(f32::NAN, 0.0),
            GazePoint::new(3.0, 4.0),
        ];
        let labels = [
            GazeLabel::valid(GazePoint::new(0.0, 2.0)),
            GazeLabel::MISSING,
            GazeLabel::valid(GazePoint::new(0.0, 0.0)),
        ];
        let s = summarize_gaze_error(&preds, &labels, size)
            .unwrap()
            .unwrap();
        assert_eq!(s.count, 2);
        assert!((s.mean_px - 3.5).abs() < 1e-6);
        assert!(
            summarize_gaze_error(&preds[..1], &[GazeLabel::MISSING], size)
                .unwrap()
                .is_none()
        );
        assert!(summarize_gaze_error(&preds, &labels[..1], size).is_err());
    }
}
