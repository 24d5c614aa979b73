//! The local level of the preconditioner: the sparse matrix `P` (or its near-field form `Q`)
//! assembled from the exact element stiffnesses, factorized by a sparse LU and refactorized on
//! its kept pattern; the coarse level ([`super::coarse`]) is attached to it (the module docs of
//! [`super`] give the formulas).

use super::coarse::{CoarseFactor, CoarseSpace};
use super::nearfield::{NearField, NearFieldError};
use super::shift::shifted;
use crate::model::system::{SimError, System};
use crate::solve::linop::Precond;
use crate::Vec3;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuRef, NumericLu, SymbolicLu};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};
use std::sync::Arc;

/// Element-stiffness entries below this fraction of the largest are dropped from `P` (round-off;
/// see `drop_roundoff`).
pub const DROP_TOL: f64 = 1e-13;

/// Errors building the preconditioner (faer's own errors as the sources).
#[derive(Debug, thiserror::Error)]
pub enum PrecondError {
    /// A value of `LAMINA_PRECOND` ([`LocalPart::parse`]) that names no local part.
    #[error(
        "preconditioner: LAMINA_PRECOND = {0:?}: expected `self`, `near` or `near:R` (R > 0, the neighbourhood radius in units of 1/kappa)"
    )]
    Parse(String),
    /// [`LocalPart::NearField`] asked of a mobility whose kernel is not the regularized Stokeslet
    /// (its name, or `not named`).
    #[error("preconditioner: the near-field local part needs the regularized Stokeslet (this mobility's kernel: {0})")]
    NearKernel(String),
    /// A state whose length is not the mesh's node count.
    #[error("preconditioner: {got} positions for a mesh of {nodes} nodes")]
    Length { got: usize, nodes: usize },
    /// The near field could not be computed at the state.
    #[error("preconditioner: {0}")]
    NearField(#[from] NearFieldError),
    /// The triplets do not assemble into a sparse matrix.
    #[error("preconditioner: assembly: {0:?}")]
    Assembly(faer::sparse::CreationError),
    /// The values do not fill the assembled pattern.
    #[error("preconditioner: assembly: {0:?}")]
    Fill(faer::sparse::FaerError),
    /// The symbolic LU failed.
    #[error("preconditioner: symbolic LU: {0:?}")]
    Symbolic(faer::sparse::FaerError),
    /// The numeric LU failed (a singular matrix).
    #[error("preconditioner: numeric LU: {0:?}")]
    Numeric(faer::sparse::linalg::LuError),
    /// A scratch buffer could not be allocated.
    #[error("preconditioner: memory: {0:?}")]
    Memory(faer::dyn_stack::mem::AllocError),
}

impl From<PrecondError> for SimError {
    fn from(e: PrecondError) -> SimError {
        SimError::Precond(Box::new(e))
    }
}

/// The patch radius of [`LocalPart::NearField`] in units of the blob size `1/kappa`. Measured
/// (validation/precond/README.md; fixed blob `kappa = 43.684`, 40 rings, Newton from the
/// 28-ring state): radius 3 takes 9 9 11 12 GMRES iterations per Newton step in 24.8 s, radius 4
/// 8 8 10 10 in 70 s (2 shared threads).
pub const NEAR_RADIUS: f64 = 3.0;

/// [`LocalPart::default_for`] takes the near field where `kappa l_min` is below this value
/// (a blob wider than the default rule's `kappa l_min = 2.1842`). Measured (validation/precond,
/// CPU seconds of `lamina steady` on 2 shared threads, disc, Ca = 0.3): under the default rule
/// the near field saves GMRES iterations (20 rings from rest: 42 against 61) but costs more
/// than it saves (1.11 s against 0.90 s); at `kappa l_min = 1.56` (`kappa = 43.684`, 28 rings)
/// still 2.60 s against 1.72 s; at 1.09 (40 rings) it wins, 7.7 s against 14.5 s, and at 0.78
/// (56 rings) it is the only one that converges in reasonable time (3 Newton steps, 49 GMRES
/// iterations, against 240-632 per step).
pub const NEAR_BELOW_KAPPA_LMIN: f64 = 1.3;

/// The local part of the preconditioner: which approximation of the mobility it multiplies the
/// stiffness with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LocalPart {
    /// `P = a I - L - (m0 / Ca) K`: the self mobility `m0` for every mode (the module docs).
    SelfMobility,
    /// `P = a I - L - Z^-1 K / Ca`, `Z ≈ M^-1` the sparse approximate inverse of the near-field
    /// mobility over neighbourhoods of `radius / kappa` ([`super::nearfield`]), factorized as
    /// `Q = Z (a I - L) - K / Ca` and applied as `P^-1 r = Q^-1 (Z r)`. Regularized Stokeslet
    /// only.
    NearField {
        /// Neighbourhood radius in units of `1/kappa`.
        radius: f64,
    },
}

static LOCAL_OVERRIDE: std::sync::Mutex<Option<LocalPart>> = std::sync::Mutex::new(None);

/// Set (or with `None` clear) the process-wide [`LocalPart`] that [`LocalPart::default_for`]
/// returns for every system: for comparisons (the converged states do not depend on it, only the
/// GMRES iterations do). The command line sets it from `LAMINA_PRECOND`.
pub fn set_local_override(p: Option<LocalPart>) {
    *LOCAL_OVERRIDE.lock().unwrap_or_else(|e| e.into_inner()) = p;
}

impl LocalPart {
    /// The process-wide choice set by [`set_local_override`] (the command line's
    /// `LAMINA_PRECOND`; the library reads no environment), if any.
    pub fn overridden() -> Option<LocalPart> {
        *LOCAL_OVERRIDE.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Parse `self` ([`LocalPart::SelfMobility`]), `near` ([`LocalPart::NearField`] with
    /// [`NEAR_RADIUS`]) or `near:R` (radius `R`, in units of `1/kappa`); the error names
    /// `LAMINA_PRECOND`, where the command line takes the value from.
    pub fn parse(v: &str) -> Result<LocalPart, PrecondError> {
        let v = v.trim();
        let bad = || PrecondError::Parse(v.to_string());
        match v {
            "self" => Ok(LocalPart::SelfMobility),
            "near" => Ok(LocalPart::NearField { radius: NEAR_RADIUS }),
            _ => {
                let r = v.strip_prefix("near:").ok_or_else(bad)?.parse::<f64>().map_err(|_| bad())?;
                if r.is_finite() && r > 0.0 {
                    Ok(LocalPart::NearField { radius: r })
                } else {
                    Err(bad())
                }
            }
        }
    }

    /// The default for a system: [`LocalPart::overridden`] when set; else [`LocalPart::NearField`] for
    /// the regularized Stokeslet with a blob wider than [`NEAR_BELOW_KAPPA_LMIN`] allows,
    /// `kappa l_min < NEAR_BELOW_KAPPA_LMIN` (`l_min` the shortest rest edge), and
    /// [`LocalPart::SelfMobility`] otherwise (the default blob rule `kappa l_min = 2.1842`, the
    /// other kernels, a backend that does not name its kernel).
    pub fn default_for(sys: &System) -> Result<LocalPart, PrecondError> {
        if let Some(p) = Self::overridden() {
            return Ok(p);
        }
        Ok(match sys.mobility().kernel() {
            Some(lamina_kernels::KernelSpec::Regularized { kappa })
                if kappa * rest_l_min(sys) < NEAR_BELOW_KAPPA_LMIN =>
            {
                LocalPart::NearField { radius: NEAR_RADIUS }
            }
            _ => LocalPart::SelfMobility,
        })
    }
}

/// The shortest rest edge of the system's mesh (`inf` without triangles).
fn rest_l_min(sys: &System) -> f64 {
    let x = sys.rest_nodes();
    let mut m = f64::INFINITY;
    for t in sys.membrane().tris() {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let d = [x[a][0] - x[b][0], x[a][1] - x[b][1], x[a][2] - x[b][2]];
            m = m.min((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
        }
    }
    m
}

/// `P^-1` by a sparse LU factorization.
///
/// # Reuse across factorizations
/// The Newton loop and the implicit stepper refactorize `P` at every step with new values on the
/// same mesh, so [`SparseLuPrecond::refactor`] keeps what depends only on the sparsity pattern:
/// * the triplet -> CSC assembly order (faer's `Argsort`) and the CSC pattern, reused when the
///   triplets come in the same `(row, col)` sequence as last time. `try_new_from_triplets` is
///   exactly `try_new_from_indices` followed by `new_from_argsort` (faer 0.24,
///   `sparse/csc/mod.rs`), and the order, hence the summation of duplicates, depends only on the
///   index sequence, so the assembled matrix is bitwise the one a fresh assembly gives;
/// * the symbolic LU (`factorize_symbolic_lu`: COLAMD column ordering, column elimination tree,
///   column counts of `A^T A`, the simplicial/supernodal choice and the supernodal structure), reused
///   when the CSC pattern is identical. In faer 0.24 (`sparse/linalg/lu.rs`) it reads only the
///   pattern, never the values, and the supernodal structure is the one of `A^T A`, which bounds
///   `L` and `U` for *any* row pivot sequence (George & Ng 1987), so the numeric LU with partial
///   pivoting (`factorize_numeric_lu`; pivots chosen afresh from the new values, the simplicial path
///   recomputes its structure anyway) is valid and, the ordering being the same, bitwise the one of
///   a fresh symbolic factorization.
///
/// The pattern is not fixed by the mesh alone: the element stiffnesses leave out entries that are
/// exactly zero (a flat sheet at rest has no out-of-plane stiffness), so the first factorization
/// from rest has a smaller pattern than the next. A changed triplet sequence is reassembled; a
/// changed CSC pattern (or size) gets a fresh symbolic factorization; a numeric failure on a reused
/// symbolic is retried once on a fresh one. [`SparseLuPrecond::reuse`] counts what happened.
pub struct SparseLuPrecond {
    /// The coarse-mesh correction ([`super::coarse`]) and its factorization at the current state,
    /// when attached ([`SparseLuPrecond::with_coarse`]); `None` factor: not usable at this state.
    coarse: Option<(Arc<CoarseSpace>, bool, Option<CoarseFactor>)>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    n: usize,
    stack: MemBuffer,
    /// The `(row, col)` sequence of the triplets last assembled.
    pattern: Vec<(usize, usize)>,
    /// Its CSC pattern and value order.
    csc: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    /// Scratch of the numeric factorization.
    numeric_buf: MemBuffer,
    /// The local part chosen at construction, and its near field (`Z`) where it has one.
    local: LocalPart,
    near: Option<NearField>,
    pub reuse: ReuseStats,
}

/// What [`SparseLuPrecond::refactor`] could reuse, summed over the calls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReuseStats {
    /// Factorizations (the first included).
    pub factorizations: usize,
    /// Fresh symbolic factorizations (the first included).
    pub symbolic: usize,
    /// Triplet -> CSC assemblies that had to sort (the first included).
    pub assemblies: usize,
    /// Linear solves that used the factorization as it was, without refactorizing (the caller
    /// counts them: `crate::solve::newton::REUSE_SHIFT`).
    pub kept: usize,
}

/// The triplets of `a I - L - (m0/Ca) K` at `x`, with the shift adjusted as in the module docs.
fn triplets(sys: &System, x: &[Vec3], m0: f64, a: f64) -> Vec<(usize, usize, f64)> {
    let mut trip = stiffness(sys, x, -m0 / sys.ca());
    let l = sys.flow().gradient();
    let a = shifted(a, &l);
    for i in 0..x.len() {
        for r in 0..3 {
            for q in 0..3 {
                let v = if r == q { a - l[r][q] } else { -l[r][q] };
                // keep the diagonal in the pattern even when it is zero
                if v != 0.0 || r == q {
                    trip.push((3 * i + r, 3 * i + q, v));
                }
            }
        }
    }
    trip
}

/// The stiffness triplets `K` (round-off dropped), scaled by `c`.
fn stiffness(sys: &System, x: &[Vec3], c: f64) -> Vec<(usize, usize, f64)> {
    let mut trip = sys.membrane().stiffness_triplets(x);
    drop_roundoff(&mut trip);
    if sys.k_b() != 0.0 {
        let mut b = sys.bending().stiffness_triplets(x);
        drop_roundoff(&mut b);
        trip.extend(b);
    }
    for t in trip.iter_mut() {
        t.2 *= c;
    }
    trip
}

/// The triplets of `Q = Z (a I - L) - K / Ca` ([`LocalPart::NearField`]), `Z` already at `x`.
fn triplets_near(sys: &System, x: &[Vec3], near: &NearField, a: f64) -> Vec<(usize, usize, f64)> {
    let l = sys.flow().gradient();
    let a = shifted(a, &l);
    let mut s = [[0.0; 3]; 3];
    for r in 0..3 {
        for q in 0..3 {
            s[r][q] = if r == q { a - l[r][q] } else { -l[r][q] };
        }
    }
    let mut trip = Vec::new();
    near.triplets_times(&s, &mut trip);
    trip.extend(stiffness(sys, x, -sys.inv_ca()));
    trip
}

/// The near field of `sys` at `x` for [`LocalPart::NearField`] (`None` for the self part).
fn near_of(sys: &System, x: &[Vec3], local: LocalPart) -> Result<Option<NearField>, PrecondError> {
    let LocalPart::NearField { radius } = local else { return Ok(None) };
    let kernel = match sys.mobility().kernel() {
        Some(k @ lamina_kernels::KernelSpec::Regularized { kappa }) => (k, kappa),
        other => return Err(PrecondError::NearKernel(other.map_or("not named".to_string(), |k| k.to_string()))),
    };
    if sys.rest_nodes().len() != x.len() {
        return Err(PrecondError::Length { got: x.len(), nodes: sys.rest_nodes().len() });
    }
    let mut nf = NearField::new(kernel.0, sys.membrane().tris(), sys.rest_nodes(), radius / kernel.1);
    nf.update(x)?;
    Ok(Some(nf))
}

/// Drop the element-stiffness entries at round-off level, `|v| <= DROP_TOL max |v|` (the maximum
/// over the same source: membrane or bending), keeping the order of the rest.
///
/// The dual-number stiffnesses leave out exact zeros only; entries that vanish analytically but
/// not in floating point come and go from one state to the next. Measured on the paper mesh in
/// planar extension (841 nodes, flat sheet): about 4,500 of 44,000 distinct entries, all in-plane
/// bending entries of a flat sheet, at most 6.7e-16 against a largest entry of 24, changed at
/// every Newton step, so the pattern (and with it the COLAMD ordering and the symbolic LU) changed
/// at every step. Dropped, they change `P` by a round-off amount and the pattern stays that of the
/// genuinely nonzero entries, so refactorizations can reuse the symbolic factorization.
fn drop_roundoff(trip: &mut Vec<(usize, usize, f64)>) {
    let vmax = trip.iter().fold(0.0f64, |m, t| m.max(t.2.abs()));
    let cut = DROP_TOL * vmax;
    trip.retain(|t| t.2.abs() > cut);
}

fn pattern_of(trip: &[(usize, usize, f64)]) -> Vec<(usize, usize)> {
    trip.iter().map(|t| (t.0, t.1)).collect()
}

fn same_pattern(trip: &[(usize, usize, f64)], pattern: &[(usize, usize)]) -> bool {
    trip.len() == pattern.len() && trip.iter().zip(pattern).all(|(t, p)| t.0 == p.0 && t.1 == p.1)
}

/// The CSC pattern and value order of a triplet sequence.
fn assemble_pattern(
    n: usize,
    trip: &[(usize, usize, f64)],
) -> Result<(SymbolicSparseColMat<usize>, Argsort<usize>), PrecondError> {
    let idx: Vec<Pair<usize, usize>> = trip.iter().map(|t| Pair { row: t.0, col: t.1 }).collect();
    SymbolicSparseColMat::<usize>::try_new_from_indices(n, n, &idx).map_err(PrecondError::Assembly)
}

fn fill(
    csc: &SymbolicSparseColMat<usize>,
    argsort: &Argsort<usize>,
    trip: &[(usize, usize, f64)],
) -> Result<SparseColMat<usize, f64>, PrecondError> {
    let vals: Vec<f64> = trip.iter().map(|t| t.2).collect();
    SparseColMat::<usize, f64>::new_from_argsort(csc.clone(), argsort, &vals).map_err(PrecondError::Fill)
}

fn symbolic_of(csc: &SymbolicSparseColMat<usize>) -> Result<(SymbolicLu<usize>, MemBuffer), PrecondError> {
    let symbolic = factorize_symbolic_lu(csc.as_ref(), Default::default()).map_err(PrecondError::Symbolic)?;
    let buf = MemBuffer::try_new(symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()))
        .map_err(PrecondError::Memory)?;
    Ok((symbolic, buf))
}

fn numeric_of(
    symbolic: &SymbolicLu<usize>,
    numeric: &mut NumericLu<usize, f64>,
    mat: &SparseColMat<usize, f64>,
    buf: &mut MemBuffer,
) -> Result<(), PrecondError> {
    symbolic
        .factorize_numeric_lu(numeric, mat.as_ref(), Par::Seq, MemStack::new(buf), Default::default())
        .map(|_| ())
        .map_err(PrecondError::Numeric)
}

impl SparseLuPrecond {
    /// Factorize the preconditioner at the state `x` of `sys` with the default local part
    /// ([`LocalPart::default_for`]): `a I - L - (m0/Ca) K`, or its near-field form (which does
    /// not use `m0`).
    pub fn new(sys: &System, x: &[Vec3], m0: f64, a: f64) -> Result<SparseLuPrecond, PrecondError> {
        Self::with_local(sys, x, m0, a, LocalPart::default_for(sys)?)
    }

    /// [`SparseLuPrecond::new`] with the local part given.
    pub fn with_local(
        sys: &System,
        x: &[Vec3],
        m0: f64,
        a: f64,
        local: LocalPart,
    ) -> Result<SparseLuPrecond, PrecondError> {
        let n = 3 * x.len();
        let near = near_of(sys, x, local)?;
        let trip = match &near {
            Some(nf) => triplets_near(sys, x, nf, a),
            None => triplets(sys, x, m0, a),
        };
        let mut p = Self::fresh(n, trip)?;
        p.local = local;
        p.near = near;
        Ok(p)
    }

    /// The local part in use.
    pub fn local_part(&self) -> LocalPart {
        self.local
    }

    /// The near field's size where there is one: mean neighbourhood `|J_i|`, nonzero `3x3`
    /// blocks of `Z`, and the nodes that fell back to their own block at the last update.
    pub fn near_stats(&self) -> Option<(f64, usize, usize)> {
        self.near.as_ref().map(|nf| (nf.mean_set(), nf.n_blocks(), nf.fallbacks))
    }

    fn fresh(n: usize, trip: Vec<(usize, usize, f64)>) -> Result<SparseLuPrecond, PrecondError> {
        let (csc, argsort) = assemble_pattern(n, &trip)?;
        let mat = fill(&csc, &argsort, &trip)?;
        let (symbolic, mut numeric_buf) = symbolic_of(&csc)?;
        let mut numeric = NumericLu::<usize, f64>::new();
        numeric_of(&symbolic, &mut numeric, &mat, &mut numeric_buf)?;
        let stack =
            MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq)).map_err(PrecondError::Memory)?;
        Ok(SparseLuPrecond {
            coarse: None,
            symbolic,
            numeric,
            n,
            stack,
            pattern: pattern_of(&trip),
            csc,
            argsort,
            numeric_buf,
            local: LocalPart::SelfMobility,
            near: None,
            reuse: ReuseStats { factorizations: 1, symbolic: 1, assemblies: 1, kept: 0 },
        })
    }

    /// Refactorize at a new state `x` and shift `a` (same system), reusing the assembly order and
    /// the symbolic factorization where the pattern allows (see the type's docs). The result is
    /// bitwise the one of [`SparseLuPrecond::new`] with the same arguments. On an error the
    /// preconditioner must not be used.
    pub fn refactor(&mut self, sys: &System, x: &[Vec3], m0: f64, a: f64) -> Result<(), PrecondError> {
        // the coarse factorization and the local one are independent (and each sequential): side
        // by side
        let mut coarse = self.coarse.take();
        let (_, local) = rayon::join(
            || {
                if let Some((space, geometric, f)) = &mut coarse {
                    *f = space.factor(sys, x, a, *geometric);
                }
            },
            || self.refactor_local(sys, x, m0, a),
        );
        if self.coarse.is_none() {
            self.coarse = coarse;
        }
        local
    }

    fn refactor_local(&mut self, sys: &System, x: &[Vec3], m0: f64, a: f64) -> Result<(), PrecondError> {
        let n = 3 * x.len();
        // the near field keeps its neighbourhoods (fixed by the rest mesh); its values follow
        // the state
        let local = self.local;
        let mut near = self.near.take();
        match &mut near {
            Some(nf) if nf.n_nodes() == x.len() => nf.update(x)?,
            _ => near = near_of(sys, x, local)?,
        }
        let trip = match &near {
            Some(nf) => triplets_near(sys, x, nf, a),
            None => triplets(sys, x, m0, a),
        };
        self.near = near;
        let mut stats = self.reuse;
        stats.factorizations += 1;
        if n != self.n {
            self.restart_fresh(n, trip, &mut stats)?;
            self.reuse = stats;
            return Ok(());
        }
        let mut symbolic_reused = true;
        if !same_pattern(&trip, &self.pattern) {
            let (csc, argsort) = assemble_pattern(n, &trip)?;
            stats.assemblies += 1;
            symbolic_reused = csc.col_ptr() == self.csc.col_ptr() && csc.row_idx() == self.csc.row_idx();
            self.pattern = pattern_of(&trip);
            self.csc = csc;
            self.argsort = argsort;
        }
        let mat = fill(&self.csc, &self.argsort, &trip)?;
        if !symbolic_reused {
            let (symbolic, buf) = symbolic_of(&self.csc)?;
            self.symbolic = symbolic;
            self.numeric_buf = buf;
            self.stack = MemBuffer::try_new(self.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq))
                .map_err(PrecondError::Memory)?;
            stats.symbolic += 1;
        }
        match numeric_of(&self.symbolic, &mut self.numeric, &mat, &mut self.numeric_buf) {
            Ok(()) => {}
            Err(_) if symbolic_reused => {
                // not expected with faer 0.24 (its symbolic reads only the pattern): start afresh
                self.restart_fresh(n, trip, &mut stats)?;
            }
            Err(e) => return Err(e),
        }
        self.reuse = stats;
        Ok(())
    }

    /// A fresh assembly, symbolic and numeric factorization of `trip`, keeping the coarse
    /// correction, the local part and the near field (counted in `stats`).
    fn restart_fresh(
        &mut self,
        n: usize,
        trip: Vec<(usize, usize, f64)>,
        stats: &mut ReuseStats,
    ) -> Result<(), PrecondError> {
        let (coarse, near, local) = (self.coarse.take(), self.near.take(), self.local);
        *self = Self::fresh(n, trip)?;
        self.coarse = coarse;
        self.local = local;
        self.near = near;
        stats.symbolic += 1;
        stats.assemblies += 1;
        Ok(())
    }

    /// Attach a coarse-mesh correction, factorized at `x` with shift `a`, and kept up to date by
    /// [`SparseLuPrecond::refactor`]; `geometric`: whether the operator preconditioned has the
    /// geometric term `(dM/dx ·) F` (Newton, continuation, eigenvalues) or not (the implicit
    /// stepper's `W`). Where the coarse operator cannot be factorized at a state the
    /// preconditioner is the local one alone.
    pub fn with_coarse(
        mut self,
        space: Option<&Arc<CoarseSpace>>,
        sys: &System,
        x: &[Vec3],
        a: f64,
        geometric: bool,
    ) -> SparseLuPrecond {
        if let Some(space) = space {
            if space.n_fine() == x.len() {
                let f = space.factor(sys, x, a, geometric);
                self.coarse = Some((space.clone(), geometric, f));
            }
        }
        self
    }

    /// Whether a coarse correction is in use at the current state.
    pub fn has_coarse(&self) -> bool {
        matches!(self.coarse, Some((_, _, Some(_))))
    }

    /// Solve `P z = r` in place (with the coarse correction when attached: then `z` is the
    /// two-level approximation of `J^-1 r`, see [`super::coarse`]).
    pub fn solve_in_place(&mut self, z: &mut [f64]) {
        assert_eq!(z.len(), self.n);
        let (symbolic, numeric, stack, n, near) = (&self.symbolic, &self.numeric, &mut self.stack, self.n, &self.near);
        // P^-1 w: the LU solve, after w <- Z w for the near-field part
        let local = |w: &mut [f64]| {
            if let Some(nf) = near {
                let r = w.to_vec();
                nf.apply(&r, w);
            }
            local_solve(symbolic, numeric, stack, n, w)
        };
        if let Some((space, _, Some(f))) = &self.coarse {
            let r = z.to_vec();
            space.apply(f, &r, z, local);
            return;
        }
        let mut local = local;
        local(z);
    }

    pub fn dim(&self) -> usize {
        self.n
    }
}

fn local_solve(
    symbolic: &SymbolicLu<usize>,
    numeric: &NumericLu<usize, f64>,
    stack: &mut MemBuffer,
    n: usize,
    z: &mut [f64],
) {
    let lu = LuRef::<'_, usize, f64>::new_unchecked(symbolic, numeric);
    let rhs = MatMut::from_column_major_slice_mut(z, n, 1);
    lu.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(stack));
}

impl Precond for SparseLuPrecond {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        z.copy_from_slice(r);
        self.solve_in_place(z);
    }
}

/// The self-mobility `m0` of a kernel (its value at zero separation), or, for the Oseen tensor
/// (no self term), that of a sphere of radius `l_min / 2`: `1 / (6 pi (l_min/2))`.
pub fn self_mobility(kernel: &lamina_kernels::KernelSpec, l_min: f64) -> f64 {
    let m = kernel.tensor([0.0; 3])[0][0];
    if m.is_finite() && m > 0.0 {
        m
    } else {
        1.0 / (3.0 * std::f64::consts::PI * l_min)
    }
}
