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
    #[error("unstable step: in one step of {h:.3e} a node's displacement departed from h * (its velocity) by {dist:.3e}, more than a quarter of the shortest rest edge ({l_min:.3e}); reduce time.dt or use an adaptive method (time.method = \"bs32\"); if that step collapses too (bending makes the stable explicit step shrink like l_min^3 once the sheet leaves its plane), use the stiffly stable time.method = \"imex\"")]
    Unstable { dist: f64, h: f64, l_min: f64 },
    #[error("step size fell to {h:.3e} (below {h_min:.1e}): the adaptive stepper cannot make progress; last problem: {last}. If the explicit step collapses on a fine mesh (stiff bending or membrane modes), use the stiffly stable time.method = \"imex\"")]
    StepUnderflow { h: f64, h_min: f64, last: String },
    #[error("implicit stepper: {0}")]
    Linear(String),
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
pub struct System {
    pub membrane: Membrane,
    pub bending: Bending,
    pub flow: Flow,
    pub mobility: Box<dyn Mobility>,
    pub ca: f64,
    /// The bending constant `k_b` (bending is skipped when it is 0).
    pub k_b: f64,
    force: Vec<Vec3>,
    n: usize,
    /// The rest positions of the mesh's nodes.
    rest: Vec<Vec3>,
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
        Ok(System { membrane, bending, flow, mobility, ca, k_b, force: vec![[0.0; 3]; n], n, rest: mesh.nodes.clone() })
    }

    /// The rest positions of the nodes (the mesh the system was built on).
    pub fn rest_nodes(&self) -> &[Vec3] {
        &self.rest
    }

    /// Compute the nodal forces on the fluid `F = (F_membrane + F_bending) / Ca` at `x` into the
    /// internal buffer (see [`System::force`]); returns the energies.
    pub fn compute_forces(&mut self, x: &[Vec3]) -> Result<Diagnostics, SimError> {
        if x.len() != self.n {
            return Err(SimError::Mesh(MeshError::Invalid(format!(
                "{} positions for a mesh of {} nodes",
                x.len(),
                self.n
            ))));
        }
        for f in self.force.iter_mut() {
            *f = [0.0; 3];
        }
        let elastic_energy = self.membrane.add_forces(x, &mut self.force)?;
        let bending_energy = if self.k_b != 0.0 { self.bending.add_forces(x, &mut self.force) } else { 0.0 };
        let s = 1.0 / self.ca;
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
        self.n
    }
    fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
        self.velocity(x, out).map(|_| ())
    }
}
