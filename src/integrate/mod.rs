//! Time integration of `dx/dt = f(x)` (the [`crate::model::system::Rhs`]): the explicit steppers and the
//! stiffly stable linearly implicit one, behind one [`Stepper`] trait.
//!
//! * [`explicit`]: `rk4` (fixed step, the paper's: [`explicit::FixedRk4`]), `bs32` and `dp54`
//!   (embedded pairs, PI control: [`explicit::Erk`]); cheap per step, but their stable step
//!   shrinks like `l_min^3` once bending acts.
//! * [`rosenbrock`]: `imex`, the Rosenbrock-W method ROS34PW2 with the sheet's stiff elastic and
//!   bending response implicit, solved by preconditioned GMRES; its step is set by the tolerance
//!   ([`rosenbrock::Rosenbrock`], and [`rosenbrock::SheetImex`] for the sheet).
//! * [`control`]: the step control the adaptive ones share (PI controller, rejections,
//!   underflow).

pub mod control;
pub mod explicit;
pub mod rosenbrock;

pub use control::StepInfo;

use crate::model::system::SimError;
use crate::Vec3;

/// A time stepper for the right-hand side `R`: one step at a time, its controller's state for
/// checkpoints, and what dense output and recentering need. Implemented by
/// [`explicit::FixedRk4`], [`explicit::Erk`] and [`rosenbrock::Rosenbrock`] for any right-hand
/// side they can take, and by [`rosenbrock::SheetImex`] for the sheet's
/// [`crate::model::system::System`].
pub trait Stepper<R: ?Sized> {
    /// Take one step of at most `h_max` (`f64::INFINITY`: the stepper's own), after any
    /// rejected attempts; `x` is updated, and unchanged on an error.
    fn step(&mut self, rhs: &mut R, x: &mut [Vec3], h_max: f64) -> Result<StepInfo, SimError>;

    /// The step used last (fixed) or proposed next (adaptive).
    fn h(&self) -> f64;

    /// `(h, err_prev)`: the step controller's state, for checkpoints (`err_prev` 0 for a fixed
    /// step).
    fn controller(&self) -> (f64, f64);

    /// Restore [`Stepper::controller`] from a checkpoint (nothing for a fixed step).
    fn set_controller(&mut self, h: f64, err_prev: f64);

    /// Forget anything stored about the current state (call after changing `x` from outside).
    fn invalidate(&mut self) {}

    /// Make sure what the next step needs of the current state is stored (the first stage of
    /// an FSAL pair), so that [`Stepper::translated`] can keep it. Nothing by default.
    fn prime(&mut self, _rhs: &mut R, _x: &[Vec3]) -> Result<(), SimError> {
        Ok(())
    }

    /// The state was translated by `-c` in a linear flow whose velocity at `c` is `dv`: keep
    /// what is stored about it where that is exact (an FSAL pair's first stage becomes
    /// `f(x) - dv`), else forget it ([`Stepper::invalidate`], the default).
    fn translated(&mut self, _dv: Vec3) {
        self.invalidate();
    }

    /// `(f(x_old), f(x_new))` of the last accepted step where the stepper has them (dense output).
    fn end_derivatives(&self) -> (Option<&[Vec3]>, Option<&[Vec3]>);

    /// For a fixed step: the velocity at the start of the last step, on which the caller checks
    /// it (an unstable step, node-speed growth). `None` for the adaptive steppers, whose error
    /// control does that.
    fn fixed_start_velocity(&self) -> Option<&[Vec3]> {
        None
    }

    /// The implicit stepper's counters (`None` for the explicit ones).
    fn implicit_work(&self) -> Option<rosenbrock::ImplicitWork> {
        None
    }

    /// The implicit stepper's factorization state, for a checkpoint (`None` for the explicit
    /// ones and before the first factorization).
    fn reuse_state(&self) -> Option<rosenbrock::LinReuse> {
        None
    }

    /// Restore [`Stepper::reuse_state`] from a checkpoint (nothing for the explicit ones).
    fn restore_reuse(&mut self, _st: rosenbrock::LinReuse) {}
}
