//! The `fourier` start of the intention embedding table: each token's row is a set of
//! sines and cosines of the normalised point it names, at frequencies from one period
//! over the image up to the bins' own resolution, so that nearby bins start close and a
//! bin no training sample used still encodes a place.

use vlia_core::{ImageSize, IntentionHead, Result};

/// The `[num_classes * width]` table (row-major) for `head`, each row with RMS `rms`.
/// Class `c` names the point its tokens decode to when every token is `c` (an axis bin:
/// the same coordinate on both axes; a grid cell: its centre).
pub fn fourier_table(head: &dyn IntentionHead, width: usize, rms: f64) -> Result<Vec<f32>> {
    let classes = head.num_classes();
    let unit = ImageSize::new(1024, 1024)?;
    let frequencies = width / 4;
    // Geometric from 1 to classes / 2 half-periods over the image: the finest resolves
    // neighbouring bins, the coarsest separates the halves of the image.
    let top = (classes as f64 / 2.0).max(1.0);
    let mut table = vec![0.0f32; classes * width];
    for class in 0..classes {
        let point = head.decode(&vec![class as u32; head.tokens_per_intention()], unit)?;
        let (u, v) = (f64::from(point.x) / 1024.0, f64::from(point.y) / 1024.0);
        let row = &mut table[class * width..(class + 1) * width];
        for j in 0..frequencies {
            let f = if frequencies > 1 {
                top.powf(j as f64 / (frequencies - 1) as f64)
            } else {
                1.0
            };
            let phase = std::f64::consts::PI * f;
            // Sines and cosines have mean square 1/2: scale to the requested RMS.
            let scale = rms * std::f64::consts::SQRT_2;
            row[4 * j] = (scale * (phase * u).sin()) as f32;
            row[4 * j + 1] = (scale * (phase * u).cos()) as f32;
            row[4 * j + 2] = (scale * (phase * v).sin()) as f32;
            row[4 * j + 3] = (scale * (phase * v).cos()) as f32;
        }
    }
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::intention::AxisBins;

    fn row(table: &[f32], width: usize, c: usize) -> &[f32] {
        &table[c * width..(c + 1) * width]
    }

    fn distance(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f32>()
            .sqrt()
    }

    #[test]
    fn neighbouring_bins_start_closer_than_distant_ones_at_the_requested_scale() {
        let head = AxisBins::new(32);
        let width = 64;
        let table = fourier_table(&head, width, 0.125).unwrap();
        for c in 0..32 {
            let r = row(&table, width, c);
            let rms = (r.iter().map(|x| x * x).sum::<f32>() / width as f32).sqrt();
            assert!((rms - 0.125).abs() < 0.02, "class {c}: rms {rms}");
        }
        let near = distance(row(&table, width, 10), row(&table, width, 11));
        let far = distance(row(&table, width, 10), row(&table, width, 26));
        assert!(near < 0.6 * far, "near {near} far {far}");
        // Every row differs from every other.
        for a in 0..32 {
            for b in a + 1..32 {
                assert!(distance(row(&table, width, a), row(&table, width, b)) > 1e-3);
            }
        }
    }
}
