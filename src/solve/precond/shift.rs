//! The diagonal shift `a` of the preconditioner's `a I - L - ...`, kept away from the values
//! where `P` is singular: shared by the local level ([`super::local`]) and the coarse one
//! ([`super::coarse`]), which both shift their operators the same way.

/// Smallest diagonal shift, relative to `|L|` (keeps `P` invertible on rigid translations).
pub const MIN_SHIFT: f64 = 1e-6;

/// The shift `a` of `P` kept away from the singular values: at least [`MIN_SHIFT`] `|L|`, and
/// not at an eigenvalue of `L` (where `P` is exactly singular on a rigid translation).
pub fn shifted(a: f64, l: &crate::Mat3) -> f64 {
    let lnorm = l.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs())).max(1.0);
    let mut a = a.max(MIN_SHIFT * lnorm);
    if (0..3).any(|k| (a - l[k][k]).abs() < 1e-3 * lnorm) {
        a += 2e-3 * lnorm;
    }
    a
}
