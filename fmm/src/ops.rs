//! KIFMM operators built from kernel evaluations only.
//!
//! Surfaces (Ying, Biros & Zorin 2004; the radii every peer uses): `p` points per edge of a cube
//! surface, `6 (p - 1)^2 + 2` points. For a box of half-width `h` and centre `c`:
//! * upward equivalent surface at `1.05 h`, upward check surface at `2.95 h`;
//! * downward equivalent surface at `2.95 h`, downward check surface at `1.05 h`.
//!
//! Check-to-equivalent operators are truncated pseudo-inverses of the kernel matrix
//! `K(check, equivalent)` (3 unknowns per point), computed by SVD (faer) and kept as two factors
//! ([`Pinv`]); singular values below `rcond(p) * sigma_max` are dropped ([`rcond`]: 1e-9 at low
//! order, where a looser cut keeps the equivalent density smooth between check points, down to
//! 1e-14 at high order, where the cut is the error floor). The Stokes single layer's normal
//! density (no flow outside) is the null space the cut removes.
//!
//! Parent-child translations (M2M, L2L) are composed once per octant into dense `3n x 3n`
//! matrices ([`Translations`]) and applied to all boxes of a level as blocked products.
//!
//! Homogeneous kernels (`G(s x) = s^d G(x)`) use one operator set for the unit box, scaled by
//! `h^-d`; kernels with a length scale get one set per box size. Both are cached process-wide,
//! keyed by kernel parameters, `p` and (when needed) the box size.

use lamina_kernels::{Kernel, Scaling, Vec3};
use nalgebra::DMatrix;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

pub const R_INNER: f64 = 1.05;
pub const R_OUTER: f64 = 2.95;
/// Tasks of the SVDs (fixed, see [`pinv`]).
const SVD_TASKS: usize = 2;
/// Vectors per blocked product in [`Pinv::apply_batch`].
pub const BATCH: usize = 64;
/// Relative singular-value cut of the pseudo-inverses, by surface order (measured with
/// `examples/fitexp.rs` and whole-FMM runs against the direct sum, `validation/fmm/`): keeping
/// more singular values lets the equivalent density oscillate between the check points, which
/// costs accuracy at low order, while at high order the cut itself is the error floor.
/// p <= 10: 1e-9; p 11, 12: 1e-12; p >= 13: 1e-14 (20k disc points, leaf 200: p 10 1.9e-8 with
/// 1e-9 against 1.1e-7 with 1e-14; p 14 2.1e-11 with 1e-14 against 9.0e-10 with 1e-9).
pub fn rcond(p: usize) -> f64 {
    match p {
        0..=10 => 1e-9,
        11..=12 => 1e-12,
        _ => 1e-14,
    }
}

/// Points of the surface of the cube `[-1, 1]^3` with `p` points per edge, in a fixed order.
pub fn unit_surface(p: usize) -> Vec<Vec3> {
    let mut pts = Vec::new();
    if p < 2 {
        return vec![[0.0; 3]];
    }
    let c = |i: usize| -1.0 + 2.0 * i as f64 / (p - 1) as f64;
    for i in 0..p {
        for j in 0..p {
            for k in 0..p {
                let ext = |a: usize| a == 0 || a == p - 1;
                if ext(i) || ext(j) || ext(k) {
                    pts.push([c(i), c(j), c(k)]);
                }
            }
        }
    }
    pts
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

/// AVX-512F + FMA available (checked once).
pub fn avx512_ok() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static OK: OnceLock<bool> = OnceLock::new();
        *OK.get_or_init(|| is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// AVX2 + FMA available (checked once).
pub fn simd_ok() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static OK: OnceLock<bool> = OnceLock::new();
        *OK.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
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

/// Truncated pseudo-inverse by SVD (faer: blocked, threaded), singular values below
/// `rcond * sigma_max` dropped.
pub fn pinv(m: DMatrix<f64>, rcond: f64) -> Pinv {
    let (rows, cols) = (m.nrows(), m.ncols());
    let fm = faer::Mat::<f64>::from_fn(rows, cols, |i, j| m[(i, j)]);
    // a fixed task count (not the pool's thread count): faer splits the work by it, so the
    // factors are the same for any number of threads (tested)
    let par = faer::Par::rayon(SVD_TASKS);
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
        fm.as_ref(),
        ss.as_mut(),
        Some(uu.as_mut()),
        Some(vv.as_mut()),
        par,
        faer::dyn_stack::MemStack::new(&mut mem),
        Default::default(),
    )
    .expect("SVD of a finite kernel matrix");
    let (u, v, s) = (uu.as_ref(), vv.as_ref(), ss.column_vector());
    let smax = (0..s.nrows()).map(|i| s[i]).fold(0.0, f64::max);
    let kept: Vec<usize> = (0..s.nrows()).filter(|&t| s[t] > rcond * smax).collect();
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
    Pinv { first, second }
}

/// The check-to-equivalent operators for one box size.
#[derive(Debug)]
pub struct C2E {
    /// Upward: check potential on the 2.95 surface -> equivalent density on the 1.05 surface.
    pub up: Pinv,
    /// Downward: check potential on the 1.05 surface -> equivalent density on the 2.95 surface.
    pub down: Pinv,
}

type CacheKey = (String, usize, u64);
static CACHE: OnceLock<Mutex<HashMap<CacheKey, Arc<C2E>>>> = OnceLock::new();

/// The check-to-equivalent operators of a box of half-width `h` (not cached; see [`c2e_for`]).
pub fn build_c2e<K: Kernel>(k: &K, p: usize, h: f64) -> C2E {
    let unit = unit_surface(p);
    let o = [0.0; 3];
    let (mut inner, mut outer) = (Vec::new(), Vec::new());
    box_surface(&unit, &o, R_INNER, h, &mut inner);
    box_surface(&unit, &o, R_OUTER, h, &mut outer);
    let rc = std::env::var("LAMINA_FMM_RCOND").ok().and_then(|s| s.parse().ok()).unwrap_or(rcond(p));
    let up = pinv(kernel_matrix(k, &outer, &inner), rc);
    // K(inner, outer) = K(outer, inner)^T for a symmetric kernel (G(x) = G(-x) = G(x)^T), so
    // the downward operator is the transpose of the upward one
    let down = up.transpose();
    C2E { up, down }
}

/// Check-to-equivalent operators for a box of half-width `h`, and the factor to multiply their
/// output by. Cached process-wide.
pub fn c2e_for<K: Kernel>(k: &K, p: usize, h: f64) -> (Arc<C2E>, f64) {
    let (key_h, scale) = match k.scaling() {
        // K_h = h^d K_1, so pinv(K_h) = h^-d pinv(K_1)
        Scaling::Homogeneous { degree } => (1.0, h.powi(-degree)),
        Scaling::LengthScale { .. } => (h, 1.0),
    };
    let key = (format!("{k:?}"), p, key_h.to_bits());
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(c) = cache.lock().unwrap().get(&key) {
        return (c.clone(), scale);
    }
    let c = Arc::new(build_c2e(k, p, key_h));
    let mut g = cache.lock().unwrap();
    evict_unused(&mut g);
    g.insert(key, c.clone());
    (c, scale)
}

/// How many box sizes have cached check-to-equivalent operators for kernel `k` and order `p`
/// (one for a homogeneous kernel; for a kernel with a length scale, one per box size met).
pub fn cached_sizes<K: Kernel>(k: &K, p: usize) -> usize {
    let name = format!("{k:?}");
    CACHE.get().map(|c| c.lock().unwrap().keys().filter(|(n, q, _)| *n == name && *q == p).count()).unwrap_or(0)
}

/// Octant `o` of a child box: offset sign per dimension (bit `2 - d` of `o`, as the tree numbers
/// children).
pub fn octant_offset(o: usize, h_child: f64) -> Vec3 {
    [0, 1, 2].map(|d| if (o >> (2 - d)) & 1 == 1 { h_child } else { -h_child })
}

/// `s * pinv * kc` formed explicitly (`cols x kc.ncols()`, row-major): the columns of `kc` go
/// through [`Pinv::apply_batch`] (two factors, fixed chunks), so the operator does not depend on
/// the thread count.
fn compose(pi: &Pinv, s: f64, kc: &DMatrix<f64>) -> Dense {
    let (rows, cols, nk) = (pi.first.cols, pi.second.rows, kc.ncols());
    assert_eq!(kc.nrows(), rows);
    let mut y = vec![0.0; cols * nk];
    pi.apply_batch(kc.as_slice(), s, &mut y); // column-major in, column-major out
    let mut a = vec![0.0; cols * nk];
    for j in 0..nk {
        for i in 0..cols {
            a[i * nk + j] = y[j * cols + i];
        }
    }
    Dense { rows: cols, cols: nk, a }
}

/// Precomputed parent-child translations for one parent box size, built per octant on first use:
/// * M2M: `parent_up_eq += M_o child_up_eq`, `M_o = UC2E_parent K(parent up check, child up eq)`;
/// * L2L: `child_dn_eq += L_o parent_dn_eq`, `L_o = DC2E_child K(child dn check, parent dn eq)`.
///
/// For a homogeneous kernel both are scale invariant (the kernel's `h^d` and the pseudo-inverse's
/// `h^-d` cancel), so one set serves every level; otherwise one set per parent size.
pub struct Translations {
    hp: f64,
    p: usize,
    m2m: [OnceLock<Dense>; 8],
    l2l: [OnceLock<Dense>; 8],
}

impl Translations {
    pub fn m2m<K: Kernel>(&self, k: &K, o: usize) -> &Dense {
        self.m2m[o].get_or_init(|| {
            let unit = unit_surface(self.p);
            let (mut pchk, mut ceq) = (Vec::new(), Vec::new());
            box_surface(&unit, &[0.0; 3], R_OUTER, self.hp, &mut pchk);
            box_surface(&unit, &octant_offset(o, 0.5 * self.hp), R_INNER, 0.5 * self.hp, &mut ceq);
            let (c2e, s) = c2e_for(k, self.p, self.hp);
            compose(&c2e.up, s, &kernel_matrix(k, &pchk, &ceq))
        })
    }
    pub fn l2l<K: Kernel>(&self, k: &K, o: usize) -> &Dense {
        self.l2l[o].get_or_init(|| {
            let unit = unit_surface(self.p);
            let (mut cchk, mut peq) = (Vec::new(), Vec::new());
            box_surface(&unit, &octant_offset(o, 0.5 * self.hp), R_INNER, 0.5 * self.hp, &mut cchk);
            box_surface(&unit, &[0.0; 3], R_OUTER, self.hp, &mut peq);
            let (c2e, s) = c2e_for(k, self.p, 0.5 * self.hp);
            compose(&c2e.down, s, &kernel_matrix(k, &cchk, &peq))
        })
    }
}

static TCACHE: OnceLock<Mutex<HashMap<CacheKey, Arc<Translations>>>> = OnceLock::new();

/// Most cached operator sets per cache before unused ones are dropped. Kernels with a length
/// scale get one set per box size (at p 11 about 0.5 GB with the composed translations), so an
/// unbounded cache grows with every new tree size; sets an engine still holds (an `Arc` beyond
/// the cache's own) are always kept.
const CACHE_MAX: usize = 24;

fn evict_unused<T>(m: &mut HashMap<CacheKey, Arc<T>>) {
    if m.len() >= CACHE_MAX {
        m.retain(|_, v| Arc::strong_count(v) > 1);
    }
}

/// The parent-child translations for a parent of half-width `hp` (cached process-wide).
pub fn translations_for<K: Kernel>(k: &K, p: usize, hp: f64) -> Arc<Translations> {
    let key_h = match k.scaling() {
        Scaling::Homogeneous { .. } => 1.0,
        Scaling::LengthScale { .. } => hp,
    };
    let key = (format!("{k:?}"), p, key_h.to_bits());
    let cache = TCACHE.get_or_init(|| Mutex::new(HashMap::new()));
    let mut g = cache.lock().unwrap();
    if !g.contains_key(&key) {
        evict_unused(&mut g);
    }
    g.entry(key)
        .or_insert_with(|| {
            Arc::new(Translations {
                hp: key_h,
                p,
                m2m: std::array::from_fn(|_| OnceLock::new()),
                l2l: std::array::from_fn(|_| OnceLock::new()),
            })
        })
        .clone()
}
