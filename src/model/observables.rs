//! Measurements of the sheet at each output step: one row of `observables.csv`.
//!
//! Columns (lengths in `a`, time in `1/epsdot`, energies in `G a^2`, speeds in `epsdot a`):
//! * `t`, `step`, `h` (current step size).
//! * `l`: the stretched length, the sheet's extent along the flow's extension axis,
//!   `max_i x_i - min_i x_i` (x for planar/biaxial/shear, z for uniaxial), as in the paper's
//!   figures (a disc at rest has `l = 2`; a square with a diagonal along x `2 sqrt 2`).
//! * `lx`, `ly`, `lz`: the extents along x, y, z.
//! * `dmax`: the largest node-to-node distance.
//! * `area`: current total area; `area_ratio`: over the rest area.
//! * Principal axes of the area-weighted gyration tensor `S = <u u^T>`, `u = x - centroid`
//!   (integrated exactly over the linear triangles), eigenvalues `g1 >= g2 >= g3`:
//!   `theta` (degrees, in (-90, 90]) is the angle of the major axis' projection on the x-y plane
//!   from x; `tilt` (degrees) the major axis' angle out of the x-y plane; `normal_angle` (degrees,
//!   0..90) the angle between the minor axis (the sheet normal) and z; `anisotropy` =
//!   `(g1 - g2) / (g1 + g2)` (0 for an in-plane isotropic sheet such as a disc in biaxial flow).
//! * `mirror_x`, `mirror_y`, `mirror_z`: asymmetry under the reflections `x -> -x`, `y -> -y`,
//!   `z -> -z` through the origin: the largest of the odd area-weighted moments
//!   `|<x_k>| / R`, `|<u_k u_j>| / R^2`, `|<u_k u_i u_j>| / R^3` (`R^2 = tr S`) over all monomials
//!   odd in that coordinate. Zero (to round-off and mesh symmetry) for a sheet symmetric under
//!   that reflection; the paper's tilted rectangle has `mirror_y > 0`.
//! * `deflection`: the largest distance of a node from the principal plane (through the centroid,
//!   normal the minor axis): the wrinkle amplitude.
//! * `e_elastic`, `e_bending`: membrane and bending energies.
//! * `vmax`: the largest node speed; `resid`: the steady-state residual, the largest node speed
//!   relative to the mean node velocity, over `rate * R_max` (`R_max` the largest distance of a
//!   node from the centroid); see `output` for the steady criterion.
//! * `dipole_xx`, `dipole_yy`, `dipole_zz`, `dipole_xy`: the first moment of the nodal forces on
//!   the fluid about the centroid, `sum_i (x_i - c)_a F_i,b` (units `eta epsdot a^3`; the force
//!   dipole / stresslet; a rigid disc of radius 1 in biaxial flow has `dipole_xx = -16/3`).

// Index loops over the 3 coordinates read more clearly than iterator chains here.
#![allow(clippy::needless_range_loop)]

use crate::vec3::{cross, norm, sub};
use crate::{Mat3, Vec3};

/// One row of measurements.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observables {
    pub t: f64,
    pub step: u64,
    pub h: f64,
    pub l: f64,
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
    pub dmax: f64,
    pub area: f64,
    pub area_ratio: f64,
    pub theta: f64,
    pub tilt: f64,
    pub normal_angle: f64,
    pub anisotropy: f64,
    pub mirror_x: f64,
    pub mirror_y: f64,
    pub mirror_z: f64,
    pub deflection: f64,
    pub e_elastic: f64,
    pub e_bending: f64,
    pub vmax: f64,
    pub resid: f64,
    /// The force dipole (module docs); NaN (not measured) when read from a manifest written
    /// before it was recorded.
    #[serde(default = "not_measured")]
    pub dipole_xx: f64,
    #[serde(default = "not_measured")]
    pub dipole_yy: f64,
    #[serde(default = "not_measured")]
    pub dipole_zz: f64,
    #[serde(default = "not_measured")]
    pub dipole_xy: f64,
}

/// The value of a measurement a manifest of an earlier version does not have.
fn not_measured() -> f64 {
    f64::NAN
}

/// Column names, in row order.
pub const COLUMNS: &[&str] = &[
    "t",
    "step",
    "h",
    "l",
    "lx",
    "ly",
    "lz",
    "dmax",
    "area",
    "area_ratio",
    "theta",
    "tilt",
    "normal_angle",
    "anisotropy",
    "mirror_x",
    "mirror_y",
    "mirror_z",
    "deflection",
    "e_elastic",
    "e_bending",
    "vmax",
    "resid",
    "dipole_xx",
    "dipole_yy",
    "dipole_zz",
    "dipole_xy",
];

impl Observables {
    /// The CSV header line (no newline).
    pub fn csv_header() -> String {
        COLUMNS.join(",")
    }

    /// The values in [`COLUMNS`] order.
    pub fn values(&self) -> [f64; 26] {
        [
            self.t,
            self.step as f64,
            self.h,
            self.l,
            self.lx,
            self.ly,
            self.lz,
            self.dmax,
            self.area,
            self.area_ratio,
            self.theta,
            self.tilt,
            self.normal_angle,
            self.anisotropy,
            self.mirror_x,
            self.mirror_y,
            self.mirror_z,
            self.deflection,
            self.e_elastic,
            self.e_bending,
            self.vmax,
            self.resid,
            self.dipole_xx,
            self.dipole_yy,
            self.dipole_zz,
            self.dipole_xy,
        ]
    }

    /// One CSV line (no newline); floats in the CSV number format ([`crate::io::csv::num`]).
    pub fn csv_row(&self) -> String {
        let v = self.values();
        let mut s = String::with_capacity(400);
        for (i, x) in v.iter().enumerate() {
            if i > 0 {
                s.push(',');
            }
            if i == 1 {
                s.push_str(&self.step.to_string());
            } else {
                s.push_str(&crate::io::csv::num(*x));
            }
        }
        s
    }

    /// Parse a line written by [`Observables::csv_row`].
    pub fn from_csv_row(line: &str) -> Option<Observables> {
        let v: Vec<f64> = line.split(',').map(|s| s.trim().parse::<f64>()).collect::<Result<_, _>>().ok()?;
        if v.len() != COLUMNS.len() {
            return None;
        }
        Some(Observables {
            t: v[0],
            step: v[1] as u64,
            h: v[2],
            l: v[3],
            lx: v[4],
            ly: v[5],
            lz: v[6],
            dmax: v[7],
            area: v[8],
            area_ratio: v[9],
            theta: v[10],
            tilt: v[11],
            normal_angle: v[12],
            anisotropy: v[13],
            mirror_x: v[14],
            mirror_y: v[15],
            mirror_z: v[16],
            deflection: v[17],
            e_elastic: v[18],
            e_bending: v[19],
            vmax: v[20],
            resid: v[21],
            dipole_xx: v[22],
            dipole_yy: v[23],
            dipole_zz: v[24],
            dipole_xy: v[25],
        })
    }
}

/// Total area of the triangles at positions `x`.
pub fn area(x: &[Vec3], tris: &[[usize; 3]]) -> f64 {
    tris.iter().map(|t| 0.5 * norm(cross(sub(x[t[1]], x[t[0]]), sub(x[t[2]], x[t[0]])))).sum()
}

/// Area-weighted moments of the piecewise-linear surface, exact for linear triangles:
/// returns (area, centroid, second moments about the centroid, third moments about it).
/// Uses the symmetric quadrature of degree 3 on each triangle (exact for cubics).
fn moments(x: &[Vec3], tris: &[[usize; 3]]) -> (f64, Vec3, Mat3, [[[f64; 3]; 3]; 3]) {
    // Degree-3 rule (Strang-Fix): centroid weight -27/48, three points (0.6,0.2,0.2) weight 25/48.
    let pts: [([f64; 3], f64); 4] = [
        ([1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0], -27.0 / 48.0),
        ([0.6, 0.2, 0.2], 25.0 / 48.0),
        ([0.2, 0.6, 0.2], 25.0 / 48.0),
        ([0.2, 0.2, 0.6], 25.0 / 48.0),
    ];
    let mut a_tot = 0.0;
    let mut c = [0.0; 3];
    for t in tris {
        let (p0, p1, p2) = (x[t[0]], x[t[1]], x[t[2]]);
        let a = 0.5 * norm(cross(sub(p1, p0), sub(p2, p0)));
        a_tot += a;
        for k in 0..3 {
            c[k] += a * (p0[k] + p1[k] + p2[k]) / 3.0;
        }
    }
    if a_tot > 0.0 {
        for ck in c.iter_mut() {
            *ck /= a_tot;
        }
    }
    let mut s2 = [[0.0; 3]; 3];
    let mut s3 = [[[0.0; 3]; 3]; 3];
    for t in tris {
        let (p0, p1, p2) = (sub(x[t[0]], c), sub(x[t[1]], c), sub(x[t[2]], c));
        let a = 0.5 * norm(cross(sub(p1, p0), sub(p2, p0)));
        for (b, w) in &pts {
            let u = [
                b[0] * p0[0] + b[1] * p1[0] + b[2] * p2[0],
                b[0] * p0[1] + b[1] * p1[1] + b[2] * p2[1],
                b[0] * p0[2] + b[1] * p1[2] + b[2] * p2[2],
            ];
            let aw = a * w;
            for i in 0..3 {
                for j in 0..3 {
                    s2[i][j] += aw * u[i] * u[j];
                    for k in 0..3 {
                        s3[i][j][k] += aw * u[i] * u[j] * u[k];
                    }
                }
            }
        }
    }
    if a_tot > 0.0 {
        for i in 0..3 {
            for j in 0..3 {
                s2[i][j] /= a_tot;
                for k in 0..3 {
                    s3[i][j][k] /= a_tot;
                }
            }
        }
    }
    (a_tot, c, s2, s3)
}

/// The extent of `x` along `axis`: `max - min` of that coordinate (`-inf` for no nodes). The
/// rest mesh's is `l_rest`, the unit of `stop.max_stretch`; a state's is its `l`.
pub fn extent(x: &[Vec3], axis: usize) -> f64 {
    let (lo, hi) = x.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[axis]), hi.max(p[axis])));
    hi - lo
}

/// The node centroid (the origin for no nodes).
pub fn centroid(x: &[Vec3]) -> Vec3 {
    let mut c = [0.0; 3];
    for p in x {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    let n = x.len().max(1) as f64;
    [c[0] / n, c[1] / n, c[2] / n]
}

/// Translate every node by `c`.
pub fn shift(x: &mut [Vec3], c: Vec3) {
    for q in x.iter_mut() {
        for k in 0..3 {
            q[k] += c[k];
        }
    }
}

/// Everything but `t`, `step`, `h`, energies and speeds (which the caller knows): the shape.
pub fn measure_shape(x: &[Vec3], tris: &[[usize; 3]], rest_area: f64, axis: usize) -> Observables {
    let mut o = Observables::default();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in x {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    o.lx = hi[0] - lo[0];
    o.ly = hi[1] - lo[1];
    o.lz = hi[2] - lo[2];
    o.l = hi[axis] - lo[axis];
    o.dmax = max_pair_distance(x);
    let (a, c, s2, s3) = moments(x, tris);
    o.area = a;
    o.area_ratio = if rest_area > 0.0 { a / rest_area } else { f64::NAN };

    let m = nalgebra::Matrix3::from_fn(|i, j| s2[i][j]);
    let eig = nalgebra::SymmetricEigen::new(m);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| eig.eigenvalues[j].partial_cmp(&eig.eigenvalues[i]).unwrap_or(std::cmp::Ordering::Equal));
    let g: Vec<f64> = idx.iter().map(|&i| eig.eigenvalues[i]).collect();
    let e1 = eig.eigenvectors.column(idx[0]);
    let e3 = eig.eigenvectors.column(idx[2]);
    let deg = 180.0 / std::f64::consts::PI;
    let mut theta = e1[1].atan2(e1[0]) * deg;
    if theta > 90.0 {
        theta -= 180.0;
    }
    if theta <= -90.0 {
        theta += 180.0;
    }
    o.theta = theta;
    o.tilt = e1[2].abs().min(1.0).asin() * deg;
    o.normal_angle = e3[2].abs().min(1.0).acos() * deg;
    o.anisotropy = if g[0] + g[1] > 0.0 { (g[0] - g[1]) / (g[0] + g[1]) } else { 0.0 };

    let r2 = s2[0][0] + s2[1][1] + s2[2][2];
    let r = r2.sqrt();
    let mut mir = [0.0f64; 3];
    if r > 0.0 {
        for k in 0..3 {
            let mut m: f64 = c[k].abs() / r;
            for i in 0..3 {
                // second moments odd in k: exactly one index equals k
                if i != k {
                    m = m.max(s2[k][i].abs() / r2);
                }
            }
            // third moments: monomials u_a u_b u_c with an odd number of indices equal to k
            for a3 in 0..3 {
                for b3 in 0..3 {
                    for c3 in 0..3 {
                        let n = (a3 == k) as usize + (b3 == k) as usize + (c3 == k) as usize;
                        if n % 2 == 1 {
                            m = m.max(s3[a3][b3][c3].abs() / (r2 * r));
                        }
                    }
                }
            }
            mir[k] = m;
        }
    }
    o.mirror_x = mir[0];
    o.mirror_y = mir[1];
    o.mirror_z = mir[2];

    let n = [e3[0], e3[1], e3[2]];
    o.deflection = x
        .iter()
        .map(|p| {
            let u = sub(*p, c);
            (u[0] * n[0] + u[1] * n[1] + u[2] * n[2]).abs()
        })
        .fold(0.0, f64::max);
    o
}

/// The largest node-to-node distance (O(N^2), threaded; deterministic: max is exact).
pub fn max_pair_distance(x: &[Vec3]) -> f64 {
    use rayon::prelude::*;
    let d2 = x
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let mut m: f64 = 0.0;
            for q in &x[i + 1..] {
                let d = sub(*p, *q);
                m = m.max(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            }
            m
        })
        .reduce(|| 0.0, f64::max);
    d2.sqrt()
}

/// `[xx, yy, zz, xy]` of `sum_i (x_i - c) F_i^T` (`c` the node centroid; ordered sums).
pub fn force_dipole(x: &[Vec3], f: &[Vec3]) -> [f64; 4] {
    let n = x.len().max(1) as f64;
    let mut c = [0.0; 3];
    for p in x {
        for k in 0..3 {
            c[k] += p[k] / n;
        }
    }
    let mut d = [0.0; 4];
    for (p, g) in x.iter().zip(f) {
        let u = sub(*p, c);
        d[0] += u[0] * g[0];
        d[1] += u[1] * g[1];
        d[2] += u[2] * g[2];
        d[3] += u[0] * g[1];
    }
    d
}

/// `(vmax, resid)`: the largest node speed and the steady-state residual (see module docs).
pub fn speeds(x: &[Vec3], v: &[Vec3], rate: f64) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let mut vm = [0.0; 3];
    let mut c = [0.0; 3];
    for (p, u) in x.iter().zip(v) {
        for k in 0..3 {
            vm[k] += u[k] / n;
            c[k] += p[k] / n;
        }
    }
    let vmax = v.iter().map(|u| norm(*u)).fold(0.0, f64::max);
    let dv = v.iter().map(|u| norm(sub(*u, vm))).fold(0.0, f64::max);
    let rmax = x.iter().map(|p| norm(sub(*p, c))).fold(0.0, f64::max);
    let scale = rate * rmax;
    (vmax, if scale > 0.0 { dv / scale } else { f64::INFINITY })
}

/// The invariant subspaces of the dynamics that a state lies in, for the extensional flows
/// (each of their velocity fields is mirror symmetric about the coordinate planes, and the
/// forces and the mobility are equivariant under mirrors): a state that is flat at `z = 0`
/// stays flat (no out-of-plane instability can grow), and a state mirror symmetric about
/// `x = 0` or `y = 0` (as a set of nodes, the mesh included) keeps that symmetry (no
/// symmetry-breaking instability can grow, except from round-off). A steady state reached from
/// such a start may be a saddle of the full dynamics: it needs a perturbed start or the
/// eigenvalues of `lamina steady --eigs` before it is called stable. Tolerance: `1e-12` of the
/// sheet's size. Returns the names, e.g. `["z = 0 (flat)", "mirror x -> -x"]`.
pub fn invariant_subspaces(x: &[Vec3]) -> Vec<&'static str> {
    let r = x.iter().flat_map(|p| p.iter()).fold(0.0f64, |m, v| m.max(v.abs()));
    if r == 0.0 || x.is_empty() {
        return Vec::new();
    }
    let tol = 1e-12 * r;
    let mut out = Vec::new();
    if x.iter().all(|p| p[2].abs() <= tol) {
        out.push("z = 0 (flat)");
    }
    // mirror symmetry as a set: sort the nodes and their images by a grid key and compare
    let key = |p: &Vec3| -> [i64; 3] { std::array::from_fn(|k| (p[k] / (1e3 * tol)).round() as i64) };
    let mut orig: Vec<[i64; 3]> = x.iter().map(key).collect();
    orig.sort_unstable();
    for (axis, name) in [(0usize, "mirror x -> -x"), (1, "mirror y -> -y")] {
        let mut img: Vec<[i64; 3]> = x
            .iter()
            .map(|p| {
                let mut q = *p;
                q[axis] = -q[axis];
                key(&q)
            })
            .collect();
        img.sort_unstable();
        if img == orig {
            out.push(name);
        }
    }
    out
}
