//! k right-hand sides through `evaluate_many` against k single `evaluate` calls on one FMM (the
//! first call of each builds the tree), unit-disc points, Oseen. Operators warm (process cache).
//! `cargo run --release -p lamina-fmm --example many_rhs -- 20000 1e-6 4`
use lamina_fmm::{Fmm, FmmOptions};
use lamina_kernels::KernelSpec;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let (n, tol, k): (usize, f64, usize) = (a[0].parse().unwrap(), a[1].parse().unwrap(), a[2].parse().unwrap());
    let x: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.618_033_988_75;
            let r = ((i as f64 + 0.5) / n as f64).sqrt();
            [r * (std::f64::consts::TAU * t).cos(), r * (std::f64::consts::TAU * t).sin(), 0.0]
        })
        .collect();
    let fs: Vec<Vec<[f64; 3]>> =
        (0..k).map(|s| (0..n).map(|i| [(i as f64 + s as f64).sin(), (0.3 * i as f64).cos(), 0.2]).collect()).collect();
    let opts = FmmOptions { tol, ..Default::default() };
    // warm the process-wide operators
    let mut u = vec![[0.0; 3]; n];
    Fmm::new(KernelSpec::Oseen, opts.clone()).unwrap().evaluate(&x, &fs[0], &mut u).unwrap();
    println!("n,tol,k,trial,t_single_calls,t_evaluate_many,ratio");
    for trial in 0..3 {
        let t = Instant::now();
        let mut one = Fmm::new(KernelSpec::Oseen, opts.clone()).unwrap();
        let mut outs = vec![vec![[0.0; 3]; n]; k];
        for (f, o) in fs.iter().zip(outs.iter_mut()) {
            one.evaluate(&x, f, o).unwrap();
        }
        let t_single = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut many = Fmm::new(KernelSpec::Oseen, opts.clone()).unwrap();
        let mut outs2 = vec![vec![[0.0; 3]; n]; k];
        let fr: Vec<&[[f64; 3]]> = fs.iter().map(|f| f.as_slice()).collect();
        let mut or: Vec<&mut [[f64; 3]]> = outs2.iter_mut().map(|o| o.as_mut_slice()).collect();
        many.evaluate_many(&x, &fr, &mut or).unwrap();
        let t_many = t.elapsed().as_secs_f64();
        assert_eq!(outs, outs2);
        println!("{n},{tol:e},{k},{trial},{t_single:.3},{t_many:.3},{:.3}", t_many / t_single);
    }
}
