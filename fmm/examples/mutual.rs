//! Micro-benchmark: `Kernel::accumulate_mutual` against two one-way `accumulate` calls on two
//! leaves of `N` points (CPU time of one thread).
use lamina_kernels::{Kernel, Oseen, Regularized, SourcesBuf, Vec3};
use rand::{Rng, SeedableRng};
fn run<K: Kernel>(name: &str, k: &K, n: usize) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut pts = |dx: f64| -> Vec<Vec3> {
        (0..n).map(|_| [rng.gen_range(0.0..1.0) + dx, rng.gen_range(0.0..1.0), 0.0]).collect()
    };
    let (pa, pb) = (pts(0.0), pts(1.0));
    let f: Vec<Vec3> = (0..n).map(|i| [(i as f64).sin(), (i as f64).cos(), 0.3]).collect();
    let (sa, sb) = (SourcesBuf::from_aos(&pa, &f), SourcesBuf::from_aos(&pb, &f));
    let reps = 200;
    let (mut oa, mut ob) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    let t = std::time::Instant::now();
    for _ in 0..reps {
        k.accumulate(&pa, sb.view(), &mut oa);
        k.accumulate(&pb, sa.view(), &mut ob);
    }
    let two = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    for _ in 0..reps {
        k.accumulate_mutual(sa.view(), sb.view(), &mut oa, &mut ob);
    }
    let one = t.elapsed().as_secs_f64();
    let pairs = (2 * n * n * reps) as f64;
    println!(
        "{name} n {n}: two one-way {:.2e} pairs/s, mutual {:.2e} pairs/s ({:.2}x)",
        pairs / two,
        pairs / one,
        two / one
    );
}
fn main() {
    for n in [128, 463, 1024] {
        run("oseen", &Oseen, n);
        run("regularized", &Regularized::new(200.0), n);
    }
}
