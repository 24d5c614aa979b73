//! Load rate of cached operator sets (file in the page cache, checksum included), and where a
//! warm first evaluation's set-up goes: `cargo run --release -p lamina-fmm --example cache_load -- DIR P`
//! (DIR filled by `lamina fmm precompute` or the `cache_timing` example).
use lamina_fmm::cache::{DiskCache, Load, OpKey, OpKind};
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let disk = DiskCache::new(&a[0]);
    let p: usize = a[1].parse().unwrap();
    println!("set,bytes,t_load_s,bytes_per_s");
    for kind in [OpKind::C2E, OpKind::M2L] {
        let key = OpKey { kind, kernel: "oseen", params: [0.0, 0.0], p, h: 1.0 };
        for _ in 0..2 {
            let t = Instant::now();
            let Load::Hit(d) = disk.load(&key) else { panic!("{kind:?} not cached") };
            let s = t.elapsed().as_secs_f64();
            let t2 = Instant::now();
            let c = lamina_fmm::cache::checksum(&d);
            let s2 = t2.elapsed().as_secs_f64();
            println!("{kind:?},{},{s:.4},{:.3e},checksum {s2:.4} s {c:x}", d.len() * 8, (d.len() * 8) as f64 / s);
        }
    }
}
