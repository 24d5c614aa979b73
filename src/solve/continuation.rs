//! Pseudo-arclength continuation of steady states in a scalar parameter, with fold location and
//! stability along the branch.
//!
//! # Method (Keller 1977; Doedel, AUTO; Kuznetsov, *Elements of Applied Bifurcation Theory*,
//! 10.2)
//! A branch point is `z = (x, lam, p)`: a shape `x` (mean-free displacements as in
//! [`super::newton`]; translations pinned exactly), the rotation drift `lam` where the flow has a
//! rotational symmetry, and the parameter `p`. With the tangent `tau` at the last point `z_k`
//! (`J tau_x + t tau_lam + G_p tau_p = 0`, unit length, oriented like the previous tangent),
//! the predictor is `z_k + ds tau` and the corrector is Newton on
//!
//! `P_c G(x; p) + lam t = 0`,  `t.(x - x_ref) = 0`,  `<tau, z - z_k> - ds = 0`,
//!
//! with the inner product `<a, b> = a_x.b_x / N + a_lam b_lam + a_p b_p` (an RMS displacement per
//! node against the parameter). Each Newton step is one bordered linear solve by GMRES with the
//! block-eliminated bordered preconditioner (the sparse local `P` of [`super::precond`] plus a
//! Schur complement for the borders). `G_p = dG/dp` is exact for `Ca` (`-M F / Ca`) and a
//! one-sided difference of the residual otherwise (relative step 1e-6).
//!
//! # Step control
//! A corrector that converges in at most 4 steps grows `ds` by 1.5 (up to `ds_max`); one that
//! fails halves it and retries (down to `ds_min`).
//!
//! # Folds
//! A fold (turning point) is where `tau_p` changes sign. It is located on the arclength from the
//! last point before the sign change by Illinois regula falsi on `tau_p(s)` (smooth and simple
//! through a fold): each trial point is corrected and its tangent's `tau_p` evaluated, until the
//! bracket in `p` is below `fold_tol` (1e-7 by default, so the fold parameter is known to better
//! than 1e-6), or after [`FOLD_TRIALS`] trials; the trial with the smallest `|tau_p|` is the
//! fold. It replaced bisection, which needed about 25 trials per fold on the paper's S-curve
//! (validation/newton/README.md, "Coarse correction and fold location").
//!
//! # Stability
//! With `eigs > 0`, the rightmost eigenvalues ([`super::eigs`]) are computed at every point and
//! `unstable` is the count of the stability verdict [`super::eigs::Verdict`], the same as
//! `lamina steady --eigs` prints: those with positive real part that deform the sheet (the
//! disc's near-neutral material-rotation mode, a rotation of the material under an unchanged
//! shape, is left out and reported apart; it made spurious branch-point candidates). A change of `unstable` without a fold between
//! two points is reported as a branch point candidate (a symmetry-breaking pitchfork on the
//! paper's mirror-symmetric meshes), with the bracket in `p`. In a step that holds a fold, where
//! exactly one real eigenvalue crosses zero at the fold itself, every other real crossing is a
//! candidate too ([`crossings_besides_fold`]: the fold's crossing is the one whose eigenvectors
//! overlap the fold's null vector, its tangent there).
//!
//! # Branch points and branch switching (Keller 1977; Doedel, Keller & Kernevez 1991, II.4;
//! Kuznetsov 10.2.2)
//! At a simple branch point a real eigenvalue `mu` of `J_c` crosses zero while `tau_p` keeps
//! its sign. It is located by the Illinois variant of regula falsi on the arclength: from the
//! point before the crossing, each trial is one corrector and one eigenvalue solve, and the
//! critical eigenvalue is followed by eigenvector overlap ([`sign_change`]). It stops when
//! `|mu|` is below `1e-3` of its values at the bracket's ends, the `p` bracket is below
//! `fold_tol`, or after 8 trials. The new branch leaves the branch point along the critical
//! eigenvector `phi` (the kernel of `J_c` there, which for a pitchfork on a mirror-symmetric
//! mesh is antisymmetric): the corrector is run from `z_b` with the tangent `(phi, 0, 0)` and
//! arclength `eps` (the first step `--ds`), so the constraint `<phi, x - x_b> = eps` excludes the
//! old branch, whose states have no `phi` component to first order. The parameter is free: on a
//! pitchfork `p - p_b = O(eps^2)`. The new branch is then followed like the first.

use super::eigs::{project_mean_free, rightmost_eigenvalues, Eig, EigOptions, Label, Verdict};

use super::jacobian::{JvpScratch, LinPoint};
use super::krylov::{dot, gmres, gmres_linear, GmresOpts, LinOp, Precond};
use super::newton::{pinning_shift, residual, shift, Phase};
use super::precond::SparseLuPrecond;
use crate::model::system::SimError;
use crate::run::steady::Prepared;
use crate::Vec3;

/// Relative GMRES tolerance of the tangent's bordered solve. A one-sided difference in the
/// Jacobian products (`~1e-8` relative, [`super::jacobian`]) cannot reach it: GMRES stagnated to
/// its 800-iteration cap at nearly every point of the `c = 2e-5` S-curve (46440 mobility
/// applications on 10 rings, 53567 on the paper mesh). So the tangent's products sum the
/// geometric term exactly where the mobility is the direct sum ([`Continuation::tangent`]:
/// linear to round-off: 3170 and 4280 applications, for the same folds to 8 digits;
/// validation/newton/README.md, "Exact tangents"); with the FMM the one-sided difference stays
/// and GMRES ends on stagnation ([`super::krylov::STALL_RATIO`]).
pub const TANGENT_RTOL: f64 = 1e-10;

/// Trials of the fold location at most (module docs, "Folds").
pub const FOLD_TRIALS: usize = 40;

/// Continuation settings.
#[derive(Clone, Debug)]
pub struct ContOptions {
    pub param: String,
    pub from: f64,
    pub to: f64,
    pub ds: f64,
    pub ds_min: f64,
    pub ds_max: f64,
    pub max_points: usize,
    /// Corrector tolerance on `|P_c G| / |v_inf|`.
    pub tol: f64,
    pub max_newton: usize,
    /// Rightmost eigenvalues per point (0: none).
    pub eigs: usize,
    pub fold_tol: f64,
    pub max_stretch: f64,
    /// In-plane eigenvalues only ([`EigOptions::in_plane`]; flat branches only).
    pub eigs_in_plane: bool,
}

impl Default for ContOptions {
    fn default() -> Self {
        ContOptions {
            param: "ca".into(),
            from: 0.2,
            to: 0.4,
            ds: 0.01,
            ds_min: 1e-6,
            ds_max: 0.2,
            max_points: 300,
            tol: 1e-9,
            max_newton: 8,
            eigs: 3,
            fold_tol: 1e-7,
            max_stretch: 20.0,
            eigs_in_plane: false,
        }
    }
}

/// A point of the branch (a continuation state).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct State {
    pub x: Vec<Vec3>,
    pub lam: f64,
    pub p: f64,
}

/// A tangent, same layout as [`State`] (the x part is a displacement).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Tangent {
    pub x: Vec<f64>,
    pub lam: f64,
    pub p: f64,
}

/// One computed point.
#[derive(Clone, Debug)]
pub struct Point {
    pub state: State,
    pub tangent: Tangent,
    pub residual: f64,
    pub newton: usize,
    pub gmres: usize,
    pub eigs: Vec<Eig>,
    pub unstable: Option<usize>,
    pub ds: f64,
    /// This point is a located fold.
    pub fold: bool,
    /// The branch it lies on (0: the first; 1, 2, ...: switched onto at branch points).
    pub branch: usize,
    /// This point is a located branch point.
    pub branch_point: bool,
}

/// A special point.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Special {
    pub param: f64,
    pub l: f64,
    pub kind: String,
    /// Parameter bracket (for branch-point candidates).
    pub bracket: [f64; 2],
    /// The branch it lies on (0: the first).
    #[serde(default)]
    pub branch: usize,
    /// A located branch point: the critical eigenvalue there (near 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eigenvalue: Option<f64>,
    /// A located branch point: the branch switched onto from it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub switched_to: Option<usize>,
    /// Mobility applications its location took (folds, located branch points).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mobility_applications: Option<usize>,
}

/// A branch point located on a branch ([`Continuation::locate_branch_point`]).
#[derive(Clone, Debug)]
pub struct BranchPoint {
    pub state: State,
    pub tangent: Tangent,
    /// The critical eigenpair (its eigenvalue is the one that changed sign).
    pub eig: Eig,
    /// All eigenvalues computed there.
    pub eigs: Vec<Eig>,
    pub residual: f64,
    /// Secant steps taken (each one corrector and one eigenvalue solve).
    pub iterations: usize,
}

/// The real, deforming eigenvalue that changed sign between two points' spectra `ea` and `eb`,
/// as indices `(i, j)`: the pair of real eigenvalues of opposite signs whose eigenvectors overlap
/// most (`|cos| >= 0.5`). Neutral modes and the material rotation are left out, as in
/// [`super::eigs::unstable_deforming_count`].
pub fn sign_change(ea: &[Eig], eb: &[Eig]) -> Option<(usize, usize)> {
    sign_changes(ea, eb).first().copied()
}

/// Every real, deforming eigenvalue that changed sign between `ea` and `eb`, as disjoint index
/// pairs `(i, j)`, best overlap first: the pairs of [`sign_change`]'s kind, matched greedily by
/// overlap so that each eigenvalue is used once. More than one when several eigenvalues cross
/// in the same interval (two branch points between two continuation points).
pub fn sign_changes(ea: &[Eig], eb: &[Eig]) -> Vec<(usize, usize)> {
    let real = |e: &Eig| e.im.abs() <= 1e-6 * e.re.abs().max(1e-3) && !e.neutral && !e.is_rotation_mode();
    let mut cand: Vec<(usize, usize, f64)> = Vec::new();
    for (i, a) in ea.iter().enumerate() {
        for (j, b) in eb.iter().enumerate() {
            if !(real(a) && real(b)) || a.re * b.re >= 0.0 || a.vector.len() != b.vector.len() {
                continue;
            }
            let c = dot(&a.vector, &b.vector).abs();
            if c >= 0.5 {
                cand.push((i, j, c));
            }
        }
    }
    // best overlap first; ties by index, so the order is deterministic
    cand.sort_by(|x, y| y.2.partial_cmp(&x.2).unwrap_or(std::cmp::Ordering::Equal).then((x.0, x.1).cmp(&(y.0, y.1))));
    let (mut used_a, mut used_b) = (vec![false; ea.len()], vec![false; eb.len()]);
    let mut out = Vec::new();
    for (i, j, _) in cand {
        if !used_a[i] && !used_b[j] {
            used_a[i] = true;
            used_b[j] = true;
            out.push((i, j));
        }
    }
    out
}

/// The crossings of [`sign_changes`] between `ea` and `eb` less the one a fold between them
/// accounts for: at a fold exactly one real eigenvalue passes through zero, its eigenvector the
/// fold's null vector `null` (the tangent's shape part there). The pair whose eigenvectors
/// overlap `null` most (normalized, the mean of both ends) is dropped if that overlap is at least
/// [`FOLD_MODE_OVERLAP`]; the rest are branch-point crossings in the same step as the fold.
///
/// The threshold matters when the fold's own eigenvalue is not among those computed (`--eigs`
/// too small for it to be one of the rightmost): the only crossing seen is then a branch point's,
/// and dropping the best-overlapping pair unconditionally dropped it. A symmetry-breaking mode
/// is orthogonal to the symmetric fold mode (overlap at round-off), a fold mode's ends overlap
/// the null vector by far more than the threshold. (Found by reading the logic after the
/// paper-mesh rectangle at c = 3e-5 with 2 eigenvalues missed a branch point in its fold step,
/// validation/rectangle-bifurcation. Rerun with this rule that case is unchanged, 1 candidate:
/// there the crossing is presumably lost earlier, its two ends' eigenvectors not matched; `--eigs 3`
/// finds it.)
pub fn crossings_besides_fold(ea: &[Eig], eb: &[Eig], null: &[f64]) -> Vec<(usize, usize)> {
    let mut pairs = sign_changes(ea, eb);
    let nn = dot(null, null).sqrt();
    let overlap = |v: &[f64]| {
        if v.len() != null.len() || nn == 0.0 {
            return 0.0;
        }
        let vn = dot(v, v).sqrt();
        if vn == 0.0 {
            0.0
        } else {
            dot(v, null).abs() / (vn * nn)
        }
    };
    let best = pairs
        .iter()
        .enumerate()
        .map(|(q, &(i, j))| (q, 0.5 * (overlap(&ea[i].vector) + overlap(&eb[j].vector))))
        .max_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal).then(b.0.cmp(&a.0)));
    if let Some((q, o)) = best {
        if o >= FOLD_MODE_OVERLAP {
            pairs.remove(q);
        }
    }
    pairs
}

/// Least overlap (normalized, mean of the step's two ends) with the fold's null vector for a
/// crossing to count as the fold's own in [`crossings_besides_fold`].
pub const FOLD_MODE_OVERLAP: f64 = 0.3;

/// The eigenpair of `es` whose vector overlaps `v` most.
fn best_match<'e>(es: &'e [Eig], v: &[f64]) -> Option<(&'e Eig, f64)> {
    es.iter()
        .filter(|e| e.vector.len() == v.len())
        .map(|e| (e, dot(&e.vector, v).abs()))
        .max_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal))
}

/// The bordered Newton operator `[[-P_c J, -t, -P_c G_p], [t^T, 0, 0], [tau_x^T/N, tau_lam, tau_p]]`.
struct ContOp<'a> {
    prep: &'a mut Prepared,
    lp: &'a LinPoint,
    t: Option<&'a [f64]>,
    gp: &'a [f64],
    tau: &'a Tangent,
    scratch: JvpScratch,
    w: Vec<Vec3>,
    jw: Vec<Vec3>,
    apps: usize,
}

fn n_border(t: Option<&[f64]>) -> usize {
    1 + usize::from(t.is_some())
}

impl LinOp for ContOp<'_> {
    fn dim(&self) -> usize {
        3 * self.lp.x.len() + n_border(self.t)
    }
    fn apply(&mut self, z: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        let n = self.lp.x.len();
        let n3 = 3 * n;
        self.w.as_flattened_mut().copy_from_slice(&z[..n3]);
        project_mean_free(self.w.as_flattened_mut());
        self.prep.sys.jvp(self.lp, &self.w, &mut self.jw, &mut self.scratch)?;
        self.apps += self.scratch.mobility_applications();
        let jw = self.jw.as_flattened();
        let (ilam, ip) = match self.t {
            Some(_) => (Some(n3), n3 + 1),
            None => (None, n3),
        };
        let dp = z[ip];
        for i in 0..n3 {
            y[i] = -jw[i] - self.gp[i] * dp;
        }
        if let (Some(t), Some(il)) = (self.t, ilam) {
            for i in 0..n3 {
                y[i] -= t[i] * z[il];
            }
            y[il] = dot(t, &self.w.as_flattened()[..n3]);
        }
        project_mean_free(&mut y[..n3]);
        let wf = self.w.as_flattened();
        let mut s = dot(&self.tau.x, wf) / n as f64 + self.tau.p * dp;
        if let Some(il) = ilam {
            s += self.tau.lam * z[il];
        }
        y[ip] = s;
        Ok(())
    }
}

/// Block elimination of `[[P, B], [C, D]]` with `k` borders: `Z = P^-1 B`, `S = D - C Z`,
/// `mu = S^-1 (s - C P^-1 r)`, `z = P^-1 r - Z mu`.
struct BorderPc {
    p: SparseLuPrecond,
    z: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    sinv: Vec<Vec<f64>>,
}

impl BorderPc {
    fn new(mut p: SparseLuPrecond, b: Vec<Vec<f64>>, c: Vec<Vec<f64>>, d: Vec<Vec<f64>>) -> BorderPc {
        let k = b.len();
        let z: Vec<Vec<f64>> = b
            .into_iter()
            .map(|mut col| {
                project_mean_free(&mut col);
                p.solve_in_place(&mut col);
                project_mean_free(&mut col);
                col
            })
            .collect();
        let mut s = vec![vec![0.0; k]; k];
        for i in 0..k {
            for j in 0..k {
                s[i][j] = d[i][j] - dot(&c[i], &z[j]);
            }
        }
        BorderPc { p, z, c, sinv: invert_small(&s) }
    }
}

/// Inverse of a 1x1 or 2x2 matrix (zero where singular).
fn invert_small(s: &[Vec<f64>]) -> Vec<Vec<f64>> {
    match s.len() {
        1 => vec![vec![if s[0][0] != 0.0 { 1.0 / s[0][0] } else { 0.0 }]],
        2 => {
            let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
            if det == 0.0 {
                return vec![vec![0.0; 2]; 2];
            }
            vec![vec![s[1][1] / det, -s[0][1] / det], vec![-s[1][0] / det, s[0][0] / det]]
        }
        _ => unreachable!("at most two borders"),
    }
}

impl Precond for BorderPc {
    fn apply(&mut self, r: &[f64], out: &mut [f64]) {
        let n3 = self.p.dim();
        let k = self.z.len();
        out[..n3].copy_from_slice(&r[..n3]);
        project_mean_free(&mut out[..n3]);
        self.p.solve_in_place(&mut out[..n3]);
        project_mean_free(&mut out[..n3]);
        let rhs: Vec<f64> = (0..k).map(|i| r[n3 + i] - dot(&self.c[i], &out[..n3])).collect();
        let mu: Vec<f64> = (0..k).map(|i| (0..k).map(|j| self.sinv[i][j] * rhs[j]).sum()).collect();
        for j in 0..k {
            for q in 0..n3 {
                out[q] -= self.z[j][q] * mu[j];
            }
            out[n3 + j] = mu[j];
        }
    }
}

/// The continuation driver: owns the problem and the phase data.
pub struct Continuation<'a> {
    pub prep: &'a mut Prepared,
    pub opts: ContOptions,
    t: Option<Vec<f64>>,
    x_ref: Vec<Vec3>,
    pub mobility_applications: usize,
    /// The last bordered solve's preconditioner, refactorized on its kept pattern and symbolic
    /// LU for the next ([`SparseLuPrecond::refactor`]: the pattern depends on the mesh only).
    pc_kept: Option<SparseLuPrecond>,
    /// The last eigenvalue solve's invariant subspace, the next one's warm start
    /// ([`EigOptions::warm`]).
    eig_warm: Option<std::sync::Arc<Vec<Vec<f64>>>>,
}

/// The weighted inner product of two tangents.
fn tdot(a: &Tangent, b: &Tangent, n: usize) -> f64 {
    dot(&a.x, &b.x) / n as f64 + a.lam * b.lam + a.p * b.p
}

impl<'a> Continuation<'a> {
    pub fn new(prep: &'a mut Prepared, opts: ContOptions, x_ref: &[Vec3]) -> Continuation<'a> {
        let t = prep.phase.border(x_ref);
        Continuation { prep, opts, t, x_ref: x_ref.to_vec(), mobility_applications: 0, pc_kept: None, eig_warm: None }
    }

    /// Move the rotation phase condition's section to `x`: `t = ` the generator at `x`, and
    /// `t.(x' - x) = 0`. Each tangent and each corrector uses the section through its own base
    /// point. A section kept at the first point loses transversality far along a branch: the
    /// bordered system `[J, t; t^T, 0]` is singular where `t` meets the left null vector of
    /// `J` at right angles, and on the biaxial Yeoh disc (c = 2e-5) the corrector failed for
    /// every step above 1e-5 at Ca = 0.3035, l = 10.25, where a continuation started afresh (a
    /// section there) went on at full steps (validation/biaxial-bistability, "Phase diagram").
    fn set_reference(&mut self, x: &[Vec3]) {
        if self.t.is_some() {
            self.t = self.prep.phase.border(x);
            self.x_ref = x.to_vec();
        }
    }

    fn set_p(&mut self, p: f64) -> Result<(), SimError> {
        self.prep.set_param(&self.opts.param, p).map_err(|m| SimError::Mesh(crate::model::mesh::MeshError::Invalid(m)))
    }

    /// `P_c dG/dp` at `(x, p)` (flat), given the residual there.
    fn dgdp(&mut self, x: &[Vec3], p: f64, lp: &LinPoint) -> Result<Vec<f64>, SimError> {
        let mut gp: Vec<f64> = if self.opts.param == "ca" {
            lp.u.as_flattened().iter().map(|u| -u / p).collect()
        } else {
            let scale = match self.opts.param.as_str() {
                "c" | "kb" => 1e-4,
                _ => 1.0,
            };
            let h = 1e-6 * p.abs().max(scale);
            self.set_p(p + h)?;
            let l2 = self.prep.sys.linearize(x);
            self.set_p(p)?;
            let l2 = l2?;
            self.mobility_applications += 1;
            l2.g.as_flattened().iter().zip(lp.g.as_flattened()).map(|(a, b)| (a - b) / h).collect()
        };
        project_mean_free(&mut gp);
        Ok(gp)
    }

    /// Solve the bordered system at `z` with the given last row (`tau`) and right-hand side.
    #[allow(clippy::too_many_arguments)]
    fn bordered_solve(
        &mut self,
        lp: &LinPoint,
        gp: &[f64],
        tau: &Tangent,
        rhs: &[f64],
        rtol: f64,
        scratch: JvpScratch,
    ) -> Result<(Vec<f64>, usize), SimError> {
        let n = lp.x.len();
        let n3 = 3 * n;
        let t = self.t.clone();
        let m0 = self.prep.m0;
        let pc = match self.pc_kept.take() {
            Some(mut pc) => pc.refactor(&self.prep.sys, &lp.x, m0, 0.0).map(|_| pc),
            None => SparseLuPrecond::new(&self.prep.sys, &lp.x, m0, 0.0).map(|pc| {
                let coarse = self.prep.coarse.clone();
                pc.with_coarse(coarse.as_ref(), &self.prep.sys, &lp.x, 0.0, true)
            }),
        }
        .map_err(|e| SimError::Mesh(crate::model::mesh::MeshError::Invalid(e.to_string())))?;
        // borders: columns B, rows C, corner D (P ~ -J: the preconditioner is -(L + m0/Ca K))
        let mut b = Vec::new();
        let mut c = Vec::new();
        let k = n_border(t.as_deref());
        let mut d = vec![vec![0.0; k]; k];
        if let Some(t) = &t {
            b.push(t.iter().map(|v| -v).collect::<Vec<f64>>());
            c.push(t.clone());
        }
        b.push(gp.iter().map(|v| -v).collect());
        c.push(tau.x.iter().map(|v| v / n as f64).collect());
        if t.is_some() {
            d[1][0] = tau.lam;
            d[1][1] = tau.p;
        } else {
            d[0][0] = tau.p;
        }
        let mut bp = BorderPc::new(pc, b, c, d);
        let mut zsol = vec![0.0; n3 + k];
        let prep: &mut Prepared = self.prep;
        let mut op = ContOp {
            prep,
            lp,
            t: t.as_deref(),
            gp,
            tau,
            scratch,
            w: vec![[0.0; 3]; n],
            jw: vec![[0.0; 3]; n],
            apps: 0,
        };
        let gopts = GmresOpts { restart: 80, max_iter: 800, rtol, atol: 0.0 };
        let st = if op.scratch.exact.is_some() {
            gmres_linear(&mut op, &mut bp, rhs, &mut zsol, &gopts)
        } else {
            gmres(&mut op, &mut bp, rhs, &mut zsol, &gopts)
        };
        self.mobility_applications += op.apps;
        self.pc_kept = Some(bp.p);
        Ok((zsol, st?.iters))
    }

    /// The Jacobian products of the tangent's solve: the geometric term summed exactly where the
    /// mobility is the direct sum (then the product is linear to round-off and GMRES reaches
    /// [`TANGENT_RTOL`]), the one-sided difference otherwise (GMRES then stops on stagnation).
    fn tangent_scratch(&self, n: usize) -> JvpScratch {
        match self.prep.sys.mobility.direct_kernel(n) {
            Some(k) => JvpScratch::exact(k),
            None => JvpScratch::default(),
        }
    }

    /// The unit tangent at a solution, oriented along `prev` (or with `tau_p` of sign `dir`).
    pub fn tangent(&mut self, s: &State, prev: Option<&Tangent>, dir: f64) -> Result<(Tangent, usize), SimError> {
        self.set_reference(&s.x);
        self.set_p(s.p)?;
        let lp = self.prep.sys.linearize(&s.x)?;
        self.mobility_applications += 1;
        let gp = self.dgdp(&s.x, s.p, &lp)?;
        let n = s.x.len();
        let n3 = 3 * n;
        let k = n_border(self.t.as_deref());
        // last row: the previous tangent, or (0, 0, 1)
        let row = match prev {
            Some(t) => t.clone(),
            None => Tangent { x: vec![0.0; n3], lam: 0.0, p: 1.0 },
        };
        let mut rhs = vec![0.0; n3 + k];
        rhs[n3 + k - 1] = 1.0;
        let scratch = self.tangent_scratch(n);
        let (z, it) = self.bordered_solve(&lp, &gp, &row, &rhs, TANGENT_RTOL, scratch)?;
        let mut tx = z[..n3].to_vec();
        project_mean_free(&mut tx);
        let lam = if k == 2 { z[n3] } else { 0.0 };
        let mut tau = Tangent { x: tx, lam, p: z[n3 + k - 1] };
        let nn = tdot(&tau, &tau, n).sqrt();
        let mut sgn = 1.0 / nn;
        match prev {
            Some(pv) if tdot(&tau, pv, n) < 0.0 => sgn = -sgn,
            None if tau.p * dir < 0.0 => sgn = -sgn,
            _ => {}
        }
        tau.x.iter_mut().for_each(|v| *v *= sgn);
        tau.lam *= sgn;
        tau.p *= sgn;
        Ok((tau, it))
    }

    /// Correct the prediction `z_k + ds tau` onto the branch. `Ok(None)`: no convergence.
    pub fn correct(
        &mut self,
        zk: &State,
        tau: &Tangent,
        ds: f64,
    ) -> Result<Option<(State, f64, usize, usize)>, SimError> {
        self.set_reference(&zk.x);
        let n = zk.x.len();
        let n3 = 3 * n;
        let k = n_border(self.t.as_deref());
        let mut s = State {
            x: zk.x.iter().enumerate().map(|(i, q)| std::array::from_fn(|c| q[c] + ds * tau.x[3 * i + c])).collect(),
            lam: zk.lam + ds * tau.lam,
            p: zk.p + ds * tau.p,
        };
        let mut gm_total = 0;
        for it in 0..=self.opts.max_newton {
            if !(s.p.is_finite()) || self.set_p(s.p).is_err() {
                return Ok(None);
            }
            let t = self.t.clone();
            let res = match residual(&mut self.prep.sys, &s.x, s.lam, t.as_deref(), &self.x_ref) {
                Ok(r) => r,
                Err(e) if e.is_recoverable() => return Ok(None),
                Err(e) => return Err(e),
            };
            self.mobility_applications += 1;
            // arclength residual
            let dxs: Vec<f64> = (0..n3).map(|i| s.x[i / 3][i % 3] - zk.x[i / 3][i % 3]).collect();
            let mut dxm = dxs.clone();
            project_mean_free(&mut dxm);
            let arc = dot(&tau.x, &dxm) / n as f64 + tau.lam * (s.lam - zk.lam) + tau.p * (s.p - zk.p) - ds;
            let conv = res.rel <= self.opts.tol && arc.abs() <= 1e-10 * ds.abs().max(1e-12);
            if conv {
                // pin the translation exactly
                let (c, _) = pinning_shift(&self.prep.flow, res.mean);
                shift(&mut s.x, c);
                return Ok(Some((s, res.rel, it, gm_total)));
            }
            if it == self.opts.max_newton || !res.rel.is_finite() {
                return Ok(None);
            }
            let gp = self.dgdp(&s.x, s.p, &res.lp)?;
            let mut rhs = res.r.clone();
            rhs.push(-arc);
            let eta = (0.01 * res.rel.sqrt()).clamp(1e-9, 1e-3);
            // the corrector's inexact solves keep the cheaper one-sided product (the exact geometric
            // sum costs more than a direct-sum application: 10-ring S-curve 12.3 s against 8.8 s)
            let (z, gi) = self.bordered_solve(&res.lp, &gp, tau, &rhs, eta, JvpScratch::default())?;
            gm_total += gi;
            for i in 0..n {
                for c in 0..3 {
                    s.x[i][c] += z[3 * i + c];
                }
            }
            if k == 2 {
                s.lam += z[n3];
            }
            s.p += z[n3 + k - 1];
            // keep the sheet at the stagnation point
            let (c, _) = pinning_shift(&self.prep.flow, res.mean);
            shift(&mut s.x, c);
        }
        Ok(None)
    }

    /// Eigenvalues at a point (every one right of the threshold, [`rightmost_eigenvalues`],
    /// warm-started from the previous call's invariant subspace) and the verdict's unstable
    /// count: `None` without eigenvalues, or where none unstable was found but the count is not
    /// certain ([`Label::Unknown`]).
    pub fn stability(&mut self, s: &State) -> Result<(Vec<Eig>, Option<usize>), SimError> {
        if self.opts.eigs == 0 {
            return Ok((Vec::new(), None));
        }
        self.set_p(s.p)?;
        let lp = self.prep.sys.linearize(&s.x)?;
        let g = self.prep.phase.generator(&s.x);
        let eo = EigOptions {
            count: self.opts.eigs,
            m0: self.prep.m0,
            material_rotation: self.prep.material_rotation_generator(&s.x),
            in_plane: self.opts.eigs_in_plane,
            coarse: self.prep.coarse.clone(),
            warm: self.eig_warm.clone(),
            ..Default::default()
        };
        let sp = rightmost_eigenvalues(&mut self.prep.sys, &lp, g.as_deref(), &eo)?;
        self.mobility_applications += sp.stats.mobility_applications + 1;
        self.eig_warm = Some(sp.subspace.clone());
        // the verdict's count; `None` (printed `?`) where no unstable one was found and the
        // count is not certain
        let v = Verdict::of_spectrum(&sp);
        let u = if v.verdict == Label::Unknown { None } else { Some(v.unstable) };
        Ok((sp.eigs, u))
    }

    /// Locate a fold between `a` (with tangent `ta`, `tau_p` of one sign) and `b`, the point at
    /// arclength `ds` from it (tangent `tb`, opposite sign), by Illinois regula falsi on the
    /// arclength (module docs).
    pub fn locate_fold(
        &mut self,
        a: &State,
        ta: &Tangent,
        ds: f64,
        b: &State,
        tb: &Tangent,
    ) -> Result<Option<(State, Tangent)>, SimError> {
        let (mut s_lo, mut f_lo, mut p_lo) = (0.0, ta.p, a.p);
        let (mut s_hi, mut f_hi, mut p_hi) = (ds, tb.p, b.p);
        let mut best: Option<(State, Tangent)> = None;
        let mut side = 0i32;
        // each trial is predicted from the bracket's lower end (the nearest solution on the
        // near side of the fold), so its corrector starts close
        let mut base: (State, Tangent) = (a.clone(), ta.clone());
        for _ in 0..FOLD_TRIALS {
            let sm = (s_lo * f_hi - s_hi * f_lo) / (f_hi - f_lo);
            let sm = if sm.is_finite() && sm > s_lo && sm < s_hi { sm } else { 0.5 * (s_lo + s_hi) };
            let Some((s, _, _, _)) = self.correct(&base.0, &base.1, sm - s_lo)? else { break };
            let (t, _) = self.tangent(&s, Some(ta), 0.0)?;
            let f = t.p;
            let p_now = s.p;
            let lower = f * f_lo > 0.0;
            if lower {
                base = (s.clone(), t.clone());
            }
            let better = best.as_ref().map(|(_, bt)| f.abs() < bt.p.abs()).unwrap_or(true);
            if better {
                best = Some((s, t));
            }
            // Illinois: halve the retained end's value when the same end is kept twice
            if lower {
                (s_lo, f_lo, p_lo) = (sm, f, p_now);
                if side == -1 {
                    f_hi *= 0.5;
                }
                side = -1;
            } else {
                (s_hi, f_hi, p_hi) = (sm, f, p_now);
                if side == 1 {
                    f_lo *= 0.5;
                }
                side = 1;
            }
            if (p_hi - p_lo).abs() < self.opts.fold_tol || (s_hi - s_lo) < 1e-12 || f == 0.0 {
                break;
            }
        }
        Ok(best)
    }

    /// Locate the branch point between `a` (tangent `ta`, eigenvalues `ea`) and the point at
    /// arclength `ds` from it (eigenvalues `eb`), where the eigenpair `(ia, jb)` of
    /// [`sign_change`] crossed zero. `Ok(None)`: a corrector failed, or the eigenvalue followed
    /// by overlap no longer exists (a spurious candidate).
    pub fn locate_branch_point(
        &mut self,
        a: &State,
        ta: &Tangent,
        ds: f64,
        ea: &Eig,
        eb: &Eig,
    ) -> Result<Option<BranchPoint>, SimError> {
        if self.opts.eigs == 0 {
            return Ok(None);
        }
        let (mut s_lo, mut f_lo) = (0.0, ea.re);
        let (mut s_hi, mut f_hi) = (ds, eb.re);
        let (mut p_lo, mut p_hi) = (a.p, f64::NAN);
        let scale = ea.re.abs().min(eb.re.abs()).max(1e-12);
        let mut phi = ea.vector.clone();
        let mut best: Option<BranchPoint> = None;
        let mut side = 0i32;
        for it in 1..=8 {
            let sm = (s_lo * f_hi - s_hi * f_lo) / (f_hi - f_lo);
            let sm = if sm.is_finite() && sm > s_lo && sm < s_hi { sm } else { 0.5 * (s_lo + s_hi) };
            let Some((s, res, _, _)) = self.correct(a, ta, sm)? else { return Ok(best) };
            let (t, _) = self.tangent(&s, Some(ta), 0.0)?;
            let (es, _) = self.stability(&s)?;
            let Some((e, c)) = best_match(&es, &phi) else { return Ok(best) };
            if c < 0.5 || e.im.abs() > 1e-6 * e.re.abs().max(1e-3) {
                return Ok(best);
            }
            let (mu, v) = (e.re, e.vector.clone());
            let e = e.clone();
            let better = best.as_ref().map(|b| mu.abs() < b.eig.re.abs()).unwrap_or(true);
            let p_now = s.p;
            if better {
                best = Some(BranchPoint { state: s, tangent: t, eig: e, eigs: es, residual: res, iterations: it });
            }
            phi = v;
            // Illinois: halve the retained end's value when the same end is kept twice
            if mu * f_lo > 0.0 {
                s_lo = sm;
                f_lo = mu;
                p_lo = p_now;
                if side == -1 {
                    f_hi *= 0.5;
                }
                side = -1;
            } else {
                s_hi = sm;
                f_hi = mu;
                p_hi = p_now;
                if side == 1 {
                    f_lo *= 0.5;
                }
                side = 1;
            }
            if mu.abs() <= 1e-3 * scale || (p_hi - p_lo).abs() < self.opts.fold_tol {
                break;
            }
        }
        Ok(best)
    }

    /// Step off the branch point `bp` onto the branch that leaves it along the critical
    /// eigenvector: the corrector from `bp` with the tangent `(phi, 0, 0)` and arclength `eps`
    /// (halved up to three times if it fails). Returns the first point of the new branch, its
    /// tangent (oriented away from `bp`), the residual, and the Newton and GMRES counts.
    #[allow(clippy::type_complexity)]
    pub fn switch_branch(
        &mut self,
        bp: &BranchPoint,
        eps: f64,
    ) -> Result<Option<(State, Tangent, f64, usize, usize)>, SimError> {
        let n = bp.state.x.len();
        let mut phi = bp.eig.vector.clone();
        project_mean_free(&mut phi);
        let nphi = (dot(&phi, &phi) / n as f64).sqrt();
        if nphi.is_nan() || nphi <= 0.0 {
            return Ok(None);
        }
        phi.iter_mut().for_each(|v| *v /= nphi);
        let tb = Tangent { x: phi, lam: 0.0, p: 0.0 };
        let mut e = eps;
        for _ in 0..4 {
            if let Some((s, res, nit, gm)) = self.correct(&bp.state, &tb, e)? {
                let (t, _) = self.tangent(&s, Some(&tb), 0.0)?;
                return Ok(Some((s, t, res, nit, gm)));
            }
            e *= 0.5;
        }
        Ok(None)
    }
}

/// The number of nodes' mean-free displacement, for callers.
pub fn phase_for(prep: &Prepared) -> Phase {
    prep.phase
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eig(re: f64, v: [f64; 3]) -> Eig {
        Eig {
            re,
            im: 0.0,
            residual: 0.0,
            ritz_residual: 0.0,
            neutral: false,
            converged: true,
            out_of_plane: 0.0,
            material_rotation: 0.0,
            vector: v.to_vec(),
            vector_im: Vec::new(),
        }
    }

    /// Two eigenvalues crossing in one interval give two disjoint pairs, matched by their
    /// eigenvectors (not by position in the list); one that keeps its sign, a complex pair and
    /// the material rotation give none.
    #[test]
    fn a_crossing_besides_a_folds_own_is_kept() {
        // mode 0 is the fold's (its eigenvector is the fold tangent), mode 1 a pitchfork's
        let ea = [eig(-0.01, [1.0, 0.0, 0.0]), eig(-0.02, [0.0, 1.0, 0.0]), eig(-0.5, [0.0, 0.0, 1.0])];
        let eb = [eig(0.02, [0.0, 0.99, 0.14]), eig(0.01, [0.98, 0.2, 0.0]), eig(-0.4, [0.0, 0.0, 1.0])];
        let null = [0.9, 0.1, 0.0];
        assert_eq!(crossings_besides_fold(&ea, &eb, &null), vec![(1, 0)]);
        // the fold's crossing alone: nothing left
        let eb1 = [eb[1].clone(), eig(-0.03, [0.0, 1.0, 0.0]), eb[2].clone()];
        assert_eq!(sign_changes(&ea, &eb1).len(), 1);
        assert!(crossings_besides_fold(&ea, &eb1, &null).is_empty());
        // no crossing at all
        assert!(crossings_besides_fold(&ea, &ea, &null).is_empty());
        // the fold's eigenvalue not computed: the one crossing seen is orthogonal to the fold's
        // null vector, so it is a branch point's and is kept
        let (ea2, eb2) = ([ea[1].clone(), ea[2].clone()], [eb[0].clone(), eb[2].clone()]);
        assert_eq!(sign_changes(&ea2, &eb2), vec![(0, 0)]);
        assert_eq!(crossings_besides_fold(&ea2, &eb2, &[1.0, 0.0, 0.0]), vec![(0, 0)]);
    }

    #[test]
    fn sign_changes_finds_every_crossing_by_eigenvector() {
        let ea = [eig(-0.01, [1.0, 0.0, 0.0]), eig(-0.02, [0.0, 1.0, 0.0]), eig(-0.5, [0.0, 0.0, 1.0])];
        // in eb the two crossing modes come in the other order, slightly rotated
        let (c, s) = (0.995f64, 0.0998f64);
        let eb = [eig(0.03, [s, c, 0.0]), eig(0.01, [c, -s, 0.0]), eig(-0.4, [0.0, 0.0, 1.0])];
        assert_eq!(sign_changes(&ea, &eb), vec![(0, 1), (1, 0)]);
        assert_eq!(sign_change(&ea, &eb), Some((0, 1)));
        let mut rot = eb.clone();
        rot[1].material_rotation = 0.9;
        let mut cplx = eb.clone();
        cplx[0].im = 0.2;
        assert_eq!(sign_changes(&ea, &rot), vec![(1, 0)]);
        assert_eq!(sign_changes(&ea, &cplx), vec![(0, 1)]);
        assert!(sign_changes(&ea, &ea).is_empty());
    }
}
