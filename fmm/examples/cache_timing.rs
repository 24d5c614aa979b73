//! First evaluation with a cold and with a warm on-disk operator cache, and a repeated one, for
//! unit-disc points (Oseen). One process, one run: the ratios are what counts.
//! `cargo run --release -p lamina-fmm --example cache_timing -- DIR 100000 1e-6 1e-9`
use lamina_fmm::{ops::clear_process_caches, DiskCache, Fmm, FmmOptions};
use lamina_kernels::KernelSpec;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let dir = std::path::PathBuf::from(&a[0]);
    let n: usize = a[1].parse().unwrap();
    let x: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.618_033_988_75;
            let r = ((i as f64 + 0.5) / n as f64).sqrt();
            [r * (std::f64::consts::TAU * t).cos(), r * (std::f64::consts::TAU * t).sin(), 0.0]
        })
        .collect();
    let f: Vec<[f64; 3]> = (0..n).map(|i| [(i as f64).sin(), (0.3 * i as f64).cos(), 0.2]).collect();
    println!("n,tol,p,case,t_first,t_setup,t_c2e,t_translations,t_m2l,loaded,computed,stored,t_passes,bytes_on_disk");
    for tol in a[2..].iter().map(|s| s.parse::<f64>().unwrap()) {
        let disk = DiskCache::new(dir.join(format!("{tol:e}")));
        disk.clear().unwrap();
        let mut u = vec![[0.0; 3]; n];
        let mut bits = Vec::new();
        for case in ["cold", "warm", "repeat"] {
            if case != "repeat" {
                clear_process_caches();
            }
            let opts = FmmOptions { tol, disk_cache: Some(disk.clone()), ..Default::default() };
            let t0 = Instant::now();
            let mut fmm = Fmm::new(KernelSpec::Oseen, opts).unwrap();
            let st = fmm.evaluate(&x, &f, &mut u).unwrap();
            let t_first = t0.elapsed().as_secs_f64();
            let st = if case == "repeat" {
                let t0 = Instant::now();
                let s = fmm.evaluate(&x, &f, &mut u).unwrap();
                println!(
                    "{n},{tol:e},{},repeat-second-call,{:.3},{:.3},0,0,0,0,0,0,{:.3},{}",
                    s.order,
                    t0.elapsed().as_secs_f64(),
                    s.t_setup,
                    s.t_up + s.t_down + s.t_leaf,
                    disk.usage().1
                );
                s
            } else {
                st
            };
            let o = &st.ops;
            if case != "repeat" {
                println!(
                    "{n},{tol:e},{},{case},{t_first:.3},{:.3},{:.3},{:.3},{:.3},{},{},{},{:.3},{}",
                    st.order,
                    st.t_setup,
                    o.t_c2e,
                    o.t_translations,
                    o.t_m2l,
                    o.loaded,
                    o.computed,
                    o.stored,
                    st.t_up + st.t_down + st.t_leaf,
                    disk.usage().1
                );
            }
            let b: Vec<u64> = u.iter().flat_map(|v| v.iter().map(|c| c.to_bits())).collect();
            if bits.is_empty() {
                bits = b;
            } else {
                assert_eq!(bits, b, "results differ between cold and warm");
            }
        }
    }
}
