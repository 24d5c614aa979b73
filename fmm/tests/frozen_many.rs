//! Several right-hand sides per tree, the frozen tree for finite differences, and far-away
//! points (issue 11, defect 1).

use lamina_fmm::{rel_errors, Fmm, FmmError, FmmOptions};
use lamina_kernels::{KernelSpec, SourcesBuf, Vec3};

/// A flat disc at z = 0 (the level-1 split plane: any z-perturbation moves points across leaf
/// faces, so an unfrozen FMM rebuilds its tree).
fn flat_disc(n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.618_033_988_75;
            let r = ((i as f64 + 0.5) / n as f64).sqrt();
            [r * (std::f64::consts::TAU * t).cos(), r * (std::f64::consts::TAU * t).sin(), 0.0]
        })
        .collect()
}

fn forces(n: usize, s: f64) -> Vec<Vec3> {
    (0..n).map(|i| [(s * i as f64).sin(), (0.3 * i as f64 + s).cos(), 0.2 + 0.1 * (s * 7.0 * i as f64).sin()]).collect()
}

fn direct(k: KernelSpec, x: &[Vec3], f: &[Vec3]) -> Vec<Vec3> {
    let src = SourcesBuf::from_aos_sorted(x, f);
    let mut u = vec![[0.0; 3]; x.len()];
    k.accumulate(x, src.view(), &mut u, true);
    u
}

fn bits(u: &[Vec3]) -> Vec<u64> {
    u.iter().flat_map(|v| v.iter().map(|c| c.to_bits())).collect()
}

#[test]
fn evaluate_many_equals_single_calls_bitwise() {
    let x = flat_disc(2500);
    let fs: Vec<Vec<Vec3>> = (0..3).map(|s| forces(x.len(), 0.7 + s as f64)).collect();
    for k in [KernelSpec::Oseen, KernelSpec::Regularized { kappa: 40.0 }] {
        let opts = FmmOptions { tol: 1e-4, leaf_size: Some(64), ..Default::default() };
        // k single calls, each on a fresh FMM, and again on one FMM (tree reused)
        let singles: Vec<Vec<Vec3>> = fs
            .iter()
            .map(|f| {
                let mut u = vec![[0.0; 3]; x.len()];
                Fmm::new(k, opts.clone()).unwrap().evaluate(&x, f, &mut u).unwrap();
                u
            })
            .collect();
        let mut one = Fmm::new(k, opts.clone()).unwrap();
        for (f, s) in fs.iter().zip(&singles) {
            let mut u = vec![[0.0; 3]; x.len()];
            one.evaluate(&x, f, &mut u).unwrap();
            assert_eq!(bits(&u), bits(s));
        }
        let mut many = Fmm::new(k, opts.clone()).unwrap();
        let mut outs: Vec<Vec<Vec3>> = vec![vec![[0.0; 3]; x.len()]; fs.len()];
        let frefs: Vec<&[Vec3]> = fs.iter().map(|f| f.as_slice()).collect();
        let mut orefs: Vec<&mut [Vec3]> = outs.iter_mut().map(|o| o.as_mut_slice()).collect();
        let st = many.evaluate_many(&x, &frefs, &mut orefs).unwrap();
        assert!(!st.tree_reused);
        for (o, s) in outs.iter().zip(&singles) {
            assert_eq!(bits(o), bits(s), "{k:?}: evaluate_many differs from a single call");
        }
        // mismatched lengths are errors, not panics
        let mut short = [[0.0; 3]; 3];
        assert!(many.evaluate_many(&x, &frefs[..1], &mut [&mut short[..]]).is_err());
        assert!(many.evaluate_many(&x, &frefs, &mut []).is_err());
    }
}

/// A difference quotient `(M(x + eps v) F - M(x) F) / eps` through a frozen FMM matches the
/// direct sum's to a small multiple of the tolerance; without freezing, the tree is rebuilt
/// between the two evaluations (the sheet lies on a split plane) and the quotient is wrong by
/// about `tol |u| / (eps |du|)`.
#[test]
fn frozen_tree_gives_smooth_difference_quotients() {
    let n = 3000;
    let k = KernelSpec::Regularized { kappa: 30.0 };
    let tol = 1e-4;
    let x = flat_disc(n);
    let f = forces(n, 0.9);
    let v: Vec<Vec3> =
        (0..n).map(|i| [(1.3 * i as f64).sin(), (0.7 * i as f64).cos(), (2.1 * i as f64).sin()]).collect();
    let eps = 1e-6;
    let xp: Vec<Vec3> =
        x.iter().zip(&v).map(|(a, d)| [a[0] + eps * d[0], a[1] + eps * d[1], a[2] + eps * d[2]]).collect();
    let quotient = |a: &[Vec3], b: &[Vec3]| -> Vec<Vec3> {
        a.iter().zip(b).map(|(p, q)| [(p[0] - q[0]) / eps, (p[1] - q[1]) / eps, (p[2] - q[2]) / eps]).collect()
    };
    let dq_direct = quotient(&direct(k, &xp, &f), &direct(k, &x, &f));
    let opts = FmmOptions { tol, leaf_size: Some(64), ..Default::default() };

    let mut fmm = Fmm::new(k, opts.clone()).unwrap();
    fmm.set_frozen(true);
    let (mut u0, mut u1) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    assert!(!fmm.evaluate(&x, &f, &mut u0).unwrap().tree_reused);
    assert!(fmm.evaluate(&xp, &f, &mut u1).unwrap().tree_reused, "frozen: the tree is kept");
    let (e_frozen, _) = rel_errors(&quotient(&u1, &u0), &dq_direct);

    let mut free = Fmm::new(k, opts).unwrap();
    let (mut w0, mut w1) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    free.evaluate(&x, &f, &mut w0).unwrap();
    assert!(!free.evaluate(&xp, &f, &mut w1).unwrap().tree_reused, "points crossed leaf faces: rebuilt");
    let (e_free, _) = rel_errors(&quotient(&w1, &w0), &dq_direct);
    eprintln!("difference quotient vs direct: frozen {e_frozen:.2e}, rebuilt {e_free:.2e}");
    assert!(e_frozen < 50.0 * tol, "frozen quotient error {e_frozen:e}");
    assert!(e_free > 100.0 * e_frozen, "a rebuild between the evaluations should spoil the quotient: {e_free:e}");

    // moved too far while frozen: a clear error; unfrozen: rebuilt
    let far: Vec<Vec3> = x.iter().map(|a| [a[0] + 0.05, a[1], a[2]]).collect();
    match fmm.evaluate(&far, &f, &mut u1) {
        Err(FmmError::Frozen(m)) => assert!(m.contains("outside its leaf"), "{m}"),
        other => panic!("expected a frozen-tree error, got {other:?}"),
    }
    assert!(matches!(fmm.evaluate(&x[..10], &f[..10], &mut u1[..10]), Err(FmmError::Frozen(_))));
    fmm.set_frozen(false);
    assert!(!fmm.evaluate(&far, &f, &mut u1).unwrap().tree_reused);
}

/// Issue 11, defect 1: one point at 1e154 among unit-scale points made the Brinkman FMM panic in
/// the SVD ("NoConvergence"); now it is a clear error (and the FMM stays usable).
#[test]
fn brinkman_with_a_point_far_away_is_an_error_not_a_panic() {
    let k = KernelSpec::Brinkman { alpha: 2.0, self_kappa: 5.0 };
    let mut x = flat_disc(300);
    let f = forces(x.len(), 0.4);
    for far in [1e154, 1e200, 1e300] {
        x[7] = [far, 0.0, 0.0];
        let mut fmm = Fmm::new(k, FmmOptions { tol: 1e-3, ..Default::default() }).unwrap();
        let mut u = vec![[0.0; 3]; x.len()];
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| fmm.evaluate(&x, &f, &mut u)));
        match r {
            Ok(Err(e)) => {
                let m = e.to_string();
                assert!(m.starts_with("fmm:"), "{m}");
            }
            Ok(Ok(_)) => assert!(u.iter().all(|v| v.iter().all(|c| c.is_finite())), "finite if accepted"),
            Err(_) => panic!("the FMM panicked for a point at {far:e}"),
        }
        // the same object still works on sane input
        let y = flat_disc(300);
        let mut w = vec![[0.0; 3]; y.len()];
        fmm.evaluate(&y, &f, &mut w).unwrap();
        let (e, _) = rel_errors(&w, &direct(k, &y, &f));
        assert!(e < 1e-3, "{e}");
    }
}
