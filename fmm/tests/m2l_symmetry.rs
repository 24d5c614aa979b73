//! The M2L kernel tables derived from the cube's symmetries equal the directly evaluated ones.

use lamina_fmm::fftm2l::{build_tables, canonical, tv_index, tv_of_index, FftPlan};
use lamina_kernels::{Brinkman, Kernel, Oseen, Regularized};

fn all_v() -> Vec<usize> {
    (0..343usize).filter(|&i| tv_of_index(i).iter().any(|v| v.abs() > 1)).collect()
}

fn check<K: Kernel>(name: &str, k: &K, p: usize, hw: f64) {
    let plan = FftPlan::new(p);
    let needed = all_v();
    assert_eq!(needed.len(), 316);
    let derived = build_tables(&plan, k, &needed, hw, 1.05);
    let mut worst = 0.0f64;
    for (i, tab) in &derived {
        let direct = plan.kernel_table(k, tv_of_index(*i), hw, 1.05);
        let scale = direct.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let err = tab.iter().zip(&direct).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        worst = worst.max(err / scale);
        // the canonical representatives themselves are copied, bit for bit
        if canonical(tv_of_index(*i)).0 == tv_of_index(*i) {
            assert!(tab == &direct, "{name} p {p}: canonical table {:?} not the evaluated one", tv_of_index(*i));
        }
    }
    assert!(worst < 1e-13, "{name} p {p}: derived tables off by {worst:e} relative");
    eprintln!("{name} p {p}: worst relative deviation {worst:e} over 316 tables");
}

#[test]
fn m2l_tables_from_the_cube_symmetry() {
    // the signed permutations map the canonical vector back to every vector
    for i in all_v() {
        let t = tv_of_index(i);
        let (t0, s) = canonical(t);
        assert!(t0[0] >= t0[1] && t0[1] >= t0[2] && t0[2] >= 0);
        for a in 0..3 {
            assert_eq!(t[a], s.sign[a] * t0[s.perm[a]], "{t:?}");
        }
        assert_eq!(tv_index(t), i);
    }
    let canon: std::collections::BTreeSet<[i32; 3]> =
        all_v().into_iter().map(|i| canonical(tv_of_index(i)).0).collect();
    assert_eq!(canon.len(), 16, "canonical V-list vectors: {canon:?}");
    check("oseen", &Oseen, 4, 1.0);
    check("oseen", &Oseen, 7, 1.0);
    check("regularized", &Regularized::new(3.0), 5, 0.5);
    check("brinkman", &Brinkman::new(2.0, 50.0), 6, 0.25);
}
