//! The FMM against the direct sum: every kernel, several point sets, degenerate sets,
//! determinism across thread counts, tree reuse. Small N and small leaves, so every list
//! (U, V, W, X) and pass runs and trees are several levels deep.

use lamina_fmm::{rel_errors, Fmm, FmmError, FmmOptions};
use lamina_kernels::{KernelSpec, SourcesBuf, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn forces(n: usize, seed: u64) -> Vec<Vec3> {
    let mut r = rng(seed);
    (0..n).map(|_| [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)]).collect()
}

fn disc(n: usize, seed: u64) -> Vec<Vec3> {
    let mut r = rng(seed);
    (0..n)
        .map(|_| loop {
            let (x, y): (f64, f64) = (r.random_range(-1.0..1.0), r.random_range(-1.0..1.0));
            if x * x + y * y < 1.0 {
                break [x, y, 0.0];
            }
        })
        .collect()
}

fn wrinkled(n: usize, seed: u64) -> Vec<Vec3> {
    disc(n, seed).into_iter().map(|[x, y, _]| [3.0 * x, 0.3 * y, 0.1 * (12.0 * x).sin()]).collect()
}

fn cloud(n: usize, seed: u64) -> Vec<Vec3> {
    let mut r = rng(seed);
    (0..n).map(|_| [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)]).collect()
}

fn clustered(n: usize, seed: u64) -> Vec<Vec3> {
    // a broad Gaussian-ish cloud plus a tight cluster: depths differ a lot -> W and X lists
    let mut r = rng(seed);
    (0..n)
        .map(|i| {
            let s = if i % 3 == 0 { 1e-3 } else { 0.5 };
            let c = if i % 3 == 0 { [0.3, 0.2, 0.1] } else { [0.0; 3] };
            [0, 1, 2].map(|d| c[d] + s * (r.random_range(-1.0f64..1.0).powi(3)))
        })
        .collect()
}

fn two_sheets(n: usize, seed: u64) -> Vec<Vec3> {
    disc(n, seed)
        .into_iter()
        .enumerate()
        .map(|(i, [x, y, z])| if i % 2 == 0 { [x, y, z] } else { [x + 40.0, y, z + 5.0] })
        .collect()
}

fn direct(k: KernelSpec, src: &[Vec3], f: &[Vec3], tgt: &[Vec3]) -> Vec<Vec3> {
    let mut out = vec![[0.0; 3]; tgt.len()];
    k.accumulate(tgt, SourcesBuf::from_aos(src, f).view(), &mut out, true);
    out
}

fn check(k: KernelSpec, pts: &[Vec3], tol: f64, leaf: usize) -> (f64, Fmm) {
    let f = forces(pts.len(), 7);
    let mut fmm = Fmm::new(k, FmmOptions { tol, leaf_size: Some(leaf), ..Default::default() }).unwrap();
    let mut u = vec![[0.0; 3]; pts.len()];
    fmm.evaluate(pts, &f, &mut u).unwrap();
    let d = direct(k, pts, &f, pts);
    let (l2, _) = rel_errors(&u, &d);
    assert!(l2 <= tol, "{k:?}, {} points: relative L2 error {l2:e} > tol {tol:e}", pts.len());
    (l2, fmm)
}

const OSEEN: KernelSpec = KernelSpec::Oseen;
const REG: KernelSpec = KernelSpec::Regularized { kappa: 40.0 };
const BRINK: KernelSpec = KernelSpec::Brinkman { alpha: 4.0, self_kappa: 40.0 };

#[test]
fn oseen_point_sets() {
    for (name, pts) in [
        ("disc", disc(2000, 1)),
        ("wrinkled", wrinkled(2000, 2)),
        ("cloud", cloud(1500, 3)),
        ("clustered", clustered(2000, 4)),
        ("two sheets", two_sheets(2000, 5)),
    ] {
        let (_, fmm) = check(OSEEN, &pts, 1e-4, 24);
        let t = fmm.tree().unwrap();
        assert!(t.depth() >= 4, "{name}: depth {}", t.depth());
    }
}

#[test]
fn clustered_set_exercises_all_lists() {
    let pts = clustered(2000, 4);
    let (_, fmm) = check(OSEEN, &pts, 1e-4, 24);
    let l = &fmm.tree().unwrap().lists;
    let count = |v: &Vec<Vec<u32>>| v.iter().map(|x| x.len()).sum::<usize>();
    assert!(
        count(&l.u) > 0 && count(&l.v) > 0 && count(&l.w) > 0 && count(&l.x) > 0,
        "U {} V {} W {} X {}",
        count(&l.u),
        count(&l.v),
        count(&l.w),
        count(&l.x)
    );
}

#[test]
fn regularized_matches_regularized_direct_sum() {
    for pts in [disc(2000, 11), clustered(1500, 12), wrinkled(1500, 13)] {
        let (_, fmm) = check(REG, &pts, 1e-4, 24);
        // near-field guarantee: no box narrower than the radius where G_k = Oseen to tol/10
        let t = fmm.tree().unwrap();
        let rmin = fmm.params().min_width;
        assert!(rmin > 0.0);
        for n in &t.nodes {
            assert!(2.0 * n.half >= rmin * (1.0 - 1e-12) || n.level == 0);
        }
    }
    // dense points, wide blob: the guarantee caps the tree, the result still matches
    let (_, fmm) = check(KernelSpec::Regularized { kappa: 3.0 }, &disc(1500, 14), 1e-5, 16);
    assert!(fmm.tree().unwrap().depth() <= 2);
}

#[test]
fn brinkman_point_sets() {
    for pts in [disc(1500, 21), cloud(1200, 22), clustered(1500, 23)] {
        check(BRINK, &pts, 1e-4, 24);
    }
    check(KernelSpec::Brinkman { alpha: 40.0, self_kappa: 80.0 }, &disc(1500, 24), 1e-4, 24);
}

#[test]
fn tighter_tolerance_is_met() {
    check(OSEEN, &disc(2500, 31), 1e-6, 40);
    check(REG, &wrinkled(2000, 32), 1e-6, 40);
    // high accuracy (p 11, singular-value cut 1e-12): the old single-matrix pseudo-inverse
    // saturated near 1e-8
    check(OSEEN, &disc(2000, 33), 1e-8, 60);
}

#[test]
fn separate_targets() {
    let src = disc(1500, 41);
    let tgt = cloud(700, 42);
    let f = forces(src.len(), 43);
    for k in [OSEEN, REG, BRINK] {
        let mut fmm = Fmm::new(k, FmmOptions { tol: 1e-4, leaf_size: Some(24), ..Default::default() }).unwrap();
        let mut u = vec![[0.0; 3]; tgt.len()];
        fmm.evaluate_targets(&src, &f, &tgt, &mut u).unwrap();
        let (l2, _) = rel_errors(&u, &direct(k, &src, &f, &tgt));
        assert!(l2 <= 1e-4, "{k:?}: {l2}");
    }
}

#[test]
fn degenerate_point_sets() {
    for k in [OSEEN, REG, BRINK] {
        let mut fmm = Fmm::new(k, FmmOptions { tol: 1e-5, leaf_size: Some(8), ..Default::default() }).unwrap();
        let sets: Vec<Vec<Vec3>> = vec![
            vec![[0.3, -0.2, 1.0]],
            vec![[1.0, 2.0, 3.0]; 50],
            (0..300).map(|i| [i as f64 * 0.01, 2.0 * i as f64 * 0.01, -(i as f64) * 0.01]).collect(),
            (0..300).map(|i| if i < 150 { [1e-9 * i as f64, 0.0, 0.0] } else { [1e6, 1e-9 * i as f64, 0.0] }).collect(),
            (0..200).map(|i| [1e8 + (i % 10) as f64 * 1e-3, (i / 10) as f64 * 1e-3, 0.0]).collect(),
        ];
        for pts in sets {
            let f = forces(pts.len(), 3);
            let mut u = vec![[0.0; 3]; pts.len()];
            fmm.evaluate(&pts, &f, &mut u).unwrap();
            let d = direct(k, &pts, &f, &pts);
            let (l2, _) = rel_errors(&u, &d);
            assert!(l2 <= 1e-5, "{k:?} {} points: {l2}", pts.len());
        }
    }
}

#[test]
fn bad_input_is_an_error() {
    assert!(matches!(Fmm::new(OSEEN, FmmOptions { tol: 0.0, ..Default::default() }), Err(FmmError::Tolerance(_))));
    assert!(Fmm::new(OSEEN, FmmOptions { tol: f64::NAN, ..Default::default() }).is_err());
    // below the calibrated floor: refused, not silently missed
    assert!(matches!(Fmm::new(OSEEN, FmmOptions { tol: 1e-11, ..Default::default() }), Err(FmmError::TooTight(_))));
    assert!(Fmm::new(KernelSpec::Regularized { kappa: -1.0 }, FmmOptions::default()).is_err());
    assert!(Fmm::new(OSEEN, FmmOptions { leaf_size: Some(0), ..Default::default() }).is_err());
    let mut fmm = Fmm::new(OSEEN, FmmOptions::default()).unwrap();
    let mut out = vec![[0.0; 3]; 2];
    assert!(matches!(fmm.evaluate(&[[0.0; 3]; 2], &[[0.0; 3]; 3], &mut out), Err(FmmError::Length(2, 3))));
    assert!(matches!(fmm.evaluate(&[[0.0; 3]; 3], &[[0.0; 3]; 3], &mut out), Err(FmmError::OutLength(3, 2))));
    assert!(matches!(
        fmm.evaluate(&[[0.0, f64::INFINITY, 0.0], [0.0; 3]], &[[0.0; 3]; 2], &mut out),
        Err(FmmError::NonFinite { .. })
    ));
    assert!(matches!(
        fmm.evaluate(&[[0.0; 3]; 2], &[[f64::NAN, 0.0, 0.0], [0.0; 3]], &mut out),
        Err(FmmError::NonFinite { .. })
    ));
    let mut empty: Vec<Vec3> = vec![];
    fmm.evaluate(&[], &[], &mut empty).unwrap();
}

fn run_with_threads(n: usize, k: KernelSpec, pts: &[Vec3], f: &[Vec3]) -> Vec<Vec3> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
    pool.install(|| {
        let mut fmm = Fmm::new(k, FmmOptions { tol: 1e-4, leaf_size: Some(24), ..Default::default() }).unwrap();
        let mut u = vec![[0.0; 3]; pts.len()];
        fmm.evaluate(pts, f, &mut u).unwrap();
        u
    })
}

#[test]
fn deterministic_across_thread_counts() {
    for (k, pts) in [(OSEEN, clustered(1500, 51)), (BRINK, disc(1200, 53))] {
        let f = forces(pts.len(), 52);
        let a = run_with_threads(1, k, &pts, &f);
        for n in [2, 8] {
            let b = run_with_threads(n, k, &pts, &f);
            assert!(a.iter().zip(&b).all(|(x, y)| x == y), "{k:?}: {n} threads differ from 1");
        }
    }
}

#[test]
fn reused_tree_equals_fresh_build() {
    let pts = wrinkled(2000, 61);
    let f = forces(pts.len(), 62);
    let opts = FmmOptions { tol: 1e-4, leaf_size: Some(24), ..Default::default() };
    let mut fmm = Fmm::new(REG, opts.clone()).unwrap();
    let mut u1 = vec![[0.0; 3]; pts.len()];
    let s1 = fmm.evaluate(&pts, &f, &mut u1).unwrap();
    assert!(!s1.tree_reused);
    // same points, new forces: tree reused, identical to a fresh FMM
    let g = forces(pts.len(), 63);
    let s2 = fmm.evaluate(&pts, &g, &mut u1).unwrap();
    assert!(s2.tree_reused);
    let mut u2 = vec![[0.0; 3]; pts.len()];
    Fmm::new(REG, opts).unwrap().evaluate(&pts, &g, &mut u2).unwrap();
    assert_eq!(u1, u2);
    // tiny moves: tree still reused, result still within tolerance
    let moved: Vec<Vec3> =
        pts.iter().enumerate().map(|(i, p)| [p[0] + 1e-7 * (i as f64).sin(), p[1], p[2] + 1e-7]).collect();
    let s3 = fmm.evaluate(&moved, &g, &mut u1).unwrap();
    assert!(s3.tree_reused);
    let (l2, _) = rel_errors(&u1, &direct(REG, &moved, &g, &moved));
    assert!(l2 <= 1e-4, "{l2}");
    // a big move: rebuilt
    let far: Vec<Vec3> = moved.iter().map(|p| [p[0] * 2.0, p[1], p[2]]).collect();
    let s4 = fmm.evaluate(&far, &g, &mut u1).unwrap();
    assert!(!s4.tree_reused);
    let (l2, _) = rel_errors(&u1, &direct(REG, &far, &g, &far));
    assert!(l2 <= 1e-4, "{l2}");
}

/// A flat sheet at z = 0 lies exactly on the root cube's level-1 split plane; its tree must still
/// be reused when the points do not move (regression: the closed-cube test missed face points by
/// rounding, so every evaluation rebuilt the tree).
#[test]
fn flat_sheet_on_a_split_plane_reuses_its_tree() {
    let pts = disc(3000, 71);
    assert!(pts.iter().all(|p| p[2] == 0.0));
    let f = forces(pts.len(), 72);
    let mut fmm =
        Fmm::new(KernelSpec::Oseen, FmmOptions { tol: 1e-4, leaf_size: Some(32), ..Default::default() }).unwrap();
    let mut u = vec![[0.0; 3]; pts.len()];
    assert!(!fmm.evaluate(&pts, &f, &mut u).unwrap().tree_reused);
    assert!(fmm.evaluate(&pts, &f, &mut u).unwrap().tree_reused);
}

/// The operators themselves (block SVDs, two-factor pseudo-inverses) do not depend on the
/// thread count: built uncached inside a 1-thread and a 4-thread pool, they are bitwise equal.
#[test]
fn operators_do_not_depend_on_the_thread_count() {
    use lamina_fmm::ops::build_c2e;
    use lamina_kernels::Oseen;
    let build = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let c = build_c2e(&Oseen, 8, 1.0).unwrap();
            let x: Vec<f64> = (0..c.up.n3 * 70).map(|i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.5).collect();
            let mut out = vec![0.0; c.up.n3 * 70];
            c.up.apply_batch(&x, 1.0, &mut out);
            (c.up.payload(), c.down.payload(), out)
        })
    };
    let (a1, b1, o1) = build(1);
    let (a4, b4, o4) = build(4);
    assert!(a1 == a4 && b1 == b4, "SVD factors differ between 1 and 4 threads");
    assert!(o1 == o4, "blocked products differ between 1 and 4 threads");
}

/// Brinkman operators are per box size. Trees rebuilt as the points move (a sheet stretching over
/// a simulation) get power-of-two root cubes, so they meet the same few sizes: the operator cache
/// stays small instead of growing at every rebuild, and the results stay within tolerance.
#[test]
fn brinkman_rebuilds_reuse_box_sizes() {
    use lamina_kernels::{Brinkman, Kernel};
    let spec = KernelSpec::Brinkman { alpha: 3.3, self_kappa: 40.0 };
    let base = disc(1500, 81);
    let f = forces(base.len(), 82);
    let mut fmm = Fmm::new(spec, FmmOptions { tol: 1e-5, leaf_size: Some(40), ..Default::default() }).unwrap();
    let mut u = vec![[0.0; 3]; base.len()];
    let mut rebuilt = 0;
    for k in 0..8 {
        let s = 1.0 + 0.03 * k as f64;
        let pts: Vec<Vec3> = base.iter().map(|p| [p[0] * s, p[1] / s, p[2]]).collect();
        rebuilt += !fmm.evaluate(&pts, &f, &mut u).unwrap().tree_reused as usize;
        if k == 7 {
            let (l2, _) = rel_errors(&u, &direct(spec, &pts, &f, &pts));
            assert!(l2 <= 1e-5, "{l2}");
        }
    }
    assert!(rebuilt >= 7, "the stretch should rebuild the tree ({rebuilt} rebuilds)");
    let sizes = lamina_fmm::ops::cached_sizes(&Brinkman::new(3.3, 40.0).far_kernel(), fmm.order());
    assert!(sizes <= fmm.tree().unwrap().depth() + 2, "{sizes} cached box sizes after {rebuilt} rebuilds");
}

/// The two-way P2P (each near pair evaluated once for both points, `Fmm::set_p2p_two_way`)
/// against the one-way sums on the same tree: equal to round-off (1e-13 of the largest
/// velocity), and bitwise the same on 1 and 2 threads. Leaves of about 300 points, so a leaf's
/// self interaction splits into blocks and the two-way loop runs over several blocks of its
/// second leaf; the regularized kernel's and the Brinkmanlet's close pairs take their special
/// paths in both directions.
#[test]
fn two_way_p2p_equals_one_way_and_does_not_depend_on_threads() {
    for k in [OSEEN, KernelSpec::Regularized { kappa: 200.0 }, BRINK] {
        let pts = wrinkled(6000, 71);
        let f = forces(pts.len(), 72);
        let run = |threads: usize, two_way: bool| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut fmm =
                    Fmm::new(k, FmmOptions { tol: 1e-4, leaf_size: Some(600), ..Default::default() }).unwrap();
                fmm.set_p2p_two_way(two_way);
                let mut u = vec![[0.0; 3]; pts.len()];
                let st = fmm.evaluate(&pts, &f, &mut u).unwrap();
                (u, st)
            })
        };
        let (one, s1) = run(2, false);
        let (two, s2) = run(2, true);
        assert!(s2.leaves > 8 && s2.levels >= 3, "{k:?}: a tree of several levels ({} leaves)", s2.leaves);
        assert_eq!(s1.p2p_pairs, s2.p2p_pairs, "{k:?}: both count the same pairs");
        let scale = one.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = one.iter().flatten().zip(two.iter().flatten()).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(err <= 1e-13 * scale, "{k:?}: two-way P2P off the one-way by {err:e} (scale {scale:e})");
        let (two1, _) = run(1, true);
        assert!(two1.iter().zip(&two).all(|(x, y)| x == y), "{k:?}: two-way P2P differs between 1 and 2 threads");
    }
}
