//! criterion benches for the FMM passes: P2P (one leaf against its U list), the FFT M2L
//! (Hadamard product of one V-list pair, forward / inverse transforms of one box), the
//! check-to-equivalent solve (upward and downward passes are made of these plus kernel
//! evaluations), and a whole evaluation on 2e4 disc points at tol 1e-6.
//! `cargo bench --bench fmm_passes`.

use criterion::{criterion_group, criterion_main, Criterion};
use lamina_fmm::fftm2l::{hadamard_run, FftPlan, FREQ};
use lamina_fmm::ops::{c2e_for, unit_surface};
use lamina_fmm::{Fmm, FmmOptions};
use lamina_kernels::{Kernel, KernelSpec, Oseen, SourcesBuf, Vec3};

fn disc(n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let r = ((i as f64 + 0.5) / n as f64).sqrt();
            let t = i as f64 * 2.399963229728653;
            [r * t.cos(), r * t.sin(), 0.0]
        })
        .collect()
}

fn passes(c: &mut Criterion) {
    let pts = disc(9 * 256);
    let f: Vec<Vec3> = (0..pts.len()).map(|i| [(i as f64).sin(), (i as f64).cos(), 0.5]).collect();
    let src = SourcesBuf::from_aos(&pts, &f);
    let tg = &pts[..256];
    c.bench_function("p2p_oseen_256x2304", |b| {
        b.iter(|| {
            let mut o = vec![[0.0; 3]; 256];
            Oseen.accumulate(tg, src.view(), &mut o);
            o
        })
    });
    for p in [6usize, 8] {
        let plan = FftPlan::new(p);
        let n = unit_surface(p).len();
        let q: Vec<f64> = (0..3 * n).map(|i| (i as f64 * 0.37).sin()).collect();
        let (mut work, mut line) = (Vec::new(), Vec::new());
        let mut spec = vec![0.0; plan.spec_len()];
        plan.forward_density(&q, &mut spec, &mut work, &mut line);
        let kt = plan.kernel_table(&Oseen, [2, 1, 0], 1.0, 1.05);
        c.bench_function(&format!("m2l_fft_hadamard_p{p}"), |b| {
            b.iter(|| {
                let mut acc = vec![0.0; plan.spec_len()];
                for r in 0..plan.nruns {
                    let (rl, tl) = (6 * FREQ, 12 * FREQ);
                    hadamard_run(
                        &kt[r * tl..(r + 1) * tl],
                        &spec[r * rl..(r + 1) * rl],
                        &mut acc[r * rl..(r + 1) * rl],
                    );
                }
                acc
            })
        });
        c.bench_function(&format!("fft_forward_density_p{p}"), |b| {
            b.iter(|| plan.forward_density(&q, &mut spec, &mut work, &mut line))
        });
        let (ops, _) = c2e_for(&Oseen, p, 1.0, None, &mut Default::default()).unwrap();
        let mut y = vec![0.0; 3 * n];
        c.bench_function(&format!("check_to_equivalent_p{p}"), |b| b.iter(|| ops.up.apply(&q, 1.0, &mut y)));
    }
    let pts = disc(20000);
    let f: Vec<Vec3> = (0..pts.len()).map(|i| [(i as f64).sin(), (i as f64).cos(), 0.5]).collect();
    let mut fmm = Fmm::new(KernelSpec::Oseen, FmmOptions { tol: 1e-6, ..Default::default() }).unwrap();
    let mut u = vec![[0.0; 3]; pts.len()];
    fmm.evaluate(&pts, &f, &mut u).unwrap();
    let mut g = c.benchmark_group("evaluate");
    g.sample_size(10);
    g.bench_function("fmm_oseen_disc_2e4_tol1e-6", |b| b.iter(|| fmm.evaluate(&pts, &f, &mut u).unwrap()));
    g.finish();
}

criterion_group!(benches, passes);
criterion_main!(benches);
