//! A scene's steady state as a library call: [`solve_steady`] (Newton–Krylov from the scene's
//! initial state, [`crate::solve::newton::solve_steady`], with the stability attached when asked:
//! the rightmost eigenvalues, [`rightmost_eigenvalues`], and their [`Verdict`]). `lamina steady`
//! writes its run folder from the [`SteadyState`] it returns; the Python binding's `steady`
//! returns it as Python objects.
//!
//! The start of a continuation likewise: [`first_state`] (the steady state at the first
//! parameter value that `lamina continue`, `lamina continue --fold-curve` and the binding's
//! `follow` start from) and [`Prepared::cont_options`] (the continuation's options that follow
//! from the scene).

use crate::model::observables::Observables;
use crate::model::system::SimError;
use crate::run::driver::RunError;
use crate::run::problem::SheetProblem;
use crate::run::steady::Prepared;
use crate::solve::continuation::{ContOptions, Start, State};
use crate::solve::eigs::{rightmost_eigenvalues, EigOptions, Spectrum, Verdict, DEFAULT_THRESHOLD};
use crate::solve::newton::{self, residual_floor, NewtonRecord, SteadyOptions};
use crate::Vec3;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The options of [`solve_steady`].
#[derive(Clone, Debug)]
pub struct SteadyStateOptions {
    /// The relative residual `|G| / |v_inf|` to reach; `None`: [`newton::TOL`], but at least what
    /// the mobility resolves ([`Prepared::residual_floor`]).
    pub tol: Option<f64>,
    /// Newton (pseudo-transient) steps allowed.
    pub max_iter: usize,
    /// The first pseudo-time step; `None`: [`Prepared::default_dt0`].
    pub dt0: Option<f64>,
    /// The stability: every eigenvalue right of `eig_threshold`, and at least this many (0: no
    /// stability).
    pub eigs: usize,
    /// The threshold of the stability computation ([`EigOptions::threshold`]; negative).
    pub eig_threshold: f64,
    /// Set (non-zero) by a signal: Newton stops before its next step, and the stability is
    /// skipped.
    pub interrupt: Option<Arc<AtomicUsize>>,
}

impl Default for SteadyStateOptions {
    fn default() -> Self {
        SteadyStateOptions {
            tol: None,
            max_iter: SteadyOptions::default().max_iter,
            dt0: None,
            eigs: 0,
            eig_threshold: DEFAULT_THRESHOLD,
            interrupt: None,
        }
    }
}

/// The stability of a steady state: its rightmost eigenvalues and their verdict.
pub struct Stability {
    /// The eigenvalue solve's result (values, vectors, certainty, costs).
    pub spectrum: Spectrum,
    /// Stable / unstable (with the count) / unknown ([`Verdict::of_spectrum`]).
    pub verdict: Verdict,
    /// The wall time of the eigenvalue solve.
    pub wall_time_s: f64,
}

/// What [`solve_steady`] found.
pub struct SteadyState {
    /// Whether Newton converged: the outcome `steady` (else `no_steady`, [`SteadyState::outcome`]).
    pub converged: bool,
    /// Why Newton stopped (or `the solver stopped: ...` with its error).
    pub message: String,
    /// The error Newton stopped on, if any (then `x` is the start and the counts are 0).
    pub error: Option<SimError>,
    /// The last iterate (the steady state when converged).
    pub x: Vec<Vec3>,
    /// Its relative residual.
    pub residual: f64,
    /// The phase condition's drift `lam`.
    pub lambda: f64,
    /// The tolerance Newton was given.
    pub tol: f64,
    /// Newton steps taken.
    pub newton_steps: usize,
    /// GMRES iterations in all.
    pub gmres_iterations: usize,
    /// Mobility applications in all (the stability's not counted).
    pub mobility_applications: usize,
    /// The observables of the start (`step` 0).
    pub first: Observables,
    /// The observables of `x` (`step`: the Newton steps).
    pub last: Observables,
    /// The wall time of Newton.
    pub newton_wall_time_s: f64,
    /// Whether the interrupt flag was set when Newton ended.
    pub interrupted: bool,
    /// The stability, when asked for (`eigs > 0`), converged and not interrupted; `Err` when
    /// the eigenvalue solve failed (the steady state itself stands).
    pub stability: Option<Result<Stability, SimError>>,
}

impl SteadyState {
    /// `steady` or `no_steady`.
    pub fn outcome(&self) -> &'static str {
        if self.converged {
            "steady"
        } else {
            "no_steady"
        }
    }
}

impl Prepared {
    /// The smallest relative residual the mobility resolves ([`residual_floor`]: 0 for the
    /// direct sum, about a tenth of the FMM's tolerance).
    pub fn residual_floor(&self) -> f64 {
        residual_floor(self.sys.mobility().tolerance(self.mesh.nodes.len()))
    }

    /// Newton's options for this scene: the tolerance ([`newton::TOL`], at least
    /// [`Prepared::residual_floor`]), the stretch limit `stop.max_stretch * l_rest` along the
    /// flow's axis, the preconditioner's self-mobility and coarse level, the first pseudo-time
    /// step ([`Prepared::default_dt0`]); the rest defaulted.
    pub fn steady_options(&self) -> SteadyOptions {
        SteadyOptions {
            tol: newton::TOL.max(self.residual_floor()),
            max_stretch: self.scene.stop.max_stretch,
            l_rest: self.l_rest,
            axis: self.axis,
            m0: self.m0,
            dt0: self.default_dt0(),
            coarse: self.coarse.clone(),
            ..Default::default()
        }
    }

    /// The continuation's options that follow from the scene: the branch ends beyond
    /// `stop.max_stretch * l_rest` (`max_size`), and the corrector's tolerance is at least
    /// [`Prepared::residual_floor`]; the rest defaulted (the caller sets the range and steps).
    pub fn cont_options(&self) -> ContOptions {
        let d = ContOptions::default();
        ContOptions { max_size: self.scene.stop.max_stretch * self.l_rest, tol: d.tol.max(self.residual_floor()), ..d }
    }
}

/// The steady state of the prepared scene `p` from its initial state (module docs), with its
/// stability when `opts.eigs > 0` and it converged; `on_iter` sees every accepted Newton step.
///
/// A Newton that stops on an error is not an error here: it is a `no_steady` state with the
/// message `the solver stopped: ...` (and [`SteadyState::error`]), at the start. Errors are the
/// evaluations of the start and of the end state.
pub fn solve_steady(
    p: &mut Prepared,
    opts: &SteadyStateOptions,
    on_iter: &mut dyn FnMut(&NewtonRecord),
) -> Result<SteadyState, RunError> {
    let x0 = p.x0.clone();
    let (first, _) = p.measure(&x0).map_err(|e| RunError::Init(format!("evaluating the initial state: {e}")))?;
    let base = p.steady_options();
    let tol = opts.tol.unwrap_or(base.tol);
    let so = SteadyOptions {
        tol,
        max_iter: opts.max_iter,
        dt0: opts.dt0.unwrap_or(base.dt0),
        interrupt: opts.interrupt.clone(),
        ..base
    };
    let phase = p.phase;
    let tn = Instant::now();
    let res = newton::solve_steady(&mut p.sys, &x0, phase, &so, on_iter);
    let newton_wall_time_s = tn.elapsed().as_secs_f64();
    let mut st = match res {
        Ok(r) => SteadyState {
            converged: r.converged,
            message: r.reason,
            error: None,
            x: r.x,
            residual: r.residual,
            lambda: r.lambda,
            tol,
            newton_steps: r.history.len().saturating_sub(1),
            gmres_iterations: r.gmres_iterations,
            mobility_applications: r.mobility_applications,
            first,
            last: Observables::default(),
            newton_wall_time_s,
            interrupted: false,
            stability: None,
        },
        Err(e) => SteadyState {
            converged: false,
            message: format!("the solver stopped: {e}"),
            error: Some(e),
            x: x0,
            residual: f64::NAN,
            lambda: 0.0,
            tol,
            newton_steps: 0,
            gmres_iterations: 0,
            mobility_applications: 0,
            first,
            last: Observables::default(),
            newton_wall_time_s,
            interrupted: false,
            stability: None,
        },
    };
    let (mut last, _) = p.measure(&st.x).map_err(|e| RunError::Init(format!("evaluating the final state: {e}")))?;
    last.step = st.newton_steps as u64;
    st.last = last;
    st.interrupted = opts.interrupt.as_ref().is_some_and(|f| f.load(Ordering::SeqCst) != 0);
    if opts.eigs > 0 && st.converged && !st.interrupted {
        st.stability = Some(stability(p, &st.x, opts.eigs, opts.eig_threshold));
    }
    Ok(st)
}

/// The stability of the steady state `x` of `p`: every eigenvalue right of `threshold`, at
/// least `count` of them, with the phase condition's symmetry and the disc's material rotation
/// set apart.
fn stability(p: &mut Prepared, x: &[Vec3], count: usize, threshold: f64) -> Result<Stability, SimError> {
    let te = Instant::now();
    let lp = p.sys.linearize(x)?;
    let t = p.phase.generator(x);
    let eo = EigOptions {
        count,
        threshold,
        m0: p.m0,
        material_rotation: p.material_rotation_generator(x),
        coarse: p.coarse.clone(),
        // the shift-invert solves by the LU of the dense J_c where the direct sum allows it, as
        // along a branch (`crate::run::problem::SheetProblem::stability`), so `steady` and
        // `continue` give the same eigenvalues on the same state (crate::solve::eigs, "Inner solves")
        dense: true,
        ..Default::default()
    };
    let spectrum = rightmost_eigenvalues(&mut p.sys, &lp, t.as_deref(), &eo)?;
    let verdict = Verdict::of_spectrum(&spectrum);
    Ok(Stability { spectrum, verdict, wall_time_s: te.elapsed().as_secs_f64() })
}

/// How [`first_state`] failed.
#[derive(Debug, thiserror::Error)]
pub enum FirstStateError {
    /// Newton stopped on an error.
    #[error(transparent)]
    Solver(#[from] SimError),
    /// Newton did not converge (its reason); `interrupted` when the interrupt flag was set.
    #[error("no steady state at {param} = {value} to start from: {reason}")]
    NoSteady { param: String, value: f64, reason: String, interrupted: bool },
}

/// The steady state at the first parameter value `from` of a continuation in `param` (its
/// name, for the message): Newton from the scene's initial state with
/// [`Prepared::steady_options`] (the scene already set to `from`), as the continuation's
/// [`Start::Steady`].
pub fn first_state(
    p: &mut Prepared,
    param: &str,
    from: f64,
    interrupt: Option<Arc<AtomicUsize>>,
) -> Result<(Start, Vec<Vec3>), FirstStateError> {
    let so = SteadyOptions { interrupt: interrupt.clone(), ..p.steady_options() };
    let x0 = p.x0.clone();
    let phase = p.phase;
    let r = newton::solve_steady(&mut p.sys, &x0, phase, &so, &mut |_| {})?;
    if !r.converged {
        return Err(FirstStateError::NoSteady {
            param: param.to_string(),
            value: from,
            reason: r.reason,
            interrupted: interrupt.is_some_and(|f| f.load(Ordering::SeqCst) != 0),
        });
    }
    let start = Start::Steady {
        state: State { x: SheetProblem::flat(&r.x), lam: r.lambda, p: from },
        residual: r.residual,
        newton: r.history.len(),
        gmres: r.gmres_iterations,
    };
    Ok((start, r.x))
}
