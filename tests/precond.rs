//! The preconditioner's near-field local part (`solve::precond::LocalPart`, `solve::precond::nearfield`):
//! it cuts GMRES iterations at a fixed blob and converges to the same steady state, its
//! refactorization is bitwise a fresh factorization, its result does not depend on the thread
//! count, and bad selections are refused with clear errors.

use lamina::model::system::SimError;
use lamina::run::steady::{prepare, Prepared};
use lamina::scene::Scene;
use lamina::solve::newton::{solve_steady, SteadyOptions, SteadyResult};
use lamina::solve::precond::{LocalPart, PrecondError, SparseLuPrecond, NEAR_RADIUS};
use lamina::Vec3;

fn prepared(sets: &[&str]) -> Prepared {
    let all: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    prepare(Scene::from_toml_str("", "test", &all).unwrap()).unwrap()
}

fn steady(p: &mut Prepared, local: LocalPart) -> SteadyResult {
    let so = SteadyOptions {
        l_rest: p.l_rest,
        axis: p.axis,
        m0: p.m0,
        dt0: p.default_dt0(),
        coarse: p.coarse.clone(),
        local: Some(local),
        ..Default::default()
    };
    let x0 = p.x0.clone();
    solve_steady(&mut p.sys, &x0, p.phase, &so, &mut |_| {}).unwrap()
}

/// A fixed blob wider than the mesh spacing: 10 rings with `kappa = 7.8`, `kappa l_min = 0.78`
/// (what `kappa = 43.684` is at 56 rings). Measured (this test's setting, `lamina steady`):
/// the self-mobility part takes 3 6 9 29 59 63 80 GMRES iterations per Newton step (249), the
/// near field 2 3 4 8 16 19 27 (79), to the same state (l = 3.09830959).
#[test]
fn the_near_field_cuts_gmres_iterations_at_a_fixed_blob_to_the_same_state() {
    let sets = ["sheet.resolution=10", "ca=0.2", "hydro.kappa=7.8", "output.frames_every=0"];
    let mut p = prepared(&sets);
    assert!((p.scene.kernel().tensor([0.0; 3])[0][0] - 7.8 / (2.0 * std::f64::consts::PI.powf(1.5))).abs() < 1e-12);
    let old = steady(&mut p, LocalPart::SelfMobility);
    let new = steady(&mut p, LocalPart::NearField { radius: NEAR_RADIUS });
    assert!(old.converged && new.converged, "{} / {}", old.reason, new.reason);
    assert!(
        2 * new.gmres_iterations <= old.gmres_iterations,
        "near field {} GMRES iterations, self mobility {}",
        new.gmres_iterations,
        old.gmres_iterations
    );
    // the same steady state (both to the default relative residual 1e-10)
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (a, b) in new.x.iter().zip(&old.x) {
        for k in 0..3 {
            num = num.max((a[k] - b[k]).abs());
            den = den.max(b[k].abs());
        }
    }
    assert!(num < 1e-8 * den, "states differ by {num:e} (max norm)");
}

/// Under the default rule (`kappa l_min = 2.1842`) the near field does not take more GMRES
/// iterations than the self mobility (measured, 10 rings: self 55 = 3 5 6 7 10 12 12, near
/// field 43 = 3 4 5 6 7 9 9), but the default there is the self mobility (cheaper per
/// iteration); at a wider blob it is the near field.
#[test]
fn the_near_field_does_not_cost_iterations_under_the_default_rule() {
    let mut p = prepared(&["sheet.resolution=10", "ca=0.3", "output.frames_every=0"]);
    if LocalPart::overridden().is_none() {
        assert_eq!(LocalPart::default_for(&p.sys).unwrap(), LocalPart::SelfMobility);
        let q = prepared(&["sheet.resolution=10", "hydro.kappa=7.8"]);
        assert_eq!(LocalPart::default_for(&q.sys).unwrap(), LocalPart::NearField { radius: NEAR_RADIUS });
    }
    let old = steady(&mut p, LocalPart::SelfMobility);
    let new = steady(&mut p, LocalPart::NearField { radius: NEAR_RADIUS });
    assert!(old.converged && new.converged);
    assert!(new.gmres_iterations <= old.gmres_iterations, "{} vs {}", new.gmres_iterations, old.gmres_iterations);
}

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

fn bits(z: &[f64]) -> Vec<u64> {
    z.iter().map(|v| v.to_bits()).collect()
}

/// Refactorizing the near-field preconditioner at a new state gives bitwise a fresh one (its
/// neighbourhoods are fixed by the rest mesh), and the result is the same on 1 and 2 threads.
#[test]
fn near_field_refactorization_is_fresh_and_thread_count_independent() {
    let p = prepared(&["sheet.resolution=8", "hydro.kappa=5", "kb=0.01", "c=0.01"]);
    let local = LocalPart::NearField { radius: NEAR_RADIUS };
    let x1 = deformed(&p);
    let x2: Vec<Vec3> = x1.iter().map(|q| [1.1 * q[0], q[1] + 0.03 * q[0], 0.9 * q[2]]).collect();
    let r: Vec<f64> = (0..3 * x1.len()).map(|k| ((k as f64) * 0.754877666).fract() - 0.5).collect();
    let solve = |pc: &mut SparseLuPrecond| {
        let mut z = r.clone();
        pc.solve_in_place(&mut z);
        z
    };
    let fresh = |x: &[Vec3], a: f64| {
        let mut pc = SparseLuPrecond::with_local(&p.sys, x, p.m0, a, local).unwrap();
        assert_eq!(pc.local_part(), local);
        let (set, _, fallbacks) = pc.near_stats().unwrap();
        assert!(set > 3.0 && fallbacks == 0, "{set} {fallbacks}");
        solve(&mut pc)
    };
    let z2 = fresh(&x2, 0.3);
    let mut pc = SparseLuPrecond::with_local(&p.sys, &x1, p.m0, 1.0, local).unwrap();
    pc.refactor(&p.sys, &x2, p.m0, 0.3).unwrap();
    assert!(bits(&solve(&mut pc)) == bits(&z2), "refactorization differs from a fresh factorization");
    // and at the flat rest state (fewer stiffness entries)
    let flat = p.mesh.nodes.clone();
    pc.refactor(&p.sys, &flat, p.m0, 1.0).unwrap();
    assert!(bits(&solve(&mut pc)) == bits(&fresh(&flat, 1.0)), "flat: refactorization differs from a fresh one");
    // it differs from the self-mobility part
    let zs = solve(&mut SparseLuPrecond::with_local(&p.sys, &x2, p.m0, 0.3, LocalPart::SelfMobility).unwrap());
    assert!(bits(&zs) != bits(&z2));
    // thread counts, with the coarse correction attached (resolution 8 has one, of 4 rings)
    let with_coarse = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut pc = SparseLuPrecond::with_local(&p.sys, &x2, p.m0, 0.3, local).unwrap().with_coarse(
                p.coarse.as_ref(),
                &p.sys,
                &x2,
                0.3,
                true,
            );
            assert!(pc.has_coarse());
            solve(&mut pc)
        })
    };
    assert!(bits(&with_coarse(1)) == bits(&with_coarse(2)), "1 and 2 threads differ");
}

/// `LAMINA_PRECOND` values: parsed, or refused with the variable named; the near field refuses
/// a kernel without a regularized self term, and the default for such a kernel is the self
/// mobility.
#[test]
fn selections_and_their_errors() {
    assert_eq!(LocalPart::parse("self").unwrap(), LocalPart::SelfMobility);
    assert_eq!(LocalPart::parse(" near ").unwrap(), LocalPart::NearField { radius: NEAR_RADIUS });
    assert_eq!(LocalPart::parse("near:2.5").unwrap(), LocalPart::NearField { radius: 2.5 });
    for bad in ["", "nearfield", "near:", "near:-1", "near:nan", "near:x"] {
        let e = LocalPart::parse(bad).unwrap_err().to_string();
        assert!(e.contains("LAMINA_PRECOND") && e.contains("near:R"), "{bad:?}: {e}");
    }
    let p = prepared(&["sheet.resolution=4", "hydro.kernel=\"brinkman\"", "hydro.alpha=2"]);
    let x = p.mesh.nodes.clone();
    if LocalPart::overridden().is_none() {
        assert_eq!(LocalPart::default_for(&p.sys).unwrap(), LocalPart::SelfMobility);
    }
    let e = SparseLuPrecond::with_local(&p.sys, &x, p.m0, 0.0, LocalPart::NearField { radius: 3.0 })
        .err()
        .expect("the Brinkman kernel has no near field here")
        .to_string();
    assert!(e.contains("regularized Stokeslet"), "{e}");
    let p = prepared(&["sheet.resolution=4"]);
    let x = p.mesh.nodes.clone();
    let e = SparseLuPrecond::with_local(&p.sys, &x[1..], p.m0, 0.0, LocalPart::NearField { radius: 3.0 })
        .err()
        .expect("a state of the wrong length");
    assert!(matches!(e, PrecondError::Length { got, nodes } if got + 1 == nodes), "{e:?}");
    assert!(e.to_string().contains("positions for a mesh of"), "{e}");
    // a solver's preconditioner error crosses into the model's SimError typed (not as an
    // "invalid mesh" message), and comes back out by downcasting
    let msg = e.to_string();
    let s: SimError = e.into();
    assert_eq!(s.to_string(), msg);
    match &s {
        SimError::Precond(b) => assert!(matches!(b.downcast_ref::<PrecondError>(), Some(PrecondError::Length { .. }))),
        other => panic!("{other:?}"),
    }
}
