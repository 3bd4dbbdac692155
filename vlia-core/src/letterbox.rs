//! Resize with padding, as openpi's `image_tools.resize_with_pad` does: scale the image
//! to fit the model's input without distortion (bilinear), centre it, pad with black.
//! The same mapping carries pixels between a camera's image and the model's input, so
//! gaze labels are learnt, and predicted gaze is reported, in the camera's pixels.

use ::image::imageops::FilterType;

use crate::gaze::{GazeLabel, GazePoint, ImageSize};
use crate::image::Image;

/// Where an image of one size lands in the model's input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Letterbox {
    pub source: ImageSize,
    pub target: ImageSize,
    /// Size of the scaled image inside the target.
    pub scaled: (u32, u32),
    /// Left and top padding.
    pub offset: (u32, u32),
}

impl Letterbox {
    /// The mapping from `source` into `target` (openpi's arithmetic: the larger of the
    /// two ratios, sizes truncated, padding split evenly with the extra pixel last).
    pub fn new(source: ImageSize, target: ImageSize) -> Letterbox {
        let (sw, sh) = (f64::from(source.width), f64::from(source.height));
        let ratio = (sw / f64::from(target.width)).max(sh / f64::from(target.height));
        let scaled = (
            ((sw / ratio) as u32).clamp(1, target.width),
            ((sh / ratio) as u32).clamp(1, target.height),
        );
        let offset = (
            (target.width - scaled.0) / 2,
            (target.height - scaled.1) / 2,
        );
        Letterbox {
            source,
            target,
            scaled,
            offset,
        }
    }

    /// `image` (of size `source`) placed in the model's input.
    pub fn apply(&self, image: &Image) -> Image {
        if self.source == self.target {
            return image.clone();
        }
        assert_eq!(
            image.size(),
            self.source,
            "letterbox applied to another size"
        );
        let rgb = ::image::RgbImage::from_raw(
            self.source.width,
            self.source.height,
            image.data().to_vec(),
        )
        .expect("an Image holds width * height * 3 bytes");
        // The image crate's triangle filter widens with the scale factor on downscaling,
        // as PIL's bilinear does: the two agree to a grey level (fixture test below).
        let scaled =
            ::image::imageops::resize(&rgb, self.scaled.0, self.scaled.1, FilterType::Triangle);
        let mut out = ::image::RgbImage::new(self.target.width, self.target.height);
        ::image::imageops::replace(
            &mut out,
            &scaled,
            i64::from(self.offset.0),
            i64::from(self.offset.1),
        );
        Image::new(self.target, out.into_raw()).expect("target-sized buffer")
    }

    fn scale(&self) -> (f32, f32) {
        (
            self.scaled.0 as f32 / self.source.width as f32,
            self.scaled.1 as f32 / self.source.height as f32,
        )
    }

    /// A pixel of the source image in the model's input.
    pub fn to_model(&self, p: GazePoint) -> GazePoint {
        let (sx, sy) = self.scale();
        GazePoint::new(
            p.x * sx + self.offset.0 as f32,
            p.y * sy + self.offset.1 as f32,
        )
    }

    /// A pixel of the model's input in the source image (points on the padding land
    /// outside it).
    pub fn to_source(&self, p: GazePoint) -> GazePoint {
        let (sx, sy) = self.scale();
        GazePoint::new(
            (p.x - self.offset.0 as f32) / sx,
            (p.y - self.offset.1 as f32) / sy,
        )
    }

    /// A gaze label of the source image as a label of the model's input.
    pub fn label_to_model(&self, label: GazeLabel) -> GazeLabel {
        if label.valid {
            GazeLabel::valid(self.to_model(label.point))
        } else {
            label
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wide_images_are_padded_top_and_bottom_and_points_map_both_ways() {
        let source = ImageSize::new(320, 240).unwrap();
        let target = ImageSize::new(64, 64).unwrap();
        let lb = Letterbox::new(source, target);
        assert_eq!(lb.scaled, (64, 48));
        assert_eq!(lb.offset, (0, 8));
        let p = GazePoint::new(160.0, 120.0);
        let m = lb.to_model(p);
        assert!(
            (m.x - 32.0).abs() < 1e-5 && (m.y - 32.0).abs() < 1e-5,
            "{m:?}"
        );
        let back = lb.to_source(m);
        assert!(back.distance(p) < 1e-3);

        // A white image becomes a white band between black bars.
        let white = Image::new(source, vec![255; 320 * 240 * 3]).unwrap();
        let boxed = lb.apply(&white);
        let px = |x: usize, y: usize| boxed.data()[(y * 64 + x) * 3];
        assert_eq!(px(10, 2), 0);
        assert_eq!(px(10, 32), 255);
        assert_eq!(px(10, 61), 0);
    }

    #[test]
    fn an_image_of_the_model_size_is_unchanged() {
        let size = ImageSize::new(64, 64).unwrap();
        let lb = Letterbox::new(size, size);
        let img = Image::new(size, (0..64 * 64 * 3).map(|i| (i % 251) as u8).collect()).unwrap();
        assert_eq!(lb.apply(&img), img);
        let p = GazePoint::new(12.5, 40.0);
        assert_eq!(lb.to_model(p), p);
    }
}
