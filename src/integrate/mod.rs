//! Time integration of `dx/dt = f(x)` (the [`crate::model::system::Rhs`]): the explicit steppers and the
//! stiffly stable linearly implicit one.
//!
//! * [`explicit`]: `rk4` (fixed step, the paper's), `bs32` and `dp54` (embedded pairs, PI
//!   control); cheap per step, but their stable step shrinks like `l_min^3` once bending acts.
//! * [`rosenbrock`]: `imex`, the Rosenbrock-W method ROS34PW2 with the sheet's stiff elastic and
//!   bending response implicit, solved by preconditioned GMRES; its step is set by the tolerance.

pub mod explicit;
pub mod rosenbrock;
