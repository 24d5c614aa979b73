use lamina_fmm::{rel_errors, Fmm, FmmOptions};
use lamina_kernels::{KernelSpec, SourcesBuf};
use rand::{RngExt, SeedableRng};
fn main() {
    // LAMINA_NO_SIMD_DISPATCH, LAMINA_EXACT_RSQRT, LAMINA_AVX2_NO_FMA: the direct sums' code paths
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(5000);
    let p: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(6);
    let leaf: usize = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(100);
    let kern = args.get(4).map(|s| s.as_str()).unwrap_or("oseen");
    let spec = match kern {
        "reg" => {
            KernelSpec::Regularized { kappa: std::env::var("KAPPA").ok().and_then(|k| k.parse().ok()).unwrap_or(50.0) }
        }
        "brink" => KernelSpec::Brinkman { alpha: 3.0, self_kappa: 50.0 },
        _ => KernelSpec::Oseen,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let cube = std::env::var("CUBE").is_ok();
    // SX: stretch the disc along x by this factor and squeeze y by its square root (a stretched sheet)
    let sx: f64 = std::env::var("SX").ok().and_then(|k| k.parse().ok()).unwrap_or(1.0);
    let pts: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            if cube {
                [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]
            } else {
                loop {
                    let x: f64 = rng.random_range(-1.0..1.0);
                    let y: f64 = rng.random_range(-1.0..1.0);
                    if x * x + y * y < 1.0 {
                        break [x * sx, y / sx.sqrt(), 0.0];
                    }
                }
            }
        })
        .collect();
    let f: Vec<[f64; 3]> = (0..n)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let mut fmm =
        Fmm::new(spec, FmmOptions { tol: 1e-6, order: Some(p), leaf_size: Some(leaf), ..Default::default() }).unwrap();
    let mut u = vec![[0.0; 3]; n];
    let t = std::time::Instant::now();
    let st = fmm.evaluate(&pts, &f, &mut u).unwrap();
    let tf = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let st2 = fmm.evaluate(&pts, &f, &mut u).unwrap();
    let tf2 = t.elapsed().as_secs_f64();
    if let Ok(list) = std::env::var("LEAVES") {
        // leaf-size scan in one process (operators cached): best of 3 evaluations per leaf size
        for leaf in list.split(',').map(|s| s.parse::<usize>().unwrap()) {
            let mut fmm =
                Fmm::new(spec, FmmOptions { tol: 1e-6, order: Some(p), leaf_size: Some(leaf), ..Default::default() })
                    .unwrap();
            let st0 = fmm.evaluate(&pts, &f, &mut u).unwrap();
            let best = (0..3).map(|_| fmm.evaluate(&pts, &f, &mut u).unwrap().t_total).fold(f64::INFINITY, f64::min);
            println!("scan,{kern},{n},{p},{leaf},{:.4},{best:.4},{}", st0.t_total, st0.leaves);
        }
        return;
    }
    if std::env::var("NODIRECT").is_ok() {
        for _ in 0..3 {
            let st = fmm.evaluate(&pts, &f, &mut u).unwrap();
            println!(
                "again {:.3}s up {:.3} down {:.3} leaf {:.3} setup {:.3}",
                st.t_total, st.t_up, st.t_down, st.t_leaf, st.t_setup
            );
        }
        return;
    }
    let nd = n.min(20000);
    let mut d = vec![[0.0; 3]; nd];
    let buf = SourcesBuf::from_aos(&pts, &f);
    let t = std::time::Instant::now();
    spec.accumulate(&pts[..nd], buf.view(), &mut d, true);
    let td = t.elapsed().as_secs_f64() * n as f64 / nd as f64;
    let (l2, mx) = rel_errors(&u[..nd], &d);
    println!("n {n} p {p} leaf {leaf} {kern}: first {tf:.3}s again {tf2:.3}s direct(est) {td:.3}s  relL2 {l2:.2e} max {mx:.2e}");
    println!("{st2:?}");
    let _ = st;
}
