//! Sinusoidal embedding of the flow-matching time, with periods log-spaced between
//! 4e-3 and 4.0 as in openpi's pi0.

use burn::prelude::*;

/// Shortest and longest period of the embedding.
pub const MIN_PERIOD: f64 = 4e-3;
pub const MAX_PERIOD: f64 = 4.0;

/// `[sin(2 pi t / p_i), cos(2 pi t / p_i)]` for `width / 2` log-spaced periods.
///
/// # Shapes
/// - time: `[batch]` -> `[batch, width]` (width even)
pub fn time_embedding(time: Tensor<1>, width: usize) -> Tensor<2> {
    let half = width / 2;
    let device = time.device();
    let scales: Vec<f32> = (0..half)
        .map(|i| {
            let fraction = if half > 1 {
                i as f64 / (half - 1) as f64
            } else {
                0.0
            };
            let period = MIN_PERIOD * (MAX_PERIOD / MIN_PERIOD).powf(fraction);
            (std::f64::consts::TAU / period) as f32
        })
        .collect();
    let b = time.dims()[0];
    let angles = time
        .reshape([b, 1])
        .mul(Tensor::<1>::from_floats(scales.as_slice(), &device).reshape([1, half]));
    Tensor::cat(vec![angles.clone().sin(), angles.cos()], 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedding_values_follow_the_formula() {
        let device = Device::flex();
        let e = time_embedding(Tensor::<1>::from_floats([0.0, 0.25], &device), 8);
        let v: Vec<f32> = e.into_data().try_to_vec().unwrap();
        // t = 0: sines 0, cosines 1.
        assert_eq!(&v[..4], &[0.0; 4]);
        assert_eq!(&v[4..8], &[1.0; 4]);
        // t = 0.25 at the longest period (4.0): sin(2 pi / 16).
        assert!((v[8 + 3] - (std::f32::consts::TAU / 16.0).sin()).abs() < 1e-6);
    }
}
