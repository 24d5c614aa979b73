//! FFT-accelerated M2L (Ying, Biros & Zorin 2004, Sec. 3.3; PVFMM, kifmm).
//!
//! The upward equivalent surface (radius 1.05 h) and the downward check surface (radius 1.05 h)
//! are the boundary nodes of the same regular `p^3` grid with spacing `delta = 2.1 h / (p - 1)`.
//! For a source box at offset `2 h t` (`t` in `[-3, 3]^3`, `|t|_inf >= 2` for the V list),
//! `check_i = sum_j G(2 h t + (i - j) delta) q_j` is a discrete convolution: embedded in a periodic
//! grid of `M = 2p` points per side it becomes a pointwise product of 3-D FFTs, `C = K_t . Q`
//! (3x3 per frequency). Inputs are real, so only the half spectrum `kz <= M/2` is stored and
//! multiplied (Hermitian symmetry), and the full spectrum is rebuilt before the inverse transform.
//!
//! Layout of spectra ("run-major, split complex"): the `h` half-spectrum frequencies are cut into
//! runs of [`FREQ`]; per run, a density spectrum stores 6 arrays of `FREQ` reals (re x, im x, re y,
//! im y, re z, im z) and a kernel table 12 (re, im of xx, xy, xz, yy, yz, zz). The Hadamard product
//! of one run is then a fixed-length loop over separate real arrays, which the compiler
//! vectorizes fully, and a run's data (a few kB) stays in cache across the boxes that reuse it.
//!
//! Homogeneous kernels use one table of `K_t` (unit box, scaled by `h^degree`); kernels with a
//! length scale get one table per level. Tables are built lazily for the transfer vectors in use.

use lamina_kernels::{Kernel, Vec3};
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

pub type C64 = Complex<f64>;

/// Frequencies per run of the spectral layout.
pub const FREQ: usize = 64;

/// Index of a transfer vector `t` in `[-3, 3]^3`.
pub fn tv_index(t: [i32; 3]) -> usize {
    ((t[0] + 3) * 49 + (t[1] + 3) * 7 + (t[2] + 3)) as usize
}

pub struct FftPlan {
    pub p: usize,
    pub m: usize,
    /// Half-spectrum size `m * m * (m / 2 + 1)`.
    pub h: usize,
    /// Runs of [`FREQ`] frequencies (the last one zero-padded).
    pub nruns: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    /// Surface point (in `ops::unit_surface` order) -> its grid index in the `m^3` grid.
    pub grid_of_surface: Vec<usize>,
    /// Surface point -> its grid coordinates `(i, j, k)`, each below `p`.
    surface_ijk: Vec<[usize; 3]>,
}

impl FftPlan {
    pub fn new(p: usize) -> FftPlan {
        let m = 2 * p;
        let mut planner = FftPlanner::new();
        let (mut grid_of_surface, mut surface_ijk) = (Vec::new(), Vec::new());
        for i in 0..p {
            for j in 0..p {
                for k in 0..p {
                    let ext = |a: usize| a == 0 || a == p - 1;
                    if ext(i) || ext(j) || ext(k) {
                        grid_of_surface.push((i * m + j) * m + k);
                        surface_ijk.push([i, j, k]);
                    }
                }
            }
        }
        FftPlan {
            p,
            m,
            h: m * m * (m / 2 + 1),
            nruns: (m * m * (m / 2 + 1)).div_ceil(FREQ),
            fwd: planner.plan_fft_forward(m),
            inv: planner.plan_fft_inverse(m),
            grid_of_surface,
            surface_ijk,
        }
    }

    /// In-place 3-D FFT of an `m^3` array (`inverse`: unnormalized inverse). `line` is scratch:
    /// the y and x lines are gathered contiguously so that each direction is one batched call.
    fn fft3(&self, a: &mut [C64], inverse: bool, line: &mut Vec<C64>) {
        let m = self.m;
        let f = if inverse { &self.inv } else { &self.fwd };
        let m3 = m * m * m;
        line.resize(m3 + f.get_inplace_scratch_len(), C64::new(0.0, 0.0));
        let (buf, scratch) = line.split_at_mut(m3);
        f.process_with_scratch(a, scratch); // along z: contiguous lines
                                            // along y: buf[(x, z, y)]
        for x in 0..m {
            for y in 0..m {
                for z in 0..m {
                    buf[(x * m + z) * m + y] = a[(x * m + y) * m + z];
                }
            }
        }
        f.process_with_scratch(buf, scratch);
        // along x: a[(y, z, x)] from buf[(x, z, y)]
        for x in 0..m {
            for z in 0..m {
                for y in 0..m {
                    a[(y * m + z) * m + x] = buf[(x * m + z) * m + y];
                }
            }
        }
        f.process_with_scratch(a, scratch);
        // back to (x, y, z)
        buf.copy_from_slice(a);
        for y in 0..m {
            for z in 0..m {
                for x in 0..m {
                    a[(x * m + y) * m + z] = buf[(y * m + z) * m + x];
                }
            }
        }
    }

    /// Half spectrum of the real grid array `a` (`m^3`), appended to `out`.
    fn half(&self, a: &[C64], out: &mut [C64]) {
        let m = self.m;
        let mh = m / 2 + 1;
        for xy in 0..m * m {
            out[xy * mh..(xy + 1) * mh].copy_from_slice(&a[xy * m..xy * m + mh]);
        }
    }

    /// Full spectrum from a half spectrum (Hermitian symmetry of a real array's transform).
    fn full(&self, hs: &[C64], a: &mut [C64]) {
        let m = self.m;
        let mh = m / 2 + 1;
        for x in 0..m {
            for y in 0..m {
                let xy = x * m + y;
                a[xy * m..xy * m + mh].copy_from_slice(&hs[xy * mh..(xy + 1) * mh]);
                let cxy = ((m - x) % m) * m + (m - y) % m;
                for z in mh..m {
                    a[xy * m + z] = hs[cxy * mh + (m - z)].conj();
                }
            }
        }
    }

    /// Length (reals) of one density spectrum: `nruns * 6 * FREQ`.
    pub fn spec_len(&self) -> usize {
        self.nruns * 6 * FREQ
    }

    /// Length (reals) of one kernel table: `nruns * 12 * FREQ`.
    pub fn table_len(&self) -> usize {
        self.nruns * 12 * FREQ
    }

    /// Forward transforms of a 3-component density on the surface (point-major `3n`): writes the
    /// run-major split spectrum (`spec_len` reals).
    ///
    /// The 3-D transform of `FftPlan::fft3` (lines along z, then y, then x), pruned to the lines
    /// that are not zero on input and that the half spectrum needs: the density lives on the
    /// `p^3` corner of the `m^3 = (2p)^3` grid, so along z only the `p^2` lines with `x, y < p`
    /// carry data; along y only those with `x < p`, and along x and y only `k_z <= m/2` is kept.
    /// That is `p^2 + p (p + 1) + 2p (p + 1)` one-dimensional transforms per component instead
    /// of `3 m^2` (2.8x fewer), each on the same data as in the full transform, so the spectrum
    /// is the full transform's bit for bit (test `pruned_transforms_equal_the_full_ones`).
    pub fn forward_density(&self, q: &[f64], out: &mut [f64], work: &mut Vec<C64>, line: &mut Vec<C64>) {
        let (m, p) = (self.m, self.p);
        let mh = m / 2 + 1;
        let z0 = C64::new(0.0, 0.0);
        let (n1, n2, n3) = (p * p * m, p * mh * m, m * mh * m);
        work.resize(n1 + n2 + n3, z0);
        let (a1, rest) = work.split_at_mut(n1);
        let (a2, a3) = rest.split_at_mut(n2);
        let f = &self.fwd;
        line.resize(f.get_inplace_scratch_len(), z0);
        for c in 0..3 {
            // along z: lines (x, y), x, y < p
            a1.iter_mut().for_each(|w| *w = z0);
            for (s, g) in self.surface_ijk.iter().enumerate() {
                a1[(g[0] * p + g[1]) * m + g[2]] = C64::new(q[3 * s + c], 0.0);
            }
            f.process_with_scratch(a1, line);
            // along y: lines (x, kz), x < p, kz <= m/2
            for x in 0..p {
                for kz in 0..mh {
                    let l2 = &mut a2[(x * mh + kz) * m..(x * mh + kz + 1) * m];
                    for (y, v) in l2.iter_mut().enumerate() {
                        *v = if y < p { a1[(x * p + y) * m + kz] } else { z0 };
                    }
                }
            }
            f.process_with_scratch(a2, line);
            // along x: lines (ky, kz), kz <= m/2
            for ky in 0..m {
                for kz in 0..mh {
                    let l3 = &mut a3[(ky * mh + kz) * m..(ky * mh + kz + 1) * m];
                    for (x, v) in l3.iter_mut().enumerate() {
                        *v = if x < p { a2[(x * mh + kz) * m + ky] } else { z0 };
                    }
                }
            }
            f.process_with_scratch(a3, line);
            for kx in 0..m {
                for ky in 0..m {
                    for kz in 0..mh {
                        let v = a3[(ky * mh + kz) * m + kx];
                        let fi = (kx * m + ky) * mh + kz;
                        let (r, k) = (fi / FREQ, fi % FREQ);
                        out[r * 6 * FREQ + 2 * c * FREQ + k] = v.re;
                        out[r * 6 * FREQ + (2 * c + 1) * FREQ + k] = v.im;
                    }
                }
            }
        }
        // the padding of the last run
        for fi in self.h..self.nruns * FREQ {
            let (r, k) = (fi / FREQ, fi % FREQ);
            for c in 0..6 {
                out[r * 6 * FREQ + c * FREQ + k] = 0.0;
            }
        }
    }

    /// Inverse transforms of a run-major split spectrum (`spec_len` reals); adds
    /// `scale * (result at surface nodes)` to `chk`.
    ///
    /// The inverse of `FftPlan::fft3` on the Hermitian-completed spectrum (lines along z, then
    /// y, then x), pruned to the lines whose results reach a surface node: all `m^2` along z,
    /// then only `z < p` along y and `y, z < p` along x: `m^2 + m p + p^2` one-dimensional
    /// transforms per component instead of `3 m^2` (1.7x fewer), each on the same data as in the
    /// full transform, so the result is the full transform's bit for bit (test
    /// `pruned_transforms_equal_the_full_ones`).
    pub fn inverse_add(&self, spec: &[f64], scale: f64, chk: &mut [Vec3], work: &mut Vec<C64>, line: &mut Vec<C64>) {
        let (m, p) = (self.m, self.p);
        let m3 = m * m * m;
        let z0 = C64::new(0.0, 0.0);
        let (n2, n3) = (m * p * m, p * p * m);
        work.resize(m3 + self.h + n2 + n3, z0);
        let (grid, rest) = work.split_at_mut(m3);
        let (hs, rest) = rest.split_at_mut(self.h);
        let (a2, a3) = rest.split_at_mut(n2);
        let f = &self.inv;
        line.resize(f.get_inplace_scratch_len(), z0);
        let s = scale / m3 as f64;
        for c in 0..3 {
            for (fi, v) in hs.iter_mut().enumerate() {
                let (r, k) = (fi / FREQ, fi % FREQ);
                *v = C64::new(spec[r * 6 * FREQ + 2 * c * FREQ + k], spec[r * 6 * FREQ + (2 * c + 1) * FREQ + k]);
            }
            self.full(hs, grid);
            // along z: all lines (kx, ky)
            f.process_with_scratch(grid, line);
            // along y: lines (kx, z), z < p
            for kx in 0..m {
                for z in 0..p {
                    let l2 = &mut a2[(kx * p + z) * m..(kx * p + z + 1) * m];
                    for (ky, v) in l2.iter_mut().enumerate() {
                        *v = grid[(kx * m + ky) * m + z];
                    }
                }
            }
            f.process_with_scratch(a2, line);
            // along x: lines (y, z), y, z < p
            for y in 0..p {
                for z in 0..p {
                    let l3 = &mut a3[(y * p + z) * m..(y * p + z + 1) * m];
                    for (kx, v) in l3.iter_mut().enumerate() {
                        *v = a2[(kx * p + z) * m + y];
                    }
                }
            }
            f.process_with_scratch(a3, line);
            for (i, g) in self.surface_ijk.iter().enumerate() {
                chk[i][c] += s * a3[(g[1] * p + g[2]) * m + g[0]].re;
            }
        }
    }

    /// The unpruned forward transform (every line of `FftPlan::fft3`), the reference of test
    /// `pruned_transforms_equal_the_full_ones`.
    #[doc(hidden)]
    pub fn forward_density_full(&self, q: &[f64], out: &mut [f64], work: &mut Vec<C64>, line: &mut Vec<C64>) {
        let m3 = self.m * self.m * self.m;
        work.resize(m3 + self.h, C64::new(0.0, 0.0));
        let (grid, hs) = work.split_at_mut(m3);
        out.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..3 {
            grid.iter_mut().for_each(|w| *w = C64::new(0.0, 0.0));
            for (s, &g) in self.grid_of_surface.iter().enumerate() {
                grid[g] = C64::new(q[3 * s + c], 0.0);
            }
            self.fft3(grid, false, line);
            self.half(grid, hs);
            for (f, v) in hs.iter().enumerate() {
                let (r, k) = (f / FREQ, f % FREQ);
                out[r * 6 * FREQ + 2 * c * FREQ + k] = v.re;
                out[r * 6 * FREQ + (2 * c + 1) * FREQ + k] = v.im;
            }
        }
    }

    /// The unpruned inverse transform, the reference of test `pruned_transforms_equal_the_full_ones`.
    #[doc(hidden)]
    pub fn inverse_add_full(
        &self,
        spec: &[f64],
        scale: f64,
        chk: &mut [Vec3],
        work: &mut Vec<C64>,
        line: &mut Vec<C64>,
    ) {
        let m3 = self.m * self.m * self.m;
        work.resize(m3 + self.h, C64::new(0.0, 0.0));
        let (grid, hs) = work.split_at_mut(m3);
        let s = scale / m3 as f64;
        for c in 0..3 {
            for (f, v) in hs.iter_mut().enumerate() {
                let (r, k) = (f / FREQ, f % FREQ);
                *v = C64::new(spec[r * 6 * FREQ + 2 * c * FREQ + k], spec[r * 6 * FREQ + (2 * c + 1) * FREQ + k]);
            }
            self.full(hs, grid);
            self.fft3(grid, true, line);
            for (i, &g) in self.grid_of_surface.iter().enumerate() {
                chk[i][c] += s * grid[g].re;
            }
        }
    }

    /// The transformed kernel for transfer vector `t` between boxes of half-width `hw`:
    /// 6 unique components (xx, xy, xz, yy, yz, zz), run-major split (`table_len` reals).
    pub fn kernel_table<K: Kernel>(&self, k: &K, t: [i32; 3], hw: f64, r: f64) -> Vec<f64> {
        let (m, p) = (self.m, self.p as i64);
        let delta = 2.0 * r * hw / (self.p - 1) as f64;
        let m3 = m * m * m;
        let mut comps: Vec<Vec<C64>> = vec![vec![C64::new(0.0, 0.0); m3]; 6];
        let off = |a: usize| -> Option<i64> {
            let a = a as i64;
            if a < p {
                Some(a)
            } else if a > p {
                Some(a - 2 * p)
            } else {
                None
            }
        };
        for x in 0..m {
            for y in 0..m {
                for z in 0..m {
                    let (Some(ox), Some(oy), Some(oz)) = (off(x), off(y), off(z)) else { continue };
                    let d = [
                        2.0 * hw * t[0] as f64 + ox as f64 * delta,
                        2.0 * hw * t[1] as f64 + oy as f64 * delta,
                        2.0 * hw * t[2] as f64 + oz as f64 * delta,
                    ];
                    let g = k.tensor(d);
                    let idx = (x * m + y) * m + z;
                    for (c, (a, b)) in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)].iter().enumerate() {
                        comps[c][idx] = C64::new(g[*a][*b], 0.0);
                    }
                }
            }
        }
        let mut line = Vec::new();
        let mut out = vec![0.0; self.table_len()];
        let mut hs = vec![C64::new(0.0, 0.0); self.h];
        for (c, comp) in comps.iter_mut().enumerate() {
            self.fft3(comp, false, &mut line);
            self.half(comp, &mut hs);
            for (f, v) in hs.iter().enumerate() {
                let (r, k) = (f / FREQ, f % FREQ);
                out[r * 12 * FREQ + 2 * c * FREQ + k] = v.re;
                out[r * 12 * FREQ + (2 * c + 1) * FREQ + k] = v.im;
            }
        }
        out
    }
}

/// `acc += K_t . q` over one run of [`FREQ`] frequencies: `kt` is the run's table (`12 FREQ`
/// reals), `q` and `acc` the run's density spectra (`6 FREQ` reals, see the module doc). Compiled
/// for AVX-512 and AVX2+FMA too, chosen at run time.
#[inline]
pub fn hadamard_run(kt: &[f64], q: &[f64], acc: &mut [f64]) {
    let kt: &[f64; 12 * FREQ] = kt[..12 * FREQ].try_into().unwrap();
    let q: &[f64; 6 * FREQ] = q[..6 * FREQ].try_into().unwrap();
    let acc: &mut [f64; 6 * FREQ] = (&mut acc[..6 * FREQ]).try_into().unwrap();
    #[cfg(target_arch = "x86_64")]
    {
        if crate::ops::avx512_ok() {
            // SAFETY: the features were detected at run time on this CPU.
            return unsafe { hadamard_avx512(kt, q, acc) };
        }
        if crate::ops::simd_ok() {
            // SAFETY: as above.
            return unsafe { hadamard_avx2(kt, q, acc) };
        }
    }
    hadamard_generic::<false>(kt, q, acc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn hadamard_avx512(kt: &[f64; 12 * FREQ], q: &[f64; 6 * FREQ], acc: &mut [f64; 6 * FREQ]) {
    hadamard_generic::<true>(kt, q, acc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn hadamard_avx2(kt: &[f64; 12 * FREQ], q: &[f64; 6 * FREQ], acc: &mut [f64; 6 * FREQ]) {
    hadamard_generic::<true>(kt, q, acc)
}

/// `a * b + c`, fused where the caller was compiled with FMA (`FMA = true` only there: without
/// the instruction `mul_add` is a slow library call).
#[inline(always)]
fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

#[inline(always)]
fn hadamard_generic<const FMA: bool>(kt: &[f64; 12 * FREQ], q: &[f64; 6 * FREQ], acc: &mut [f64; 6 * FREQ]) {
    let k = |c: usize| &kt[c * FREQ..(c + 1) * FREQ];
    let (k0r, k0i, k1r, k1i, k2r, k2i) = (k(0), k(1), k(2), k(3), k(4), k(5));
    let (k3r, k3i, k4r, k4i, k5r, k5i) = (k(6), k(7), k(8), k(9), k(10), k(11));
    let qq = |c: usize| &q[c * FREQ..(c + 1) * FREQ];
    let (xr, xi, yr, yi, zr, zi) = (qq(0), qq(1), qq(2), qq(3), qq(4), qq(5));
    let (a0, rest) = acc.split_at_mut(2 * FREQ);
    let (a1, a2) = rest.split_at_mut(2 * FREQ);
    let (a0r, a0i) = a0.split_at_mut(FREQ);
    let (a1r, a1i) = a1.split_at_mut(FREQ);
    let (a2r, a2i) = a2.split_at_mut(FREQ);
    let m = madd::<FMA>;
    for f in 0..FREQ {
        // row a of the symmetric 3x3 times (x, y, z), complex: (kr + i ki)(qr + i qi)
        let (x, xx, y, yy, z, zz) = (xr[f], xi[f], yr[f], yi[f], zr[f], zi[f]);
        let row = |ar: f64, ai: f64, br: f64, bi: f64, cr: f64, ci: f64, sr: f64, si: f64| {
            let re = m(ar, x, m(-ai, xx, m(br, y, m(-bi, yy, m(cr, z, m(-ci, zz, sr))))));
            let im = m(ar, xx, m(ai, x, m(br, yy, m(bi, y, m(cr, zz, m(ci, z, si))))));
            (re, im)
        };
        (a0r[f], a0i[f]) = row(k0r[f], k0i[f], k1r[f], k1i[f], k2r[f], k2i[f], a0r[f], a0i[f]);
        (a1r[f], a1i[f]) = row(k1r[f], k1i[f], k3r[f], k3i[f], k4r[f], k4i[f], a1r[f], a1i[f]);
        (a2r[f], a2i[f]) = row(k2r[f], k2i[f], k4r[f], k4i[f], k5r[f], k5i[f], a2r[f], a2i[f]);
    }
}

/// The transfer vector of index `i` ([`tv_index`]).
pub fn tv_of_index(i: usize) -> [i32; 3] {
    [(i / 49) as i32 - 3, ((i / 7) % 7) as i32 - 3, (i % 7) as i32 - 3]
}

/// A signed axis permutation `S` of the cube's symmetry group (48 elements), stored as
/// `S[a][perm[a]] = sign[a]` (one non-zero entry per row).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignedPerm {
    pub perm: [usize; 3],
    pub sign: [i32; 3],
}

/// The canonical representative of `t` under the cube's symmetries, `t0` = the absolute values
/// in descending order, and a signed permutation with `t = S t0`.
pub fn canonical(t: [i32; 3]) -> ([i32; 3], SignedPerm) {
    let mut t0 = t.map(|v| v.abs());
    t0.sort_unstable_by(|a, b| b.cmp(a));
    let mut used = [false; 3];
    let mut perm = [0usize; 3];
    for a in 0..3 {
        let j = (0..3).find(|&j| !used[j] && t0[j] == t[a].abs()).expect("t0 holds |t|'s values");
        used[j] = true;
        perm[a] = j;
    }
    let sign = t.map(|v| if v < 0 { -1 } else { 1 });
    (t0, SignedPerm { perm, sign })
}

impl FftPlan {
    /// The table of `t = S t0` from the table of `t0`, without evaluating the kernel. For an
    /// isotropic kernel (`G(S d) = S G(d) S^T` for every orthogonal `S`, as for the Oseen tensor,
    /// the regularized Stokeslet and the Brinkmanlet), `K_t(o) = S K_t0(S^T o) S^T` on the grid
    /// of offsets `o` (the padded grid is symmetric: offset `+-p` is empty in both), so for the
    /// transforms `F_t(k) = S F_t0(S^T k) S^T` (substitute `o = S o'`, `k . S o' = S^T k . o'`),
    /// with `F(-k) = conj F(k)` (real kernel arrays) where `S^T k` leaves the stored half
    /// `k_z <= m/2`. Exact in exact arithmetic: the derived tables equal directly evaluated ones
    /// to round-off (test `m2l_tables_from_the_cube_symmetry`).
    pub fn derive_table(&self, t0_table: &[f64], s: SignedPerm) -> Vec<f64> {
        let (m, mh) = (self.m, self.m / 2 + 1);
        const COMP: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
        let comp_of = |a: usize, b: usize| -> usize {
            let (a, b) = (a.min(b), a.max(b));
            COMP.iter().position(|&c| c == (a, b)).unwrap()
        };
        // per output component: the source component and its sign s_a s_b
        let src: [(usize, f64); 6] = COMP.map(|(a, b)| (comp_of(s.perm[a], s.perm[b]), (s.sign[a] * s.sign[b]) as f64));
        // inverse map: output axis a* with perm[a*] = j, so (S^T k)_j = sign[a*] k[a*]
        let mut inv = [0usize; 3];
        for a in 0..3 {
            inv[s.perm[a]] = a;
        }
        let get = |tab: &[f64], f: usize, c: usize| -> (f64, f64) {
            let (r, kk) = (f / FREQ, f % FREQ);
            (tab[r * 12 * FREQ + 2 * c * FREQ + kk], tab[r * 12 * FREQ + (2 * c + 1) * FREQ + kk])
        };
        let mut out = vec![0.0; self.table_len()];
        for kx in 0..m {
            for ky in 0..m {
                for kz in 0..mh {
                    let k = [kx, ky, kz];
                    let mut k0 = [0usize; 3];
                    for j in 0..3 {
                        let a = inv[j];
                        k0[j] = if s.sign[a] < 0 { (m - k[a]) % m } else { k[a] };
                    }
                    let (k0, conj) = if k0[2] < mh { (k0, false) } else { (k0.map(|v| (m - v) % m), true) };
                    let f0 = (k0[0] * m + k0[1]) * mh + k0[2];
                    let f = (kx * m + ky) * mh + kz;
                    let (r, kk) = (f / FREQ, f % FREQ);
                    for (c, &(sc, sg)) in src.iter().enumerate() {
                        let (re, im) = get(t0_table, f0, sc);
                        out[r * 12 * FREQ + 2 * c * FREQ + kk] = sg * re;
                        out[r * 12 * FREQ + (2 * c + 1) * FREQ + kk] = if conj { -sg * im } else { sg * im };
                    }
                }
            }
        }
        out
    }
}

/// Kernel tables for the transfer vectors `needed`, built in parallel (deterministic): the
/// kernel is evaluated and transformed only for their canonical representatives under the
/// cube's 48 symmetries (at most 16 of the 316 V-list vectors), the others are derived from
/// those ([`FftPlan::derive_table`]). For the full V list at p 13 that is 16 evaluated tables
/// instead of 316.
pub fn build_tables<K: Kernel>(plan: &FftPlan, k: &K, needed: &[usize], hw: f64, r: f64) -> Vec<(usize, Vec<f64>)> {
    let base: Vec<(usize, Vec<f64>)> =
        representatives(needed).par_iter().map(|&i| (i, plan.kernel_table(k, tv_of_index(i), hw, r))).collect();
    derive_tables(plan, &base, needed).expect("every representative was built")
}

/// The canonical representatives ([`canonical`]) of the transfer vectors `needed`, as sorted
/// unique indices.
pub fn representatives(needed: &[usize]) -> Vec<usize> {
    let mut reps: Vec<usize> = needed.iter().map(|&i| tv_index(canonical(tv_of_index(i)).0)).collect();
    reps.sort_unstable();
    reps.dedup();
    reps
}

/// The tables of `needed` from the tables of their representatives (`base`, `(index, table)`
/// sorted by index), in parallel; `None` when a representative is missing from `base`.
pub fn derive_tables(plan: &FftPlan, base: &[(usize, Vec<f64>)], needed: &[usize]) -> Option<Vec<(usize, Vec<f64>)>> {
    needed
        .par_iter()
        .map(|&i| {
            let (t0, s) = canonical(tv_of_index(i));
            let b = base.binary_search_by_key(&tv_index(t0), |e| e.0).ok()?;
            Some((i, plan.derive_table(&base[b].1, s)))
        })
        .collect()
}
