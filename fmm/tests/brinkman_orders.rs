//! The Brinkmanlet at the three highest calibrated orders (issue 12): at the tolerances that
//! select p 12, 13 and 14 ([`lamina_fmm::calibration`]: 2e-9, 1e-9, 1e-10) the FMM's relative L2
//! error against the direct sum stays below the tolerance, for a screening length inside the
//! domain (alpha 2, as the p 6-11 calibration, `validation/fmm/calibration_brinkman.csv`) and one
//! far beyond it (alpha 0.001, Oseen-like at every box size). A small set: 2500 points on a
//! wrinkled sheet with leaves of about 200 points, so the tree has one far-field level (level 2:
//! P2M, M2L, L2P at order p) and each order costs one check-to-equivalent SVD of its own
//! (`3n x 3n`, `n = 6 (p - 1)^2 + 2`: 2184 to 3048 rows), the dominant cost of the test. M2M and
//! L2L by kernel evaluation are covered at lower orders by `fmm_vs_direct.rs`.

use lamina_fmm::{rel_errors, Fmm, FmmOptions};
use lamina_kernels::{KernelSpec, SourcesBuf, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn sheet(n: usize, seed: u64) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<Vec3> = (0..n)
        .map(|_| loop {
            let (x, y): (f64, f64) = (r.random_range(-1.0..1.0), r.random_range(-1.0..1.0));
            if x * x + y * y < 1.0 {
                break [x, y, 0.05 * (6.0 * x).sin()];
            }
        })
        .collect();
    let f = (0..n).map(|_| [0, 1, 2].map(|_| r.random_range(-1.0..1.0))).collect();
    (x, f)
}

/// Slow: six SVDs of 2184 to 3048 rows, 13 min on the loaded 2-core machine (78 to 201 s per
/// order; `validation/fmm/brinkman_setup.md`), so not run by default:
/// `cargo test --release -p lamina-fmm --test brinkman_orders -- --ignored`.
#[test]
#[ignore = "13 min on the 2-core machine (one p 12-14 SVD per case); run with --ignored"]
fn brinkman_tolerance_is_met_at_orders_12_to_14() {
    let (x, f) = sheet(2500, 81);
    for alpha in [2.0, 0.001] {
        let k = KernelSpec::Brinkman { alpha, self_kappa: 50.0 };
        let mut d = vec![[0.0; 3]; x.len()];
        k.accumulate(&x, SourcesBuf::from_aos(&x, &f).view(), &mut d, true);
        for (tol, p) in [(2e-9, 12), (1e-9, 13), (1e-10, 14)] {
            let mut fmm = Fmm::new(k, FmmOptions { tol, leaf_size: Some(600), ..Default::default() }).unwrap();
            assert_eq!(fmm.order(), p, "the calibration picks p {p} at {tol:e}");
            let mut u = vec![[0.0; 3]; x.len()];
            let st = fmm.evaluate(&x, &f, &mut u).unwrap();
            assert!(st.levels >= 3 && st.m2l_pairs > 0, "alpha {alpha}: a far field ({} levels)", st.levels);
            let (l2, mx) = rel_errors(&u, &d);
            eprintln!("alpha {alpha} p {p}: relL2 {l2:.2e} max {mx:.2e} ({:.1} s)", st.t_total);
            assert!(l2 <= tol, "alpha {alpha}, p {p}: relative L2 error {l2:e} > tol {tol:e}");
        }
    }
}
