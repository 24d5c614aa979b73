//! Independent checks of the three kernels and of the direct sums.

use lamina_kernels::series::{erf_over_s_series, exp_neg};
use lamina_kernels::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rel_err(a: &Mat3, b: &Mat3) -> f64 {
    let mut num = 0.0f64;
    let mut den = 0.0f64;
    for i in 0..3 {
        for j in 0..3 {
            num = num.max((a[i][j] - b[i][j]).abs());
            den = den.max(b[i][j].abs());
        }
    }
    num / den
}

fn random_unit(rng: &mut ChaCha8Rng) -> Vec3 {
    loop {
        let v: Vec3 = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n > 0.1 && n < 1.0 {
            return [v[0] / n, v[1] / n, v[2] / n];
        }
    }
}

fn scale(v: Vec3, s: f64) -> Vec3 {
    [v[0] * s, v[1] * s, v[2] * s]
}

/// Velocity u(x) = G(x) F for a fixed force.
fn vel<K: Kernel>(k: &K, x: Vec3, f: Vec3) -> Vec3 {
    let g = k.tensor(x);
    [0, 1, 2].map(|i| g[i][0] * f[0] + g[i][1] * f[1] + g[i][2] * f[2])
}

/// Blob mass inside radius r, M(r) = int_0^r 4 pi s^2 delta_k(s) ds, by composite Simpson.
fn blob_mass(k: f64, r: f64) -> f64 {
    let n = 4000;
    let h = r / n as f64;
    let delta =
        |s: f64| k.powi(3) / std::f64::consts::PI.powf(1.5) * (-(k * s).powi(2)).exp() * (2.5 - (k * s).powi(2));
    let g = |s: f64| 4.0 * std::f64::consts::PI * s * s * delta(s);
    let mut sum = g(0.0) + g(r);
    for i in 1..n {
        sum += g(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    sum * h / 3.0
}

/// Residual of `lap u - alpha^2 u - grad p + F delta` by 4th-order central differences
/// (relative to |lap u|), for a kernel whose pressure is `p = F.x M(r) / (4 pi r^3)`.
fn pde_residual<K: Kernel>(k: &K, x: Vec3, f: Vec3, alpha2: f64, mass: &dyn Fn(f64) -> f64, delta: f64) -> (f64, f64) {
    let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
    let h = 2e-3 * r;
    let p = |y: Vec3| {
        let ry = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
        (f[0] * y[0] + f[1] * y[1] + f[2] * y[2]) * mass(ry) / (4.0 * std::f64::consts::PI * ry.powi(3))
    };
    let shift = |d: usize, s: f64| {
        let mut y = x;
        y[d] += s;
        y
    };
    let c = [-1.0 / 12.0, 4.0 / 3.0, -5.0 / 2.0, 4.0 / 3.0, -1.0 / 12.0];
    let c1 = [1.0 / 12.0, -2.0 / 3.0, 0.0, 2.0 / 3.0, -1.0 / 12.0];
    let u0 = vel(k, x, f);
    let mut lap = [0.0; 3];
    let mut gradp = [0.0; 3];
    let mut div = 0.0;
    for d in 0..3 {
        for (m, off) in (-2i32..=2).enumerate() {
            let y = shift(d, off as f64 * h);
            let u = vel(k, y, f);
            for i in 0..3 {
                lap[i] += c[m] * u[i] / (h * h);
            }
            gradp[d] += c1[m] * p(y) / h;
            div += c1[m] * u[d] / h;
        }
    }
    let mut res = 0.0f64;
    let mut norm = 0.0f64;
    for i in 0..3 {
        let ri = lap[i] - alpha2 * u0[i] - gradp[i] + f[i] * delta;
        res = res.max(ri.abs());
        norm = norm.max(lap[i].abs()).max(gradp[i].abs());
    }
    let unorm = u0.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    (res / norm, div.abs() / (unorm / r))
}

#[test]
fn oseen_solves_stokes() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..20 {
        let x = scale(random_unit(&mut rng), rng.random_range(0.1..3.0));
        let f = random_unit(&mut rng);
        let (res, div) = pde_residual(&Oseen, x, f, 0.0, &|_| 1.0, 0.0);
        assert!(res < 1e-7, "Oseen Stokes residual {res}");
        assert!(div < 1e-8, "Oseen divergence {div}");
    }
}

#[test]
fn regularized_solves_stokes_with_its_blob() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let k = 7.0;
    let kern = Regularized::new(k);
    // Points on both sides of the series switch (s = 0.5), the closed form and the Oseen switch.
    for &s in &[0.2, 0.45, 0.55, 1.0, 2.0, 3.5, 6.0, 6.5] {
        for _ in 0..4 {
            let x = scale(random_unit(&mut rng), s / k);
            let f = random_unit(&mut rng);
            let r = s / k;
            let delta = k.powi(3) / std::f64::consts::PI.powf(1.5) * (-(s * s)).exp() * (2.5 - s * s);
            let (res, div) = pde_residual(&kern, x, f, 0.0, &|rr| blob_mass(k, rr), delta);
            assert!(res < 1e-6, "regularized residual {res} at s = {s} (r = {r})");
            assert!(div < 1e-7, "regularized divergence {div} at s = {s}");
        }
    }
}

#[test]
fn brinkman_solves_brinkman_equation() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let alpha = 3.0;
    let kern = Brinkman::new(alpha, 10.0);
    for &rr in &[0.1, 0.45, 0.55, 1.0, 5.0, 20.0] {
        for _ in 0..4 {
            let x = scale(random_unit(&mut rng), rr / alpha);
            let f = random_unit(&mut rng);
            let (res, div) = pde_residual(&kern, x, f, alpha * alpha, &|_| 1.0, 0.0);
            assert!(res < 1e-6, "Brinkman residual {res} at R = {rr}");
            assert!(div < 1e-7, "Brinkman divergence {div} at R = {rr}");
        }
    }
}

#[test]
fn symmetric_even_and_transposed() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let kernels: Vec<KernelSpec> = vec![
        KernelSpec::Oseen,
        KernelSpec::Regularized { kappa: 20.0 },
        KernelSpec::Brinkman { alpha: 5.0, self_kappa: 20.0 },
    ];
    for k in &kernels {
        for _ in 0..200 {
            let x = scale(random_unit(&mut rng), 10f64.powf(rng.random_range(-4.0..1.0)));
            let g = k.tensor(x);
            let gm = k.tensor([-x[0], -x[1], -x[2]]);
            for i in 0..3 {
                for j in 0..3 {
                    assert_eq!(g[i][j], gm[i][j], "{k:?} G(x) != G(-x)");
                    assert_eq!(g[i][j], g[j][i], "{k:?} G not symmetric");
                }
            }
        }
    }
}

#[test]
fn regularized_self_term_and_branch_continuity() {
    let k = 13.0;
    let kern = Regularized::new(k);
    let g0 = kern.tensor([0.0; 3]);
    let expect = k / (2.0 * std::f64::consts::PI.powf(1.5));
    assert!((g0[0][0] - expect).abs() < 1e-15 * expect && g0[0][1] == 0.0);
    assert!((kern.self_mobility() - expect).abs() < 1e-15 * expect);
    // Tiny r approaches the self term continuously.
    let g = kern.tensor([1e-9, 0.0, 0.0]);
    assert!(rel_err(&g, &g0) < 1e-15);
    // Continuity at the two switch points, in every component, ~1e-14 relative.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for &s in &[0.5f64, 40f64.sqrt()] {
        for _ in 0..20 {
            let u = random_unit(&mut rng);
            let a = kern.tensor(scale(u, s / k * (1.0 - 1e-15)));
            let b = kern.tensor(scale(u, s / k * (1.0 + 1e-15)));
            assert!(rel_err(&a, &b) < 2e-14, "jump {} at s = {s}", rel_err(&a, &b));
        }
    }
    // Series part against the closed form where both are accurate (s = 0.3..0.5: closed form
    // loses < 1 digit there).
    for &s in &[0.3, 0.4, 0.49] {
        let u = random_unit(&mut rng);
        let r = s / k;
        let d = scale(u, r);
        let e1 = libm::erf(s) / (8.0 * std::f64::consts::PI * r);
        let e2 = k * (-(s * s)).exp() / (4.0 * std::f64::consts::PI.powf(1.5));
        let (a, b) = (e1 + e2, (e1 - e2) / (r * r));
        let closed = [0, 1, 2].map(|i| [0, 1, 2].map(|j| b * d[i] * d[j] + if i == j { a } else { 0.0 }));
        assert!(rel_err(&kern.tensor(d), &closed) < 1e-13, "series vs closed at s = {s}");
    }
}

#[test]
fn erf_series_matches_libm() {
    for i in 1..=50 {
        let s = 0.01 * i as f64;
        let a = erf_over_s_series(s);
        let b = libm::erf(s) / s;
        assert!((a - b).abs() < 1e-15 * b, "erf(s)/s at {s}: {a} vs {b}");
    }
}

#[test]
fn kappa_to_infinity_gives_oseen_and_far_field_radius_holds() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for _ in 0..50 {
        let x = scale(random_unit(&mut rng), rng.random_range(0.5..2.0));
        let g = Regularized::new(1e4).tensor(x);
        assert!(rel_err(&g, &Oseen.tensor(x)) < 1e-15);
    }
    let kern = Regularized::new(40.0);
    for &tol in &[1e-3, 1e-6, 1e-10, 1e-16] {
        let r = kern.far_field_radius(tol);
        assert!(r > 0.0 && r < 7.0 / 40.0);
        for t in [1.0, 1.1, 2.0] {
            let x = scale(random_unit(&mut rng), r * t);
            let e = rel_err(&kern.tensor(x), &Oseen.tensor(x));
            assert!(e <= tol.max(4e-16) * 1.0001, "tol {tol}: deviation {e} at {t} r_far");
        }
        // and it is not wildly conservative: at 0.8 r_far the deviation exceeds tol/100
        if tol > 1e-15 {
            let x = scale(random_unit(&mut rng), r * 0.8);
            assert!(rel_err(&kern.tensor(x), &Oseen.tensor(x)) > tol / 100.0);
        }
    }
}

#[test]
fn brinkman_limits_and_switch() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // alpha -> 0: Oseen, with first correction -4R/3 relative (the series of the Brinkmanlet's
    // coefficients, 2 - 4R/3 + ... and 1 - 4R/3 + ... in units of 1/(8 pi r)).
    for _ in 0..20 {
        let x = scale(random_unit(&mut rng), rng.random_range(0.5..2.0));
        let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        let alpha = 1e-7;
        let e = rel_err(&Brinkman::new(alpha, 1.0).tensor(x), &Oseen.tensor(x));
        assert!(e < 3.0 * alpha * r && e > 0.5 * alpha * r, "alpha -> 0: {e}");
    }
    // Large R: the potential dipole (3 x̂x̂ - I)/(4 pi alpha^2 r^3), exactly beyond R_DIPOLE.
    let alpha = 2.0;
    let kern = Brinkman::new(alpha, 1.0);
    for &rr in &[30.0, 61.0, 1e3, 1e6] {
        let u = random_unit(&mut rng);
        let r = rr / alpha;
        let x = scale(u, r);
        let c = 1.0 / (4.0 * std::f64::consts::PI * alpha * alpha * r.powi(3));
        let dip = [0, 1, 2].map(|i| [0, 1, 2].map(|j| c * (3.0 * u[i] * u[j] - if i == j { 1.0 } else { 0.0 })));
        let tol = if rr < 60.0 { 1e-10 } else { 1e-14 };
        assert!(rel_err(&kern.tensor(x), &dip) < tol, "dipole at R = {rr}");
    }
    // Switch points continuous to ~1e-14.
    for &rr in &[0.5, 60.0] {
        for _ in 0..20 {
            let u = random_unit(&mut rng);
            let a = kern.tensor(scale(u, rr / alpha * (1.0 - 1e-15)));
            let b = kern.tensor(scale(u, rr / alpha * (1.0 + 1e-15)));
            assert!(rel_err(&a, &b) < 2e-14, "jump {} at R = {rr}", rel_err(&a, &b));
        }
    }
    // Series against the leading terms where the naive form would have lost every digit.
    let rr = 1e-5;
    let r = rr / alpha;
    let (a, b) = kern.coefficients(r * r);
    let a_exp = (0.5 - 2.0 / 3.0 * rr) / (4.0 * std::f64::consts::PI * r);
    let b_exp = (0.5 - 0.125 * rr * rr) / (4.0 * std::f64::consts::PI * r.powi(3));
    assert!((a - a_exp).abs() < 1e-9 * a_exp.abs() && (b - b_exp).abs() < 1e-9 * b_exp.abs());
    assert_eq!(kern.tensor([0.0; 3])[0][0], Regularized::new(1.0).self_mobility());
}

#[test]
fn vectorizable_exp_is_accurate() {
    let mut worst = 0.0f64;
    let n = 200_000;
    for i in 0..=n {
        let x = -708.0 * i as f64 / n as f64;
        let a = exp_neg(x);
        let b = libm::exp(x);
        worst = worst.max(((a - b) / b).abs());
    }
    assert!(worst < 4.5e-16, "exp_neg worst relative error {worst}");
    assert_eq!(exp_neg(0.0), 1.0);
}

/// Naive sum with the scalar tensor: the reference for the vectorized loops.
fn naive(k: &KernelSpec, t: &[Vec3], p: &[Vec3], f: &[Vec3]) -> Vec<Vec3> {
    t.iter()
        .map(|ti| {
            let mut u = [0.0; 3];
            for (pj, fj) in p.iter().zip(f) {
                let g = k.tensor([ti[0] - pj[0], ti[1] - pj[1], ti[2] - pj[2]]);
                for i in 0..3 {
                    u[i] += g[i][0] * fj[0] + g[i][1] * fj[1] + g[i][2] * fj[2];
                }
            }
            u
        })
        .collect()
}

fn cloud(n: usize, seed: u64) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p: Vec<Vec3> = (0..n)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-0.1..0.1)])
        .collect();
    // near-coincident and exactly coincident pairs
    p[1] = [p[0][0] + 1e-9, p[0][1], p[0][2]];
    p[3] = p[2];
    let f = (0..n)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    (p, f)
}

fn kernels_for_tests() -> Vec<KernelSpec> {
    vec![
        KernelSpec::Oseen,
        KernelSpec::Regularized { kappa: 30.0 },
        KernelSpec::Brinkman { alpha: 0.7, self_kappa: 30.0 },
        KernelSpec::Brinkman { alpha: 100.0, self_kappa: 30.0 },
        // every pair in the near-field series (the batched `special_list`), as on a unit sheet
        // with issue 12's alpha = 0.001
        KernelSpec::Brinkman { alpha: 0.001, self_kappa: 30.0 },
    ]
}

#[test]
fn vectorized_sums_match_naive() {
    let (p, f) = cloud(203, 8); // not a multiple of the chunk size
    let src = SourcesBuf::from_aos(&p, &f);
    for k in kernels_for_tests() {
        let reference = naive(&k, &p, &p, &f);
        for par in [false, true] {
            let mut out = vec![[0.0; 3]; p.len()];
            k.accumulate(&p, src.view(), &mut out, par);
            let mut num = 0.0;
            let mut den = 0.0;
            for (a, b) in out.iter().zip(&reference) {
                for i in 0..3 {
                    num += (a[i] - b[i]).powi(2);
                    den += b[i] * b[i];
                }
            }
            let e = (num / den).sqrt();
            assert!(e < 1e-13, "{k:?} par={par}: relative L2 error {e}");
        }
    }
}

#[test]
fn sums_are_bitwise_identical_for_1_2_8_threads() {
    let (p, f) = cloud(1000, 9);
    let src = SourcesBuf::from_aos(&p, &f);
    for k in kernels_for_tests() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut out = vec![[0.0; 3]; p.len()];
            pool.install(|| k.accumulate(&p, src.view(), &mut out, true));
            out
        };
        let serial = {
            let mut out = vec![[0.0; 3]; p.len()];
            k.accumulate(&p, src.view(), &mut out, false);
            out
        };
        for t in [1, 2, 8] {
            let o = run(t);
            for (a, b) in o.iter().zip(&serial) {
                for i in 0..3 {
                    assert_eq!(a[i].to_bits(), b[i].to_bits(), "{k:?}: {t} threads differ");
                }
            }
        }
    }
}

#[test]
fn regularized_mobility_matrix_is_positive_definite() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for trial in 0..4 {
        let n = 120;
        let k = Regularized::new(rng.random_range(5.0..60.0));
        let mut p: Vec<Vec3> = (0..n)
            .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-0.1..0.1)])
            .collect();
        // clusters of near-coincident points: separations 1e-2/kappa .. 1e-1/kappa
        for i in 0..12 {
            let base = p[i * 7];
            let d = random_unit(&mut rng);
            let sep = rng.random_range(0.01..0.1) / k.kappa;
            p[i * 7 + 1] = [base[0] + sep * d[0], base[1] + sep * d[1], base[2] + sep * d[2]];
        }
        let mut m = nalgebra::DMatrix::<f64>::zeros(3 * n, 3 * n);
        for i in 0..n {
            for j in 0..n {
                let g = k.tensor([p[i][0] - p[j][0], p[i][1] - p[j][1], p[i][2] - p[j][2]]);
                for a in 0..3 {
                    for b in 0..3 {
                        m[(3 * i + a, 3 * j + b)] = g[a][b];
                    }
                }
            }
        }
        assert!(nalgebra::Cholesky::new(m).is_some(), "Cholesky failed (trial {trial})");
    }
}

#[test]
fn kernel_spec_validation() {
    assert!(KernelSpec::Regularized { kappa: -1.0 }.validate().is_err());
    assert!(KernelSpec::Regularized { kappa: f64::NAN }.validate().is_err());
    assert!(KernelSpec::Brinkman { alpha: 0.0, self_kappa: 1.0 }.validate().is_err());
    assert!(KernelSpec::Brinkman { alpha: 1.0, self_kappa: 1.0 }.validate().is_ok());
    assert!(KernelSpec::Oseen.validate().is_ok());
}

#[test]
fn scaling_is_reported() {
    assert_eq!(Oseen.scaling(), Scaling::Homogeneous { degree: -1 });
    assert_eq!(Regularized::new(4.0).scaling(), Scaling::LengthScale { length: 0.25 });
    assert_eq!(Brinkman::new(2.0, 1.0).scaling(), Scaling::LengthScale { length: 0.5 });
    // Homogeneity: G(2x) = G(x)/2
    let x = [0.3, -0.2, 0.9];
    let a = Oseen.tensor(x);
    let b = Oseen.tensor(scale(x, 2.0));
    for i in 0..3 {
        for j in 0..3 {
            assert!((a[i][j] - 2.0 * b[i][j]).abs() < 1e-15 * a[i][j].abs().max(1e-300));
        }
    }
}

#[test]
fn erfcx_chebyshev_is_accurate() {
    use lamina_kernels::series::{erfcx_cheb, ERFCX_A, ERFCX_B};
    let mut worst = 0.0f64;
    for i in 0..=5000 {
        let s = ERFCX_A + (ERFCX_B - ERFCX_A) * i as f64 / 5000.0;
        // compare erfc = e^(-s^2) erfcx with libm's erfc
        let a = (-s * s).exp() * erfcx_cheb(s);
        let b = libm::erfc(s);
        worst = worst.max(((a - b) / b).abs());
    }
    // e^(-s^2) itself carries ~s^2 eps relative error from rounding s^2 (4e-15 at s = 6.3),
    // in both forms; the erfc term is below 1e-17 of the kernel there.
    assert!(worst < 1e-14, "erfc via erfcx_cheb: worst relative error {worst}");
}

#[test]
fn batched_special_pairs_match_scalar_formula() {
    // Many special pairs per target (large kappa r range covered), against the scalar tensor.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let k = 25.0;
    let n = 331;
    let p: Vec<Vec3> = (0..n).map(|_| scale(random_unit(&mut rng), rng.random_range(0.0..0.4))).collect();
    let f: Vec<Vec3> = (0..n).map(|_| random_unit(&mut rng)).collect();
    let spec = KernelSpec::Regularized { kappa: k };
    let reference = naive(&spec, &p, &p, &f);
    let mut out = vec![[0.0; 3]; n];
    spec.accumulate(&p, SourcesBuf::from_aos(&p, &f).view(), &mut out, false);
    for (a, b) in out.iter().zip(&reference) {
        let nb = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        for i in 0..3 {
            assert!((a[i] - b[i]).abs() < 1e-14 * nb * (n as f64).sqrt(), "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn morton_sorted_sources_give_the_same_sum() {
    let (p, f) = cloud(500, 12);
    let k = KernelSpec::Regularized { kappa: 30.0 };
    let mut a = vec![[0.0; 3]; p.len()];
    let mut b = vec![[0.0; 3]; p.len()];
    k.accumulate(&p, SourcesBuf::from_aos(&p, &f).view(), &mut a, false);
    k.accumulate(&p, SourcesBuf::from_aos_sorted(&p, &f).view(), &mut b, false);
    for (x, y) in a.iter().zip(&b) {
        for i in 0..3 {
            assert!((x[i] - y[i]).abs() < 1e-13 * (1.0 + y[i].abs()), "{x:?} vs {y:?}");
        }
    }
    let order = morton_order(&p);
    let mut seen = order.clone();
    seen.sort();
    assert_eq!(seen, (0..p.len()).collect::<Vec<_>>(), "a permutation");
    assert_ne!(order, (0..p.len()).collect::<Vec<_>>(), "random points get reordered");
}

/// `accumulate_mutual` equals two one-way sums to round-off (1e-13 of the largest value; it sums
/// `out_a` per block of `b` and `out_b` over `a` in order). The sets interleave, with pairs closer than every
/// kernel's near-field switch and one coincident pair, so the special paths run both ways.
#[test]
fn mutual_sums_equal_two_one_way_sums() {
    let mut rng = ChaCha8Rng::seed_from_u64(91);
    let mut pts = |n: usize| -> Vec<Vec3> {
        (0..n)
            .map(|_| [rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05), rng.random_range(-0.02..0.02)])
            .collect()
    };
    let mut pa = pts(53);
    let mut pb = pts(300);
    pb[260] = [pa[10][0] - 2e-4, pa[10][1], pa[10][2] + 1e-4]; // a near pair in the third block of b
    pb[7] = pa[3]; // coincident across the sets
    pb[8] = [pa[5][0] + 1e-4, pa[5][1], pa[5][2]];
    pa[9] = [pb[11][0], pb[11][1] + 3e-3, pb[11][2]];
    let mut rng = ChaCha8Rng::seed_from_u64(92);
    let mut frc = |n: usize| -> Vec<Vec3> { (0..n).map(|_| random_unit(&mut rng)).collect() };
    let (fa, fb) = (frc(pa.len()), frc(pb.len()));
    let (sa, sb) = (SourcesBuf::from_aos(&pa, &fa), SourcesBuf::from_aos(&pb, &fb));
    fn check<K: Kernel>(k: &K, pa: &[Vec3], pb: &[Vec3], sa: &SourcesBuf, sb: &SourcesBuf) {
        let (mut ma, mut mb) = (vec![[0.0; 3]; pa.len()], vec![[0.0; 3]; pb.len()]);
        k.accumulate_mutual(sa.view(), sb.view(), &mut ma, &mut mb);
        let (mut oa, mut ob) = (vec![[0.0; 3]; pa.len()], vec![[0.0; 3]; pb.len()]);
        k.accumulate(pa, sb.view(), &mut oa);
        k.accumulate(pb, sa.view(), &mut ob);
        for (name, m, o) in [("out_a", &ma, &oa), ("out_b", &mb, &ob)] {
            let scale = o.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = m.iter().flatten().zip(o.iter().flatten()).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(err <= 1e-13 * scale, "{k:?}: {name} off by {err:e} (scale {scale:e})");
        }
        assert!(mb.iter().flatten().all(|v| v.is_finite()));
    }
    check(&Oseen, &pa, &pb, &sa, &sb);
    check(&Regularized::new(200.0), &pa, &pb, &sa, &sb);
    check(&Brinkman::new(30.0, 200.0), &pa, &pb, &sa, &sb);
}

/// Issue 11, defect 2: one point far out (r^2 or r^3 overflowing) among unit-scale points.
/// Every kernel's direct sum and tensor stay finite, and the unit-scale targets get the sum
/// over the unit-scale sources alone (the far source's contribution is below 1e-300).
#[test]
fn a_point_at_1e154_and_beyond_keeps_every_sum_finite() {
    let (p, f) = cloud(40, 21);
    let near = SourcesBuf::from_aos(&p, &f);
    for k in kernels_for_tests().into_iter().chain([KernelSpec::Brinkman { alpha: 2.0, self_kappa: 5.0 }]) {
        let mut reference = vec![[0.0; 3]; p.len()];
        k.accumulate(&p, near.view(), &mut reference, false);
        for far in [1e103, 1e154, 2e154, 1e155, 1e200, 1e300] {
            let mut q = p.clone();
            q.push([far, 0.5 * far, 0.0]);
            let mut g = f.clone();
            g.push([1.0, -2.0, 0.5]);
            let src = SourcesBuf::from_aos(&q, &g);
            let mut out = vec![[0.0; 3]; q.len()];
            k.accumulate(&q, src.view(), &mut out, false);
            for (i, u) in out.iter().enumerate() {
                assert!(u.iter().all(|c| c.is_finite()), "{k:?}, far point at {far:e}: target {i} gets {u:?}");
            }
            for (a, b) in out.iter().zip(&reference) {
                for c in 0..3 {
                    assert!((a[c] - b[c]).abs() <= 1e-12 * (1.0 + b[c].abs()), "{k:?} at {far:e}: {a:?} vs {b:?}");
                }
            }
            let t = k.tensor([far, 0.5 * far, 0.0]);
            assert!(t.iter().flatten().all(|c| c.is_finite()), "{k:?}: tensor at {far:e} is {t:?}");
        }
    }
}

fn rel_l2(a: &[Vec3], b: &[Vec3]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        for i in 0..3 {
            num += (x[i] - y[i]).powi(2);
            den += y[i] * y[i];
        }
    }
    (num / den).sqrt()
}

fn bitwise(a: &[Vec3], b: &[Vec3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (0..3).all(|i| x[i].to_bits() == y[i].to_bits()))
}

/// The symmetric sum (each pair once, both ways) equals the one-way sum to round-off, for every
/// kernel, sizes below one block, not a multiple of the block, with even and odd block counts,
/// and block sizes down to single points (every pair then a two-way pair of one-point blocks;
/// block 3 puts `cloud`'s coincident pair 2, 3 into different blocks). At most one block it is
/// the one-way sum itself, bitwise.
#[test]
fn symmetric_sum_equals_one_way_sum() {
    for (n, seed) in [(4, 1), (5, 2), (100, 3), (128, 4), (203, 5), (300, 6), (777, 7), (1000, 8)] {
        let (p, f) = cloud(n, seed);
        let src = SourcesBuf::from_aos(&p, &f);
        for k in kernels_for_tests() {
            let mut oneway = vec![[0.0; 3]; n];
            k.accumulate(&p, src.view(), &mut oneway, false);
            let mut sym = vec![[0.0; 3]; n];
            k.accumulate_symmetric(&p, src.view(), &mut sym, true);
            let e = rel_l2(&sym, &oneway);
            assert!(e < 1e-13, "{k:?} N={n}: relative L2 error {e:e}");
            if n < SYM_MIN_POINTS {
                assert!(bitwise(&sym, &oneway), "{k:?} N={n}: below the threshold it is the one-way sum");
            }
            for block in [1, 3, 16, 48, 128, 256] {
                if n > 300 && block < 16 {
                    continue;
                }
                let mut sym = vec![[0.0; 3]; n];
                k.accumulate_symmetric_blocked(&p, src.view(), &mut sym, true, block);
                let e = rel_l2(&sym, &oneway);
                assert!(e < 1e-13, "{k:?} N={n} block {block}: relative L2 error {e:e}");
                if n <= block {
                    assert!(bitwise(&sym, &oneway), "{k:?} N={n} block {block}: one block is the one-way sum");
                }
            }
        }
    }
}

/// The self term `G(0) f_i` is counted exactly once: a single point gets `G(0) f`, and a point
/// far from a second one gets its self term plus the pair's field (one-point blocks, so the
/// pair runs through the two-way loop).
#[test]
fn symmetric_sum_counts_the_self_term_once() {
    let f = [0.3, -1.2, 0.7];
    for k in kernels_for_tests() {
        let g0 = k.tensor([0.0; 3]);
        let self_u: Vec3 = std::array::from_fn(|i| g0[i][0] * f[0] + g0[i][1] * f[1] + g0[i][2] * f[2]);
        let one = SourcesBuf::from_aos(&[[0.1, 0.2, 0.3]], &[f]);
        let mut u = vec![[0.0; 3]];
        k.accumulate_symmetric_blocked(&[[0.1, 0.2, 0.3]], one.view(), &mut u, false, 1);
        for i in 0..3 {
            assert!((u[0][i] - self_u[i]).abs() <= 1e-15 * self_u[i].abs().max(1e-300), "{k:?}: {u:?} vs {self_u:?}");
        }
        let p = [[0.0, 0.0, 0.0], [0.02, 0.01, 0.0]];
        let two = SourcesBuf::from_aos(&p, &[f, [0.0; 3]]);
        let mut u = vec![[0.0; 3]; 2];
        k.accumulate_symmetric_blocked(&p, two.view(), &mut u, false, 1);
        let g = k.tensor([0.02, 0.01, 0.0]);
        let pair: Vec3 = std::array::from_fn(|i| g[i][0] * f[0] + g[i][1] * f[1] + g[i][2] * f[2]);
        for i in 0..3 {
            assert!((u[0][i] - self_u[i]).abs() <= 1e-15 * self_u[i].abs().max(1e-300), "{k:?}: self {u:?}");
            assert!((u[1][i] - pair[i]).abs() <= 1e-13 * pair[i].abs().max(1e-300), "{k:?}: pair {u:?} vs {pair:?}");
        }
    }
}

/// The symmetric sum is bitwise the same serial and on 1, 2 and 3 threads (even and odd block
/// counts; the threaded path runs from 512 points on).
#[test]
fn symmetric_sum_is_bitwise_identical_for_1_2_3_threads() {
    for (n, seed) in [(777, 11), (1000, 12)] {
        let (p, f) = cloud(n, seed);
        let src = SourcesBuf::from_aos(&p, &f);
        for k in kernels_for_tests() {
            let mut serial = vec![[0.0; 3]; n];
            k.accumulate_symmetric(&p, src.view(), &mut serial, false);
            for t in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
                let mut out = vec![[0.0; 3]; n];
                pool.install(|| k.accumulate_symmetric(&p, src.view(), &mut out, true));
                assert!(bitwise(&out, &serial), "{k:?} N={n}: {t} threads differ from serial");
            }
        }
    }
}

/// The AVX-512 reciprocal square root (estimate + two Newton steps) against `1 / sqrt(x)`: a few
/// ulps over the whole positive range, subnormals included; `inf` gives a tiny finite value and
/// NaN stays NaN. Skipped (with a message) on CPUs without AVX-512.
#[test]
fn rsqrt14_newton_is_accurate() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut x = [0.0f64; 16];
    if inv_sqrt_fast_lanes(&x).is_none() {
        eprintln!("no AVX-512 on this CPU: the fast reciprocal square root is not used, not tested");
        return;
    }
    let mut worst = 0.0f64;
    for _ in 0..125_000 {
        for v in x.iter_mut() {
            *v = 10f64.powf(rng.random_range(-320.0..308.0));
        }
        let y = inv_sqrt_fast_lanes(&x).unwrap();
        for (a, b) in x.iter().zip(&y) {
            let e = 1.0 / a.sqrt();
            if (b - e).abs() / e > 1e-15 && worst <= 1e-15 {
                eprintln!("first bad: x = {a:e}: {b:e} vs {e:e}");
            }
            worst = worst.max((b - e).abs() / e);
        }
    }
    assert!(worst < 1e-15, "worst relative deviation {worst:e}");
    eprintln!("rsqrt14 + 2 Newton steps: worst relative deviation {worst:e} over 2e6 values");
    let mut s = [1.0f64; 16];
    s[0] = f64::INFINITY;
    s[1] = f64::NAN;
    s[2] = f64::MAX;
    s[3] = f64::MIN_POSITIVE / 1024.0;
    let y = inv_sqrt_fast_lanes(&s).unwrap();
    assert!(y[0].is_finite() && y[0] >= 0.0 && y[0] < 1e-150, "inf -> {}", y[0]);
    assert!(y[1].is_nan(), "NaN -> {}", y[1]);
    assert!((y[2] * f64::MAX.sqrt() - 1.0).abs() < 1e-15, "MAX -> {}", y[2]);
    assert!((y[3] * s[3].sqrt() - 1.0).abs() < 1e-15, "subnormal -> {}", y[3]);
    assert!(y[4..].iter().all(|&v| v == 1.0), "1 -> {:?}", &y[4..]);
}
