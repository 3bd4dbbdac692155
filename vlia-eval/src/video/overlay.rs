//! What is drawn over a rollout frame: rings and squares for points, filled strips, and
//! text (plotters onto the frame's own bytes, with the bundled DejaVu font). Lines are
//! vlia-sim's preview primitives.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use vlia_core::{GazePoint, Image};
use vlia_sim::preview::{draw_line, draw_polyline};
use vlia_train::error::{Result, RunError};

pub const INTENTION: [u8; 3] = [255, 220, 0];
pub const GIVEN_INTENTION: [u8; 3] = [255, 255, 255];
pub const NAMED_OBJECT: [u8; 3] = [0, 220, 255];
pub const LEFT_ARM: [u8; 3] = [235, 70, 210];
pub const RIGHT_ARM: [u8; 3] = [255, 140, 0];
pub const SUCCESS: [u8; 3] = [60, 210, 90];
pub const FAILURE: [u8; 3] = [240, 60, 60];
pub const TEXT: [u8; 3] = [245, 245, 245];

/// A ring of `radius` pixels, two pixels thick, centred on `at`.
pub fn draw_ring(image: &mut Image, at: GazePoint, radius: f32, rgb: [u8; 3]) {
    for r in [radius, radius + 1.0] {
        let points: Vec<GazePoint> = (0..=48)
            .map(|k| {
                let a = k as f32 / 48.0 * std::f32::consts::TAU;
                GazePoint::new(at.x + r * a.cos(), at.y + r * a.sin())
            })
            .collect();
        draw_polyline(image, &points, rgb);
    }
}

/// The outline of a square of half-side `half` pixels centred on `at`.
pub fn draw_square(image: &mut Image, at: GazePoint, half: f32, rgb: [u8; 3]) {
    let corner = |dx: f32, dy: f32| GazePoint::new(at.x + dx * half, at.y + dy * half);
    let ring = [
        corner(-1.0, -1.0),
        corner(1.0, -1.0),
        corner(1.0, 1.0),
        corner(-1.0, 1.0),
        corner(-1.0, -1.0),
    ];
    draw_polyline(image, &ring, rgb);
}

/// A short vertical tick from `(x, y0)` to `(x, y1)`.
pub fn draw_tick(image: &mut Image, x: f32, y0: f32, y1: f32, rgb: [u8; 3]) {
    draw_line(image, GazePoint::new(x, y0), GazePoint::new(x, y1), rgb);
}

/// Blends `rgb` at `opacity` over rows `y0..y1`, columns `x0..x1` (clipped).
pub fn fill_rect(
    image: &mut Image,
    (x0, y0): (u32, u32),
    (x1, y1): (u32, u32),
    rgb: [u8; 3],
    opacity: f32,
) {
    let size = image.size();
    let (x1, y1) = (x1.min(size.width), y1.min(size.height));
    let width = size.width as usize;
    let data = image.data_mut();
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 3 * (y as usize * width + x as usize);
            for c in 0..3 {
                let v = f32::from(data[i + c]) * (1.0 - opacity) + f32::from(rgb[c]) * opacity;
                data[i + c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Where a line of text is anchored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    TopLeft,
    TopRight,
}

/// Draws `text` at `(x, y)` in `px`-pixel type.
pub fn draw_text(
    image: &mut Image,
    text: &str,
    (x, y): (i32, i32),
    px: u32,
    rgb: [u8; 3],
    anchor: Anchor,
) -> Result<()> {
    crate::figures::register_font();
    let size = image.size();
    let pos = match anchor {
        Anchor::TopLeft => Pos::new(HPos::Left, VPos::Top),
        Anchor::TopRight => Pos::new(HPos::Right, VPos::Top),
    };
    let style = ("sans-serif", px)
        .into_font()
        .color(&RGBColor(rgb[0], rgb[1], rgb[2]))
        .pos(pos);
    let root =
        BitMapBackend::with_buffer(image.data_mut(), (size.width, size.height)).into_drawing_area();
    let drawn = root
        .draw(&Text::new(text.to_string(), (x, y), style))
        .and_then(|()| root.present());
    drawn.map_err(|e| RunError::Invalid(format!("cannot draw text on a video frame: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use vlia_core::ImageSize;

    fn pixel(image: &Image, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y * image.size().width + x) as usize;
        [image.data()[i], image.data()[i + 1], image.data()[i + 2]]
    }

    #[test]
    fn ring_square_and_text_land_where_asked() {
        let mut image = Image::black(ImageSize::new(120, 80).unwrap());
        draw_ring(&mut image, GazePoint::new(60.0, 40.0), 10.0, INTENTION);
        assert_eq!(pixel(&image, 70, 40), INTENTION);
        assert_eq!(pixel(&image, 60, 30), INTENTION);
        assert_eq!(
            pixel(&image, 60, 40),
            [0, 0, 0],
            "a ring leaves its centre alone"
        );
        draw_square(&mut image, GazePoint::new(20.0, 20.0), 5.0, NAMED_OBJECT);
        assert_eq!(pixel(&image, 15, 15), NAMED_OBJECT);
        assert_eq!(pixel(&image, 20, 20), [0, 0, 0]);
        fill_rect(&mut image, (0, 70), (200, 80), [200, 100, 0], 0.5);
        assert_eq!(pixel(&image, 5, 75), [100, 50, 0]);
        let before = image.clone();
        draw_text(&mut image, "success", (2, 2), 14, TEXT, Anchor::TopLeft).unwrap();
        let changed: Vec<u32> = (0..60)
            .flat_map(|x| (0..20).map(move |y| (x, y)))
            .filter(|&(x, y)| pixel(&image, x, y) != pixel(&before, x, y))
            .map(|(x, _)| x)
            .collect();
        assert!(changed.len() > 20, "text drew {} pixels", changed.len());
        assert!(changed.iter().all(|&x| x < 60));
        // Off-frame points and text are clipped, not a panic.
        draw_ring(&mut image, GazePoint::new(-500.0, 1e6), 10.0, INTENTION);
        draw_text(&mut image, "far", (5000, -40), 14, TEXT, Anchor::TopRight).unwrap();
    }
}
