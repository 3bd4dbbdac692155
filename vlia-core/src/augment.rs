//! Synchronised augmentation: the image and its gaze label go through exactly the same
//! geometry (a random crop resized back, a small rotation), so the label keeps pointing at
//! the same content; a label that leaves the image is masked. Colour jitter (brightness,
//! contrast, saturation) changes pixels only. Ranges default to the GazeVLA authors'.

use nalgebra::{Matrix2, Vector2};
use rand::{Rng, RngExt};

use crate::error::{CoreError, Result};
use crate::gaze::{GazeLabel, GazePoint, ImageSize};
use crate::image::Image;

/// Ranges of the random transform.
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(deny_unknown_fields)]
pub struct AugmentConfig {
    /// Side of the crop as a share of the image side (`[min, max]`; the authors: 0.95).
    pub crop_scale: [f32; 2],
    /// Largest rotation either way, degrees (the authors: 5).
    pub max_rotation_deg: f32,
    /// Multipliers (`[min, max]`): the authors use 0.7-1.3, 0.6-1.4 and 0.5-1.5.
    pub brightness: [f32; 2],
    pub contrast: [f32; 2],
    pub saturation: [f32; 2],
}

impl Default for AugmentConfig {
    fn default() -> Self {
        AugmentConfig {
            crop_scale: [0.95, 0.95],
            max_rotation_deg: 5.0,
            brightness: [0.7, 1.3],
            contrast: [0.6, 1.4],
            saturation: [0.5, 1.5],
        }
    }
}

impl AugmentConfig {
    /// Checks every range.
    pub fn validate(&self) -> Result<()> {
        let ok = |r: [f32; 2], lo: f32, hi: f32| {
            r[0].is_finite() && r[1].is_finite() && lo <= r[0] && r[0] <= r[1] && r[1] <= hi
        };
        if !ok(self.crop_scale, 0.1, 1.0) {
            return Err(CoreError::invalid(format!(
                "crop_scale must be [min, max] within [0.1, 1], got {:?}",
                self.crop_scale
            )));
        }
        if !(self.max_rotation_deg.is_finite() && (0.0..=45.0).contains(&self.max_rotation_deg)) {
            return Err(CoreError::invalid(format!(
                "max_rotation_deg must be in [0, 45], got {}",
                self.max_rotation_deg
            )));
        }
        for (name, r) in [
            ("brightness", self.brightness),
            ("contrast", self.contrast),
            ("saturation", self.saturation),
        ] {
            if !ok(r, 0.0, 4.0) {
                return Err(CoreError::invalid(format!(
                    "{name} must be [min, max] within [0, 4], got {r:?}"
                )));
            }
        }
        Ok(())
    }
}

/// One drawn transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Augmentation {
    /// Crop side as a share of the image, and the crop's top-left corner in pixels.
    pub scale: f32,
    pub origin: Vector2<f32>,
    /// Rotation of the output about its centre, radians.
    pub rotation: f32,
    pub brightness: f32,
    pub contrast: f32,
    pub saturation: f32,
}

fn uniform<R: Rng + ?Sized>(rng: &mut R, r: [f32; 2]) -> f32 {
    if r[0] == r[1] {
        r[0]
    } else {
        rng.random_range(r[0]..=r[1])
    }
}

impl Augmentation {
    /// The transform that changes nothing.
    pub fn identity() -> Self {
        Augmentation {
            scale: 1.0,
            origin: Vector2::zeros(),
            rotation: 0.0,
            brightness: 1.0,
            contrast: 1.0,
            saturation: 1.0,
        }
    }

    /// Draws a transform for an image of `size`.
    pub fn sample<R: Rng + ?Sized>(config: &AugmentConfig, size: ImageSize, rng: &mut R) -> Self {
        let scale = uniform(rng, config.crop_scale);
        let (w, h) = (size.width as f32, size.height as f32);
        let origin = Vector2::new(
            rng.random_range(0.0..=w * (1.0 - scale)),
            rng.random_range(0.0..=h * (1.0 - scale)),
        );
        let max = config.max_rotation_deg.to_radians();
        Augmentation {
            scale,
            origin,
            rotation: if max > 0.0 {
                rng.random_range(-max..=max)
            } else {
                0.0
            },
            brightness: uniform(rng, config.brightness),
            contrast: uniform(rng, config.contrast),
            saturation: uniform(rng, config.saturation),
        }
    }

    fn rotation_matrix(angle: f32) -> Matrix2<f32> {
        let (s, c) = angle.sin_cos();
        Matrix2::new(c, -s, s, c)
    }

    /// Where an input pixel point lands in the output.
    pub fn forward(&self, p: GazePoint, size: ImageSize) -> GazePoint {
        let centre = Vector2::new(size.width as f32 / 2.0, size.height as f32 / 2.0);
        let cropped = (Vector2::new(p.x, p.y) - self.origin) / self.scale;
        let out = Self::rotation_matrix(self.rotation) * (cropped - centre) + centre;
        GazePoint::new(out.x, out.y)
    }

    /// Where an output pixel point comes from in the input (the inverse of `forward`).
    pub fn inverse(&self, p: GazePoint, size: ImageSize) -> GazePoint {
        let centre = Vector2::new(size.width as f32 / 2.0, size.height as f32 / 2.0);
        let unrotated =
            Self::rotation_matrix(-self.rotation) * (Vector2::new(p.x, p.y) - centre) + centre;
        let input = self.origin + unrotated * self.scale;
        GazePoint::new(input.x, input.y)
    }

    /// The augmented image (bilinear resampling, borders clamped) and gaze label.
    pub fn apply(&self, image: &Image, gaze: GazeLabel) -> (Image, GazeLabel) {
        let size = image.size();
        let (w, h) = (size.width as usize, size.height as usize);
        let src = image.data();
        let mut out = Image::black(size);
        let mean = src.iter().map(|&v| f32::from(v)).sum::<f32>() / src.len().max(1) as f32;
        let dst = out.data_mut();
        for y in 0..h {
            for x in 0..w {
                let p = self.inverse(GazePoint::new(x as f32 + 0.5, y as f32 + 0.5), size);
                let rgb = bilinear(src, w, h, p.x - 0.5, p.y - 0.5);
                let grey = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2];
                for c in 0..3 {
                    let saturated = grey + (rgb[c] - grey) * self.saturation;
                    let contrasted = (saturated - mean) * self.contrast + mean;
                    dst[3 * (y * w + x) + c] =
                        (contrasted * self.brightness).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        let gaze = if gaze.valid {
            let moved = self.forward(gaze.point, size);
            if size.contains(moved) {
                GazeLabel::valid(moved)
            } else {
                GazeLabel::MISSING
            }
        } else {
            gaze
        };
        (out, gaze)
    }
}

/// Bilinear sample at continuous pixel-centre coordinates, clamped to the border.
fn bilinear(src: &[u8], w: usize, h: usize, x: f32, y: f32) -> [f32; 3] {
    let x = x.clamp(0.0, (w - 1) as f32);
    let y = y.clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let px = |xx: usize, yy: usize, c: usize| f32::from(src[3 * (yy * w + xx) + c]);
    std::array::from_fn(|c| {
        let top = px(x0, y0, c) * (1.0 - fx) + px(x1, y0, c) * fx;
        let bottom = px(x0, y1, c) * (1.0 - fx) + px(x1, y1, c) * fx;
        top * (1.0 - fy) + bottom * fy
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    /// A dark image with one bright 3x3 spot centred on `at`.
    fn spot(size: ImageSize, at: GazePoint) -> Image {
        let mut img = Image::new(size, vec![30; (size.width * size.height * 3) as usize]).unwrap();
        let (cx, cy) = (at.x.floor() as i64, at.y.floor() as i64);
        let w = size.width as i64;
        for dy in -1..=1 {
            for dx in -1..=1 {
                let i = 3 * ((cy + dy) * w + cx + dx) as usize;
                img.data_mut()[i..i + 3].copy_from_slice(&[250, 250, 250]);
            }
        }
        img
    }

    /// Centroid of the pixels brighter than halfway between the darkest and brightest.
    fn brightest(img: &Image) -> GazePoint {
        let w = img.size().width as usize;
        let lum: Vec<f32> = img
            .data()
            .chunks_exact(3)
            .map(|p| p.iter().map(|&v| f32::from(v)).sum())
            .collect();
        let (lo, hi) = lum
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for (i, &v) in lum.iter().enumerate() {
            if v > (lo + hi) / 2.0 {
                sx += (i % w) as f32 + 0.5;
                sy += (i / w) as f32 + 0.5;
                n += 1.0;
            }
        }
        GazePoint::new(sx / n, sy / n)
    }

    #[test]
    fn the_gaze_label_follows_the_image_content() {
        let size = ImageSize::new(64, 64).unwrap();
        let mut rng = StdRng::seed_from_u64(3);
        // Stronger geometry than the default, so that a wrong mapping cannot hide.
        let config = AugmentConfig {
            crop_scale: [0.8, 0.95],
            max_rotation_deg: 10.0,
            ..AugmentConfig::default()
        };
        for trial in 0..50 {
            let at = GazePoint::new(rng.random_range(16.0..48.0), rng.random_range(16.0..48.0));
            let aug = Augmentation::sample(&config, size, &mut rng);
            let (img, label) = aug.apply(&spot(size, at), GazeLabel::valid(at));
            assert!(label.valid);
            let found = brightest(&img);
            assert!(
                found.distance(label.point) < 1.0,
                "trial {trial}: spot at {found:?}, label at {:?} ({aug:?})",
                label.point
            );
            let back = aug.inverse(label.point, size);
            assert!(back.distance(at) < 1e-3);
        }
    }

    #[test]
    fn labels_leaving_the_image_are_masked_and_identity_changes_nothing() {
        let size = ImageSize::new(32, 32).unwrap();
        let aug = Augmentation {
            scale: 0.5,
            origin: Vector2::new(16.0, 16.0),
            ..Augmentation::identity()
        };
        let (_, label) = aug.apply(
            &Image::black(size),
            GazeLabel::valid(GazePoint::new(2.0, 2.0)),
        );
        assert!(!label.valid);
        let img = spot(size, GazePoint::new(10.5, 20.5));
        let (same, label) =
            Augmentation::identity().apply(&img, GazeLabel::valid(GazePoint::new(10.5, 20.5)));
        assert_eq!(same, img);
        assert_eq!(label.point, GazePoint::new(10.5, 20.5));
        assert!(
            AugmentConfig {
                crop_scale: [1.0, 0.9],
                ..AugmentConfig::default()
            }
            .validate()
            .is_err()
        );
        assert!(AugmentConfig::default().validate().is_ok());
    }
}
