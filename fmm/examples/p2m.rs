use lamina_fmm::ops::*;
use lamina_kernels::{Kernel, Oseen, SourcesBuf};
use rand::{RngExt, SeedableRng};
fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let n = 200;
    let pts: Vec<[f64; 3]> = (0..n)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let f: Vec<[f64; 3]> = (0..n)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let src = SourcesBuf::from_aos(&pts, &f);
    let tg: Vec<[f64; 3]> = (0..50).map(|i| [3.0 + 0.05 * i as f64, 1.0, -0.5]).collect();
    let mut exact = vec![[0.0; 3]; tg.len()];
    Oseen.accumulate(&tg, src.view(), &mut exact);
    for p in [5, 6, 7, 8, 9, 10, 11, 12] {
        for rc in [1e-16, 1e-15, 1e-14, 1e-12, 1e-9] {
            let unit = unit_surface(p);
            let (mut inner, mut outer) = (vec![], vec![]);
            box_surface(&unit, &[0.0; 3], R_INNER, 1.0, &mut inner);
            box_surface(&unit, &[0.0; 3], R_OUTER, 1.0, &mut outer);
            let pi = pinv(kernel_matrix(&Oseen, &outer, &inner), rc).unwrap();
            let mut chk = vec![[0.0; 3]; unit.len()];
            Oseen.accumulate(&outer, src.view(), &mut chk);
            let mut eq = vec![0.0; 3 * unit.len()];
            pi.apply(chk.as_flattened(), 1.0, &mut eq, &mut Vec::new());
            let eqf: Vec<[f64; 3]> = eq.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
            let eb = SourcesBuf::from_aos(&inner, &eqf);
            let mut u = vec![[0.0; 3]; tg.len()];
            Oseen.accumulate(&tg, eb.view(), &mut u);
            let (l2, _) = lamina_fmm::rel_errors(&u, &exact);
            let mut u2 = vec![[0.0; 3]; outer.len()];
            Oseen.accumulate(&outer, eb.view(), &mut u2);
            let (res, _) = lamina_fmm::rel_errors(&u2, &chk);
            let nrm: f64 = eq.iter().map(|x| x * x).sum::<f64>().sqrt();
            println!("p {p} rc {rc:e}: far err {l2:.2e}  check residual {res:.2e} |eq| {nrm:.2e}");
        }
    }
}
