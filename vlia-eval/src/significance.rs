//! Is one variant's success rate higher than another's? The one-sided Fisher exact test on
//! their 2x2 table of successes and failures (statrs' port of scipy's `fisher_exact`),
//! the test the paper's comparisons of a few dozen episodes call for.

use statrs::stats_tests::{Alternative, fishers_exact};

use crate::interval::Rate;

/// The p-value of "`better` succeeds more often than `than`": the one-sided Fisher exact
/// test on `[[better successes, better failures], [than successes, than failures]]`, as
/// scipy's `fisher_exact(table, alternative="greater")`. `None` when a side ran no trial
/// or claims more successes than trials.
pub fn fisher_greater(better: &Rate, than: &Rate) -> Option<f64> {
    if better.trials == 0 || than.trials == 0 {
        return None;
    }
    let failures = |r: &Rate| r.trials.checked_sub(r.successes);
    let table = [
        better.successes as u64,
        failures(better)? as u64,
        than.successes as u64,
        failures(than)? as u64,
    ];
    fishers_exact(&table, Alternative::Greater).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_trials_or_impossible_counts_have_no_p_value() {
        assert_eq!(
            fisher_greater(&Rate::wilson(0, 0), &Rate::wilson(1, 5)),
            None
        );
        assert_eq!(
            fisher_greater(&Rate::wilson(6, 5), &Rate::wilson(1, 5)),
            None
        );
    }

    #[test]
    fn equal_rates_are_no_evidence_and_swapping_sides_mirrors_the_tail() {
        let p = fisher_greater(&Rate::wilson(10, 20), &Rate::wilson(10, 20)).unwrap();
        assert!(p > 0.5, "{p}");
        let ours = Rate::wilson(28, 50);
        let theirs = Rate::wilson(7, 50);
        let greater = fisher_greater(&ours, &theirs).unwrap();
        let reverse = fisher_greater(&theirs, &ours).unwrap();
        assert!(greater < 1e-4, "{greater}");
        assert!(reverse > 0.99, "{reverse}");
    }
}
