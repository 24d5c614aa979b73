//! Quick single-run throughput check of the direct sums (pairs per second), serial and
//! threaded: `cargo run --release -p lamina-kernels --example throughput -- [N]`.
//! The criterion benches in `benches/kernels.rs` are the reference measurement.
use lamina_kernels::*;
use rand::{RngExt, SeedableRng};

fn main() {
    // LAMINA_NO_SIMD_DISPATCH, LAMINA_EXACT_RSQRT, LAMINA_AVX2_NO_FMA: the direct sums' code paths
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    let n: usize = std::env::args().nth(1).map(|s| s.parse().expect("N")).unwrap_or(10_000);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut p = Vec::new();
    while p.len() < n {
        let (x, y): (f64, f64) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        if x * x + y * y <= 1.0 {
            p.push([x, y, rng.random_range(-1e-3..1e-3)]);
        }
    }
    let f: Vec<Vec3> = (0..n).map(|_| [rng.random_range(-1.0..1.0), 0.5, 0.1]).collect();
    let src = if std::env::var_os("UNSORTED").is_some() {
        SourcesBuf::from_aos(&p, &f)
    } else {
        SourcesBuf::from_aos_sorted(&p, &f)
    };
    let kappa: f64 = std::env::args()
        .nth(2)
        .map(|s| s.parse().expect("kappa"))
        .unwrap_or(2.1842 / (std::f64::consts::PI / n as f64).sqrt());
    println!("simd: {}, N = {n}, kappa = {kappa:.1}", direct_simd_level());
    for k in
        [KernelSpec::Oseen, KernelSpec::Regularized { kappa }, KernelSpec::Brinkman { alpha: 10.0, self_kappa: kappa }]
    {
        if let Ok(only) = std::env::var("ONLY") {
            if !format!("{k:?}").to_lowercase().starts_with(&only) {
                continue;
            }
        }
        for par in [false, true] {
            let mut out = vec![[0.0; 3]; n];
            let reps = (3e8 / (n * n) as f64).ceil() as usize;
            let t = std::time::Instant::now();
            let c0 = thread_cpu_ns();
            for _ in 0..reps {
                k.accumulate(&p, src.view(), &mut out, par);
            }
            let s = t.elapsed().as_secs_f64();
            let cpu = (thread_cpu_ns() - c0) as f64 * 1e-9;
            let pairs = (reps * n * n) as f64;
            if par {
                println!("{:<60} par=true  {:.3e} pairs/s (wall)", format!("{k:?}"), pairs / s);
                // the two-way sum (each pair once for both points), serial: pairs counted both ways
                let c0 = thread_cpu_ns();
                for _ in 0..reps {
                    k.accumulate_symmetric(&p, src.view(), &mut out, false);
                }
                let cpu = (thread_cpu_ns() - c0) as f64 * 1e-9;
                println!("{:<60} two-way   {:.3e} pairs per CPU-second", format!("{k:?}"), pairs / cpu);
            } else {
                println!(
                    "{:<60} serial    {:.3e} pairs/s (wall), {:.3e} pairs per CPU-second",
                    format!("{k:?}"),
                    pairs / s,
                    pairs / cpu
                );
            }
        }
    }
}

/// Nanoseconds this thread has run on a CPU (Linux schedstat); 0 elsewhere. Unlike wall time,
/// it does not count time spent waiting for a core on a loaded machine.
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}
