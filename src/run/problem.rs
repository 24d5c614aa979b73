//! The sheet as a [`SteadyProblem`]: a [`Prepared`] scene and the [`ParamAxis`] followed.
//!
//! The unknowns are the node positions, flat (`3 N`), with mean-free updates (translations
//! pinned exactly by [`pinning_shift`] after each update); the rotation about z of biaxial and
//! uniaxial flow is removed by the bordered phase condition ([`crate::solve::newton::Phase`]).
//! The residual is `P_c G(x)` ([`crate::solve::newton::residual`]), the Jacobian action
//! [`crate::model::system::System::jvp`] (one-sided geometric difference, or, for the tangent's
//! tight solves, the exact direct sum where the mobility is the direct sum), the preconditioner
//! the sparse LU of `-(L + m0/Ca K)` with the coarse-mesh correction
//! ([`crate::solve::precond`]), refactorized on its kept pattern from one solve to the next.
//! `dG/dp` is exact for `Ca` (`-M F / Ca`) and a one-sided difference of the residual otherwise
//! (relative step 1e-6 against `max(|p|, ParamAxis::difference_scale)`). Stability is
//! [`rightmost_eigenvalues`] (its inner solves by the dense LU of `J_c` where the mobility is the
//! direct sum and it fits, [`EigOptions::dense`]) and the count of [`crate::solve::eigs::Verdict`].

use super::steady::Prepared;
use crate::model::observables::{centroid, extent, shift};
use crate::model::param::ParamAxis;
use crate::model::system::SimError;
use crate::solve::eigs::{project_mean_free, rightmost_eigenvalues, Eig, EigOptions, Label, Verdict};
use crate::solve::jacobian::{JvpScratch, LinPoint};
use crate::solve::newton::{pinning_shift, residual};
use crate::solve::precond::SparseLuPrecond;
use crate::solve::problem::{Residual, SteadyProblem, TwoParamProblem};
use crate::Vec3;

/// The sheet's steady-state problem in the parameter `axis` (module docs).
pub struct SheetProblem {
    /// The scene, mesh and system (the parameter's value is kept in both the scene and the
    /// system).
    pub prep: Prepared,
    axis: ParamAxis,
    /// The second parameter of a fold curve ([`TwoParamProblem`]), if any.
    axis2: Option<ParamAxis>,
    /// In-plane eigenvalues only ([`EigOptions::in_plane`]; flat branches only).
    pub eigs_in_plane: bool,
    scratch: JvpScratch,
    applications: usize,
    /// The last eigenvalue solve's invariant subspace, the next one's warm start
    /// ([`EigOptions::warm`]): along a branch the next point's rightmost modes are close.
    eig_warm: Option<std::sync::Arc<Vec<Vec<f64>>>>,
    /// What the stability calls ([`SteadyProblem::stability`]) did so far.
    pub stability_stats: StabilityStats,
}

/// The work and certainty of a problem's stability calls, summed (`lamina continue` writes it in
/// its manifest, `"stability"`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StabilityStats {
    /// Eigenvalue solves (every point of a branch, and the trials of fold, branch-point and Hopf
    /// location).
    pub calls: usize,
    /// Those whose count was certain ([`crate::solve::eigs::Certainty::Certain`]).
    pub certain: usize,
    /// Those whose inner solves were by the dense LU ([`EigOptions::dense`]).
    pub dense: usize,
    /// Shift-invert solves, GMRES iterations, dense factorizations and mobility applications.
    pub solves: usize,
    pub gmres_iterations: usize,
    pub factorizations: usize,
    pub mobility_applications: usize,
}

/// The sheet's preconditioner: the sparse LU (with its coarse level), with the mean-free
/// projection before and after each solve (Newton's inner solve too).
pub use crate::solve::newton::MeanFreeLu as SheetPc;

fn nodes(x: &[f64]) -> &[Vec3] {
    let (v, rest) = x.as_chunks::<3>();
    debug_assert!(rest.is_empty());
    v
}

fn nodes_mut(x: &mut [f64]) -> &mut [Vec3] {
    let (v, rest) = x.as_chunks_mut::<3>();
    debug_assert!(rest.is_empty());
    v
}

impl SheetProblem {
    /// The problem of `prep` in `axis`, at the scene's value of it (checked against the scene:
    /// `hydro.alpha` needs the Brinkman kernel).
    pub fn new(prep: Prepared, axis: ParamAxis) -> Result<SheetProblem, crate::model::param::ParamError> {
        let v = super::steady::get_param(&prep.scene, axis);
        super::steady::check_param(&prep.scene, axis, v)?;
        Ok(SheetProblem {
            prep,
            axis,
            axis2: None,
            eigs_in_plane: false,
            scratch: JvpScratch::default(),
            applications: 0,
            eig_warm: None,
            stability_stats: StabilityStats::default(),
        })
    }

    /// With a second parameter (fold curves).
    pub fn with_second(mut self, axis2: ParamAxis) -> Result<SheetProblem, crate::model::param::ParamError> {
        let v = super::steady::get_param(&self.prep.scene, axis2);
        super::steady::check_param(&self.prep.scene, axis2, v)?;
        self.axis2 = Some(axis2);
        Ok(self)
    }

    /// The parameter followed.
    pub fn axis(&self) -> ParamAxis {
        self.axis
    }

    /// The node positions of a flat state.
    pub fn positions(x: &[f64]) -> &[Vec3] {
        nodes(x)
    }

    /// The problem's flat state of node positions.
    pub fn flat(x: &[Vec3]) -> Vec<f64> {
        x.as_flattened().to_vec()
    }
}

impl SteadyProblem for SheetProblem {
    type Lin = LinPoint;
    type Pc = SheetPc;

    fn dim(&self) -> usize {
        3 * self.prep.mesh.nodes.len()
    }

    fn x_divisor(&self) -> f64 {
        self.prep.mesh.nodes.len() as f64
    }

    fn project(&self, v: &mut [f64]) {
        project_mean_free(v);
    }

    fn param_name(&self) -> String {
        self.axis.key().into()
    }

    fn param(&self) -> f64 {
        super::steady::get_param(&self.prep.scene, self.axis)
    }

    fn set_param(&mut self, p: f64) -> Result<(), SimError> {
        Ok(self.prep.set_param(self.axis, p)?)
    }

    fn phase_border(&self, x: &[f64]) -> Option<Vec<f64>> {
        self.prep.phase.border(nodes(x))
    }

    fn linearize(&mut self, x: &[f64]) -> Result<LinPoint, SimError> {
        let lp = self.prep.sys.linearize(nodes(x))?;
        self.applications += 1;
        Ok(lp)
    }

    fn residual(
        &mut self,
        x: &[f64],
        lam: f64,
        t: Option<&[f64]>,
        x_ref: &[f64],
    ) -> Result<Residual<LinPoint>, SimError> {
        let r = residual(&mut self.prep.sys, nodes(x), lam, t, nodes(x_ref))?;
        self.applications += 1;
        Ok(Residual { lin: r.lp, r: r.r, rel: r.rel })
    }

    fn pin(&self, x: &mut [f64], lin: &LinPoint) {
        let (c, _) = pinning_shift(&self.prep.flow, centroid(&lin.g));
        shift(nodes_mut(x), c);
    }

    fn dgdp(&mut self, x: &[f64], p: f64, lp: &LinPoint) -> Result<Vec<f64>, SimError> {
        let mut gp: Vec<f64> = if self.axis == ParamAxis::Ca {
            lp.u.as_flattened().iter().map(|u| -u / p).collect()
        } else {
            let h = 1e-6 * p.abs().max(self.axis.difference_scale());
            self.set_param(p + h)?;
            let l2 = self.prep.sys.linearize(nodes(x));
            self.set_param(p)?;
            let l2 = l2?;
            self.applications += 1;
            l2.g.as_flattened().iter().zip(lp.g.as_flattened()).map(|(a, b)| (a - b) / h).collect()
        };
        project_mean_free(&mut gp);
        Ok(gp)
    }

    fn begin_products(&mut self, exact: bool) -> bool {
        // the tangent's products: the geometric term summed exactly where the mobility is the
        // direct sum (linear to round-off), the one-sided difference otherwise
        self.scratch = match (exact, self.prep.sys.mobility().direct_kernel(self.prep.mesh.nodes.len())) {
            (true, Some(k)) => JvpScratch::exact(k),
            _ => JvpScratch::default(),
        };
        self.scratch.exact.is_some()
    }

    fn jvp(&mut self, lp: &LinPoint, w: &[f64], out: &mut [f64]) -> Result<(), SimError> {
        self.prep.sys.jvp(lp, nodes(w), nodes_mut(out), &mut self.scratch)?;
        self.applications += self.scratch.mobility_applications();
        Ok(())
    }

    fn preconditioner(&mut self, lp: &LinPoint, kept: Option<SheetPc>) -> Result<SheetPc, SimError> {
        let m0 = self.prep.m0;
        match kept {
            Some(SheetPc(mut pc)) => pc.refactor(&self.prep.sys, &lp.x, m0, 0.0).map(|_| SheetPc(pc)),
            None => SparseLuPrecond::new(&self.prep.sys, &lp.x, m0, 0.0).map(|pc| {
                let coarse = self.prep.coarse.clone();
                SheetPc(pc.with_coarse(coarse.as_ref(), &self.prep.sys, &lp.x, 0.0, true))
            }),
        }
        .map_err(SimError::from)
    }

    fn stability(&mut self, x: &[f64], count: usize) -> Result<(Vec<Eig>, Option<usize>), SimError> {
        let xs = nodes(x);
        let lp = self.prep.sys.linearize(xs)?;
        let g = self.prep.phase.generator(xs);
        let eo = EigOptions {
            count,
            m0: self.prep.m0,
            material_rotation: self.prep.material_rotation_generator(xs),
            in_plane: self.eigs_in_plane,
            coarse: self.prep.coarse.clone(),
            warm: self.eig_warm.clone(),
            // the shift-invert solves by the LU of the dense J_c where the direct sum allows it:
            // along a branch the GMRES solves made stability cost 9.7x the branch itself
            // (crate::solve::eigs, "Inner solves")
            dense: true,
            ..Default::default()
        };
        let sp = rightmost_eigenvalues(&mut self.prep.sys, &lp, g.as_deref(), &eo)?;
        self.applications += sp.stats.mobility_applications + 1;
        self.eig_warm = Some(sp.subspace.clone());
        let st = &mut self.stability_stats;
        st.calls += 1;
        st.certain += usize::from(sp.certainty == crate::solve::eigs::Certainty::Certain);
        st.dense += usize::from(sp.stats.dense);
        st.solves += sp.stats.solves;
        st.gmres_iterations += sp.stats.gmres_iterations;
        st.factorizations += sp.stats.factorizations;
        st.mobility_applications += sp.stats.mobility_applications + 1;
        // the verdict's count; `None` (printed `?`) where no unstable one was found and the
        // count is not certain
        let v = Verdict::of_spectrum(&sp);
        let u = if v.verdict == Label::Unknown { None } else { Some(v.unstable) };
        Ok((sp.eigs, u))
    }

    fn size(&self, x: &[f64]) -> f64 {
        extent(nodes(x), self.prep.axis)
    }

    fn size_name(&self) -> String {
        "l".into()
    }

    fn size_limit_name(&self) -> String {
        "stop.max_stretch * l_rest".into()
    }

    fn applications(&self) -> usize {
        self.applications
    }
}

impl TwoParamProblem for SheetProblem {
    fn param2_name(&self) -> String {
        self.axis2.map_or_else(String::new, |a| a.key().to_string())
    }

    fn param2(&self) -> f64 {
        self.axis2.map_or(f64::NAN, |a| super::steady::get_param(&self.prep.scene, a))
    }

    fn set_param2(&mut self, v: f64) -> Result<(), SimError> {
        let a = self.axis2.ok_or(crate::model::param::ParamError::NoSecond)?;
        Ok(self.prep.set_param(a, v)?)
    }
}
