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
//! paper's mirror-symmetric meshes), with the bracket in `p`, unless the Hopf crossings of the
//! interval account for it and no real eigenvalue changed sign (module docs, "Hopf points"). In a step that holds a fold, where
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
//!
//! # Hopf points (Kuznetsov 3.4 and 10.2.3; [`super::hopf`])
//! With eigenvalues (and [`ContOptions::hopf`], the default), the spectra of every two
//! consecutive points of a branch are compared by [`hopf_crossings`]: a complex pair
//! (`im > `[`IM_MIN`]) whose real part changed sign, matched by eigenvector overlap. Each crossing is
//! located on the arclength from the point before it ([`Continuation::locate_hopf_point`]): the
//! Illinois regula falsi of [`locate_hopf`] on `mu(s)`, the pair's real part at arclength `s`, each
//! evaluation one corrector and one eigenvalue solve, the pair followed from one trial to the next
//! as the complex pair nearest the linear interpolation of its values at the two ends (within
//! [`MATCH`] of its size). It stops when `|mu| <= 1e-8 max(1, |lambda|)` (the eigenvalues' own
//! accuracy, [`super::eigs::EigOptions::tol`]), the bracket is below `1e-9` of the step, or after
//! [`HOPF_TRIALS`] evaluations. Each is recorded in [`BranchSet::hopf`] ([`HopfRecord`]: the
//! parameter, frequency `omega`, the pair there and at the bracket's ends, the direction of the
//! crossing), located or, where a corrector failed or the pair was lost, with the secant estimate
//! (`located: false`). Hopf points are not rows of the branch (its states are in the records).
//!
//! # The library call (after BifurcationKit.jl's split: a problem, its options, an algorithm)
//! [`follow_branches`] takes a [`SteadyProblem`] (the sheet's is `crate::run::problem::SheetProblem`),
//! the [`ContOptions`] and an [`Observer`], and returns the [`BranchSet`]: every point with its
//! stability, the folds, the branch points and the switched branches. The observer sees each
//! accepted point as it is accepted ([`Observer::point`]), where the continuation stands after
//! it ([`Observer::progress`], what a resume needs: `lamina continue` writes its rows, frames,
//! checkpoint and resume state there) and can stop it after the current point
//! ([`Observer::stop`]). A stopped continuation goes on from its [`Progress`]
//! ([`Start::Resume`]).

use super::eigs::Eig;
use super::hopf::{hopf_crossings, locate_hopf, HopfCrossing, IM_MIN, MATCH};
use super::krylov::{dot, gmres, gmres_linear, GmresOpts};
use super::linop::{Bordered, BorderedPrecond, LinOp, Subspace};
use super::problem::SteadyProblem;
use crate::model::system::SimError;
use std::cell::RefCell;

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

/// Evaluations (corrector and eigenvalues) of a Hopf point's location at most (module docs,
/// "Hopf points").
pub const HOPF_TRIALS: usize = 12;

/// Continuation settings (the problem carries the parameter itself).
#[derive(Clone, Debug)]
pub struct ContOptions {
    /// Start value of the parameter (where the first steady state was found).
    pub from: f64,
    /// End value: a branch ends where the parameter leaves `[from, to]`.
    pub to: f64,
    /// First arclength step (also the step off a branch point onto a new branch).
    pub ds: f64,
    /// Smallest step the corrector halves down to before a branch is given up.
    pub ds_min: f64,
    /// Largest step.
    pub ds_max: f64,
    /// Points per branch, at most.
    pub max_points: usize,
    /// Corrector tolerance on the problem's relative residual ([`super::problem::Residual::rel`]).
    pub tol: f64,
    /// Newton steps per corrector, at most.
    pub max_newton: usize,
    /// Rightmost eigenvalues per point (0: none; then no branch points are found).
    pub eigs: usize,
    /// Fold and branch-point location: stop when the parameter bracket is below this.
    pub fold_tol: f64,
    /// A branch ends where [`SteadyProblem::size`] exceeds this.
    pub max_size: f64,
    /// Branches to follow at most: the first, and one more for each branch point switched at.
    pub branches: usize,
    /// Detect and locate Hopf points (with `eigs > 0`; module docs, "Hopf points").
    pub hopf: bool,
}

impl Default for ContOptions {
    fn default() -> Self {
        ContOptions {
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
            max_size: f64::INFINITY,
            branches: 1,
            hopf: true,
        }
    }
}

/// A point of the branch (a continuation state): the unknowns `x` (flat), the phase
/// condition's drift `lam` and the parameter `p`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct State {
    pub x: Vec<f64>,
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
    /// [`SteadyProblem::size`] there (the sheet's extent `l`).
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
    /// Operator applications its location took (folds, located branch points).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mobility_applications: Option<usize>,
}

/// A Hopf point found on a branch (module docs, "Hopf points").
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct HopfRecord {
    /// The parameter: where it was located, or the secant estimate (`located: false`).
    pub param: f64,
    /// [`SteadyProblem::size`] there (at the point after the crossing when not located).
    pub l: f64,
    /// The branch it lies on (0: the first).
    pub branch: usize,
    /// The index, among the points of the [`follow_branches`] call that found it
    /// ([`BranchSet::points`]), of the point after the crossing.
    pub point: usize,
    /// The parameters of the points before and after the crossing.
    pub bracket: [f64; 2],
    /// The frequency `omega` (the pair's imaginary part there, `> 0`).
    pub omega: f64,
    /// The pair's eigenvalue `[re, im]` there (`re` near 0 when located; the secant estimate
    /// `[0, omega]` otherwise).
    pub eigenvalue: [f64; 2],
    /// The pair at the points before and after the crossing.
    pub lambda_a: [f64; 2],
    pub lambda_b: [f64; 2],
    /// `+1`: the pair becomes unstable along the branch's direction; `-1`: it becomes stable.
    pub direction: i32,
    /// Located by [`Continuation::locate_hopf_point`] (else the secant estimate).
    pub located: bool,
    /// Evaluations (corrector and eigenvalues) of its location.
    pub evaluations: usize,
    /// Operator applications its location took.
    pub mobility_applications: usize,
    /// The located state (not serialized).
    #[serde(skip)]
    pub state: Option<State>,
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
    /// The unstable count there ([`SteadyProblem::stability`]).
    pub unstable: usize,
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

/// A real eigenvalue with eigenvector `vector` (no symmetry flags), for problems whose
/// stability is computed densely (the analytic test problems).
pub fn real_eig(re: f64, vector: Vec<f64>) -> Eig {
    Eig {
        re,
        im: 0.0,
        residual: 0.0,
        ritz_residual: 0.0,
        neutral: false,
        converged: true,
        out_of_plane: 0.0,
        material_rotation: 0.0,
        vector,
        vector_im: Vec::new(),
    }
}

/// `-J` at `lin` on the problem's subspace: the first block of the continuation's bordered
/// operator `[[-P J, -t, -P G_p], [t^T, 0, 0], [tau_x^T/d, tau_lam, tau_p]]`
/// (`d`: [`SteadyProblem::x_divisor`]; [`Continuation::bordered_solve`]).
struct NegJacobian<'a, P: SteadyProblem> {
    problem: RefCell<&'a mut P>,
    lin: &'a P::Lin,
}

impl<P: SteadyProblem> LinOp for NegJacobian<'_, P> {
    type Error = SimError;
    fn dim(&self) -> usize {
        self.problem.borrow().dim()
    }
    fn apply(&self, w: &[f64], y: &mut [f64]) -> Result<(), SimError> {
        self.problem.borrow_mut().jvp(self.lin, w, y)?;
        y.iter_mut().for_each(|v| *v = -*v);
        Ok(())
    }
}

impl<P: SteadyProblem> Subspace for NegJacobian<'_, P> {
    fn project(&self, v: &mut [f64]) {
        self.problem.borrow().project(v);
    }
}

fn n_border(t: Option<&[f64]>) -> usize {
    1 + usize::from(t.is_some())
}

/// The continuation algorithm on a problem: tangents, correctors, fold and branch-point
/// location, branch switching.
pub struct Continuation<'a, P: SteadyProblem> {
    pub problem: &'a mut P,
    pub opts: ContOptions,
    t: Option<Vec<f64>>,
    x_ref: Vec<f64>,
    /// The last bordered solve's preconditioner, refactorized on its kept pattern and symbolic
    /// LU for the next (the sheet: `SparseLuPrecond::refactor`, the pattern depends on the mesh
    /// only).
    pc_kept: Option<P::Pc>,
}

/// The weighted inner product of two tangents.
fn tdot(a: &Tangent, b: &Tangent, nd: f64) -> f64 {
    dot(&a.x, &b.x) / nd + a.lam * b.lam + a.p * b.p
}

impl<'a, P: SteadyProblem> Continuation<'a, P> {
    /// The algorithm on `problem`, with the phase condition's section through `x_ref`.
    pub fn new(problem: &'a mut P, opts: ContOptions, x_ref: &[f64]) -> Continuation<'a, P> {
        let t = problem.phase_border(x_ref);
        Continuation { problem, opts, t, x_ref: x_ref.to_vec(), pc_kept: None }
    }

    /// Operator applications so far ([`SteadyProblem::applications`]).
    pub fn applications(&self) -> usize {
        self.problem.applications()
    }

    /// Move the rotation phase condition's section to `x`: `t = ` the generator at `x`, and
    /// `t.(x' - x) = 0`. Each tangent and each corrector uses the section through its own base
    /// point. A section kept at the first point loses transversality far along a branch: the
    /// bordered system `[J, t; t^T, 0]` is singular where `t` meets the left null vector of
    /// `J` at right angles, and on the biaxial Yeoh disc (c = 2e-5) the corrector failed for
    /// every step above 1e-5 at Ca = 0.3035, l = 10.25, where a continuation started afresh (a
    /// section there) went on at full steps (validation/biaxial-bistability, "Phase diagram").
    fn set_reference(&mut self, x: &[f64]) {
        if self.t.is_some() {
            self.t = self.problem.phase_border(x);
            self.x_ref = x.to_vec();
        }
    }

    fn set_p(&mut self, p: f64) -> Result<(), SimError> {
        self.problem.set_param(p)
    }

    /// Solve the bordered system at `lin` with the given last row (`tau`) and right-hand side.
    #[allow(clippy::too_many_arguments)]
    fn bordered_solve(
        &mut self,
        lin: &P::Lin,
        gp: &[f64],
        tau: &Tangent,
        rhs: &[f64],
        rtol: f64,
        exact: bool,
    ) -> Result<(Vec<f64>, usize), SimError> {
        let n3 = self.problem.dim();
        let nd = self.problem.x_divisor();
        let t = self.t.clone();
        let pc = self.problem.preconditioner(lin, self.pc_kept.take())?;
        let k = n_border(t.as_deref());
        let linear = self.problem.begin_products(exact);
        // borders: the phase condition (column -t, row t), then the parameter (column -G_p, row
        // tau_x / d, corner tau_lam, tau_p); P ~ -J
        let mut op = Bordered::new(NegJacobian { problem: RefCell::new(&mut *self.problem), lin });
        let gp_col = gp.iter().map(|v| -v).collect();
        op = match &t {
            Some(t) => op.border(t.iter().map(|v| -v).collect(), t.clone(), 1.0, vec![0.0], vec![]).border(
                gp_col,
                tau.x.clone(),
                nd,
                vec![tau.lam, tau.p],
                vec![0.0],
            ),
            None => op.border(gp_col, tau.x.clone(), nd, vec![tau.p], vec![]),
        };
        let mut bp = BorderedPrecond::of(pc, &op);
        let mut zsol = vec![0.0; n3 + k];
        let gopts = GmresOpts { restart: 80, max_iter: 800, rtol, atol: 0.0 };
        let st = if linear {
            gmres_linear(&op, &mut bp, rhs, &mut zsol, &gopts)
        } else {
            gmres(&op, &mut bp, rhs, &mut zsol, &gopts)
        };
        self.pc_kept = Some(bp.inner);
        Ok((zsol, st?.iters))
    }

    /// The unit tangent at a solution, oriented along `prev` (or with `tau_p` of sign `dir`).
    /// Its products are the exact ones where the problem has them
    /// ([`SteadyProblem::begin_products`], [`TANGENT_RTOL`]).
    pub fn tangent(&mut self, s: &State, prev: Option<&Tangent>, dir: f64) -> Result<(Tangent, usize), SimError> {
        self.set_reference(&s.x);
        self.set_p(s.p)?;
        let lin = self.problem.linearize(&s.x)?;
        let gp = self.problem.dgdp(&s.x, s.p, &lin)?;
        let n3 = self.problem.dim();
        let nd = self.problem.x_divisor();
        let k = n_border(self.t.as_deref());
        // last row: the previous tangent, or (0, 0, 1)
        let row = match prev {
            Some(t) => t.clone(),
            None => Tangent { x: vec![0.0; n3], lam: 0.0, p: 1.0 },
        };
        let mut rhs = vec![0.0; n3 + k];
        rhs[n3 + k - 1] = 1.0;
        let (z, it) = self.bordered_solve(&lin, &gp, &row, &rhs, TANGENT_RTOL, true)?;
        let mut tx = z[..n3].to_vec();
        self.problem.project(&mut tx);
        let lam = if k == 2 { z[n3] } else { 0.0 };
        let mut tau = Tangent { x: tx, lam, p: z[n3 + k - 1] };
        let nn = tdot(&tau, &tau, nd).sqrt();
        let mut sgn = 1.0 / nn;
        match prev {
            Some(pv) if tdot(&tau, pv, nd) < 0.0 => sgn = -sgn,
            None if tau.p * dir < 0.0 => sgn = -sgn,
            _ => {}
        }
        tau.x.iter_mut().for_each(|v| *v *= sgn);
        tau.lam *= sgn;
        tau.p *= sgn;
        Ok((tau, it))
    }

    /// Correct the prediction `z_k + ds tau` onto the branch. `Ok(None)`: no convergence.
    /// Returns the state, its relative residual, and the Newton and GMRES counts.
    pub fn correct(
        &mut self,
        zk: &State,
        tau: &Tangent,
        ds: f64,
    ) -> Result<Option<(State, f64, usize, usize)>, SimError> {
        self.correct_with(zk, tau, ds, 1e-10 * ds.abs().max(1e-12))
    }

    /// [`Continuation::correct`] with the arclength condition met to `arc_tol` (absolute):
    /// charts whose arclength may be 0 ([`super::fold_curve`]) need one that does not shrink with
    /// it.
    pub fn correct_with(
        &mut self,
        zk: &State,
        tau: &Tangent,
        ds: f64,
        arc_tol: f64,
    ) -> Result<Option<(State, f64, usize, usize)>, SimError> {
        self.set_reference(&zk.x);
        let n3 = self.problem.dim();
        let nd = self.problem.x_divisor();
        let k = n_border(self.t.as_deref());
        let mut s = State {
            x: zk.x.iter().zip(&tau.x).map(|(q, t)| q + ds * t).collect(),
            lam: zk.lam + ds * tau.lam,
            p: zk.p + ds * tau.p,
        };
        let mut gm_total = 0;
        for it in 0..=self.opts.max_newton {
            if !(s.p.is_finite()) || self.set_p(s.p).is_err() {
                return Ok(None);
            }
            let t = self.t.clone();
            let res = match self.problem.residual(&s.x, s.lam, t.as_deref(), &self.x_ref) {
                Ok(r) => r,
                Err(e) if e.is_recoverable() => return Ok(None),
                Err(e) => return Err(e),
            };
            // arclength residual
            let mut dxm: Vec<f64> = s.x.iter().zip(&zk.x).map(|(a, b)| a - b).collect();
            self.problem.project(&mut dxm);
            let arc = dot(&tau.x, &dxm) / nd + tau.lam * (s.lam - zk.lam) + tau.p * (s.p - zk.p) - ds;
            let conv = res.rel <= self.opts.tol && arc.abs() <= arc_tol;
            if conv {
                self.problem.pin(&mut s.x, &res.lin);
                return Ok(Some((s, res.rel, it, gm_total)));
            }
            if it == self.opts.max_newton || !res.rel.is_finite() {
                return Ok(None);
            }
            let gp = self.problem.dgdp(&s.x, s.p, &res.lin)?;
            let mut rhs = res.r;
            rhs.push(-arc);
            let eta = (0.01 * res.rel.sqrt()).clamp(1e-9, 1e-3);
            // the corrector's inexact solves keep the cheaper products (the sheet: the one-sided
            // difference; the exact geometric sum costs more than a direct-sum application:
            // 10-ring S-curve 12.3 s against 8.8 s)
            let (z, gi) = self.bordered_solve(&res.lin, &gp, tau, &rhs, eta, false)?;
            gm_total += gi;
            for (q, dz) in s.x.iter_mut().zip(&z[..n3]) {
                *q += dz;
            }
            if k == 2 {
                s.lam += z[n3];
            }
            s.p += z[n3 + k - 1];
            // keep the sheet at the stagnation point
            self.problem.pin(&mut s.x, &res.lin);
        }
        Ok(None)
    }

    /// Eigenvalues at a point and the unstable count ([`SteadyProblem::stability`]: for the
    /// sheet every eigenvalue right of the threshold, warm-started from the previous call's
    /// invariant subspace): `None` without eigenvalues (`eigs = 0`), or where none unstable was
    /// found but the count is not certain. The continuation's one call into the eigenvalues.
    pub fn stability(&mut self, s: &State) -> Result<(Vec<Eig>, Option<usize>), SimError> {
        if self.opts.eigs == 0 {
            return Ok((Vec::new(), None));
        }
        self.set_p(s.p)?;
        let (e, u) = self.problem.stability(&s.x, self.opts.eigs)?;
        Ok((e, u))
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
            let (es, u) = self.stability(&s)?;
            let Some((e, c)) = best_match(&es, &phi) else { return Ok(best) };
            if c < 0.5 || e.im.abs() > 1e-6 * e.re.abs().max(1e-3) {
                return Ok(best);
            }
            let (mu, v) = (e.re, e.vector.clone());
            let e = e.clone();
            let better = best.as_ref().map(|b| mu.abs() < b.eig.re.abs()).unwrap_or(true);
            let p_now = s.p;
            if better {
                best = Some(BranchPoint {
                    state: s,
                    tangent: t,
                    eig: e,
                    eigs: es,
                    unstable: u.unwrap_or(0),
                    residual: res,
                    iterations: it,
                });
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

    /// Locate the Hopf point of the crossing `c` between `a` (tangent `ta`) and the point at
    /// arclength `ds` from it (module docs, "Hopf points"). Returns the located point of
    /// [`locate_hopf`] (its abscissa `p` is the arclength from `a`), the state there and its
    /// eigenvalues; `None` where the first corrector failed or the pair was lost at once.
    #[allow(clippy::type_complexity)]
    pub fn locate_hopf_point(
        &mut self,
        a: &State,
        ta: &Tangent,
        ds: f64,
        c: &HopfCrossing,
    ) -> Result<Option<(super::hopf::HopfPoint, State, Vec<Eig>)>, SimError> {
        if self.opts.eigs == 0 {
            return Ok(None);
        }
        // the crossing in the arclength from a
        let arc = HopfCrossing { p_a: 0.0, p_b: ds, ..c.clone() };
        let (la, lb) = (c.lambda_a, c.lambda_b);
        let size = la.0.hypot(la.1).max(lb.0.hypot(lb.1));
        let tol = 1e-8 * size.max(1.0);
        let mut trials: Vec<(f64, State, Vec<Eig>)> = Vec::new();
        let hp = locate_hopf(&arc, tol, 1e-9 * ds.abs(), HOPF_TRIALS, &mut |s| {
            let Some((st, _, _, _)) = self.correct(a, ta, s)? else { return Ok(None) };
            let (es, _) = self.stability(&st)?;
            // the pair nearest the interpolation of its values at the ends
            let w = s / ds;
            let guess = (la.0 + w * (lb.0 - la.0), la.1 + w * (lb.1 - la.1));
            let best = es
                .iter()
                .filter(|e| e.im > IM_MIN)
                .map(|e| (e, (e.re - guess.0).hypot(e.im - guess.1)))
                .min_by(|x, y| x.1.total_cmp(&y.1));
            let Some((e, dist)) = best else { return Ok(None) };
            if dist > MATCH * size {
                return Ok(None);
            }
            let pair = (e.re, e.im);
            trials.push((s, st, es));
            Ok(Some(pair))
        })?;
        let Some(hp) = hp else { return Ok(None) };
        let Some(k) = trials.iter().position(|t| t.0 == hp.p) else { return Ok(None) };
        let (_, st, es) = trials.swap_remove(k);
        Ok(Some((hp, st, es)))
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
        let mut phi = bp.eig.vector.clone();
        self.problem.project(&mut phi);
        let nphi = (dot(&phi, &phi) / self.problem.x_divisor()).sqrt();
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

/// What kind of accepted point [`Observer::point`] is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointKind {
    /// The first point of the first branch (the steady state the continuation starts from).
    First,
    /// A point of a branch, after a corrector step.
    Regular,
    /// A located fold (given before the step's own point).
    Fold,
    /// A located branch point.
    BranchPoint,
    /// The first point of a branch switched onto at a branch point.
    Switched,
}

/// Notices of the continuation, for an observer to print.
#[derive(Debug)]
pub enum Event<'e> {
    /// A fold was located (its point follows).
    Fold(&'e Special),
    /// A change of the unstable count whose eigenvalue crossing was not located: kept as a
    /// `branch_point_candidate`.
    Candidate(&'e Special),
    /// A branch point was located (its point follows).
    BranchPoint(&'e Special, &'e BranchPoint),
    /// Branch `branch` was entered at `state` (its first point follows).
    Switched { branch: usize, state: &'e State },
    /// Switching at the branch point at parameter `p` failed (the corrector).
    SwitchFailed { p: f64 },
    /// A Hopf crossing was found (and located, or not: [`HopfRecord::located`]).
    Hopf(&'e HopfRecord),
}

/// An observer's error (writing its outputs); it ends the continuation.
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// What a continuation reports to as it goes (module docs, "The library call").
pub trait Observer<P: ?Sized> {
    /// An accepted point; `problem` has the point's parameter set.
    fn point(&mut self, problem: &mut P, pt: &Point, kind: PointKind) -> Result<(), ObserverError>;
    /// Where the continuation stands, after each point and each located branch point: a
    /// continuation stopped here goes on from it ([`Start::Resume`]).
    fn progress(&mut self, _progress: &Progress) -> Result<(), ObserverError> {
        Ok(())
    }
    /// A notice ([`Event`]).
    fn event(&mut self, _problem: &P, _event: &Event) {}
    /// Stop after the current point (checked before each step).
    fn stop(&self) -> bool {
        false
    }
}

/// An observer that records nothing (the [`BranchSet`] holds every point).
pub struct Quiet;
impl<P: ?Sized> Observer<P> for Quiet {
    fn point(&mut self, _: &mut P, _: &Point, _: PointKind) -> Result<(), ObserverError> {
        Ok(())
    }
}

/// An interval of a followed branch where an eigenvalue may cross zero at a branch point.
#[derive(Clone, Debug)]
pub struct Candidate {
    /// The point before it and the point after it (the next one, or the one after a fold
    /// located inside the step).
    pub a: Point,
    pub b: Point,
    /// Arclength from `a` to `b`.
    pub ds: f64,
    /// The fold's null vector (its tangent's shape part) when a fold lies inside: that crossing
    /// is the fold's own and not a branch point.
    pub fold_null: Option<Vec<f64>>,
}

/// Where a continuation stands: what a resume needs.
#[derive(Clone, Debug, Default)]
pub struct Progress {
    /// The branch being followed: its last point, the next step, and its points so far.
    pub current: Option<(Point, f64, usize)>,
    /// Branch point candidates of the branch `cand_branch`, not yet located.
    pub candidates: Vec<Candidate>,
    pub cand_branch: usize,
    /// Branches still to follow (first in, first out: inserted at 0, taken from the end).
    pub todo: Vec<(Point, f64)>,
    /// Branches created so far.
    pub created: usize,
    /// Why each followed branch ended.
    pub messages: Vec<String>,
    pub folds: Vec<Special>,
    pub bps: Vec<Special>,
    /// Hopf points found so far.
    pub hopf: Vec<HopfRecord>,
}

impl Progress {
    /// Every point it holds, in the order a resume computes their eigenvalues again.
    fn points_mut(&mut self) -> impl Iterator<Item = &mut Point> {
        self.current
            .iter_mut()
            .map(|c| &mut c.0)
            .chain(self.candidates.iter_mut().flat_map(|c| [&mut c.a, &mut c.b]))
            .chain(self.todo.iter_mut().map(|t| &mut t.0))
    }

    /// The state whose section the phase condition starts at: the current point's, else the
    /// first candidate's, else the next branch's.
    fn reference(&self) -> Option<&[f64]> {
        self.current
            .as_ref()
            .map(|c| &c.0.state.x[..])
            .or_else(|| self.candidates.first().map(|c| &c.a.state.x[..]))
            .or_else(|| self.todo.last().map(|t| &t.0.state.x[..]))
    }
}

/// Where [`follow_branches`] starts.
pub enum Start {
    /// At a steady state (at `options.from`), with what its Newton solve took.
    Steady { state: State, residual: f64, newton: usize, gmres: usize },
    /// From a stopped continuation's [`Progress`] (its points' eigenvalues are computed again:
    /// the solve is deterministic, they are the same).
    Resume(Box<Progress>),
}

/// The result of [`follow_branches`].
#[derive(Clone, Debug, Default)]
pub struct BranchSet {
    /// Every point accepted in this call, in order (regular points, folds, branch points, the
    /// first points of switched branches), each with its stability.
    pub points: Vec<Point>,
    /// Located folds (a resumed continuation's include those found before it stopped).
    pub folds: Vec<Special>,
    /// Branch points (`kind` `branch_point`, located, with `switched_to`) and candidates
    /// (`branch_point_candidate`), those found before a resume included.
    pub branch_points: Vec<Special>,
    /// Why each followed branch ended (before a resume included).
    pub messages: Vec<String>,
    /// Hopf points (those found before a resume included; module docs, "Hopf points").
    pub hopf: Vec<HopfRecord>,
    /// Branches created (the first and the switched ones).
    pub branches: usize,
    /// Stopped by the observer before the end; `rest` is where it stood.
    pub interrupted: bool,
    /// What was left to do when stopped (or when it failed).
    pub rest: Progress,
    /// Operator applications in this call.
    pub applications: usize,
}

/// A continuation that failed: the error, and what it had computed.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct ContError {
    /// What failed.
    pub error: ContFailure,
    /// The points, folds and branch points found before.
    pub partial: Box<BranchSet>,
}

/// What ended a continuation early.
#[derive(Debug, thiserror::Error)]
pub enum ContFailure {
    /// The solver (a residual, a linear solve, the eigenvalues).
    #[error(transparent)]
    Solver(#[from] SimError),
    /// The observer (its outputs).
    #[error(transparent)]
    Observer(ObserverError),
}

/// Follow the branches of `problem` from `start` (module docs): the first branch through its
/// folds until a limit of `options` ends it, then, with eigenvalues, each branch-point
/// candidate located and, up to `options.branches`, the branch that leaves it followed in turn.
pub fn follow_branches<P: SteadyProblem, O: Observer<P>>(
    problem: &mut P,
    start: Start,
    options: &ContOptions,
    observer: &mut O,
) -> Result<BranchSet, ContError> {
    let apps0 = problem.applications();
    let mut run = Run { progress: Progress::default(), points: Vec::new(), observer };
    let x_ref: Vec<f64> = match &start {
        Start::Steady { state, .. } => state.x.clone(),
        Start::Resume(p) => p.reference().map(|x| x.to_vec()).unwrap_or_else(|| vec![0.0; problem.dim()]),
    };
    let mut cont = Continuation::new(problem, options.clone(), &x_ref);
    let r = run.all(&mut cont, start);
    let interrupted = run.observer.stop();
    let Run { progress, points, .. } = run;
    let set = BranchSet {
        points,
        folds: progress.folds.clone(),
        branch_points: progress.bps.clone(),
        messages: progress.messages.clone(),
        hopf: progress.hopf.clone(),
        branches: progress.created,
        interrupted,
        rest: progress,
        applications: cont.applications() - apps0,
    };
    match r {
        Ok(()) => Ok(set),
        Err(error) => Err(ContError { error, partial: Box::new(set) }),
    }
}

/// One call of [`follow_branches`]: where it stands, the points so far and the observer.
struct Run<'o, O> {
    progress: Progress,
    points: Vec<Point>,
    observer: &'o mut O,
}

impl<O> Run<'_, O> {
    fn emit<P: SteadyProblem>(
        &mut self,
        cont: &mut Continuation<P>,
        pt: Point,
        kind: PointKind,
    ) -> Result<(), ContFailure>
    where
        O: Observer<P>,
    {
        cont.problem.set_param(pt.state.p)?;
        self.observer.point(cont.problem, &pt, kind).map_err(ContFailure::Observer)?;
        self.points.push(pt);
        Ok(())
    }

    fn save<P: SteadyProblem>(&mut self) -> Result<(), ContFailure>
    where
        O: Observer<P>,
    {
        self.observer.progress(&self.progress).map_err(ContFailure::Observer)
    }

    fn all<P: SteadyProblem>(&mut self, cont: &mut Continuation<P>, start: Start) -> Result<(), ContFailure>
    where
        O: Observer<P>,
    {
        match start {
            Start::Steady { state, residual, newton, gmres } => {
                let dir = (cont.opts.to - cont.opts.from).signum();
                let (t0, _) = cont.tangent(&state, None, dir)?;
                let (e0, u0) = cont.stability(&state)?;
                let first = Point {
                    state,
                    tangent: t0,
                    residual,
                    newton,
                    gmres,
                    eigs: e0,
                    unstable: u0,
                    ds: 0.0,
                    fold: false,
                    branch: 0,
                    branch_point: false,
                };
                self.emit(cont, first.clone(), PointKind::First)?;
                self.progress.current = Some((first, cont.opts.ds, 1));
                self.progress.created = 1;
                self.save::<P>()?;
            }
            Start::Resume(mut p) => {
                for pt in p.points_mut() {
                    let (e, u) = cont.stability(&pt.state)?;
                    pt.eigs = e;
                    pt.unstable = u;
                }
                self.progress = *p;
            }
        }
        loop {
            if let Some(branch) = self.progress.current.as_ref().map(|c| c.0.branch) {
                let Some(m) = self.follow(cont)? else { break };
                self.progress.messages.push(if branch == 0 { m } else { format!("branch {branch}: {m}") });
                self.progress.cand_branch = branch;
                self.save::<P>()?;
            }
            // branch points: locate each candidate, switch at the first ones (up to `branches`)
            while !self.progress.candidates.is_empty() && !self.observer.stop() {
                let c = self.progress.candidates.remove(0);
                self.locate_and_switch(cont, c)?;
                self.save::<P>()?;
            }
            if self.observer.stop() {
                break;
            }
            let Some((next, ds0)) = self.progress.todo.pop() else { break };
            self.progress.current = Some((next, ds0, 1));
            self.save::<P>()?;
        }
        Ok(())
    }

    /// Follow the branch of `progress.current` (its last point, next step and points so far)
    /// through folds (appended to `progress.folds`) until a limit ends it: `Some(why)`, with
    /// `current` cleared and the branch point candidates in `progress.candidates`; `None` when
    /// stopped (`current` is then the last point).
    fn follow<P: SteadyProblem>(&mut self, cont: &mut Continuation<P>) -> Result<Option<String>, ContFailure>
    where
        O: Observer<P>,
    {
        let (mut last, mut ds, mut count) = self.progress.current.clone().expect("a branch to follow");
        let branch = last.branch;
        let param = cont.problem.param_name();
        let (lo, hi) = (cont.opts.from.min(cont.opts.to), cont.opts.from.max(cont.opts.to));
        let (max_points, ds_min, ds_max, max_size) =
            (cont.opts.max_points, cont.opts.ds_min, cont.opts.ds_max, cont.opts.max_size);
        loop {
            if self.observer.stop() {
                return Ok(None);
            }
            if count >= max_points {
                self.progress.current = None;
                return Ok(Some(format!("reached --max-points {max_points}")));
            }
            let Some((s, res, nit, gm)) = cont.correct(&last.state, &last.tangent, ds)? else {
                ds *= 0.5;
                if ds < ds_min {
                    self.progress.current = None;
                    return Ok(Some(format!(
                        "the corrector failed down to ds = {ds:.2e} at {param} = {:.6}",
                        last.state.p
                    )));
                }
                continue;
            };
            let (t, _) = cont.tangent(&s, Some(&last.tangent), 0.0)?;
            // a fold between last and s?
            let mut fold_null = None;
            if t.p.signum() != last.tangent.p.signum() && last.tangent.p != 0.0 {
                let apps0 = cont.applications();
                if let Some((fs, ft)) = cont.locate_fold(&last.state, &last.tangent, ds, &s, &t)? {
                    let l = cont.problem.size(&fs.x);
                    let sp = Special {
                        param: fs.p,
                        l,
                        kind: "fold".into(),
                        bracket: [fs.p, fs.p],
                        branch,
                        eigenvalue: None,
                        switched_to: None,
                        mobility_applications: Some(cont.applications() - apps0),
                    };
                    self.observer.event(cont.problem, &Event::Fold(&sp));
                    self.progress.folds.push(sp);
                    let (e, u) = cont.stability(&fs)?;
                    fold_null = Some(ft.x.clone());
                    let fp = Point {
                        state: fs,
                        tangent: ft,
                        residual: res,
                        newton: 0,
                        gmres: 0,
                        eigs: e,
                        unstable: u,
                        ds,
                        fold: true,
                        branch,
                        branch_point: false,
                    };
                    self.emit(cont, fp, PointKind::Fold)?;
                    count += 1;
                }
            }
            let (e, u) = cont.stability(&s)?;
            let l = cont.problem.size(&s.x);
            let outside = s.p < lo - 1e-12 || s.p > hi + 1e-12;
            let np = Point {
                state: s,
                tangent: t,
                residual: res,
                newton: nit,
                gmres: gm,
                eigs: e,
                unstable: u,
                ds,
                fold: false,
                branch,
                branch_point: false,
            };
            // complex pairs crossing the imaginary axis: Hopf points, not branch points
            let crossings = if cont.opts.hopf && cont.opts.eigs > 0 {
                hopf_crossings(last.state.p, &last.eigs, np.state.p, &np.eigs)
            } else {
                Vec::new()
            };
            let hopf_net: i64 = crossings.iter().map(|c| 2 * i64::from(c.direction)).sum();
            if let (Some(a0), Some(b0)) = (last.unstable, np.unstable) {
                // a change the Hopf crossings account for, with no real eigenvalue crossing zero,
                // is no branch point candidate
                let by_hopf = b0 as i64 - a0 as i64 == hopf_net && sign_changes(&last.eigs, &np.eigs).is_empty();
                match &fold_null {
                    None if a0 != b0 && !by_hopf => {
                        self.progress.candidates.push(Candidate { a: last.clone(), b: np.clone(), ds, fold_null: None })
                    }
                    // a fold moves exactly one real eigenvalue through zero; any other crossing in
                    // the same step is a branch point (the Fig. 10b rectangle's pitchfork lies
                    // 1.2e-4 in Ca from its fold)
                    Some(null) if !crossings_besides_fold(&last.eigs, &np.eigs, null).is_empty() => self
                        .progress
                        .candidates
                        .push(Candidate { a: last.clone(), b: np.clone(), ds, fold_null: Some(null.clone()) }),
                    _ => {}
                }
            }
            if !crossings.is_empty() {
                // the index np will have among this call's points
                let index = self.points.len();
                self.hopf_between(cont, &last, &np, ds, &crossings, index)?;
            }
            self.emit(cont, np.clone(), PointKind::Regular)?;
            count += 1;
            if outside {
                self.progress.current = None;
                return Ok(Some(format!("{param} left [{lo}, {hi}]")));
            }
            if l > max_size {
                self.progress.current = None;
                return Ok(Some(format!(
                    "{} = {l:.3} exceeds {}",
                    cont.problem.size_name(),
                    cont.problem.size_limit_name()
                )));
            }
            if nit <= 4 {
                ds = (ds * 1.5).min(ds_max);
            }
            last = np;
            self.progress.current = Some((last.clone(), ds, count));
            self.save::<P>()?;
        }
    }

    /// Record (and locate) the Hopf `crossings` ([`hopf_crossings`]) between the consecutive
    /// points `a` and `b` (at arclength `ds` from `a`), `b` to be point `index` of this call
    /// (module docs, "Hopf points").
    fn hopf_between<P: SteadyProblem>(
        &mut self,
        cont: &mut Continuation<P>,
        a: &Point,
        b: &Point,
        ds: f64,
        crossings: &[HopfCrossing],
        index: usize,
    ) -> Result<(), ContFailure>
    where
        O: Observer<P>,
    {
        for c in crossings {
            let apps0 = cont.applications();
            let found = cont.locate_hopf_point(&a.state, &a.tangent, ds, c)?;
            let mut h = HopfRecord {
                param: c.p,
                l: cont.problem.size(&b.state.x),
                branch: b.branch,
                point: index,
                bracket: [a.state.p, b.state.p],
                omega: c.omega,
                eigenvalue: [0.0, c.omega],
                lambda_a: [c.lambda_a.0, c.lambda_a.1],
                lambda_b: [c.lambda_b.0, c.lambda_b.1],
                direction: c.direction,
                located: false,
                evaluations: 0,
                mobility_applications: 0,
                state: None,
            };
            if let Some((hp, st, _)) = found {
                h.param = st.p;
                h.l = cont.problem.size(&st.x);
                h.omega = hp.omega;
                h.eigenvalue = [hp.mu, hp.omega];
                h.located = true;
                h.evaluations = hp.evaluations;
                h.state = Some(st);
            }
            h.mobility_applications = cont.applications() - apps0;
            self.observer.event(cont.problem, &Event::Hopf(&h));
            self.progress.hopf.push(h);
        }
        // the problem back at b's parameter (the observer and the next step expect it)
        cont.problem.set_param(b.state.p)?;
        Ok(())
    }

    /// Locate the branch point(s) of the candidate `c` (of branch `progress.cand_branch`), emit
    /// each located one as a branch point, and switch onto the new branch there while fewer
    /// than `options.branches` exist (its first point, at arclength `options.ds` from the branch
    /// point, joins `progress.todo`).
    fn locate_and_switch<P: SteadyProblem>(
        &mut self,
        cont: &mut Continuation<P>,
        c: Candidate,
    ) -> Result<(), ContFailure>
    where
        O: Observer<P>,
    {
        let Candidate { a: pa, b: pb, ds, fold_null } = c;
        let branch = self.progress.cand_branch;
        let (branches, ds_switch) = (cont.opts.branches, cont.opts.ds);
        // every real eigenvalue that changed sign in the interval: two pitchforks can fall
        // between two points (the paper-mesh rectangle has a second one 0.0014 past the first)
        let pairs = match &fold_null {
            Some(v) => crossings_besides_fold(&pa.eigs, &pb.eigs, v),
            None => sign_changes(&pa.eigs, &pb.eigs),
        };
        let jobs: Vec<Option<(usize, usize)>> =
            if pairs.is_empty() { vec![None] } else { pairs.into_iter().map(Some).collect() };
        for pair in jobs {
            let mut sp = Special {
                param: pb.state.p,
                l: cont.problem.size(&pb.state.x),
                kind: "branch_point_candidate".into(),
                bracket: [pa.state.p, pb.state.p],
                branch,
                eigenvalue: None,
                switched_to: None,
                mobility_applications: None,
            };
            let located = match pair {
                Some((i, j)) => {
                    let apps0 = cont.applications();
                    let r = cont.locate_branch_point(&pa.state, &pa.tangent, ds, &pa.eigs[i], &pb.eigs[j])?;
                    sp.mobility_applications = Some(cont.applications() - apps0);
                    r
                }
                None => None,
            };
            let Some(bp) = located else {
                self.observer.event(cont.problem, &Event::Candidate(&sp));
                self.progress.bps.push(sp);
                continue;
            };
            sp.kind = "branch_point".into();
            sp.param = bp.state.p;
            sp.l = cont.problem.size(&bp.state.x);
            sp.eigenvalue = Some(bp.eig.re);
            self.observer.event(cont.problem, &Event::BranchPoint(&sp, &bp));
            let bpt = Point {
                state: bp.state.clone(),
                tangent: bp.tangent.clone(),
                residual: bp.residual,
                newton: 0,
                gmres: 0,
                eigs: bp.eigs.clone(),
                unstable: Some(bp.unstable),
                ds,
                fold: false,
                branch,
                branch_point: true,
            };
            self.emit(cont, bpt, PointKind::BranchPoint)?;
            let next = self.progress.created;
            if next < branches {
                match cont.switch_branch(&bp, ds_switch)? {
                    Some((s, t, res, nit, gm)) => {
                        let (e, u) = cont.stability(&s)?;
                        self.observer.event(cont.problem, &Event::Switched { branch: next, state: &s });
                        sp.switched_to = Some(next);
                        self.progress.created += 1;
                        let pt = Point {
                            state: s,
                            tangent: t,
                            residual: res,
                            newton: nit,
                            gmres: gm,
                            eigs: e,
                            unstable: u,
                            ds: ds_switch,
                            fold: false,
                            branch: next,
                            branch_point: false,
                        };
                        self.emit(cont, pt.clone(), PointKind::Switched)?;
                        self.progress.todo.insert(0, (pt, ds_switch));
                    }
                    None => self.observer.event(cont.problem, &Event::SwitchFailed { p: bp.state.p }),
                }
            }
            self.progress.bps.push(sp);
        }
        Ok(())
    }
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
