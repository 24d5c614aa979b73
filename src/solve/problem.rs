//! A steady-state problem `G(x; p) = 0` in one scalar parameter, as the continuation
//! ([`super::continuation`]) and the fold curves ([`super::fold_curve`]) see it: flat `f64`
//! vectors, the residual, its Jacobian action, a preconditioner, the phase condition and the
//! parameter. The sheet implements it (`crate::run::problem::SheetProblem`); small analytic
//! problems implement it in the tests.
//!
//! # What the solvers assume
//! The unknowns `x` live in a subspace fixed by [`SteadyProblem::project`] (the sheet's
//! displacements are mean-free: translations are pinned exactly, [`SteadyProblem::pin`]). A
//! continuous symmetry that the projection does not remove (the rotation about z in biaxial
//! flow) is removed by a bordered phase condition: with `t =`
//! [`SteadyProblem::phase_border`]`(x_ref)`, the equations are `P G(x) + lam t = 0`,
//! `t.(x - x_ref) = 0`, with the drift `lam` an unknown. The arclength inner product weights the
//! shape by `1 / `[`SteadyProblem::x_divisor`] (the sheet: one over its node count, an RMS
//! displacement per node against the parameter).
//!
//! The preconditioner approximates `-J` (the sheet's sparse LU of `-(L + m0/Ca K)`): the
//! continuation's bordered solves eliminate their borders around it.

use super::eigs::Eig;
use crate::model::system::SimError;

/// The residual at a state, with the linearization it leaves behind.
pub struct Residual<L> {
    /// The linearization at the state (for [`SteadyProblem::jvp`] and [`SteadyProblem::dgdp`]).
    pub lin: L,
    /// `P G(x) + lam t` (dimension [`SteadyProblem::dim`]), then the phase row `t.(x - x_ref)`
    /// when there is a phase condition.
    pub r: Vec<f64>,
    /// The relative residual the corrector's tolerance is measured on (the sheet:
    /// `|P G + lam t| / |v_inf|`).
    pub rel: f64,
}

/// A preconditioner solve `v <- P^-1 v` (here `P ~ -J`), projections included (its result lies
/// in the problem's subspace).
pub use super::linop::InnerSolve;

/// A steady-state problem `G(x; p) = 0` (module docs).
pub trait SteadyProblem {
    /// A linearization point: what [`SteadyProblem::jvp`] needs (the sheet: `x`, its forces, `M F`
    /// and `G`).
    type Lin;
    /// The preconditioner (kept from one bordered solve to the next, see
    /// [`SteadyProblem::preconditioner`]).
    type Pc: InnerSolve;

    /// The number of unknowns of `x`.
    fn dim(&self) -> usize;

    /// The divisor of the shape part of the arclength inner product,
    /// `<a, b> = a_x.b_x / x_divisor + a_lam b_lam + a_p b_p`; 1 by default.
    fn x_divisor(&self) -> f64 {
        1.0
    }

    /// Project `v` onto the subspace the unknowns live in (nothing by default).
    fn project(&self, _v: &mut [f64]) {}

    /// The name of the parameter (in messages: `"ca"`).
    fn param_name(&self) -> String;

    /// The parameter's value now.
    fn param(&self) -> f64;

    /// Set the parameter; a value outside its domain is refused (the error is recoverable: the
    /// corrector treats it as a failed step).
    fn set_param(&mut self, p: f64) -> Result<(), SimError>;

    /// The phase condition's vector at `x` (unit length, in the subspace), or `None`.
    fn phase_border(&self, _x: &[f64]) -> Option<Vec<f64>> {
        None
    }

    /// Linearize at `x` (one evaluation of `G`).
    fn linearize(&mut self, x: &[f64]) -> Result<Self::Lin, SimError>;

    /// The residual `[P G(x) + lam t; t.(x - x_ref)]` (module docs).
    fn residual(
        &mut self,
        x: &[f64],
        lam: f64,
        t: Option<&[f64]>,
        x_ref: &[f64],
    ) -> Result<Residual<Self::Lin>, SimError>;

    /// The correction applied to `x` after each Newton update computed at `lin` (and at
    /// convergence): the sheet's exact rigid shift back to the stagnation point. Nothing by
    /// default.
    fn pin(&self, _x: &mut [f64], _lin: &Self::Lin) {}

    /// `P dG/dp` at `(x, p)`, given the linearization there.
    fn dgdp(&mut self, x: &[f64], p: f64, lin: &Self::Lin) -> Result<Vec<f64>, SimError>;

    /// Choose how the next products of [`SteadyProblem::jvp`] are computed: `exact` asks for
    /// products linear to round-off where the problem has them (the tangent's tight solves).
    /// Returns whether they are (GMRES then needs no stagnation guard).
    fn begin_products(&mut self, exact: bool) -> bool;

    /// `out = J w` at `lin` (`w` already projected).
    fn jvp(&mut self, lin: &Self::Lin, w: &[f64], out: &mut [f64]) -> Result<(), SimError>;

    /// The preconditioner at `lin`; `kept` is the previous one (to refactorize on its pattern).
    fn preconditioner(&mut self, lin: &Self::Lin, kept: Option<Self::Pc>) -> Result<Self::Pc, SimError>;

    /// The rightmost eigenvalues of the Jacobian at the solution `x` (the parameter already
    /// set; at least `count` of them), and the number of unstable ones: `None` where none was
    /// found and the count is not certain (the sheet: [`super::eigs::Verdict`]'s `unknown`).
    /// The continuation's only call into eigenvalues.
    fn stability(&mut self, x: &[f64], count: usize) -> Result<(Vec<Eig>, Option<usize>), SimError>;

    /// A scalar measure of a state reported beside the parameter (the sheet: its extent `l`
    /// along the stretched axis); the largest norm component by default.
    fn size(&self, x: &[f64]) -> f64 {
        x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// The name of [`SteadyProblem::size`] in messages (`"l"` for the sheet).
    fn size_name(&self) -> String {
        "size".into()
    }

    /// How the limit [`super::continuation::ContOptions::max_size`] is named in the message of a
    /// branch it ends.
    fn size_limit_name(&self) -> String {
        "max_size".into()
    }

    /// Evaluations of the expensive operator so far (the sheet: mobility applications), for the
    /// costs the continuation reports.
    fn applications(&self) -> usize {
        0
    }
}

/// A problem with a second parameter, for fold curves ([`super::fold_curve`]).
pub trait TwoParamProblem: SteadyProblem {
    /// The second parameter's name.
    fn param2_name(&self) -> String;
    /// Its value now.
    fn param2(&self) -> f64;
    /// Set it (a value outside its domain is refused).
    fn set_param2(&mut self, v: f64) -> Result<(), SimError>;
}
