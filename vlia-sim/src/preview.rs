//! Pictures for people: PNG export, nearest-neighbour upscaling, a gaze cross, a
//! trajectory polyline and contact sheets. The two drawing primitives are written here
//! (Bresenham lines): a drawing crate would bring a large dependency tree for two loops.

use std::path::Path;

use vlia_core::io::atomic_write;
use vlia_core::{CoreError, GazePoint, Image, ImageSize, Result};

/// Writes `image` as a PNG, atomically.
pub fn save_png(image: &Image, path: &Path) -> Result<()> {
    let size = image.size();
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(
            image.data(),
            size.width,
            size.height,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| CoreError::invalid(format!("{}: cannot encode PNG: {e}", path.display())))?;
    atomic_write(path, &bytes)
}

use image::ImageEncoder;

/// Each pixel repeated `factor` times in both directions.
pub fn upscale(image: &Image, factor: u32) -> Image {
    let size = image.size();
    let out_size = ImageSize {
        width: size.width * factor,
        height: size.height * factor,
    };
    let mut out = Image::black(out_size);
    let (src, w) = (image.data(), size.width as usize);
    let ow = out_size.width as usize;
    let dst = out.data_mut();
    for y in 0..out_size.height as usize {
        for x in 0..ow {
            let s = 3 * ((y / factor as usize) * w + x / factor as usize);
            dst[3 * (y * ow + x)..3 * (y * ow + x) + 3].copy_from_slice(&src[s..s + 3]);
        }
    }
    out
}

fn put(image: &mut Image, x: i64, y: i64, rgb: [u8; 3]) {
    let size = image.size();
    if x >= 0 && y >= 0 && (x as u32) < size.width && (y as u32) < size.height {
        let i = 3 * (y as usize * size.width as usize + x as usize);
        image.data_mut()[i..i + 3].copy_from_slice(&rgb);
    }
}

/// A line from `a` to `b` (pixel coordinates), clipped to the image.
pub fn draw_line(image: &mut Image, a: GazePoint, b: GazePoint, rgb: [u8; 3]) {
    if !a.is_finite() || !b.is_finite() {
        return;
    }
    let (mut x0, mut y0) = (a.x.floor() as i64, a.y.floor() as i64);
    let (x1, y1) = (b.x.floor() as i64, b.y.floor() as i64);
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    // Bounded by the line length, so a far-off point cannot loop for long.
    for _ in 0..=(dx - dy).min(1 << 16) {
        put(image, x0, y0, rgb);
        if x0 == x1 && y0 == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x0 += sx;
        }
        if e2 <= dx {
            err += dx;
            y0 += sy;
        }
    }
}

/// A polyline through `points`.
pub fn draw_polyline(image: &mut Image, points: &[GazePoint], rgb: [u8; 3]) {
    for pair in points.windows(2) {
        draw_line(image, pair[0], pair[1], rgb);
    }
}

/// An "x"-free plus-shaped cross of half-size `arm` pixels, two pixels thick.
pub fn draw_cross(image: &mut Image, at: GazePoint, arm: f32, rgb: [u8; 3]) {
    for offset in [0.0, 1.0] {
        draw_line(
            image,
            GazePoint::new(at.x - arm, at.y + offset),
            GazePoint::new(at.x + arm, at.y + offset),
            rgb,
        );
        draw_line(
            image,
            GazePoint::new(at.x + offset, at.y - arm),
            GazePoint::new(at.x + offset, at.y + arm),
            rgb,
        );
    }
}

/// Tiles of equal size in a grid with `columns` columns and a `gap`-pixel white border.
pub fn contact_sheet(tiles: &[Image], columns: usize) -> Result<Image> {
    let Some(first) = tiles.first() else {
        return Err(CoreError::invalid(
            "a contact sheet needs at least one tile",
        ));
    };
    let tile = first.size();
    if tiles.iter().any(|t| t.size() != tile) || columns == 0 {
        return Err(CoreError::invalid(
            "contact sheet tiles must share one size, and columns must be positive",
        ));
    }
    let gap = 4usize;
    let rows = tiles.len().div_ceil(columns);
    let width = columns * (tile.width as usize + gap) + gap;
    let height = rows * (tile.height as usize + gap) + gap;
    let mut sheet = Image::new(
        ImageSize::new(width as u32, height as u32)?,
        vec![255; width * height * 3],
    )?;
    let tw = tile.width as usize;
    for (i, t) in tiles.iter().enumerate() {
        let (ox, oy) = (
            gap + (i % columns) * (tw + gap),
            gap + (i / columns) * (tile.height as usize + gap),
        );
        for y in 0..tile.height as usize {
            let src = &t.data()[3 * y * tw..3 * (y + 1) * tw];
            let start = 3 * ((oy + y) * width + ox);
            sheet.data_mut()[start..start + 3 * tw].copy_from_slice(src);
        }
    }
    Ok(sheet)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawing_touches_the_expected_pixels() {
        let mut img = Image::black(ImageSize::new(10, 10).unwrap());
        draw_line(
            &mut img,
            GazePoint::new(0.5, 0.5),
            GazePoint::new(9.5, 9.5),
            [255, 0, 0],
        );
        for i in 0..10 {
            assert_eq!(img.data()[3 * (i * 10 + i)], 255);
        }
        assert_eq!(img.data()[3 * 9], 0);
        let big = upscale(&img, 3);
        assert_eq!(big.size().width, 30);
        assert_eq!(big.data()[3 * (2 * 30 + 2)], 255);
        let sheet = contact_sheet(&[img.clone(), img], 2).unwrap();
        assert_eq!(sheet.size().width, 2 * 14 + 4);
        // Off-image points are clipped, not a panic.
        draw_cross(
            &mut big.clone(),
            GazePoint::new(-50.0, 1e6),
            3.0,
            [0, 255, 0],
        );
    }
}
