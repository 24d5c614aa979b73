//! The Brinkmanlet (Yu & Graham 2021, Sec. 3.3), viscosity 1, screening length `1/alpha`:
//!
//! `B(x) = 2 / (8 pi alpha^2 r^3) [2 A x̂ x̂ + C (I - x̂ x̂)]`, `R = alpha r`,
//! `A = 1 - (1 + R) e^-R`, `C = (1 + R + R^2) e^-R - 1`,
//!
//! an exact solution of `(lap - alpha^2) u = grad p`, `div u = 0` with a point force.
//! Written as `a I + b' x x^T`: `a = C / (4 pi alpha^2 r^3)`, `b' = (2A - C) / (4 pi alpha^2 r^5)`.
//!
//! Branches:
//! * `r = 0`: singular; the self mobility is the regularized Stokeslet's `k / (2 pi^1.5) I`
//!   with `k = self_kappa` (the paper applies the Brinkmanlet between *different* nodes only;
//!   the scene passes its regularization parameter here).
//! * `R < 0.5`: both `A ~ R^2/2` and `C ~ R^2/2` cancel catastrophically; series
//!   `A = sum_{n>=2} (-1)^n (n-1)/n! R^n`, `C = sum_{n>=2} (-1)^n (n-1)^2/n! R^n`,
//!   `2A - C = sum_{n>=2} (-1)^n (n-1)(3-n)/n! R^n`, summed divided by `R^2`. As `alpha -> 0`,
//!   `a -> 1/(8 pi r)` and `b' -> 1/(8 pi r^3)`: the Oseen tensor.
//! * `0.5 <= R <= 60`: the closed form with a vectorizable `exp` ([`crate::series::exp_neg`]);
//!   at `R = 0.5` it loses at most about one digit against the 16 of the series (rel. 1e-15).
//! * `R > 60`: `e^-R R^2 < 4e-23`, so the exponential is dropped: the potential dipole
//!   `(3 x̂ x̂ - I) / (4 pi alpha^2 r^3)`, decaying as `r^-3`.

use crate::direct::{accumulate_pairs, apply_batch, mutual_pairs, special_batch, Lanes, PairKernel, LANES};
use crate::series::exp_neg;
use crate::{iso_plus_dyad, Kernel, Mat3, Scaling, Sources, Vec3};

/// `R = alpha r` below which the series is used.
pub const R_SERIES: f64 = 0.5;
/// `R` beyond which the exponential is dropped.
pub const R_DIPOLE: f64 = 60.0;
const INV_4PI: f64 = 1.0 / (4.0 * std::f64::consts::PI);
const INV_4PI15: f64 = 0.044_896_780_531_291_64;

/// The Brinkmanlet with screening parameter `alpha` and the self term of a regularized
/// Stokeslet with parameter `self_kappa`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Brinkman {
    pub alpha: f64,
    pub self_kappa: f64,
}

impl Brinkman {
    /// # Panics
    /// If a parameter is not finite and positive.
    pub fn new(alpha: f64, self_kappa: f64) -> Self {
        assert!(alpha.is_finite() && alpha > 0.0, "Brinkmanlet: alpha must be finite and > 0, got {alpha}");
        assert!(
            self_kappa.is_finite() && self_kappa > 0.0,
            "Brinkmanlet: self_kappa must be finite and > 0, got {self_kappa}"
        );
        Brinkman { alpha, self_kappa }
    }

    /// The coefficients `(a, b')` of `B = a I + b' x x^T` at squared distance `r2 > 0`
    /// (at `r2 = 0`, the self mobility and 0).
    pub fn coefficients(&self, r2: f64) -> (f64, f64) {
        if r2 == 0.0 {
            return (self.self_mobility(), 0.0);
        }
        let al = self.alpha;
        let r = r2.sqrt();
        let rr = al * r;
        if rr < R_SERIES {
            // (C/R^2, (2A-C)/R^2) by series; t_n = (-1)^n R^(n-2) / n!
            let mut t = 0.5; // n = 2
            let mut c = 0.0;
            let mut d = 0.0;
            for n in 2..26u32 {
                let nf = n as f64;
                c += t * (nf - 1.0) * (nf - 1.0);
                d += t * (nf - 1.0) * (3.0 - nf);
                t *= -rr / (nf + 1.0);
            }
            // a = C/(4 pi alpha^2 r^3) = (C/R^2) / (4 pi r);  b' = (2A-C)/R^2 / (4 pi r^3)
            let inv_r = 1.0 / r;
            return (c * INV_4PI * inv_r, d * INV_4PI * inv_r * inv_r * inv_r);
        }
        if rr > R_DIPOLE {
            // The dipole, A = 1, C = -1 exactly: (1 + R + R^2) e^-R is never formed, so an R^2
            // that overflows (r beyond ~1e154) cannot make inf * 0 = NaN. The prefactor is built
            // from 1/r so that it underflows to 0 (the true value) instead of dividing by inf.
            let inv_r = 1.0 / r;
            let pre = INV_4PI / (al * al) * inv_r * inv_r * inv_r;
            return (-pre, 3.0 * pre * inv_r * inv_r);
        }
        let e = libm::exp(-rr);
        let a_ = 1.0 - (1.0 + rr) * e;
        let c_ = (1.0 + rr + rr * rr) * e - 1.0;
        let pre = INV_4PI / (al * al * r2 * r);
        (c_ * pre, (2.0 * a_ - c_) * pre / r2)
    }
}

impl PairKernel for Brinkman {
    #[inline(always)]
    fn regular(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64, bool) {
        let r2 = dx * dx + dy * dy + dz * dz;
        let al = self.alpha;
        let special = al * al * r2 < R_SERIES * R_SERIES;
        let r2s = if special { 1.0 } else { r2 };
        let r = r2s.sqrt();
        let rr = al * r;
        let far = rr > R_DIPOLE;
        let e = exp_neg(if far { -R_DIPOLE } else { -rr });
        // Far pairs take A = 1, C = -1 by selection, not by multiplying with e = 0: R^2
        // overflows for r beyond ~1e154 and inf * 0 would be NaN.
        let a_ = if far { 1.0 } else { 1.0 - (1.0 + rr) * e };
        let c_ = if far { -1.0 } else { (1.0 + rr + rr * rr) * e - 1.0 };
        // 1/r cubed rather than 1/(r2 r): r2 r overflows long before the contribution matters,
        // and 1/inf then times an overflowing x.F would again be NaN.
        let inv_r = 1.0 / r;
        let pre = INV_4PI / (al * al) * inv_r * inv_r * inv_r;
        let pre = if special { 0.0 } else { pre };
        let a = c_ * pre;
        let b = (2.0 * a_ - c_) * pre * inv_r * inv_r * (fx * dx + fy * dy + fz * dz);
        (a * fx + b * dx, a * fy + b * dy, a * fz + b * dz, special)
    }
    #[inline(never)]
    fn special(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64) {
        let (a, b) = self.coefficients(dx * dx + dy * dy + dz * dz);
        let b = b * (fx * dx + fy * dy + fz * dz);
        (a * fx + b * dx, a * fy + b * dy, a * fz + b * dz)
    }

    /// Batched, branch-free (vectorizing) evaluation of the special pairs (`R < 0.5`), `LANES` at a
    /// time: the series of [`Brinkman::coefficients`] as polynomials in `R` ([`SERIES_C`],
    /// [`SERIES_D`], Horner), the coincident pair (`r = 0`) selected to the self mobility. Where
    /// `alpha` times the extent of the points is below 0.5 every pair is special (issue 12's
    /// `alpha = 0.001` on a unit disc), so this is then the whole direct sum. Agrees with
    /// [`Brinkman::coefficients`] to round-off (tested against the tensor).
    #[inline(always)]
    fn special_list(&self, t: Vec3, s: &Sources<'_>, idx: &[usize], acc: &mut Lanes) {
        for batch in idx.chunks(LANES) {
            let (c, used) = special_batch(t, s, batch);
            let (a, b) = self.batch_coefficients(&c, &used);
            apply_batch(&c, &a, &b, acc, None);
        }
    }

    /// Both ways from one batched evaluation of the coefficients per pair.
    #[inline(always)]
    fn special_list_mutual(
        &self,
        t: Vec3,
        g: Vec3,
        s: &Sources<'_>,
        idx: &[usize],
        acc: &mut Lanes,
        ob: [&mut [f64]; 3],
    ) {
        let mut ob = ob;
        for batch in idx.chunks(LANES) {
            let (c, used) = special_batch(t, s, batch);
            let (a, b) = self.batch_coefficients(&c, &used);
            apply_batch(&c, &a, &b, acc, Some((g, batch, &mut ob)));
        }
    }
}

impl Brinkman {
    /// The coefficients `(a, b')` of the lanes of a batch of special pairs (0 for unused lanes;
    /// the self mobility at `r = 0`), branch-free: the near-field series in `R = alpha r`.
    #[inline(always)]
    fn batch_coefficients(&self, c: &[[f64; LANES]; 6], used: &[bool; LANES]) -> ([f64; LANES], [f64; LANES]) {
        let (al, selfm) = (self.alpha, self.self_mobility());
        let (mut ra, mut rb) = ([0.0f64; LANES], [0.0f64; LANES]);
        for l in 0..LANES {
            let (dx, dy, dz) = (c[0][l], c[1][l], c[2][l]);
            let r2 = dx * dx + dy * dy + dz * dz;
            let zero = r2 == 0.0;
            let r = (if zero { 1.0 } else { r2 }).sqrt();
            let rr = al * r;
            let mut pc = SERIES_C[SERIES_TERMS - 1];
            let mut pd = SERIES_D[SERIES_TERMS - 1];
            for m in (0..SERIES_TERMS - 1).rev() {
                pc = pc * rr + SERIES_C[m];
                pd = pd * rr + SERIES_D[m];
            }
            let inv_r = 1.0 / r;
            let a = if zero { selfm } else { pc * INV_4PI * inv_r };
            let b = if zero { 0.0 } else { pd * INV_4PI * inv_r * inv_r * inv_r };
            (ra[l], rb[l]) = if used[l] { (a, b) } else { (0.0, 0.0) };
        }
        (ra, rb)
    }
}

/// Terms of the near-field series (`n = 2 .. 2 + SERIES_TERMS - 1`, as in
/// [`Brinkman::coefficients`]; at `R < 0.5` the last term is below `0.5^23 / 25! ~ 1e-32`).
const SERIES_TERMS: usize = 24;
/// `C / R^2 = sum_m SERIES_C[m] R^m`, `SERIES_C[m] = (-1)^m (m + 1)^2 / (m + 2)!` (`n = m + 2`).
const SERIES_C: [f64; SERIES_TERMS] = series(0);
/// `(2A - C) / R^2 = sum_m SERIES_D[m] R^m`, `SERIES_D[m] = (-1)^m (m + 1)(1 - m) / (m + 2)!`.
const SERIES_D: [f64; SERIES_TERMS] = series(1);

const fn series(which: usize) -> [f64; SERIES_TERMS] {
    let mut c = [0.0; SERIES_TERMS];
    let mut fact = 2.0; // (m + 2)!
    let mut m = 0;
    while m < SERIES_TERMS {
        let mf = m as f64;
        let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
        let num = if which == 0 { (mf + 1.0) * (mf + 1.0) } else { (mf + 1.0) * (1.0 - mf) };
        c[m] = sign * num / fact;
        fact *= mf + 3.0;
        m += 1;
    }
    c
}

impl Kernel for Brinkman {
    type Far = Brinkman;
    fn name(&self) -> &'static str {
        "brinkman"
    }
    fn parameters(&self) -> [f64; 2] {
        [self.alpha, self.self_kappa]
    }
    fn tensor(&self, d: Vec3) -> Mat3 {
        let (a, b) = self.coefficients(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        iso_plus_dyad(a, b, d)
    }
    fn self_mobility(&self) -> f64 {
        2.0 * self.self_kappa * INV_4PI15
    }
    fn scaling(&self) -> Scaling {
        Scaling::LengthScale { length: 1.0 / self.alpha }
    }
    fn far_kernel(&self) -> Brinkman {
        *self
    }
    fn far_field_radius(&self, _rtol: f64) -> f64 {
        0.0
    }
    fn accumulate(&self, targets: &[Vec3], src: Sources<'_>, out: &mut [Vec3]) {
        accumulate_pairs(self, targets, src, out)
    }
    fn accumulate_mutual(&self, a: Sources<'_>, b: Sources<'_>, out_a: &mut [Vec3], out_b: &mut [Vec3]) {
        mutual_pairs(self, a, b, out_a, out_b)
    }
}
