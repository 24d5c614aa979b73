//! Small numerical building blocks with their validity ranges.
#![allow(clippy::excessive_precision)]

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

/// Lower end of the interval of [`erfcx_cheb`].
pub const ERFCX_A: f64 = 0.5;
/// Upper end of the interval of [`erfcx_cheb`].
pub const ERFCX_B: f64 = 6.33;

/// Chebyshev coefficients of `erfcx(s) = e^(s^2) erfc(s)` on `[ERFCX_A, ERFCX_B]`, degree 32,
/// computed at the 33 Chebyshev nodes in 40-digit arithmetic (mpmath); truncation below 1e-18,
/// float64 Clenshaw evaluation within 6e-16 relative on the whole interval (tested).
#[rustfmt::skip]
pub const ERFCX_CHEB: [f64; 33] = [
    2.3956460780856635408e-1,
    -2.1793072151842327327e-1,
    9.4237132004365907411e-2,
    -3.9001648444071561765e-2,
    1.5527514833922270365e-2,
    -5.9703370118910300733e-3,
    2.2241086861879317069e-3,
    -8.048407042600668916e-4,
    2.8353874805677187542e-4,
    -9.7425559697360188294e-5,
    3.2703089793540481419e-5,
    -1.0739092150069137426e-5,
    3.454169011233662527e-6,
    -1.0894084043416417966e-6,
    3.3723478546641153016e-7,
    -1.0255320540373406556e-7,
    3.0660956126983591239e-8,
    -9.0189255819413596471e-9,
    2.6118157955524310533e-9,
    -7.4509431362896181429e-10,
    2.0950890924017652739e-10,
    -5.8095104274819643515e-11,
    1.5893858886885585786e-11,
    -4.2920465595637932526e-12,
    1.1445222253543378706e-12,
    -3.0149253261989875766e-13,
    7.8483550831759323431e-14,
    -2.0196593882350760748e-14,
    5.1394158226359309062e-15,
    -1.2936371373993808038e-15,
    3.2212744619648661719e-16,
    -7.9151549241973348233e-17,
    1.8258632383796863687e-17,
];

/// `erfcx(s) = e^(s^2) erfc(s)` for `s` in `[0.5, 6.33]` by Clenshaw's recurrence on
/// [`ERFCX_CHEB`]; branch-free so that it vectorizes. Outside the interval: meaningless.
#[inline(always)]
pub fn erfcx_cheb(s: f64) -> f64 {
    let t = (2.0 * s - (ERFCX_A + ERFCX_B)) / (ERFCX_B - ERFCX_A);
    let t2 = 2.0 * t;
    let mut b1 = 0.0;
    let mut b2 = 0.0;
    let mut j = ERFCX_CHEB.len() - 1;
    while j > 0 {
        let b0 = t2 * b1 - b2 + ERFCX_CHEB[j];
        b2 = b1;
        b1 = b0;
        j -= 1;
    }
    t * b1 - b2 + ERFCX_CHEB[0]
}
