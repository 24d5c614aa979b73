//! Out-of-plane bending: the dihedral-angle model of Kantor & Nelson as used by Fedosov,
//! Caswell & Karniadakis (2010) and the paper,
//! `E_b = sum over interior edges k_b [1 - cos(t - t0)]`, with `t0 = 0` (flat rest state).
//!
//! # Formula (Fedosov, Caswell & Karniadakis 2010; checked as `-grad E` by finite differences in `tests/elastic.rs`)
//! For a hinge with wing nodes 1 and 4 and shared edge 2-3, triangles (1,2,3) and (4,3,2)
//! (both with the mesh's orientation), `xij = xi - xj`:
//! `xi = x21 x x31`, `zeta = x34 x x24` (twice the triangles' vector areas),
//! `cos t = xi.zeta / (|xi| |zeta|)`, `beta = k_b sin(t - t0) / sin t`, which for `t0 = 0` is
//! exactly `k_b` (so there is no `0/0` at `t -> 0`: the flat sheet is a regular point);
//! `b11 = -beta cos t / |xi|^2`, `b12 = beta / (|xi| |zeta|)`, `b22 = -beta cos t / |zeta|^2`,
//! * `f1 = b11 xi x x32 + b12 zeta x x32`
//! * `f2 = b11 xi x x13 + b12 (xi x x34 + zeta x x13) + b22 zeta x x34`
//! * `f3 = b11 xi x x21 + b12 (xi x x42 + zeta x x21) + b22 zeta x x42`
//! * `f4 = b12 xi x x23 + b22 zeta x x23`
//!
//! which is `-grad E` with `E = k_b (1 - n1.n2)`, `n1, n2` the unit normals. The energy is
//! evaluated as `k_b |n1 - n2|^2 / 2` (the same quantity without the cancellation of
//! `1 - cos t` for small angles).
//!
//! Only `t0 = 0` is implemented: the paper's sheets are flat at rest. A mesh read from a file
//! that is not flat still gets `t0 = 0` (its rest shape is then not stress free in bending).
//! A hinge with a collapsed triangle (`|xi| = 0` or `|zeta| = 0`) contributes nothing; the
//! membrane reports such a triangle as degenerate.
//!
//! # The bending constant
//! [`kb_from_bending_modulus`] is the paper's `k_b = sqrt(3) (2 K_B + Kbar_B)` with
//! `Kbar_B = (nu - 1) K_B`, `nu = 1/2`, i.e. `k_b = (3 sqrt(3)/2) K_B`. Caveat: this relation
//! comes from matching the Helfrich energy of a *sphere* (Fedosov 2010). On a cylinder the
//! discrete dihedral energy of a regular triangulation corresponds to an effective modulus
//! `(sqrt(3)/2) k_b`, not `K_B`; we use the paper's formula literally to reproduce it.
//!
//! # Performance and determinism
//! Per-hinge forces in parallel into a reused buffer, then a per-node gather over a
//! precomputed node -> (hinge, slot) list in fixed order; energies summed in fixed chunks in
//! order: bitwise identical for every thread count.

use crate::model::dual::{seed, vaxpy2, vcross, vdot, vsub, Real, V3};
use crate::model::mesh::Mesh;
use crate::vec3::{axpy2, cross, dot, sub};
use crate::Vec3;
use rayon::prelude::*;
use std::sync::Mutex;

/// `k_b = sqrt(3) (2 K_B + Kbar_B)` with `Kbar_B = (nu - 1) K_B`, `nu = 1/2`:
/// `k_b = 3 sqrt(3) / 2 K_B ~ 2.598 K_B` (see the module docs for the caveat).
pub fn kb_from_bending_modulus(k_bending: f64) -> f64 {
    let nu = 0.5;
    let kbar = (nu - 1.0) * k_bending;
    3f64.sqrt() * (2.0 * k_bending + kbar)
}

const CHUNK: usize = 512;

/// Dihedral bending of a mesh's interior edges.
pub struct Bending {
    k_b: f64,
    hinges: Vec<[usize; 4]>,
    node_start: Vec<usize>,
    node_entries: Vec<(u32, u8)>,
    scratch: Mutex<Vec<[Vec3; 4]>>,
}

impl Clone for Bending {
    fn clone(&self) -> Self {
        Bending {
            k_b: self.k_b,
            hinges: self.hinges.clone(),
            node_start: self.node_start.clone(),
            node_entries: self.node_entries.clone(),
            scratch: Mutex::new(Vec::new()),
        }
    }
}

impl std::fmt::Debug for Bending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bending").field("k_b", &self.k_b).field("n_hinges", &self.hinges.len()).finish()
    }
}

/// Forces on the four hinge nodes and the hinge energy, `t0 = 0`.
#[inline]
pub fn hinge_forces(k_b: f64, x1: Vec3, x2: Vec3, x3: Vec3, x4: Vec3) -> ([Vec3; 4], f64) {
    let x21 = sub(x2, x1);
    let x31 = sub(x3, x1);
    let x34 = sub(x3, x4);
    let x24 = sub(x2, x4);
    let xi = cross(x21, x31);
    let zeta = cross(x34, x24);
    let lxi2 = dot(xi, xi);
    let lze2 = dot(zeta, zeta);
    if !(lxi2 > 0.0 && lze2 > 0.0) {
        return ([[0.0; 3]; 4], 0.0);
    }
    let lxi = lxi2.sqrt();
    let lze = lze2.sqrt();
    let cos_t = dot(xi, zeta) / (lxi * lze);
    // t0 = 0: beta = k_b sin(t)/sin(t) = k_b exactly.
    let beta = k_b;
    let b11 = -beta * cos_t / lxi2;
    let b12 = beta / (lxi * lze);
    let b22 = -beta * cos_t / lze2;
    let x32 = sub(x3, x2);
    let x13 = sub(x1, x3);
    let x42 = sub(x4, x2);
    let x23 = sub(x2, x3);
    let f1 = axpy2(b11, cross(xi, x32), b12, cross(zeta, x32));
    let a2 = axpy2(b11, cross(xi, x13), b12, cross(xi, x34));
    let f2 = axpy2(1.0, a2, 1.0, axpy2(b12, cross(zeta, x13), b22, cross(zeta, x34)));
    let a3 = axpy2(b11, cross(xi, x21), b12, cross(xi, x42));
    let f3 = axpy2(1.0, a3, 1.0, axpy2(b12, cross(zeta, x21), b22, cross(zeta, x42)));
    let f4 = axpy2(b12, cross(xi, x23), b22, cross(zeta, x23));
    let n1 = [xi[0] / lxi, xi[1] / lxi, xi[2] / lxi];
    let n2 = [zeta[0] / lze, zeta[1] / lze, zeta[2] / lze];
    let d = sub(n1, n2);
    ([f1, f2, f3, f4], 0.5 * k_b * dot(d, d))
}

impl Bending {
    /// Bending of every interior edge of `mesh` (its [`Mesh::hinges`]) with constant `k_b`
    /// (in units of `G a^2`; see [`kb_from_bending_modulus`]).
    pub fn new(mesh: &Mesh, k_b: f64) -> Bending {
        let hinges = mesh.hinges();
        let n = mesh.nodes.len();
        let mut count = vec![0usize; n + 1];
        for h in &hinges {
            for &v in h {
                count[v + 1] += 1;
            }
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let node_start = count.clone();
        let mut fill = count;
        let mut node_entries = vec![(0u32, 0u8); 4 * hinges.len()];
        for (hi, h) in hinges.iter().enumerate() {
            for (k, &v) in h.iter().enumerate() {
                node_entries[fill[v]] = (hi as u32, k as u8);
                fill[v] += 1;
            }
        }
        Bending { k_b, hinges, node_start, node_entries, scratch: Mutex::new(Vec::new()) }
    }

    /// The bending constant.
    pub fn k_b(&self) -> f64 {
        self.k_b
    }

    /// The hinges `[w1, a, b, w2]` (see [`Mesh::hinges`]).
    pub fn hinges(&self) -> &[[usize; 4]] {
        &self.hinges
    }

    /// Adds the bending forces to `out`; returns the bending energy. Positions and `out` must
    /// have one entry per mesh node (shorter slices panic: a programming error).
    pub fn add_forces(&self, x: &[Vec3], out: &mut [Vec3]) -> f64 {
        let n = self.node_start.len() - 1;
        assert!(x.len() >= n && out.len() >= n, "Bending::add_forces: {n} nodes expected");
        let nh = self.hinges.len();
        let mut own;
        let mut guard = self.scratch.try_lock();
        let buf: &mut Vec<[Vec3; 4]> = match guard.as_mut() {
            Ok(g) => g,
            Err(_) => {
                own = Vec::new();
                &mut own
            }
        };
        buf.resize(nh, [[0.0; 3]; 4]);
        let k_b = self.k_b;
        let hinges = &self.hinges;
        let chunks: Vec<f64> = buf
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut e = 0.0;
                for (k, slot) in chunk.iter_mut().enumerate() {
                    let h = hinges[c * CHUNK + k];
                    let (f, eh) = hinge_forces(k_b, x[h[0]], x[h[1]], x[h[2]], x[h[3]]);
                    *slot = f;
                    e += eh;
                }
                e
            })
            .collect();
        let buf: &Vec<[Vec3; 4]> = buf;
        out[..n].par_iter_mut().enumerate().for_each(|(i, o)| {
            let mut acc = [0.0; 3];
            for &(h, k) in &self.node_entries[self.node_start[i]..self.node_start[i + 1]] {
                let f = buf[h as usize][k as usize];
                acc[0] += f[0];
                acc[1] += f[1];
                acc[2] += f[2];
            }
            o[0] += acc[0];
            o[1] += acc[1];
            o[2] += acc[2];
        });
        chunks.iter().sum()
    }

    /// The bending energy `sum k_b (1 - cos t)`.
    pub fn energy(&self, x: &[Vec3]) -> f64 {
        let nh = self.hinges.len();
        let k_b = self.k_b;
        let chunks: Vec<f64> = (0..nh.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut e = 0.0;
                for hi in c * CHUNK..((c + 1) * CHUNK).min(nh) {
                    let h = self.hinges[hi];
                    e += hinge_energy(k_b, x[h[0]], x[h[1]], x[h[2]], x[h[3]]);
                }
                e
            })
            .collect();
        chunks.iter().sum()
    }
}

/// Energy of one hinge, `k_b (1 - n1.n2)`, as `k_b |n1 - n2|^2 / 2`.
#[inline]
pub fn hinge_energy(k_b: f64, x1: Vec3, x2: Vec3, x3: Vec3, x4: Vec3) -> f64 {
    let xi = cross(sub(x2, x1), sub(x3, x1));
    let zeta = cross(sub(x3, x4), sub(x2, x4));
    let (lxi, lze) = (dot(xi, xi).sqrt(), dot(zeta, zeta).sqrt());
    if !(lxi > 0.0 && lze > 0.0) {
        return 0.0;
    }
    let d = [xi[0] / lxi - zeta[0] / lze, xi[1] / lxi - zeta[1] / lze, xi[2] / lxi - zeta[2] / lze];
    0.5 * k_b * dot(d, d)
}

/// [`hinge_forces`] over [`Real`] (forces only): with [`crate::model::dual::Dual`] positions it gives
/// the forces' exact directional derivatives (the Hessian action of the bending energy).
#[inline]
pub fn hinge_forces_generic<S: Real>(k_b: f64, x: [V3<S>; 4]) -> [V3<S>; 4] {
    let [x1, x2, x3, x4] = x;
    let x21 = vsub(x2, x1);
    let x31 = vsub(x3, x1);
    let x34 = vsub(x3, x4);
    let x24 = vsub(x2, x4);
    let xi = vcross(x21, x31);
    let zeta = vcross(x34, x24);
    let lxi2 = vdot(xi, xi);
    let lze2 = vdot(zeta, zeta);
    let zero = S::cst(0.0);
    if !(lxi2.val() > 0.0 && lze2.val() > 0.0) {
        return [[zero; 3]; 4];
    }
    let lxi = lxi2.sqrt();
    let lze = lze2.sqrt();
    let cos_t = vdot(xi, zeta) / (lxi * lze);
    let beta = S::cst(k_b);
    let b11 = -beta * cos_t / lxi2;
    let b12 = beta / (lxi * lze);
    let b22 = -beta * cos_t / lze2;
    let one = S::cst(1.0);
    let x32 = vsub(x3, x2);
    let x13 = vsub(x1, x3);
    let x42 = vsub(x4, x2);
    let x23 = vsub(x2, x3);
    let f1 = vaxpy2(b11, vcross(xi, x32), b12, vcross(zeta, x32));
    let a2 = vaxpy2(b11, vcross(xi, x13), b12, vcross(xi, x34));
    let f2 = vaxpy2(one, a2, one, vaxpy2(b12, vcross(zeta, x13), b22, vcross(zeta, x34)));
    let a3 = vaxpy2(b11, vcross(xi, x21), b12, vcross(xi, x42));
    let f3 = vaxpy2(one, a3, one, vaxpy2(b12, vcross(zeta, x21), b22, vcross(zeta, x42)));
    let f4 = vaxpy2(b12, vcross(xi, x23), b22, vcross(zeta, x23));
    [f1, f2, f3, f4]
}

impl Bending {
    /// `out += (dF_b/dx) w`, the exact directional derivative of the bending forces at `x`.
    pub fn add_force_jvp(&self, x: &[Vec3], w: &[Vec3], out: &mut [Vec3]) {
        if self.k_b == 0.0 {
            return;
        }
        let nh = self.hinges.len();
        let mut buf = vec![[[0.0; 3]; 4]; nh];
        let k_b = self.k_b;
        buf.par_chunks_mut(CHUNK).enumerate().for_each(|(ci, chunk)| {
            for (k, slot) in chunk.iter_mut().enumerate() {
                let h = self.hinges[ci * CHUNK + k];
                let xd = std::array::from_fn(|a| seed(x[h[a]], w[h[a]]));
                let f = hinge_forces_generic(k_b, xd);
                *slot = std::array::from_fn(|a| std::array::from_fn(|q| f[a][q].d));
            }
        });
        crate::model::material::gather(&self.node_start, &self.node_entries, &buf, out);
    }

    /// The hinge stiffness `dF_b/dx` at `x` as `(row, col, value)` triplets (global degrees of
    /// freedom `3 node + component`), hinge by hinge in order.
    pub fn stiffness_triplets(&self, x: &[Vec3]) -> Vec<(usize, usize, f64)> {
        if self.k_b == 0.0 {
            return Vec::new();
        }
        let k_b = self.k_b;
        let per: Vec<Vec<(usize, usize, f64)>> = (0..self.hinges.len())
            .into_par_iter()
            .map(|hi| {
                let h = self.hinges[hi];
                let mut out = Vec::with_capacity(144);
                for col in 0..12 {
                    let xd = std::array::from_fn(|a| {
                        let mut w = [0.0; 3];
                        if a == col / 3 {
                            w[col % 3] = 1.0;
                        }
                        seed(x[h[a]], w)
                    });
                    let f = hinge_forces_generic(k_b, xd);
                    for row in 0..12 {
                        let v = f[row / 3][row % 3].d;
                        if v != 0.0 {
                            out.push((3 * h[row / 3] + row % 3, 3 * h[col / 3] + col % 3, v));
                        }
                    }
                }
                out
            })
            .collect();
        per.into_iter().flatten().collect()
    }
}
