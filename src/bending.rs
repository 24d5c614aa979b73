//! Dihedral bending (skeleton: being filled in).

use crate::mesh::Mesh;
use crate::Vec3;

/// k_b = 3 sqrt(3) / 2 K_B.
pub fn kb_from_bending_modulus(k_bending: f64) -> f64 {
    1.5 * 3f64.sqrt() * k_bending
}

pub struct Bending {
    _k_b: f64,
}

impl Bending {
    pub fn new(_mesh: &Mesh, k_b: f64) -> Bending {
        Bending { _k_b: k_b }
    }
    pub fn add_forces(&self, _x: &[Vec3], _out: &mut [Vec3]) -> f64 {
        todo!()
    }
    pub fn energy(&self, _x: &[Vec3]) -> f64 {
        todo!()
    }
}
