//! Hopf points along a branch: complex-conjugate eigenvalue pairs crossing the imaginary axis.
//!
//! # Method (Kuznetsov, *Elements of Applied Bifurcation Theory*, 3rd ed., 3.4 and 10.2.3)
//! A Hopf point of `dx/dt = G(x; p)` is a steady state where a simple pair `mu +- i omega`,
//! `omega > 0`, of the Jacobian crosses the imaginary axis (`mu = 0`) with nonzero speed
//! `d mu / d p`, no other eigenvalue on the axis. Along a branch with the eigenvalues right of a
//! threshold computed at every point ([`super::eigs::rightmost_eigenvalues`]: every one right of
//! it, so no crossing pair is missed between points whose counts are certain), a crossing shows
//! between consecutive points `a` and `b` as a complex pair of `a` with real part of one sign
//! matched to a complex pair of `b` with the other sign:
//!
//! * matching ([`hopf_crossings`]): each complex pair of `a` (`im > IM_MIN`) is matched to the
//!   pair of `b` nearest in the complex plane, scaled by the pair's size (`|lambda_a - lambda_b|
//!   <= MATCH * max(|lambda_a|, |lambda_b|)`), and, where both carry eigenvectors, whose
//!   eigenvectors overlap most;
//! * the estimate: `p* = p_a + (p_b - p_a) mu_a / (mu_a - mu_b)` (the secant), `omega*` by
//!   the same weights;
//! * location ([`locate_hopf`]): the Illinois variant of regula falsi on `mu(p)`, given a
//!   function that returns the tracked pair's eigenvalue at a parameter (the continuation's
//!   corrector plus an eigenvalue solve), until `|mu|` is below `tol` or the bracket below
//!   `p_tol`.
//!
//! A real eigenvalue crossing zero is a fold or a branch point, not a Hopf point: left to
//! [`super::continuation`].

use super::eigs::Eig;
use crate::model::system::SimError;

/// The smallest `|im|` of a complex pair (smaller: taken as real, a fold or branch point's).
pub const IM_MIN: f64 = 1e-6;

/// The largest relative distance of two matched pairs (see the module docs).
pub const MATCH: f64 = 0.5;

/// A Hopf crossing between two points of a branch.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HopfCrossing {
    /// The points' parameters.
    pub p_a: f64,
    pub p_b: f64,
    /// The pair at each (`im > 0`).
    pub lambda_a: (f64, f64),
    pub lambda_b: (f64, f64),
    /// The secant estimate of the parameter of the crossing and its frequency.
    pub p: f64,
    pub omega: f64,
    /// `+1` when the pair becomes unstable from `a` to `b`, `-1` when it becomes stable.
    pub direction: i32,
}

/// `|cos|` of the angle between two complex eigenvectors `(ar + i ai)` and `(br + i bi)`
/// (`|<a, b>| / (|a| |b|)`, Hermitian), or `None` when one is missing.
fn overlap(a: &Eig, b: &Eig) -> Option<f64> {
    if a.vector.is_empty() || a.vector.len() != b.vector.len() {
        return None;
    }
    let d = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    let zero = vec![0.0; a.vector.len()];
    let (ar, ai) = (&a.vector[..], if a.vector_im.is_empty() { &zero[..] } else { &a.vector_im[..] });
    let (br, bi) = (&b.vector[..], if b.vector_im.is_empty() { &zero[..] } else { &b.vector_im[..] });
    // <a, b> = (ar - i ai) . (br + i bi)
    let re = d(ar, br) + d(ai, bi);
    let im = d(ar, bi) - d(ai, br);
    let na = (d(ar, ar) + d(ai, ai)).sqrt();
    let nb = (d(br, br) + d(bi, bi)).sqrt();
    if na == 0.0 || nb == 0.0 {
        return None;
    }
    Some(re.hypot(im) / (na * nb))
}

/// The Hopf crossings between the spectra `ea` at `p_a` and `eb` at `p_b` of two consecutive
/// branch points (module docs). Each complex pair of `a` is counted once (its `im > 0` member).
pub fn hopf_crossings(p_a: f64, ea: &[Eig], p_b: f64, eb: &[Eig]) -> Vec<HopfCrossing> {
    let mut out = Vec::new();
    for a in ea.iter().filter(|e| e.im > IM_MIN) {
        let cands = eb.iter().filter(|e| e.im > IM_MIN).filter(|b| {
            let d = (a.re - b.re).hypot(a.im - b.im);
            d <= MATCH * a.re.hypot(a.im).max(b.re.hypot(b.im))
        });
        // nearest, or best overlap where eigenvectors are known
        let best = cands
            .map(|b| {
                let dist = (a.re - b.re).hypot(a.im - b.im);
                let score = match overlap(a, b) {
                    Some(c) => 1.0 - c,
                    None => dist,
                };
                (b, score)
            })
            .min_by(|x, y| x.1.total_cmp(&y.1));
        let Some((b, _)) = best else { continue };
        if (a.re > 0.0) == (b.re > 0.0) || a.re == b.re {
            continue;
        }
        let w = a.re / (a.re - b.re);
        out.push(HopfCrossing {
            p_a,
            p_b,
            lambda_a: (a.re, a.im),
            lambda_b: (b.re, b.im),
            p: p_a + w * (p_b - p_a),
            omega: a.im + w * (b.im - a.im),
            direction: if b.re > 0.0 { 1 } else { -1 },
        });
    }
    out
}

/// A located Hopf point.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HopfPoint {
    pub p: f64,
    /// The pair's real part there (near 0) and its frequency.
    pub mu: f64,
    pub omega: f64,
    /// Evaluations of `pair_at`.
    pub evaluations: usize,
}

/// Locate the Hopf point of a crossing: `pair_at(p)` returns the tracked pair's eigenvalue
/// `(mu, omega)` at parameter `p` (e.g. a corrector to the branch at `p` and an eigenvalue solve,
/// the pair matched to the previous one), or `None` where it is lost. Illinois regula falsi on
/// `mu` from the bracket `[c.p_a, c.p_b]` until `|mu| <= tol` or the bracket is below `p_tol`,
/// at most `max_evals` evaluations.
pub fn locate_hopf(
    c: &HopfCrossing,
    tol: f64,
    p_tol: f64,
    max_evals: usize,
    pair_at: &mut dyn FnMut(f64) -> Result<Option<(f64, f64)>, SimError>,
) -> Result<Option<HopfPoint>, SimError> {
    let (mut pa, mut fa) = (c.p_a, c.lambda_a.0);
    let (mut pb, mut fb) = (c.p_b, c.lambda_b.0);
    let mut best: Option<HopfPoint> = None;
    let mut side = 0i32;
    for k in 1..=max_evals {
        let pm = pa - fa * (pb - pa) / (fb - fa);
        let pm = if pm.is_finite() && (pm - pa) * (pm - pb) < 0.0 { pm } else { 0.5 * (pa + pb) };
        let Some((mu, om)) = pair_at(pm)? else { return Ok(best) };
        if best.as_ref().is_none_or(|b| mu.abs() < b.mu.abs()) {
            best = Some(HopfPoint { p: pm, mu, omega: om, evaluations: k });
        }
        if let Some(b) = best.as_mut() {
            b.evaluations = k;
        }
        if mu.abs() <= tol || (pb - pa).abs() <= p_tol {
            break;
        }
        if (mu > 0.0) == (fa > 0.0) {
            (pa, fa) = (pm, mu);
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        } else {
            (pb, fb) = (pm, mu);
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::eigs::{dense_matrix_shift_invert, krylov_schur, Certainty, KsSettings};

    /// The Brusselator `x' = a - (b + 1) x + x^2 y`, `y' = b x - x^2 y` at its fixed point
    /// `(a, b / a)` has the Jacobian `[[b - 1, a^2], [-b, -a^2]]`: a Hopf point at
    /// `b = 1 + a^2` with frequency `omega = a`. Embedded in 40 dimensions with stiff stable
    /// modes (-0.3 down to -1e3) by an orthogonal similarity, its eigenvalues computed by the
    /// stability eigensolver's Krylov–Schur core, the crossing is detected between two values of
    /// `b` and located to 1e-9.
    fn spectrum(a: f64, b: f64) -> Vec<Eig> {
        let n = 40;
        let mut m = faer::Mat::<f64>::zeros(n, n);
        m[(0, 0)] = b - 1.0;
        m[(0, 1)] = a * a;
        m[(1, 0)] = -b;
        m[(1, 1)] = -a * a;
        for k in 2..n {
            m[(k, k)] = -0.3 - 1e3f64.powf((k - 2) as f64 / (n - 3) as f64) + 1.0;
            if k + 1 < n {
                m[(k, k + 1)] = 0.2;
            }
        }
        let g = faer::Mat::<f64>::from_fn(n, n, |r, c| {
            (((r * 31 + c * 17 + 3) % 97) as f64 / 97.0 - 0.5) + if r == c { 2.0 } else { 0.0 }
        });
        let q = g.qr().compute_Q();
        let jac = &q * &m * q.transpose();
        let sigma = 0.05;
        let mut apply = dense_matrix_shift_invert(&jac, sigma);
        let ks = KsSettings {
            sigma,
            threshold: -0.25,
            krylov: 20,
            m_max: n,
            restarts: 30,
            tol: 1e-12,
            guard_tol: 1e-12,
            max_wanted: 10,
            need: 2,
            guard: 2,
        };
        let v0: Vec<f64> = (0..n).map(|i| ((i as f64 * 0.7548776662466927).fract() - 0.5) + 0.1).collect();
        let o = krylov_schur(v0, n, &ks, &mut apply, &|_| {}).unwrap();
        assert_eq!(o.certainty, Certainty::Certain);
        let mut eigs = Vec::new();
        for p in o.pairs {
            let e = Eig {
                re: p.lam.0,
                im: p.lam.1.abs(),
                residual: 0.0,
                ritz_residual: p.ritz_residual,
                neutral: false,
                converged: true,
                out_of_plane: 0.0,
                material_rotation: 0.0,
                vector: p.xr.clone(),
                vector_im: p.xi.clone(),
            };
            if p.lam.1 != 0.0 {
                let mut c = e.clone();
                c.im = -c.im;
                eigs.push(c);
            }
            eigs.push(e);
        }
        eigs
    }

    #[test]
    fn the_brusselator_hopf_point_is_detected_and_located() {
        let a = 0.7;
        let b_star = 1.0 + a * a;
        // a branch in b: 1.2, 1.35, ..., 1.8; one crossing, between 1.35 and 1.5 (b* = 1.49)
        let bs: Vec<f64> = (0..5).map(|k| 1.2 + 0.15 * k as f64).collect();
        let specs: Vec<Vec<Eig>> = bs.iter().map(|&b| spectrum(a, b)).collect();
        let mut found = Vec::new();
        for k in 1..bs.len() {
            found.extend(hopf_crossings(bs[k - 1], &specs[k - 1], bs[k], &specs[k]));
        }
        assert_eq!(found.len(), 1, "{found:?}");
        let c = &found[0];
        assert!(c.p_a < b_star && c.p_b > b_star && c.direction == 1, "{c:?}");
        // the secant estimate is exact here to first order: mu = (b - 1 - a^2) / 2 near b*
        assert!((c.p - b_star).abs() < 2e-2, "{c:?}");
        let mut evals = 0;
        let h = locate_hopf(c, 1e-11, 1e-12, 30, &mut |b| {
            evals += 1;
            let e = spectrum(a, b);
            Ok(e.iter().filter(|e| e.im > IM_MIN).map(|e| (e.re, e.im)).min_by(|x, y| x.0.abs().total_cmp(&y.0.abs())))
        })
        .unwrap()
        .unwrap();
        assert!((h.p - b_star).abs() < 1e-9, "{h:?}");
        assert!((h.omega - a).abs() < 1e-6, "{h:?}");
        assert!(h.evaluations <= 10 && evals == h.evaluations, "{h:?}");
        // a real eigenvalue changing sign is not a Hopf point
        let real = |re: f64| Eig { im: 0.0, re, ..specs[0][0].clone() };
        assert!(hopf_crossings(0.0, &[real(-0.1)], 1.0, &[real(0.1)]).is_empty());
    }
}
