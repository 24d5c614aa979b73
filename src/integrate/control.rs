//! The step-size control shared by the adaptive steppers ([`super::explicit::Erk`],
//! [`super::rosenbrock::Rosenbrock`]): one loop of trial steps, the PI controller on accepted
//! ones, the shrinking of rejected ones and the underflow that ends a step.
//!
//! # The controller (Hairer, Nørsett & Wanner I, II.4; Hairer & Wanner II, IV.2, (2.43c))
//! A step of size `h` with scaled error `err` (accepted when `err <= 1`) proposes the next
//! `h fac`, with
//!
//! * accepted: `fac = clamp(0.9 e^(-0.7/q) e_prev^(0.4/q), 0.2, 5)`, `e = max(err, 1e-10)`,
//!   `e_prev` the previous accepted error (at least 1e-4), `q = min(p, p̂) + 1`. A step clipped to
//!   `h_max` (an output time) keeps the larger of its untruncated trial and the proposal;
//! * rejected on its error: `fac = clamp(0.9 err^(-1/q), 0.2, 1)`;
//! * rejected as invalid (a stage met an inverted or degenerate triangle, a non-finite value:
//!   a recoverable [`SimError`]): `fac = 1/4`;
//! * rejected by the stepper itself (the implicit stepper's linear solve did not converge): the
//!   same trial again ([`Trial::Again`], after the stepper changed something) or the factor it
//!   asks for ([`Trial::Shrink`]).
//!
//! A trial step below `h_min` ends the step with [`SimError::StepUnderflow`], naming the last
//! reason.

use crate::model::system::SimError;

/// Outcome of one accepted adaptive step.
#[derive(Clone, Copy, Debug)]
pub struct StepInfo {
    /// The step actually taken.
    pub h: f64,
    /// Rejected attempts before it.
    pub rejected: u32,
}

const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 5.0;

/// What one trial step gave ([`StepControl::step`]).
pub enum Trial {
    /// The scaled error norm (accepted when `<= 1`).
    Error(f64),
    /// Rejected by the stepper for its own reason, after it changed something (the implicit
    /// stepper refactorized): the same trial again.
    Again,
    /// Rejected by the stepper for its own reason: retry with the step times this factor.
    Shrink(f64),
}

/// The controller's state (module docs): the next trial step, the previous accepted error and
/// the smallest step.
#[derive(Clone, Debug)]
pub struct StepControl {
    /// The next trial step.
    pub h: f64,
    /// The previous accepted error (PI controller memory), at least 1e-4.
    pub err_prev: f64,
    /// Smallest step before giving up.
    pub h_min: f64,
    /// `min(p, p̂) + 1`, the exponent denominator.
    q: f64,
    /// The underflow message's reason when the error estimate was too large.
    too_large: &'static str,
}

impl StepControl {
    /// The controller of a pair with exponent denominator `q`, first trial step `h`;
    /// `too_large` names the underflow's reason when the error estimate forced it.
    pub fn new(h: f64, q: f64, too_large: &'static str) -> StepControl {
        StepControl { h, err_prev: 1e-4, h_min: 1e-12, q, too_large }
    }

    /// One accepted step of at most `h_max`: `attempt(stepper, h)` tries a step of `h` (leaving
    /// the state unchanged), and `accept(stepper)` takes the last attempt once it is accepted.
    /// Rejected attempts are retried smaller (module docs); a non-recoverable error ends the
    /// step at once.
    pub fn step<S: ?Sized>(
        s: &mut S,
        ctl: impl Fn(&mut S) -> &mut StepControl,
        h_max: f64,
        mut attempt: impl FnMut(&mut S, f64) -> Result<Trial, SimError>,
        accept: impl FnOnce(&mut S),
    ) -> Result<StepInfo, SimError> {
        let mut rejected = 0u32;
        loop {
            let c = ctl(s);
            let clipped = c.h >= h_max;
            let h = c.h.min(h_max);
            if h < c.h_min {
                return Err(SimError::StepUnderflow { h, h_min: c.h_min, last: c.too_large.into() });
            }
            match attempt(s, h) {
                Ok(Trial::Error(err)) if err <= 1.0 => {
                    let c = ctl(s);
                    let e = err.max(1e-10);
                    let fac = (SAFETY * e.powf(-0.7 / c.q) * c.err_prev.powf(0.4 / c.q)).clamp(FAC_MIN, FAC_MAX);
                    let proposal = h * fac;
                    c.h = if clipped { c.h.max(proposal) } else { proposal };
                    c.err_prev = e.max(1e-4);
                    accept(s);
                    return Ok(StepInfo { h, rejected });
                }
                Ok(Trial::Error(err)) => {
                    rejected += 1;
                    let c = ctl(s);
                    let fac = (SAFETY * err.powf(-1.0 / c.q)).clamp(FAC_MIN, 1.0);
                    c.h = h * fac;
                }
                Ok(Trial::Again) => rejected += 1,
                Ok(Trial::Shrink(fac)) => {
                    rejected += 1;
                    ctl(s).h = h * fac;
                }
                Err(e) if e.is_recoverable() => {
                    rejected += 1;
                    let c = ctl(s);
                    c.h = h * 0.25;
                    if c.h < c.h_min {
                        return Err(SimError::StepUnderflow { h: c.h, h_min: c.h_min, last: e.to_string() });
                    }
                }
                Err(e) => return Err(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stepper whose attempts give a prescribed sequence of outcomes.
    struct Scripted {
        ctl: StepControl,
        outcomes: Vec<Result<Trial, SimError>>,
        tried: Vec<f64>,
        accepted: usize,
    }

    fn run(h: f64, h_max: f64, outcomes: Vec<Result<Trial, SimError>>) -> (Scripted, Result<StepInfo, SimError>) {
        let mut s = Scripted { ctl: StepControl::new(h, 3.0, "too large"), outcomes, tried: Vec::new(), accepted: 0 };
        s.outcomes.reverse();
        let r = StepControl::step(
            &mut s,
            |s| &mut s.ctl,
            h_max,
            |s, h| {
                s.tried.push(h);
                s.outcomes.pop().expect("an outcome per attempt")
            },
            |s| s.accepted += 1,
        );
        (s, r)
    }

    /// Rejections shrink the step by the controller's factors (error, invalid stage, the
    /// stepper's own), an accepted step grows it by the PI factor, and a clipped step keeps the
    /// larger trial.
    #[test]
    fn rejections_and_acceptance() {
        let invalid = || Err(SimError::NonFinite { what: "test", node: 0 });
        let (s, r) = run(
            1.0,
            f64::INFINITY,
            vec![Ok(Trial::Error(8.0)), invalid(), Ok(Trial::Again), Ok(Trial::Shrink(0.5)), Ok(Trial::Error(0.5))],
        );
        let info = r.unwrap();
        let h1 = 0.9 * 8.0f64.powf(-1.0 / 3.0);
        let h2 = 0.25 * h1;
        assert_eq!(s.tried, vec![1.0, h1, h2, h2, 0.5 * h2]);
        assert_eq!((info.h, info.rejected, s.accepted), (0.5 * h2, 4, 1));
        let fac = 0.9 * 0.5f64.powf(-0.7 / 3.0) * 1e-4f64.powf(0.4 / 3.0);
        assert_eq!(s.ctl.h, 0.5 * h2 * fac.clamp(0.2, 5.0));
        assert_eq!(s.ctl.err_prev, 0.5);
        // clipped to h_max: the next trial is at least the untruncated one
        let (s, r) = run(2.0, 0.1, vec![Ok(Trial::Error(0.9))]);
        assert_eq!(r.unwrap().h, 0.1);
        assert_eq!(s.ctl.h, 2.0);
    }

    /// A step below `h_min` ends with the underflow, naming the reason; a non-recoverable error
    /// ends the step at once.
    #[test]
    fn underflow_and_fatal_errors() {
        let (_, r) = run(1e-12, f64::INFINITY, vec![Ok(Trial::Error(1e6))]);
        match r {
            Err(SimError::StepUnderflow { last, .. }) => assert_eq!(last, "too large"),
            other => panic!("{other:?}"),
        }
        let (_, r) = run(3e-12, f64::INFINITY, vec![Err(SimError::NonFinite { what: "stage", node: 3 })]);
        match r {
            Err(SimError::StepUnderflow { last, .. }) => assert!(last.contains("stage"), "{last}"),
            other => panic!("{other:?}"),
        }
        use crate::model::system::LinearSolveError;
        let (s, r) = run(1.0, f64::INFINITY, vec![Err(SimError::Linear(LinearSolveError::Unprepared))]);
        assert!(matches!(r, Err(SimError::Linear(LinearSolveError::Unprepared))));
        assert_eq!(s.tried.len(), 1);
        // the typed error's message is the one the run's failure message quotes
        let e = SimError::Linear(LinearSolveError::NotConverged { h: 1e-3 });
        assert_eq!(e.to_string(), "implicit stepper: a stage's linear solve did not converge at h = 1.000e-3");
    }
}
