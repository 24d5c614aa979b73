//! The near field (P2P) one-way against two-way on whole FMM evaluations, per leaf size, on the
//! same tree: `cargo run --release -p lamina-fmm --example p2p_scan -- N P LEAF[,LEAF...]`
//! (Oseen, N unit-disc points, order P). For each leaf size: one evaluation to build the tree
//! and operators, then 3 rounds of (one-way, two-way) evaluations, alternating; prints the best
//! leaf-pass and total times of each as CSV.
use lamina_fmm::{Fmm, FmmOptions};
use lamina_kernels::{KernelSpec, Vec3};
use rand::{RngExt, SeedableRng};

fn main() {
    // LAMINA_NO_SIMD_DISPATCH, LAMINA_EXACT_RSQRT, LAMINA_AVX2_NO_FMA: the direct sums' code paths
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a.get(1).map(|s| s.parse().unwrap()).unwrap_or(100_000);
    let p: usize = a.get(2).map(|s| s.parse().unwrap()).unwrap_or(9);
    let leaves: Vec<usize> =
        a.get(3).map(|s| s.split(',').map(|v| v.parse().unwrap()).collect()).unwrap_or(vec![256, 512, 1024, 2048]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let pts: Vec<Vec3> = (0..n)
        .map(|_| loop {
            let (x, y): (f64, f64) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            if x * x + y * y < 1.0 {
                break [x, y, 0.0];
            }
        })
        .collect();
    let f: Vec<Vec3> = (0..n).map(|_| [0, 1, 2].map(|_| rng.random_range(-1.0..1.0))).collect();
    println!(
        "n,p,leaf,leaves,p2p_pairs,leaf_oneway_s,leaf_twoway_s,total_oneway_s,total_twoway_s,leaf_ratio,total_ratio"
    );
    for &leaf in &leaves {
        let opts = FmmOptions { tol: 1e-6, order: Some(p), leaf_size: Some(leaf), ..Default::default() };
        let mut fmm = Fmm::new(KernelSpec::Oseen, opts).unwrap();
        let mut u = vec![[0.0; 3]; n];
        let st0 = fmm.evaluate(&pts, &f, &mut u).unwrap();
        let mut best = [[f64::INFINITY; 2]; 2]; // [one, two] x [leaf, total]
        for _ in 0..3 {
            for (w, b) in best.iter_mut().enumerate() {
                fmm.set_p2p_two_way(w == 1);
                let st = fmm.evaluate(&pts, &f, &mut u).unwrap();
                assert!(st.tree_reused);
                b[0] = b[0].min(st.t_leaf);
                b[1] = b[1].min(st.t_total);
            }
        }
        println!(
            "{n},{p},{leaf},{},{},{:.4},{:.4},{:.4},{:.4},{:.2},{:.2}",
            st0.leaves,
            st0.p2p_pairs,
            best[0][0],
            best[1][0],
            best[0][1],
            best[1][1],
            best[0][0] / best[1][0],
            best[0][1] / best[1][1]
        );
    }
}
