//! The stop rules of a run, applied at every observables row, and the history they look back
//! on (the module docs of [`crate::run::driver`], "Stop criteria"): `failed` (a non-finite
//! extent), `unbounded` (`l > stop.max_stretch * l_rest`), `steady` (the residual, the extent
//! and the symmetry measures over `stop.steady_window`) and `t_max`.

use crate::io::folder::Outcome;
use crate::model::observables::Observables;
use crate::scene::Scene;

/// What the steady test looks back on: `l` and the [`symmetry_measures`] at the output rows of
/// the last `stop.steady_window` (kept in the checkpoint, so a resumed run decides as the
/// uninterrupted one would).
#[derive(Default)]
pub(super) struct History {
    pub l: Vec<(f64, f64)>,
    pub sym: Vec<(f64, [f64; 4])>,
}

/// Departures from the invariant subspaces (mirror symmetry about the three coordinate planes,
/// flatness): `mirror_x`, `mirror_y`, `mirror_z` and `lz / l`, all dimensionless.
pub fn symmetry_measures(o: &Observables) -> [f64; 4] {
    [o.mirror_x, o.mirror_y, o.mirror_z, if o.l > 0.0 { o.lz / o.l } else { 0.0 }]
}

/// Below this a symmetry measure is round-off (or a start in the invariant subspace, which the
/// `steady` message flags separately): its growth is not watched.
pub const SYMMETRY_FLOOR: f64 = 1e-10;

/// The first symmetry measure (index into [`symmetry_measures`]) that grew by more than `tol`
/// relative over the window, from `past` to `now`, and is above [`SYMMETRY_FLOOR`].
///
/// Why: a slowly unstable state is left along a mode that starts small. Its speed is its
/// amplitude times its growth rate, far below the approach's, so the node-speed and `l` tests
/// pass while the mode grows (`validation/rectangle-pitchfork`: `mirror_y` doubling every 5 time
/// units at 5e-6 when the old test said `steady` at t = 50). Every symmetry-breaking mode of
/// these sheets shows in one of the measures; growth only is tested, since a measure decaying
/// to zero (a stable symmetric state) changes by a large relative amount forever.
pub fn growing_departure(past: &[f64; 4], now: &[f64; 4], tol: f64) -> Option<usize> {
    (0..4).find(|&k| now[k] > SYMMETRY_FLOOR && now[k] - past[k] > tol * now[k])
}

/// The stop rules of a scene, with their history.
pub(super) struct StopRules {
    /// `stop.max_stretch * l_rest`: beyond it the run is `unbounded`.
    max_l: f64,
    steady_tol: f64,
    steady_window: f64,
    /// The row interval and the events' tolerance ([`super::events::Events`]).
    every: f64,
    tol: f64,
    t_max: f64,
    pub history: History,
}

/// What the stop rules say at a row ([`StopRules::at_row`]).
pub(super) struct RowVerdict {
    /// The outcome and its message, when the run stops here.
    pub stop: Option<(Outcome, String)>,
    /// Whether the row's state lies within `stop.max_stretch` (the state a hysteresis down case
    /// starts from, should the run end unbounded).
    pub within_bound: bool,
}

impl StopRules {
    /// The rules of `scene` on a rest mesh of extent `l_rest`, with the events' tolerance `tol`.
    pub fn new(scene: &Scene, l_rest: f64, tol: f64) -> StopRules {
        StopRules {
            max_l: scene.stop.max_stretch * l_rest,
            steady_tol: scene.stop.steady_tol,
            steady_window: scene.stop.steady_window,
            every: scene.output.every,
            tol,
            t_max: scene.stop.t_max,
            history: History::default(),
        }
    }

    /// `stop.max_stretch * l_rest`.
    pub fn max_l(&self) -> f64 {
        self.max_l
    }

    /// Record the row `o` in the history.
    pub fn record(&mut self, o: &Observables) {
        self.history.l.push((o.t, o.l));
        self.history.sym.push((o.t, symmetry_measures(o)));
    }

    /// The rules at the row `o` (already [recorded](StopRules::record)) at time `te`; `at_end`:
    /// the row is the one at `t_max`. Then only the history the steady test needs is kept.
    pub fn at_row(&mut self, o: &Observables, te: f64, at_end: bool) -> RowVerdict {
        let mut stop = None;
        let mut within_bound = false;
        if !o.l.is_finite() {
            stop = Some((Outcome::Failed, format!("at t = {te:.6}: non-finite stretched length")));
        } else if o.l > self.max_l {
            stop = Some((
                Outcome::Unbounded,
                format!("l = {:.4} exceeds stop.max_stretch * l_rest = {:.4}", o.l, self.max_l),
            ));
        } else {
            within_bound = true;
        }
        if stop.is_none() && self.steady_tol > 0.0 && o.resid < self.steady_tol {
            stop = self.steady(o);
        }
        if stop.is_none() && at_end {
            stop = Some((Outcome::TMax, format!("reached t_max = {}", self.t_max)));
        }
        // keep only the history the steady check needs
        let keep_from = o.t - self.steady_window - 2.0 * self.every;
        self.history.l.retain(|(t, _)| *t >= keep_from);
        self.history.sym.retain(|(t, _)| *t >= keep_from);
        RowVerdict { stop, within_bound }
    }

    /// The steady test at a row whose residual is below `stop.steady_tol`: `l` and the symmetry
    /// measures over the last window.
    fn steady(&self, o: &Observables) -> Option<(Outcome, String)> {
        let w = self.steady_window;
        let past = self.history.l.iter().rev().find(|(t, _)| *t <= o.t - w + self.tol);
        let past_sym = self.history.sym.iter().rev().find(|(t, _)| *t <= o.t - w + self.tol);
        let (Some((_, lp)), Some((_, sp))) = (past, past_sym) else { return None };
        let rel = (o.l - lp).abs() / o.l;
        let growing = growing_departure(sp, &symmetry_measures(o), self.steady_tol);
        (rel < self.steady_tol && growing.is_none()).then(|| {
            (
                Outcome::Steady,
                format!(
                    "steady: resid = {:.3e} < {:.1e} and |dl|/l = {:.3e} over the last {} time units",
                    o.resid, self.steady_tol, rel, w
                ),
            )
        })
    }
}
