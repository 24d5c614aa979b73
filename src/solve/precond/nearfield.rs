//! The near-field mobility of the local preconditioner ([`super::local`]): a sparse
//! approximate inverse `Z ≈ M^-1` of the mobility over each node's neighbourhood.
//!
//! # Why
//! The old local part replaces the mobility `M` by its self term `m0 I`. That is right for a
//! mesh-scale force pattern only while the blob is about one spacing wide (`kappa l_min ≈ 2.18`,
//! the default rule). With a fixed blob on a finer mesh the neighbours within the blob move
//! almost as the node itself, and a mesh-scale pattern's mobility falls far below `m0`: on a
//! square lattice of spacing `h` (lattice sum of the regularized Stokeslet, in-plane component)
//! the checkerboard's mobility is 0.50 `m0` at `kappa h = 2.18`, 0.28 at 1.56, 0.055 at 1.09,
//! 0.0018 at 0.78 and 1e-6 at 0.55: the blob's Fourier transform `(1 + t) e^-t`,
//! `t = |xi|^2 / (4 kappa^2)`, decays like a Gaussian. `m0` then overestimates the stiff
//! operator `M K / Ca` on those modes by the inverse of these factors, and GMRES needs hundreds
//! of iterations per Newton step (validation/precond).
//!
//! # What
//! `Z` is a weighted overlapping additive Schwarz inverse of the mobility matrix
//! `M = [G(x_i - x_j)]` (symmetric positive definite for the regularized Stokeslet, whose blob
//! has a positive Fourier transform) on one patch per node (Dryja & Widlund; as an
//! approximate inverse: Benzi, J. Comput. Phys. 182 (2002) 418, sec. 5):
//!
//! `Z = sum_i R_i^T W_i M_i^-1 W_i R_i`,
//!
//! `R_i` the restriction to the patch `N_i` of node `i`, `M_i = M[N_i, N_i]` (`3 |N_i|` square,
//! the exact kernel between the nodes at the current state, inverted by a dense Cholesky
//! factorization) and `W_i` diagonal weights, `w_ij = phi(d_ij / rho_i) / sqrt(S_j)` with
//! `phi(t) = 1 - t^2` (a bump vanishing at the patch's rim, where the local inverse is least
//! accurate), `d_ij` the rest distance and `S_j = sum_i phi(d_ij / rho_i)^2` over the patches
//! holding `j`, so that `sum_i w_ij^2 = 1`. Hence:
//! * `Z` is symmetric positive definite (a sum of positive semidefinite terms, each node's own
//!   weight positive);
//! * with `M = m0 I` it is `I / m0`, the old local part, and a mode that `M` maps into one
//!   patch's interior (mesh-scale modes when the blob is wide) gets close to `M^-1`;
//! * it commutes with the mesh's symmetries (patches and weights are defined by distances, not
//!   by the node numbering), so a mirror-symmetric state stays mirror-symmetric under inexact
//!   Newton steps, as with the old part. (A factorized sparse approximate inverse, FSAI, cut
//!   the iterations about as well but depends on the node order; it moved a 4-ring Newton
//!   solve from rest onto the other, mesh-diagonal steady state.)
//!
//! The patch of `i`: every node reached from `i` through mesh edges within the rest distance
//! `rho_i = max(radius / kappa, 1.25 l_i)` of it, `l_i` its longest rest edge (so the patch
//! always holds the mesh neighbours, with a positive weight). So the pattern depends on the
//! mesh only (a refactorization at another state reuses it and gives bitwise the fresh result);
//! the values are the kernel's at the current state.
//!
//! Validity: kernels with a finite, positive self term whose mobility matrix is positive
//! definite (the regularized Stokeslet); measured effective down to `kappa l_min` about 0.8
//! (validation/precond: GMRES stagnated at 0.55). A patch whose Cholesky factorization fails (round-off
//! on an almost singular patch) falls back to the node's own block (`Z_ii += w_ii^2 G(0)^-1`),
//! counted in [`NearField::fallbacks`].

use crate::Vec3;
use lamina_kernels::KernelSpec;
use rayon::prelude::*;

type Mat3 = [[f64; 3]; 3];

/// Nodes per parallel chunk of [`NearField::update`]: the contributions of a chunk are
/// computed side by side, then added in node order (the result does not depend on the thread
/// count).
const CHUNK: usize = 256;

/// Why the near field cannot be computed at a state ([`NearField::update`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NearFieldError {
    /// A state whose length is not the near field's node count.
    #[error("near field: {got} positions for {nodes} nodes")]
    Length { got: usize, nodes: usize },
    /// A node's own block (its self mobility) is not invertible.
    #[error("near field: the self mobility of node {node} is not positive definite")]
    SelfBlock { node: usize },
}

/// The sparse approximate inverse `Z ≈ M^-1` of the near-field mobility (module docs).
#[derive(Debug, Clone)]
pub struct NearField {
    kernel: KernelSpec,
    /// The patches `N_i` (ascending; members of positive weight only), flattened.
    set_start: Vec<usize>,
    set_nodes: Vec<u32>,
    /// The weights `w_ij`, beside `set_nodes`.
    set_w: Vec<f64>,
    /// Node-block CSR pattern of `Z`.
    row_start: Vec<usize>,
    cols: Vec<u32>,
    /// For patch `i`, the block index of each `(N_i[a], N_i[b])`, row-major, flattened.
    pair_start: Vec<usize>,
    pair_idx: Vec<u32>,
    /// The `3x3` blocks of `Z`, in the CSR order.
    blocks: Vec<Mat3>,
    /// Patches whose Cholesky factorization failed at the last update (their own block only).
    pub fallbacks: usize,
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dist2(a: Vec3, b: Vec3) -> f64 {
    let d = sub(a, b);
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// Sorted, deduplicated node neighbours of a triangle mesh.
fn adjacency(n: usize, tris: &[[usize; 3]]) -> Vec<Vec<u32>> {
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in tris {
        for a in 0..3 {
            for b in 0..3 {
                if a != b {
                    adj[t[a]].push(t[b] as u32);
                }
            }
        }
    }
    for a in adj.iter_mut() {
        a.sort_unstable();
        a.dedup();
    }
    adj
}

impl NearField {
    /// The patches of the mesh `tris` with rest positions `x` for the radius `radius` (an
    /// absolute length; module docs) and the pattern of `Z`; the values are computed by
    /// [`NearField::update`].
    pub fn new(kernel: KernelSpec, tris: &[[usize; 3]], x: &[Vec3], radius: f64) -> NearField {
        let n = x.len();
        let adj = adjacency(n, tris);
        let rho: Vec<f64> = (0..n)
            .map(|i| {
                let l = adj[i].iter().fold(0.0f64, |m, &j| m.max(dist2(x[i], x[j as usize])));
                radius.max(1.25 * l.sqrt())
            })
            .collect();
        // patches with their bumps phi(d / rho_i)
        let raw: Vec<Vec<(u32, f64)>> = (0..n)
            .into_par_iter()
            .map_init(
                || (vec![usize::MAX; n], Vec::new()),
                |(stamp, queue), i| {
                    let r2 = rho[i] * rho[i];
                    let mut found = vec![(i as u32, 1.0)];
                    queue.clear();
                    stamp[i] = i;
                    queue.push(i as u32);
                    let mut head = 0;
                    while head < queue.len() {
                        let p = queue[head] as usize;
                        head += 1;
                        for &j in &adj[p] {
                            let j = j as usize;
                            if stamp[j] == i {
                                continue;
                            }
                            stamp[j] = i;
                            let d2 = dist2(x[j], x[i]);
                            if d2 < r2 {
                                found.push((j as u32, 1.0 - d2 / r2));
                                queue.push(j as u32);
                            }
                        }
                    }
                    found.sort_unstable_by_key(|e| e.0);
                    found
                },
            )
            .collect();
        let mut norm = vec![0.0f64; n];
        for set in &raw {
            for &(j, phi) in set {
                norm[j as usize] += phi * phi;
            }
        }
        let sets: Vec<Vec<u32>> = raw.iter().map(|s| s.iter().map(|e| e.0).collect()).collect();
        let set_w: Vec<f64> = raw.iter().flatten().map(|&(j, phi)| phi / norm[j as usize].sqrt()).collect();
        drop(raw);
        let mut set_start = Vec::with_capacity(n + 1);
        set_start.push(0);
        let mut set_nodes = Vec::new();
        for s in &sets {
            set_nodes.extend_from_slice(s);
            set_start.push(set_nodes.len());
        }
        // pattern: every pair of every set
        let mut rows: Vec<Vec<u32>> = vec![Vec::new(); n];
        for s in &sets {
            for &p in s {
                rows[p as usize].extend_from_slice(s);
            }
        }
        let mut row_start = Vec::with_capacity(n + 1);
        row_start.push(0);
        let mut cols = Vec::new();
        for r in rows.iter_mut() {
            r.sort_unstable();
            r.dedup();
            cols.extend_from_slice(r);
            row_start.push(cols.len());
        }
        drop(rows);
        let mut pair_start = Vec::with_capacity(n + 1);
        pair_start.push(0);
        let mut pair_idx = Vec::new();
        for s in &sets {
            for &p in s {
                let p = p as usize;
                let row = &cols[row_start[p]..row_start[p + 1]];
                for &q in s {
                    let k = row.binary_search(&q).expect("pattern holds every pair of a set");
                    pair_idx.push((row_start[p] + k) as u32);
                }
            }
            pair_start.push(pair_idx.len());
        }
        let blocks = vec![[[0.0; 3]; 3]; cols.len()];
        NearField { kernel, set_start, set_nodes, set_w, row_start, cols, pair_start, pair_idx, blocks, fallbacks: 0 }
    }

    /// Nodes of the mesh.
    pub fn n_nodes(&self) -> usize {
        self.row_start.len() - 1
    }

    /// Nonzero `3x3` blocks of `Z`.
    pub fn n_blocks(&self) -> usize {
        self.cols.len()
    }

    /// Mean patch size `|N_i|` (the node itself included).
    pub fn mean_set(&self) -> f64 {
        self.set_nodes.len() as f64 / self.n_nodes().max(1) as f64
    }

    /// Compute `Z` at the state `x` (same mesh). Errors where even a node's own block is not
    /// positive definite (a kernel without a positive self term).
    pub fn update(&mut self, x: &[Vec3]) -> Result<(), NearFieldError> {
        let n = self.n_nodes();
        if x.len() != n {
            return Err(NearFieldError::Length { got: x.len(), nodes: n });
        }
        self.blocks.iter_mut().for_each(|b| *b = [[0.0; 3]; 3]);
        let self_block = self.kernel.tensor([0.0; 3]);
        let mut fallbacks = 0;
        for c0 in (0..n).step_by(CHUNK) {
            let c1 = (c0 + CHUNK).min(n);
            let contrib: Vec<Option<Vec<f64>>> = (c0..c1)
                .into_par_iter()
                .map(|i| {
                    let (s0, s1) = (self.set_start[i], self.set_start[i + 1]);
                    local_term(&self.kernel, &self.set_nodes[s0..s1], &self.set_w[s0..s1], x, self_block)
                })
                .collect();
            for (i, t) in (c0..c1).zip(contrib) {
                let (s0, s1) = (self.set_start[i], self.set_start[i + 1]);
                let set = &self.set_nodes[s0..s1];
                let m = set.len();
                let pairs = &self.pair_idx[self.pair_start[i]..self.pair_start[i + 1]];
                let Some(t) = t else {
                    fallbacks += 1;
                    let inv = inverse3(self_block).ok_or(NearFieldError::SelfBlock { node: i })?;
                    let a = set.binary_search(&(i as u32)).expect("a patch holds its node");
                    let w2 = self.set_w[s0 + a] * self.set_w[s0 + a];
                    let blk = &mut self.blocks[pairs[a * m + a] as usize];
                    for r in 0..3 {
                        for c in 0..3 {
                            blk[r][c] += w2 * inv[r][c];
                        }
                    }
                    continue;
                };
                let d = 3 * m;
                for a in 0..m {
                    for b in 0..m {
                        let blk = &mut self.blocks[pairs[a * m + b] as usize];
                        for r in 0..3 {
                            for c in 0..3 {
                                blk[r][c] += t[(3 * a + r) * d + 3 * b + c];
                            }
                        }
                    }
                }
            }
        }
        self.fallbacks = fallbacks;
        Ok(())
    }

    /// `out = Z r` (flat `3 N`; rows in parallel, each summed in a fixed order).
    pub fn apply(&self, r: &[f64], out: &mut [f64]) {
        out.par_chunks_mut(3).enumerate().for_each(|(p, o)| {
            let mut acc = [0.0; 3];
            for k in self.row_start[p]..self.row_start[p + 1] {
                let q = self.cols[k] as usize;
                let b = &self.blocks[k];
                for (rr, a) in acc.iter_mut().enumerate() {
                    *a += b[rr][0] * r[3 * q] + b[rr][1] * r[3 * q + 1] + b[rr][2] * r[3 * q + 2];
                }
            }
            o.copy_from_slice(&acc);
        });
    }

    /// The triplets of `Z S` (every entry of every block, zeros included, so the pattern depends
    /// on the mesh only), `S` a `3x3` matrix acting on each node's components.
    pub fn triplets_times(&self, s: &Mat3, out: &mut Vec<(usize, usize, f64)>) {
        out.reserve(9 * self.cols.len());
        for p in 0..self.n_nodes() {
            for k in self.row_start[p]..self.row_start[p + 1] {
                let q = self.cols[k] as usize;
                let b = &self.blocks[k];
                for r in 0..3 {
                    for c in 0..3 {
                        let v = b[r][0] * s[0][c] + b[r][1] * s[1][c] + b[r][2] * s[2][c];
                        out.push((3 * p + r, 3 * q + c, v));
                    }
                }
            }
        }
    }
}

fn inverse3(m: Mat3) -> Option<Mat3> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if !(det.is_finite() && det > 0.0 && m[0][0] > 0.0) {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            let (r1, r2) = ((c + 1) % 3, (c + 2) % 3);
            let (c1, c2) = ((r + 1) % 3, (r + 2) % 3);
            inv[r][c] = (m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]) / det;
        }
    }
    Some(inv)
}

/// `W M[N, N]^-1 W` (row major, `3 |N|` square) for the patch `set` with weights `w`: with
/// the Cholesky factor `M = C C^T`, `B = C^-1 W` and the term is `B^T B`. `None` where the
/// Cholesky factorization fails.
fn local_term(kernel: &KernelSpec, set: &[u32], w: &[f64], x: &[Vec3], self_block: Mat3) -> Option<Vec<f64>> {
    let m = set.len();
    let d = 3 * m;
    // lower triangle of M[N, N], row major (d x d)
    let mut a = vec![0.0; d * d];
    for (pa, &p) in set.iter().enumerate() {
        for (qa, &q) in set.iter().enumerate().take(pa + 1) {
            let g = if pa == qa { self_block } else { kernel.tensor(sub(x[p as usize], x[q as usize])) };
            for r in 0..3 {
                for c in 0..3 {
                    let (i, j) = (3 * pa + r, 3 * qa + c);
                    if j <= i {
                        a[i * d + j] = g[r][c];
                    }
                }
            }
        }
    }
    // Cholesky in place (lower): a = C
    for j in 0..d {
        let mut s = a[j * d + j];
        for k in 0..j {
            s -= a[j * d + k] * a[j * d + k];
        }
        if !(s.is_finite() && s > 0.0) {
            return None;
        }
        let cjj = s.sqrt();
        a[j * d + j] = cjj;
        for i in j + 1..d {
            let mut s = a[i * d + j];
            for k in 0..j {
                s -= a[i * d + k] * a[j * d + k];
            }
            a[i * d + j] = s / cjj;
        }
    }
    // B = C^-1 W, column by column (column c of W is w_c e_c): forward substitution from row c
    let mut b = vec![0.0; d * d]; // column major: b[c * d + i]
    for c in 0..d {
        let col = &mut b[c * d..(c + 1) * d];
        col[c] = w[c / 3] / a[c * d + c];
        for i in c + 1..d {
            let mut s = 0.0;
            for k in c..i {
                s -= a[i * d + k] * col[k];
            }
            col[i] = s / a[i * d + i];
        }
    }
    // B^T B (columns of B are contiguous; B lower triangular: column c is zero above row c)
    let mut t = vec![0.0; d * d];
    for r in 0..d {
        for c in 0..=r {
            let (br, bc) = (&b[r * d..(r + 1) * d], &b[c * d..(c + 1) * d]);
            let v: f64 = (r..d).map(|k| br[k] * bc[k]).sum();
            t[r * d + c] = v;
            t[c * d + r] = v;
        }
    }
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mesh::Mesh;

    /// `Z` is symmetric positive definite, commutes with the mesh's mirror symmetry, and is
    /// `I / m0` for nodes far apart; the Oseen tensor (no self term) is refused.
    #[test]
    fn schwarz_inverse_properties() {
        let mesh = Mesh::disc(4).unwrap();
        let x = mesh.nodes.clone();
        let n = x.len();
        let n3 = 3 * n;
        let kernel = KernelSpec::Regularized { kappa: 3.0 };
        let zdense = |nf: &NearField| {
            let mut z = vec![0.0; n3 * n3];
            for c in 0..n3 {
                let mut e = vec![0.0; n3];
                e[c] = 1.0;
                let mut o = vec![0.0; n3];
                nf.apply(&e, &mut o);
                for r in 0..n3 {
                    z[r * n3 + c] = o[r];
                }
            }
            z
        };
        let mut nf = NearField::new(kernel, &mesh.tris, &x, 0.6);
        nf.update(&x).unwrap();
        assert_eq!(nf.fallbacks, 0);
        assert!(nf.mean_set() > 7.0 && nf.mean_set() < n as f64, "{}", nf.mean_set());
        let z = zdense(&nf);
        let zmax = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // symmetric
        for r in 0..n3 {
            for c in 0..n3 {
                assert!((z[r * n3 + c] - z[c * n3 + r]).abs() < 1e-12 * zmax, "({r},{c})");
            }
        }
        // positive definite: a dense Cholesky factorization succeeds
        let mut a = z.clone();
        for j in 0..n3 {
            let s = a[j * n3 + j] - (0..j).map(|k| a[j * n3 + k] * a[j * n3 + k]).sum::<f64>();
            assert!(s > 0.0, "Z is not positive definite (pivot {j}: {s:e})");
            let cjj = s.sqrt();
            a[j * n3 + j] = cjj;
            for i in j + 1..n3 {
                let s = a[i * n3 + j] - (0..j).map(|k| a[i * n3 + k] * a[j * n3 + k]).sum::<f64>();
                a[i * n3 + j] = s / cjj;
            }
        }
        // the mirror x -> -x maps node i to node pi(i): Z(pi i, pi j) = S Z(i, j) S, S = diag(-1, 1, 1)
        let pi: Vec<usize> = x
            .iter()
            .map(|p| {
                (0..n).find(|&j| dist2(x[j], [-p[0], p[1], p[2]]) < 1e-20).expect("the disc mesh is mirror-symmetric")
            })
            .collect();
        assert!(pi.iter().enumerate().any(|(i, &j)| i != j));
        let sg = [-1.0, 1.0, 1.0];
        for i in 0..n {
            for j in 0..n {
                for r in 0..3 {
                    for c in 0..3 {
                        let v = z[(3 * i + r) * n3 + 3 * j + c];
                        let w = z[(3 * pi[i] + r) * n3 + 3 * pi[j] + c];
                        assert!((w - sg[r] * sg[c] * v).abs() < 1e-9 * zmax, "({i},{j}) [{r}][{c}]: {w} vs {v}");
                    }
                }
            }
        }
        // far apart nodes: Z = I / m0
        let xf: Vec<Vec3> = x.iter().map(|p| [1e4 * p[0], 1e4 * p[1], p[2]]).collect();
        let mut nf = NearField::new(kernel, &mesh.tris, &xf, 1.0);
        nf.update(&xf).unwrap();
        let m0 = kernel.tensor([0.0; 3])[0][0];
        let mut o = vec![0.0; n3];
        let e: Vec<f64> = (0..n3).map(|k| k as f64).collect();
        nf.apply(&e, &mut o);
        // (the neighbours' couplings are ~6e-5 m0 at that distance)
        let emax = (n3 - 1) as f64 / m0;
        for k in 0..n3 {
            assert!((o[k] - e[k] / m0).abs() < 1e-3 * emax, "{k}: {} vs {}", o[k], e[k] / m0);
        }
        // the Oseen tensor has no self term: refused with an error, not garbage
        let mut nf = NearField::new(KernelSpec::Oseen, &mesh.tris, &x, 0.5);
        assert!(nf.update(&x).is_err());
    }
}
