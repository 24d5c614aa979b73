//! Solvers above the operator: Krylov methods, Newton steady states, linear stability and
//! continuation. They see the sheet only through [`crate::model::system::System`] (the residual
//! `G(x) = v_inf + M F / Ca`) and its Jacobian action ([`jacobian`]), so any mobility backend
//! works underneath.
pub mod continuation;
pub mod dense_jc;
pub mod eigs;
pub mod fold_curve;
pub mod hopf;
pub mod jacobian;
pub mod krylov;
pub mod linop;
pub mod newton;
pub mod precond;
pub mod problem;
