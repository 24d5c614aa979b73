//! Imposed (undisturbed) linear flows `v_inf(x) = rate * L x`.
//!
//! Units (Yu & Graham 2021): lengths in the sheet size `a`, time in `1/epsdot`, forces in
//! `eta epsdot a^2` (viscosity 1), so
//! `rate = 1` reproduces the paper. The four flows, for `rate = 1`:
//!
//! | kind       | `v_inf(x, y, z)`       | extension axis (where `l` is measured) |
//! |------------|------------------------|----------------------------------------|
//! | `planar`   | `[x, 0, -z]`           | x                                      |
//! | `biaxial`  | `[x/2, y/2, -z]`       | x (x and y are equivalent)             |
//! | `uniaxial` | `[-x/2, -y/2, z]`      | z                                      |
//! | `shear`    | `[y, 0, 0]`            | x (flow direction)                     |
//!
//! Planar and biaxial extension are the paper's (Sec. 2.1). Uniaxial extension is the time
//! reverse of biaxial; simple shear `[y, 0, 0]` has vorticity along `-z`: a sheet in the x-y plane
//! rotates in its own plane and never reaches a steady state (runs in shear end at `t_max`).
//! All four are traceless (incompressible).

use crate::{Mat3, Vec3};

/// Which imposed flow.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowKind {
    /// Planar extension `[x, 0, -z]`.
    Planar,
    /// Biaxial extension `[x/2, y/2, -z]`.
    Biaxial,
    /// Uniaxial extension `[-x/2, -y/2, z]`.
    Uniaxial,
    /// Simple shear `[y, 0, 0]`.
    Shear,
}

/// A linear imposed flow `v_inf(x) = rate * L x` (no allocation, `Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flow {
    pub kind: FlowKind,
    /// Strain (or shear) rate in units of the paper's `epsdot` (1 reproduces the paper).
    pub rate: f64,
}

impl Flow {
    pub fn new(kind: FlowKind, rate: f64) -> Flow {
        Flow { kind, rate }
    }

    /// The velocity gradient `rate * L` (`v_i = sum_j L_ij x_j`), row-major.
    pub fn gradient(&self) -> Mat3 {
        let r = self.rate;
        match self.kind {
            FlowKind::Planar => [[r, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -r]],
            FlowKind::Biaxial => [[0.5 * r, 0.0, 0.0], [0.0, 0.5 * r, 0.0], [0.0, 0.0, -r]],
            FlowKind::Uniaxial => [[-0.5 * r, 0.0, 0.0], [0.0, -0.5 * r, 0.0], [0.0, 0.0, r]],
            FlowKind::Shear => [[0.0, r, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
        }
    }

    /// `v_inf(x)`.
    #[inline]
    pub fn velocity(&self, x: Vec3) -> Vec3 {
        let r = self.rate;
        match self.kind {
            FlowKind::Planar => [r * x[0], 0.0, -r * x[2]],
            FlowKind::Biaxial => [0.5 * r * x[0], 0.5 * r * x[1], -r * x[2]],
            FlowKind::Uniaxial => [-0.5 * r * x[0], -0.5 * r * x[1], r * x[2]],
            FlowKind::Shear => [r * x[1], 0.0, 0.0],
        }
    }

    /// `out[i] += v_inf(x[i])`.
    pub fn add_velocity(&self, x: &[Vec3], out: &mut [Vec3]) {
        for (o, p) in out.iter_mut().zip(x) {
            let v = self.velocity(*p);
            o[0] += v[0];
            o[1] += v[1];
            o[2] += v[2];
        }
    }

    /// The axis (0 = x, 1 = y, 2 = z) along which the stretched length `l` is measured: the
    /// (first) extension axis, or the flow direction for shear.
    pub fn extension_axis(&self) -> usize {
        match self.kind {
            FlowKind::Planar | FlowKind::Biaxial | FlowKind::Shear => 0,
            FlowKind::Uniaxial => 2,
        }
    }

    /// The largest imposed speed per unit distance from the origin (`|rate| * ||L||_2`); with the
    /// sheet's size it sets the velocity scale of the steady-state criterion.
    pub fn speed_scale(&self) -> f64 {
        self.rate.abs()
    }
}
