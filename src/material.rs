//! Membrane elasticity of linear triangles (skeleton: being filled in).

use crate::mesh::{Mesh, MeshError};
use crate::Vec3;

/// Constitutive law.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Law {
    NeoHookean,
    Yeoh { c: f64 },
}

/// A triangle that cannot be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum ElementError {
    #[error("triangle {tri}: degenerate (area ratio {ratio:e})")]
    Degenerate { tri: usize, ratio: f64 },
    #[error("triangle {tri}: inverted")]
    Inverted { tri: usize },
    #[error("triangle {tri}: non-finite")]
    NonFinite { tri: usize },
}

/// Precomputed per-triangle rest data.
pub struct Membrane {
    _law: Law,
}

impl Membrane {
    pub fn new(_mesh: &Mesh, law: Law) -> Result<Membrane, MeshError> {
        Ok(Membrane { _law: law })
    }
    /// Adds the membrane forces (G = 1) to `out`; returns the elastic energy.
    pub fn add_forces(&self, _x: &[Vec3], _out: &mut [Vec3]) -> Result<f64, ElementError> {
        todo!()
    }
    pub fn energy(&self, _x: &[Vec3]) -> Result<f64, ElementError> {
        todo!()
    }
    /// Principal stretches (l1 >= l2) of every triangle.
    pub fn stretches(&self, _x: &[Vec3]) -> Vec<[f64; 2]> {
        todo!()
    }
}
