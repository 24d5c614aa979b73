//! One-way against symmetric direct sums for targets = sources on a disc mesh's nodes (rings of
//! `4 i` nodes, ring by ring, as `lamina::model::mesh::Mesh::disc`), serial and on rayon pools of
//! 1 and 2 threads:
//! `cargo run --release -p lamina-kernels --example symmetric -- [RINGS...] [--kappa K] [--blocks 64,128,256]`.
//! Default rings 20, 40, 70 (841, 3281, 9941 nodes), regularized kernel with `kappa = 2.1842 /
//! 0.05`. Each configuration is timed as the median of interleaved repetitions (one-way,
//! symmetric, one-way, ...), so the printed ratio compares runs under the same machine load.
use lamina_kernels::*;

fn disc(rings: usize) -> Vec<Vec3> {
    let mut p = vec![[0.0, 0.0, 0.0]];
    for i in 1..=rings {
        let r = i as f64 / rings as f64;
        for k in 0..4 * i {
            let t = std::f64::consts::TAU * k as f64 / (4 * i) as f64;
            p.push([r * t.cos(), r * t.sin(), 0.0]);
        }
    }
    p
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    // LAMINA_NO_SIMD_DISPATCH, LAMINA_EXACT_RSQRT, LAMINA_AVX2_NO_FMA: the direct sums' code paths
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    let mut rings = Vec::new();
    let mut kappa = 2.1842 / 0.05;
    let mut blocks = vec![SYM_BLOCK];
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--kappa" => kappa = args.next().expect("kappa").parse().expect("kappa"),
            "--blocks" => blocks = args.next().expect("blocks").split(',').map(|b| b.parse().expect("block")).collect(),
            r => rings.push(r.parse::<usize>().expect("rings")),
        }
    }
    if rings.is_empty() {
        rings = vec![20, 40, 70];
    }
    let k = KernelSpec::Regularized { kappa };
    println!("simd: {}, {k:?}", direct_simd_level());
    println!("{:>6} {:>7} {:>6} {:>12} {:>12} {:>7}", "N", "threads", "block", "one-way ms", "sym ms", "ratio");
    for &nr in &rings {
        let p = disc(nr);
        let n = p.len();
        let f: Vec<Vec3> = (0..n).map(|i| [(i as f64).sin(), (0.3 * i as f64).cos(), 0.2]).collect();
        let src = SourcesBuf::from_aos(&p, &f);
        let reps = ((2e8 / (n * n) as f64).ceil() as usize).clamp(3, 41);
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            for &b in &blocks {
                let mut out = vec![[0.0; 3]; n];
                let (mut t1, mut t2) = (Vec::new(), Vec::new());
                pool.install(|| {
                    for _ in 0..reps {
                        let t = std::time::Instant::now();
                        k.accumulate(&p, src.view(), &mut out, true);
                        t1.push(t.elapsed().as_secs_f64());
                        let t = std::time::Instant::now();
                        k.accumulate_symmetric_blocked(&p, src.view(), &mut out, true, b);
                        t2.push(t.elapsed().as_secs_f64());
                    }
                });
                let (a, s) = (median(t1), median(t2));
                println!("{n:>6} {threads:>7} {b:>6} {:>12.3} {:>12.3} {:>7.2}", a * 1e3, s * 1e3, a / s);
            }
        }
    }
}
