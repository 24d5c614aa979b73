//! Fold curves in two parameters, and the cusps where two folds meet (where bistability ends).
//!
//! # The fold system (Govaerts, *Numerical Methods for Bifurcations of Dynamical Equilibria*,
//! SIAM 2000, ch. 4; Kuznetsov, *Elements of Applied Bifurcation Theory*, 10.2.2)
//! A fold of `G(x; p1, p2) = 0` in `p1` is a solution where the bordered test function
//!
//! `f = tau_p`,  `[[P J, P G_p1], [tau_ref^T / d, tau_ref,p]] (t_x, t_p) = (0, 1)`, `tau = t / |t|`
//!
//! vanishes: the `p1` component of the unit tangent of the one-parameter branch
//! ([`Continuation::tangent`], with the rotation phase condition and the arclength weight `1/d`
//! of [`super::continuation`]). `f` is the minimally augmented test function of the fold with the
//! borders `b = G_p1` and `c = tau_ref` (`f` is `det J` up to a nonzero factor near a simple
//! fold), and the fold curve is `{G = 0, f = 0}`: one equation more than unknowns `(x, p1)`, so a
//! curve in `(x, p1, p2)`.
//!
//! # Method: the fold curve on the solution surface
//! Near a fold `z_k = (x_k, lam_k, p1_k)` at `p2_k`, with its tangent `tau_k` (the null direction
//! there, `tau_k,p = 0`), the solutions of `G = 0` form a smooth surface with the chart
//! `(sigma, q)`: `z(sigma, q)` solves `G(x; p1, p2_k + q P2) = 0` with `<tau_k, z - z_k> = sigma`
//! (the corrector of [`Continuation::correct_with`] from `z_k` along `tau_k`; regular at a simple
//! fold, unlike a chart in `p1`), `P2` the scale of the second parameter. On it the fold curve is
//! the zero set of the scalar `f(sigma, q)`, a regular curve through `(0, 0)` followed by
//! pseudo-arclength in the plane:
//! - the gradient `(f_sigma, f_q)` by differences (central in `sigma`, step `fd_step`; one-sided
//!   in `q`), the curve's tangent `(-f_q, f_sigma)` normalized, oriented along the previous one
//!   (first: towards `to2`);
//! - predictor `h t`, corrector on the line `h t + xi n` (`n` the unit gradient) by the secant
//!   method on `f` (first step `-f / |grad f|`), to `|f| <= f_tol`;
//! - the accepted point is the next chart's base, with its own tangent `tau_{k+1}`; `h` grows by
//!   1.5 after a corrector of at most 3 evaluations and halves after a failed one.
//!
//! Each evaluation of `f` is one corrector and one tangent solve, so the method needs only the
//! Jacobian action (no transposed products, no second derivatives).
//!
//! # Cusps
//! At a cusp the two folds of a one-parameter branch meet (the bistable window closes): the
//! branch `p1(sigma)` has an inflection at its fold, so the curvature at the fold,
//! `kappa = f_sigma` (up to a positive factor the fold's normal-form coefficient `<w, B(v, v)>`),
//! vanishes, and it changes sign along the fold curve from one fold to the other. In the chart
//! the fold curve is `q ~ sigma^2` there: a regular turning point in `p2`, where `t_q` changes
//! sign. A sign change of `kappa` between two points is located by the Illinois regula falsi on
//! the predictor step from the first (each trial one predictor-corrector and one gradient), until
//! the `p2` bracket is below `cusp_tol` or `|kappa|` below 1e-6 of its ends', at most
//! [`CUSP_TRIALS`] trials.
//!
//! Validity: simple folds (one real eigenvalue through zero) on the curve, a nondegenerate cusp
//! (`f_q != 0` there). A fold curve that meets a branch point (a second eigenvalue at zero) is
//! not detected as such.

use super::continuation::{ContOptions, Continuation, Point, State, Tangent};
use super::problem::TwoParamProblem;
use crate::model::system::SimError;

/// [`FoldCurve::message`] of a curve its observer stopped.
pub const STOPPED: &str = "stopped by the observer";

/// Trials of the cusp location at most.
pub const CUSP_TRIALS: usize = 12;

/// Settings of a fold curve.
#[derive(Clone, Debug)]
pub struct FoldCurveOptions {
    /// The second parameter's range: the curve ends where `p2` leaves `[min, max]` of the two
    /// (it starts at the fold's `p2`, inside).
    pub from2: f64,
    pub to2: f64,
    /// The scale `P2` of the second parameter in the chart (`q = (p2 - p2_k) / P2`); 0: `|to2 - from2|`.
    pub p2_scale: f64,
    /// First step `h` in the chart `(sigma, q)`, and its bounds.
    pub ds: f64,
    pub ds_min: f64,
    pub ds_max: f64,
    /// Points of the curve at most.
    pub max_points: usize,
    /// The test function's tolerance on the curve.
    pub f_tol: f64,
    /// Difference step of the gradient in `sigma` and in `q`.
    pub fd_step: f64,
    /// Cusp location: stop when the `p2` bracket is below this (relative to `P2`).
    pub cusp_tol: f64,
    /// Stop at the first cusp (else go on along the other fold).
    pub stop_at_cusp: bool,
    /// The corrector's tolerance and Newton steps ([`ContOptions::tol`], `max_newton`).
    pub tol: f64,
    pub max_newton: usize,
}

impl Default for FoldCurveOptions {
    fn default() -> Self {
        FoldCurveOptions {
            from2: 0.0,
            to2: 1.0,
            p2_scale: 0.0,
            ds: 0.05,
            ds_min: 1e-6,
            ds_max: 0.2,
            max_points: 200,
            f_tol: 1e-8,
            fd_step: 1e-3,
            cusp_tol: 1e-7,
            stop_at_cusp: false,
            tol: 1e-9,
            max_newton: 8,
        }
    }
}

/// A point of the fold curve.
#[derive(Clone, Debug)]
pub struct FoldPoint {
    /// The fold: `x`, the phase drift and `p1`.
    pub state: State,
    /// The one-parameter branch's tangent there (the null direction; `p` component `f`).
    pub tangent: Tangent,
    /// The second parameter.
    pub p2: f64,
    /// The test function there (`tau_p`, ~0).
    pub f: f64,
    /// The cusp test function `kappa = f_sigma` (module docs).
    pub kappa: f64,
    /// `df/dp2` on the chart (`sigma` fixed).
    pub f_q: f64,
    /// The curve's unit tangent in the chart, `(t_sigma, t_q)`.
    pub t: [f64; 2],
    /// The step that reached it.
    pub h: f64,
    /// Evaluations of `f` its corrector took.
    pub evals: usize,
    /// This point is a located cusp.
    pub cusp: bool,
}

/// A located cusp.
#[derive(Clone, Debug)]
pub struct Cusp {
    pub point: FoldPoint,
    /// The `p2` bracket it was located in.
    pub bracket2: [f64; 2],
    /// Regula falsi trials.
    pub trials: usize,
}

/// The result of [`follow_fold_curve`].
#[derive(Clone, Debug, Default)]
pub struct FoldCurve {
    /// The points in order (the start fold first; a located cusp in its place along the curve).
    pub points: Vec<FoldPoint>,
    pub cusps: Vec<Cusp>,
    /// Why the curve ended.
    pub message: String,
    /// Operator applications.
    pub applications: usize,
}

/// Where an evaluation of `f` lands.
struct Eval {
    state: State,
    tangent: Tangent,
    f: f64,
}

/// The fold-curve algorithm on a problem (module docs).
struct Tracer<'c, 'a, P: TwoParamProblem> {
    cont: &'c mut Continuation<'a, P>,
    o: FoldCurveOptions,
    p2s: f64,
}

/// A chart: its base fold, tangent and `p2`.
#[derive(Clone)]
struct Chart {
    z: State,
    tau: Tangent,
    p2: f64,
}

impl<P: TwoParamProblem> Tracer<'_, '_, P> {
    /// `f` at `(sigma, q)` of the chart `c`; `None` where the corrector fails or `p2` leaves its
    /// domain.
    fn eval(&mut self, c: &Chart, sigma: f64, q: f64) -> Result<Option<Eval>, SimError> {
        if !(sigma.is_finite() && q.is_finite()) || self.cont.problem.set_param2(c.p2 + q * self.p2s).is_err() {
            return Ok(None);
        }
        let arc_tol = 1e-10 * self.o.ds.max(self.o.fd_step);
        let r = self.cont.correct_with(&c.z, &c.tau, sigma, arc_tol)?;
        let Some((state, _, _, _)) = r else { return Ok(None) };
        let (tangent, _) = self.cont.tangent(&state, Some(&c.tau), 0.0)?;
        let f = tangent.p;
        Ok(Some(Eval { state, tangent, f }))
    }

    /// `(f_sigma, f_q)` at the chart's base (where `f = f0`).
    fn gradient(&mut self, c: &Chart, f0: f64) -> Result<Option<[f64; 2]>, SimError> {
        let h = self.o.fd_step;
        let (Some(a), Some(b), Some(d)) = (self.eval(c, h, 0.0)?, self.eval(c, -h, 0.0)?, self.eval(c, 0.0, h)?) else {
            return Ok(None);
        };
        Ok(Some([(a.f - b.f) / (2.0 * h), (d.f - f0) / h]))
    }

    /// A fold point at the base of chart `c`, with its gradient and the curve's tangent there
    /// oriented along `prev` (or with `t_q` of the sign of `dir`).
    fn point(
        &mut self,
        c: &Chart,
        f: f64,
        prev: Option<[f64; 2]>,
        dir: f64,
        h: f64,
        evals: usize,
    ) -> Result<Option<FoldPoint>, SimError> {
        let Some(g) = self.gradient(c, f)? else { return Ok(None) };
        let n = g[0].hypot(g[1]);
        if !(n > 0.0 && n.is_finite()) {
            return Ok(None);
        }
        let mut t = [-g[1] / n, g[0] / n];
        let flip = match prev {
            Some(p) => t[0] * p[0] + t[1] * p[1] < 0.0,
            None => t[1] * dir < 0.0,
        };
        if flip {
            t = [-t[0], -t[1]];
        }
        Ok(Some(FoldPoint {
            state: c.z.clone(),
            tangent: c.tau.clone(),
            p2: c.p2,
            f,
            kappa: g[0],
            f_q: g[1] / self.p2s,
            t,
            h,
            evals,
            cusp: false,
        }))
    }

    /// One predictor-corrector step of length `h` from the fold point `k` (its chart `c`): the
    /// new chart and its `f`, and the evaluations taken; `None` if the corrector failed.
    fn step(&mut self, c: &Chart, k: &FoldPoint, h: f64) -> Result<Option<(Chart, f64, usize)>, SimError> {
        let gn = [k.t[1], -k.t[0]];
        // the gradient's direction: t = (-f_q, f_s)/|g|, so g/|g| = (t_q, -t_s)
        let gnorm = (k.kappa * k.kappa + (k.f_q * self.p2s).powi(2)).sqrt();
        let at = |xi: f64| (h * k.t[0] + xi * gn[0], h * k.t[1] + xi * gn[1]);
        let (s0, q0) = at(0.0);
        let Some(mut e) = self.eval(c, s0, q0)? else { return Ok(None) };
        let mut evals = 1;
        // the secant iterates (xa, fa) -> (xb, fb)
        let (mut xa, mut fa) = (0.0, e.f);
        let mut xi = 0.0;
        let mut xb = -fa / gnorm;
        for _ in 0..10 {
            if e.f.abs() <= self.o.f_tol {
                break;
            }
            let (s, q) = at(xb);
            let Some(eb) = self.eval(c, s, q)? else { return Ok(None) };
            evals += 1;
            let fb = eb.f;
            (e, xi) = (eb, xb);
            if fb.abs() <= self.o.f_tol {
                break;
            }
            let next = xb - fb * (xb - xa) / (fb - fa);
            if !next.is_finite() {
                return Ok(None);
            }
            (xa, fa) = (xb, fb);
            xb = next;
        }
        if e.f.abs() > self.o.f_tol {
            return Ok(None);
        }
        let e1 = e;
        let q = at(xi).1;
        let chart = Chart { z: e1.state, tau: e1.tangent, p2: c.p2 + q * self.p2s };
        Ok(Some((chart, e1.f, evals)))
    }
}

/// Follow the fold curve through the fold `fold` (a point of a one-parameter continuation of
/// `problem` in its first parameter, with `fold.fold` set, at the problem's present `p2`) in the
/// second parameter (module docs); `observer` sees each point as it is accepted and stops the
/// curve by returning `false`. `copts` gives
/// the corrector's settings (`tol`, `max_newton`; its eigenvalue count is not used).
pub fn follow_fold_curve<P: TwoParamProblem>(
    problem: &mut P,
    fold: &Point,
    copts: &ContOptions,
    o: &FoldCurveOptions,
    observer: &mut dyn FnMut(&mut P, &FoldPoint) -> bool,
) -> Result<FoldCurve, SimError> {
    let apps0 = problem.applications();
    let p2_0 = problem.param2();
    let (lo, hi) = (o.from2.min(o.to2), o.from2.max(o.to2));
    let p2s = if o.p2_scale > 0.0 { o.p2_scale } else { (o.to2 - o.from2).abs() };
    let dir = (o.to2 - p2_0).signum();
    let copts = ContOptions { eigs: 0, tol: o.tol, max_newton: o.max_newton, ..copts.clone() };
    let x_ref = fold.state.x.clone();
    let mut cont = Continuation::new(problem, copts, &x_ref);
    let mut tr = Tracer { cont: &mut cont, o: o.clone(), p2s };
    let mut curve = FoldCurve::default();
    let mut chart = Chart { z: fold.state.clone(), tau: fold.tangent.clone(), p2: p2_0 };
    let Some(mut cur) = tr.point(&chart, fold.tangent.p, None, dir, 0.0, 0)? else {
        curve.message = "no gradient of the test function at the start fold (the corrector failed)".into();
        return Ok(curve);
    };
    let go = emit(tr.cont.problem, &cur, observer)?;
    curve.points.push(cur.clone());
    if !go {
        curve.message = STOPPED.into();
        curve.applications = tr.cont.applications() - apps0;
        return Ok(curve);
    }
    let mut h = o.ds;
    curve.message = loop {
        if curve.points.len() >= o.max_points {
            break format!("reached {} points", o.max_points);
        }
        let Some((next, f, evals)) = tr.step(&chart, &cur, h)? else {
            h *= 0.5;
            if h < o.ds_min {
                break format!(
                    "the corrector failed down to h = {h:.2e} at {} = {:.6e}",
                    tr.cont.problem.param2_name(),
                    cur.p2
                );
            }
            continue;
        };
        let Some(np) = tr.point(&next, f, Some(cur.t), dir, h, evals)? else {
            h *= 0.5;
            if h < o.ds_min {
                break format!(
                    "no gradient of the test function down to h = {h:.2e} at {} = {:.6e}",
                    tr.cont.problem.param2_name(),
                    cur.p2
                );
            }
            continue;
        };
        let mut found_cusp = false;
        if np.kappa * cur.kappa < 0.0 {
            if let Some(c) = locate_cusp(&mut tr, &chart, &cur, h, &np)? {
                let go = emit(tr.cont.problem, &c.point, observer)?;
                curve.points.push(c.point.clone());
                curve.cusps.push(c);
                found_cusp = true;
                if !go {
                    break STOPPED.into();
                }
            }
        }
        let outside = np.p2 < lo || np.p2 > hi;
        if found_cusp && o.stop_at_cusp {
            break "stopped at the cusp".into();
        }
        let go = emit(tr.cont.problem, &np, observer)?;
        curve.points.push(np.clone());
        if !go {
            break STOPPED.into();
        }
        if outside {
            break format!("{} left [{lo}, {hi}]", tr.cont.problem.param2_name());
        }
        if evals <= 3 {
            h = (h * 1.5).min(o.ds_max);
        }
        chart = next;
        cur = np;
    };
    curve.applications = tr.cont.applications() - apps0;
    Ok(curve)
}

/// Give `pt` to the observer, with both parameters set to its.
fn emit<P: TwoParamProblem>(
    problem: &mut P,
    pt: &FoldPoint,
    observer: &mut dyn FnMut(&mut P, &FoldPoint) -> bool,
) -> Result<bool, SimError> {
    problem.set_param2(pt.p2)?;
    problem.set_param(pt.state.p)?;
    Ok(observer(problem, pt))
}

/// Locate the cusp between the fold points `a` (chart `ca`) and `b` (at step `h` from it), whose
/// `kappa` differ in sign (module docs, "Cusps").
fn locate_cusp<P: TwoParamProblem>(
    tr: &mut Tracer<'_, '_, P>,
    ca: &Chart,
    a: &FoldPoint,
    h: f64,
    b: &FoldPoint,
) -> Result<Option<Cusp>, SimError> {
    let (mut s_lo, mut k_lo, mut p_lo) = (0.0, a.kappa, a.p2);
    let (mut s_hi, mut k_hi, mut p_hi) = (h, b.kappa, b.p2);
    let scale = a.kappa.abs().min(b.kappa.abs());
    let mut best: Option<FoldPoint> = None;
    let mut side = 0i32;
    let mut trials = 0;
    for _ in 0..CUSP_TRIALS {
        trials += 1;
        let sm = (s_lo * k_hi - s_hi * k_lo) / (k_hi - k_lo);
        let sm = if sm.is_finite() && sm > s_lo && sm < s_hi { sm } else { 0.5 * (s_lo + s_hi) };
        let Some((c, f, evals)) = tr.step(ca, a, sm)? else { break };
        let Some(mut pt) = tr.point(&c, f, Some(a.t), 0.0, sm, evals)? else { break };
        pt.cusp = true;
        let k = pt.kappa;
        let p_now = pt.p2;
        if best.as_ref().is_none_or(|bp| k.abs() < bp.kappa.abs()) {
            best = Some(pt);
        }
        if k * k_lo > 0.0 {
            (s_lo, k_lo, p_lo) = (sm, k, p_now);
            if side == -1 {
                k_hi *= 0.5;
            }
            side = -1;
        } else {
            (s_hi, k_hi, p_hi) = (sm, k, p_now);
            if side == 1 {
                k_lo *= 0.5;
            }
            side = 1;
        }
        if k.abs() <= 1e-6 * scale || (p_hi - p_lo).abs() < tr.o.cusp_tol * tr.p2s || k == 0.0 {
            break;
        }
    }
    Ok(best.map(|point| Cusp { point, bracket2: [p_lo.min(p_hi), p_lo.max(p_hi)], trials }))
}
