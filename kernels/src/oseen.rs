//! The Oseen tensor (Stokeslet), viscosity 1: `G(x) = (I + x x^T / r^2) / (8 pi r)`.
//! Homogeneous of degree -1. The self term (r = 0) is skipped: `G(0) := 0`.

use crate::direct::{accumulate_pairs, mutual_pairs, PairKernel};
use crate::{iso_plus_dyad, Kernel, Mat3, Scaling, Sources, Vec3, INV_8PI};

/// The Oseen tensor. Coincident target and source contribute nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Oseen;

impl PairKernel for Oseen {
    #[inline(always)]
    fn regular(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64, bool) {
        crate::direct::oseen_pair(self, [dx, dy, dz], [fx, fy, fz])
    }
    #[inline(always)]
    fn special(&self, _: f64, _: f64, _: f64, _: f64, _: f64, _: f64) -> (f64, f64, f64) {
        (0.0, 0.0, 0.0)
    }
    const OSEEN_REGULAR: bool = true;
    /// Coincident points contribute nothing (no self term); no pair is special.
    #[inline(always)]
    fn oseen_guard(&self, r2: f64) -> (bool, bool) {
        (r2 == 0.0, false)
    }
}

impl Kernel for Oseen {
    type Far = Oseen;
    fn name(&self) -> &'static str {
        "oseen"
    }
    fn parameters(&self) -> [f64; 2] {
        [0.0, 0.0]
    }
    fn tensor(&self, d: Vec3) -> Mat3 {
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        if r2 == 0.0 {
            return [[0.0; 3]; 3];
        }
        let inv_r = 1.0 / r2.sqrt();
        iso_plus_dyad(INV_8PI * inv_r, INV_8PI * inv_r * inv_r * inv_r, d)
    }
    fn self_mobility(&self) -> f64 {
        0.0
    }
    fn scaling(&self) -> Scaling {
        Scaling::Homogeneous { degree: -1 }
    }
    fn far_kernel(&self) -> Oseen {
        Oseen
    }
    fn far_field_radius(&self, _rtol: f64) -> f64 {
        0.0
    }
    fn accumulate(&self, targets: &[Vec3], src: Sources<'_>, out: &mut [Vec3]) {
        accumulate_pairs(self, targets, src, out)
    }
    fn accumulate_mutual(&self, a: Sources<'_>, b: Sources<'_>, out_a: &mut [Vec3], out_b: &mut [Vec3]) {
        mutual_pairs(self, a, b, out_a, out_b)
    }
}
