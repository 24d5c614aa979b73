//! Small numerical building blocks with their validity ranges.

/// `e^x` for `x` in `[-708, 0]`, written so that the compiler vectorizes it (no table, no call):
/// Cody-Waite reduction `x = n ln2 + r`, `|r| <= ln2 / 2`, a degree-13 Taylor polynomial for
/// `e^r` (truncation `r^14 / 14! < 4.3e-18`), and `2^n` built from the exponent bits; `n` is
/// found with the round-to-nearest shift trick (`x log2(e) + 1.5 * 2^52`) so no float-to-int
/// conversion is needed. Relative error below 2 ulp on `[-708, 0]` (tested against `libm::exp`).
/// Inputs below -708 must be clamped by the caller (the result is then meaningless but finite).
#[inline(always)]
pub fn exp_neg(x: f64) -> f64 {
    const SHIFT: f64 = 6755399441055744.0; // 1.5 * 2^52
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.93147180369123816490e-01;
    const LN2_LO: f64 = 1.90821492927058770002e-10;
    let t = x * LOG2E + SHIFT;
    let nf = t - SHIFT;
    let r = (x - nf * LN2_HI) - nf * LN2_LO;
    // Horner, Taylor coefficients 1/k!
    let mut p = 1.0 / 6227020800.0; // 1/13!
    p = p * r + 1.0 / 479001600.0;
    p = p * r + 1.0 / 39916800.0;
    p = p * r + 1.0 / 3628800.0;
    p = p * r + 1.0 / 362880.0;
    p = p * r + 1.0 / 40320.0;
    p = p * r + 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    let n = (t.to_bits() as i64).wrapping_sub(SHIFT.to_bits() as i64);
    let scale = f64::from_bits(((n + 1023) << 52) as u64);
    p * scale
}

/// `erf(s) / s` by its Maclaurin series, `2/sqrt(pi) sum_n (-1)^n s^(2n) / (n! (2n+1))`;
/// for `0 <= s <= 0.5` (the terms fall below 1e-18 relative after 13 terms).
pub fn erf_over_s_series(s: f64) -> f64 {
    let s2 = s * s;
    let mut term = 1.0; // (-1)^n s^(2n) / n!
    let mut sum = 0.0;
    for n in 0..16 {
        sum += term / (2 * n + 1) as f64;
        term *= -s2 / (n + 1) as f64;
    }
    sum * std::f64::consts::FRAC_2_SQRT_PI
}
