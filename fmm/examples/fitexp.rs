//! Experiment: upward fit error against p, check-surface oversampling q - p, and the cut.
use lamina_fmm::ops::*;
use lamina_kernels::{Kernel, Oseen, SourcesBuf};
use rand::{RngExt, SeedableRng};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let r_eq: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(R_INNER);
    let r_ck: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(R_OUTER);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    #[allow(clippy::type_complexity)]
    let trials: Vec<(SourcesBuf, Vec<[f64; 3]>, Vec<[f64; 3]>)> = (0..6)
        .map(|_| {
            let n = 300;
            let pts: Vec<[f64; 3]> = (0..n)
                .map(|_| {
                    [
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-0.05..0.05) + rng.random_range(-1.0..1.0) * 0.0,
                    ]
                })
                .collect();
            let f: Vec<[f64; 3]> = (0..n)
                .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
                .collect();
            // targets: faces of the cube |x|_inf = 2.95 (the closest M2L target points) and beyond
            let tg: Vec<[f64; 3]> = (0..400)
                .map(|i| {
                    let s = 2.95 + 0.5 * (i % 4) as f64;
                    let mut t = [rng.random_range(-s..s), rng.random_range(-s..s), rng.random_range(-s..s)];
                    t[i % 3] = if i % 2 == 0 { s } else { -s };
                    t
                })
                .collect();
            (SourcesBuf::from_aos(&pts, &f), pts, tg)
        })
        .collect();
    for p in [5, 6, 7, 8, 9, 10, 11, 12] {
        for dq in [0, 1, 2] {
            for rc in [1e-9, 1e-12, 1e-15] {
                let ue = unit_surface(p);
                let uc = unit_surface(p + dq);
                let (mut inner, mut outer) = (vec![], vec![]);
                box_surface(&ue, &[0.0; 3], r_eq, 1.0, &mut inner);
                box_surface(&uc, &[0.0; 3], r_ck, 1.0, &mut outer);
                let pi = pinv(kernel_matrix(&Oseen, &outer, &inner), rc).unwrap();
                let mut worst: f64 = 0.0;
                for (src, _, tg) in &trials {
                    let mut exact = vec![[0.0; 3]; tg.len()];
                    Oseen.accumulate(tg, src.view(), &mut exact);
                    let mut chk = vec![[0.0; 3]; outer.len()];
                    Oseen.accumulate(&outer, src.view(), &mut chk);
                    let mut eq = vec![0.0; 3 * inner.len()];
                    pi.apply(chk.as_flattened(), 1.0, &mut eq, &mut Vec::new());
                    let eqf: Vec<[f64; 3]> = eq.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
                    let eb = SourcesBuf::from_aos(&inner, &eqf);
                    let mut u = vec![[0.0; 3]; tg.len()];
                    Oseen.accumulate(tg, eb.view(), &mut u);
                    worst = worst.max(lamina_fmm::rel_errors(&u, &exact).0);
                }
                print!("p {p} q+{dq} rc {rc:.0e}: {worst:.1e}   ");
            }
            println!();
        }
    }
}
