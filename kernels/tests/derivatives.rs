//! `Regularized::dyadic_and_derivatives` against central differences of `coefficients`, in
//! every branch (series, closed form, Oseen) and across the switches.

use lamina_kernels::Regularized;

/// The branch switches of `regularized.rs` (`S_SERIES`, `S_FAR2`).
const S_SERIES: f64 = 0.5;
const S_FAR2: f64 = 40.0;

/// Central differences at steps `h` and `h/2`, Richardson-extrapolated (truncation O(h^4)),
/// `h = 1e-3 q`: below `1e-10` relative in truncation, a few `1e-8` in round-off.
fn central(k: &Regularized, q: f64) -> (f64, f64) {
    let d = |h: f64| {
        let (ap, bp) = k.coefficients(q + h);
        let (am, bm) = k.coefficients(q - h);
        ((ap - am) / (2.0 * h), (bp - bm) / (2.0 * h))
    };
    let h = 1e-3 * q;
    let (a1, b1) = d(h);
    let (a2, b2) = d(0.5 * h);
    ((4.0 * a2 - a1) / 3.0, (4.0 * b2 - b1) / 3.0)
}

#[test]
fn derivatives_match_central_differences_in_every_branch() {
    for kappa in [1.0, 43.7] {
        let k = Regularized::new(kappa);
        let series_end = S_SERIES;
        let far = S_FAR2.sqrt();
        for s in
            [0.02, 0.05, 0.3, 0.995 * series_end, 1.005 * series_end, 1.0, 2.0, 4.0, 0.995 * far, 1.005 * far, 12.0]
        {
            let q = (s / kappa).powi(2);
            let (b, da, db) = k.dyadic_and_derivatives(q);
            let (_, b_ref) = k.coefficients(q);
            assert!((b - b_ref).abs() <= 1e-14 * b_ref.abs(), "kappa {kappa}, s {s}: b' {b} vs {b_ref}");
            let (da_fd, db_fd) = central(&k, q);
            assert!((da - da_fd).abs() <= 1e-7 * da_fd.abs(), "kappa {kappa}, s {s}: da/dq {da} vs {da_fd}");
            assert!((db - db_fd).abs() <= 1e-7 * db_fd.abs(), "kappa {kappa}, s {s}: db'/dq {db} vs {db_fd}");
        }
        // s -> 0 (differences lose every digit there): the series' leading terms,
        // da/dq -> -4/3 k^3/(4 pi^1.5), db'/dq -> -2/5 k^5/(4 pi^1.5)
        let c = 1.0 / (4.0 * std::f64::consts::PI.powf(1.5));
        let (_, da, db) = k.dyadic_and_derivatives((1e-7 / kappa).powi(2));
        assert!((da / (-4.0 / 3.0 * kappa.powi(3) * c) - 1.0).abs() < 1e-12, "kappa {kappa}: da/dq {da} at s = 1e-7");
        assert!((db / (-0.4 * kappa.powi(5) * c) - 1.0).abs() < 1e-12, "kappa {kappa}: db'/dq {db} at s = 1e-7");
    }
}
