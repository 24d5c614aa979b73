//! In-plane (membrane) elasticity of linear triangles: neo-Hookean and Yeoh.
//!
//! # Formulation (Charrier, Shrivastava & Wu 1989; Pappu & Bagchi 2008; the forces are checked
//! as `-grad E` by finite differences in `tests/elastic.rs`)
//! Each triangle deforms homogeneously. With rest nodes `X1, X2, X3` the rest frame is
//! `e1 = (X2 - X1)/|X2 - X1|`, `n` the unit normal, `e2 = n x e1`, and
//! `Dm = [[(X2-X1).e1, (X3-X1).e1], [(X2-X1).e2, (X3-X1).e2]]`, `A0 = det Dm / 2` (the rest
//! data stored per triangle are `Dm^-1` and `A0`). For current nodes `x1, x2, x3`:
//!
//! * deformation gradient (3x2) `F = [x2 - x1, x3 - x1] Dm^-1`, right Cauchy-Green `C = F^T F`;
//!   `det C = (l1 l2)^2` is the squared area ratio;
//! * incompressible sheet (`l3 = 1/(l1 l2)`): `I1 = tr C + 1/det C`;
//! * Yeoh: `W = G/2 (I1 - 3) + c G (I1 - 3)^3`, `W' = G/2 + 3 c G (I1 - 3)^2` (`c = 0`:
//!   neo-Hookean), `G = 1` here (the caller divides by `Ca`);
//! * second Piola-Kirchhoff stress `S = 2 W' (I - C^-1 / det C)`;
//! * nodal forces `f_a = -A0 F S gradN_a`, `gradN_2`, `gradN_3` the rows of `Dm^-1`,
//!   `f_1 = -f_2 - f_3`; these are exactly `-d(A0 W)/dx_a`.
//!
//! The energy is `sum A0 W`. The forces of a triangle sum to zero and have zero torque
//! (`W` depends on `C` only), and a rigid motion gives `C = I`, `S = 0`.
//! Small strains: shear modulus `G`, area-dilation modulus `3 G`. For a homogeneous stretch
//! with principal stretches `l1, l2` the Cauchy tension (force per current length) is
//! `T1 = G/(l1 l2) (l1^2 - 1/(l1 l2)^2) (1 + 6 c (I1 - 3)^2)` ([`tension`]); a free uniaxial
//! stretch has `l2 = l1^-1/2` ([`uniaxial_tension`]).
//!
//! # Failure criteria ([`ElementError`])
//! * non-finite: a current position, the energy or a force of the triangle is NaN or infinite;
//! * degenerate: the area ratio `l1 l2 = sqrt(det C)` is below [`MIN_AREA_RATIO`] (the
//!   incompressible laws diverge like `(l1 l2)^-2` there);
//! * inverted: the triangle's current normal has a negative dot product with the current normal
//!   of **every** neighbour across its interior edges (at least one neighbour): the triangle
//!   has folded over onto its neighbours (dihedral angle above 90 degrees on all its edges).
//!   The membrane energy itself cannot see this (it depends on `C`, which a reflection leaves
//!   unchanged), hence the explicit test. A single sharp fold along one edge is allowed.
//!   The check can be switched off with [`Membrane::set_inversion_check`].
//!
//! On any error, `out` is left untouched and the error names the lowest-numbered failing
//! triangle.
//!
//! # Performance and determinism
//! Per-triangle forces are computed in parallel (rayon) into a reused buffer, then each node
//! gathers its contributions over a precomputed node -> (triangle, corner) list in a fixed
//! order; energies are summed in fixed-size chunks in order. The result is bitwise identical
//! for every thread count.

use crate::model::dual::{seed, vdot, vsub, Real, V3};
use crate::model::mesh::{Mesh, MeshError};
use crate::vec3::{cross, dot, sub};
use crate::Vec3;
use rayon::prelude::*;
use std::sync::Mutex;

/// Constitutive law (`G = 1`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Law {
    /// `W = (I1 - 3)/2`.
    NeoHookean,
    /// `W = (I1 - 3)/2 + c (I1 - 3)^3`, `c >= 0` (strain hardening).
    Yeoh { c: f64 },
}

impl Law {
    /// The Yeoh cubic coefficient (0 for neo-Hookean).
    pub fn c(self) -> f64 {
        match self {
            Law::NeoHookean => 0.0,
            Law::Yeoh { c } => c,
        }
    }
    /// Energy density `W(I1)` (per unit rest area, `G = 1`).
    #[inline]
    pub fn w(self, i1: f64) -> f64 {
        let d = i1 - 3.0;
        0.5 * d + self.c() * d * d * d
    }
    /// `dW/dI1`.
    #[inline]
    pub fn dw(self, i1: f64) -> f64 {
        let d = i1 - 3.0;
        0.5 + 3.0 * self.c() * d * d
    }
}

/// A triangle whose forces cannot be evaluated (criteria in the module docs).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ElementError {
    #[error("triangle {tri} (nodes {nodes:?}) is degenerate: its area shrank to {ratio:.3e} of its rest area (limit {MIN_AREA_RATIO:e})")]
    Degenerate { tri: usize, nodes: [usize; 3], ratio: f64 },
    #[error("triangle {tri} (nodes {nodes:?}) is inverted: its normal points against all its neighbours' normals")]
    Inverted { tri: usize, nodes: [usize; 3] },
    #[error("triangle {tri} (nodes {nodes:?}): non-finite {what}")]
    NonFinite { tri: usize, nodes: [usize; 3], what: &'static str },
    #[error("membrane of {expected} nodes given {got} positions/forces")]
    Length { expected: usize, got: usize },
}

/// Smallest allowed area ratio `l1 l2` of a triangle.
pub const MIN_AREA_RATIO: f64 = 1e-4;

/// Triangles per chunk in the parallel loops (fixed: part of the determinism).
const CHUNK: usize = 512;

#[derive(Clone, Copy, Debug)]
struct Rest {
    /// `Dm^-1`, row-major.
    dinv: [[f64; 2]; 2],
    a0: f64,
}

#[derive(Clone, Copy, Default)]
struct TriOut {
    f: [Vec3; 3],
    n: Vec3,
}

/// The membrane of a mesh: per-triangle rest data and assembly lists.
pub struct Membrane {
    law: Law,
    tris: Vec<[usize; 3]>,
    rest: Vec<Rest>,
    /// Neighbour across edge k (nodes k, k+1), `usize::MAX` on the free edge.
    nbr: Vec<[usize; 3]>,
    /// CSR node -> (triangle, corner), in increasing triangle order.
    node_start: Vec<usize>,
    node_entries: Vec<(u32, u8)>,
    check_inversion: bool,
    scratch: Mutex<Vec<TriOut>>,
}

impl Clone for Membrane {
    fn clone(&self) -> Self {
        Membrane {
            law: self.law,
            tris: self.tris.clone(),
            rest: self.rest.clone(),
            nbr: self.nbr.clone(),
            node_start: self.node_start.clone(),
            node_entries: self.node_entries.clone(),
            check_inversion: self.check_inversion,
            scratch: Mutex::new(Vec::new()),
        }
    }
}

impl std::fmt::Debug for Membrane {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Membrane")
            .field("law", &self.law)
            .field("n_tris", &self.tris.len())
            .field("n_nodes", &self.n_nodes())
            .finish()
    }
}

/// Right Cauchy-Green tensor `(c00, c01, c11)` and the columns of `F` for one triangle.
#[inline]
fn kinematics(r: &Rest, x1: Vec3, x2: Vec3, x3: Vec3) -> ([Vec3; 2], [f64; 3]) {
    let a = sub(x2, x1);
    let b = sub(x3, x1);
    let d = r.dinv;
    let mut f0 = [0.0; 3];
    let mut f1 = [0.0; 3];
    for k in 0..3 {
        f0[k] = a[k] * d[0][0] + b[k] * d[1][0];
        f1[k] = a[k] * d[0][1] + b[k] * d[1][1];
    }
    ([f0, f1], [dot(f0, f0), dot(f0, f1), dot(f1, f1)])
}

impl Membrane {
    /// Precompute the rest data of `mesh` (which should have passed [`Mesh::validate`]); an
    /// error names a triangle with an out-of-range index or zero rest area.
    pub fn new(mesh: &Mesh, law: Law) -> Result<Membrane, MeshError> {
        if let Law::Yeoh { c } = law {
            if !(c.is_finite() && c >= 0.0) {
                return Err(MeshError::YeohCoefficient { c });
            }
        }
        let n = mesh.nodes.len();
        if mesh.tris.len() >= u32::MAX as usize {
            return Err(MeshError::Invalid("too many triangles".into()));
        }
        let mut rest = Vec::with_capacity(mesh.tris.len());
        for (ti, t) in mesh.tris.iter().enumerate() {
            if t.iter().any(|&v| v >= n) {
                return Err(MeshError::Invalid(format!("triangle {ti} {t:?}: node index out of range ({n} nodes)")));
            }
            let (p1, p2, p3) = (mesh.nodes[t[0]], mesh.nodes[t[1]], mesh.nodes[t[2]]);
            let a = sub(p2, p1);
            let b = sub(p3, p1);
            let la = dot(a, a).sqrt();
            let nrm = cross(a, b);
            let ln = dot(nrm, nrm).sqrt();
            if !(la > 0.0 && ln > 1e-12 * la * la && ln.is_finite()) {
                return Err(MeshError::Invalid(format!("triangle {ti} {t:?} has zero rest area")));
            }
            let e1 = [a[0] / la, a[1] / la, a[2] / la];
            let nn = [nrm[0] / ln, nrm[1] / ln, nrm[2] / ln];
            let e2 = cross(nn, e1);
            let dm = [[la, dot(b, e1)], [0.0, dot(b, e2)]];
            let det = dm[0][0] * dm[1][1] - dm[0][1] * dm[1][0];
            let dinv = [[dm[1][1] / det, -dm[0][1] / det], [-dm[1][0] / det, dm[0][0] / det]];
            rest.push(Rest { dinv, a0: 0.5 * det });
        }
        // Node -> (triangle, corner), in triangle order.
        let mut count = vec![0usize; n + 1];
        for t in &mesh.tris {
            for &v in t {
                count[v + 1] += 1;
            }
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let node_start = count.clone();
        let mut fill = count;
        let mut node_entries = vec![(0u32, 0u8); 3 * mesh.tris.len()];
        for (ti, t) in mesh.tris.iter().enumerate() {
            for (k, &v) in t.iter().enumerate() {
                node_entries[fill[v]] = (ti as u32, k as u8);
                fill[v] += 1;
            }
        }
        // Neighbours across edges.
        let mut nbr = vec![[usize::MAX; 3]; mesh.tris.len()];
        let mut half: Vec<(usize, usize, usize, usize)> = Vec::with_capacity(3 * mesh.tris.len());
        for (ti, t) in mesh.tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                half.push((a.min(b), a.max(b), ti, k));
            }
        }
        half.par_sort_unstable();
        let mut s = 0;
        while s < half.len() {
            let mut e = s + 1;
            while e < half.len() && half[e].0 == half[s].0 && half[e].1 == half[s].1 {
                e += 1;
            }
            if e - s == 2 {
                let (p, q) = (half[s], half[s + 1]);
                nbr[p.2][p.3] = q.2;
                nbr[q.2][q.3] = p.2;
            }
            s = e;
        }
        Ok(Membrane {
            law,
            tris: mesh.tris.clone(),
            rest,
            nbr,
            node_start,
            node_entries,
            check_inversion: true,
            scratch: Mutex::new(Vec::new()),
        })
    }

    /// The constitutive law.
    pub fn law(&self) -> Law {
        self.law
    }

    /// Number of nodes the membrane expects.
    pub fn n_nodes(&self) -> usize {
        self.node_start.len() - 1
    }

    /// Rest areas of the triangles.
    pub fn rest_areas(&self) -> Vec<f64> {
        self.rest.iter().map(|r| r.a0).collect()
    }

    /// Switch the inversion test on or off (on by default).
    pub fn set_inversion_check(&mut self, on: bool) {
        self.check_inversion = on;
    }

    fn check_len(&self, n: usize) -> Result<(), ElementError> {
        if n != self.n_nodes() {
            return Err(ElementError::Length { expected: self.n_nodes(), got: n });
        }
        Ok(())
    }

    /// Forces and energy of triangle `ti`; the normal (twice the vector area).
    #[inline]
    fn element(&self, ti: usize, x: &[Vec3]) -> Result<(TriOut, f64), ElementError> {
        let t = self.tris[ti];
        let r = &self.rest[ti];
        let (x1, x2, x3) = (x[t[0]], x[t[1]], x[t[2]]);
        let ([f0, f1], [c00, c01, c11]) = kinematics(r, x1, x2, x3);
        let j2 = c00 * c11 - c01 * c01;
        if !j2.is_finite() {
            return Err(ElementError::NonFinite { tri: ti, nodes: t, what: "positions" });
        }
        if j2 < MIN_AREA_RATIO * MIN_AREA_RATIO {
            return Err(ElementError::Degenerate { tri: ti, nodes: t, ratio: j2.max(0.0).sqrt() });
        }
        let inv_j2 = 1.0 / j2;
        let i1 = c00 + c11 + inv_j2;
        let w = self.law.w(i1);
        let dw2 = 2.0 * self.law.dw(i1);
        let k = inv_j2 * inv_j2;
        // S = 2 W' (I - C^-1 / det C), C^-1 = [[c11, -c01], [-c01, c00]] / det C.
        let s00 = dw2 * (1.0 - c11 * k);
        let s01 = dw2 * (c01 * k);
        let s11 = dw2 * (1.0 - c00 * k);
        // P = F S (3x2): columns p0, p1.
        let mut p0 = [0.0; 3];
        let mut p1 = [0.0; 3];
        for d in 0..3 {
            p0[d] = f0[d] * s00 + f1[d] * s01;
            p1[d] = f0[d] * s01 + f1[d] * s11;
        }
        let g = r.dinv;
        let a0 = r.a0;
        let mut out = TriOut::default();
        for d in 0..3 {
            let fa = -a0 * (p0[d] * g[0][0] + p1[d] * g[0][1]);
            let fb = -a0 * (p0[d] * g[1][0] + p1[d] * g[1][1]);
            out.f[1][d] = fa;
            out.f[2][d] = fb;
            out.f[0][d] = -fa - fb;
        }
        out.n = cross(sub(x2, x1), sub(x3, x1));
        let e = a0 * w;
        if !e.is_finite() || !out.f.iter().flatten().all(|v| v.is_finite()) {
            return Err(ElementError::NonFinite { tri: ti, nodes: t, what: "force or energy" });
        }
        Ok((out, e))
    }

    #[inline]
    fn inverted(&self, ti: usize, normal: impl Fn(usize) -> Vec3) -> bool {
        let n0 = normal(ti);
        let mut any = false;
        for &u in &self.nbr[ti] {
            if u != usize::MAX {
                any = true;
                if dot(n0, normal(u)) >= 0.0 {
                    return false;
                }
            }
        }
        any
    }

    /// Adds the membrane forces (shear modulus G = 1; the caller divides by Ca) to `out`;
    /// returns the elastic energy. `out` is untouched on error.
    pub fn add_forces(&self, x: &[Vec3], out: &mut [Vec3]) -> Result<f64, ElementError> {
        self.check_len(x.len())?;
        self.check_len(out.len())?;
        let nt = self.tris.len();
        let mut own;
        let mut guard = self.scratch.try_lock();
        let buf: &mut Vec<TriOut> = match guard.as_mut() {
            Ok(g) => g,
            Err(_) => {
                own = Vec::new();
                &mut own
            }
        };
        buf.resize(nt, TriOut::default());
        let chunks: Vec<Result<f64, ElementError>> = buf
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut e = 0.0;
                for (k, slot) in chunk.iter_mut().enumerate() {
                    let (o, ek) = self.element(c * CHUNK + k, x)?;
                    *slot = o;
                    e += ek;
                }
                Ok(e)
            })
            .collect();
        let mut energy = 0.0;
        for r in chunks {
            energy += r?;
        }
        let buf: &Vec<TriOut> = buf;
        if self.check_inversion {
            if let Some(ti) = (0..nt).into_par_iter().find_first(|&ti| self.inverted(ti, |u| buf[u].n)) {
                return Err(ElementError::Inverted { tri: ti, nodes: self.tris[ti] });
            }
        }
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let mut acc = [0.0; 3];
            for &(t, k) in &self.node_entries[self.node_start[i]..self.node_start[i + 1]] {
                let f = buf[t as usize].f[k as usize];
                acc[0] += f[0];
                acc[1] += f[1];
                acc[2] += f[2];
            }
            o[0] += acc[0];
            o[1] += acc[1];
            o[2] += acc[2];
        });
        Ok(energy)
    }

    /// The membrane forces alone (a new vector), and the energy.
    pub fn forces(&self, x: &[Vec3]) -> Result<(Vec<Vec3>, f64), ElementError> {
        let mut f = vec![[0.0; 3]; x.len()];
        let e = self.add_forces(x, &mut f)?;
        Ok((f, e))
    }

    /// The elastic energy `sum A0 W` (same checks as [`Membrane::add_forces`]).
    pub fn energy(&self, x: &[Vec3]) -> Result<f64, ElementError> {
        self.check_len(x.len())?;
        let nt = self.tris.len();
        let nchunks = nt.div_ceil(CHUNK);
        let chunks: Vec<Result<f64, ElementError>> = (0..nchunks)
            .into_par_iter()
            .map(|c| {
                let mut e = 0.0;
                for ti in c * CHUNK..((c + 1) * CHUNK).min(nt) {
                    e += self.element(ti, x)?.1;
                }
                Ok(e)
            })
            .collect();
        let mut energy = 0.0;
        for r in chunks {
            energy += r?;
        }
        if self.check_inversion {
            let normal = |u: usize| {
                let t = self.tris[u];
                cross(sub(x[t[1]], x[t[0]]), sub(x[t[2]], x[t[0]]))
            };
            if let Some(ti) = (0..nt).into_par_iter().find_first(|&ti| self.inverted(ti, normal)) {
                return Err(ElementError::Inverted { tri: ti, nodes: self.tris[ti] });
            }
        }
        Ok(energy)
    }

    /// Principal stretches `[l1, l2]` (`l1 >= l2`) of every triangle, for output (non-finite
    /// positions give NaN).
    pub fn stretches(&self, x: &[Vec3]) -> Vec<[f64; 2]> {
        (0..self.tris.len())
            .into_par_iter()
            .map(|ti| {
                let t = self.tris[ti];
                match (x.get(t[0]), x.get(t[1]), x.get(t[2])) {
                    (Some(&a), Some(&b), Some(&c)) => {
                        let (_, [c00, c01, c11]) = kinematics(&self.rest[ti], a, b, c);
                        principal(c00, c01, c11)
                    }
                    _ => [f64::NAN; 2],
                }
            })
            .collect()
    }

    /// Per-triangle energy densities `W` (per unit rest area), for output.
    pub fn energy_densities(&self, x: &[Vec3]) -> Vec<f64> {
        (0..self.tris.len())
            .into_par_iter()
            .map(|ti| {
                let t = self.tris[ti];
                match (x.get(t[0]), x.get(t[1]), x.get(t[2])) {
                    (Some(&a), Some(&b), Some(&c)) => {
                        let (_, [c00, c01, c11]) = kinematics(&self.rest[ti], a, b, c);
                        self.law.w(c00 + c11 + 1.0 / (c00 * c11 - c01 * c01))
                    }
                    _ => f64::NAN,
                }
            })
            .collect()
    }
}

/// Principal stretches of `C = [[c00, c01], [c01, c11]]`, larger first.
fn principal(c00: f64, c01: f64, c11: f64) -> [f64; 2] {
    let m = 0.5 * (c00 + c11);
    let d = (0.25 * (c00 - c11) * (c00 - c11) + c01 * c01).sqrt();
    let l1 = (m + d).max(0.0).sqrt();
    // Smaller eigenvalue via det / larger one: no cancellation.
    let det = c00 * c11 - c01 * c01;
    let l2 = if m + d > 0.0 { (det / (m + d)).max(0.0).sqrt() } else { 0.0 };
    [l1, l2]
}

/// Cauchy tension (force per current length, `G = 1`) along principal direction 1 for
/// principal stretches `l1, l2`: `T1 = 1/(l1 l2) (l1^2 - 1/(l1 l2)^2) 2 W'`, with
/// `2 W' = 1 + 6 c (I1 - 3)^2` (the principal Cauchy stress of `S` above, `F S F^T / (l1 l2)`).
pub fn tension(law: Law, l1: f64, l2: f64) -> f64 {
    let j = l1 * l2;
    let i1 = l1 * l1 + l2 * l2 + 1.0 / (j * j);
    2.0 * law.dw(i1) / j * (l1 * l1 - 1.0 / (j * j))
}

/// Tension for a free uniaxial stretch (`T2 = 0`, hence `l2 = l1^-1/2`).
pub fn uniaxial_tension(law: Law, l1: f64) -> f64 {
    tension(law, l1, 1.0 / l1.sqrt())
}

/// The nodal forces of one triangle over [`Real`] (the formulas of the module docs, without the
/// failure checks): `[f1, f2, f3]` for current nodes `x`, rest data `dinv = Dm^-1`, `a0`, and the
/// Yeoh coefficient `c`. With [`crate::model::dual::Dual`] positions it returns the forces' directional derivatives.
#[inline]
pub fn tri_forces_generic<S: Real>(dinv: [[f64; 2]; 2], a0: f64, c: f64, x: [V3<S>; 3]) -> [V3<S>; 3] {
    let a = vsub(x[1], x[0]);
    let b = vsub(x[2], x[0]);
    let d = dinv;
    let f0: V3<S> = std::array::from_fn(|k| a[k].scale(d[0][0]) + b[k].scale(d[1][0]));
    let f1: V3<S> = std::array::from_fn(|k| a[k].scale(d[0][1]) + b[k].scale(d[1][1]));
    let (c00, c01, c11) = (vdot(f0, f0), vdot(f0, f1), vdot(f1, f1));
    let j2 = c00 * c11 - c01 * c01;
    let one = S::cst(1.0);
    let inv_j2 = one / j2;
    let dd = c00 + c11 + inv_j2 - S::cst(3.0);
    // 2 W' = 1 + 6 c (I1 - 3)^2
    let dw2 = one + (dd * dd).scale(6.0 * c);
    let k = inv_j2 * inv_j2;
    let s00 = dw2 * (one - c11 * k);
    let s01 = dw2 * (c01 * k);
    let s11 = dw2 * (one - c00 * k);
    let p0: V3<S> = std::array::from_fn(|q| f0[q] * s00 + f1[q] * s01);
    let p1: V3<S> = std::array::from_fn(|q| f0[q] * s01 + f1[q] * s11);
    let fa: V3<S> = std::array::from_fn(|q| -(p0[q].scale(d[0][0]) + p1[q].scale(d[0][1])).scale(a0));
    let fb: V3<S> = std::array::from_fn(|q| -(p0[q].scale(d[1][0]) + p1[q].scale(d[1][1])).scale(a0));
    let f_1: V3<S> = std::array::from_fn(|q| -fa[q] - fb[q]);
    [f_1, fa, fb]
}

impl Membrane {
    /// The triangles (node indices).
    pub fn tris(&self) -> &[[usize; 3]] {
        &self.tris
    }

    /// `out += (dF/dx) w`: the exact directional derivative of the membrane forces at `x` along
    /// `w` (forward-mode dual numbers through [`tri_forces_generic`]; `G = 1`). The caller has
    /// checked `x` with [`Membrane::add_forces`]; no failure checks here.
    pub fn add_force_jvp(&self, x: &[Vec3], w: &[Vec3], out: &mut [Vec3]) {
        let nt = self.tris.len();
        let c = self.law.c();
        let mut buf = vec![[[0.0; 3]; 3]; nt];
        buf.par_chunks_mut(CHUNK).enumerate().for_each(|(ci, chunk)| {
            for (k, slot) in chunk.iter_mut().enumerate() {
                let ti = ci * CHUNK + k;
                let t = self.tris[ti];
                let r = &self.rest[ti];
                let xd = [seed(x[t[0]], w[t[0]]), seed(x[t[1]], w[t[1]]), seed(x[t[2]], w[t[2]])];
                let f = tri_forces_generic(r.dinv, r.a0, c, xd);
                *slot = std::array::from_fn(|a| std::array::from_fn(|q| f[a][q].d));
            }
        });
        gather(&self.node_start, &self.node_entries, &buf, out);
    }

    /// The element stiffness `dF/dx` of every triangle at `x` as `(row, col, value)` triplets in
    /// global degrees of freedom (`3 node + component`), element by element in order.
    pub fn stiffness_triplets(&self, x: &[Vec3]) -> Vec<(usize, usize, f64)> {
        let c = self.law.c();
        let per: Vec<Vec<(usize, usize, f64)>> = (0..self.tris.len())
            .into_par_iter()
            .map(|ti| {
                let t = self.tris[ti];
                let r = &self.rest[ti];
                let mut out = Vec::with_capacity(81);
                for col in 0..9 {
                    let mut w = [[0.0; 3]; 3];
                    w[col / 3][col % 3] = 1.0;
                    let xd = [seed(x[t[0]], w[0]), seed(x[t[1]], w[1]), seed(x[t[2]], w[2])];
                    let f = tri_forces_generic(r.dinv, r.a0, c, xd);
                    for row in 0..9 {
                        let v = f[row / 3][row % 3].d;
                        if v != 0.0 {
                            out.push((3 * t[row / 3] + row % 3, 3 * t[col / 3] + col % 3, v));
                        }
                    }
                }
                out
            })
            .collect();
        per.into_iter().flatten().collect()
    }
}

/// `out[i] += sum of buf[e][k]` over the node's (element, corner) entries, in their fixed order.
pub(crate) fn gather<const K: usize>(
    node_start: &[usize],
    node_entries: &[(u32, u8)],
    buf: &[[Vec3; K]],
    out: &mut [Vec3],
) {
    let n = node_start.len() - 1;
    out[..n].par_iter_mut().enumerate().for_each(|(i, o)| {
        let mut acc = [0.0; 3];
        for &(e, k) in &node_entries[node_start[i]..node_start[i + 1]] {
            let f = buf[e as usize][k as usize];
            acc[0] += f[0];
            acc[1] += f[1];
            acc[2] += f[2];
        }
        o[0] += acc[0];
        o[1] += acc[1];
        o[2] += acc[2];
    });
}
