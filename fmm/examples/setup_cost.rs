//! Where the FMM's operator setup time goes, per order: the check-to-equivalent SVD, the
//! parent-child translations (since 2026-12-17 two kernel matrices; before, 16 composed
//! matrices) and the 316 M2L kernel tables (Oseen, unit box).
//! `cargo run --release -p lamina-fmm --example setup_cost -- 9 13`
use lamina_fmm::fftm2l::{build_tables, FftPlan};
use lamina_fmm::ops::{c2e_for, translations_for, R_INNER};
use lamina_kernels::Oseen;
use std::time::Instant;

fn main() {
    let ps: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    println!("p,t_svd,t_translations,t_m2l_tables,bytes_c2e,bytes_translations,bytes_tables");
    for p in ps {
        let t = Instant::now();
        let (c, _) = c2e_for(&Oseen, p, 1.0, None, &mut Default::default()).unwrap();
        let t_svd = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let tr = translations_for(&Oseen, p, &mut Default::default()).unwrap();
        let bt = tr.m2m0.bytes() + tr.l2l0.bytes();
        let t_tr = t.elapsed().as_secs_f64();
        let plan = FftPlan::new(p);
        let needed: Vec<usize> = (0..343)
            .filter(|&i| {
                let t = [(i / 49) as i32 - 3, ((i / 7) % 7) as i32 - 3, (i % 7) as i32 - 3];
                t.iter().any(|v| v.abs() > 1)
            })
            .collect();
        let t = Instant::now();
        let tabs = build_tables(&plan, &Oseen, &needed, 1.0, R_INNER);
        let t_tab = t.elapsed().as_secs_f64();
        let btab: usize = tabs.iter().map(|(_, v)| v.len() * 8).sum();
        let bc = c.up.payload().len() * 8;
        println!("{p},{t_svd:.3},{t_tr:.3},{t_tab:.3},{bc},{bt},{btab}");
    }
}
