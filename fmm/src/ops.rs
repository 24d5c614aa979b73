//! KIFMM operators built from kernel evaluations only.
//!
//! Surfaces (Ying, Biros & Zorin 2004; the radii every peer uses): `p` points per edge of a cube
//! surface, `6 (p - 1)^2 + 2` points. For a box of half-width `h` and centre `c`:
//! * upward equivalent surface at `1.05 h`, upward check surface at `2.95 h`;
//! * downward equivalent surface at `2.95 h`, downward check surface at `1.05 h`.
//!
//! Check-to-equivalent operators are truncated pseudo-inverses of the kernel matrix
//! `K(check, equivalent)` (3 unknowns per point), computed by SVD (faer) of its eight
//! mirror-symmetry blocks ([`pinv_mirror`]) and kept per block as two factors
//! ([`MirrorPinv`]; why two factors: [`Pinv`]); singular values below `rcond(p) * sigma_max` are dropped ([`rcond`]: 1e-9 at low
//! order, where a looser cut keeps the equivalent density smooth between check points, down to
//! 1e-14 at high order, where the cut is the error floor). The Stokes single layer's normal
//! density (no flow outside) is the null space the cut removes.
//!
//! Parent-child translations (M2M, L2L) of a homogeneous kernel are octant 0's kernel matrices
//! ([`Translations`]), the other octants by reflection; a level's boxes go through them as
//! blocked products into check potentials, which the boxes' check-to-equivalent products turn
//! into equivalent densities.
//!
//! Homogeneous kernels (`G(s x) = s^d G(x)`) use one operator set for the unit box, scaled by
//! `h^-d`; kernels with a length scale get one set per box size. Both are cached process-wide,
//! keyed by value (kernel name and parameters, `p` and, when needed, the box size), and on disk
//! when the caller gives a [`crate::cache::DiskCache`].

use lamina_kernels::{Kernel, Scaling, Vec3};
use nalgebra::DMatrix;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

pub use crate::setup::{avx512_ok, rcond, simd_ok, R_INNER, R_OUTER, SVD_TASKS};

/// Vectors per blocked product in [`Pinv::apply_batch`].
pub const BATCH: usize = 64;
/// Points of the surface of the cube `[-1, 1]^3` with `p` points per edge, in a fixed order.
pub fn unit_surface(p: usize) -> Vec<Vec3> {
    if p < 2 {
        return vec![[0.0; 3]];
    }
    let c = |i: usize| -1.0 + 2.0 * i as f64 / (p - 1) as f64;
    surface_grid(p).into_iter().map(|g| g.map(c)).collect()
}

/// The grid indices `(i, j, k)` of [`unit_surface`]'s points, in its order.
fn surface_grid(p: usize) -> Vec<[usize; 3]> {
    let ext = |a: usize| a == 0 || a + 1 == p;
    let mut grid = Vec::new();
    for i in 0..p {
        for j in 0..p {
            for k in 0..p {
                if ext(i) || ext(j) || ext(k) {
                    grid.push([i, j, k]);
                }
            }
        }
    }
    grid
}

/// Surface points of a box: `c + r h u`.
pub fn box_surface(unit: &[Vec3], c: &Vec3, r: f64, h: f64, out: &mut Vec<Vec3>) {
    out.clear();
    out.extend(unit.iter().map(|u| [c[0] + r * h * u[0], c[1] + r * h * u[1], c[2] + r * h * u[2]]));
}

/// A dense row-major matrix.
#[derive(Clone, Debug)]
pub struct Dense {
    pub rows: usize,
    pub cols: usize,
    pub a: Vec<f64>,
}

impl Dense {
    /// `y = s * A x` (overwrites `y`). Compiled for AVX2+FMA too, chosen at run time.
    pub fn matvec(&self, x: &[f64], s: f64, y: &mut [f64]) {
        debug_assert_eq!(x.len(), self.cols);
        #[cfg(target_arch = "x86_64")]
        {
            if simd_ok() {
                // SAFETY: the features were detected at run time on this CPU.
                return unsafe { matvec_avx2(self, x, s, y) };
            }
        }
        matvec_generic(self, x, s, y)
    }
}

/// Rows of the matrix per task in [`gemm_batched`].
const ROW_BLOCK: usize = 256;

/// `Y = s A X` (`add`: `Y += s A X`) for `A` row-major `rows x cols` and a batch of vectors stored
/// one after another (`x`: `nvec * cols`, `y`: `nvec * rows`). Tasks are (row block of `A`) x
/// (chunk of vectors), each one sequential blocked product (faer); the chunk width depends only on
/// `nvec` (at most [`BATCH`], zero-padded), so every output element is one fixed reduction, the
/// same for any thread count. Row blocks keep both threads busy on a coarse level's few boxes.
pub fn gemm_batched(a: &[f64], rows: usize, cols: usize, x: &[f64], s: f64, y: &mut [f64], add: bool) {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, MatMut, MatRef, Par};
    let nvec = x.len() / cols.max(1);
    debug_assert_eq!(y.len(), nvec * rows);
    if nvec == 0 {
        return;
    }
    let w = BATCH.min(nvec.div_ceil(4) * 4);
    let nchunks = nvec.div_ceil(w);
    let nrb = rows.div_ceil(ROW_BLOCK);
    let blocks: Vec<Vec<f64>> = (0..nchunks * nrb)
        .into_par_iter()
        .map_init(
            || vec![0.0; w * cols],
            |xb, t| {
                let (c, rb) = (t / nrb, t % nrb);
                let xs = &x[c * w * cols..((c + 1) * w * cols).min(x.len())];
                xb[..xs.len()].copy_from_slice(xs);
                xb[xs.len()..].iter_mut().for_each(|v| *v = 0.0);
                let (r0, r1) = (rb * ROW_BLOCK, ((rb + 1) * ROW_BLOCK).min(rows));
                let am = MatRef::from_row_major_slice(&a[r0 * cols..r1 * cols], r1 - r0, cols);
                let mut yb = vec![0.0; (r1 - r0) * w];
                let xm = MatRef::from_column_major_slice(xb, cols, w);
                matmul(MatMut::from_column_major_slice_mut(&mut yb, r1 - r0, w), Accum::Replace, am, xm, s, Par::Seq);
                yb
            },
        )
        .collect();
    y.par_chunks_mut(rows).enumerate().for_each(|(v, yv)| {
        let (c, j) = (v / w, v % w);
        for rb in 0..nrb {
            let (r0, r1) = (rb * ROW_BLOCK, ((rb + 1) * ROW_BLOCK).min(rows));
            let blk = &blocks[c * nrb + rb][j * (r1 - r0)..(j + 1) * (r1 - r0)];
            if add {
                yv[r0..r1].iter_mut().zip(blk).for_each(|(o, b)| *o += b);
            } else {
                yv[r0..r1].copy_from_slice(blk);
            }
        }
    });
}

impl Dense {
    /// `Y (+)= s A X` for a batch of vectors ([`gemm_batched`]).
    pub fn apply_batch(&self, x: &[f64], s: f64, y: &mut [f64], add: bool) {
        gemm_batched(&self.a, self.rows, self.cols, x, s, y, add)
    }
}

#[inline(always)]
fn matvec_generic(m: &Dense, x: &[f64], s: f64, y: &mut [f64]) {
    const L: usize = 8;
    for (r, yi) in y.iter_mut().enumerate().take(m.rows) {
        let row = &m.a[r * m.cols..(r + 1) * m.cols];
        let mut acc = [0.0f64; L];
        let nl = m.cols / L * L;
        for (rc, xc) in row[..nl].chunks_exact(L).zip(x[..nl].chunks_exact(L)) {
            for l in 0..L {
                acc[l] += rc[l] * xc[l];
            }
        }
        let mut t = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        for j in nl..m.cols {
            t += row[j] * x[j];
        }
        *yi = s * t;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn matvec_avx2(m: &Dense, x: &[f64], s: f64, y: &mut [f64]) {
    matvec_generic(m, x, s, y)
}

/// Kernel matrix `K[3i + a, 3j + b] = G(x_i - y_j)[a][b]`.
pub fn kernel_matrix<K: Kernel>(k: &K, x: &[Vec3], y: &[Vec3]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(3 * x.len(), 3 * y.len());
    for (i, xi) in x.iter().enumerate() {
        for (j, yj) in y.iter().enumerate() {
            let g = k.tensor([xi[0] - yj[0], xi[1] - yj[1], xi[2] - yj[2]]);
            for a in 0..3 {
                for b in 0..3 {
                    m[(3 * i + a, 3 * j + b)] = g[a][b];
                }
            }
        }
    }
    m
}

/// A truncated pseudo-inverse `V S^-1 U^T` kept as its two factors, applied as
/// `y = (V S^-1) (U^T x)`.
///
/// Why two factors (PVFMM, exafmm-t): the check potential `x` is smooth, so its components along
/// the small singular vectors are tiny. Applied as one explicitly formed matrix, whose entries are
/// of size `1 / sigma_min`, round-off of size `eps |x| / sigma_min` lands on *every* mode of the
/// result, the large ones included, and the fitted far field loses `eps * cond` (about 1e-8 at
/// `cond` 1e8: the floor the single-matrix version hit). Applied in two steps, `U^T x` carries
/// round-off `eps |x|` per mode; only the small modes are amplified, and those are the modes that
/// barely radiate to the check surface. So singular values can be kept down to `RCOND * sigma_max`
/// with `RCOND` near machine epsilon, and the fits reach 1e-11 and better.
#[derive(Clone, Debug)]
pub struct Pinv {
    /// `U^T` restricted to the kept singular values (`rank x rows`).
    pub first: Dense,
    /// `V S^-1` (`cols x rank`).
    pub second: Dense,
}

impl Pinv {
    pub fn rank(&self) -> usize {
        self.first.rows
    }
    /// `y = s * pinv x` (overwrites `y`); `tmp` is scratch.
    pub fn apply(&self, x: &[f64], s: f64, y: &mut [f64], tmp: &mut Vec<f64>) {
        tmp.resize(self.first.rows, 0.0);
        self.first.matvec(x, 1.0, tmp);
        self.second.matvec(tmp, s, y);
    }
    /// `Y = s * pinv X` for a batch of vectors stored one after another (`x`: `nvec * rows`,
    /// `y`: `nvec * cols`): two [`gemm_batched`] products, so a vector's result does not depend
    /// on the thread count.
    pub fn apply_batch(&self, x: &[f64], s: f64, y: &mut [f64]) {
        let (k, rows, cols) = (self.rank(), self.first.cols, self.second.rows);
        let nvec = x.len() / rows;
        let mut t = vec![0.0; nvec * k];
        gemm_batched(&self.first.a, k, rows, x, 1.0, &mut t, false);
        gemm_batched(&self.second.a, cols, k, &t, s, y, false);
    }
    /// The transposed pseudo-inverse `pinv(A^T) = U S^-1 V^T`, as two factors.
    pub fn transpose(&self) -> Pinv {
        // first' = V^T = S (V S^-1)^T, second' = U S^-1 = (U^T)^T S^-1; S from the column norms
        let k = self.rank();
        let (rows, cols) = (self.first.cols, self.second.rows);
        let mut sig = vec![0.0; k];
        for (t, sv) in sig.iter_mut().enumerate() {
            let n2: f64 = (0..cols).map(|i| self.second.a[i * k + t].powi(2)).sum();
            *sv = 1.0 / n2.sqrt();
        }
        let mut first = Dense { rows: k, cols, a: vec![0.0; k * cols] };
        let mut second = Dense { rows, cols: k, a: vec![0.0; rows * k] };
        for t in 0..k {
            for i in 0..cols {
                first.a[t * cols + i] = sig[t] * self.second.a[i * k + t];
            }
            for j in 0..rows {
                second.a[j * k + t] = self.first.a[t * rows + j] / sig[t];
            }
        }
        Pinv { first, second }
    }
    /// The explicitly formed matrix `V S^-1 U^T` (`cols x rows`), for operators composed once.
    pub fn dense(&self) -> Dense {
        let (k, rows, cols) = (self.rank(), self.first.cols, self.second.rows);
        let mut a = vec![0.0; cols * rows];
        for i in 0..cols {
            let row = &mut a[i * rows..(i + 1) * rows];
            for t in 0..k {
                let v = self.second.a[i * k + t];
                let u = &self.first.a[t * rows..(t + 1) * rows];
                for (r, uj) in row.iter_mut().zip(u) {
                    *r += v * uj;
                }
            }
        }
        Dense { rows: cols, cols: rows, a }
    }
}

/// Singular values, `U` and `V` (columns) of a thin SVD.
type SvdFactors = (Vec<f64>, faer::Mat<f64>, faer::Mat<f64>);

/// Thin SVD of `a` (faer): singular values and the `U`, `V` factors (columns). `par` fixes the
/// task count, so the result does not depend on the pool's threads.
fn thin_svd(a: faer::MatRef<'_, f64>, par: faer::Par) -> Result<SvdFactors, String> {
    let (rows, cols) = (a.nrows(), a.ncols());
    let size = rows.min(cols);
    let (mut uu, mut vv, mut ss) = (
        faer::Mat::<f64>::zeros(rows, size),
        faer::Mat::<f64>::zeros(cols, size),
        faer::diag::Diag::<f64>::zeros(size),
    );
    let thin = faer::linalg::svd::ComputeSvdVectors::Thin;
    let mut mem = faer::dyn_stack::MemBuffer::new(faer::linalg::svd::svd_scratch::<f64>(
        rows,
        cols,
        thin,
        thin,
        par,
        Default::default(),
    ));
    faer::linalg::svd::svd(
        a,
        ss.as_mut(),
        Some(uu.as_mut()),
        Some(vv.as_mut()),
        par,
        faer::dyn_stack::MemStack::new(&mut mem),
        Default::default(),
    )
    .map_err(|e| format!("{e:?}"))?;
    let s = ss.column_vector();
    Ok(((0..size).map(|i| s[i]).collect(), uu, vv))
}

/// Why a pseudo-inverse ([`pinv`], [`pinv_mirror`]) could not be formed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PinvError {
    /// [`pinv_mirror`] was given a matrix of another size than a kernel matrix of order `p`.
    #[error("pinv_mirror: a {rows} x {cols} matrix is not a kernel matrix of order {p}")]
    Shape { rows: usize, cols: usize, p: usize },
    /// The matrix has a non-finite entry (the kernel over- or underflowed).
    #[error("the kernel matrix has a non-finite entry ({0})")]
    NonFiniteEntry(f64),
    /// faer's SVD failed (`what`: the matrix or a symmetry block of it; `why`: faer's error).
    #[error("the SVD of {what} failed ({why})")]
    Svd { what: &'static str, why: String },
    /// The largest singular value is zero or not finite.
    #[error("the kernel matrix's largest singular value is {0}")]
    Spectrum(f64),
    /// The factors came out non-finite.
    #[error("the pseudo-inverse has non-finite entries")]
    NonFiniteResult,
}

/// Truncated pseudo-inverse by SVD (faer: blocked, threaded), singular values below
/// `rcond * sigma_max` dropped. Fails (rather than panics) on a matrix with non-finite entries or
/// an SVD that does not converge, e.g. for a box so large that the kernel's values over- or
/// underflow.
pub fn pinv(m: DMatrix<f64>, rcond: f64) -> Result<Pinv, PinvError> {
    let (rows, cols) = (m.nrows(), m.ncols());
    if let Some(v) = m.iter().find(|v| !v.is_finite()) {
        return Err(PinvError::NonFiniteEntry(*v));
    }
    let fm = faer::Mat::<f64>::from_fn(rows, cols, |i, j| m[(i, j)]);
    // a fixed task count (not the pool's thread count): faer splits the work by it, so the
    // factors are the same for any number of threads (tested)
    let par = faer::Par::rayon(SVD_TASKS);
    let (sv, uu, vv) = thin_svd(fm.as_ref(), par).map_err(|why| PinvError::Svd { what: "the kernel matrix", why })?;
    let (u, v, s) = (uu.as_ref(), vv.as_ref(), &sv);
    let smax = s.iter().copied().fold(0.0, f64::max);
    if !(smax.is_finite() && smax > 0.0) {
        return Err(PinvError::Spectrum(smax));
    }
    let kept: Vec<usize> = (0..s.len()).filter(|&t| s[t] > rcond * smax).collect();
    let k = kept.len();
    let mut first = Dense { rows: k, cols: rows, a: vec![0.0; k * rows] };
    let mut second = Dense { rows: cols, cols: k, a: vec![0.0; cols * k] };
    for (r, &t) in kept.iter().enumerate() {
        for j in 0..rows {
            first.a[r * rows + j] = u[(j, t)];
        }
        let inv = 1.0 / s[t];
        for i in 0..cols {
            second.a[i * k + r] = v[(i, t)] * inv;
        }
    }
    if first.a.iter().chain(&second.a).any(|v| !v.is_finite()) {
        return Err(PinvError::NonFiniteResult);
    }
    Ok(Pinv { first, second })
}

/// One column of a symmetry-adapted basis: `(index, value)` pairs, at most 8.
pub type SparseCol = Vec<(usize, f64)>;

/// An orthonormal basis of `R^{3n}` (vector fields on [`unit_surface`]`(p)`) adapted to the
/// mirror group `{x_d -> -x_d}^3` of the cube: `basis[chi]` spans the fields that transform by the
/// character `chi` (bit `2 - d` set: odd under the reflection of dimension `d`).
///
/// The group acts by `(P_s v)[3 pi_s(a) + c] = f_s(c) v[3 a + c]`, `pi_s` the surface's mirror
/// ([`surface_mirror`]) and `f_s(c) = -1` where `s` reflects component `c`. The projector on
/// character `chi` is `(1/8) sum_s chi(s) P_s`; applied to the unit vector of point `a`,
/// component `c` it gives `(1/8) sum_s (-1)^{popcount((chi ^ e_c) & s)} e_{3 pi_s(a) + c}`:
/// zero or a vector of equal-magnitude entries on `a`'s orbit, component `c` only. One such
/// vector per orbit, component and character (normalized) is an orthonormal basis of that
/// character's space, and each index lies in at most one column of a character.
pub fn mirror_basis(p: usize) -> Vec<Vec<SparseCol>> {
    let n = unit_surface(p).len();
    let perms: Vec<Vec<usize>> = (0..8).map(|s| if p < 2 { vec![0] } else { surface_mirror(p, s) }).collect();
    let mut basis: Vec<Vec<SparseCol>> = vec![Vec::new(); 8];
    let mut seen = vec![false; n];
    for a in 0..n {
        if seen[a] {
            continue;
        }
        let orbit: Vec<usize> = {
            let mut o: Vec<usize> = perms.iter().map(|pm| pm[a]).collect();
            o.sort_unstable();
            o.dedup();
            o
        };
        orbit.iter().for_each(|&b| seen[b] = true);
        for c in 0..3 {
            let ec = 1usize << (2 - c);
            for (chi, cols) in basis.iter_mut().enumerate() {
                // integer coefficients on the orbit's points
                let mut coef = vec![0i32; orbit.len()];
                for (s, pm) in perms.iter().enumerate() {
                    let sign = if ((chi ^ ec) & s).count_ones().is_multiple_of(2) { 1 } else { -1 };
                    let at = orbit.binary_search(&pm[a]).expect("orbit holds every image");
                    coef[at] += sign;
                }
                let norm2: i32 = coef.iter().map(|v| v * v).sum();
                if norm2 == 0 {
                    continue;
                }
                let inv = 1.0 / (norm2 as f64).sqrt();
                let col: SparseCol = orbit
                    .iter()
                    .zip(&coef)
                    .filter(|(_, &v)| v != 0)
                    .map(|(&b, &v)| (3 * b + c, v as f64 * inv))
                    .collect();
                cols.push(col);
            }
        }
    }
    basis
}

/// The axis permutations `s` of the cube (the group S3): point `a` of [`unit_surface`]`(p)` to
/// the point whose grid indices are `a`'s permuted (`g'[s[d]] = g[d]`), as index maps.
fn axis_perms(p: usize) -> Vec<([usize; 3], Vec<usize>)> {
    let grid = surface_grid(p);
    let index: HashMap<[usize; 3], usize> = grid.iter().enumerate().map(|(a, g)| (*g, a)).collect();
    [[0, 1, 2], [1, 0, 2], [2, 1, 0], [0, 2, 1], [1, 2, 0], [2, 0, 1]]
        .iter()
        .map(|&s| {
            let map = grid
                .iter()
                .map(|g| {
                    let mut h = [0usize; 3];
                    for d in 0..3 {
                        h[s[d]] = g[d];
                    }
                    index[&h]
                })
                .collect();
            (s, map)
        })
        .collect()
}

/// An orthonormal basis of `R^{3n}` (vector fields on [`unit_surface`]`(p)`) adapted to the
/// axis permutations of the cube (S3, acting on the points and on the components alike:
/// `(R_s v)[3 pi_s(a) + s(c)] = v[3 a + c]`, a permutation of the `3n` indices), in four
/// blocks: the trivial character A1, the sign character A2, and the two-dimensional E split by
/// the transposition of x and y into its `+1` and `-1` eigenspaces. A matrix that commutes with
/// every `R_s` is block diagonal in it (Schur; `R_xy` separates E's two halves). Per orbit of
/// indices, the projected unit vectors (A1, A2: `sum_s chi(s) e_{R_s i}`; E+-: `(I +- R_xy)/2
/// (2 I - R_c - R_c^2)/3`) are orthonormalized (Gram-Schmidt; at most 6 per orbit).
pub fn axis_basis(p: usize) -> Vec<Vec<SparseCol>> {
    let n = unit_surface(p).len();
    let perms = axis_perms(p);
    // index image of i = 3a + c under s
    let img = |k: usize, i: usize| -> usize {
        let (s, map) = &perms[k];
        3 * map[i / 3] + s[i % 3]
    };
    let sign = |k: usize| -> f64 {
        if [1, 2, 3].contains(&k) {
            -1.0
        } else {
            1.0
        }
    };
    let mut seen = vec![false; 3 * n];
    let mut blocks: Vec<Vec<SparseCol>> = vec![Vec::new(); 4];
    for i0 in 0..3 * n {
        if seen[i0] {
            continue;
        }
        let mut orbit: Vec<usize> = (0..6).map(|k| img(k, i0)).collect();
        orbit.sort_unstable();
        orbit.dedup();
        orbit.iter().for_each(|&j| seen[j] = true);
        let at = |j: usize| orbit.binary_search(&j).expect("the orbit holds every image");
        let no = orbit.len();
        // the group's action on the orbit: per element, orbit position -> position
        let act: Vec<Vec<usize>> = (0..6).map(|k| orbit.iter().map(|&j| at(img(k, j))).collect()).collect();
        let apply = |k: usize, v: &[f64]| -> Vec<f64> {
            let mut w = vec![0.0; no];
            for (q, &x) in v.iter().enumerate() {
                w[act[k][q]] += x;
            }
            w
        };
        // (A1, A2, E+, E-) projections of each unit vector of the orbit
        for (bi, block) in blocks.iter_mut().enumerate() {
            let mut kept: Vec<Vec<f64>> = Vec::new();
            for q in 0..no {
                let mut e = vec![0.0; no];
                e[q] = 1.0;
                let v: Vec<f64> = match bi {
                    0 | 1 => {
                        let mut v = vec![0.0; no];
                        for k in 0..6 {
                            let ch = if bi == 0 { 1.0 } else { sign(k) };
                            apply(k, &e).iter().zip(v.iter_mut()).for_each(|(a, b)| *b += ch * a);
                        }
                        v
                    }
                    _ => {
                        // (2 I - R_c - R_c^2) e / 3, c = the 3-cycles (elements 4, 5)
                        let (c1, c2) = (apply(4, &e), apply(5, &e));
                        let pe: Vec<f64> = (0..no).map(|r| (2.0 * e[r] - c1[r] - c2[r]) / 3.0).collect();
                        let t = apply(1, &pe);
                        let sg = if bi == 2 { 1.0 } else { -1.0 };
                        (0..no).map(|r| 0.5 * (pe[r] + sg * t[r])).collect()
                    }
                };
                // Gram-Schmidt against the kept ones (twice, for orthogonality to round-off)
                let mut v = v;
                for _ in 0..2 {
                    for u in &kept {
                        let d: f64 = u.iter().zip(&v).map(|(a, b)| a * b).sum();
                        v.iter_mut().zip(u).for_each(|(x, y)| *x -= d * y);
                    }
                }
                let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                if nv > 1e-8 {
                    v.iter_mut().for_each(|x| *x /= nv);
                    kept.push(v);
                }
            }
            for v in kept {
                block.push(orbit.iter().zip(&v).filter(|(_, &x)| x.abs() > 1e-15).map(|(&j, &x)| (j, x)).collect());
            }
        }
    }
    blocks
}

/// A `3n x 3n` matrix that commutes with the axis permutations ([`axis_basis`]), kept as its
/// four blocks `B_k = Q_k^T K Q_k`: octant 0's M2M and L2L kernel matrices (both surfaces are
/// invariant under the axis permutations: the parent's is centred, octant 0's child lies on the
/// diagonal). Applied as `K x = sum_k Q_k B_k Q_k^T x`: about `0.28` of the dense product's
/// work (blocks of about `n/2`, `n/2`, `n` and `n` for `3n` unknowns).
#[derive(Debug)]
pub struct AxisBlocked {
    pub n3: usize,
    pub blocks: Vec<(Vec<SparseCol>, Dense)>,
}

impl AxisBlocked {
    /// The blocks of `k` (`3n x 3n` row-major, commuting with the axis permutations).
    pub fn new(k: &Dense, p: usize) -> AxisBlocked {
        let n3 = k.rows;
        let blocks = axis_basis(p)
            .into_par_iter()
            .map(|q| {
                let m = q.len();
                // K Q (n3 x m), then Q^T (K Q)
                let mut kq = vec![0.0; n3 * m];
                for (r, kr) in kq.chunks_mut(m.max(1)).enumerate() {
                    let row = &k.a[r * n3..(r + 1) * n3];
                    for (v, col) in kr.iter_mut().zip(&q) {
                        *v = col.iter().map(|&(j, x)| x * row[j]).sum();
                    }
                }
                let mut b = Dense { rows: m, cols: m, a: vec![0.0; m * m] };
                for (ia, col) in q.iter().enumerate() {
                    for &(i, x) in col {
                        for jb in 0..m {
                            b.a[ia * m + jb] += x * kq[i * m + jb];
                        }
                    }
                }
                (q, b)
            })
            .collect();
        AxisBlocked { n3, blocks }
    }
    /// Bytes held by the blocks' matrices.
    pub fn bytes(&self) -> usize {
        self.blocks.iter().map(|(_, b)| 8 * b.a.len()).sum()
    }
    /// `Y = s K X` for a batch of vectors (`x`, `y`: `nvec * 3n`; `y` overwritten): per block
    /// (fixed order) gather, one [`gemm_batched`] product, scatter-add; so a vector's result
    /// does not depend on the thread count.
    pub fn apply_batch(&self, x: &[f64], s: f64, y: &mut [f64]) {
        let n3 = self.n3;
        let nvec = x.len() / n3.max(1);
        y.iter_mut().for_each(|v| *v = 0.0);
        for (q, b) in &self.blocks {
            let m = q.len();
            if m == 0 {
                continue;
            }
            let mut xg = vec![0.0; nvec * m];
            xg.par_chunks_mut(m).zip(x.par_chunks(n3)).for_each(|(g, xv)| {
                for (gj, col) in g.iter_mut().zip(q) {
                    *gj = col.iter().map(|&(i, w)| w * xv[i]).sum();
                }
            });
            let mut yg = vec![0.0; nvec * m];
            gemm_batched(&b.a, m, m, &xg, s, &mut yg, false);
            y.par_chunks_mut(n3).zip(yg.par_chunks(m)).for_each(|(yv, g)| {
                for (gj, col) in g.iter().zip(q) {
                    for &(i, w) in col {
                        yv[i] += w * gj;
                    }
                }
            });
        }
    }
}

/// One block of a [`MirrorPinv`]: the block's basis and its truncated pseudo-inverse's factors.
#[derive(Clone, Debug)]
pub struct MirrorBlock {
    /// The block's columns of [`mirror_basis`] (`m` of them).
    pub basis: Vec<SparseCol>,
    /// `U^T` of the block, kept singular vectors only (`r x m`).
    pub ut: Dense,
    /// `V S^-1` of the block (`m x r`).
    pub w: Dense,
}

/// A truncated pseudo-inverse in the mirror-symmetry basis: `sum_chi Q_chi (V S^-1)_chi U_chi^T
/// Q_chi^T` over the eight blocks of [`mirror_basis`], each kept as its two factors (why two
/// factors: [`Pinv`]). Applying it costs about 1/8 of the dense factors' products: two products
/// of an eighth of the size per block, plus the gather and scatter through `Q_chi` (at most 8
/// entries per column).
#[derive(Clone, Debug)]
pub struct MirrorPinv {
    /// `3n`, the length of the fields it maps.
    pub n3: usize,
    pub blocks: Vec<MirrorBlock>,
}

impl MirrorPinv {
    /// Singular values kept, in all blocks.
    pub fn rank(&self) -> usize {
        self.blocks.iter().map(|b| b.ut.rows).sum()
    }
    /// The kept singular values (`1 / |column of V S^-1|`), block by block.
    pub fn sigmas(&self) -> Vec<f64> {
        self.blocks
            .iter()
            .flat_map(|b| {
                let (m, r) = (b.w.rows, b.w.cols);
                (0..r).map(move |t| 1.0 / (0..m).map(|i| b.w.a[i * r + t].powi(2)).sum::<f64>().sqrt())
            })
            .collect()
    }
    /// `Y = s * pinv X` for a batch of vectors stored one after another (`x`, `y`: `nvec * 3n`):
    /// per block (in a fixed order) gather `Q^T x`, two [`gemm_batched`] products, scatter-add
    /// `Q`; so a vector's result does not depend on the thread count.
    pub fn apply_batch(&self, x: &[f64], s: f64, y: &mut [f64]) {
        let n3 = self.n3;
        let nvec = x.len() / n3.max(1);
        debug_assert_eq!(y.len(), nvec * n3);
        y.iter_mut().for_each(|v| *v = 0.0);
        for b in &self.blocks {
            let (r, m) = (b.ut.rows, b.ut.cols);
            if r == 0 {
                continue;
            }
            let mut xg = vec![0.0; nvec * m];
            xg.par_chunks_mut(m).zip(x.par_chunks(n3)).for_each(|(g, xv)| {
                for (gj, col) in g.iter_mut().zip(&b.basis) {
                    *gj = col.iter().map(|&(i, q)| q * xv[i]).sum();
                }
            });
            let mut t = vec![0.0; nvec * r];
            gemm_batched(&b.ut.a, r, m, &xg, 1.0, &mut t, false);
            gemm_batched(&b.w.a, m, r, &t, s, &mut xg, false);
            y.par_chunks_mut(n3).zip(xg.par_chunks(m)).for_each(|(yv, g)| {
                for (gj, col) in g.iter().zip(&b.basis) {
                    for &(i, q) in col {
                        yv[i] += q * gj;
                    }
                }
            });
        }
    }
    /// `y = s * pinv x` for one vector.
    pub fn apply(&self, x: &[f64], s: f64, y: &mut [f64]) {
        self.apply_batch(x, s, y)
    }
    /// The transposed pseudo-inverse `pinv(A^T) = U S^-1 V^T`, block by block (the basis is
    /// orthogonal, so the blocks of `A^T` are the transposed blocks of `A`).
    pub fn transpose(&self) -> MirrorPinv {
        let blocks = self
            .blocks
            .iter()
            .map(|b| {
                let (r, m) = (b.ut.rows, b.ut.cols);
                // ut' = V^T = S (V S^-1)^T, w' = U S^-1 = (U^T)^T S^-1; S from the column norms
                let sig: Vec<f64> =
                    (0..r).map(|t| 1.0 / (0..m).map(|i| b.w.a[i * r + t].powi(2)).sum::<f64>().sqrt()).collect();
                let mut ut = Dense { rows: r, cols: m, a: vec![0.0; r * m] };
                let mut w = Dense { rows: m, cols: r, a: vec![0.0; m * r] };
                for t in 0..r {
                    for i in 0..m {
                        ut.a[t * m + i] = sig[t] * b.w.a[i * r + t];
                        w.a[i * r + t] = b.ut.a[t * m + i] / sig[t];
                    }
                }
                MirrorBlock { basis: b.basis.clone(), ut, w }
            })
            .collect();
        MirrorPinv { n3: self.n3, blocks }
    }
    /// The disk payload: each block's two factors in block order.
    pub fn payload(&self) -> Vec<f64> {
        let mut pl = Vec::new();
        for b in &self.blocks {
            push_dense(&mut pl, &b.ut);
            push_dense(&mut pl, &b.w);
        }
        pl
    }
    /// Decode [`MirrorPinv::payload`] for order `p`, checking every shape against the basis.
    pub fn from_payload(d: &[f64], p: usize) -> Option<MirrorPinv> {
        let basis = mirror_basis(p);
        let n3 = 3 * unit_surface(p).len();
        let mut rd = Reader { d, at: 0 };
        let mut blocks = Vec::with_capacity(8);
        for q in basis {
            let (ut, w) = (rd.dense()?, rd.dense()?);
            if ut.cols != q.len() || w.rows != q.len() || ut.rows != w.cols {
                return None;
            }
            blocks.push(MirrorBlock { basis: q, ut, w });
        }
        let pi = MirrorPinv { n3, blocks };
        (rd.done() && pi.rank() > 0).then_some(pi)
    }
}

/// The truncated pseudo-inverse of a kernel matrix `m = K(r_out S, r_in S)` between two scaled
/// copies of [`unit_surface`]`(p)` (both centred at the origin), by the mirror symmetry.
///
/// Every kernel here is isotropic, `G(R x) = R G(x) R` for a reflection `R`, and both surfaces
/// are invariant under the cube's three mirrors, so `m` commutes with their action and is block
/// diagonal in [`mirror_basis`]: `m = sum_chi Q_chi B_chi Q_chi^T`, `B_chi = Q_chi^T m Q_chi`
/// (about `3n/8` square). The SVD of `m` is the union of the blocks' SVDs (singular vectors
/// `Q_chi U_chi`, `Q_chi V_chi`), so eight SVDs of an eighth of the size (64x less work) give the
/// same pseudo-inverse to round-off; the cut `rcond * sigma_max` uses the largest singular value
/// over all blocks, as [`pinv`] does. Each block's SVD is sequential (blocks run in parallel), so
/// the result does not depend on the thread count. Test `mirror_pinv_equals_the_full_svds`.
pub fn pinv_mirror(m: &DMatrix<f64>, p: usize, rcond: f64) -> Result<MirrorPinv, PinvError> {
    let n3 = m.nrows();
    if m.ncols() != n3 || n3 != 3 * unit_surface(p).len() {
        return Err(PinvError::Shape { rows: m.nrows(), cols: m.ncols(), p });
    }
    if let Some(v) = m.iter().find(|v| !v.is_finite()) {
        return Err(PinvError::NonFiniteEntry(*v));
    }
    let basis = mirror_basis(p);
    debug_assert_eq!(basis.iter().map(|b| b.len()).sum::<usize>(), n3);
    // per block: (singular values, U_chi (m x m), V_chi)
    type Block = SvdFactors;
    let blocks: Vec<Result<Block, PinvError>> = basis
        .par_iter()
        .map(|q| {
            let k = q.len();
            // B = Q^T m Q, column by column: w = m q_b (q_b sparse), B[:, b] = Q^T w
            let mut b = faer::Mat::<f64>::zeros(k, k);
            let mut w = vec![0.0; n3];
            for (jb, qb) in q.iter().enumerate() {
                w.iter_mut().for_each(|v| *v = 0.0);
                for &(j, x) in qb {
                    let col = m.column(j);
                    w.iter_mut().zip(col.iter()).for_each(|(wi, mij)| *wi += x * mij);
                }
                for (ia, qa) in q.iter().enumerate() {
                    b[(ia, jb)] = qa.iter().map(|&(i, x)| x * w[i]).sum();
                }
            }
            if k == 0 {
                return Ok((Vec::new(), faer::Mat::zeros(0, 0), faer::Mat::zeros(0, 0)));
            }
            thin_svd(b.as_ref(), faer::Par::Seq)
                .map_err(|why| PinvError::Svd { what: "a symmetry block of the kernel matrix", why })
        })
        .collect();
    let blocks: Vec<Block> = blocks.into_iter().collect::<Result<_, _>>()?;
    let smax = blocks.iter().flat_map(|b| b.0.iter().copied()).fold(0.0, f64::max);
    if !(smax.is_finite() && smax > 0.0) {
        return Err(PinvError::Spectrum(smax));
    }
    let cut = rcond * smax;
    let mut out = Vec::with_capacity(8);
    for ((sv, u, v), q) in blocks.iter().zip(basis) {
        let m = q.len();
        let kept: Vec<usize> = (0..sv.len()).filter(|&t| sv[t] > cut).collect();
        let r = kept.len();
        let mut ut = Dense { rows: r, cols: m, a: vec![0.0; r * m] };
        let mut w = Dense { rows: m, cols: r, a: vec![0.0; m * r] };
        for (c, &t) in kept.iter().enumerate() {
            let inv = 1.0 / sv[t];
            for i in 0..m {
                ut.a[c * m + i] = u[(i, t)];
                w.a[i * r + c] = v[(i, t)] * inv;
            }
        }
        if ut.a.iter().chain(&w.a).any(|v| !v.is_finite()) {
            return Err(PinvError::NonFiniteResult);
        }
        out.push(MirrorBlock { basis: q, ut, w });
    }
    Ok(MirrorPinv { n3, blocks: out })
}

/// The check-to-equivalent operators for one box size.
#[derive(Debug)]
pub struct C2E {
    /// Upward: check potential on the 2.95 surface -> equivalent density on the 1.05 surface.
    pub up: MirrorPinv,
    /// Downward: check potential on the 1.05 surface -> equivalent density on the 2.95 surface.
    pub down: MirrorPinv,
}

/// Where one engine set-up's operators came from, and what they cost (seconds). Sets found in
/// the process-wide cache count in none of the three.
#[derive(Clone, Debug, Default)]
pub struct SetupStats {
    /// Time getting check-to-equivalent operators (SVDs, or loading them).
    pub t_c2e: f64,
    /// Time building the M2M/L2L kernel matrices ([`Translations`]; never on disk).
    pub t_translations: f64,
    /// Time getting M2L kernel spectra.
    pub t_m2l: f64,
    /// Sets loaded from the disk cache.
    pub loaded: usize,
    /// Sets computed.
    pub computed: usize,
    /// Sets written to the disk cache.
    pub stored: usize,
    /// Failed writes to the disk cache (an I/O error: a folder that cannot be created or
    /// written, a full disk; a set used at several levels is retried at each); the reasons are
    /// in `notes`.
    pub store_failures: usize,
    /// Why disk files were rejected (and recomputed) or could not be written (each distinct
    /// reason once).
    pub notes: Vec<String>,
}

impl SetupStats {
    pub fn add(&mut self, o: &SetupStats) {
        self.t_c2e += o.t_c2e;
        self.t_translations += o.t_translations;
        self.t_m2l += o.t_m2l;
        self.loaded += o.loaded;
        self.computed += o.computed;
        self.stored += o.stored;
        self.store_failures += o.store_failures;
        for n in &o.notes {
            self.note(n.clone());
        }
    }
    /// Record a note, unless the same one is already there (a set that cannot be stored is
    /// retried at every level of a tree that uses it, with the same message).
    pub fn note(&mut self, n: String) {
        if !self.notes.contains(&n) {
            self.notes.push(n);
        }
    }
}

/// Process-wide cache key, by value: kernel name, parameter bits, order, box half-width bits.
type CacheKey = (&'static str, [u64; 2], usize, u64);
static CACHE: OnceLock<Mutex<HashMap<CacheKey, Arc<C2E>>>> = OnceLock::new();

fn cache_key<K: Kernel>(k: &K, p: usize, h: f64) -> CacheKey {
    let q = k.parameters();
    (k.name(), [q[0].to_bits(), q[1].to_bits()], p, h.to_bits())
}

/// The disk key of a set.
pub fn disk_key<K: Kernel>(kind: crate::cache::OpKind, k: &K, p: usize, h: f64) -> crate::cache::OpKey {
    crate::cache::OpKey { kind, kernel: k.name(), params: k.parameters(), p, h }
}

/// The half-width operators are built for: 1 for a homogeneous kernel (scaled), else `h`.
pub fn key_width<K: Kernel>(k: &K, h: f64) -> f64 {
    match k.scaling() {
        Scaling::Homogeneous { .. } => 1.0,
        Scaling::LengthScale { .. } => h,
    }
}

/// Look a set up on disk: `Some(payload)` on a hit; a rejected file is noted.
fn disk_load(
    disk: Option<&crate::cache::DiskCache>,
    key: &crate::cache::OpKey,
    st: &mut SetupStats,
) -> Option<Vec<f64>> {
    match disk?.load(key) {
        crate::cache::Load::Hit(d) => Some(d),
        crate::cache::Load::Miss => None,
        crate::cache::Load::Rejected(why) => {
            st.notes.push(why);
            None
        }
    }
}

/// Store a set on disk (when given), noting failures in `st`.
pub fn disk_store_pub(
    disk: Option<&crate::cache::DiskCache>,
    key: &crate::cache::OpKey,
    payload: &[f64],
    st: &mut SetupStats,
) {
    disk_store(disk, key, payload, st)
}

fn disk_store(disk: Option<&crate::cache::DiskCache>, key: &crate::cache::OpKey, payload: &[f64], st: &mut SetupStats) {
    if let Some(d) = disk {
        match d.store(key, payload) {
            Ok(true) => st.stored += 1,
            Ok(false) => st.note(format!(
                "{}: not stored, larger than the cache bound of {} bytes",
                key.file_name(),
                d.max_bytes()
            )),
            Err(e) => {
                st.store_failures += 1;
                st.note(format!("{}: could not be stored: {e}", d.dir().join(key.file_name()).display()))
            }
        }
    }
}

/// Reads a payload written as a sequence of `[rows, cols, rows * cols values]` blocks.
struct Reader<'a> {
    d: &'a [f64],
    at: usize,
}

impl Reader<'_> {
    fn dense(&mut self) -> Option<Dense> {
        let (r, c) = (*self.d.get(self.at)?, *self.d.get(self.at + 1)?);
        if !(r >= 0.0 && c >= 0.0 && r.fract() == 0.0 && c.fract() == 0.0 && r * c < 1e12) {
            return None;
        }
        let (rows, cols) = (r as usize, c as usize);
        let a = self.d.get(self.at + 2..self.at + 2 + rows * cols)?.to_vec();
        self.at += 2 + rows * cols;
        Some(Dense { rows, cols, a })
    }
    fn done(&self) -> bool {
        self.at == self.d.len()
    }
}

fn push_dense(out: &mut Vec<f64>, m: &Dense) {
    out.push(m.rows as f64);
    out.push(m.cols as f64);
    out.extend_from_slice(&m.a);
}

/// The check-to-equivalent operators of a box of half-width `h` (not cached; see [`c2e_for`]).
pub fn build_c2e<K: Kernel>(k: &K, p: usize, h: f64) -> Result<C2E, crate::FmmError> {
    let unit = unit_surface(p);
    let o = [0.0; 3];
    let (mut inner, mut outer) = (Vec::new(), Vec::new());
    box_surface(&unit, &o, R_INNER, h, &mut inner);
    box_surface(&unit, &o, R_OUTER, h, &mut outer);
    let up = pinv_mirror(&kernel_matrix(k, &outer, &inner), p, rcond(p)).map_err(|why| {
        crate::FmmError::Operators(format!(
            "{} kernel at order {p}: no check-to-equivalent operator for boxes of half-width {h:e}: {why} (are the \
             points spread over a range far beyond the kernel's length scale?)",
            k.name()
        ))
    })?;
    // K(inner, outer) = K(outer, inner)^T for a symmetric kernel (G(x) = G(-x) = G(x)^T), so
    // the downward operator is the transpose of the upward one
    let down = up.transpose();
    Ok(C2E { up, down })
}

/// Check-to-equivalent operators for a box of half-width `h`, and the factor to multiply their
/// output by. Cached process-wide, and on disk when `disk` is given.
pub fn c2e_for<K: Kernel>(
    k: &K,
    p: usize,
    h: f64,
    disk: Option<&crate::cache::DiskCache>,
    st: &mut SetupStats,
) -> Result<(Arc<C2E>, f64), crate::FmmError> {
    let scale = match k.scaling() {
        // K_h = h^d K_1, so pinv(K_h) = h^-d pinv(K_1)
        Scaling::Homogeneous { degree } => h.powi(-degree),
        Scaling::LengthScale { .. } => 1.0,
    };
    let key_h = key_width(k, h);
    let key = cache_key(k, p, key_h);
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    let dk = disk_key(crate::cache::OpKind::C2E, k, p, key_h);
    let known = cache.lock().unwrap().get(&key).cloned();
    if let Some(c) = known {
        // computed earlier in this process: make sure the disk has it too
        if disk.is_some_and(|d| !d.contains(&dk)) {
            store_c2e(disk, &dk, &c, st);
        }
        return Ok((c, scale));
    }
    let t = std::time::Instant::now();
    let loaded = disk_load(disk, &dk, st).and_then(|d| {
        let r = MirrorPinv::from_payload(&d, p);
        if r.is_none() {
            st.notes.push(format!("{}: payload has the wrong shape; recomputed", dk.file_name()));
        }
        r
    });
    let c = match loaded {
        Some(up) => {
            st.loaded += 1;
            let down = up.transpose();
            C2E { up, down }
        }
        None => {
            let c = build_c2e(k, p, key_h)?;
            st.computed += 1;
            store_c2e(disk, &dk, &c, st);
            c
        }
    };
    st.t_c2e += t.elapsed().as_secs_f64();
    let c = Arc::new(c);
    let mut g = cache.lock().unwrap();
    evict_unused(&mut g);
    let c = g.entry(key).or_insert(c).clone();
    Ok((c, scale))
}

fn store_c2e(disk: Option<&crate::cache::DiskCache>, dk: &crate::cache::OpKey, c: &C2E, st: &mut SetupStats) {
    if disk.is_some() {
        disk_store(disk, dk, &c.up.payload(), st);
    }
}

/// Drop the process-wide operator caches (sets that engines still hold stay alive with them):
/// for tests and measurements of a cold or disk-warm start within one process.
pub fn clear_process_caches() {
    if let Some(c) = CACHE.get() {
        c.lock().unwrap().clear();
    }
    if let Some(c) = TCACHE.get() {
        c.lock().unwrap().clear();
    }
}

/// How many box sizes have cached check-to-equivalent operators for kernel `k` and order `p`
/// (one for a homogeneous kernel; for a kernel with a length scale, one per box size met).
pub fn cached_sizes<K: Kernel>(k: &K, p: usize) -> usize {
    let (name, q, _, _) = cache_key(k, p, 1.0);
    CACHE
        .get()
        .map(|c| c.lock().unwrap().keys().filter(|(n, a, r, _)| *n == name && *a == q && *r == p).count())
        .unwrap_or(0)
}

/// Octant `o` of a child box: offset sign per dimension (bit `2 - d` of `o`, as the tree numbers
/// children).
pub fn octant_offset(o: usize, h_child: f64) -> Vec3 {
    [0, 1, 2].map(|d| if (o >> (2 - d)) & 1 == 1 { h_child } else { -h_child })
}

/// The parent-child translations of a homogeneous far kernel, as kernel matrices for a unit
/// parent (half-width 1), octant 0 only:
/// * M2M: the parent's upward check potential `+= K(parent up check, child up eq) child_up_eq`;
/// * L2L: the child's downward check potential `+= K(child dn check, parent dn eq) parent_dn_eq`;
///
/// each followed by the box's own check-to-equivalent product, which the passes apply anyway
/// (once per box, to the sum of all its check potentials: the children's or the parent's, the
/// P2M or the M2L and P2L ones). Octant `o`'s matrix is octant 0's mirror image,
/// `K_o = P_o K_0 P_o` with `P_o` the signed permutation of [`mirror_apply`] (every kernel here is
/// isotropic; [`reflect_translation`], test `reflected_kernel_matrices_equal_direct_ones`), so one
/// matrix per direction serves all octants and a level's children go through it as one blocked
/// product. For a parent of half-width `h` the matrices scale by `h^d` (`G(s x) = s^d G(x)`).
///
/// Until 2026-12-17 the engine composed `M_o = UC2E K_o` and `L_o = DC2E K_o` into dense matrices
/// (PVFMM's and exafmm-t's way): two `3n x rank x 3n` products per octant, 8.7 s of a 11.6 s set-up
/// at p 13 once the pseudo-inverses came from symmetry blocks, and the largest files of the disk
/// cache (172 MB at p 9, 864 MB at p 13). The kernel matrices cost `2 n^2` kernel evaluations and
/// are never stored; the evaluation adds one check-to-equivalent product per internal box in the
/// upward pass (the downward pass's is shared with the M2L).
///
/// Since 2026-12-25 both matrices are kept and applied in the blocks of the axis permutations
/// ([`AxisBlocked`]: octant 0's child lies on the parent's diagonal), about 0.28 of the dense
/// products' work and memory.
#[derive(Debug)]
pub struct Translations {
    /// `K(parent up check, child 0 up eq)`, unit parent (`3n x 3n`), in axis blocks.
    pub m2m0: AxisBlocked,
    /// `K(child 0 dn check, parent dn eq)`, unit parent, in axis blocks.
    pub l2l0: AxisBlocked,
    /// The two matrices dense, only after [`set_dense_translations`]`(true)` (then the passes
    /// apply them instead of the blocks: the comparison of `validation/fmm/README.md`, in one
    /// binary).
    pub dense: Option<(Dense, Dense)>,
    /// [`surface_mirror`]`(p, o)` for `o = 0..8`.
    pub perms: Vec<Vec<usize>>,
}

/// `y = P_o x` for a field of `3 n` reals on [`unit_surface`]: `y[3 a + c] = f_c x[3 perm[a] + c]`,
/// `f_c = -1` for a component that octant `o` reflects (`perm` = [`surface_mirror`]`(p, o)`, an
/// involution, so `P_o` is its own inverse).
pub fn mirror_apply(x: &[f64], perm: &[usize], o: usize, y: &mut [f64]) {
    let f: [f64; 3] = [0, 1, 2].map(|d| if (o >> (2 - d)) & 1 == 1 { -1.0 } else { 1.0 });
    for (a, &pa) in perm.iter().enumerate() {
        for c in 0..3 {
            y[3 * a + c] = f[c] * x[3 * pa + c];
        }
    }
}

fn dense_of(m: &DMatrix<f64>) -> Dense {
    let (rows, cols) = (m.nrows(), m.ncols());
    let mut a = vec![0.0; rows * cols];
    for i in 0..rows {
        for j in 0..cols {
            a[i * cols + j] = m[(i, j)];
        }
    }
    Dense { rows, cols, a }
}

/// Octant `o`'s M2M kernel matrix for a parent of half-width `hp`:
/// `K(parent up check, child o up eq)`.
pub fn m2m_kernel_matrix<K: Kernel>(k: &K, p: usize, hp: f64, o: usize) -> Dense {
    let unit = unit_surface(p);
    let (mut pchk, mut ceq) = (Vec::new(), Vec::new());
    box_surface(&unit, &[0.0; 3], R_OUTER, hp, &mut pchk);
    box_surface(&unit, &octant_offset(o, 0.5 * hp), R_INNER, 0.5 * hp, &mut ceq);
    dense_of(&kernel_matrix(k, &pchk, &ceq))
}

/// Octant `o`'s L2L kernel matrix for a parent of half-width `hp`:
/// `K(child o dn check, parent dn eq)`.
pub fn l2l_kernel_matrix<K: Kernel>(k: &K, p: usize, hp: f64, o: usize) -> Dense {
    let unit = unit_surface(p);
    let (mut cchk, mut peq) = (Vec::new(), Vec::new());
    box_surface(&unit, &octant_offset(o, 0.5 * hp), R_INNER, 0.5 * hp, &mut cchk);
    box_surface(&unit, &[0.0; 3], R_OUTER, hp, &mut peq);
    dense_of(&kernel_matrix(k, &cchk, &peq))
}

/// The mirror of [`unit_surface`] that takes octant 0 to octant `o`: `perm[a]` is the index of
/// `R u_a`, `R` the reflection `x_d -> -x_d` in each dimension `d` where `o`'s offset
/// ([`octant_offset`]) is positive. The surface grid is symmetric (`c(p-1-i) = -c(i)`), so `R`
/// maps it onto itself; points are matched by their grid indices, not by rounding coordinates.
pub fn surface_mirror(p: usize, o: usize) -> Vec<usize> {
    let flip: [bool; 3] = [0, 1, 2].map(|d| (o >> (2 - d)) & 1 == 1);
    let grid = surface_grid(p);
    let index: HashMap<[usize; 3], usize> = grid.iter().enumerate().map(|(a, g)| (*g, a)).collect();
    grid.iter()
        .map(|g| {
            let m: [usize; 3] = [0, 1, 2].map(|d| if flip[d] { p - 1 - g[d] } else { g[d] });
            index[&m]
        })
        .collect()
}

/// Octant `o`'s translation from octant 0's, `m0`, by reflection.
///
/// Every kernel here is an isotropic tensor, `G(x) = a(r) I + b(r) x x^T`, so `G(R x) = R G(x) R`
/// for a reflection `R` (`R^2 = I`). The parent's surfaces are invariant under `R` and the child's
/// surfaces of octant `o` are the images of octant 0's, point `a` of one being the image of point
/// `perm[a]` ([`surface_mirror`]) of the other; the pseudo-inverse of an `R`-invariant matrix is
/// `R`-invariant. So, with `f_c = -1` for a reflected component `c` and `+1` otherwise,
///
/// `M_o[3a + c, 3b + d] = f_c f_d M_0[3 perm[a] + c, 3 perm[b] + d]`,
///
/// for a composed translation `M_o = pinv K_o` as for the kernel matrix `K_o` itself (test
/// `reflected_kernel_matrices_equal_direct_ones`). A signed permutation copies entries, so the
/// result is deterministic. The passes apply it to vectors instead ([`mirror_apply`]).
pub fn reflect_translation(m0: &Dense, perm: &[usize], o: usize) -> Dense {
    let n = perm.len();
    assert!(m0.rows == 3 * n && m0.cols == 3 * n, "translation of {} points: {} x {}", n, m0.rows, m0.cols);
    let f: [f64; 3] = [0, 1, 2].map(|d| if (o >> (2 - d)) & 1 == 1 { -1.0 } else { 1.0 });
    let cols = m0.cols;
    let mut a = vec![0.0; m0.rows * cols];
    for (ra, &pa) in perm.iter().enumerate() {
        for c in 0..3 {
            let src = &m0.a[(3 * pa + c) * cols..(3 * pa + c + 1) * cols];
            let dst = &mut a[(3 * ra + c) * cols..(3 * ra + c + 1) * cols];
            for (rb, &pb) in perm.iter().enumerate() {
                for d in 0..3 {
                    dst[3 * rb + d] = f[c] * f[d] * src[3 * pb + d];
                }
            }
        }
    }
    Dense { rows: m0.rows, cols, a }
}

static TCACHE: OnceLock<Mutex<HashMap<CacheKey, Arc<Translations>>>> = OnceLock::new();

/// Most cached operator sets per cache before unused ones are dropped. Kernels with a length
/// scale get one set per box size (at p 11 about 0.1 GB), so an
/// unbounded cache grows with every new tree size; sets an engine still holds (an `Arc` beyond
/// the cache's own) are always kept.
const CACHE_MAX: usize = 24;

fn evict_unused<T>(m: &mut HashMap<CacheKey, Arc<T>>) {
    if m.len() >= CACHE_MAX {
        m.retain(|_, v| Arc::strong_count(v) > 1);
    }
}

/// The parent-child translation matrices of a homogeneous kernel at order `p` (cached
/// process-wide; cheap to build, so never on disk). Fails for a kernel with a length scale, whose
/// M2M and L2L run by kernel evaluation.
pub fn translations_for<K: Kernel>(k: &K, p: usize, st: &mut SetupStats) -> Result<Arc<Translations>, crate::FmmError> {
    if !matches!(k.scaling(), Scaling::Homogeneous { .. }) {
        return Err(crate::FmmError::Operators(format!(
            "{} kernel: stored translations need a homogeneous kernel",
            k.name()
        )));
    }
    let key = cache_key(k, p, 1.0);
    let cache = TCACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(t) = cache.lock().unwrap().get(&key) {
        return Ok(t.clone());
    }
    let t = std::time::Instant::now();
    let (m2m0, l2l0) = rayon::join(|| m2m_kernel_matrix(k, p, 1.0, 0), || l2l_kernel_matrix(k, p, 1.0, 0));
    if m2m0.a.iter().chain(&l2l0.a).any(|v| !v.is_finite()) {
        return Err(crate::FmmError::Operators(format!(
            "{} kernel at order {p}: a non-finite translation entry",
            k.name()
        )));
    }
    let perms = (0..8).map(|o| surface_mirror(p, o)).collect();
    let (mb, lb) = rayon::join(|| AxisBlocked::new(&m2m0, p), || AxisBlocked::new(&l2l0, p));
    let dense = DENSE_TRANSLATIONS.load(std::sync::atomic::Ordering::Relaxed).then_some((m2m0, l2l0));
    let tr = Arc::new(Translations { m2m0: mb, l2l0: lb, dense, perms });
    st.t_translations += t.elapsed().as_secs_f64();
    let mut g = cache.lock().unwrap();
    evict_unused(&mut g);
    Ok(g.entry(key).or_insert(tr).clone())
}

/// Whether translations built from now on keep their dense matrices too and the passes use
/// them instead of the axis blocks ([`set_dense_translations`]).
static DENSE_TRANSLATIONS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// For comparisons only: `true` makes the M2M/L2L translations built after this call apply
/// their dense matrices (the code before the axis blocks, bitwise) instead of [`AxisBlocked`].
/// Process-wide; the library reads no environment: `lamina` sets it from
/// `LAMINA_FMM_DENSE_TRANSLATIONS=1`. Translations already built (and cached in the process)
/// keep the form they were built with, so call it before the first evaluation.
pub fn set_dense_translations(on: bool) {
    DENSE_TRANSLATIONS.store(on, std::sync::atomic::Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;
    use lamina_kernels::{Brinkman, Oseen, Regularized};

    /// Deterministic numbers in [-1, 1).
    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// Octants 1-7 of the M2M and L2L kernel matrices by reflection of octant 0's, against the
    /// matrices evaluated directly: equal to round-off entry by entry, and the signed permutation
    /// applied to vectors (`P_o K_0 P_o x`, as the passes do) equals `K_o x`.
    fn check<K: Kernel>(k: &K, p: usize, hp: f64) {
        let n3 = 3 * unit_surface(p).len();
        let (m0, l0) = (m2m_kernel_matrix(k, p, hp, 0), l2l_kernel_matrix(k, p, hp, 0));
        let mut seed = 7u64;
        let x: Vec<f64> = (0..n3).map(|_| lcg(&mut seed)).collect();
        for o in 1..8 {
            let perm = surface_mirror(p, o);
            assert!(perm.iter().enumerate().all(|(a, &b)| perm[b] == a), "not an involution");
            for (k0, ko) in [(&m0, m2m_kernel_matrix(k, p, hp, o)), (&l0, l2l_kernel_matrix(k, p, hp, o))] {
                let big = ko.a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let r = reflect_translation(k0, &perm, o);
                let d = r.a.iter().zip(&ko.a).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                assert!(d <= 1e-14 * big, "p {p} octant {o}: reflected entries off by {d:e} (largest {big:e})");
                // as vectors: P_o K_0 P_o x
                let (mut px, mut y, mut z, mut w) = (vec![0.0; n3], vec![0.0; n3], vec![0.0; n3], vec![0.0; n3]);
                mirror_apply(&x, &perm, o, &mut px);
                k0.matvec(&px, 1.0, &mut y);
                mirror_apply(&y, &perm, o, &mut z);
                ko.matvec(&x, 1.0, &mut w);
                let (dn, wn) = (
                    z.iter().zip(&w).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt(),
                    w.iter().map(|v| v * v).sum::<f64>().sqrt(),
                );
                assert!(dn <= 1e-13 * wn, "p {p} octant {o}: P K_0 P x off by {dn:e} of {wn:e}");
                // not trivially so: octant o's matrix differs from octant 0's
                let d0 = k0.a.iter().zip(&ko.a).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                assert!(d0 > 1e-3 * big, "p {p} octant {o}: equal to octant 0's");
            }
        }
    }

    #[test]
    fn reflected_kernel_matrices_equal_direct_ones() {
        check(&Oseen, 4, 1.0);
        check(&Oseen, 7, 1.0);
        check(&Regularized::new(5.0), 5, 0.5);
        check(&Brinkman::new(2.0, 50.0), 5, 0.5);
    }
}

#[cfg(test)]
mod mirror_tests {
    use super::*;
    use lamina_kernels::{Brinkman, Oseen, Regularized};

    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// `n` points on the sphere of radius `r` about the origin, in random directions.
    fn on_sphere(n: usize, r: f64, seed: &mut u64) -> Vec<Vec3> {
        (0..n)
            .map(|_| {
                let v = [lcg(seed), lcg(seed), lcg(seed)];
                let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-3);
                v.map(|x| r * x / len)
            })
            .collect()
    }

    /// Singular values of a pseudo-inverse's kept triples (`1 / |column of V S^-1|`), descending.
    fn sigmas(pi: &Pinv) -> Vec<f64> {
        let (k, cols) = (pi.rank(), pi.second.rows);
        let mut s: Vec<f64> =
            (0..k).map(|t| 1.0 / (0..cols).map(|i| pi.second.a[i * k + t].powi(2)).sum::<f64>().sqrt()).collect();
        s.sort_by(|a, b| b.total_cmp(a));
        s
    }

    fn check<K: Kernel>(k: &K, p: usize, h: f64, tol: f64) {
        let unit = unit_surface(p);
        let n3 = 3 * unit.len();
        // the basis is orthonormal and complete
        let basis = mirror_basis(p);
        assert_eq!(basis.iter().map(|b| b.len()).sum::<usize>(), n3, "p {p}: basis size");
        let mut dense = DMatrix::<f64>::zeros(n3, n3);
        let mut j = 0;
        for cols in &basis {
            for c in cols {
                for &(i, x) in c {
                    dense[(i, j)] = x;
                }
                j += 1;
            }
        }
        let gram = dense.transpose() * &dense;
        let off = (gram - DMatrix::<f64>::identity(n3, n3)).abs().max();
        assert!(off < 1e-14, "p {p}: basis not orthonormal ({off:e})");

        let (mut inner, mut outer) = (Vec::new(), Vec::new());
        box_surface(&unit, &[0.0; 3], R_INNER, h, &mut inner);
        box_surface(&unit, &[0.0; 3], R_OUTER, h, &mut outer);
        let m = kernel_matrix(k, &outer, &inner);
        let full = pinv(m.clone(), rcond(p)).unwrap();
        let blk = pinv_mirror(&m, p, rcond(p)).unwrap();
        // the same singular values (the blocks' union is the whole spectrum)
        let mut sb = blk.sigmas();
        sb.sort_by(|a, b| b.total_cmp(a));
        let sf = sigmas(&full);
        assert!(sf.len().abs_diff(sb.len()) <= 1, "p {p}: ranks {} and {}", sf.len(), sb.len());
        let smax = sf[0];
        for (a, b) in sf.iter().zip(&sb) {
            assert!((a - b).abs() <= 1e-11 * smax, "p {p}: singular values {a:e} and {b:e}");
        }
        // the same equivalent densities' far fields, for sources inside the box
        let mut seed = 11u64;
        let src: Vec<Vec3> = (0..30).map(|_| [0, 1, 2].map(|_| 0.9 * h * lcg(&mut seed))).collect();
        let f: Vec<f64> = (0..3 * src.len()).map(|_| lcg(&mut seed)).collect();
        let fv = nalgebra::DVector::from_vec(f);
        let chk = &kernel_matrix(k, &outer, &src) * &fv;
        let (mut xf, mut xb, mut tmp) = (vec![0.0; n3], vec![0.0; n3], Vec::new());
        full.apply(chk.as_slice(), 1.0, &mut xf, &mut tmp);
        blk.apply(chk.as_slice(), 1.0, &mut xb);
        // the transpose is the downward operator: sources outside the box, their potential on the
        // inner (check) surface, the equivalent density on the outer surface, its field inside
        let out_src = on_sphere(30, 4.0 * h, &mut seed);
        let dchk = &kernel_matrix(k, &inner, &out_src) * &fv;
        let (mut yt, mut yf) = (vec![0.0; n3], vec![0.0; n3]);
        blk.transpose().apply(dchk.as_slice(), 1.0, &mut yt);
        full.transpose().apply(dchk.as_slice(), 1.0, &mut yf, &mut tmp);
        let inside: Vec<Vec3> = (0..40).map(|_| [0, 1, 2].map(|_| 0.5 * h * lcg(&mut seed))).collect();
        let gi = kernel_matrix(k, &inside, &outer);
        let (vt, vf) = (&gi * nalgebra::DVector::from_vec(yt), &gi * nalgebra::DVector::from_vec(yf));
        let dtruth = &kernel_matrix(k, &inside, &out_src) * &fv;
        let dt = (&vt - &vf).norm() / dtruth.norm();
        assert!(dt <= tol, "p {p}: downward fields of the two transposes differ by {dt:e}");
        assert!((&vt - &dtruth).norm() / dtruth.norm() <= 1e-3, "p {p}: downward fit off");
        let back = MirrorPinv::from_payload(&blk.payload(), p).expect("payload decodes");
        let mut xr = vec![0.0; n3];
        back.apply(chk.as_slice(), 1.0, &mut xr);
        assert!(xr == xb, "p {p}: the decoded payload is not the same operator");
        let far = on_sphere(40, 4.0 * h, &mut seed);
        let g = kernel_matrix(k, &far, &inner);
        let (uf, ub) = (&g * nalgebra::DVector::from_vec(xf), &g * nalgebra::DVector::from_vec(xb));
        let truth = &kernel_matrix(k, &far, &src) * &fv;
        let d = (&uf - &ub).norm() / truth.norm();
        let e = (&ub - &truth).norm() / truth.norm();
        assert!(d <= tol, "p {p}: fields of the two pseudo-inverses differ by {d:e}");
        assert!(e <= 1e-3, "p {p}: the fitted far field is off by {e:e}");
    }

    /// The pseudo-inverses fail with a typed error, whose message names the problem as the
    /// operator set-up's error message quotes it.
    #[test]
    fn pinv_errors_are_typed() {
        let mut m = DMatrix::<f64>::identity(6, 6);
        m[(2, 3)] = f64::NAN;
        let e = pinv(m.clone(), 1e-12).err().unwrap();
        assert!(matches!(e, PinvError::NonFiniteEntry(v) if v.is_nan()), "{e:?}");
        assert_eq!(e.to_string(), "the kernel matrix has a non-finite entry (NaN)");
        let e = pinv(DMatrix::<f64>::zeros(4, 4), 1e-12).err().unwrap();
        assert_eq!(e, PinvError::Spectrum(0.0));
        let e = pinv_mirror(&m, 2, 1e-12).err().unwrap();
        assert_eq!(e, PinvError::Shape { rows: 6, cols: 6, p: 2 });
        assert_eq!(e.to_string(), "pinv_mirror: a 6 x 6 matrix is not a kernel matrix of order 2");
    }

    #[test]
    fn mirror_pinv_equals_the_full_svds() {
        check(&Oseen, 4, 1.0, 1e-10);
        check(&Oseen, 7, 1.0, 1e-10);
        check(&Regularized::new(5.0), 5, 0.5, 1e-10);
        check(&Brinkman::new(2.0, 50.0), 6, 0.7, 1e-10);
    }
}
