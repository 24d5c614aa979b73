//! The check-to-equivalent pseudo-inverse by one full SVD (`ops::pinv`) against the eight
//! mirror-symmetry blocks (`ops::pinv_mirror`), on the same kernel matrix, per order: wall time
//! of each, the ranks kept, and the relative difference of the two operators applied to the
//! check potential of random sources inside the box; then the time to apply each to 256 vectors
//! at once (best of 5). Oseen unit box, and the Brinkmanlet (alpha 0.001) for a box of
//! half-width 0.25. CSV on stdout.
//! `cargo run --release -p lamina-fmm --example pinv_cost -- 6 9 11 13`
use lamina_fmm::ops::{box_surface, kernel_matrix, pinv, pinv_mirror, rcond, unit_surface, R_INNER, R_OUTER};
use lamina_kernels::{Brinkman, Kernel, Oseen, Vec3};
use std::time::Instant;

fn case<K: Kernel>(name: &str, k: &K, p: usize, h: f64) {
    let unit = unit_surface(p);
    let (mut inner, mut outer) = (Vec::new(), Vec::new());
    box_surface(&unit, &[0.0; 3], R_INNER, h, &mut inner);
    box_surface(&unit, &[0.0; 3], R_OUTER, h, &mut outer);
    let m = kernel_matrix(k, &outer, &inner);
    let t = Instant::now();
    let b = pinv_mirror(&m, p, rcond(p)).unwrap();
    let t_mirror = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let f = pinv(m, rcond(p)).unwrap();
    let t_full = t.elapsed().as_secs_f64();
    // check potential of 20 sources inside the box
    let mut s = 3u64;
    let mut r = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    };
    let src: Vec<Vec3> = (0..20).map(|_| [0.9 * h * r(), 0.9 * h * r(), 0.9 * h * r()]).collect();
    let q = nalgebra::DVector::from_iterator(60, (0..60).map(|_| r()));
    let chk = &kernel_matrix(k, &outer, &src) * q;
    let n3 = 3 * unit.len();
    let (mut xf, mut xb, mut tmp) = (vec![0.0; n3], vec![0.0; n3], Vec::new());
    f.apply(chk.as_slice(), 1.0, &mut xf, &mut tmp);
    b.apply(chk.as_slice(), 1.0, &mut xb);
    let far: Vec<Vec3> = (0..50)
        .map(|i| {
            let a = i as f64 * 2.39996;
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / 50.0;
            let rr = (1.0 - z * z).sqrt();
            [4.0 * h * rr * a.cos(), 4.0 * h * rr * a.sin(), 4.0 * h * z]
        })
        .collect();
    let g = kernel_matrix(k, &far, &inner);
    let (uf, ub) = (&g * nalgebra::DVector::from_vec(xf), &g * nalgebra::DVector::from_vec(xb));
    let d = (&uf - &ub).norm() / uf.norm();
    // applying them: 256 vectors as one batch, best of 5 (the passes' use: a level's boxes)
    let nv = 256;
    let xs: Vec<f64> = (0..nv * n3).map(|i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.5).collect();
    let mut ys = vec![0.0; nv * n3];
    let best = |g: &mut dyn FnMut()| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                g();
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let a_full = best(&mut || f.apply_batch(&xs, 1.0, &mut ys));
    let a_mirror = best(&mut || b.apply_batch(&xs, 1.0, &mut ys));
    println!(
        "{name},{p},{n3},{t_full:.3},{t_mirror:.3},{:.1},{},{},{d:.2e},{a_full:.4},{a_mirror:.4},{:.1}",
        t_full / t_mirror,
        f.rank(),
        b.rank(),
        a_full / a_mirror
    );
}

fn main() {
    let ps: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    println!("kernel,p,size,t_full_svd,t_mirror_blocks,ratio,rank_full,rank_mirror,field_rel_diff,t_apply256_full,t_apply256_mirror,apply_ratio");
    for p in ps {
        case("oseen", &Oseen, p, 1.0);
        case("brinkman_a0.001_h0.25", &Brinkman::new(0.001, 50.0), p, 0.25);
    }
}
