//! Newton–Krylov machinery: exact force derivatives, Jacobian-vector products against finite
//! differences, steady states against time stepping, phase conditions, eigenvalues against a dense
//! decomposition.

use lamina::run::steady::{prepare, Prepared};
use lamina::scene::Scene;
use lamina::solve::eigs::{project_mean_free, rightmost_eigenvalues, EigOptions};
use lamina::solve::jacobian::JvpScratch;
use lamina::solve::newton::{solve_steady, Phase, PhaseError, SteadyOptions};
use lamina::solve::precond::{LocalPart, SparseLuPrecond};
use lamina::Vec3;

fn prepared(sets: &[&str]) -> Prepared {
    let mut all = vec!["sheet.resolution=4".to_string()];
    all.extend(sets.iter().map(|s| s.to_string()));
    prepare(Scene::from_toml_str("", "test", &all).unwrap()).unwrap()
}

/// Simple shear has no steady state: refused with a typed error (`RunError::Phase`) whose
/// message names the flow, not an invalid mesh; a parameter outside its domain likewise
/// (`SimError::Param`).
#[test]
fn steady_setup_errors_are_typed() {
    let scene =
        Scene::from_toml_str("", "test", &["sheet.resolution=4".to_string(), "flow.kind=\"shear\"".to_string()])
            .unwrap();
    let e = prepare(scene).err().expect("shear has no steady states");
    assert!(matches!(e, lamina::run::driver::RunError::Phase(PhaseError::Shear)), "{e:?}");
    let m = e.to_string();
    assert!(m.contains("simple shear") && !m.contains("invalid mesh"), "{m}");
    let mut p = lamina::run::problem::SheetProblem::new(prepared(&[]), lamina::ParamAxis::Ca).unwrap();
    use lamina::solve::problem::SteadyProblem;
    let e = p.set_param(-1.0).unwrap_err();
    assert!(matches!(e, lamina::model::system::SimError::Param(_)), "{e:?}");
    assert!(!e.to_string().contains("invalid mesh"), "{e}");
}

/// A deformed, tilted, noisy state (bending and membrane both active; no symmetry).
fn deformed(p: &Prepared) -> Vec<Vec3> {
    p.mesh
        .nodes
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let s = (i as f64 * 0.618).fract() - 0.5;
            [1.3 * q[0] + 0.01 * s, 0.85 * q[1] - 0.02 * s * s, 0.2 * q[0] * q[0] - 0.1 * q[1] + 0.015 * s]
        })
        .collect()
}

fn direction(n: usize, seed: f64) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let a = ((i as f64 + seed) * 0.754877666).fract() - 0.5;
            let b = ((i as f64 + seed) * 0.569840291).fract() - 0.5;
            let c = ((i as f64 + seed) * 0.438015846).fract() - 0.5;
            [a, b, c]
        })
        .collect()
}

fn rel_diff(a: &[Vec3], b: &[Vec3]) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for (p, q) in a.iter().zip(b) {
        for k in 0..3 {
            num += (p[k] - q[k]).powi(2);
            den += q[k].powi(2);
        }
    }
    (num / den).sqrt()
}

#[test]
fn force_derivatives_are_exact() {
    for c in ["c=0", "c=0.01"] {
        let p = prepared(&[c, "kb=0.01"]);
        let x = deformed(&p);
        let w = direction(x.len(), 1.0);
        let mut kw = vec![[0.0; 3]; x.len()];
        p.sys.force_jvp(&x, &w, &mut kw);
        // central difference of the forces (4th order, Richardson)
        let f = |s: f64| {
            let xs: Vec<Vec3> =
                x.iter().zip(&w).map(|(a, b)| [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]).collect();
            let mut out = vec![[0.0; 3]; x.len()];
            p.sys.membrane().add_forces(&xs, &mut out).unwrap();
            p.sys.bending().add_forces(&xs, &mut out);
            out
        };
        let h = 1e-4;
        let (fp, fm, fp2, fm2) = (f(h), f(-h), f(2.0 * h), f(-2.0 * h));
        let fd: Vec<Vec3> = (0..x.len())
            .map(|i| {
                std::array::from_fn(|k| {
                    (8.0 * (fp[i][k] - fm[i][k]) - (fp2[i][k] - fm2[i][k])) / (12.0 * h) / p.sys.ca()
                })
            })
            .collect();
        let e = rel_diff(&kw, &fd);
        assert!(e < 1e-8, "{c}: force JVP vs differences: {e:e}");
        // the assembled stiffness gives the same product
        let mut trip = p.sys.membrane().stiffness_triplets(&x);
        trip.extend(p.sys.bending().stiffness_triplets(&x));
        let mut kw2 = vec![[0.0; 3]; x.len()];
        for (r, col, v) in trip {
            kw2[r / 3][r % 3] += v * w[col / 3][col % 3] / p.sys.ca();
        }
        assert!(rel_diff(&kw2, &kw) < 1e-13, "{c}: stiffness triplets");
    }
}

#[test]
fn jacobian_vector_product_matches_central_differences() {
    for sets in [&["flow.kind=planar", "kb=0.01"][..], &["flow.kind=biaxial", "c=0.01"][..]] {
        let mut p = prepared(sets);
        let x = deformed(&p);
        let w = direction(x.len(), 3.0);
        let lp = p.sys.linearize(&x).unwrap();
        let mut jw = vec![[0.0; 3]; x.len()];
        p.sys.jvp(&lp, &w, &mut jw, &mut JvpScratch::default()).unwrap();
        let mut g = |s: f64| {
            let xs: Vec<Vec3> =
                x.iter().zip(&w).map(|(a, b)| [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]).collect();
            let mut out = vec![[0.0; 3]; x.len()];
            p.sys.velocity(&xs, &mut out).unwrap();
            out
        };
        let h = 1e-4;
        let (gp, gm, gp2, gm2) = (g(h), g(-h), g(2.0 * h), g(-2.0 * h));
        let fd: Vec<Vec3> = (0..x.len())
            .map(|i| std::array::from_fn(|k| (8.0 * (gp[i][k] - gm[i][k]) - (gp2[i][k] - gm2[i][k])) / (12.0 * h)))
            .collect();
        let e = rel_diff(&jw, &fd);
        assert!(e < 1e-6, "{sets:?}: JVP vs central differences: {e:e}");
        // the exact geometric term agrees, and is linear in w to round-off
        let mut je = vec![[0.0; 3]; x.len()];
        let mut sx = JvpScratch::exact(p.scene.kernel());
        p.sys.jvp(&lp, &w, &mut je, &mut sx).unwrap();
        let e2 = rel_diff(&je, &fd);
        assert!(e2 < 1e-7, "{sets:?}: exact JVP vs central differences: {e2:e}");
        let w3: Vec<Vec3> = w.iter().map(|q| [1e3 * q[0], 1e3 * q[1], 1e3 * q[2]]).collect();
        let mut je3 = vec![[0.0; 3]; x.len()];
        p.sys.jvp(&lp, &w3, &mut je3, &mut sx).unwrap();
        let je3s: Vec<Vec3> = je3.iter().map(|q| [1e-3 * q[0], 1e-3 * q[1], 1e-3 * q[2]]).collect();
        assert!(rel_diff(&je3s, &je) < 1e-13, "exact JVP not linear");
    }
}

/// The eigensolver's central product forms: the fused one (forces differenced with positions,
/// two mobility applications) against the three-application one and, on the direct sum, the exact
/// geometric term; on the FMM (a tree with a far field) against the three-application form of the
/// same frozen FMM. Both are linear in `w` to about 1e-10 and agree to that level; a wrong sign or
/// a missing `M K w` term would differ at order 1.
#[test]
fn fused_central_product_equals_the_three_application_form() {
    for fmm in [false, true] {
        let mut p = prepared(&["flow.kind=planar", "kb=0.01", "c=0.01", "sheet.resolution=8"]);
        if fmm {
            // leaves of 16 points: 145 nodes get a tree with M2L passes
            let opts = lamina_fmm::FmmOptions { tol: 1e-8, leaf_size: Some(16), ..Default::default() };
            let f = lamina_fmm::Fmm::new(p.scene.kernel(), opts).unwrap();
            p.sys.set_mobility(Box::new(lamina::model::mobility::FmmMobility::from_fmm(f)));
        }
        let backend = if fmm { "fmm" } else { "direct" };
        let x = deformed(&p);
        let w = direction(x.len(), 2.0);
        let lp = p.sys.linearize(&x).unwrap();
        let jvp = |p: &mut Prepared, w: &[Vec3], s: &mut JvpScratch| {
            let mut out = vec![[0.0; 3]; w.len()];
            p.sys.jvp(&lp, w, &mut out, s).unwrap();
            out
        };
        let (mut fused, mut three) = (JvpScratch::central(), JvpScratch::central_unfused());
        assert_eq!((fused.mobility_applications(), three.mobility_applications()), (2, 3));
        let jf = jvp(&mut p, &w, &mut fused);
        let j3 = jvp(&mut p, &w, &mut three);
        let e = rel_diff(&jf, &j3);
        assert!(e < 1e-9, "{backend}: fused vs three-application central product: {e:e}");
        if fmm {
            let st = p.sys.mobility().fmm_stats().unwrap();
            assert!(st.m2l_pairs > 0, "the test tree has no far field: {st:?}");
        }
        if !fmm {
            let mut exact = JvpScratch::exact(p.scene.kernel());
            let je = jvp(&mut p, &w, &mut exact);
            let e = rel_diff(&jf, &je);
            assert!(e < 1e-9, "fused central vs exact geometric term: {e:e}");
        }
        // linear in w: J (1e3 w) = 1e3 J w, and J (w + w2) = J w + J w2
        let w3: Vec<Vec3> = w.iter().map(|q| [1e3 * q[0], 1e3 * q[1], 1e3 * q[2]]).collect();
        let j3s: Vec<Vec3> =
            jvp(&mut p, &w3, &mut fused).iter().map(|q| [1e-3 * q[0], 1e-3 * q[1], 1e-3 * q[2]]).collect();
        let e = rel_diff(&j3s, &jf);
        assert!(e < 1e-10, "{backend}: fused product not homogeneous: {e:e}");
        let w2 = direction(x.len(), 7.0);
        let ws: Vec<Vec3> = w.iter().zip(&w2).map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]]).collect();
        let (js, j2) = (jvp(&mut p, &ws, &mut fused), jvp(&mut p, &w2, &mut fused));
        let sum: Vec<Vec3> = jf.iter().zip(&j2).map(|(a, b)| [a[0] + b[0], a[1] + b[1], a[2] + b[2]]).collect();
        let e = rel_diff(&js, &sum);
        assert!(e < 1e-9, "{backend}: fused product not additive: {e:e}");
    }
}

#[test]
fn newton_finds_the_time_stepped_steady_state() {
    // time stepping to steady state
    let out = std::env::temp_dir().join(format!("lamina-newton-ts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let sets: Vec<String> = [
        "sheet.resolution=4",
        "ca=0.25",
        "time.method=bs32",
        "time.rtol=1e-9",
        "time.atol=1e-12",
        "stop.steady_tol=1e-7",
        "output.frames_every=0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let scene = Scene::from_toml_str("", "test", &sets).unwrap();
    let opts = lamina::run::driver::RunOptions::new(out.clone());
    let s = lamina::run::driver::run_scene(scene.clone(), &opts, &mut |_| {}).unwrap();
    assert_eq!(s.outcome, lamina::run::driver::Outcome::Steady, "{}", s.message);
    // Newton from the same tilted start
    let mut p = prepare(scene).unwrap();
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    assert!(r.converged, "{}", r.reason);
    assert!(r.residual <= 1e-10);
    let (o, _) = p.measure(&r.x).unwrap();
    assert!((o.l - s.last.l).abs() < 1e-5 * o.l, "newton l {} vs time stepping {}", o.l, s.last.l);
    // one linear solve per attempted step, each on a fresh factorization or the kept one, and
    // one kept symbolic LU (the pattern does not change)
    let solves: usize = r.history[1..].iter().map(|h| 1 + h.rejected).sum();
    assert_eq!(r.factorizations.factorizations + r.factorizations.kept, solves, "{:?}", r.factorizations);
    assert_eq!(r.factorizations.symbolic, 1, "{:?}", r.factorizations);
    let _ = std::fs::remove_dir_all(&out);
}

/// `SparseLuPrecond::refactor` on a kept symbolic LU gives bitwise the fresh factorization: new
/// values and shift on the same pattern, and across a pattern change (the flat rest mesh has no
/// out-of-plane couplings, a deformed state has).
#[test]
fn refactorization_on_a_kept_symbolic_lu_is_bitwise_a_fresh_one() {
    let p = prepared(&["c=0.01", "kb=0.01"]);
    let x1 = deformed(&p);
    let d = direction(x1.len(), 3.0);
    let x2: Vec<Vec3> =
        x1.iter().zip(&d).map(|(a, b)| [a[0] + 0.02 * b[0], a[1] + 0.02 * b[1], a[2] + 0.02 * b[2]]).collect();
    let flat = p.mesh.nodes.clone();
    assert!(flat.iter().all(|q| q[2] == 0.0));
    let r = direction(x1.len(), 7.0).as_flattened().to_vec();
    let solve = |pc: &mut SparseLuPrecond| {
        let mut z = r.clone();
        pc.solve_in_place(&mut z);
        z
    };
    let bits = |z: &[f64]| z.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
    // the self-mobility local part: the flat state's pattern lacks the out-of-plane couplings
    // (the near-field part's pattern holds every 3x3 block of its node pairs: tests/precond.rs)
    let local = LocalPart::SelfMobility;
    let fresh = |x: &[Vec3], a: f64| solve(&mut SparseLuPrecond::with_local(&p.sys, x, p.m0, a, local).unwrap());
    let (z1, z2) = (fresh(&x1, 0.5), fresh(&x2, 2.0));
    // the values do change
    let dz = z1.iter().zip(&z2).map(|(a, b)| (a - b).abs()).fold(0.0f64, f64::max);
    assert!(dz > 1e-3 * z1.iter().fold(0.0f64, |m, v| m.max(v.abs())), "{dz:e}");
    let mut pc = SparseLuPrecond::with_local(&p.sys, &x1, p.m0, 0.5, local).unwrap();
    assert!(bits(&solve(&mut pc)) == bits(&z1));
    pc.refactor(&p.sys, &x2, p.m0, 2.0).unwrap();
    assert_eq!((pc.reuse.factorizations, pc.reuse.symbolic), (2, 1), "{:?}", pc.reuse);
    assert!(bits(&solve(&mut pc)) == bits(&z2), "same pattern: refactorization differs from a fresh one");
    // a pattern change (to the flat mesh and back) gets fresh symbolic factorizations
    pc.refactor(&p.sys, &flat, p.m0, 1.0).unwrap();
    assert_eq!(pc.reuse.symbolic, 2, "{:?}", pc.reuse);
    assert!(bits(&solve(&mut pc)) == bits(&fresh(&flat, 1.0)), "flat: refactorization differs from a fresh one");
    pc.refactor(&p.sys, &x1, p.m0, 0.5).unwrap();
    assert_eq!((pc.reuse.factorizations, pc.reuse.symbolic), (4, 3), "{:?}", pc.reuse);
    assert!(bits(&solve(&mut pc)) == bits(&z1), "back: refactorization differs from a fresh one");
}

#[test]
fn phase_condition_recovers_a_translated_state() {
    let mut p = prepared(&["ca=0.2"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, Phase::TranslateY, &so, &mut |_| {}).unwrap();
    assert!(r.converged);
    // shift along the neutral direction: Newton must converge at once, keeping the shift
    let shifted: Vec<Vec3> = r.x.iter().map(|q| [q[0], q[1] + 0.37, q[2]]).collect();
    let r2 = solve_steady(&mut p.sys, &shifted, Phase::TranslateY, &so, &mut |_| {}).unwrap();
    assert!(r2.converged && r2.history.len() <= 2, "{} steps: {}", r2.history.len(), r2.reason);
    let cy = r2.x.iter().map(|q| q[1]).sum::<f64>() / r2.x.len() as f64;
    assert!((cy - 0.37).abs() < 1e-9, "centroid y {cy}");
    assert!(r2.drift[1].abs() < 1e-9, "drift {:?}", r2.drift);
    // a translation along x is not neutral: the state comes back to the stagnation point
    let off: Vec<Vec3> = r.x.iter().map(|q| [q[0] + 0.05, q[1], q[2]]).collect();
    let r3 = solve_steady(&mut p.sys, &off, Phase::TranslateY, &so, &mut |_| {}).unwrap();
    assert!(r3.converged);
    let cx = r3.x.iter().map(|q| q[0]).sum::<f64>() / r3.x.len() as f64;
    assert!(cx.abs() < 1e-8, "centroid x {cx}");
}

#[test]
fn eigenvalues_match_a_dense_decomposition() {
    let mut p = prepared(&["ca=0.25", "sheet.resolution=3", "init.rotate=[10,0,0]"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    assert!(r.converged);
    let lp = p.sys.linearize(&r.x).unwrap();
    let n = r.x.len();
    let n3 = 3 * n;
    // dense J_c = P_c J P_c, translations sent to -1e3 so they are not among the rightmost
    let mut cols = vec![vec![0.0; n3]; n3];
    let mut s = JvpScratch::exact(p.scene.kernel());
    for j in 0..n3 {
        let mut e = vec![0.0; n3];
        e[j] = 1.0;
        project_mean_free(&mut e);
        let w: Vec<Vec3> = (0..n).map(|i| [e[3 * i], e[3 * i + 1], e[3 * i + 2]]).collect();
        let mut jw = vec![[0.0; 3]; n];
        p.sys.jvp(&lp, &w, &mut jw, &mut s).unwrap();
        let mut c: Vec<f64> = jw.iter().flatten().copied().collect();
        project_mean_free(&mut c);
        let mut ee = vec![0.0; n3];
        ee[j] = 1.0;
        for i in 0..n3 {
            c[i] += -1e3 * (ee[i] - e[i]);
        }
        cols[j] = c;
    }
    let m = faer::Mat::<f64>::from_fn(n3, n3, |i, j| cols[j][i]);
    let mut ev: Vec<(f64, f64)> = m.eigenvalues().unwrap().iter().map(|z| (z.re, z.im)).collect();
    ev.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
    let t = p.phase.generator(&r.x);
    let eo = EigOptions { count: 4, m0: p.m0, ..Default::default() };
    let eigs = rightmost_eigenvalues(&mut p.sys, &lp, t.as_deref(), &eo).unwrap().eigs;
    // the rightmost value converges first (it dominates the shift-inverted operator); the
    // others must agree with the dense values to their residual estimates
    assert!(eigs[0].converged, "{eigs:?}");
    for (k, e) in eigs.iter().enumerate() {
        let (re, im) = ev[k];
        let tol = if e.converged { 1e-7 } else { 10.0 * e.residual };
        assert!(
            (e.re - re).abs() < tol * (1.0 + re.abs()) && (e.im.abs() - im.abs()).abs() < tol,
            "eigenvalue {k}: arnoldi {} {} (residual {:e}) vs dense {re} {im}; dense rightmost {:?}",
            e.re,
            e.im,
            e.residual,
            &ev[..6]
        );
    }
}

#[test]
fn continuation_passes_a_fold_and_locates_it() {
    let out = std::env::temp_dir().join(format!("lamina-cont-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["continue", "--param", "ca", "--from", "0.3", "--to", "0.45", "--ds", "0.05", "--max-points", "14"])
        .args(["--eigs", "0", "-q", "--set", "sheet.resolution=4", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let folds = m["folds"].as_array().unwrap();
    assert_eq!(folds.len(), 1, "{m}");
    let ca_f = folds[0]["param"].as_f64().unwrap();
    assert!(ca_f > 0.3 && ca_f < 0.45, "fold at {ca_f}");
    // the branch turns back: later points have a smaller Ca and a longer sheet
    let csv = std::fs::read_to_string(out.join("branch.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        csv.lines().skip(1).map(|l| l.split(',').take(2).map(|v| v.parse().unwrap()).collect()).collect();
    let last = rows.last().unwrap();
    assert!(last[0] < ca_f - 1e-3 && last[1] > folds[0]["l"].as_f64().unwrap(), "{last:?}");
    // an independent check of the fold: Newton from rest converges just below it and finds no
    // steady state (the sheet runs away) just above it
    for (ca, expect) in [(ca_f - 0.004, true), (ca_f + 0.01, false)] {
        let mut p = prepared(&[&format!("ca={ca}")]);
        let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, max_iter: 120, ..Default::default() };
        let x0 = p.x0.clone();
        let conv = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {})
            .map(|r| r.converged && r.x.iter().all(|q| q[0].abs() < 4.0))
            .unwrap_or(false);
        assert_eq!(conv, expect, "Ca = {ca}, fold {ca_f}: steady state found = {conv}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn jacobian_through_the_fmm_matches_the_direct_one() {
    // a frozen FMM tree makes the difference of the geometric term smooth: its error is the
    // FMM tolerance, not the tolerance divided by the difference step
    let sets = ["sheet.resolution=14", "kb=0.01"];
    let mut pd = prepared(&sets);
    let mut pf = prepared(&[sets[0], sets[1], "hydro.backend=fmm", "hydro.tol=1e-6"]);
    let x = deformed(&pd);
    let w = direction(x.len(), 5.0);
    let (ld, lf) = (pd.sys.linearize(&x).unwrap(), pf.sys.linearize(&x).unwrap());
    let (mut jd, mut jf) = (vec![[0.0; 3]; x.len()], vec![[0.0; 3]; x.len()]);
    pd.sys.jvp(&ld, &w, &mut jd, &mut JvpScratch::default()).unwrap();
    pf.sys.jvp(&lf, &w, &mut jf, &mut JvpScratch::default()).unwrap();
    let e = rel_diff(&jf, &jd);
    assert!(e < 1e-4, "FMM JVP vs direct JVP: {e:e}");
}

/// A coarse rectangle (91 nodes), Yeoh c = 7e-5: its symmetric stretched branch loses
/// stability to an in-plane mirror-breaking mode near Ca = 0.2095 (a pitchfork; `kb` raised to
/// 0.05 so that no out-of-plane mode of this coarse mesh is unstable: on a flat state in-plane
/// eigenvalues do not depend on `kb`). The branch point is located, the tilted branch is entered
/// along the critical eigenvector and followed.
#[test]
fn continuation_switches_branches_at_a_pitchfork() {
    let out = std::env::temp_dir().join(format!("lamina-bp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["continue", "--param", "ca", "--from", "0.207", "--to", "0.216", "--ds", "0.1", "--max-points", "4"])
        .args(["--eigs", "3", "-q", "--threads", "1", "--out"])
        .arg(&out)
        .args(["--set", "sheet.shape=rectangle", "--set", "sheet.resolution=6", "--set", "c=7e-5", "--set", "kb=0.05"])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let bps: Vec<&serde_json::Value> =
        m["branch_points"].as_array().unwrap().iter().filter(|b| b["kind"] == "branch_point").collect();
    assert_eq!(bps.len(), 1, "{m}");
    let bp = bps[0];
    let (ca_b, mu) = (bp["param"].as_f64().unwrap(), bp["eigenvalue"].as_f64().unwrap());
    let br = [bp["bracket"][0].as_f64().unwrap(), bp["bracket"][1].as_f64().unwrap()];
    assert!(ca_b > br[0] && ca_b < br[1], "branch point {ca_b} outside its bracket {br:?}");
    assert!(mu.abs() < 1e-4, "critical eigenvalue {mu} at the branch point");
    assert_eq!(bp["switched_to"].as_u64(), Some(1), "{bp}");
    // its location's cost is reported (at least one corrector and eigenvalue solve)
    assert!(bp["mobility_applications"].as_u64().unwrap_or(0) > 0, "{bp}");
    // rows by branch: (ca, unstable, mirror_y, branch_point)
    let csv = std::fs::read_to_string(out.join("branch.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (ic, iu, im, ib, ibp) = (col("param"), col("unstable"), col("mirror_y"), col("branch"), col("branch_point"));
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let num = |r: &Vec<&str>, i: usize| r[i].parse::<f64>().unwrap();
    let main: Vec<&Vec<&str>> = rows.iter().filter(|r| r[ib] == "0" && r[ibp] == "0").collect();
    let new: Vec<&Vec<&str>> = rows.iter().filter(|r| r[ib] == "1").collect();
    assert!(new.len() >= 2, "{csv}");
    for r in &main {
        assert!(num(r, im) < 1e-8, "the first branch is mirror symmetric: {r:?}");
        // stable before the branch point, unstable after
        let expect = if num(r, ic) < ca_b { 0.0 } else { 1.0 };
        assert_eq!(num(r, iu), expect, "{r:?}");
    }
    for r in &new {
        assert!(num(r, im) > 1e-3, "the new branch breaks the mirror symmetry: {r:?}");
        assert!(num(r, ic) > ca_b, "supercritical: the tilted branch lies beyond the branch point: {r:?}");
        assert_eq!(num(r, iu), 0.0, "the tilted branch is stable: {r:?}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_steady_checkpoint_starts_a_run() {
    // `lamina steady` and `lamina continue` write checkpoint.json so that `init.from` can start
    // a time-stepped run from a solver's state. Their checkpoints used to hold h = 0 and frames
    // labelled by iteration number (past t = 0), which `init.from` refused.
    let mut p = prepared(&["ca=0.25"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    assert!(r.converged);
    let dir = std::env::temp_dir().join(format!("lamina-test-steady-ck-{}", std::process::id()));
    let mut folder = lamina::run::steady::Folder::create(&dir, true).unwrap();
    folder.frame(&mut p, &x0, 0.0).unwrap();
    folder.frame(&mut p, &r.x, r.history.len() as f64).unwrap();
    folder.checkpoint(&p, &r.x).unwrap();
    let from = format!("init.from={:?}", dir.to_str().unwrap());
    let q = prepare(Scene::from_toml_str("", "test", &["sheet.resolution=4".to_string(), from]).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
    let q = q.unwrap_or_else(|e| panic!("init.from a steady checkpoint: {e}"));
    assert!(rel_diff(&q.x0, &r.x) < 1e-14, "{}", rel_diff(&q.x0, &r.x));
}

#[test]
fn init_from_a_run_on_another_mesh_interpolates_its_state() {
    // mesh sequencing: a steady state on 4 rings, carried to 6 rings, is a start from which pure
    // Newton converges in a few steps to the 6-ring steady state found from rest
    let mut p = prepared(&["ca=0.25"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    assert!(r.converged);
    let dir = std::env::temp_dir().join(format!("lamina-test-seq-{}", std::process::id()));
    let mut folder = lamina::run::steady::Folder::create(&dir, true).unwrap();
    folder.write_text("scene.toml", &p.scene.to_toml()).unwrap();
    folder.frame(&mut p, &r.x, 0.0).unwrap();
    folder.checkpoint(&p, &r.x).unwrap();
    let from = format!("init.from={:?}", dir.to_str().unwrap());
    let six = ["sheet.resolution=6".to_string(), "ca=0.25".to_string()];
    let q = prepare(Scene::from_toml_str("", "test", &[six[0].clone(), six[1].clone(), from.clone()]).unwrap());
    // another outline is refused, naming it
    let sq = prepare(
        Scene::from_toml_str("", "test", &["sheet.shape=\"square\"".into(), "sheet.resolution=6".into(), from])
            .unwrap(),
    );
    let _ = std::fs::remove_dir_all(&dir);
    let mut q = q.unwrap_or_else(|e| panic!("init.from a 4-ring run on 6 rings: {e}"));
    let e = sq.err().expect("a disc's state onto a square");
    assert!(e.to_string().contains("outline"), "{e}");
    assert_eq!(q.x0.len(), 2 * 6 * 7 + 1);
    let so6 = SteadyOptions { l_rest: q.l_rest, axis: q.axis, m0: q.m0, ..Default::default() };
    let xs = q.x0.clone();
    let seq = solve_steady(&mut q.sys, &xs, q.phase, &SteadyOptions { dt0: 1e6, ..so6.clone() }, &mut |_| {}).unwrap();
    let mut q2 = prepare(Scene::from_toml_str("", "test", &six).unwrap()).unwrap();
    let x2 = q2.x0.clone();
    let so_rest = SteadyOptions { dt0: q2.default_dt0(), ..so6 };
    let rest = solve_steady(&mut q2.sys, &x2, q2.phase, &so_rest, &mut |_| {}).unwrap();
    assert!(seq.converged && rest.converged);
    let steps = seq.history.len() - 1;
    assert!(steps <= 4, "{steps} Newton steps from the interpolated state");
    assert!(steps < rest.history.len() - 1);
    assert!(rel_diff(&seq.x, &rest.x) < 1e-8, "{}", rel_diff(&seq.x, &rest.x));
}

#[test]
fn eigenvectors_of_a_flat_state_are_in_or_out_of_plane() {
    // on a flat sheet (z = 0) the out-of-plane displacements are an invariant subspace of J:
    // each eigenvector lies in it or in its complement, and out_of_plane says which
    let mut p = prepared(&["ca=0.25"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    assert!(r.converged);
    assert!(r.x.iter().all(|q| q[2].abs() < 1e-14));
    let lp = p.sys.linearize(&r.x).unwrap();
    let eo =
        EigOptions { count: 6, m0: p.m0, material_rotation: p.material_rotation_generator(&r.x), ..Default::default() };
    let eigs = rightmost_eigenvalues(&mut p.sys, &lp, None, &eo).unwrap().eigs;
    // the disc's material rotation (rest state rotated under the deformed shape): neutral in
    // the continuum, near-neutral on the mesh; the eigenvalue nearest zero, in plane
    let rot = eigs.iter().max_by(|a, b| a.material_rotation.partial_cmp(&b.material_rotation).unwrap()).unwrap();
    assert!(rot.material_rotation > 0.9 && rot.out_of_plane < 1e-8, "{eigs:?}");
    assert!(eigs.iter().all(|e| e.re.abs() >= rot.re.abs()) && rot.re.abs() < 0.05, "{eigs:?}");
    assert_eq!(lamina::solve::eigs::unstable_shape_count(&eigs), 0, "{eigs:?}");
    // (an unconverged Ritz vector mixes the two subspaces by about its residual)
    for e in eigs.iter().filter(|e| e.residual < 1e-5) {
        assert!(e.out_of_plane < 1e-6 || e.out_of_plane > 1.0 - 1e-6, "{eigs:?}");
    }
    assert!(eigs.iter().any(|e| e.out_of_plane > 0.5), "no out-of-plane mode among {eigs:?}");
    assert!(eigs.iter().any(|e| e.out_of_plane < 0.5), "no in-plane mode among {eigs:?}");
    // the rigid tilts (z = a x + b y: no elastic force to first order) move with the flow's
    // v_z = -z: eigenvalue -1, out of plane
    for e in eigs.iter().filter(|e| (e.re + 1.0).abs() < 1e-6) {
        assert!(e.out_of_plane > 0.5, "{e:?}");
    }
    // restricted to the in-plane subspace: the in-plane eigenvalues of the full computation,
    // in the same order, and nothing out of plane
    let full_in: Vec<f64> = eigs.iter().filter(|e| e.out_of_plane < 0.5 && e.converged).map(|e| e.re).collect();
    let eo_in = EigOptions { count: 3, in_plane: true, ..eo.clone() };
    let ein = rightmost_eigenvalues(&mut p.sys, &lp, None, &eo_in).unwrap().eigs;
    assert!(ein.iter().all(|e| e.out_of_plane == 0.0), "{ein:?}");
    for (a, b) in ein.iter().zip(&full_in) {
        assert!((a.re - b).abs() < 1e-7 * (1.0 + b.abs()), "in-plane {ein:?} vs full {eigs:?}");
    }
    assert!(!full_in.is_empty());
    // and refused away from a flat state
    let mut xt = r.x.clone();
    xt[0][2] = 1e-3;
    let lpt = p.sys.linearize(&xt).unwrap();
    assert!(rightmost_eigenvalues(&mut p.sys, &lpt, None, &eo_in).is_err());
}

/// Newton converges to an *unstable* steady state from a start displaced along its unstable
/// mode. Pseudo-transient continuation alone follows pseudo-time like physical time and drifts
/// away along the growing mode (its residual rises, SER shrinks the step); the switch to pure
/// Newton (residual below `newton_switch`, or rising on `RISING_STEPS` steps) brings it back.
/// The coarse rectangle's symmetric stretched state beyond its pitchfork (in-plane eigenvalue
/// about +0.04) is the unstable state.
#[test]
fn newton_converges_to_an_unstable_state_from_its_unstable_side() {
    let mut p = prepared(&["sheet.shape=rectangle", "sheet.resolution=6", "c=7e-5", "kb=0.05", "ca=0.2128"]);
    let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, ..Default::default() };
    let x0 = p.x0.clone();
    let a = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
    assert!(a.converged, "{}", a.reason);
    let lp = p.sys.linearize(&a.x).unwrap();
    let eo = EigOptions { count: 2, m0: p.m0, in_plane: true, ..Default::default() };
    let e = rightmost_eigenvalues(&mut p.sys, &lp, None, &eo).unwrap().eigs;
    assert!(e[0].re > 0.01 && e[0].converged, "the symmetric state is unstable: {e:?}");
    // displace along the unstable eigenvector (1e-4 of its largest nodal amplitude)
    let v = &e[0].vector;
    let vmax = v.iter().fold(0.0f64, |m, q| m.max(q.abs()));
    let start: Vec<Vec3> =
        a.x.iter().enumerate().map(|(i, q)| std::array::from_fn(|c| q[c] + 1e-4 * v[3 * i + c] / vmax)).collect();
    let b = solve_steady(&mut p.sys, &start, p.phase, &so, &mut |_| {}).unwrap();
    assert!(b.converged, "{}", b.reason);
    let d = rel_diff(&b.x, &a.x);
    assert!(d < 1e-8, "converged to another state (relative distance {d:e}): {}", b.reason);
}

/// Rows of a `branch.csv` so far (0 while it does not exist).
fn branch_rows(p: &std::path::Path) -> usize {
    std::fs::read_to_string(p).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0)
}

/// A long continuation of the coarse disc into `out` (400 points of ds 0.01), started in the
/// background, and returned once `branch.csv` has `rows` rows (or the child ended, or 120 s).
fn long_continuation(out: &std::path::Path, rows: usize) -> std::process::Child {
    let _ = std::fs::remove_dir_all(out);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["continue", "--param", "ca", "--from", "0.1", "--to", "0.3", "--ds", "0.01", "--ds-max", "0.01"])
        .args(["--max-points", "400", "--eigs", "0", "-q", "--threads", "1", "--out"])
        .arg(out)
        .args(["--set", "sheet.resolution=6"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let csv = out.join("branch.csv");
    let t0 = std::time::Instant::now();
    while branch_rows(&csv) < rows && t0.elapsed().as_secs() < 120 && child.try_wait().unwrap().is_none() {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child
}

/// A continuation writes each point as it is accepted: killed part way, its folder holds the
/// rows, frames and a checkpoint of the points computed so far (the manifest says `running`),
/// and `init.from` can start from that checkpoint.
#[test]
fn a_killed_continuation_keeps_its_points() {
    let out = std::env::temp_dir().join(format!("lamina-cont-kill-{}", std::process::id()));
    let mut child = long_continuation(&out, 3);
    let csv = out.join("branch.csv");
    let _ = child.kill();
    let finished = child.wait().unwrap().success();
    assert!(!finished, "the continuation finished before it was killed: make it longer");
    // (SIGKILL: no chance to clean up; SIGTERM below)
    let text = std::fs::read_to_string(&csv).unwrap();
    let n = text.lines().count() - 1;
    assert!(n >= 3, "{n} rows after the kill:\n{text}");
    for l in text.lines().skip(1) {
        let ca: f64 = l.split(',').next().unwrap().parse().expect("a complete row");
        assert!((0.1..=0.3).contains(&ca), "{l}");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["status"], "running", "{m}");
    let pvd = std::fs::read_to_string(out.join("sheet.pvd")).unwrap();
    assert!(pvd.matches("<DataSet").count() >= n, "{pvd}");
    let ck = lamina::io::folder::read_checkpoint(&out).unwrap();
    lamina::io::folder::validate_checkpoint(&ck, &out.join("checkpoint.json"), ck.x.len()).unwrap();
    let s = Scene::from_toml_str("", "t", &["sheet.resolution=6".into(), format!("init.from={}", out.display())]);
    let p = prepare(s.unwrap()).unwrap();
    assert_eq!(p.x0.len(), ck.x.len());
    std::fs::remove_dir_all(&out).ok();
}

/// SIGTERM stops a continuation after its current point: the manifest says `interrupted` and
/// lists the points written, and the exit status is 128 + 15.
#[test]
fn a_terminated_continuation_says_interrupted() {
    let out = std::env::temp_dir().join(format!("lamina-cont-term-{}", std::process::id()));
    let child = long_continuation(&out, 2);
    let csv = out.join("branch.csv");
    let st = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(128 + 15), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["status"], "interrupted", "{m}");
    let n = m["points"].as_u64().unwrap() as usize;
    assert!(n >= 2 && n == branch_rows(&csv), "manifest {n} points, branch.csv {}", branch_rows(&csv));
    assert!(m["message"].as_str().unwrap().contains("interrupted by signal 15"), "{m}");
    std::fs::remove_dir_all(&out).ok();
}

/// The coarse operator of the two-level preconditioner is the exact Jacobian: on a coarse mesh
/// equal to the fine one (identity transfers), `A_c w = a w - J w` for mean-free `w`, with `J w`
/// the Jacobian-vector product (exact geometric term), with and without the geometric term.
#[test]
fn the_coarse_operator_is_the_dense_jacobian() {
    use lamina::solve::precond::coarse::CoarseSpace;
    let mut p = prepared(&["ca=0.25", "sheet.resolution=3", "c=1e-3"]);
    let x = deformed(&p);
    let n = x.len();
    let space = CoarseSpace::new(&p.mesh, p.mesh.clone(), p.scene.kernel()).unwrap();
    let lp = p.sys.linearize(&x).unwrap();
    let a = 0.7;
    for geometric in [true, false] {
        let m = space.assemble(&p.sys, &x, a, geometric).unwrap();
        let n3 = 3 * n;
        let mut e = vec![0.0; n3];
        for (k, v) in direction(n, 0.3).iter().flatten().enumerate() {
            e[k] = *v;
        }
        project_mean_free(&mut e);
        let w: Vec<Vec3> = e.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let mut s = JvpScratch::exact(p.scene.kernel());
        let mut jw = vec![[0.0; 3]; n];
        if geometric {
            p.sys.jvp(&lp, &w, &mut jw, &mut s).unwrap();
        } else {
            // M K w / Ca + L w
            let mut kw = vec![[0.0; 3]; n];
            p.sys.force_jvp(&x, &w, &mut kw);
            p.sys.mobility_mut().apply(&x, &kw, &mut jw).unwrap();
            let l = p.sys.flow().gradient();
            for i in 0..n {
                for q in 0..3 {
                    jw[i][q] += l[q][0] * w[i][0] + l[q][1] * w[i][1] + l[q][2] * w[i][2];
                }
            }
        }
        let mut num = 0.0f64;
        let mut den = 0.0f64;
        for r in 0..n3 {
            let mut y = 0.0;
            for c in 0..n3 {
                y += m[r + n3 * c] * e[c];
            }
            let want = a * e[r] - jw[r / 3][r % 3];
            num = num.max((y - want).abs());
            den = den.max(want.abs());
        }
        assert!(num < 1e-9 * den, "geometric {geometric}: |A_c w - (a w - J w)| = {num:e} of {den:e}");
    }
}

/// The coarse correction changes the iteration count, not the answer: Newton from a tilted
/// start on a 12-ring disc converges to the same state with and without it, in fewer GMRES
/// iterations with it (a count, not a timing).
#[test]
fn the_coarse_correction_cuts_gmres_iterations_not_accuracy() {
    let mut p = prepared(&["ca=0.3", "sheet.resolution=12", "init.rotate=[30,15,0]"]);
    let coarse = p.coarse.clone();
    assert!(coarse.is_some(), "a generated 12-ring disc gets a coarse space");
    let x0 = p.x0.clone();
    let mut runs = Vec::new();
    for c in [None, coarse] {
        let so = SteadyOptions { l_rest: p.l_rest, axis: p.axis, m0: p.m0, coarse: c, ..Default::default() };
        let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
        assert!(r.converged, "{}", r.reason);
        runs.push(r);
    }
    let d = rel_diff(&runs[1].x, &runs[0].x);
    assert!(d < 1e-8, "states differ by {d:e}");
    assert!(
        runs[1].gmres_iterations < runs[0].gmres_iterations,
        "GMRES iterations: {} with the coarse correction, {} without",
        runs[1].gmres_iterations,
        runs[0].gmres_iterations
    );
}

/// Newton keeps the preconditioner's factorization across the late steps (`REUSE_SHIFT`): fewer
/// factorizations than steps, the same state as refactorizing at every step, and the direct
/// sum's residual after the pinning shift taken from `G(x + c) = G(x) + L c` (no mobility
/// application: so fewer applications than one per residual and two per GMRES iteration).
#[test]
fn kept_factorizations_reach_the_same_state() {
    let mut p = prepared(&["ca=0.3", "sheet.resolution=10"]);
    let x0 = p.x0.clone();
    let mut runs = Vec::new();
    for reuse in [true, false] {
        let so = SteadyOptions {
            l_rest: p.l_rest,
            axis: p.axis,
            m0: p.m0,
            dt0: p.default_dt0(),
            coarse: p.coarse.clone(),
            reuse_factorization: reuse,
            ..Default::default()
        };
        let r = solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap();
        assert!(r.converged && r.residual <= 1e-10, "{}", r.reason);
        runs.push(r);
    }
    let (kept, fresh) = (&runs[0], &runs[1]);
    assert!(kept.factorizations.kept > 0, "{:?}", kept.factorizations);
    assert_eq!(fresh.factorizations.kept, 0, "{:?}", fresh.factorizations);
    assert!(kept.factorizations.factorizations < fresh.factorizations.factorizations);
    let refactorized: Vec<bool> = kept.history[1..].iter().map(|h| h.factorized).collect();
    assert!(refactorized[0] && refactorized.iter().any(|f| !f), "{refactorized:?}");
    let d = rel_diff(&kept.x, &fresh.x);
    assert!(d < 1e-8, "states differ by {d:e}");
    let l = |x: &[Vec3]| lamina::model::observables::extent(x, p.axis);
    assert!((l(&kept.x) - l(&fresh.x)).abs() < 1e-10, "l {} vs {}", l(&kept.x), l(&fresh.x));
    // applications: 2 per GMRES iteration, 1 per residual (the start's and each step's): the
    // pinning shifts and the final drift cost none with the direct sum
    for r in &runs {
        let residuals: usize = 1 + r.history[1..].iter().map(|h| 1 + h.rejected).sum::<usize>();
        assert!(
            r.mobility_applications <= 2 * r.gmres_iterations + residuals,
            "{} applications",
            r.mobility_applications
        );
        assert_eq!(r.history.last().map(|h| h.applications), Some(r.mobility_applications));
    }
}

/// Newton with the two-level preconditioner (coarse LU side by side with the local one, the
/// coarse operator assembled in parallel) and a continuation with exact tangents give bitwise the
/// same states on 1 and 2 threads, from a tilted start (bending and the geometric term active).
#[test]
fn steady_and_continuation_do_not_depend_on_the_thread_count() {
    let base = std::env::temp_dir().join(format!("lamina-threads-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let mut got = Vec::new();
    for threads in ["1", "2"] {
        let out = base.join(format!("steady-{threads}"));
        let st = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
            .args(["steady", "-q", "--threads", threads, "--out"])
            .arg(&out)
            .args(["--set", "sheet.resolution=8", "--set", "ca=0.3", "--set", "init.rotate=[20, 10, 0]"])
            .output()
            .unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        let cp = std::fs::read_to_string(out.join("checkpoint.json")).unwrap();
        let out_c = base.join(format!("cont-{threads}"));
        let st = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
            .args(["continue", "--param", "ca", "--from", "0.3", "--to", "0.32", "--ds", "0.01", "--max-points", "3"])
            .args(["--eigs", "0", "-q", "--threads", threads, "--out"])
            .arg(&out_c)
            .args(["--set", "sheet.resolution=8", "--set", "c=2e-5"])
            .output()
            .unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        let csv = std::fs::read_to_string(out_c.join("branch.csv")).unwrap();
        let cols: Vec<String> = csv.lines().map(|l| l.split(',').take(9).collect::<Vec<_>>().join(",")).collect();
        got.push((cp, cols));
    }
    let positions = |s: &str| {
        let v: serde_json::Value = serde_json::from_str(s).unwrap();
        v["x"].clone()
    };
    assert!(positions(&got[0].0).is_array(), "checkpoint without positions");
    assert_eq!(positions(&got[0].0), positions(&got[1].0), "steady state differs between 1 and 2 threads");
    assert!(got[0].1.len() >= 3, "{:?}", got[0].1);
    assert_eq!(got[0].1, got[1].1, "branch differs between 1 and 2 threads");
    let _ = std::fs::remove_dir_all(&base);
}

/// Biaxial flow: the rotation phase condition's section moves with the branch. With the section
/// kept at the first point, this coarse Yeoh disc's continuation stalled on its stretched branch
/// ("the corrector failed down to ds = 7e-7 at ca = 0.4458", before the range's end), as the
/// paper-mesh disc did at Ca = 0.3035.
#[test]
fn biaxial_continuation_runs_the_whole_stretched_branch() {
    let out = std::env::temp_dir().join(format!("lamina-biax-cont-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["continue", "--param", "ca", "--from", "0.2", "--to", "0.45", "--max-points", "60", "--eigs", "0"])
        .args(["--ds", "0.02", "--ds-max", "0.3", "-q", "--threads", "1", "--out"])
        .arg(&out)
        .args(["--set", "sheet.resolution=8", "--set", "c=2e-5", "--set", "flow.kind=biaxial"])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["message"], "ca left [0.2, 0.45]", "{m}");
    let folds = m["folds"].as_array().unwrap();
    assert_eq!(folds.len(), 2, "{m}");
    let _ = std::fs::remove_dir_all(&out);
}
