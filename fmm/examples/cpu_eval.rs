//! Per-evaluation wall time and process CPU time (all threads, from `/proc/self/stat`, so less
//! disturbed by a loaded machine than wall time) of the FMM on uniform unit-disc points:
//! `cargo run --release -p lamina-fmm --example cpu_eval -- N TOL REPEAT`.
//! `KAPPA=k` takes the regularized Stokeslet instead of Oseen, `SX=s` stretches the disc along
//! x by `s` and squeezes y by `sqrt s` (a stretched sheet), `DIRECT=1` also times the symmetric
//! direct sum (`accumulate_symmetric`, what lamina's `DirectMobility` applies) on the same points,
//! `LEAF=m` sets the leaf size (sources + targets per leaf; default: the calibrated one).
//! Used for the 1e6-point bisect and the in-loop ratio of `validation/fmm/README.md`, "Session 12".
use lamina_fmm::{Fmm, FmmOptions};
use lamina_kernels::{KernelSpec, SourcesBuf};
use rand::{RngExt, SeedableRng};

/// CPU seconds of this process so far (user + system, all threads; 10 ms resolution).
fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s.rsplit_once(") ").map(|(_, r)| r.split(' ').collect()).unwrap_or_default();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn main() {
    // LAMINA_NO_SIMD_DISPATCH, LAMINA_EXACT_RSQRT, LAMINA_AVX2_NO_FMA: the direct sums' code paths
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    let a: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: &str| a.get(i).cloned().unwrap_or_else(|| d.to_string());
    let n: usize = arg(1, "100000").parse().expect("N");
    let tol: f64 = arg(2, "1e-6").parse().expect("TOL");
    let rep: usize = arg(3, "2").parse().expect("REPEAT");
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let spec = env("KAPPA").map_or(KernelSpec::Oseen, |kappa| KernelSpec::Regularized { kappa });
    let sx = env("SX").unwrap_or(1.0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let pts: Vec<[f64; 3]> = (0..n)
        .map(|_| loop {
            let x: f64 = rng.random_range(-1.0..1.0);
            let y: f64 = rng.random_range(-1.0..1.0);
            if x * x + y * y < 1.0 {
                break [x * sx, y / sx.sqrt(), 0.0];
            }
        })
        .collect();
    let f: Vec<[f64; 3]> = (0..n)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let leaf_size = env("LEAF").map(|m| m as usize);
    let mut fmm = Fmm::new(spec, FmmOptions { tol, leaf_size, ..Default::default() }).expect("FMM options");
    let mut u = vec![[0.0; 3]; n];
    let load = || std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim().to_string();
    let (c, t) = (cpu(), std::time::Instant::now());
    let st = fmm.evaluate(&pts, &f, &mut u).expect("evaluation");
    println!(
        "first wall {:.3} cpu {:.2} p {} leaf {} levels {} leaves {} boxes {} m2l {} p2p {}",
        t.elapsed().as_secs_f64(),
        cpu() - c,
        fmm.order(),
        fmm.leaf_size(),
        st.levels,
        st.leaves,
        st.boxes,
        st.m2l_pairs,
        st.p2p_pairs
    );
    for _ in 0..rep {
        let (c, t) = (cpu(), std::time::Instant::now());
        let st = fmm.evaluate(&pts, &f, &mut u).expect("evaluation");
        println!(
            "eval wall {:.3} cpu {:.2} up {:.3} down {:.3} leaf {:.3} | {}",
            t.elapsed().as_secs_f64(),
            cpu() - c,
            st.t_up,
            st.t_down,
            st.t_leaf,
            load()
        );
    }
    println!("checksum {:.12e}", u.iter().map(|v| v[0] + v[1] + v[2]).sum::<f64>());
    if std::env::var_os("DIRECT").is_some() {
        let buf = SourcesBuf::from_aos(&pts, &f);
        let mut d = vec![[0.0; 3]; n];
        for _ in 0..rep {
            d.iter_mut().for_each(|v| *v = [0.0; 3]);
            let (c, t) = (cpu(), std::time::Instant::now());
            spec.accumulate_symmetric(&pts, buf.view(), &mut d, true);
            println!("direct wall {:.3} cpu {:.2} | {}", t.elapsed().as_secs_f64(), cpu() - c, load());
        }
        let (l2, mx) = lamina_fmm::rel_errors(&u, &d);
        println!("relL2 {l2:.2e} max {mx:.2e}");
    }
}
