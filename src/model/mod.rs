//! The sheet model, without I/O: the mesh, the membrane and bending laws, the imposed flows, the
//! hydrodynamic mobility operator, the right-hand side [`system::System`] (`G(x) = v_inf(x) +
//! M(x) F(x) / Ca`, whose Jacobian action lives in [`crate::solve::jacobian`]) and the
//! measurements taken of a state.
//!
//! * [`mesh`]: generated discs, squares, rectangles; Gmsh/OBJ input; quality report.
//! * [`material`]: membrane forces and energies (neo-Hookean, Yeoh), exact element Hessians.
//! * [`bending`]: dihedral bending forces, energy and Hessian action.
//! * [`flow`]: imposed flows (planar, biaxial, uniaxial extension; simple shear).
//! * [`mobility`]: the hydrodynamic operator, direct or FMM, behind one trait.
//! * [`system`]: the right-hand side and its errors.
//! * [`fields`]: per-node output fields (normals, mean curvature, bending energy density, tensions).
//! * [`observables`]: per-state measurements (extent, energies, symmetry measures).
//! * [`dual`]: forward-mode dual numbers (exact element force derivatives).
//! * [`transfer`]: fields and states carried between two meshes of one flat rest shape.

pub mod bending;
pub mod dual;
pub mod fields;
pub mod flow;
pub mod material;
pub mod mesh;
pub mod mobility;
pub mod observables;
pub mod param;
pub mod system;
pub mod transfer;
