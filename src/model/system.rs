//! The right-hand side of the sheet's equation of motion.
//!
//! ## Equation of motion (Yu & Graham 2021, Sec. 2.3)
//! `dX_i/dt = v_inf(X_i) + sum_j G(X_i - X_j) F_j` (self term `j = i` included), with the nodal
//! force on the fluid `F = (F_membrane + F_bending) / Ca` (forces are computed with `G = 1`; in
//! units of `eta epsdot a^2`). [`System::velocity`] evaluates it matrix-free; it is the one place
//! the right-hand side lives, so future Newton-Krylov / continuation / implicit code calls it too.
//! The flows are steady, so the system is autonomous.
//! Time integration of it is [`crate::integrate`] (the steppers) and [`crate::run::simulation`]
//! (the stepper a scene asks for, the state and its counters).

// Index loops over the 3 coordinates read more clearly than iterator chains here.
#![allow(clippy::needless_range_loop)]

use crate::model::bending::Bending;
use crate::model::flow::Flow;
use crate::model::material::{ElementError, Law, Membrane};
use crate::model::mesh::{Mesh, MeshError};
use crate::model::mobility::{Mobility, MobilityError};
use crate::model::param::{ParamAxis, ParamError};
use crate::Vec3;

/// Why a right-hand side evaluation or a step failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("{0} (an inverted or degenerate triangle: the step was probably unstable; reduce time.dt or try time.method = \"bs32\")")]
    Element(#[from] ElementError),
    #[error("non-finite {what} at node {node}")]
    NonFinite { what: &'static str, node: usize },
    #[error(transparent)]
    Mobility(#[from] MobilityError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// A state whose length is not the mesh's node count.
    #[error("{got} positions for a mesh of {nodes} nodes")]
    StateLength { got: usize, nodes: usize },
    #[error("unstable step: in one step of {h:.3e} a node's displacement departed from h * (its velocity) by {dist:.3e}, more than a quarter of the shortest rest edge ({l_min:.3e}); reduce time.dt or use an adaptive method (time.method = \"bs32\"); if that step collapses too (bending makes the stable explicit step shrink like l_min^3 once the sheet leaves its plane), use the stiffly stable time.method = \"imex\"")]
    Unstable { dist: f64, h: f64, l_min: f64 },
    #[error("step size fell to {h:.3e} (below {h_min:.1e}): the adaptive stepper cannot make progress; last problem: {last}. If the explicit step collapses on a fine mesh (stiff bending or membrane modes), use the stiffly stable time.method = \"imex\"")]
    StepUnderflow { h: f64, h_min: f64, last: String },
    /// A linear solve of the linearly implicit stepper failed ([`LinearSolveError`]).
    #[error(transparent)]
    Linear(#[from] LinearSolveError),
    #[error("unstable step: the largest node speed grew from {from:.3e} at t = {t0:.6} to {to:.3e} at t = {t1:.6}, a rate of {rate:.3e} per unit time, far above any physical rate of this model (O(1) in units of the strain rate): a mode the fixed step cannot resolve is growing. Reduce time.dt (the default rk4 step respects the stiffest mode's stability limit; an explicit time.dt overrides it), use an adaptive method (time.method = \"bs32\"), or the stiffly stable time.method = \"imex\"")]
    Growth { from: f64, to: f64, t0: f64, t1: f64, rate: f64 },
    /// A parameter value outside its domain, or a rebuild of the system it needs that failed.
    #[error(transparent)]
    Param(#[from] crate::model::param::ParamError),
    /// A solver's preconditioner could not be built at this state: the solver's error
    /// (`crate::solve::precond::PrecondError`, which converts into this), boxed because the
    /// model knows no solver.
    #[error(transparent)]
    Precond(Box<dyn std::error::Error + Send + Sync>),
    /// The eigensolver could not run or finish (`crate::solve::eigs::EigError`, which converts
    /// into this), boxed for the same reason.
    #[error(transparent)]
    Eigen(Box<dyn std::error::Error + Send + Sync>),
}

/// Why a linear solve of a linearly implicit stepper (`crate::integrate::rosenbrock`) failed:
/// [`SimError::Linear`]. Its message names the stepper and the step, so that a run's failure
/// message (which shows the error's `Display` alone) says what failed.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum LinearSolveError {
    /// A stage's solve did not converge at step `h` (a fixed step; an adaptive one retries).
    #[error("implicit stepper: a stage's linear solve did not converge at h = {h:.3e}")]
    NotConverged { h: f64 },
    /// A solve before the operator was set up (`prepare`): a caller's error.
    #[error("implicit stepper: solve before prepare")]
    Unprepared,
}

impl SimError {
    /// Whether an adaptive stepper may retry with a smaller step.
    pub fn is_recoverable(&self) -> bool {
        matches!(
            self,
            SimError::Element(_) | SimError::NonFinite { .. } | SimError::Mobility(MobilityError::NonFinite { .. })
        )
    }
}

/// What one right-hand-side evaluation measured besides the velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Diagnostics {
    /// Membrane (in-plane) elastic energy, units `G a^2`.
    pub elastic_energy: f64,
    /// Bending energy, units `G a^2`.
    pub bending_energy: f64,
}

/// An autonomous right-hand side `dx/dt = f(x)` on node positions.
pub trait Rhs {
    /// Number of nodes.
    fn len(&self) -> usize;
    /// No nodes.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `out = f(x)`.
    fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError>;
}

/// The sheet in its flow: the right-hand side of the equation of motion.
///
/// It owns its parameters, each with one meaning: `Ca` ([`System::ca`]; the forces on the fluid
/// carry [`System::inv_ca`]), the membrane law ([`System::membrane`]), the bending constant
/// `k_b` (not the bending modulus `K_B`; [`System::k_b`], held by [`System::bending`]), the
/// flow and the mobility. The setters rebuild what a parameter enters, on the rest mesh the
/// system was built on.
pub struct System {
    membrane: Membrane,
    bending: Bending,
    flow: Flow,
    mobility: Box<dyn Mobility>,
    ca: f64,
    force: Vec<Vec3>,
    /// The rest mesh (the membrane and the bending are rebuilt on it).
    mesh: Mesh,
}

impl System {
    /// Build from the rest mesh, the law, the bending constant `k_b` (not `K_B`), the flow, the
    /// mobility and `Ca`.
    pub fn new(
        mesh: &Mesh,
        law: Law,
        k_b: f64,
        flow: Flow,
        mobility: Box<dyn Mobility>,
        ca: f64,
    ) -> Result<System, SimError> {
        let membrane = Membrane::new(mesh, law)?;
        let bending = Bending::new(mesh, k_b);
        let n = mesh.nodes.len();
        Ok(System { membrane, bending, flow, mobility, ca, force: vec![[0.0; 3]; n], mesh: mesh.clone() })
    }

    /// The rest positions of the nodes (the mesh the system was built on).
    pub fn rest_nodes(&self) -> &[Vec3] {
        &self.mesh.nodes
    }

    /// The capillary number `Ca`.
    pub fn ca(&self) -> f64 {
        self.ca
    }

    /// `1 / Ca`, the factor of the elastic forces in the forces on the fluid (the one place it
    /// is computed).
    pub fn inv_ca(&self) -> f64 {
        1.0 / self.ca
    }

    /// Set `Ca` (`> 0` and finite, [`ParamAxis::Ca`]).
    pub fn set_ca(&mut self, ca: f64) -> Result<(), ParamError> {
        ParamAxis::Ca.check(ca)?;
        self.ca = ca;
        Ok(())
    }

    /// The bending constant `k_b` (bending is skipped when it is 0).
    pub fn k_b(&self) -> f64 {
        self.bending.k_b()
    }

    /// Set the bending constant `k_b` (`>= 0` and finite; not the modulus `K_B`,
    /// [`crate::model::bending::kb_from_bending_modulus`]): the bending is rebuilt.
    pub fn set_k_b(&mut self, k_b: f64) -> Result<(), ParamError> {
        if !(k_b.is_finite() && k_b >= 0.0) {
            return Err(ParamError::Domain(format!("the bending constant k_b = {k_b} must be finite and >= 0")));
        }
        self.bending = Bending::new(&self.mesh, k_b);
        Ok(())
    }

    /// The membrane (its law: [`Membrane::law`]).
    pub fn membrane(&self) -> &Membrane {
        &self.membrane
    }

    /// Set the membrane law: the membrane is rebuilt on the rest mesh.
    pub fn set_law(&mut self, law: Law) -> Result<(), MeshError> {
        self.membrane = Membrane::new(&self.mesh, law)?;
        Ok(())
    }

    /// The bending.
    pub fn bending(&self) -> &Bending {
        &self.bending
    }

    /// The imposed flow.
    pub fn flow(&self) -> &Flow {
        &self.flow
    }

    /// The mobility operator.
    pub fn mobility(&self) -> &dyn Mobility {
        self.mobility.as_ref()
    }

    /// The mobility operator, to apply (its applications take `&mut`).
    pub fn mobility_mut(&mut self) -> &mut dyn Mobility {
        self.mobility.as_mut()
    }

    /// Replace the imposed flow (the sheet, its forces and the mobility stay).
    pub fn set_flow(&mut self, flow: Flow) {
        self.flow = flow;
    }

    /// Replace the mobility operator (another kernel or screening).
    pub fn set_mobility(&mut self, mobility: Box<dyn Mobility>) {
        self.mobility = mobility;
    }

    /// Compute the nodal forces on the fluid `F = (F_membrane + F_bending) / Ca` at `x` into the
    /// internal buffer (see [`System::force`]); returns the energies.
    pub fn compute_forces(&mut self, x: &[Vec3]) -> Result<Diagnostics, SimError> {
        if x.len() != self.force.len() {
            return Err(SimError::StateLength { got: x.len(), nodes: self.force.len() });
        }
        for f in self.force.iter_mut() {
            *f = [0.0; 3];
        }
        let elastic_energy = self.membrane.add_forces(x, &mut self.force)?;
        let bending_energy = if self.k_b() != 0.0 { self.bending.add_forces(x, &mut self.force) } else { 0.0 };
        let s = self.inv_ca();
        for (i, f) in self.force.iter_mut().enumerate() {
            f[0] *= s;
            f[1] *= s;
            f[2] *= s;
            if !(f[0].is_finite() && f[1].is_finite() && f[2].is_finite()) {
                return Err(SimError::NonFinite { what: "force", node: i });
            }
        }
        Ok(Diagnostics { elastic_energy, bending_energy })
    }

    /// `out = v_inf(x) + M(x) F(x)`: node velocities; also leaves `F` in [`System::force`].
    pub fn velocity(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<Diagnostics, SimError> {
        if let Some(i) = x.iter().position(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
            return Err(SimError::NonFinite { what: "position", node: i });
        }
        let d = self.compute_forces(x)?;
        self.mobility.apply(x, &self.force, out)?;
        self.flow.add_velocity(x, out);
        if let Some(i) = out.iter().position(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
            return Err(SimError::NonFinite { what: "velocity", node: i });
        }
        Ok(d)
    }

    /// The forces on the fluid from the last evaluation.
    pub fn force(&self) -> &[Vec3] {
        &self.force
    }
}

impl Rhs for System {
    fn len(&self) -> usize {
        self.force.len()
    }
    fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
        self.velocity(x, out).map(|_| ())
    }
}
