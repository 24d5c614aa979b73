//! The preconditioner of the Newton–Krylov and implicit solvers: a local level (the sparse LU
//! below, [`local`], with the near-field approximate inverse of [`nearfield`]) and an optional
//! coarse-mesh level ([`coarse`]) attached to it; [`shift`] holds the diagonal shift both use.
//! `SparseLuPrecond` ([`local`]) is the preconditioner the solvers apply.
//!
//! # The local level
//!
//! The Jacobian is `J = L + M K / Ca + (dM/dx · ) F / Ca` (see [`super::jacobian`]). Its stiff
//! part, which sets the condition number as the mesh is refined (membrane `~ l^-2`, bending
//! `~ k_b l^-4`), is the local one: the self-mobility times the sparse force Jacobian. So the
//! preconditioner is the sparse matrix
//!
//! `P = a I - L ⊗ I_N - (m0 / Ca) K`,
//!
//! with `m0` the self-mobility (the regularized Stokeslet's `G(0) = kappa / (2 pi^1.5)`, also the
//! Brinkman self term), `a = 1/dt` for pseudo-transient or implicit steps (`a = 0`: Newton), and
//! `K = dF/dx` assembled from the exact element stiffnesses (dual numbers). `P` is factorized at
//! most once per Newton step (Newton keeps it across its late steps,
//! `crate::solve::newton::REUSE_SHIFT`) with a sparse LU with partial pivoting (faer, COLAMD
//! ordering, sequential so the result does not depend on the thread count) and applied by
//! triangular solves. Refactorizations
//! on the same pattern ([`SparseLuPrecond::refactor`]) reuse the assembly order and the symbolic
//! factorization, with bitwise the same result.
//!
//! # The near-field local part ([`LocalPart::NearField`])
//! `m0` is the mobility of a mesh-scale force pattern only while the blob is about one spacing
//! wide (the default rule `kappa l_min = 2.1842`). With a wider blob (a fixed `kappa` on a finer
//! mesh) the neighbours inside the blob move with the node, such a pattern's mobility falls far
//! below `m0` (0.06 `m0` at `kappa l_min = 1.09`), `P` overestimates the stiff part by that
//! factor and GMRES needs hundreds of iterations per Newton step. The near-field part replaces
//! `m0 I` by `Z^-1`, `Z ≈ M^-1` a sparse approximate inverse of the exact mobility over patches
//! of radius [`NEAR_RADIUS`]` / kappa` ([`nearfield`]):
//!
//! `P = a I - L - Z^-1 K / Ca = Z^-1 Q`,  `Q = Z (a I - L) - K / Ca`,
//!
//! so `Q` is sparse (the pattern of `Z`, pairs of nodes within two patch radii, and of `K`), is
//! factorized like `P` above, and `P^-1 r = Q^-1 (Z r)`. With `Z = I / m0` it is `P / m0`. It is
//! chosen where `kappa l_min < `[`NEAR_BELOW_KAPPA_LMIN`] ([`LocalPart::default_for`]), or by
//! [`set_local_override`] (the command line's `LAMINA_PRECOND`). Measured (validation/precond/README.md, Newton by mesh sequencing): at
//! `kappa = 43.684` it takes 12, 12 and 16 GMRES iterations per Newton step at 28, 40 and 56
//! rings (`kappa l_min` 1.56, 1.09, 0.78; the default rule with the self part: 15, 16, 20),
//! where the self part takes 16, 48 and 240-632. Validity: down to `kappa l_min` about 0.8; at
//! 0.55 (80 rings) GMRES stagnated (a mesh-scale pattern's mobility is then about 1e-6 `m0`,
//! beyond what a patch of 3 blob radii resolves).
//!
//! For the near-neutral directions of `P` (a rigid translation along the flow's neutral axis is
//! in the null space of `L` and of `K`), `a` is kept at least [`MIN_SHIFT`] times the self-mobility
//! scale so that `P` stays invertible; the bordered phase conditions of the Newton solver handle
//! those directions exactly.

pub mod coarse;
pub mod local;
pub mod nearfield;
pub mod shift;

pub use local::{
    self_mobility, set_local_override, LocalPart, PrecondError, ReuseStats, SparseLuPrecond, DROP_TOL,
    NEAR_BELOW_KAPPA_LMIN, NEAR_RADIUS,
};
pub use shift::{shifted, MIN_SHIFT};
