//! 95% intervals for success rates: the Wilson score interval, which stays inside [0, 1]
//! and is sensible at 0/n and n/n, where the normal approximation collapses.

use serde::{Deserialize, Serialize};

/// z for a two-sided 95% interval.
const Z95: f64 = 1.959_963_984_540_054;

/// A rate with its 95% Wilson interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    pub successes: usize,
    pub trials: usize,
    pub rate: f64,
    pub low: f64,
    pub high: f64,
}

impl Rate {
    pub fn wilson(successes: usize, trials: usize) -> Rate {
        if trials == 0 {
            return Rate {
                successes,
                trials,
                rate: 0.0,
                low: 0.0,
                high: 1.0,
            };
        }
        let n = trials as f64;
        let p = successes as f64 / n;
        let z2 = Z95 * Z95;
        let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
        let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
        Rate {
            successes,
            trials,
            rate: p,
            // Exact at the ends (rounding would give 0.9999999999999999).
            low: if successes == 0 {
                0.0
            } else {
                (centre - half).max(0.0)
            },
            high: if successes == trials {
                1.0
            } else {
                (centre + half).min(1.0)
            },
        }
    }

    /// `7/20 (35%, 18-57%)`.
    pub fn cell(&self) -> String {
        format!(
            "{}/{} ({:.0}%, {:.0}-{:.0}%)",
            self.successes,
            self.trials,
            100.0 * self.rate,
            100.0 * self.low,
            100.0 * self.high
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_published_wilson_values() {
        // 7 of 20: Wilson 95% interval (0.181, 0.567) (e.g. statsmodels proportion_confint,
        // method="wilson").
        let r = Rate::wilson(7, 20);
        assert!(
            (r.low - 0.1812).abs() < 1e-3 && (r.high - 0.5671).abs() < 1e-3,
            "{r:?}"
        );
        let zero = Rate::wilson(0, 10);
        assert_eq!(zero.low, 0.0);
        assert!((zero.high - 0.2775).abs() < 1e-3, "{zero:?}");
        let all = Rate::wilson(10, 10);
        assert!(
            (all.low - 0.7225).abs() < 1e-3 && all.high == 1.0,
            "{all:?}"
        );
        assert_eq!(Rate::wilson(0, 0).high, 1.0);
    }
}
