//! # lamina
//!
//! Soft elastic sheets suspended in Stokes flow (Yu & Graham, Soft Matter 2021): a
//! linear-triangle finite-element membrane (neo-Hookean / Yeoh) with dihedral bending, moving
//! with an imposed extensional flow plus the flow its nodal forces generate through a
//! regularized Stokeslet (or Brinkmanlet). The O(N^2) hydrodynamic sum is behind the
//! [`mobility::Mobility`] interface: a direct sum or a kernel-independent FMM.
//!
//! Module map (see `ARCHITECTURE.md`):
//! * [`mesh`]: generated discs, squares, rectangles; Gmsh/OBJ input; quality report.
//! * [`material`]: membrane forces and energies (neo-Hookean, Yeoh).
//! * [`bending`]: dihedral bending forces and energy.
//! * [`flow`]: imposed flows (planar, biaxial, uniaxial extension; simple shear).
//! * [`mobility`]: the hydrodynamic operator, direct or FMM.
//! * [`scene`]: TOML scenes with documented defaults.
//! * [`sim`]: the right-hand side (`System`), the stepper a scene asks for, the simulation state.
//! * [`integrate`]: the steppers: RK4, adaptive embedded RK, the stiffly stable Rosenbrock-W `imex`.
//! * [`solve`]: Krylov, Newton steady states, continuation, eigenvalues.
//! * [`observables`]: per-step measurements written to `observables.csv`.
//! * [`output`]: ParaView series, manifest, checkpoints.
//! * [`npy`]: reading and writing `.npy` arrays.
//! * [`plot`]: line plots as SVG (sweeps, phase diagrams, continuation branches, benchmarks).

pub mod bending;
pub mod dual;
pub mod flow;
pub mod integrate;
pub mod material;
pub mod mesh;
pub mod mobility;
pub mod npy;
pub mod observables;
pub mod output;
pub mod plot;
pub mod scene;
pub mod sim;
pub mod solve;
pub mod steady;
pub mod vec3;

pub use lamina_kernels as kernels;
pub use lamina_kernels::{Mat3, Vec3};
