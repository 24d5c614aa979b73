//! The numerical set-up the operator sets depend on: check and equivalent surface radii, the
//! pseudo-inverses' singular-value cut, the SVDs' task count, and the CPU features the blocked
//! products dispatch on. A leaf module: [`crate::ops`] builds the operators with these values and
//! [`crate::cache`] writes them into every stored set's key, so that a set computed with other
//! values is never loaded; neither module imports the other for them.

use std::sync::OnceLock;

/// Half-width of the inner surface, in box half-widths: the upward equivalent and the downward
/// check surface.
pub const R_INNER: f64 = 1.05;
/// Half-width of the outer surface, in box half-widths: the upward check and the downward
/// equivalent surface.
pub const R_OUTER: f64 = 2.95;
/// Tasks of the SVDs (fixed, see [`crate::ops::pinv`]).
pub const SVD_TASKS: usize = 2;
/// Relative singular-value cut of the pseudo-inverses, by surface order (measured with
/// `examples/fitexp.rs` and whole-FMM runs against the direct sum, `validation/fmm/`): keeping
/// more singular values lets the equivalent density oscillate between the check points, which
/// costs accuracy at low order, while at high order the cut itself is the error floor.
/// p <= 10: 1e-9; p 11, 12: 1e-12; p >= 13: 1e-14 (20k disc points, leaf 200: p 10 1.9e-8 with
/// 1e-9 against 1.1e-7 with 1e-14; p 14 2.1e-11 with 1e-14 against 9.0e-10 with 1e-9).
pub fn rcond(p: usize) -> f64 {
    match p {
        0..=10 => 1e-9,
        11..=12 => 1e-12,
        _ => 1e-14,
    }
}

/// AVX-512F + FMA available (checked once).
pub fn avx512_ok() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static OK: OnceLock<bool> = OnceLock::new();
        *OK.get_or_init(|| is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// AVX2 + FMA available (checked once).
pub fn simd_ok() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static OK: OnceLock<bool> = OnceLock::new();
        *OK.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
