//! Pair interactions per second of the direct sums, for each kernel, N = 1e3 and 1e4,
//! 1 and 2 threads. Points: uniform in the unit disc (z = 0) with a small out-of-plane jitter;
//! the regularized kernel uses the paper's rule kappa = 2.1842 / h with h = sqrt(pi / N), the
//! mean spacing of such points; Brinkman alpha = 10 (self kappa as above).
//!
//! Sources are Morton-ordered (`SourcesBuf::from_aos_sorted`), as `lamina eval` does.
//!
//! `cargo bench --bench kernels` (throughput is reported as elements = pairs).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lamina_kernels::{KernelSpec, SourcesBuf, Vec3};
use rand::{RngExt, SeedableRng};

fn disc_points(n: usize, seed: u64) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut p = Vec::with_capacity(n);
    while p.len() < n {
        let (x, y): (f64, f64) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        if x * x + y * y <= 1.0 {
            p.push([x, y, rng.random_range(-1e-3..1e-3)]);
        }
    }
    let f = (0..n)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    (p, f)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("direct_sum");
    g.sample_size(10);
    for &n in &[1000usize, 10_000] {
        let (p, f) = disc_points(n, 1);
        let src = SourcesBuf::from_aos_sorted(&p, &f);
        let kappa = 2.1842 / (std::f64::consts::PI / n as f64).sqrt();
        let kernels = [
            ("oseen", KernelSpec::Oseen),
            ("regularized", KernelSpec::Regularized { kappa }),
            ("brinkman", KernelSpec::Brinkman { alpha: 10.0, self_kappa: kappa }),
        ];
        g.throughput(Throughput::Elements((n * n) as u64));
        for (name, k) in kernels {
            for threads in [1usize, 2] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut out = vec![[0.0; 3]; n];
                g.bench_with_input(BenchmarkId::new(format!("{name}/{threads}t"), n), &n, |b, _| {
                    b.iter(|| {
                        out.iter_mut().for_each(|o| *o = [0.0; 3]);
                        pool.install(|| k.accumulate(&p, src.view(), &mut out, true));
                    })
                });
            }
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
