//! The stability eigensolver against a dense eigendecomposition of the full Jacobian (issue 25
//! item 1): on several steady states of small meshes, every eigenvalue right of the threshold
//! is found, to 1e-6, with the same unstable count, and the count says it is certain. Each test
//! prints its row of the table of validation/eig-dense-check (run with `--nocapture`).

use lamina::run::steady::{prepare, Prepared};
use lamina::scene::Scene;
use lamina::solve::eigs::{dense_eigenvalues, rightmost_eigenvalues, Certainty, EigOptions, Label, Verdict};
use lamina::solve::newton::{solve_steady, SteadyOptions};
use std::time::Instant;

fn prepared(sets: &[&str]) -> Prepared {
    let all: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    prepare(Scene::from_toml_str("", "test", &all).unwrap()).unwrap()
}

/// What one check found.
struct Check {
    n3: usize,
    wanted: usize,
    unstable_dense: usize,
    verdict: Verdict,
    max_err: f64,
    max_residual: f64,
}

/// Newton to the steady state of `sets`, then the eigensolver and the dense decomposition;
/// asserts the agreement (see the module docs) and prints a table row.
fn check(name: &str, sets: &[&str]) -> Check {
    let (mut p, x) = steady(name, sets);
    check_state(name, &mut p, &x)
}

/// The scene of `sets` and its steady state by Newton from the scene's start.
fn steady(name: &str, sets: &[&str]) -> (Prepared, Vec<lamina::Vec3>) {
    let mut p = prepared(sets);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    assert!(r.converged, "{name}: {}", r.reason);
    (p, r.x)
}

/// The default eigensolver options for the scene's state `x` (its `m0`, material rotation and
/// coarse level).
fn default_options(p: &Prepared, x: &[lamina::Vec3]) -> EigOptions {
    EigOptions {
        m0: p.m0,
        material_rotation: p.material_rotation_generator(x),
        coarse: p.coarse.clone(),
        ..Default::default()
    }
}

fn check_state(name: &str, p: &mut Prepared, x: &[lamina::Vec3]) -> Check {
    let lp = p.sys.linearize(x).unwrap();
    let t0 = Instant::now();
    let dense = dense_eigenvalues(&mut p.sys, &lp).unwrap();
    let t_dense = t0.elapsed().as_secs_f64();
    // the inner solves by GMRES (the default), then by the LU of the assembled J_c
    let c = check_solver(name, p, x, &lp, &dense, t_dense, false);
    let d = check_solver(&format!("{name} (dense LU)"), p, x, &lp, &dense, t_dense, true);
    assert_eq!((c.verdict.unstable, c.wanted), (d.verdict.unstable, d.wanted), "{name}");
    c
}

fn check_solver(
    name: &str,
    p: &mut Prepared,
    x: &[lamina::Vec3],
    lp: &lamina::solve::jacobian::LinPoint,
    dense: &[(f64, f64)],
    t_dense: f64,
    lu: bool,
) -> Check {
    let eo = EigOptions {
        m0: p.m0,
        material_rotation: p.material_rotation_generator(x),
        coarse: p.coarse.clone(),
        dense: lu,
        ..Default::default()
    };
    let g = p.phase.generator(x);
    let t0 = Instant::now();
    let sp = rightmost_eigenvalues(&mut p.sys, lp, g.as_deref(), &eo).unwrap();
    let t_ks = t0.elapsed().as_secs_f64();
    assert_eq!(sp.stats.dense, lu, "{name}");
    let thr = eo.threshold;
    assert_eq!(sp.certainty, Certainty::Certain, "{name}: {:?}", sp.certainty);
    // every dense eigenvalue right of the threshold (a margin of 1e-4 for round-off at the line)
    // is one of the computed ones, to 1e-6
    let want: Vec<(f64, f64)> = dense.iter().copied().filter(|e| e.0 > thr + 1e-4).collect();
    let mut max_err = 0.0f64;
    for &(re, im) in &want {
        let d =
            sp.eigs.iter().map(|e| (e.re - re).hypot(e.im - im) / (1.0 + re.hypot(im))).fold(f64::INFINITY, f64::min);
        max_err = max_err.max(d);
        assert!(d < 1e-6, "{name}: dense eigenvalue {re} {im} not found (nearest {d:e}) in {:?}", sp.eigs);
    }
    // and every computed one right of the threshold is a dense one
    for e in sp.eigs.iter().filter(|e| e.re > thr + 1e-4) {
        let d = dense
            .iter()
            .map(|&(re, im)| (e.re - re).hypot(e.im - im) / (1.0 + re.hypot(im)))
            .fold(f64::INFINITY, f64::min);
        assert!(d < 1e-6, "{name}: computed {} {} is no dense eigenvalue (nearest {d:e})", e.re, e.im);
        assert!(e.converged, "{name}: {e:?}");
    }
    // the same unstable count: raw positive real parts alike, and the verdict's count those less
    // the modes it reports apart
    // (a neutral mode is zero to round-off, of either sign: 1e-8 decides)
    let unstable_dense = dense.iter().filter(|e| e.0 > 1e-8).count();
    let raw = sp.eigs.iter().filter(|e| e.re > 1e-8).count();
    assert_eq!(raw, unstable_dense, "{name}: {:?} vs dense {:?}", sp.eigs, &dense[..unstable_dense.min(12)]);
    let v = Verdict::of_spectrum(&sp);
    let apart = sp.eigs.iter().filter(|e| e.re > 1e-8 && (e.neutral || e.is_rotation_mode())).count();
    assert_eq!(v.unstable, unstable_dense - apart, "{name}: {v:?}");
    assert!(v.certain && v.verdict != Label::Unknown, "{name}: {v:?}");
    let max_residual = sp.eigs.iter().filter(|e| e.re > thr).map(|e| e.residual).fold(0.0f64, f64::max);
    let rightmost = sp.eigs.first().map(|e| format!("{:.6}{:+.6}i", e.re, e.im)).unwrap_or_default();
    println!(
        "| {name} | {} | {} | {} | {} ({}) | {unstable_dense} | {rightmost} | {max_err:.1e} | {max_residual:.1e} | {} | {:.2} | {:.2} |",
        lp.x.len(),
        3 * lp.x.len(),
        want.len(),
        v.unstable,
        v.verdict.as_str(),
        sp.stats.solves,
        t_ks,
        t_dense
    );
    Check { n3: 3 * lp.x.len(), wanted: want.len(), unstable_dense, verdict: v, max_err, max_residual }
}

/// The assembled dense `J_c` ([`lamina::solve::dense_jc`]) is the matrix of the matrix-free
/// product (exact geometric sum, both projected) to round-off, on a deformed 3-D state with
/// bending; and its shifted LU solves to round-off.
#[test]
fn the_assembled_jacobian_is_the_product() {
    use lamina::solve::dense_jc::DenseJc;
    use lamina::solve::eigs::project_mean_free;
    use lamina::solve::jacobian::JvpScratch;
    let mut p = prepared(&["sheet.resolution=4", "kb=0.05", "c=2e-5"]);
    let n = p.mesh.nodes.len();
    let f = |i: usize, s: f64| ((i as f64 + s) * 0.754877666).fract() - 0.5;
    let x: Vec<lamina::Vec3> = p
        .mesh
        .nodes
        .iter()
        .enumerate()
        .map(|(i, q)| [1.2 * q[0], 0.9 * q[1], 0.1 * q[0] * q[1] + 0.01 * f(i, 3.0)])
        .collect();
    let lp = p.sys.linearize(&x).unwrap();
    let d = DenseJc::assemble(&p.sys, &lp).expect("direct sum, small: assembled");
    assert_eq!(d.dim(), 3 * n);
    let mut w: Vec<f64> = (0..3 * n).map(|i| f(i, 7.0)).collect();
    project_mean_free(&mut w);
    let mut s = JvpScratch::exact(p.sys.mobility().direct_kernel(n).unwrap());
    let wv: Vec<lamina::Vec3> = w.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let mut jw = vec![[0.0; 3]; n];
    p.sys.jvp(&lp, &wv, &mut jw, &mut s).unwrap();
    let mut a: Vec<f64> = jw.as_flattened().to_vec();
    project_mean_free(&mut a);
    let mut b = vec![0.0; 3 * n];
    d.apply(&w, &mut b);
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = a.iter().zip(&b).fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
    assert!(scale > 0.0 && diff < 1e-10 * scale, "{diff:e} of {scale:e}");
    // the shifted LU
    let mut lu = d.shifted_lu(0.05);
    let mut z = vec![0.0; 3 * n];
    let rel = lu.solve(&d, &w, &mut z);
    assert!(rel < 1e-12, "{rel:e}");
    // a non-direct mobility is refused (None), not assembled
    let mut q = prepared(&["sheet.resolution=4", "hydro.backend=fmm"]);
    let lq = q.sys.linearize(&q.x0.clone()).unwrap();
    assert!(DenseJc::assemble(&q.sys, &lq).is_none());
}

#[test]
fn disc_planar_tilted() {
    let c = check(
        "disc, planar, Ca 0.25, tilted 10 deg, 4 rings",
        &["sheet.resolution=4", "ca=0.25", "init.rotate=[10,0,0]"],
    );
    assert!(c.wanted > 0 && c.n3 > 0);
}

#[test]
fn disc_planar_default() {
    // the default disc: the material-rotation mode right of 0, reported apart
    let c = check("disc, planar, Ca 0.2 (default), 6 rings", &["sheet.resolution=6"]);
    assert!(c.verdict.rotation_mode.is_some(), "{:?}", c.verdict);
    assert!(c.max_residual < 1e-4, "{}", c.max_residual);
}

#[test]
fn square_planar() {
    check("square, planar, Ca 0.2, 6 cells", &["sheet.shape=square", "sheet.resolution=6", "ca=0.2"]);
}

#[test]
fn rectangle_unstable() {
    // the coarse rectangle's symmetric stretched state beyond its pitchfork: unstable
    let c = check(
        "rectangle, Yeoh c 7e-5, kb 0.05, Ca 0.2128, 6 cells",
        &["sheet.shape=rectangle", "sheet.resolution=6", "c=7e-5", "kb=0.05", "ca=0.2128"],
    );
    assert!(c.unstable_dense > 0 && c.verdict.verdict == Label::Unstable, "{:?}", c.verdict);
}

#[test]
fn biaxial_disc() {
    // biaxial flow: the rotation about z is a neutral mode, found by its eigenvector
    let c = check("disc, biaxial, Ca 0.3, 5 rings", &["flow.kind=biaxial", "sheet.resolution=5", "ca=0.3"]);
    assert!(c.max_err < 1e-6);
}

#[test]
fn yeoh_disc() {
    check("disc, Yeoh c 2e-5, Ca 0.3, 5 rings", &["sheet.resolution=5", "c=2e-5", "ca=0.3"]);
}

/// The guard and fill eigenvalues (left of the threshold) need only be located
/// (`EigOptions::guard_tol`, 1e-5): the certain count is reached in fewer inner solves than with
/// the wanted ones' `tol` for them too, with the same verdict and the same eigenvalues right of
/// the threshold to 1e-8; the fill values stay within 1e-6 of the dense ones.
#[test]
fn located_guards_give_the_same_certain_count_in_fewer_solves() {
    let (mut p, x) = steady("tilted disc", &["sheet.resolution=8", "init.rotate=[20,10,0]"]);
    let lp = p.sys.linearize(&x).unwrap();
    let g = p.phase.generator(&x);
    let eo = default_options(&p, &x);
    let strict = EigOptions { guard_tol: eo.tol, ..eo.clone() };
    let a = rightmost_eigenvalues(&mut p.sys, &lp, g.as_deref(), &eo).unwrap();
    let b = rightmost_eigenvalues(&mut p.sys, &lp, g.as_deref(), &strict).unwrap();
    assert_eq!((a.certainty.clone(), b.certainty.clone()), (Certainty::Certain, Certainty::Certain));
    assert!(a.stats.solves < b.stats.solves, "located guards: {} solves, resolved: {}", a.stats.solves, b.stats.solves);
    assert_eq!(Verdict::of_spectrum(&a).unstable, Verdict::of_spectrum(&b).unstable);
    let dense = dense_eigenvalues(&mut p.sys, &lp).unwrap();
    for e in &a.eigs {
        let d = dense.iter().map(|&(re, im)| (e.re - re).hypot(e.im - im)).fold(f64::INFINITY, f64::min);
        assert!(d < 1e-6 * (1.0 + e.re.hypot(e.im)), "{e:?} is {d:e} from the dense spectrum");
        if e.re > eo.threshold {
            assert!(e.converged, "{e:?}");
            let nb = b.eigs.iter().map(|f| (e.re - f.re).hypot(e.im - f.im)).fold(f64::INFINITY, f64::min);
            assert!(nb < 1e-8, "{e:?}: {nb:e} from the strict run's");
        }
    }
}

/// On the FMM the geometric term is a central difference of the frozen FMM: each inner solve's
/// first GMRES pass by the fused product (two mobility applications), then the unfused one (three)
/// to the inner tolerance. The eigenvalues are those of the direct sum's exact product, to 1e-7,
/// with the same certain verdict, and the solves average fewer than three applications per GMRES
/// iteration (all-unfused products would take at least three).
#[test]
fn fmm_eigenvalues_by_fused_then_unfused_solves_match_the_exact_product() {
    let sets = ["sheet.resolution=8", "init.rotate=[20,10,0]"];
    let (mut p, x) = steady("tilted disc", &sets);
    let mut q = prepared(&[sets[0], sets[1], "hydro.backend=fmm"]);
    let run = |p: &mut Prepared| {
        let lp = p.sys.linearize(&x).unwrap();
        let g = p.phase.generator(&x);
        let eo = default_options(p, &x);
        rightmost_eigenvalues(&mut p.sys, &lp, g.as_deref(), &eo).unwrap()
    };
    let (exact, fmm) = (run(&mut p), run(&mut q));
    assert_eq!((exact.certainty.clone(), fmm.certainty.clone()), (Certainty::Certain, Certainty::Certain));
    assert_eq!(Verdict::of_spectrum(&exact).unstable, Verdict::of_spectrum(&fmm).unstable);
    for e in exact.eigs.iter().filter(|e| e.re > -0.05) {
        let d = fmm.eigs.iter().map(|f| (e.re - f.re).hypot(e.im - f.im)).fold(f64::INFINITY, f64::min);
        assert!(d < 1e-7 * (1.0 + e.re.hypot(e.im)), "{e:?}: {d:e} from the FMM's");
    }
    let per_iteration = fmm.stats.mobility_applications as f64 / fmm.stats.gmres_iterations as f64;
    assert!(per_iteration < 2.9, "{per_iteration} mobility applications per GMRES iteration: {:?}", fmm.stats);
}

/// Too few restarts: the count is a lower bound, and says so (never "stable").
#[test]
fn an_unfinished_count_is_a_lower_bound() {
    let mut p = prepared(&["sheet.resolution=5", "ca=0.25"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    let lp = p.sys.linearize(&r.x).unwrap();
    let eo = EigOptions { krylov: 20, restarts: 0, tol: 1e-14, m0: p.m0, ..Default::default() };
    let sp = rightmost_eigenvalues(&mut p.sys, &lp, None, &eo).unwrap();
    assert!(matches!(sp.certainty, Certainty::LowerBound { .. }), "{:?}", sp.certainty);
    let v = Verdict::of_spectrum(&sp);
    assert!(!v.stable && !v.certain, "{v:?}");
    assert!(sp.how().starts_with("lower bound"), "{}", sp.how());
}

/// The warm start from the previous state's invariant subspace finds the same spectrum at a
/// nearby state in fewer shift-invert solves.
#[test]
fn a_warm_start_finds_the_same_eigenvalues_in_fewer_solves() {
    let mut p = prepared(&["sheet.resolution=5", "ca=0.25"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let a = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    let la = p.sys.linearize(&a.x).unwrap();
    let eo = EigOptions { m0: p.m0, ..Default::default() };
    let sa = rightmost_eigenvalues(&mut p.sys, &la, None, &eo).unwrap();
    // the next state of a branch: Ca + 0.005
    let mut q = prepared(&["sheet.resolution=5", "ca=0.255"]);
    let b = solve_steady(&mut q.sys, &a.x, q.phase, &so, &mut |_| {}).unwrap();
    let lb = q.sys.linearize(&b.x).unwrap();
    let cold = rightmost_eigenvalues(&mut q.sys, &lb, None, &eo).unwrap();
    let warm =
        rightmost_eigenvalues(&mut q.sys, &lb, None, &EigOptions { warm: Some(sa.subspace.clone()), ..eo }).unwrap();
    assert!(warm.stats.warm && !cold.stats.warm);
    assert_eq!((&cold.certainty, &warm.certainty), (&Certainty::Certain, &Certainty::Certain));
    let right = |s: &lamina::solve::eigs::Spectrum| -> Vec<(f64, f64)> {
        s.eigs.iter().filter(|e| e.re > s.threshold + 1e-4).map(|e| (e.re, e.im)).collect()
    };
    let (rc, rw) = (right(&cold), right(&warm));
    assert_eq!(rc.len(), rw.len(), "{rc:?} vs {rw:?}");
    for (c, w) in rc.iter().zip(&rw) {
        assert!((c.0 - w.0).abs() < 1e-7 && (c.1 - w.1).abs() < 1e-7, "{rc:?} vs {rw:?}");
    }
    println!("cold {} solves, warm {} solves", cold.stats.solves, warm.stats.solves);
    assert!(warm.stats.solves < cold.stats.solves, "warm {} vs cold {}", warm.stats.solves, cold.stats.solves);
}

/// The Krylov–Schur core on a dense non-normal matrix of known spectrum: stiff (down to -1e4),
/// with unstable eigenvalues far from the shift (4.2, a pair 0.5 +- 3i) and some just right of
/// the threshold; every one right of it is found, and the count is certain.
#[test]
fn krylov_schur_finds_every_eigenvalue_right_of_the_threshold_of_a_known_matrix() {
    use lamina::solve::eigs::{krylov_schur, KsSettings};
    let n = 240;
    // block upper-triangular B: 1x1 real and 2x2 rotation blocks on the diagonal, a coupling above
    let mut b = faer::Mat::<f64>::zeros(n, n);
    let mut known: Vec<(f64, f64)> = Vec::new();
    let special: [(f64, f64); 7] =
        [(4.2, 0.0), (0.5, 3.0), (0.3, 0.0), (0.01, 0.0), (-0.03, 0.2), (-0.045, 0.0), (1.5, 0.0)];
    let mut i = 0;
    for &(re, im) in &special {
        if im == 0.0 {
            b[(i, i)] = re;
            known.push((re, 0.0));
            i += 1;
        } else {
            b[(i, i)] = re;
            b[(i + 1, i + 1)] = re;
            b[(i, i + 1)] = im;
            b[(i + 1, i)] = -im;
            known.push((re, im));
            known.push((re, -im));
            i += 2;
        }
    }
    let rest = n - i;
    for k in 0..rest {
        let re = -0.06 - 1e4f64.powf(k as f64 / rest as f64) + 1.0;
        b[(i, i)] = re.min(-0.06);
        known.push((b[(i, i)], 0.0));
        i += 1;
    }
    for r in 0..n {
        for c in r + 2..(r + 5).min(n) {
            b[(r, c)] += 0.3 * (((r * 7 + c * 13) % 11) as f64 / 11.0 - 0.5);
        }
    }
    // an orthogonal similarity
    let g = faer::Mat::<f64>::from_fn(n, n, |r, c| {
        (((r * 31 + c * 17 + 3) % 97) as f64 / 97.0 - 0.5) + if r == c { 2.0 } else { 0.0 }
    });
    let q = g.qr().compute_Q();
    let a = &q * &b * q.transpose();
    let sigma = 0.05;
    let mut apply = lamina::solve::eigs::dense_matrix_shift_invert(&a, sigma);
    let ks = KsSettings {
        sigma,
        threshold: -0.05,
        krylov: 30,
        m_max: 150,
        restarts: 60,
        tol: 1e-10,
        guard_tol: 1e-10,
        max_wanted: 40,
        need: 3,
        guard: 3,
    };
    let v0: Vec<f64> = (0..n).map(|i| ((i as f64 * 0.7548776662466927).fract() - 0.5) + 0.1).collect();
    let out = krylov_schur(v0, n, &ks, &mut apply, &|_| {}).unwrap();
    let found: Vec<(f64, f64)> = out.pairs.iter().map(|p| p.lam).collect();
    println!("{} solves, {} restarts, deviation {:e}: {found:?}", out.solves, out.restarts, out.deviation);
    assert_eq!(out.certainty, Certainty::Certain);
    for &(re, im) in known.iter().filter(|e| e.0 > -0.05 && e.1 >= 0.0) {
        let d = found.iter().map(|f| (f.0 - re).hypot(f.1.abs() - im)).fold(f64::INFINITY, f64::min);
        assert!(d < 1e-8, "{re} {im} not found: {found:?}");
    }
    for f in found.iter().filter(|f| f.0 > -0.05) {
        assert!(known.iter().any(|k| (f.0 - k.0).hypot(f.1.abs() - k.1.abs()) < 1e-8), "spurious {f:?}");
    }
}

/// The paper meshes (not a test of the suite: minutes; run by validation/eig-dense-check/run.sh
/// with `--ignored`): the states of validation/newton (20-ring disc, 841 nodes, `J_c` of size
/// 2523) and of validation/rectangle-bifurcation (16-cell rectangle, 561 nodes), each from rest.
#[test]
#[ignore]
fn paper_mesh_states() {
    for ca in ["0.3", "0.335"] {
        let name = format!("validation/newton: disc, 20 rings, Ca {ca}");
        check(&name, &["sheet.resolution=20", &format!("ca={ca}")]);
    }
    for (c, ca) in [("1e-5", "0.22"), ("3e-4", "0.25")] {
        let name = format!("validation/rectangle-bifurcation: rectangle, 16 cells, c {c}, Ca {ca}");
        check(&name, &["sheet.shape=rectangle", "sheet.resolution=16", &format!("c={c}"), &format!("ca={ca}")]);
    }
}

/// The other states of validation/newton (not a test of the suite: minutes; run by
/// validation/eig-dense-check/run.sh with `--ignored`): the 20-ring disc from rest at Ca = 0.32
/// and 0.33 (its table of steady states against time stepping), and at Ca = 0.3 the 10-ring disc
/// from rest (`results/iters_r10`, `results/coarse/rest-10-on`) and the 10- and 20-ring discs from
/// the tilted start `init.rotate = [30, 15, 0]` (`results/coarse/tilt-10-on`, `tilt-20-on`). Newton
/// runs with `lamina steady`'s options (first pseudo-time step, coarse level), and each state
/// is checked to be the published one by its extent `l` (the `l` column of those runs'
/// `newton.csv`, printed to 8 decimals; here to 1e-6) before its eigenvalues are compared.
#[test]
#[ignore]
fn paper_mesh_states_newton() {
    let states: [(&str, &[&str], f64); 5] = [
        ("disc, 20 rings, Ca 0.32", &["sheet.resolution=20", "ca=0.32"], 3.84221719),
        ("disc, 20 rings, Ca 0.33", &["sheet.resolution=20", "ca=0.33"], 4.17111115),
        ("disc, 10 rings, Ca 0.3", &["sheet.resolution=10", "ca=0.3"], 3.47992437),
        (
            "disc, 10 rings, Ca 0.3, tilted start",
            &["sheet.resolution=10", "ca=0.3", "init.rotate=[30,15,0]"],
            3.44546985,
        ),
        (
            "disc, 20 rings, Ca 0.3, tilted start",
            &["sheet.resolution=20", "ca=0.3", "init.rotate=[30,15,0]"],
            3.42948643,
        ),
    ];
    for (what, sets, l_published) in states {
        let name = format!("validation/newton: {what}");
        let mut p = prepared(sets);
        let so = SteadyOptions {
            l_rest: p.l_rest,
            axis: p.axis,
            m0: p.m0,
            dt0: p.default_dt0(),
            max_stretch: p.scene.stop.max_stretch,
            coarse: p.coarse.clone(),
            ..Default::default()
        };
        let x0 = p.x0.clone();
        let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
        assert!(r.converged, "{name}: {}", r.reason);
        let l = lamina::model::observables::extent(&r.x, p.axis);
        println!("{name}: l = {l:.8} (published {l_published}), {} Newton steps", r.history.len());
        assert!((l - l_published).abs() < 1e-6, "{name}: l = {l} is not the published state's {l_published}");
        check_state(&name, &mut p, &r.x);
    }
}

/// The stored geometric blocks of the eigensolver's products give the direct sum's geometric
/// term (to round-off), on a deformed 3-D state.
#[test]
fn stored_geometric_blocks_match_the_direct_sum() {
    use lamina::solve::jacobian::{geometric_direct, GeometricBlocks};
    let p = prepared(&["sheet.resolution=4"]);
    let n = p.mesh.nodes.len();
    let f = |i: usize, s: f64| ((i as f64 + s) * 0.754877666).fract() - 0.5;
    let x: Vec<lamina::Vec3> = p
        .mesh
        .nodes
        .iter()
        .enumerate()
        .map(|(i, q)| [1.2 * q[0], 0.9 * q[1], 0.1 * q[0] * q[1] + 0.01 * f(i, 3.0)])
        .collect();
    let force: Vec<lamina::Vec3> = (0..n).map(|i| [f(i, 1.0), f(i, 2.0), f(i, 5.0)]).collect();
    let w: Vec<lamina::Vec3> = (0..n).map(|i| [f(i, 7.0), f(i, 11.0), f(i, 13.0)]).collect();
    let k = p.scene.kernel();
    let mut a = vec![[0.0; 3]; n];
    let mut b = vec![[0.0; 3]; n];
    geometric_direct(&k, &x, &w, &force, &mut a);
    GeometricBlocks::new(&k, &x, &force).unwrap().apply(&w, &mut b);
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = a.iter().flatten().zip(b.iter().flatten()).fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
    assert!(scale > 0.0 && diff < 1e-12 * scale, "{diff:e} of {scale:e}");
}

/// Hopf points in simple shear (issue 25 item 4; not a test of the suite: run by
/// validation/hopf/run.sh with `--ignored`). A sheet in the x-y plane rotates (vorticity along z)
/// and has no steady state (`lamina steady` refuses shear); the one steady state is the sheet at
/// rest in the flow-vorticity (x-z) plane, where `[y, 0, 0]` vanishes, the same shape at every Ca.
/// Its spectrum at several Ca (disc and square, 6 rings / 6 cells): every eigenvalue right of
/// -0.05 by the Krylov-Schur solver (both inner solvers), checked against the dense
/// decomposition, and the largest imaginary part among all eigenvalues (a Hopf point needs a
/// complex pair crossing the imaginary axis).
#[test]
#[ignore]
fn shear_flow_vorticity_sheet_spectrum() {
    use lamina::model::flow::{Flow, FlowKind};
    for (shape, res) in [("disc", "6"), ("square", "6")] {
        for ca in [0.05, 0.1, 0.2, 0.4, 0.8, 1.6] {
            let mut p =
                prepared(&[&format!("sheet.shape={shape}"), &format!("sheet.resolution={res}"), &format!("ca={ca}")]);
            // the rest shape turned into the x-z plane (a rigid rotation: no force), in shear
            let x: Vec<lamina::Vec3> = p.x0.iter().map(|q| [q[0], 0.0, q[1]]).collect();
            p.sys.set_flow(Flow::new(FlowKind::Shear, p.sys.flow().rate));
            let lp = p.sys.linearize(&x).unwrap();
            let g = lp.g.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(g < 1e-12, "{shape} Ca {ca}: not at rest, |G| = {g:e}");
            let dense = dense_eigenvalues(&mut p.sys, &lp).unwrap();
            let im_max = dense.iter().map(|e| e.1.abs()).fold(0.0f64, f64::max);
            // the rigid rotation within the plane (about y): the generator (z, 0, -x)
            let mut rot: Vec<f64> = x.iter().flat_map(|q| [q[2], 0.0, -q[0]]).collect();
            lamina::solve::eigs::project_mean_free(&mut rot);
            let nr = rot.iter().map(|v| v * v).sum::<f64>().sqrt();
            rot.iter_mut().for_each(|v| *v /= nr);
            for lu in [false, true] {
                let eo = EigOptions {
                    m0: p.m0,
                    count: 6,
                    material_rotation: Some(rot.clone()),
                    coarse: p.coarse.clone(),
                    dense: lu,
                    ..Default::default()
                };
                let sp = rightmost_eigenvalues(&mut p.sys, &lp, None, &eo).unwrap();
                let right: Vec<(f64, f64)> = dense.iter().copied().filter(|e| e.0 > eo.threshold + 1e-4).collect();
                for &(re, im) in &right {
                    let d = sp
                        .eigs
                        .iter()
                        .map(|e| (e.re - re).hypot(e.im - im) / (1.0 + re.hypot(im)))
                        .fold(f64::INFINITY, f64::min);
                    assert!(d < 1e-6, "{shape} Ca {ca}: dense {re} {im} not found ({d:e})");
                }
                let v = Verdict::of_spectrum(&sp);
                println!(
                    "shear | {shape} {res} | Ca {ca} | {} | {} nodes | dense: {} right of -0.05, max |im| of all {:.3e}, rightmost {} | verdict {} ({}) | listed {}",
                    if lu { "dense LU" } else { "GMRES" },
                    lp.x.len(),
                    right.len(),
                    im_max,
                    dense.iter().take(4).map(|e| format!("{:.6}{:+.6}i", e.0, e.1)).collect::<Vec<_>>().join(" "),
                    v.verdict.as_str(),
                    sp.how(),
                    sp.eigs.iter().take(6).map(|e| format!("{:.6}{:+.6}i(z {:.2} rot {:.2})", e.re, e.im, e.out_of_plane, e.material_rotation)).collect::<Vec<_>>().join(" ")
                );
            }
        }
    }
}

/// The deflated second pass (lamina::solve::eigs, "Double eigenvalues") on a matrix with an
/// exactly double eigenvalue 0.3, one copy in each of two decoupled blocks (a dense non-normal
/// block of 156 with 4.2, 0.3, 1.5, 0.01, -0.02, -0.045 right of -0.05, and a 4x4 block with 0.3
/// and stable ones), from a start vector that is zero on the second block: the first pass's Krylov
/// space lies in the first block exactly (the LU and its solves keep the zeros), so it misses the
/// second copy, as a single Krylov space misses the second copy of any exactly double eigenvalue
/// in exact arithmetic. The deflated pass (fresh start) finds it, certain, with nothing spurious,
/// and its eigenvector is recovered (true residual to 1e-9).
#[test]
fn the_deflated_pass_finds_the_second_copy_of_a_double_eigenvalue() {
    use lamina::solve::eigs::{krylov_schur, krylov_schur_deflated, FirstPass, KsSettings};
    let (n1, n) = (156, 160);
    let special = [4.2, 0.3, 1.5, 0.01, -0.02, -0.045];
    let mut b = faer::Mat::<f64>::zeros(n1, n1);
    let mut known: Vec<f64> = special.to_vec();
    for (i, &re) in special.iter().enumerate() {
        b[(i, i)] = re;
    }
    for i in special.len()..n1 {
        let k = (i - special.len()) as f64 / (n1 - special.len()) as f64;
        b[(i, i)] = -0.06 - 1e3f64.powf(k) + 1.0;
        known.push(b[(i, i)]);
    }
    for r in 0..n1 {
        for c in r + 2..(r + 5).min(n1) {
            b[(r, c)] += 0.3 * (((r * 7 + c * 13) % 11) as f64 / 11.0 - 0.5);
        }
    }
    let g = faer::Mat::<f64>::from_fn(n1, n1, |r, c| {
        (((r * 31 + c * 17 + 3) % 97) as f64 / 97.0 - 0.5) + if r == c { 2.0 } else { 0.0 }
    });
    let q = g.qr().compute_Q();
    let a1 = &q * &b * q.transpose();
    // the second block: upper triangular, 0.3 and three stable eigenvalues
    let a2 = [[0.3, 0.2, 0.0, 0.1], [0.0, -0.5, 0.3, 0.0], [0.0, 0.0, -1.0, 0.2], [0.0, 0.0, 0.0, -2.0]];
    known.extend([0.3, -0.5, -1.0, -2.0]);
    let a = faer::Mat::<f64>::from_fn(n, n, |r, c| {
        if r < n1 && c < n1 {
            a1[(r, c)]
        } else if r >= n1 && c >= n1 {
            a2[r - n1][c - n1]
        } else {
            0.0
        }
    });
    let sigma = 0.05;
    let mut apply = lamina::solve::eigs::dense_matrix_shift_invert(&a, sigma);
    let ks = KsSettings {
        sigma,
        threshold: -0.05,
        krylov: 30,
        m_max: 120,
        restarts: 60,
        tol: 1e-10,
        guard_tol: 1e-10,
        max_wanted: 40,
        need: 3,
        guard: 3,
    };
    let v0: Vec<f64> =
        (0..n).map(|i| if i < n1 { ((i as f64 * 0.7548776662466927).fract() - 0.5) + 0.1 } else { 0.0 }).collect();
    let v1: Vec<f64> = (0..n).map(|i| ((i as f64 * 0.5698402909980532).fract() - 0.5) + 0.05).collect();
    let first = krylov_schur(v0.clone(), n, &ks, &mut apply, &|_| {}).unwrap();
    let second = krylov_schur_deflated(&first, &v1, n, &ks, &mut apply, &|_| {}).unwrap().unwrap();
    assert_eq!((&first.certainty, &second.certainty), (&Certainty::Certain, &Certainty::Certain));
    let right = |o: &lamina::solve::eigs::KsOutcome| -> Vec<f64> {
        o.pairs.iter().filter(|p| p.lam.0 > -0.05).map(|p| p.lam.0).collect()
    };
    let (r1, r2) = (right(&first), right(&second));
    println!("first pass {r1:?} ({} solves), deflated pass {r2:?} ({} solves)", first.solves, second.solves);
    // the first pass has one copy of 0.3 (its Krylov space is in the first block)
    assert_eq!(r1.iter().filter(|&&x| (x - 0.3).abs() < 1e-8).count(), 1, "{r1:?}");
    let all: Vec<f64> = r1.iter().chain(&r2).copied().collect();
    for &k in known.iter().filter(|&&k| k > -0.05) {
        let want = known.iter().filter(|&&x| x == k).count();
        let got = all.iter().filter(|&&x| (x - k).abs() < 1e-8).count();
        assert_eq!(got, want, "{k}: found {got} of {want} in {all:?}");
    }
    assert_eq!(all.len(), known.iter().filter(|&&k| k > -0.05).count(), "{all:?}");
    // the second copy's eigenvector of A, recovered
    let mut prod = |x: &[f64], y: &mut [f64]| -> Result<(), lamina::model::system::SimError> {
        for r in 0..n {
            y[r] = (0..n).map(|c| a[(r, c)] * x[c]).sum();
        }
        Ok(())
    };
    let fp = FirstPass::new(&first.pairs, &mut prod, ks.tol).unwrap();
    let p2 = second.pairs.iter().find(|p| p.deflated && (p.lam.0 - 0.3).abs() < 1e-8).unwrap();
    let (xr, _) = fp.eigenvector(&mut prod, p2).unwrap();
    let mut ax = vec![0.0; n];
    prod(&xr, &mut ax).unwrap();
    let res = ax.iter().zip(&xr).map(|(y, x)| (y - 0.3 * x).powi(2)).sum::<f64>().sqrt();
    let tail = xr[n1..].iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(res < 1e-9 && tail > 0.1, "residual {res:e}, second-block share {tail}");
}

/// The deflated pass through the sheet's eigensolver: on the square (mirror and 90-degree
/// symmetric, so double eigenvalues are possible), every eigenvalue right of the threshold with
/// its dense multiplicity, nothing spurious added, the count certain, each reported eigenpair's
/// true residual small.
#[test]
fn the_deflated_pass_gives_the_dense_multiplicities_on_the_square() {
    let mut p = prepared(&["sheet.shape=square", "sheet.resolution=6", "ca=0.2"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    let lp = p.sys.linearize(&r.x).unwrap();
    let dense = dense_eigenvalues(&mut p.sys, &lp).unwrap();
    let thr = -0.05;
    let want: Vec<(f64, f64)> = dense.iter().copied().filter(|e| e.0 > thr + 1e-4).collect();
    for deflated_pass in [false, true] {
        let eo = EigOptions { m0: p.m0, coarse: p.coarse.clone(), dense: true, deflated_pass, ..Default::default() };
        let sp = rightmost_eigenvalues(&mut p.sys, &lp, None, &eo).unwrap();
        let got: Vec<&lamina::solve::eigs::Eig> = sp.eigs.iter().filter(|e| e.re > thr + 1e-4).collect();
        println!(
            "deflated pass {deflated_pass}: {} of {} (dense) right of the threshold, {:?}, {} solves",
            got.len(),
            want.len(),
            sp.certainty,
            sp.stats.solves
        );
        if deflated_pass {
            assert_eq!(sp.certainty, Certainty::Certain);
            assert_eq!(got.len(), want.len(), "{:?} vs {want:?}", got.iter().map(|e| (e.re, e.im)).collect::<Vec<_>>());
            for e in got {
                assert!(e.residual < 1e-6, "{e:?}");
            }
        }
    }
}
