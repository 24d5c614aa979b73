//! KIFMM operators built from kernel evaluations only.
//!
//! Surfaces (Ying, Biros & Zorin 2004; the radii every peer uses): `p` points per edge of a cube
//! surface, `6 (p - 1)^2 + 2` points. For a box of half-width `h` and centre `c`:
//! * upward equivalent surface at `1.05 h`, upward check surface at `2.95 h`;
//! * downward equivalent surface at `2.95 h`, downward check surface at `1.05 h`.
//!
//! Check-to-equivalent operators are truncated pseudo-inverses of the kernel matrix
//! `K(check, equivalent)` (3 unknowns per point), computed by SVD (faer), singular values
//! below `RCOND * sigma_max` dropped. PVFMM/exafmm-t use about `4 eps sigma_max`; here (3x3
//! kernel) keeping singular values below ~1e-10 sigma_max made the far field *worse* (measured with
//! `examples/p2m.rs`: the check residual grows), so the cut is 1e-9; it also
//! regularizes the Stokes single layer, whose normal density has a near null space).
//!
//! Homogeneous kernels (`G(s x) = s^d G(x)`) use one operator set for the unit box, scaled by
//! `h^-d`; kernels with a length scale get one set per box size. Both are cached process-wide,
//! keyed by kernel parameters, `p` and (when needed) the box size.

use lamina_kernels::{Kernel, Scaling, Vec3};
use nalgebra::DMatrix;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

pub const R_INNER: f64 = 1.05;
pub const R_OUTER: f64 = 2.95;
/// Relative singular-value cut of the pseudo-inverses.
pub const RCOND: f64 = 1e-9;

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

/// Truncated pseudo-inverse by SVD (faer: blocked, threaded).
pub fn pinv(m: DMatrix<f64>, rcond: f64) -> Dense {
    let (rows, cols) = (m.nrows(), m.ncols());
    let fm = faer::Mat::<f64>::from_fn(rows, cols, |i, j| m[(i, j)]);
    let svd = fm.thin_svd().expect("SVD of a finite kernel matrix");
    let (u, v, s) = (svd.U(), svd.V(), svd.S().column_vector());
    let k = s.nrows();
    let smax = (0..k).map(|i| s[i]).fold(0.0, f64::max);
    // pinv = V S^-1 U^T : (cols x rows)
    let mut a = vec![0.0; cols * rows];
    for t in 0..k {
        let sv = s[t];
        if !(sv > rcond * smax) {
            continue;
        }
        let inv = 1.0 / sv;
        for i in 0..cols {
            let vi = v[(i, t)] * inv;
            let row = &mut a[i * rows..(i + 1) * rows];
            for (j, r) in row.iter_mut().enumerate() {
                *r += vi * u[(j, t)];
            }
        }
    }
    Dense { rows: cols, cols: rows, a }
}

/// The check-to-equivalent operators for one box size.
#[derive(Debug)]
pub struct C2E {
    /// Upward: check potential on the 2.95 surface -> equivalent density on the 1.05 surface.
    pub up: Dense,
    /// Downward: check potential on the 1.05 surface -> equivalent density on the 2.95 surface.
    pub down: Dense,
}

type CacheKey = (String, usize, u64);
static CACHE: OnceLock<Mutex<HashMap<CacheKey, Arc<C2E>>>> = OnceLock::new();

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
    let unit = unit_surface(p);
    let o = [0.0; 3];
    let (mut inner, mut outer) = (Vec::new(), Vec::new());
    box_surface(&unit, &o, R_INNER, key_h, &mut inner);
    box_surface(&unit, &o, R_OUTER, key_h, &mut outer);
    let rc = std::env::var("LAMINA_FMM_RCOND").ok().and_then(|s| s.parse().ok()).unwrap_or(RCOND);
    let up = pinv(kernel_matrix(k, &outer, &inner), rc);
    // K(inner, outer) = K(outer, inner)^T for a symmetric kernel (G(x) = G(-x) = G(x)^T), so
    // the downward operator is the transpose of the upward one
    let mut down = Dense { rows: up.cols, cols: up.rows, a: vec![0.0; up.a.len()] };
    for i in 0..up.rows {
        for j in 0..up.cols {
            down.a[j * up.rows + i] = up.a[i * up.cols + j];
        }
    }
    let c = Arc::new(C2E { up, down });
    cache.lock().unwrap().insert(key, c.clone());
    (c, scale)
}
