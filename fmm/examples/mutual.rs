//! Micro-benchmark of the near-field (P2P) loops on two leaves of `n` points each, one thread:
//! two one-way `Kernel::accumulate` calls against the two-way loops
//! (`lamina_kernels::mutual_variant`: 0 the previous unblocked loop, 1 blocked with one row,
//! 2 blocked with two rows = `Kernel::accumulate_mutual`).
//!
//! `cargo run --release -p lamina-fmm --example mutual -- [n ...]`; prints CSV
//! `kernel,n,oneway_pairs_per_s,v0,v1,v2` (pairs: both directions counted, 2 n^2 per call), best
//! of 5 interleaved trials of about 0.1 s each.
use lamina_kernels::{mutual_variant, Kernel, KernelSpec, SourcesBuf, Vec3};
use rand::{RngExt, SeedableRng};
use std::time::Instant;

fn run(spec: KernelSpec, n: usize) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    // two neighbouring leaves of a sheet: unit squares side by side, points near z = 0
    let mut pts = |dx: f64| -> Vec<Vec3> {
        (0..n)
            .map(|_| [rng.random_range(0.0..1.0) + dx, rng.random_range(0.0..1.0), rng.random_range(-0.01..0.01)])
            .collect()
    };
    let (pa, pb) = (pts(0.0), pts(1.0));
    let f: Vec<Vec3> = (0..n).map(|i| [(i as f64).sin(), (i as f64).cos(), 0.3]).collect();
    let (sa, sb) = (SourcesBuf::from_aos(&pa, &f), SourcesBuf::from_aos(&pb, &f));
    let reps = (2e7 / (n * n) as f64).ceil() as usize;
    let (mut oa, mut ob) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    let mut best = [f64::INFINITY; 4];
    let name = match spec {
        KernelSpec::Oseen => "oseen",
        KernelSpec::Regularized { .. } => "regularized",
        KernelSpec::Brinkman { .. } => "brinkman",
    };
    for _ in 0..5 {
        for (v, b) in best.iter_mut().enumerate() {
            let t = Instant::now();
            for _ in 0..reps {
                if v == 0 {
                    spec.accumulate(&pa, sb.view(), &mut oa, false);
                    spec.accumulate(&pb, sa.view(), &mut ob, false);
                } else {
                    mutual_variant(spec, v - 1, sa.view(), sb.view(), &mut oa, &mut ob);
                }
            }
            *b = b.min(t.elapsed().as_secs_f64());
        }
    }
    let pairs = (2 * n * n * reps) as f64;
    println!(
        "{name},{n},{:.3e},{:.3e},{:.3e},{:.3e}",
        pairs / best[0],
        pairs / best[1],
        pairs / best[2],
        pairs / best[3]
    );
    let _ = (oa[0], ob[0], lamina_kernels::Oseen.name());
}

fn main() {
    // LAMINA_NO_SIMD_DISPATCH, LAMINA_EXACT_RSQRT, LAMINA_AVX2_NO_FMA: the direct sums' code paths
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    let ns: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().expect("n")).collect();
    let ns = if ns.is_empty() { vec![32, 64, 128, 256, 460, 600, 1024, 2048] } else { ns };
    println!("kernel,n,oneway,v0_old_mutual,v1_blocked_1row,v2_blocked_2rows");
    for &n in &ns {
        for spec in [
            KernelSpec::Oseen,
            KernelSpec::Regularized { kappa: 200.0 },
            KernelSpec::Brinkman { alpha: 3.0, self_kappa: 200.0 },
        ] {
            run(spec, n);
        }
    }
}
