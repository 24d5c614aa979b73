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
//! Homogeneous kernels use one table of `K_t` (unit box, scaled by `h^degree`); kernels with a
//! length scale get one table per level. Tables are built lazily for the transfer vectors in use.

use lamina_kernels::{Kernel, Vec3};
use rayon::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

pub type C64 = Complex<f64>;

/// Index of a transfer vector `t` in `[-3, 3]^3`.
pub fn tv_index(t: [i32; 3]) -> usize {
    ((t[0] + 3) * 49 + (t[1] + 3) * 7 + (t[2] + 3)) as usize
}

pub struct FftPlan {
    pub p: usize,
    pub m: usize,
    /// Half-spectrum size `m * m * (m / 2 + 1)`.
    pub h: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    /// Surface point (in `ops::unit_surface` order) -> its grid index in the `m^3` grid.
    pub grid_of_surface: Vec<usize>,
}

impl FftPlan {
    pub fn new(p: usize) -> FftPlan {
        let m = 2 * p;
        let mut planner = FftPlanner::new();
        let mut grid_of_surface = Vec::new();
        for i in 0..p {
            for j in 0..p {
                for k in 0..p {
                    let ext = |a: usize| a == 0 || a == p - 1;
                    if ext(i) || ext(j) || ext(k) {
                        grid_of_surface.push((i * m + j) * m + k);
                    }
                }
            }
        }
        FftPlan {
            p,
            m,
            h: m * m * (m / 2 + 1),
            fwd: planner.plan_fft_forward(m),
            inv: planner.plan_fft_inverse(m),
            grid_of_surface,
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

    /// Forward transforms of a 3-component density on the surface (point-major `3n`): writes
    /// `3 * h` values (component-major).
    pub fn forward_density(&self, q: &[f64], out: &mut [C64], work: &mut Vec<C64>, line: &mut Vec<C64>) {
        let m3 = self.m * self.m * self.m;
        work.resize(m3, C64::new(0.0, 0.0));
        for c in 0..3 {
            work.iter_mut().for_each(|w| *w = C64::new(0.0, 0.0));
            for (s, &g) in self.grid_of_surface.iter().enumerate() {
                work[g] = C64::new(q[3 * s + c], 0.0);
            }
            self.fft3(work, false, line);
            self.half(work, &mut out[c * self.h..(c + 1) * self.h]);
        }
    }

    /// Inverse transforms of 3 half spectra; adds `scale * (result at surface nodes)` to `chk`.
    pub fn inverse_add(&self, spec: &[C64], scale: f64, chk: &mut [Vec3], work: &mut Vec<C64>, line: &mut Vec<C64>) {
        let m3 = self.m * self.m * self.m;
        work.resize(m3, C64::new(0.0, 0.0));
        let s = scale / m3 as f64;
        for c in 0..3 {
            self.full(&spec[c * self.h..(c + 1) * self.h], work);
            self.fft3(work, true, line);
            for (i, &g) in self.grid_of_surface.iter().enumerate() {
                chk[i][c] += s * work[g].re;
            }
        }
    }

    /// The transformed kernel for transfer vector `t` between boxes of half-width `hw`:
    /// 6 unique components (xx, xy, xz, yy, yz, zz) interleaved per frequency (`6 * h`).
    pub fn kernel_table<K: Kernel>(&self, k: &K, t: [i32; 3], hw: f64, r: f64) -> Vec<C64> {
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
        let mut out = vec![C64::new(0.0, 0.0); 6 * self.h];
        let mut hs = vec![C64::new(0.0, 0.0); self.h];
        for (c, comp) in comps.iter_mut().enumerate() {
            self.fft3(comp, false, &mut line);
            self.half(comp, &mut hs);
            for (f, v) in hs.iter().enumerate() {
                out[6 * f + c] = *v;
            }
        }
        out
    }
}

/// `acc += K_t . q` per frequency (3x3 symmetric, 6 components interleaved), half spectrum.
/// Compiled for AVX2+FMA too, chosen at run time.
pub fn hadamard_acc(kt: &[C64], q: &[C64], acc: &mut [C64], h: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if crate::ops::simd_ok() {
            // SAFETY: the features were detected at run time on this CPU.
            return unsafe { hadamard_avx2(kt, q, acc, h) };
        }
    }
    hadamard_generic(kt, q, acc, h)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn hadamard_avx2(kt: &[C64], q: &[C64], acc: &mut [C64], h: usize) {
    hadamard_generic(kt, q, acc, h)
}

#[inline(always)]
fn hadamard_generic(kt: &[C64], q: &[C64], acc: &mut [C64], h: usize) {
    let (q0, rest) = q.split_at(h);
    let (q1, q2) = rest.split_at(h);
    let (a0, rest) = acc.split_at_mut(h);
    let (a1, a2) = rest.split_at_mut(h);
    let kt = &kt[..6 * h];
    for f in 0..h {
        let k = &kt[6 * f..6 * f + 6];
        let (x, y, z) = (q0[f], q1[f], q2[f]);
        a0[f] += k[0] * x + k[1] * y + k[2] * z;
        a1[f] += k[1] * x + k[3] * y + k[4] * z;
        a2[f] += k[2] * x + k[4] * y + k[5] * z;
    }
}

/// Kernel tables for the transfer vectors `needed`, built in parallel (deterministic).
pub fn build_tables<K: Kernel>(plan: &FftPlan, k: &K, needed: &[usize], hw: f64, r: f64) -> Vec<(usize, Vec<C64>)> {
    needed
        .par_iter()
        .map(|&i| {
            let t = [(i / 49) as i32 - 3, ((i / 7) % 7) as i32 - 3, (i % 7) as i32 - 3];
            (i, plan.kernel_table(k, t, hw, r))
        })
        .collect()
}
