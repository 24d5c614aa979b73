//! The rigid sheet: node forces of a rigid translation and the drag they sum to, a convergence
//! check of the hydrodynamic discretization against exact Stokes results.
//!
//! A rigid sheet translating at velocity `U` through fluid at rest moves every node at `U`, so
//! its node forces on the fluid `F_j` solve the mobility problem
//!
//! `sum_j G(x_i - x_j) F_j = U` for every node `i`
//!
//! with the sheet's kernel `G` (self term `G(0)` included, viscosity 1, the units of
//! [`crate::model::mobility`]), and the drag is `D = sum_j F_j`. `M` is the dense `3N x 3N`
//! mobility matrix; for the regularized Stokeslet it is symmetric positive definite (its Fourier
//! transform is the Oseen tensor's times the blob's, a positive Gaussian), so the solve is a dense
//! Cholesky factorization ([`solve_rigid_translation`]). For a flat sheet (every node at the same
//! `z`) the in-plane and normal components decouple (the kernel's dyadic part `x x^T` has no `xz`,
//! `yz` entries when every separation lies in the plane), and the two blocks, `2N x 2N` and
//! `N x N`, are factorized one after the other: 8 (2N)^2 bytes at most (1.3 GB at 56 rings, 5.4 GB
//! at 80, refused by [`crate::limits::check_memory`] beyond what is available).
//!
//! **The exact drags of a rigid disc** of radius `a` in unbounded Stokes flow (the flat limit of
//! the oblate spheroid: Oberbeck 1876; Happel & Brenner, *Low Reynolds Number Hydrodynamics*,
//! 1965, ch. 4; Kim & Karrila, *Microhydrodynamics*, 1991, ch. 3): broadside (moving along its
//! normal) `16 eta a U` ([`DISC_BROADSIDE`]), edgewise (moving in its plane) `32/3 eta a U`
//! ([`DISC_EDGEWISE`]). A regularized-Stokeslet sheet reaches them only in the joint limit of a
//! refined mesh and a blob that shrinks with it (the scene's rule `kappa l_min` fixed); at a
//! fixed blob the drag converges, as the mesh is refined, to the regularized model's own value
//! (`validation/drag`).
//!
//! The factorization runs on one thread (`faer::Par::Seq`), so the result does not depend on the
//! thread count; only the assembly is threaded (each entry computed on its own).

use crate::model::mesh::Mesh;
use lamina_kernels::{KernelSpec, Vec3};
use rayon::prelude::*;

/// Broadside drag of a rigid disc over `eta a U` (exact, [module docs](self)).
pub const DISC_BROADSIDE: f64 = 16.0;
/// Edgewise drag of a rigid disc over `eta a U` (exact, [module docs](self)).
pub const DISC_EDGEWISE: f64 = 32.0 / 3.0;

/// Errors of the rigid-translation solve.
#[derive(Debug, thiserror::Error)]
pub enum RigidError {
    /// A kernel without a finite self term (the Oseen tensor) gives no solvable mobility problem.
    #[error(
        "the rigid-translation solve needs a kernel with a finite self term (regularized or brinkman); {0} has none"
    )]
    Kernel(KernelSpec),
    /// A kernel parameter out of range.
    #[error(transparent)]
    KernelParameter(#[from] lamina_kernels::KernelParamError),
    /// No nodes, or a node that is not finite.
    #[error("rigid translation: {0}")]
    Input(String),
    /// The dense matrix would not fit in the available memory.
    #[error(transparent)]
    Memory(#[from] crate::limits::MemoryError),
    /// Cholesky met a non-positive pivot: the matrix is not numerically positive definite (for the
    /// regularized Stokeslet, a blob so wide against the spacing that mesh-scale force patterns
    /// have mobilities below round-off, `kappa h` below about 0.4).
    #[error(
        "rigid translation: the {block} mobility matrix ({dim} x {dim}) is not numerically positive definite \
         (Cholesky pivot {pivot}); the blob is too wide for this mesh (kappa = {kappa})"
    )]
    NotPositiveDefinite { block: &'static str, dim: usize, pivot: usize, kappa: String },
}

/// The solution of one rigid-translation problem.
#[derive(Clone, Debug)]
pub struct RigidTranslation {
    /// The velocity imposed on every node.
    pub velocity: Vec3,
    /// Node forces on the fluid.
    pub forces: Vec<Vec3>,
    /// `sum_j F_j`, summed in node order.
    pub drag: Vec3,
    /// `max_i |sum_j G(x_i - x_j) F_j - U| / |U|`, recomputed by the direct sum after the solve.
    pub residual: f64,
}

/// Whether every node has the same `z` (then the in-plane and normal blocks decouple).
fn is_flat(x: &[Vec3]) -> bool {
    x.iter().all(|p| p[2] == x[0][2])
}

/// The dense mobility block over the components `comps` (0, 1, 2 = x, y, z) of every node,
/// row/column index `node * comps.len() + component`, column-major for faer.
fn assemble(kernel: &KernelSpec, x: &[Vec3], comps: &[usize]) -> Vec<f64> {
    let (n, c) = (x.len(), comps.len());
    let dim = n * c;
    let mut data = vec![0.0f64; dim * dim];
    // column block j (node j) holds c columns of length dim; each entry is one tensor element
    data.par_chunks_mut(dim * c).enumerate().for_each(|(j, cols)| {
        for i in 0..n {
            let d = [x[i][0] - x[j][0], x[i][1] - x[j][1], x[i][2] - x[j][2]];
            let g = kernel.tensor(d);
            for (b, &cb) in comps.iter().enumerate() {
                for (a, &ca) in comps.iter().enumerate() {
                    cols[b * dim + i * c + a] = g[ca][cb];
                }
            }
        }
    });
    data
}

/// Factor the block over `comps` and solve it for the right-hand side `U` restricted to them,
/// writing the node forces' components into `forces`.
fn solve_block(
    kernel: &KernelSpec,
    x: &[Vec3],
    comps: &[usize],
    u: Vec3,
    forces: &mut [Vec3],
    block: &'static str,
) -> Result<(), RigidError> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
    use faer::linalg::cholesky::llt::solve::solve_in_place;
    let c = comps.len();
    let dim = x.len() * c;
    let mut data = assemble(kernel, x, comps);
    let mut a = faer::MatMut::from_column_major_slice_mut(&mut data, dim, dim);
    let par = faer::Par::Seq;
    let mut buf = MemBuffer::new(cholesky_in_place_scratch::<f64>(dim, par, Default::default()));
    cholesky_in_place(a.as_mut(), Default::default(), par, MemStack::new(&mut buf), Default::default()).map_err(
        |e| {
            let faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index } = e;
            RigidError::NotPositiveDefinite { block, dim, pivot: index, kappa: kernel.to_string() }
        },
    )?;
    let mut rhs = faer::Mat::<f64>::from_fn(dim, 1, |r, _| u[comps[r % c]]);
    let mut buf = MemBuffer::new(faer::linalg::cholesky::llt::solve::solve_in_place_scratch::<f64>(dim, 1, par));
    solve_in_place(a.as_ref(), rhs.as_mut(), par, MemStack::new(&mut buf));
    for (i, f) in forces.iter_mut().enumerate() {
        for (k, &ck) in comps.iter().enumerate() {
            f[ck] = rhs[(i * c + k, 0)];
        }
    }
    Ok(())
}

/// The bytes the dense solve of `n` nodes holds at its peak: the largest block's matrix,
/// factorized in place (`2N` unknowns for a flat sheet, `3N` otherwise).
pub fn dense_bytes(n: usize, flat: bool) -> u128 {
    let dim = if flat { 2 * n } else { 3 * n } as u128;
    8 * dim * dim
}

/// Node forces of a rigid translation at velocity `u` of the sheet with nodes `x` (the module's
/// mobility problem, dense Cholesky), with the drag and the recomputed residual.
pub fn solve_rigid_translation(kernel: KernelSpec, x: &[Vec3], u: Vec3) -> Result<RigidTranslation, RigidError> {
    kernel.validate().map_err(RigidError::KernelParameter)?;
    if matches!(kernel, KernelSpec::Oseen) {
        return Err(RigidError::Kernel(kernel));
    }
    if x.is_empty() {
        return Err(RigidError::Input("no nodes".into()));
    }
    if let Some(i) = x.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(RigidError::Input(format!("node {i} is not finite: {:?}", x[i])));
    }
    if !u.iter().all(|v| v.is_finite()) || u == [0.0; 3] {
        return Err(RigidError::Input(format!("the velocity must be finite and nonzero, got {u:?}")));
    }
    let flat = is_flat(x);
    crate::limits::check_memory(
        &format!("the dense rigid-translation solve of {} nodes", x.len()),
        dense_bytes(x.len(), flat),
        crate::limits::available_memory(),
    )
    .map_err(RigidError::Memory)?;
    let mut forces = vec![[0.0; 3]; x.len()];
    if flat {
        if u[0] != 0.0 || u[1] != 0.0 {
            solve_block(&kernel, x, &[0, 1], u, &mut forces, "in-plane")?;
        }
        if u[2] != 0.0 {
            solve_block(&kernel, x, &[2], u, &mut forces, "normal")?;
        }
    } else {
        solve_block(&kernel, x, &[0, 1, 2], u, &mut forces, "full")?;
    }
    let mut drag = [0.0; 3];
    for f in &forces {
        for k in 0..3 {
            drag[k] += f[k];
        }
    }
    // residual by the direct sum, rows in parallel, each row summed in node order
    let un = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let residual = x
        .par_iter()
        .map(|xi| {
            let mut v = [0.0; 3];
            for (xj, f) in x.iter().zip(&forces) {
                let g = kernel.tensor([xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]]);
                for a in 0..3 {
                    v[a] += g[a][0] * f[0] + g[a][1] * f[1] + g[a][2] * f[2];
                }
            }
            ((v[0] - u[0]).powi(2) + (v[1] - u[1]).powi(2) + (v[2] - u[2]).powi(2)).sqrt() / un
        })
        .reduce(|| 0.0, |a, b| if a.is_nan() || b.is_nan() { f64::NAN } else { a.max(b) });
    Ok(RigidTranslation { velocity: u, forces, drag, residual })
}

/// The two drags of a rigid flat sheet: broadside (unit velocity along `z`) and edgewise (unit
/// velocity along `x`), each the component of the drag along its velocity.
#[derive(Clone, Debug)]
pub struct SheetDrags {
    /// Nodes of the mesh.
    pub nodes: usize,
    /// The kernel used.
    pub kernel: KernelSpec,
    /// Broadside drag over `eta U` (radius-1 disc: exact [`DISC_BROADSIDE`]).
    pub broadside: f64,
    /// Edgewise drag over `eta U` (radius-1 disc: exact [`DISC_EDGEWISE`]).
    pub edgewise: f64,
    /// Residual of the broadside solve (see [`RigidTranslation::residual`]).
    pub residual_broadside: f64,
    /// Residual of the edgewise solve.
    pub residual_edgewise: f64,
}

/// Broadside and edgewise drags of a mesh lying flat in the `x-y` plane.
pub fn sheet_drags(mesh: &Mesh, kernel: KernelSpec) -> Result<SheetDrags, RigidError> {
    if !is_flat(&mesh.nodes) {
        return Err(RigidError::Input(
            "the broadside and edgewise drags need a flat sheet (every node at one z)".into(),
        ));
    }
    let b = solve_rigid_translation(kernel, &mesh.nodes, [0.0, 0.0, 1.0])?;
    let e = solve_rigid_translation(kernel, &mesh.nodes, [1.0, 0.0, 0.0])?;
    Ok(SheetDrags {
        nodes: mesh.nodes.len(),
        kernel,
        broadside: b.drag[2],
        edgewise: e.drag[0],
        residual_broadside: b.residual,
        residual_edgewise: e.residual,
    })
}
