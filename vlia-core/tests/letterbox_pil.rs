//! The letterbox against PIL: `fixtures/letterbox_pil.json` holds openpi-style
//! resize-with-pad outputs computed with Pillow (`fixtures/letterbox_pil.py`) for
//! downscaled wide, downscaled tall and upscaled images.

use vlia_core::letterbox::Letterbox;
use vlia_core::{Image, ImageSize};

/// The fixture script's input: noise plus a ramp.
fn pattern(height: u32, width: u32) -> Image {
    let mut data = Vec::with_capacity((height * width * 3) as usize);
    for y in 0..height {
        for x in 0..width {
            for c in 0..3 {
                data.push(((x * 37 + y * 91 + c * 53 + (x * y) % 29) % 256) as u8);
            }
        }
    }
    Image::new(ImageSize::new(width, height).unwrap(), data).unwrap()
}

#[test]
fn resize_with_pad_matches_pillow_bilinear_to_one_grey_level() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/letterbox_pil.json"
    ))
    .unwrap();
    let fixture: serde_json::Value = serde_json::from_str(&text).unwrap();
    let cases = fixture["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    for case in cases {
        let dims = |key: &str| {
            let v = case[key].as_array().unwrap();
            (v[0].as_u64().unwrap() as u32, v[1].as_u64().unwrap() as u32)
        };
        let ((sh, sw), (th, tw)) = (dims("source"), dims("target"));
        let want: Vec<u8> = case["pixels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as u8)
            .collect();
        let source = pattern(sh, sw);
        let letterbox = Letterbox::new(source.size(), ImageSize::new(tw, th).unwrap());
        let got = letterbox.apply(&source);
        assert_eq!(got.data().len(), want.len());
        let diffs: Vec<i32> = got
            .data()
            .iter()
            .zip(&want)
            .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
            .collect();
        let worst = diffs.iter().max().copied().unwrap();
        let off = diffs.iter().filter(|&&d| d > 0).count();
        println!(
            "{sh}x{sw} -> {th}x{tw}: max |diff| {worst}, {off} of {} bytes differ",
            diffs.len()
        );
        assert!(
            worst <= 1,
            "{sh}x{sw} -> {th}x{tw}: a byte differs from PIL by {worst}"
        );
    }
}
