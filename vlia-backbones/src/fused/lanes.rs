//! The arithmetic of the fused kernels in a form the compiler vectorises: an exponential
//! from adds, products and bit operations, and reductions over eight independent lanes.
//!
//! Why by hand: libm's `expf` is a call per element that no loop around it can vectorise,
//! and a float sum written as one running total cannot be reordered into SIMD lanes. The
//! row loops that use these ([`super::map_rows`], [`super::backward_rows`]) are compiled
//! twice, for baseline x86-64 and for AVX2 + FMA chosen at run time (the `multiversion`
//! crate), and these functions are inlined into both. No step fuses a product and a sum
//! and every reduction has a fixed order, so both builds give the same bits.

/// Lanes of the reductions: one AVX2 register of `f32`.
const LANES: usize = 8;

/// `round(x)` for `|x| < 2^22`: adding 1.5 * 2^23 leaves no fraction bits.
const ROUNDING: f32 = 12_582_912.0;
/// ln 2 split so that `n * LN2_HIGH` is exact for the `n` that occur (Cody and Waite).
const LN2_HIGH: f32 = 0.693_359_4;
const LN2_LOW: f32 = -2.121_944_4e-4;
/// Below this `exp` is 0 in f32 (the smallest subnormal is `exp(-103.28)`); above the
/// upper bound it is +inf.
const EXP_LOWEST: f32 = -104.0;
const EXP_HIGHEST: f32 = 88.8;

/// `e^x` to about 2 ulp (f32 rounding of the range reduction plus a degree-6
/// polynomial on `[-ln2/2, ln2/2]`), subnormal results included, 0 at -inf, +inf above
/// `ln(f32::MAX)`, NaN for NaN; branch-free so that loops over it vectorise.
#[inline(always)]
pub(super) fn exp(x: f32) -> f32 {
    let x = x.clamp(EXP_LOWEST, EXP_HIGHEST);
    let shifted = x * std::f32::consts::LOG2_E + ROUNDING;
    let n = shifted - ROUNDING;
    // The integer n, read from the mantissa of `shifted`.
    let k = shifted.to_bits() as i32 - ROUNDING.to_bits() as i32;
    let r = (x - n * LN2_HIGH) - n * LN2_LOW;
    // Taylor-like coefficients of (e^r - 1 - r) / r^2, fitted on the interval (Cephes).
    let mut p = 1.987_569_1e-4;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 0.166_666_65;
    p = p * r + 0.5;
    let y = p * (r * r) + r + 1.0;
    // 2^k as two factors, so that k = 128 (overflow to inf) and k < -126 (subnormal
    // results) need no special case.
    let half = k >> 1;
    let power = |e: i32| f32::from_bits(((e + 127) as u32) << 23);
    y * power(half) * power(k - half)
}

/// Sums `f` of each element over eight lanes, then the lanes pairwise.
#[inline(always)]
pub(super) fn sum_of(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut lanes = [0.0f32; LANES];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (lane, &v) in lanes.iter_mut().zip(chunk) {
            *lane += f(v);
        }
    }
    let mut total = combine(lanes, |a, b| a + b);
    for &v in rest {
        total += f(v);
    }
    total
}

/// `sum(x)` over eight lanes.
#[inline(always)]
pub(super) fn sum(x: &[f32]) -> f32 {
    sum_of(x, |v| v)
}

/// Sums `f(a_i, b_i)` over eight lanes (`a` and `b` of equal length).
#[inline(always)]
pub(super) fn sum_of_pairs(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let mut lanes = [0.0f32; LANES];
    let (chunks_a, chunks_b) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (rest_a, rest_b) = (chunks_a.remainder(), chunks_b.remainder());
    for (ca, cb) in chunks_a.zip(chunks_b) {
        for ((lane, &u), &v) in lanes.iter_mut().zip(ca).zip(cb) {
            *lane += f(u, v);
        }
    }
    let mut total = combine(lanes, |a, b| a + b);
    for (&u, &v) in rest_a.iter().zip(rest_b) {
        total += f(u, v);
    }
    total
}

/// The largest element (`f32::MIN` if none or all are smaller), over eight lanes.
#[inline(always)]
pub(super) fn max(x: &[f32]) -> f32 {
    let mut lanes = [f32::MIN; LANES];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (lane, &v) in lanes.iter_mut().zip(chunk) {
            *lane = lane.max(v);
        }
    }
    let mut max = combine(lanes, f32::max);
    for &v in rest {
        max = max.max(v);
    }
    max
}

/// The largest element where `masked` (of `x`'s length) is false, as [`max`].
#[inline(always)]
pub(super) fn max_unmasked(x: &[f32], masked: &[bool]) -> f32 {
    debug_assert_eq!(x.len(), masked.len());
    let kept = |v: f32, m: bool| if m { f32::MIN } else { v };
    let mut lanes = [f32::MIN; LANES];
    let (chunks, mask_chunks) = (x.chunks_exact(LANES), masked.chunks_exact(LANES));
    let (rest, mask_rest) = (chunks.remainder(), mask_chunks.remainder());
    for (chunk, mask) in chunks.zip(mask_chunks) {
        for ((lane, &v), &m) in lanes.iter_mut().zip(chunk).zip(mask) {
            *lane = lane.max(kept(v, m));
        }
    }
    let mut max = combine(lanes, f32::max);
    for (&v, &m) in rest.iter().zip(mask_rest) {
        max = max.max(kept(v, m));
    }
    max
}

/// The eight lanes reduced pairwise: (0+4, 1+5, 2+6, 3+7), then halves again.
#[inline(always)]
fn combine(l: [f32; LANES], op: impl Fn(f32, f32) -> f32) -> f32 {
    let (a, b, c, d) = (
        op(l[0], l[4]),
        op(l[1], l[5]),
        op(l[2], l[6]),
        op(l[3], l[7]),
    );
    op(op(a, c), op(b, d))
}

/// `out[i] = f(x[i])`.
#[inline(always)]
pub(super) fn map_into(out: &mut [f32], x: &[f32], f: impl Fn(f32) -> f32) {
    debug_assert_eq!(out.len(), x.len());
    for (o, &v) in out.iter_mut().zip(x) {
        *o = f(v);
    }
}

/// `out[i] = f(a[i], b[i])`.
#[inline(always)]
pub(super) fn map_pairs_into(out: &mut [f32], a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) {
    debug_assert!(out.len() == a.len() && a.len() == b.len());
    for ((o, &u), &v) in out.iter_mut().zip(a).zip(b) {
        *o = f(u, v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Relative error against f64's exponential over the whole f32 range, densely, and
    /// the special values.
    #[test]
    fn exp_is_within_two_ulp_everywhere() {
        let mut worst: (f64, f32) = (0.0, 0.0);
        let steps = 2_000_000;
        for i in 0..=steps {
            let x = EXP_LOWEST + (EXP_HIGHEST - EXP_LOWEST) * (i as f32 / steps as f32);
            let ours = exp(x) as f64;
            let exact = (x as f64).exp();
            if exact >= f32::MIN_POSITIVE as f64 && exact <= f32::MAX as f64 {
                // In ulps of the exact value's binade.
                let ulp = 2f64.powi((exact.log2().floor() as i32) - 23);
                let error = (ours - exact).abs() / ulp;
                if error > worst.0 {
                    worst = (error, x);
                }
            } else if exact < f32::MIN_POSITIVE as f64 {
                // Subnormal results: absolute error within a few subnormal steps.
                let step = 2f64.powi(-149);
                assert!(
                    (ours - exact).abs() <= 2.0 * step,
                    "exp({x}) = {ours}, not {exact}"
                );
            } else {
                // Past ln(f32::MAX): +inf, or f32::MAX where the exact value rounds to it.
                assert!(ours >= f32::MAX as f64, "exp({x}) = {ours} should overflow");
            }
        }
        println!("largest error: {:.3} ulp at {}", worst.0, worst.1);
        assert!(worst.0 <= 2.0, "{worst:?}");
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp(f32::MIN), 0.0);
        assert_eq!(exp(f32::INFINITY), f32::INFINITY);
        assert_eq!(exp(89.0), f32::INFINITY);
        assert!(exp(f32::NAN).is_nan());
    }

    /// The lane reductions agree with f64 sums to f32 rounding, at lengths around the
    /// lane count, and `max_unmasked` leaves out the masked elements.
    #[test]
    fn reductions_agree_with_f64() {
        for n in [0usize, 1, 7, 8, 9, 17, 76, 1000] {
            let x: Vec<f32> = (0..n)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) / 7.0)
                .collect();
            let y: Vec<f32> = (0..n)
                .map(|i| ((i * 13 % 29) as f32 - 14.0) / 3.0)
                .collect();
            let exact: f64 = x.iter().map(|&v| v as f64).sum();
            let scale = x.iter().map(|v| v.abs() as f64).sum::<f64>().max(1.0);
            assert!(
                (sum(&x) as f64 - exact).abs() <= 1e-6 * scale,
                "sum, n = {n}"
            );
            let exact_dot: f64 = x.iter().zip(&y).map(|(&a, &b)| a as f64 * b as f64).sum();
            let dot = sum_of_pairs(&x, &y, |a, b| a * b) as f64;
            assert!((dot - exact_dot).abs() <= 1e-5 * scale, "dot, n = {n}");
            let squares = sum_of(&x, |v| v * v) as f64;
            let exact_squares: f64 = x.iter().map(|&v| (v as f64).powi(2)).sum();
            assert!((squares - exact_squares).abs() <= 1e-6 * exact_squares.max(1.0));
            let masked: Vec<bool> = (0..n).map(|i| i % 3 == 1).collect();
            let kept = x.iter().zip(&masked).filter(|(_, m)| !**m);
            let expected = kept.fold(f32::MIN, |m, (&v, _)| m.max(v));
            assert_eq!(max_unmasked(&x, &masked), expected, "masked max, n = {n}");
            assert_eq!(
                max(&x),
                x.iter().fold(f32::MIN, |m, &v| m.max(v)),
                "max, n = {n}"
            );
        }
        assert_eq!(max_unmasked(&[1.0, 2.0], &[true, true]), f32::MIN);
    }
}
