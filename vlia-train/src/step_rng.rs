//! Per-step random streams. Every random draw of training step `s` (batch choice,
//! augmentation, flow noise and times, intention dropout) comes from a generator seeded
//! by (run seed, s), so a resumed run draws exactly what an uninterrupted one would have
//! without storing generator internals (rand's `StdRng` does not expose them).

use rand::SeedableRng;
use rand::rngs::StdRng;

/// The generator of step `step` of a run seeded with `seed`.
pub fn step_rng(seed: u64, step: usize) -> StdRng {
    // SplitMix64-style mixing so that neighbouring (seed, step) pairs give unrelated seeds.
    let mut z = seed ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    StdRng::seed_from_u64(z ^ (z >> 31))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_repeat_and_differ() {
        let draw = |seed, step| step_rng(seed, step).random::<u64>();
        assert_eq!(draw(1, 7), draw(1, 7));
        assert_ne!(draw(1, 7), draw(1, 8));
        assert_ne!(draw(1, 7), draw(2, 7));
    }
}
