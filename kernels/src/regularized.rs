//! The regularized Stokeslet of the paper (Hernandez-Ortiz et al. 2007; Yu & Graham 2021, eq. 8),
//! viscosity 1:
//!
//! `G_k(x) = erf(s) / (8 pi r) (I + x̂ x̂) + k e^(-s^2) / (4 pi^1.5) (I - x̂ x̂)`, `s = k r`,
//!
//! written as `a(r) I + b'(r) x x^T` with
//! `a = erf(s)/(8 pi r) + k e^(-s^2)/(4 pi^1.5)` and `b' = [erf(s)/(8 pi r) - k e^(-s^2)/(4 pi^1.5)] / r^2`.
//!
//! Branches (each tested for continuity at its switch point):
//! * `r = 0`: the self mobility `k / (2 pi^1.5) I`.
//! * `0 < s < 0.5`: Maclaurin series, since `b'` cancels catastrophically
//!   (`erf(s)/s - e^(-s^2) ~ 2 s^2 / 3`):
//!   `a = k/(4 pi^1.5) sum_{n>=0} (-1)^n s^(2n) (2n+2) / (n! (2n+1))`,
//!   `b' = k^3/(4 pi^1.5) sum_{n>=1} (-1)^(n+1) 2n s^(2n-2) / (n! (2n+1))`.
//! * `0.5 <= s < S_FAR`: the closed form with `libm::erf` and `libm::exp`.
//! * `s >= S_FAR = sqrt(40) = 6.32`: the Oseen tensor. There `G_k - G` is at most
//!   `erfc(s) + 2/sqrt(pi) s e^(-s^2) < 3e-17` relative (below round-off), so no erf/exp is
//!   evaluated. The notes' `k r >= 6` leaves `1.6e-15` from the exponential term.

use crate::direct::{accumulate_pairs, apply_batch, mutual_pairs, special_batch, Lanes, PairKernel, LANES};
use crate::oseen::Oseen;
use crate::series::{erfcx_cheb, exp_neg};
use crate::Sources as Src;
use crate::{iso_plus_dyad, Kernel, Mat3, Scaling, Sources, Vec3, INV_8PI};

/// `s^2 = (k r)^2` at and beyond which `G_k` is evaluated as the Oseen tensor.
pub const S_FAR2: f64 = 40.0;
/// `s = k r` below which the series is used.
pub const S_SERIES: f64 = 0.5;
const INV_4PI15: f64 = 0.044_896_780_531_291_64; // 1 / (4 pi^1.5)

/// The regularized Stokeslet with parameter `kappa` (the paper's `kappa l_min = 2.1842`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Regularized {
    pub kappa: f64,
}

impl Regularized {
    /// # Panics
    /// If `kappa` is not finite and positive.
    pub fn new(kappa: f64) -> Self {
        assert!(kappa.is_finite() && kappa > 0.0, "regularized Stokeslet: kappa must be finite and > 0, got {kappa}");
        Regularized { kappa }
    }

    /// The coefficients `(a, b')` of `G_k = a I + b' x x^T` at squared distance `r2`.
    #[inline]
    pub fn coefficients(&self, r2: f64) -> (f64, f64) {
        let k = self.kappa;
        let s2 = k * k * r2;
        if r2 == 0.0 {
            return (k * 2.0 * INV_4PI15, 0.0);
        }
        if s2 >= S_FAR2 {
            let inv_r = 1.0 / r2.sqrt();
            return (INV_8PI * inv_r, INV_8PI * inv_r * inv_r * inv_r);
        }
        if s2 < S_SERIES * S_SERIES {
            // term_n = (-1)^n s^(2n) / n!
            let mut term = 1.0;
            let mut sa = 0.0;
            let mut sb = 0.0;
            for n in 0..16u32 {
                let nf = n as f64;
                sa += term * (2.0 * nf + 2.0) / (2.0 * nf + 1.0);
                // b' series: sum_{n>=1} (-1)^(n+1) 2n s^(2n-2) / (n! (2n+1)); with
                // term_{n} = (-1)^n s^(2n)/n!, s^(2n-2)(-1)^(n+1)/n! = -term_n / s^2; use term_{n-1}.
                let next = term * (-s2) / (nf + 1.0); // term_{n+1}
                let m = nf + 1.0; // index of the b' term built from term_{n}: (-1)^(m+1) s^(2m-2)/m! = term_n / m
                sb += term / m * 2.0 * m / (2.0 * m + 1.0);
                term = next;
            }
            return (k * INV_4PI15 * sa, k * k * k * INV_4PI15 * sb);
        }
        let r = r2.sqrt();
        let e1 = libm::erf(k * r) * INV_8PI / r;
        let e2 = k * libm::exp(-s2) * INV_4PI15;
        (e1 + e2, (e1 - e2) / r2)
    }

    /// `(b', da/dq, db'/dq)` at `q = r^2 > 0`: the dyadic coefficient of [`Regularized::coefficients`]
    /// and the derivatives of both coefficients in `q`, with one `erf` and one `exp` (the
    /// Jacobian's geometric term needs them per pair). Same branches as `coefficients`:
    /// * closed form, with `e1 = erf(s)/(8 pi r)`, `e2 = k e^(-s^2)/(4 pi^1.5)` (so
    ///   `de1/dr = (e2 - e1)/r`, `de2/dr = -2 k^2 r e2`):
    ///   `da/dq = (e2 - e1)/(2q) - k^2 e2`, `db'/dq = -3/2 (e1 - e2)/q^2 + k^2 e2 / q`;
    /// * Oseen beyond `S_FAR2` (`e2` below round-off): `da/dq = -a/(2q)`, `db'/dq = -3 b'/(2q)`;
    /// * below `S_SERIES` the series of `coefficients` differentiated term by term in
    ///   `sigma = s^2 = k^2 q`: `da/dq = k^3/(4 pi^1.5) sum_n n A_n sigma^(n-1)`,
    ///   `db'/dq = k^5/(4 pi^1.5) sum_n (n-1) B_n sigma^(n-2)`, with `A_n`, `B_n` the
    ///   coefficients of `a` and `b'` there.
    ///
    /// Checked against central differences of `coefficients` in every branch (tests).
    #[inline]
    pub fn dyadic_and_derivatives(&self, q: f64) -> (f64, f64, f64) {
        let k = self.kappa;
        let s2 = k * k * q;
        if s2 >= S_FAR2 {
            let inv_r = 1.0 / q.sqrt();
            let a = INV_8PI * inv_r;
            let b = a * inv_r * inv_r;
            let inv_q = 1.0 / q;
            return (b, -0.5 * a * inv_q, -1.5 * b * inv_q);
        }
        if s2 < S_SERIES * S_SERIES {
            // term_n = (-1)^n s^(2n) / n!; A_n s^(2n) = term_n (2n+2)/(2n+1),
            // B_m s^(2m-2) = term_{m-1} / m * 2m/(2m+1) (m = n + 1), as in `coefficients`
            let mut term = 1.0;
            let (mut sb, mut da, mut db) = (0.0, 0.0, 0.0);
            let inv_s2 = if s2 > 0.0 { 1.0 / s2 } else { 0.0 };
            for n in 0..16u32 {
                let nf = n as f64;
                // n A_n sigma^(n-1) = n term_n (2n+2)/(2n+1) / sigma
                if n > 0 {
                    da += nf * term * (2.0 * nf + 2.0) / (2.0 * nf + 1.0) * inv_s2;
                }
                let m = nf + 1.0;
                let bm = term / m * 2.0 * m / (2.0 * m + 1.0); // B_m sigma^(m-1)
                sb += bm;
                // (m-1) B_m sigma^(m-2) = n bm / sigma
                if n > 0 {
                    db += nf * bm * inv_s2;
                }
                term *= -s2 / (nf + 1.0);
            }
            if s2 == 0.0 {
                // the sigma^0 terms alone (n = 1): A_1 = -4/3, B_2 = -4/10
                da = -4.0 / 3.0;
                db = -0.4;
            }
            let c = k * k * k * INV_4PI15;
            return (c * sb, c * da, c * k * k * db);
        }
        let r = q.sqrt();
        let e1 = libm::erf(k * r) * INV_8PI / r;
        let e2 = k * libm::exp(-s2) * INV_4PI15;
        let inv_q = 1.0 / q;
        let k2e2 = k * k * e2;
        ((e1 - e2) * inv_q, 0.5 * (e2 - e1) * inv_q - k2e2, (-1.5 * (e1 - e2) * inv_q + k2e2) * inv_q)
    }

    /// The deviation bound `erfc(s) + 2/sqrt(pi) s e^(-s^2)` of `G_k` from Oseen, relative.
    pub fn relative_deviation_from_oseen(s: f64) -> f64 {
        libm::erfc(s) + std::f64::consts::FRAC_2_SQRT_PI * s * libm::exp(-s * s)
    }
}

impl PairKernel for Regularized {
    #[inline(always)]
    fn regular(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64, bool) {
        crate::direct::oseen_pair(self, [dx, dy, dz], [fx, fy, fz])
    }
    const OSEEN_REGULAR: bool = true;
    /// Pairs closer than `S_FAR / kappa` are special (series or closed form), dropped from the
    /// Oseen sum.
    #[inline(always)]
    fn oseen_guard(&self, r2: f64) -> (bool, bool) {
        let special = self.kappa * self.kappa * r2 < S_FAR2;
        (special, special)
    }
    #[inline(never)]
    fn special(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64) {
        let (a, b) = self.coefficients(dx * dx + dy * dy + dz * dz);
        let b = b * (fx * dx + fy * dy + fz * dz);
        (a * fx + b * dx, a * fy + b * dy, a * fz + b * dz)
    }

    /// Batched, branch-free (vectorizing) evaluation of the special pairs, `LANES` at a time:
    /// both the series (`s < 0.5`: 14 terms, a polynomial in `s^2`) and the closed form with
    /// `erf(s) = 1 - e^(-s^2) erfcx(s)` ([`erfcx_cheb`], [`exp_neg`]) are computed for every lane
    /// and the right one selected. Agrees with [`Regularized::coefficients`] to ~1e-15 (tested).
    #[inline(always)]
    fn special_list(&self, t: Vec3, s: &Src<'_>, idx: &[usize], acc: &mut Lanes) {
        for batch in idx.chunks(LANES) {
            let (c, used) = special_batch(t, s, batch);
            let (a, b) = self.batch_coefficients(&c, &used);
            apply_batch(&c, &a, &b, acc, None);
        }
    }

    /// Both ways from one batched evaluation of the coefficients per pair.
    #[inline(always)]
    fn special_list_mutual(&self, t: Vec3, g: Vec3, s: &Src<'_>, idx: &[usize], acc: &mut Lanes, ob: [&mut [f64]; 3]) {
        let mut ob = ob;
        for batch in idx.chunks(LANES) {
            let (c, used) = special_batch(t, s, batch);
            let (a, b) = self.batch_coefficients(&c, &used);
            apply_batch(&c, &a, &b, acc, Some((g, batch, &mut ob)));
        }
    }
}

impl Regularized {
    /// The coefficients `(a, b')` of the lanes of a batch of special pairs (0 for unused lanes),
    /// branch-free: both the series (`s < 0.5`: 14 terms, a polynomial in `s^2`) and the closed
    /// form with `erf(s) = 1 - e^(-s^2) erfcx(s)` ([`erfcx_cheb`], [`exp_neg`]) are computed for
    /// every lane and the right one selected.
    #[inline(always)]
    fn batch_coefficients(&self, c: &[[f64; LANES]; 6], used: &[bool; LANES]) -> ([f64; LANES], [f64; LANES]) {
        let k = self.kappa;
        let k2 = k * k;
        let ca = k * INV_4PI15;
        let cb = k * k2 * INV_4PI15;
        let (mut ra, mut rb) = ([0.0f64; LANES], [0.0f64; LANES]);
        for l in 0..LANES {
            let (dx, dy, dz) = (c[0][l], c[1][l], c[2][l]);
            let r2 = dx * dx + dy * dy + dz * dz;
            let s2 = k2 * r2;
            let series = s2 < S_SERIES * S_SERIES;
            let mut pa = SERIES_A[SERIES_TERMS - 1];
            let mut pb = SERIES_B[SERIES_TERMS - 1];
            for j in (0..SERIES_TERMS - 1).rev() {
                pa = pa * s2 + SERIES_A[j];
                pb = pb * s2 + SERIES_B[j];
            }
            // closed form, on a safe argument for the lanes that do not use it
            let r2c = if series { 0.25 / k2 } else { r2 };
            let rc = r2c.sqrt();
            let e = exp_neg(-(k2 * r2c));
            let erf = 1.0 - e * erfcx_cheb(k * rc);
            let e1 = erf * INV_8PI / rc;
            let e2 = ca * e;
            let (a, b) = if series { (ca * pa, cb * pb) } else { (e1 + e2, (e1 - e2) / r2c) };
            (ra[l], rb[l]) = if used[l] { (a, b) } else { (0.0, 0.0) };
        }
        (ra, rb)
    }
}

const SERIES_TERMS: usize = 14;
/// `(-1)^n (2n+2) / (n! (2n+1))`, n = 0..13: the series of `a / (k / (4 pi^1.5))` in `s^2`.
const SERIES_A: [f64; SERIES_TERMS] = series_coefficients(2.0, 2.0, 1.0);
/// `(-1)^n 2 / (n! (2n+3))`, n = 0..13: the series of `b' / (k^3 / (4 pi^1.5))` in `s^2`.
const SERIES_B: [f64; SERIES_TERMS] = series_coefficients(0.0, 2.0, 3.0);

/// `c_n = (-1)^n (p n + q) / (n! (2n + d))`, n = 0..SERIES_TERMS-1.
const fn series_coefficients(p: f64, q: f64, d: f64) -> [f64; SERIES_TERMS] {
    let mut c = [0.0; SERIES_TERMS];
    let mut fact = 1.0;
    let mut n = 0;
    while n < SERIES_TERMS {
        if n > 0 {
            fact *= n as f64;
        }
        let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
        c[n] = sign * (p * n as f64 + q) / (fact * (2.0 * n as f64 + d));
        n += 1;
    }
    c
}

impl Kernel for Regularized {
    type Far = Oseen;
    fn name(&self) -> &'static str {
        "regularized"
    }
    fn parameters(&self) -> [f64; 2] {
        [self.kappa, 0.0]
    }
    fn tensor(&self, d: Vec3) -> Mat3 {
        let (a, b) = self.coefficients(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        iso_plus_dyad(a, b, d)
    }
    fn self_mobility(&self) -> f64 {
        2.0 * self.kappa * INV_4PI15
    }
    fn scaling(&self) -> Scaling {
        Scaling::LengthScale { length: 1.0 / self.kappa }
    }
    fn far_kernel(&self) -> Oseen {
        Oseen
    }
    /// Smallest `r` with `erfc(k r) + 2/sqrt(pi) k r e^(-(k r)^2) <= rtol` (bisection), capped
    /// below by the radius where the kernel switches to the Oseen formula when `rtol` is below
    /// round-off.
    fn far_field_radius(&self, rtol: f64) -> f64 {
        if rtol <= 3e-17 {
            return S_FAR2.sqrt() / self.kappa;
        }
        let (mut lo, mut hi) = (std::f64::consts::FRAC_1_SQRT_2, S_FAR2.sqrt()); // deviation decreases for s > 1/sqrt(2)
        if Self::relative_deviation_from_oseen(lo) <= rtol {
            return lo / self.kappa;
        }
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if Self::relative_deviation_from_oseen(mid) > rtol {
                lo = mid
            } else {
                hi = mid
            }
        }
        hi / self.kappa
    }
    fn accumulate(&self, targets: &[Vec3], src: Sources<'_>, out: &mut [Vec3]) {
        accumulate_pairs(self, targets, src, out)
    }
    fn accumulate_mutual(&self, a: Sources<'_>, b: Sources<'_>, out_a: &mut [Vec3], out_b: &mut [Vec3]) {
        mutual_pairs(self, a, b, out_a, out_b)
    }
}
