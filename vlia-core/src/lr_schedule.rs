//! Linear warm-up then cosine decay, as openpi and the GazeVLA authors train.

/// The learning rate at `step` (0-based): rising linearly from `peak / warmup` to `peak`
/// over `warmup` steps, then following a cosine from `peak` down to `floor` at `total`.
pub fn warmup_cosine(step: usize, warmup: usize, total: usize, peak: f64, floor: f64) -> f64 {
    if warmup > 0 && step < warmup {
        return peak * (step + 1) as f64 / warmup as f64;
    }
    let decay_steps = total.saturating_sub(warmup).max(1);
    let progress = ((step - warmup.min(step)) as f64 / decay_steps as f64).min(1.0);
    floor + (peak - floor) * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rises_peaks_and_decays_to_the_floor() {
        let lr = |s| warmup_cosine(s, 10, 110, 1e-3, 1e-5);
        assert!((lr(0) - 1e-4).abs() < 1e-12);
        assert!((lr(9) - 1e-3).abs() < 1e-12);
        assert!((lr(10) - 1e-3).abs() < 1e-12);
        assert!((lr(60) - (1e-5 + (1e-3 - 1e-5) * 0.5)).abs() < 1e-12);
        assert!((lr(110) - 1e-5).abs() < 1e-12);
        assert!((lr(500) - 1e-5).abs() < 1e-12);
        assert!((1..110).all(|s| lr(s) <= lr(s - 1) || s <= 10));
        assert_eq!(warmup_cosine(0, 0, 0, 2.0, 0.0), 2.0);
    }
}
