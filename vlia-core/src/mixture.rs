//! Mixing data sources by share, as post-training mixes human and robot samples 1:1
//! whatever their sizes. Every draw comes from the caller's seeded RNG.

use rand::{Rng, RngExt};

use crate::error::{CoreError, Result};

/// Draws (source, item) pairs: the source with probability proportional to its weight,
/// then an item uniformly within it.
#[derive(Clone, Debug, PartialEq)]
pub struct MixtureSampler {
    /// Cumulative normalised weights.
    cumulative: Vec<f64>,
    sizes: Vec<usize>,
}

impl MixtureSampler {
    /// `sources` are (weight, number of items). Sources of weight 0 are never drawn;
    /// a source with positive weight and no items, negative or non-finite weights, or no
    /// positive weight at all are errors.
    pub fn new(sources: &[(f64, usize)]) -> Result<Self> {
        let mut total = 0.0;
        for (i, &(w, n)) in sources.iter().enumerate() {
            if !(w.is_finite() && w >= 0.0) {
                return Err(CoreError::invalid(format!(
                    "source {i} has weight {w}; weights must be finite and >= 0"
                )));
            }
            if w > 0.0 && n == 0 {
                return Err(CoreError::invalid(format!(
                    "source {i} has weight {w} but no items"
                )));
            }
            total += w;
        }
        if total <= 0.0 {
            return Err(CoreError::invalid(
                "a mixture needs at least one source with positive weight",
            ));
        }
        let mut acc = 0.0;
        let cumulative = sources
            .iter()
            .map(|&(w, _)| {
                acc += w / total;
                acc
            })
            .collect();
        Ok(MixtureSampler {
            cumulative,
            sizes: sources.iter().map(|&(_, n)| n).collect(),
        })
    }

    /// One draw.
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, usize) {
        let u: f64 = rng.random();
        // Zero-weight sources repeat the previous cumulative value and are never the first
        // above `u`; the fallback covers rounding in the last cumulative value.
        let last = self.cumulative.len() - 1;
        let source = self.cumulative.iter().position(|&c| u < c).unwrap_or(last);
        let source = (0..=source)
            .rev()
            .find(|&i| self.sizes[i] > 0 && (i == 0 || self.cumulative[i] > self.cumulative[i - 1]))
            .unwrap_or(source);
        (source, rng.random_range(0..self.sizes[source]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn one_to_one_whatever_the_sizes() {
        // 50 human clips' worth of frames against 10 robot demos' worth.
        let sampler = MixtureSampler::new(&[(0.5, 6000), (0.5, 900)]).unwrap();
        let mut rng = StdRng::seed_from_u64(0);
        let draws: Vec<_> = (0..20_000).map(|_| sampler.draw(&mut rng)).collect();
        let robot = draws.iter().filter(|d| d.0 == 1).count() as f64 / draws.len() as f64;
        assert!((robot - 0.5).abs() < 0.02, "{robot}");
        assert!(draws.iter().all(|&(s, i)| i < [6000, 900][s]));
        // Same seed, same draws.
        let mut again = StdRng::seed_from_u64(0);
        assert_eq!(
            draws[..100],
            (0..100)
                .map(|_| sampler.draw(&mut again))
                .collect::<Vec<_>>()[..]
        );
        // A zero-weight source is never drawn.
        let only_human = MixtureSampler::new(&[(1.0, 10), (0.0, 5)]).unwrap();
        assert!((0..1000).all(|_| only_human.draw(&mut rng).0 == 0));
    }

    #[test]
    fn bad_mixtures_are_errors() {
        assert!(MixtureSampler::new(&[(0.5, 10), (0.5, 0)]).is_err());
        assert!(MixtureSampler::new(&[(-1.0, 10)]).is_err());
        assert!(MixtureSampler::new(&[(0.0, 10)]).is_err());
        assert!(MixtureSampler::new(&[]).is_err());
    }
}
