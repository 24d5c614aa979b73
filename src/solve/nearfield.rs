//! The near-field mobility of the local preconditioner ([`super::precond`]): a sparse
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
//! `Z` is the factorized sparse approximate inverse (FSAI; Kolotilina & Yeremin, SIAM J. Matrix
//! Anal. Appl. 14 (1993) 45) of the mobility matrix `M = [G(x_i - x_j)]` (symmetric positive
//! definite for the regularized Stokeslet, whose blob has a positive Fourier transform), on
//! neighbourhoods: for node `i` let `J_i` be the nodes `j < i` of its neighbourhood, then `i`
//! itself; `M_i = M[J_i, J_i]` (`3 |J_i|` square, the exact kernel between the nodes at the
//! current state) has the Cholesky factor `C_i`, and with `E` the last three columns of the
//! identity, `W_i = C_i^-T E` (`3 |J_i| x 3`). Then
//!
//! `Z = sum_i W_i W_i^T`,
//!
//! which is `G^T G` for the block lower-triangular `G` whose block row `i` is the last block row
//! of `C_i^-1`: symmetric positive definite by construction, `G M G^T` has unit diagonal blocks
//! where `J_i` holds every node `M` couples `i` to, and it minimizes the Kaporin condition
//! number of `G M G^T` over that sparsity (the FSAI property). On a stationary lattice it is the
//! linear-prediction (autoregressive) fit of the mobility's symbol, `1/s(xi) ≈ |g(xi)|^2`. With
//! `M = m0 I` (a neighbourhood of one node) it is `I / m0`, the old local part.
//!
//! The neighbourhood of `i`: its mesh neighbours (always), and every node reached from `i`
//! through mesh edges within the distance `radius / kappa` of `x_i` at the first factorization
//! (the pattern is kept for later states of the same mesh; the values follow the state).
//! Validity: kernels with a finite, positive-definite self term whose mobility matrix is
//! positive definite (the regularized Stokeslet); a local Cholesky that fails (round-off on an
//! almost singular neighbourhood) falls back to the node's own block (`Z_ii += G(0)^-1`, the old
//! part), counted in [`NearField::fallbacks`].

use crate::Vec3;
use lamina_kernels::KernelSpec;
use rayon::prelude::*;

type Mat3 = [[f64; 3]; 3];

/// Nodes per parallel chunk of [`NearField::update`]: the contributions of a chunk are
/// computed side by side, then added in node order (the result does not depend on the thread
/// count).
const CHUNK: usize = 256;

/// The sparse approximate inverse `Z ≈ M^-1` of the near-field mobility (module docs).
#[derive(Debug, Clone)]
pub struct NearField {
    kernel: KernelSpec,
    /// `J_i` (ascending, `i` last), flattened.
    set_start: Vec<usize>,
    set_nodes: Vec<u32>,
    /// Node-block CSR pattern of `Z`.
    row_start: Vec<usize>,
    cols: Vec<u32>,
    /// For set `i`, the block index of each `(J_i[a], J_i[b])`, row-major, flattened.
    pair_start: Vec<usize>,
    pair_idx: Vec<u32>,
    /// The `3x3` blocks of `Z`, in the CSR order.
    blocks: Vec<Mat3>,
    /// Nodes whose local Cholesky failed at the last update (their own block only).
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
    /// The neighbourhoods of the mesh `tris` at the state `x` within `radius` (absolute length)
    /// and the pattern of `Z`; the values are computed by [`NearField::update`].
    pub fn new(kernel: KernelSpec, tris: &[[usize; 3]], x: &[Vec3], radius: f64) -> NearField {
        let n = x.len();
        let adj = adjacency(n, tris);
        let r2 = radius * radius;
        let sets: Vec<Vec<u32>> = (0..n)
            .into_par_iter()
            .map_init(
                || (vec![usize::MAX; n], Vec::new()),
                |(stamp, queue), i| {
                    let mut found = Vec::new();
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
                            let near = dist2(x[j], x[i]) <= r2;
                            if near || p == i {
                                stamp[j] = i;
                                found.push(j as u32);
                                if near {
                                    queue.push(j as u32);
                                }
                            }
                        }
                    }
                    let mut set: Vec<u32> = found.into_iter().filter(|&j| (j as usize) < i).collect();
                    set.sort_unstable();
                    set.push(i as u32);
                    set
                },
            )
            .collect();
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
        NearField { kernel, set_start, set_nodes, row_start, cols, pair_start, pair_idx, blocks, fallbacks: 0 }
    }

    /// Nodes of the mesh.
    pub fn n_nodes(&self) -> usize {
        self.row_start.len() - 1
    }

    /// Nonzero `3x3` blocks of `Z`.
    pub fn n_blocks(&self) -> usize {
        self.cols.len()
    }

    /// Mean neighbourhood size `|J_i|` (the node itself included).
    pub fn mean_set(&self) -> f64 {
        self.set_nodes.len() as f64 / self.n_nodes().max(1) as f64
    }

    /// Compute `Z` at the state `x` (same mesh). Errors where even a node's own block is not
    /// positive definite (a kernel without a positive self term).
    pub fn update(&mut self, x: &[Vec3]) -> Result<(), String> {
        let n = self.n_nodes();
        if x.len() != n {
            return Err(format!("near field: {} positions for {} nodes", x.len(), n));
        }
        self.blocks.iter_mut().for_each(|b| *b = [[0.0; 3]; 3]);
        let self_block = self.kernel.tensor([0.0; 3]);
        let mut fallbacks = 0;
        for c0 in (0..n).step_by(CHUNK) {
            let c1 = (c0 + CHUNK).min(n);
            let contrib: Vec<(Vec<Mat3>, bool)> = (c0..c1)
                .into_par_iter()
                .map(|i| {
                    let set = &self.set_nodes[self.set_start[i]..self.set_start[i + 1]];
                    match local_w(&self.kernel, set, x, self_block) {
                        Some(w) => (w, false),
                        None => (Vec::new(), true),
                    }
                })
                .collect();
            for (i, (w, failed)) in (c0..c1).zip(contrib) {
                let set = &self.set_nodes[self.set_start[i]..self.set_start[i + 1]];
                let m = set.len();
                if failed {
                    fallbacks += 1;
                    let inv = inverse3(self_block)
                        .ok_or_else(|| format!("near field: the self mobility of node {i} is not positive definite"))?;
                    let k = self.pair_idx[self.pair_start[i] + (m - 1) * m + (m - 1)] as usize;
                    add3(&mut self.blocks[k], &inv);
                    continue;
                }
                let pairs = &self.pair_idx[self.pair_start[i]..self.pair_start[i + 1]];
                for a in 0..m {
                    for b in 0..m {
                        // W_a W_b^T
                        let (wa, wb) = (&w[a], &w[b]);
                        let blk = &mut self.blocks[pairs[a * m + b] as usize];
                        for r in 0..3 {
                            for c in 0..3 {
                                blk[r][c] += wa[r][0] * wb[c][0] + wa[r][1] * wb[c][1] + wa[r][2] * wb[c][2];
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

fn add3(a: &mut Mat3, b: &Mat3) {
    for r in 0..3 {
        for c in 0..3 {
            a[r][c] += b[r][c];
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

/// `W = C^-T E` for the Cholesky factor `C` of `M[J, J]` (module docs), as `|J|` blocks of
/// `3x3` (row block `a` of `W`); `None` where the Cholesky factorization fails.
fn local_w(kernel: &KernelSpec, set: &[u32], x: &[Vec3], self_block: Mat3) -> Option<Vec<Mat3>> {
    let m = set.len();
    let d = 3 * m;
    // lower triangle of M[J, J], row major (d x d)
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
    // W = C^-T E: solve C^T W = E (upper triangular), E = the last three identity columns
    let mut w = vec![[[0.0; 3]; 3]; m];
    let mut col = vec![0.0; d];
    for e in 0..3 {
        col.iter_mut().for_each(|v| *v = 0.0);
        col[d - 3 + e] = 1.0;
        for i in (0..d).rev() {
            let mut s = col[i];
            for k in i + 1..d {
                s -= a[k * d + i] * col[k];
            }
            col[i] = s / a[i * d + i];
        }
        for i in 0..d {
            w[i / 3][i % 3][e] = col[i];
        }
    }
    Some(w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mesh::Mesh;

    fn dense_m(kernel: &KernelSpec, x: &[Vec3]) -> Vec<f64> {
        let n3 = 3 * x.len();
        let mut m = vec![0.0; n3 * n3];
        for i in 0..x.len() {
            for j in 0..x.len() {
                let g = kernel.tensor(sub(x[i], x[j]));
                for r in 0..3 {
                    for c in 0..3 {
                        m[(3 * i + r) * n3 + 3 * j + c] = g[r][c];
                    }
                }
            }
        }
        m
    }

    /// `Z` is symmetric, `G M G^T` has unit diagonal blocks (so `tr(Z M) = 3 N`), `Z` with a
    /// one-node neighbourhood is `I / m0`, and where the neighbourhood is the whole mesh `Z` is
    /// `M^-1` exactly.
    #[test]
    fn fsai_properties() {
        let mesh = Mesh::disc(3).unwrap();
        let x = mesh.nodes.clone();
        let n = x.len();
        let kernel = KernelSpec::Regularized { kappa: 4.0 };
        let m = dense_m(&kernel, &x);
        let n3 = 3 * n;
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
        // whole mesh: Z M = I
        let mut nf = NearField::new(kernel, &mesh.tris, &x, 10.0);
        nf.update(&x).unwrap();
        assert_eq!(nf.fallbacks, 0);
        let z = zdense(&nf);
        for r in 0..n3 {
            for c in 0..n3 {
                let zm: f64 = (0..n3).map(|k| z[r * n3 + k] * m[k * n3 + c]).sum();
                let e = if r == c { 1.0 } else { 0.0 };
                assert!((zm - e).abs() < 1e-8, "Z M at ({r},{c}) = {zm}");
            }
        }
        // a local neighbourhood: symmetric, trace(Z M) = 3 N
        let mut nf = NearField::new(kernel, &mesh.tris, &x, 0.01);
        nf.update(&x).unwrap();
        assert!(nf.mean_set() > 1.0 && nf.mean_set() < n as f64);
        let z = zdense(&nf);
        let mut tr = 0.0;
        for r in 0..n3 {
            for c in 0..n3 {
                assert!((z[r * n3 + c] - z[c * n3 + r]).abs() < 1e-12 * z[r * n3 + r].abs());
                tr += z[r * n3 + c] * m[c * n3 + r];
            }
        }
        assert!((tr - n3 as f64).abs() < 1e-9 * n3 as f64, "tr(Z M) = {tr}");
        // far apart nodes: Z = I / m0
        let xf: Vec<Vec3> = x.iter().map(|p| [1e4 * p[0], 1e4 * p[1], p[2]]).collect();
        let mut nf = NearField::new(kernel, &mesh.tris, &xf, 1.0);
        nf.update(&xf).unwrap();
        let m0 = kernel.tensor([0.0; 3])[0][0];
        let mut o = vec![0.0; n3];
        let e: Vec<f64> = (0..n3).map(|k| k as f64).collect();
        nf.apply(&e, &mut o);
        for k in 0..n3 {
            assert!((o[k] - e[k] / m0).abs() < 1e-3 * (1.0 + e[k] / m0), "{k}: {} vs {}", o[k], e[k] / m0);
        }
        // the Oseen tensor has no self term: refused with an error, not garbage
        let mut nf = NearField::new(KernelSpec::Oseen, &mesh.tris, &x, 0.5);
        assert!(nf.update(&x).is_err());
    }
}
