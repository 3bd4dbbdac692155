//! An RGB image as rendered or decoded: 8-bit, row-major, interleaved (HWC).

use crate::error::{CoreError, Result};
use crate::gaze::ImageSize;

/// An 8-bit RGB image, row-major with interleaved channels (`[y][x][c]`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    size: ImageSize,
    data: Vec<u8>,
}

impl Image {
    /// A 1 x 1 black image: the `image` of a sample from
    /// [`SampleSource::sample_without_image`](crate::sample_source::SampleSource::sample_without_image),
    /// which is not the frame.
    pub fn placeholder() -> Self {
        Image {
            size: ImageSize {
                width: 1,
                height: 1,
            },
            data: vec![0; 3],
        }
    }

    /// Wraps `data`, which must hold exactly `width * height * 3` bytes.
    pub fn new(size: ImageSize, data: Vec<u8>) -> Result<Self> {
        let expected = size.width as usize * size.height as usize * 3;
        if data.len() != expected {
            return Err(CoreError::WrongLength {
                what: format!("RGB image of {}x{}", size.width, size.height),
                expected,
                got: data.len(),
            });
        }
        Ok(Image { size, data })
    }

    /// A black image.
    pub fn black(size: ImageSize) -> Self {
        Image {
            size,
            data: vec![0; size.width as usize * size.height as usize * 3],
        }
    }

    pub fn size(&self) -> ImageSize {
        self.size
    }

    /// The raw HWC bytes.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// Mutable raw HWC bytes (renderers draw into these).
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The image as channel-first floats in [-1, 1], the input range of SigLIP.
    pub fn to_chw_signed(&self) -> Vec<f32> {
        let plane = self.size.width as usize * self.size.height as usize;
        let mut out = vec![0.0; plane * 3];
        for (i, px) in self.data.chunks_exact(3).enumerate() {
            for c in 0..3 {
                out[c * plane + i] = f32::from(px[c]) / 127.5 - 1.0;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chw_conversion_maps_bytes_to_signed_range() {
        let size = ImageSize::new(2, 1).unwrap();
        let img = Image::new(size, vec![0, 255, 51, 255, 0, 102]).unwrap();
        let chw = img.to_chw_signed();
        assert_eq!(chw.len(), 6);
        assert_eq!((chw[0], chw[1]), (-1.0, 1.0)); // red plane
        assert_eq!((chw[2], chw[3]), (1.0, -1.0)); // green plane
        assert!((chw[4] - (51.0 / 127.5 - 1.0)).abs() < 1e-6);
        assert!(Image::new(size, vec![0; 5]).is_err());
    }
}
