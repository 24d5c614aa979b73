//! The Brinkman one-shot case of issue 12: `cargo run --release -p lamina-fmm --example
//! brinkman_case -- ALPHA TOL NSRC NTGT [P]`: NSRC sources on the unit disc, NTGT targets among
//! them (evenly spaced indices, moved 1e-3 off the sheet), one `evaluate_targets` call on a fresh
//! process; prints the order, tree, set-up breakdown, the time of the call and its relative L2 /
//! max error against the direct sum.
use lamina_fmm::{rel_errors, Fmm, FmmOptions};
use lamina_kernels::{KernelSpec, SourcesBuf, Vec3};
use rand::{RngExt, SeedableRng};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: &str| a.get(i).cloned().unwrap_or(d.into());
    let alpha: f64 = arg(1, "0.001").parse().unwrap();
    let tol: f64 = arg(2, "1e-9").parse().unwrap();
    let ns: usize = arg(3, "20000").parse().unwrap();
    let nt: usize = arg(4, "60").parse().unwrap();
    let order: Option<usize> = a.get(5).map(|s| s.parse().unwrap());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let src: Vec<Vec3> = (0..ns)
        .map(|_| loop {
            let (x, y): (f64, f64) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            if x * x + y * y < 1.0 {
                break [x, y, 0.0];
            }
        })
        .collect();
    let f: Vec<Vec3> = (0..ns).map(|_| [0, 1, 2].map(|_| rng.random_range(-1.0..1.0))).collect();
    let tgt: Vec<Vec3> = (0..nt).map(|i| src[i * ns / nt]).map(|p| [p[0], p[1], 1e-3]).collect();
    let spec = KernelSpec::Brinkman { alpha, self_kappa: 50.0 };
    let mut fmm = Fmm::new(spec, FmmOptions { tol, order, ..Default::default() }).unwrap();
    let mut u = vec![[0.0; 3]; nt];
    let t = Instant::now();
    let st = fmm.evaluate_targets(&src, &f, &tgt, &mut u).unwrap();
    let tc = t.elapsed().as_secs_f64();
    let mut d = vec![[0.0; 3]; nt];
    let t = Instant::now();
    spec.accumulate(&tgt, SourcesBuf::from_aos(&src, &f).view(), &mut d, true);
    let td = t.elapsed().as_secs_f64();
    let (l2, mx) = rel_errors(&u, &d);
    println!(
        "alpha {alpha} tol {tol:e} sources {ns} targets {nt}: p {} leaf {} levels {} boxes {} | call {tc:.2} s (set-up \
         {:.2}: c2e {:.2} ({} sets computed), translations {:.2}, m2l {:.2}; up {:.3} down {:.3} leaf {:.3}) | direct \
         {td:.4} s | relL2 {l2:.2e} max {mx:.2e}",
        st.order,
        st.leaf_size,
        st.levels,
        st.boxes,
        st.t_setup,
        st.ops.t_c2e,
        st.ops.computed,
        st.ops.t_translations,
        st.ops.t_m2l,
        st.t_up,
        st.t_down,
        st.t_leaf
    );
}
