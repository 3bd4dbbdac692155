//! The comparisons' p-values against SciPy's `fisher_exact(alternative="greater")`
//! (fixture written by `tests/fixtures/fisher_exact.py`).

use serde::Deserialize;
use vlia_eval::interval::Rate;
use vlia_eval::significance::fisher_greater;

#[derive(Deserialize)]
struct Case {
    a_successes: usize,
    a_trials: usize,
    b_successes: usize,
    b_trials: usize,
    p_greater: f64,
}

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[test]
fn one_sided_p_values_match_scipy() {
    let fixture: Fixture =
        serde_json::from_str(include_str!("fixtures/fisher_exact.json")).unwrap();
    assert!(fixture.cases.len() >= 15);
    for c in &fixture.cases {
        let p = fisher_greater(
            &Rate::wilson(c.a_successes, c.a_trials),
            &Rate::wilson(c.b_successes, c.b_trials),
        )
        .unwrap();
        // Both sum hypergeometric terms in f64: relative 1e-9, absolute 1e-12.
        let tolerance = 1e-9 * c.p_greater + 1e-12;
        assert!(
            (p - c.p_greater).abs() <= tolerance,
            "{}/{} vs {}/{}: {p} against SciPy's {}",
            c.a_successes,
            c.a_trials,
            c.b_successes,
            c.b_trials,
            c.p_greater
        );
    }
}
