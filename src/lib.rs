//! # lamina
//!
//! Soft elastic sheets suspended in Stokes flow (Yu & Graham, Soft Matter 2021): a
//! linear-triangle finite-element membrane (neo-Hookean / Yeoh) with dihedral bending, moving
//! with an imposed extensional flow plus the flow its nodal forces generate through a
//! regularized Stokeslet (or Brinkmanlet). The O(N^2) hydrodynamic sum is behind the
//! [`model::mobility::Mobility`] interface: a direct sum or a kernel-independent FMM.
//!
//! Module map (see `ARCHITECTURE.md`):
//! * [`model`]: the sheet without I/O: mesh, material, bending, flow, mobility, the right-hand
//!   side `System`, observables.
//! * [`integrate`]: the steppers: RK4, adaptive embedded RK, the stiffly stable Rosenbrock-W `imex`.
//! * [`solve`]: Krylov, Jacobian products, preconditioner, Newton steady states, eigenvalues,
//!   continuation.
//! * [`run`]: the time-stepping driver (outputs, stop rules, checkpoints, resume), the simulation
//!   state, and the set-up of steady-state and continuation problems.
//! * [`io`]: VTK output, the run folder (manifest, checkpoint), mesh files, `.npy`, SVG plots.
//! * [`scene`]: TOML scenes with documented defaults.
//! * [`limits`]: memory checks before large work.
//! * [`provenance`]: version, commit, command line, host and times for every manifest.

pub mod integrate;
pub mod io;
pub mod limits;
pub mod model;
pub mod provenance;
pub mod run;
pub mod scene;
pub mod solve;
pub mod vec3;

pub use lamina_kernels as kernels;
pub use lamina_kernels::{Mat3, Vec3};
pub use model::param::ParamAxis;
