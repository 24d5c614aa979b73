//! Direct sums: structure-of-arrays sources, a chunked inner loop that vectorizes, run-time
//! dispatch on CPU features, and deterministic threading over targets.

use crate::{Kernel, Vec3};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};

/// Sources as a structure of arrays: positions `x, y, z` and forces `fx, fy, fz`, all the same
/// length. Build one with [`SourcesBuf::from_aos`] or borrow slices you already have.
#[derive(Clone, Copy, Debug)]
pub struct Sources<'a> {
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub z: &'a [f64],
    pub fx: &'a [f64],
    pub fy: &'a [f64],
    pub fz: &'a [f64],
}

impl<'a> Sources<'a> {
    /// Number of sources.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// True when there are no sources.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// The sources `range` (a sub-view).
    pub fn slice(&self, range: std::ops::Range<usize>) -> Sources<'a> {
        Sources {
            x: &self.x[range.clone()],
            y: &self.y[range.clone()],
            z: &self.z[range.clone()],
            fx: &self.fx[range.clone()],
            fy: &self.fy[range.clone()],
            fz: &self.fz[range],
        }
    }
    fn check(&self) {
        let n = self.x.len();
        assert!(
            self.y.len() == n && self.z.len() == n && self.fx.len() == n && self.fy.len() == n && self.fz.len() == n,
            "Sources: all six arrays must have the same length"
        );
    }
}

/// Owned structure-of-arrays sources.
#[derive(Clone, Debug, Default)]
pub struct SourcesBuf {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub fz: Vec<f64>,
}

impl SourcesBuf {
    /// From points and forces given as arrays of `[x, y, z]`.
    ///
    /// # Panics
    /// If `points.len() != forces.len()`.
    pub fn from_aos(points: &[Vec3], forces: &[Vec3]) -> Self {
        assert_eq!(points.len(), forces.len(), "points and forces must have the same length");
        let mut s = SourcesBuf::default();
        s.set(points, forces);
        s
    }
    /// As [`SourcesBuf::from_aos`], with the sources reordered along a Morton (Z-order) curve of
    /// their bounding box. A sum over sources does not depend on their order beyond round-off;
    /// spatial order groups each target's near pairs (those needing the special formula) into
    /// few chunks of the inner loop, which is what makes the regularized sum fast on unordered
    /// point sets. The order is deterministic (ties broken by index).
    pub fn from_aos_sorted(points: &[Vec3], forces: &[Vec3]) -> Self {
        let order = morton_order(points);
        let p: Vec<Vec3> = order.iter().map(|&i| points[i]).collect();
        let f: Vec<Vec3> = order.iter().map(|&i| forces[i]).collect();
        Self::from_aos(&p, &f)
    }

    /// Refill with the sources `points[perm[k]]`, `forces[perm[k]]` in the order of `perm`,
    /// reusing the allocations.
    pub fn set_permuted(&mut self, points: &[Vec3], forces: &[Vec3], perm: &[usize]) {
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.fx, &mut self.fy, &mut self.fz] {
            v.clear();
        }
        for &i in perm {
            let (p, f) = (points[i], forces[i]);
            self.x.push(p[0]);
            self.y.push(p[1]);
            self.z.push(p[2]);
            self.fx.push(f[0]);
            self.fy.push(f[1]);
            self.fz.push(f[2]);
        }
    }

    /// Refill from points and forces, reusing the allocations.
    pub fn set(&mut self, points: &[Vec3], forces: &[Vec3]) {
        assert_eq!(points.len(), forces.len(), "points and forces must have the same length");
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.fx, &mut self.fy, &mut self.fz] {
            v.clear();
        }
        for (p, f) in points.iter().zip(forces) {
            self.x.push(p[0]);
            self.y.push(p[1]);
            self.z.push(p[2]);
            self.fx.push(f[0]);
            self.fy.push(f[1]);
            self.fz.push(f[2]);
        }
    }
    /// Borrow as [`Sources`].
    pub fn view(&self) -> Sources<'_> {
        Sources { x: &self.x, y: &self.y, z: &self.z, fx: &self.fx, fy: &self.fy, fz: &self.fz }
    }
}

/// Indices of `points` sorted along a Morton curve of their bounding box (21 bits per axis);
/// non-finite coordinates sort last.
pub fn morton_order(points: &[Vec3]) -> Vec<usize> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for d in 0..3 {
            if p[d].is_finite() {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
    }
    let span = (0..3).map(|d| hi[d] - lo[d]).fold(0.0f64, f64::max);
    let scale = if span > 0.0 { ((1u64 << 21) - 1) as f64 / span } else { 0.0 };
    let spread = |mut v: u64| {
        v &= 0x1f_ffff;
        v = (v | v << 32) & 0x1f00000000ffff;
        v = (v | v << 16) & 0x1f0000ff0000ff;
        v = (v | v << 8) & 0x100f00f00f00f00f;
        v = (v | v << 4) & 0x10c30c30c30c30c3;
        (v | v << 2) & 0x1249249249249249
    };
    let mut keyed: Vec<(u64, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if !p.iter().all(|v| v.is_finite()) {
                return (u64::MAX, i);
            }
            let q = |d: usize| ((p[d] - lo[d]) * scale) as u64;
            (spread(q(0)) | spread(q(1)) << 1 | spread(q(2)) << 2, i)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// One kernel as the inner loop sees it: a branch-free "regular" formula that vectorizes, a flag
/// for the pairs it does not cover, and an exact scalar formula for those.
pub(crate) trait PairKernel: Sync {
    /// Velocity from one source on one target, `d = x_t - x_s`, for a regular pair; also
    /// returns true when the pair is special (then the returned velocity must be 0).
    fn regular(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64, bool);
    /// Exact velocity for a special pair.
    fn special(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64);

    /// True for kernels whose regular pairs are exactly the Oseen tensor
    /// `G = (I / r + d d^T / r^3) / (8 pi)` (Oseen, and the regularized Stokeslet beyond
    /// `S_FAR`). Their chunks run through [`oseen_chunk`], which takes `1 / sqrt(r^2)` from an
    /// [`InvSqrt`] strategy for all the chunk's lanes at once (on AVX-512 the 14-bit estimate
    /// and two Newton steps instead of a square root and a division). [`oseen_chunk`] repeats
    /// the operations of these kernels' [`PairKernel::regular`] in the same order, so with
    /// [`ExactInvSqrt`] (baseline CPUs, AVX2 with `LAMINA_AVX2_NO_FMA=1`, AVX-512 with
    /// `LAMINA_EXACT_RSQRT=1`) the sums are the per-pair ones bit for bit; AVX2's default fused
    /// form (`ExactInvSqrtFma`) differs from them at round-off.
    const OSEEN_REGULAR: bool = false;

    /// For [`PairKernel::OSEEN_REGULAR`] kernels: whether the pair at squared distance `r2`
    /// contributes nothing to the regular sum (`drop`) and whether it is special (then it must
    /// also be dropped).
    #[inline(always)]
    fn oseen_guard(&self, _r2: f64) -> (bool, bool) {
        (false, false)
    }

    /// Add the special pairs `idx` (indices into `s`, ascending) to the lane sums (pair `m` of
    /// the list goes to lane `m % LANES`). The default visits them one by one with
    /// [`PairKernel::special`]; a kernel may override it with a branch-free batched version.
    #[inline(always)]
    fn special_list(&self, t: Vec3, s: &Sources<'_>, idx: &[usize], acc: &mut Lanes) {
        for (m, &j) in idx.iter().enumerate() {
            let (u, v, w) = self.special(t[0] - s.x[j], t[1] - s.y[j], t[2] - s.z[j], s.fx[j], s.fy[j], s.fz[j]);
            acc.x[m % LANES] += u;
            acc.y[m % LANES] += v;
            acc.z[m % LANES] += w;
        }
    }

    /// Both directions of the special pairs `idx` (ascending) between one target `t` carrying
    /// force `g` and the sources `s`: `G(t - s_j) f_j` to the lane sums, as
    /// [`PairKernel::special_list`], and `G(t - s_j) g` to `ob[c][j]` (component `c`), for the
    /// two-way loop. The default makes the one-way batched call and a scalar pass with
    /// [`PairKernel::special`]; a kernel with a batched form overrides it to evaluate each
    /// pair's coefficients once for both outputs.
    #[inline(always)]
    fn special_list_mutual(
        &self,
        t: Vec3,
        g: Vec3,
        s: &Sources<'_>,
        idx: &[usize],
        acc: &mut Lanes,
        ob: [&mut [f64]; 3],
    ) {
        self.special_list(t, s, idx, acc);
        let [obx, oby, obz] = ob;
        for &j in idx {
            let (u, v, w) = self.special(t[0] - s.x[j], t[1] - s.y[j], t[2] - s.z[j], g[0], g[1], g[2]);
            obx[j] += u;
            oby[j] += v;
            obz[j] += w;
        }
    }
}

/// A batch of at most [`LANES`] special pairs of one target: displacements `t - s_j` (rows 0-2)
/// and source forces (rows 3-5), lane `l` holding pair `batch[l]`, and which lanes are used.
#[inline(always)]
pub(crate) fn special_batch(t: Vec3, s: &Sources<'_>, batch: &[usize]) -> ([[f64; LANES]; 6], [bool; LANES]) {
    let mut c = [[0.0f64; LANES]; 6];
    let mut used = [false; LANES];
    for (l, &j) in batch.iter().enumerate() {
        c[0][l] = t[0] - s.x[j];
        c[1][l] = t[1] - s.y[j];
        c[2][l] = t[2] - s.z[j];
        c[3][l] = s.fx[j];
        c[4][l] = s.fy[j];
        c[5][l] = s.fz[j];
        used[l] = true;
    }
    (c, used)
}

/// The second direction of a batch in the two-way loop: the target's force, the batch's source
/// indices and the outputs at the sources (one slice per component).
pub(crate) type BackOutputs<'b, 'o> = (Vec3, &'b [usize], &'b mut [&'o mut [f64]; 3]);

/// Apply per-lane coefficients `G = a I + b d d^T` of a batch ([`special_batch`]) both ways: to
/// the source forces into `acc` (the one-way order of operations), and, when `g` is given, to the
/// target's force `g` into `ob[c][batch[l]]`.
#[inline(always)]
pub(crate) fn apply_batch(
    c: &[[f64; LANES]; 6],
    a: &[f64; LANES],
    b: &[f64; LANES],
    acc: &mut Lanes,
    back: Option<BackOutputs<'_, '_>>,
) {
    for l in 0..LANES {
        let (dx, dy, dz) = (c[0][l], c[1][l], c[2][l]);
        let bf = b[l] * (c[3][l] * dx + c[4][l] * dy + c[5][l] * dz);
        acc.x[l] += a[l] * c[3][l] + bf * dx;
        acc.y[l] += a[l] * c[4][l] + bf * dy;
        acc.z[l] += a[l] * c[5][l] + bf * dz;
    }
    if let Some((g, batch, ob)) = back {
        for (l, &j) in batch.iter().enumerate() {
            let (dx, dy, dz) = (c[0][l], c[1][l], c[2][l]);
            let bg = b[l] * (g[0] * dx + g[1] * dy + g[2] * dz);
            ob[0][j] += a[l] * g[0] + bg * dx;
            ob[1][j] += a[l] * g[1] + bg * dy;
            ob[2][j] += a[l] * g[2] + bg * dz;
        }
    }
}

/// One chunk of `LANES` sources.
pub(crate) struct Chunk<'a> {
    pub x: &'a [f64; LANES],
    pub y: &'a [f64; LANES],
    pub z: &'a [f64; LANES],
    pub fx: &'a [f64; LANES],
    pub fy: &'a [f64; LANES],
    pub fz: &'a [f64; LANES],
}

/// Per-lane partial sums of one target's velocity.
pub(crate) struct Lanes {
    pub x: [f64; LANES],
    pub y: [f64; LANES],
    pub z: [f64; LANES],
}

/// Sources per chunk of the inner loop (also the number of partial-sum lanes).
pub(crate) const LANES: usize = 16;

/// One regular pair of a [`PairKernel::OSEEN_REGULAR`] kernel, the per-pair form of
/// [`oseen_chunk`] with [`ExactInvSqrt`] (the same operations in the same order): the Oseen
/// tensor applied to `f`, or 0 when the kernel's [`PairKernel::oseen_guard`] drops the pair.
/// Returns the velocity and whether the pair is special. Both kernels' `regular` are this, so
/// the chunked and the per-pair paths classify every pair alike.
#[inline(always)]
pub(crate) fn oseen_pair<P: PairKernel>(p: &P, d: Vec3, f: Vec3) -> (f64, f64, f64, bool) {
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let (drop, special) = p.oseen_guard(r2);
    let inv_r = 1.0 / (if drop { 1.0 } else { r2 }).sqrt();
    let inv_r = if drop { 0.0 } else { inv_r };
    let a = crate::INV_8PI * inv_r;
    let b = (f[0] * d[0] + f[1] * d[1] + f[2] * d[2]) * a * inv_r * inv_r;
    (a * f[0] + b * d[0], a * f[1] + b * d[1], a * f[2] + b * d[2], special)
}

/// How a chunk's lanes get `1 / sqrt(x)` ([`oseen_chunk`]).
pub(crate) trait InvSqrt {
    /// Whether [`oseen_chunk`] may fuse multiply-adds (only where FMA instructions are
    /// enabled: elsewhere `mul_add` is a slow library call). [`ExactInvSqrt`] keeps the
    /// per-pair operations, unfused; `ExactInvSqrtFma` (AVX2 + FMA) fuses them.
    const FMA: bool = false;
    /// Whether `1 / sqrt(x)` is a per-value formula ([`InvSqrt::one`]): then [`oseen_chunk`]
    /// runs each lane's whole pair in one loop body (the intermediate values stay in registers;
    /// with 4-wide AVX2 vectors, 16-lane arrays between separate loops went through memory), with
    /// the same operations in the same order as the array form, so bitwise its results.
    const PER_LANE: bool = false;
    fn lanes(x: &[f64; LANES]) -> [f64; LANES];
    /// `1 / sqrt(x)` of one value, for [`InvSqrt::PER_LANE`] strategies.
    #[inline(always)]
    fn one(x: f64) -> f64 {
        1.0 / x.sqrt()
    }
}

/// `1.0 / x.sqrt()`, correctly rounded square root then division (every CPU).
pub(crate) struct ExactInvSqrt;

impl InvSqrt for ExactInvSqrt {
    const PER_LANE: bool = true;
    #[inline(always)]
    fn lanes(x: &[f64; LANES]) -> [f64; LANES] {
        std::array::from_fn(|l| 1.0 / x[l].sqrt())
    }
}

/// `1.0 / x.sqrt()` as [`ExactInvSqrt`], with [`oseen_chunk`]'s fused form (FMA contraction and
/// `a / r^2` shared by both directions of the two-way loop): the AVX2 + FMA loops. The square
/// root and division are exact; the fused products round once instead of twice, so sums differ
/// from the unfused ones at round-off (about 1e-16 relative per pair). On the Zen 3 host of
/// 2026-12-25 it gave the P2P loops more pairs per CPU second than the unfused form
/// (`validation/fmm/README.md`, "Session 12").
#[cfg(target_arch = "x86_64")]
pub(crate) struct ExactInvSqrtFma;

#[cfg(target_arch = "x86_64")]
impl InvSqrt for ExactInvSqrtFma {
    const FMA: bool = true;
    const PER_LANE: bool = true;
    #[inline(always)]
    fn lanes(x: &[f64; LANES]) -> [f64; LANES] {
        std::array::from_fn(|l| 1.0 / x[l].sqrt())
    }
}

/// AVX-512 only: `vrsqrt14pd` (relative error below `2^-14`, Intel's bound) refined by two
/// Newton steps `y <- y + y (1/2 - (x/2) y^2)`, each of which squares the relative error
/// (times 3/2): `2^-14 -> 4e-9 -> 3e-17`, so the result is the exact `1/sqrt(x)` to a few ulps
/// (measured: max relative deviation from [`ExactInvSqrt`] 3.4e-16 over 2e6 values spread
/// log-uniformly over 1e-320 .. 1e308, kernels test `rsqrt14_newton_is_accurate`). Valid for
/// every positive `x`, subnormals included (scaled into the normal range first); `inf` gives
/// `1/sqrt(f64::MAX)` ~ 7e-155 instead of 0, and NaN stays NaN (the callers pass 1.0 in place
/// of 0). On the Intel Xeon host of 2026-12-17 a zmm `vsqrtpd` costs about 20 cycles of
/// throughput and a `vdivpd` about 6 (a C loop of independent operations), against 1 estimate
/// and 6 multiply-adds here; the FMM's leaf pass at 1e5 points became 1.3x faster
/// (`validation/fmm/README.md`, "Against FMM3D built from source"). Deterministic on a given
/// CPU: the same inputs give the same bits on every run and thread count.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Rsqrt14Newton;

#[cfg(target_arch = "x86_64")]
impl InvSqrt for Rsqrt14Newton {
    const FMA: bool = true;
    #[inline(always)]
    fn lanes(x: &[f64; LANES]) -> [f64; LANES] {
        use std::arch::x86_64::*;
        let mut y = [0.0f64; LANES];
        for k in 0..LANES / 8 {
            // SAFETY: only reached from the `#[target_feature(enable = "avx512f", ..)]` entry
            // points, which run after the feature was detected; 8 in-bounds lanes per access.
            // (Written with intrinsics: as plain lane loops the Newton steps were not vectorized.)
            unsafe {
                // min(MAX, x): an infinite r^2 gives 1/sqrt(MAX) ~ 7e-155 (effectively the
                // exact 0) instead of a NaN from inf * 0 in the Newton step; a NaN stays NaN
                // (`vminpd` returns its second operand when either is NaN).
                let v = _mm512_min_pd(_mm512_set1_pd(f64::MAX), _mm512_loadu_pd(x.as_ptr().add(8 * k)));
                // Subnormal x (the estimate is poor there, and x / 2 loses bits): scaled by
                // 2^104 into the normal range, the result scaled back by 2^52.
                let tiny = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(v, _mm512_set1_pd(f64::MIN_POSITIVE));
                let v = _mm512_mask_mul_pd(v, tiny, v, _mm512_set1_pd(f64::from_bits((1023 + 104) << 52)));
                let h = _mm512_mul_pd(v, _mm512_set1_pd(0.5));
                let half = _mm512_set1_pd(0.5);
                let mut r = _mm512_rsqrt14_pd(v);
                for _ in 0..2 {
                    let e = _mm512_fnmadd_pd(_mm512_mul_pd(h, r), r, half);
                    r = _mm512_fmadd_pd(r, e, r);
                }
                let r = _mm512_mask_mul_pd(r, tiny, r, _mm512_set1_pd(f64::from_bits((1023 + 52) << 52)));
                _mm512_storeu_pd(y.as_mut_ptr().add(8 * k), r);
            }
        }
        y
    }
}

/// [`Rsqrt14Newton`] on 16 values when this CPU has AVX-512 (None otherwise): for the
/// accuracy test.
#[doc(hidden)]
pub fn inv_sqrt_fast_lanes(x: &[f64; LANES]) -> Option<[f64; LANES]> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
        unsafe fn go(x: &[f64; LANES]) -> [f64; LANES] {
            Rsqrt14Newton::lanes(x)
        }
        if simd_level() == "avx512" {
            // SAFETY: the features were detected at run time on this CPU.
            return Some(unsafe { go(x) });
        }
    }
    let _ = x;
    None
}

/// The regular pairs of one chunk of an [`PairKernel::OSEEN_REGULAR`] kernel, added to `acc`
/// (and, when `back` is given, `G(d) g` to `back`'s lanes: the two-way loop's second output).
/// Returns whether any pair of the chunk is special. The operations and their order are those
/// of [`PairKernel::regular`], so with [`ExactInvSqrt`] the sums are bitwise the per-pair ones.
#[inline(always)]
#[allow(clippy::type_complexity)]
pub(crate) fn oseen_chunk<P: PairKernel, R: InvSqrt>(
    p: &P,
    t: Vec3,
    c: &Chunk<'_>,
    acc: &mut Lanes,
    back: Option<(Vec3, &mut [f64; LANES], &mut [f64; LANES], &mut [f64; LANES])>,
) -> bool {
    if R::PER_LANE {
        return match back {
            None => {
                let mut unused = [[0.0f64; LANES]; 3];
                let [ux, uy, uz] = &mut unused;
                oseen_lanes::<P, R, false>(p, t, c, acc, [0.0; 3], [ux, uy, uz])
            }
            Some((g, ox, oy, oz)) => oseen_lanes::<P, R, true>(p, t, c, acc, g, [ox, oy, oz]),
        };
    }
    let mut d = [[0.0f64; LANES]; 3];
    let mut r2g = [0.0f64; LANES];
    let mut drop = [false; LANES];
    let mut any = false;
    for l in 0..LANES {
        let (dx, dy, dz) = (t[0] - c.x[l], t[1] - c.y[l], t[2] - c.z[l]);
        let r2 = dx * dx + dy * dy + dz * dz;
        let (dr, sp) = p.oseen_guard(r2);
        d[0][l] = dx;
        d[1][l] = dy;
        d[2][l] = dz;
        r2g[l] = if dr { 1.0 } else { r2 };
        drop[l] = dr;
        any |= sp;
    }
    let inv = R::lanes(&r2g);
    if R::FMA {
        // The same sums with fused multiply-adds and `a / r^2` shared by both directions.
        let mut a = [0.0f64; LANES];
        let mut a3 = [0.0f64; LANES];
        for l in 0..LANES {
            let inv_r = if drop[l] { 0.0 } else { inv[l] };
            a[l] = crate::INV_8PI * inv_r;
            a3[l] = a[l] * inv_r * inv_r;
            let (fx, fy, fz) = (c.fx[l], c.fy[l], c.fz[l]);
            let b = fz.mul_add(d[2][l], fy.mul_add(d[1][l], fx * d[0][l])) * a3[l];
            acc.x[l] = b.mul_add(d[0][l], a[l].mul_add(fx, acc.x[l]));
            acc.y[l] = b.mul_add(d[1][l], a[l].mul_add(fy, acc.y[l]));
            acc.z[l] = b.mul_add(d[2][l], a[l].mul_add(fz, acc.z[l]));
        }
        if let Some((g, ox, oy, oz)) = back {
            for l in 0..LANES {
                let b = g[2].mul_add(d[2][l], g[1].mul_add(d[1][l], g[0] * d[0][l])) * a3[l];
                ox[l] = b.mul_add(d[0][l], a[l].mul_add(g[0], ox[l]));
                oy[l] = b.mul_add(d[1][l], a[l].mul_add(g[1], oy[l]));
                oz[l] = b.mul_add(d[2][l], a[l].mul_add(g[2], oz[l]));
            }
        }
        return any;
    }
    let mut a = [0.0f64; LANES];
    let mut ir2 = [0.0f64; LANES];
    for l in 0..LANES {
        let inv_r = if drop[l] { 0.0 } else { inv[l] };
        a[l] = crate::INV_8PI * inv_r;
        ir2[l] = inv_r;
        let b = (c.fx[l] * d[0][l] + c.fy[l] * d[1][l] + c.fz[l] * d[2][l]) * a[l] * inv_r * inv_r;
        acc.x[l] += a[l] * c.fx[l] + b * d[0][l];
        acc.y[l] += a[l] * c.fy[l] + b * d[1][l];
        acc.z[l] += a[l] * c.fz[l] + b * d[2][l];
    }
    if let Some((g, ox, oy, oz)) = back {
        for l in 0..LANES {
            let inv_r = ir2[l];
            let b = (g[0] * d[0][l] + g[1] * d[1][l] + g[2] * d[2][l]) * a[l] * inv_r * inv_r;
            ox[l] += a[l] * g[0] + b * d[0][l];
            oy[l] += a[l] * g[1] + b * d[1][l];
            oz[l] += a[l] * g[2] + b * d[2][l];
        }
    }
    any
}

/// [`oseen_chunk`] for a [`InvSqrt::PER_LANE`] strategy: each lane's pair in one loop body (and,
/// with `BACK`, its second direction `G(d) g` into `ob`), the operations and their order those of
/// [`oseen_chunk`]'s array form, fused ([`InvSqrt::FMA`]) or not: the same sums bit for bit.
#[inline(always)]
fn oseen_lanes<P: PairKernel, R: InvSqrt, const BACK: bool>(
    p: &P,
    t: Vec3,
    c: &Chunk<'_>,
    acc: &mut Lanes,
    g: Vec3,
    ob: [&mut [f64; LANES]; 3],
) -> bool {
    let [ox, oy, oz] = ob;
    let mut any = false;
    for l in 0..LANES {
        let (dx, dy, dz) = (t[0] - c.x[l], t[1] - c.y[l], t[2] - c.z[l]);
        let r2 = dx * dx + dy * dy + dz * dz;
        let (dr, sp) = p.oseen_guard(r2);
        any |= sp;
        let inv = R::one(if dr { 1.0 } else { r2 });
        let inv_r = if dr { 0.0 } else { inv };
        let a = crate::INV_8PI * inv_r;
        let (fx, fy, fz) = (c.fx[l], c.fy[l], c.fz[l]);
        if R::FMA {
            let a3 = a * inv_r * inv_r;
            let b = fz.mul_add(dz, fy.mul_add(dy, fx * dx)) * a3;
            acc.x[l] = b.mul_add(dx, a.mul_add(fx, acc.x[l]));
            acc.y[l] = b.mul_add(dy, a.mul_add(fy, acc.y[l]));
            acc.z[l] = b.mul_add(dz, a.mul_add(fz, acc.z[l]));
            if BACK {
                let b = g[2].mul_add(dz, g[1].mul_add(dy, g[0] * dx)) * a3;
                ox[l] = b.mul_add(dx, a.mul_add(g[0], ox[l]));
                oy[l] = b.mul_add(dy, a.mul_add(g[1], oy[l]));
                oz[l] = b.mul_add(dz, a.mul_add(g[2], oz[l]));
            }
        } else {
            let b = (fx * dx + fy * dy + fz * dz) * a * inv_r * inv_r;
            acc.x[l] += a * fx + b * dx;
            acc.y[l] += a * fy + b * dy;
            acc.z[l] += a * fz + b * dz;
            if BACK {
                let b = (g[0] * dx + g[1] * dy + g[2] * dz) * a * inv_r * inv_r;
                ox[l] += a * g[0] + b * dx;
                oy[l] += a * g[1] + b * dy;
                oz[l] += a * g[2] + b * dz;
            }
        }
    }
    any
}

/// The velocity at one target. Regular pairs are summed over fixed lanes in a fixed order;
/// special pairs are collected (in index order) into `special` and evaluated afterwards in
/// batches; then the lanes are added in a fixed order: the result depends only on the inputs,
/// never on threads.
#[inline(always)]
fn target_sum<P: PairKernel, R: InvSqrt>(p: &P, t: Vec3, s: &Sources<'_>, special: &mut Vec<usize>) -> Vec3 {
    let n = s.len();
    let mut acc = Lanes { x: [0.0f64; LANES], y: [0.0f64; LANES], z: [0.0f64; LANES] };
    let mut count = 0usize;
    let nfull = n - n % LANES;
    let mut j0 = 0;
    while j0 < nfull {
        let c = Chunk::at(s, j0);
        let mut any = false;
        if P::OSEEN_REGULAR {
            any = oseen_chunk::<P, R>(p, t, &c, &mut acc, None);
        } else {
            for l in 0..LANES {
                let (u, v, w, sp) = p.regular(t[0] - c.x[l], t[1] - c.y[l], t[2] - c.z[l], c.fx[l], c.fy[l], c.fz[l]);
                acc.x[l] += u;
                acc.y[l] += v;
                acc.z[l] += w;
                any |= sp;
            }
        }
        if any {
            count = compact_specials(p, t, &c, j0, special, count);
        }
        j0 += LANES;
    }
    for j in nfull..n {
        let l = j - nfull;
        let (u, v, w, sp) = p.regular(t[0] - s.x[j], t[1] - s.y[j], t[2] - s.z[j], s.fx[j], s.fy[j], s.fz[j]);
        if sp {
            if special.len() <= count {
                special.resize(count + 1, 0);
            }
            special[count] = j;
            count += 1;
        } else {
            acc.x[l] += u;
            acc.y[l] += v;
            acc.z[l] += w;
        }
    }
    if count > 0 {
        p.special_list(t, s, &special[..count], &mut acc);
    }
    [lane_sum(&acc.x), lane_sum(&acc.y), lane_sum(&acc.z)]
}

impl<'a> Chunk<'a> {
    /// The chunk of sources `j0 .. j0 + LANES`.
    #[inline(always)]
    fn at(s: &Sources<'a>, j0: usize) -> Chunk<'a> {
        Chunk {
            x: arr(s.x, j0),
            y: arr(s.y, j0),
            z: arr(s.z, j0),
            fx: arr(s.fx, j0),
            fy: arr(s.fy, j0),
            fz: arr(s.fz, j0),
        }
    }
}

/// Branch-free compaction of the special pairs of one chunk: appends their indices to
/// `special` after the first `count`, returns the new count.
#[inline(always)]
fn compact_specials<P: PairKernel>(
    p: &P,
    t: Vec3,
    c: &Chunk<'_>,
    j0: usize,
    special: &mut Vec<usize>,
    count: usize,
) -> usize {
    let mut count = count;
    if special.len() < count + LANES {
        special.resize(count + LANES, 0);
    }
    for l in 0..LANES {
        special[count] = j0 + l;
        count += p.regular(t[0] - c.x[l], t[1] - c.y[l], t[2] - c.z[l], 0.0, 0.0, 0.0).3 as usize;
    }
    count
}

#[inline(always)]
fn arr(v: &[f64], j0: usize) -> &[f64; LANES] {
    v[j0..j0 + LANES].try_into().unwrap()
}

/// Pairwise sum of the lanes in a fixed order.
#[inline(always)]
fn lane_sum(a: &[f64; LANES]) -> f64 {
    let mut b = [0.0; LANES / 2];
    for i in 0..LANES / 2 {
        b[i] = a[i] + a[i + LANES / 2];
    }
    let c = [b[0] + b[4], b[1] + b[5], b[2] + b[6], b[3] + b[7]];
    (c[0] + c[2]) + (c[1] + c[3])
}

#[inline(always)]
fn block_generic<P: PairKernel, R: InvSqrt>(p: &P, targets: &[Vec3], s: &Sources<'_>, out: &mut [Vec3]) {
    let mut special = Vec::with_capacity(256);
    for (t, o) in targets.iter().zip(out.iter_mut()) {
        let u = target_sum::<P, R>(p, *t, s, &mut special);
        o[0] += u[0];
        o[1] += u[1];
        o[2] += u[2];
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
unsafe fn block_avx512<P: PairKernel>(p: &P, targets: &[Vec3], s: &Sources<'_>, out: &mut [Vec3]) {
    if fast_inv_sqrt() {
        block_generic::<P, Rsqrt14Newton>(p, targets, s, out)
    } else {
        block_generic::<P, ExactInvSqrt>(p, targets, s, out)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2<P: PairKernel>(p: &P, targets: &[Vec3], s: &Sources<'_>, out: &mut [Vec3]) {
    if avx2_fma() {
        block_generic::<P, ExactInvSqrtFma>(p, targets, s, out)
    } else {
        block_generic::<P, ExactInvSqrt>(p, targets, s, out)
    }
}

/// The direct sums' code-path switches, process-wide, for comparisons (none changes a result
/// beyond round-off). The library reads no environment: `lamina`'s `main` and the examples
/// resolve them from the variables named in [`CodePaths::VARS`] with [`CodePaths::from_lookup`]
/// and call [`set_code_paths`] before the first sum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CodePaths {
    /// The portable loops on any CPU (`LAMINA_NO_SIMD_DISPATCH`, set to anything).
    pub no_simd_dispatch: bool,
    /// The AVX-512 loops with the exact `1/sqrt` (`ExactInvSqrt`) rather than
    /// `Rsqrt14Newton` (`LAMINA_EXACT_RSQRT=1`).
    pub exact_rsqrt: bool,
    /// The AVX2 loops with the unfused per-pair operations rather than `ExactInvSqrtFma`
    /// (`LAMINA_AVX2_NO_FMA=1`).
    pub avx2_no_fma: bool,
}

impl CodePaths {
    /// The environment variables of the three switches, in field order.
    pub const VARS: [&'static str; 3] = ["LAMINA_NO_SIMD_DISPATCH", "LAMINA_EXACT_RSQRT", "LAMINA_AVX2_NO_FMA"];

    /// The switches from a variable lookup (`|k| std::env::var_os(k)` in a binary): the first
    /// is on when its variable is set at all, the others when theirs is set, non-empty and not `0`.
    pub fn from_lookup(get: impl Fn(&str) -> Option<std::ffi::OsString>) -> CodePaths {
        let on = |k: &str| get(k).is_some_and(|v| !v.is_empty() && v != "0");
        CodePaths {
            no_simd_dispatch: get(Self::VARS[0]).is_some(),
            exact_rsqrt: on(Self::VARS[1]),
            avx2_no_fma: on(Self::VARS[2]),
        }
    }
}

static NO_SIMD_DISPATCH: AtomicBool = AtomicBool::new(false);
static EXACT_RSQRT: AtomicBool = AtomicBool::new(false);
static AVX2_NO_FMA: AtomicBool = AtomicBool::new(false);

/// Choose the direct sums' code paths for the whole process ([`CodePaths`]; all off by default).
pub fn set_code_paths(c: CodePaths) {
    NO_SIMD_DISPATCH.store(c.no_simd_dispatch, Relaxed);
    EXACT_RSQRT.store(c.exact_rsqrt, Relaxed);
    AVX2_NO_FMA.store(c.avx2_no_fma, Relaxed);
}

/// Whether the AVX2 loops use the fused form ([`ExactInvSqrtFma`], the default) rather than the
/// unfused per-pair operations ([`CodePaths::avx2_no_fma`]).
#[cfg(target_arch = "x86_64")]
fn avx2_fma() -> bool {
    !AVX2_NO_FMA.load(Relaxed)
}

/// The instruction set the direct sums use on this CPU (`"avx512"`, `"avx2"` or `"baseline"`;
/// `"baseline"` with [`CodePaths::no_simd_dispatch`]).
pub fn simd_level() -> &'static str {
    if NO_SIMD_DISPATCH.load(Relaxed) {
        return "baseline";
    }
    detected_level()
}

/// The best instruction set of this CPU that the direct sums have loops for (detected once).
fn detected_level() -> &'static str {
    static LEVEL: std::sync::OnceLock<&'static str> = std::sync::OnceLock::new();
    LEVEL.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx512f")
                && is_x86_feature_detected!("avx512dq")
                && is_x86_feature_detected!("avx512vl")
                && is_x86_feature_detected!("fma")
            {
                return "avx512";
            }
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                return "avx2";
            }
        }
        "baseline"
    })
}

/// Whether the AVX-512 loops take `1/sqrt` from `Rsqrt14Newton` (the default) rather than
/// `ExactInvSqrt` ([`CodePaths::exact_rsqrt`]).
pub fn fast_inv_sqrt() -> bool {
    !EXACT_RSQRT.load(Relaxed)
}

/// Serial accumulation `out[t] += sum_s G(targets[t] - s) f_s`, dispatched on CPU features.
pub(crate) fn accumulate_pairs<P: PairKernel>(p: &P, targets: &[Vec3], s: Sources<'_>, out: &mut [Vec3]) {
    s.check();
    assert_eq!(targets.len(), out.len(), "one output per target");
    #[cfg(target_arch = "x86_64")]
    {
        match simd_level() {
            // SAFETY: the features were detected at run time on this CPU.
            "avx512" => return unsafe { block_avx512(p, targets, &s, out) },
            "avx2" => return unsafe { block_avx2(p, targets, &s, out) },
            _ => {}
        }
    }
    block_generic::<P, ExactInvSqrt>(p, targets, &s, out)
}

/// Points of `b` per block of the two-way sum (a multiple of [`LANES`]). A block's positions and
/// forces (6 x 8 bytes per point) and its second outputs (3 x 8) take 9 KB, so they stay in the
/// 32 KB L1 while every point of `a` runs over the block; unblocked, `b` and its outputs left L1
/// from about 450 points on.
pub(crate) const MUTUAL_BLOCK: usize = 128;
const _: () = assert!(MUTUAL_BLOCK.is_multiple_of(LANES), "the padded last chunk must fit in the block");

/// Rows of `a` per pass over a block: each load of a `b` chunk and each read-modify-write of its
/// second outputs serves this many targets. 1: two rows measured no faster for Oseen and the
/// regularized kernel and 7x slower for the Brinkmanlet (register spills; `fmm/examples/mutual.rs`,
/// `validation/fmm/p2p_two_way.csv`).
pub(crate) const MUTUAL_ROWS: usize = 1;

/// Two-way sums between two disjoint point sets from one kernel evaluation per pair:
/// `out_a[i] += sum_j G(a_i - b_j) f_b[j]` and `out_b[j] += sum_i G(a_i - b_j) f_a[i]`
/// (`G(-x) = G(x)`, so the second is the field of `a` at `b`).
///
/// Both products of a pair come from two inlined calls of [`PairKernel::regular`] with the same
/// separation; their shared part (distance, reciprocal powers, exponentials) is computed once
/// (checked in the disassembly: one `vsqrtpd` and one `vdivpd` per 8 pairs of the AVX-512 Oseen
/// loop, as in the one-way loop). `b` is taken in blocks of [`MUTUAL_BLOCK`] points and `a` in
/// rows of [`MUTUAL_ROWS`] targets. Summation order, fixed by the inputs alone: `out_a[i]` gets
/// one lane sum per block (lanes as in [`accumulate_pairs`]), blocks in order; `out_b[j]` sums
/// over `i` in order. Equal to two one-way sums to round-off (tested at 1e-13 relative).
/// Serial and deterministic.
#[inline(always)]
fn mutual_generic<P: PairKernel, R: InvSqrt>(
    p: &P,
    a: &Sources<'_>,
    b: &Sources<'_>,
    out_a: &mut [Vec3],
    out_b: &mut [Vec3],
) {
    mutual_blocked::<P, R, MUTUAL_ROWS>(p, a, b, out_a, out_b)
}

#[inline(always)]
fn mutual_blocked<P: PairKernel, R: InvSqrt, const ROWS: usize>(
    p: &P,
    a: &Sources<'_>,
    b: &Sources<'_>,
    out_a: &mut [Vec3],
    out_b: &mut [Vec3],
) {
    let mut special: [Vec<usize>; ROWS] = std::array::from_fn(|_| Vec::with_capacity(64));
    let mut jb = 0;
    while jb < b.len() {
        let je = (jb + MUTUAL_BLOCK).min(b.len());
        let bb = b.slice(jb..je);
        let mut ob = [[0.0f64; MUTUAL_BLOCK]; 3];
        let mut i = 0;
        while i + ROWS <= a.len() {
            mutual_rows::<P, R, ROWS>(p, a, i, &bb, &mut ob, &mut special, out_a);
            i += ROWS;
        }
        while i < a.len() {
            mutual_rows::<P, R, 1>(p, a, i, &bb, &mut ob, (&mut special[..1]).try_into().unwrap(), out_a);
            i += 1;
        }
        for (j, o) in out_b[jb..je].iter_mut().enumerate() {
            o[0] += ob[0][j];
            o[1] += ob[1][j];
            o[2] += ob[2][j];
        }
        jb = je;
    }
}

/// `R` targets `a[i0..i0 + R]` against one block `b` (at most [`MUTUAL_BLOCK`] points): their
/// sums over the block go to `out_a`, their fields at the block's points to `ob`.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn mutual_rows<P: PairKernel, Q: InvSqrt, const R: usize>(
    p: &P,
    a: &Sources<'_>,
    i0: usize,
    b: &Sources<'_>,
    ob: &mut [[f64; MUTUAL_BLOCK]; 3],
    special: &mut [Vec<usize>; R],
    out_a: &mut [Vec3],
) {
    let m = b.len();
    let t: [Vec3; R] = std::array::from_fn(|r| [a.x[i0 + r], a.y[i0 + r], a.z[i0 + r]]);
    let g: [Vec3; R] = std::array::from_fn(|r| [a.fx[i0 + r], a.fy[i0 + r], a.fz[i0 + r]]);
    let mut acc: [Lanes; R] = std::array::from_fn(|_| Lanes { x: [0.0; LANES], y: [0.0; LANES], z: [0.0; LANES] });
    let mut count = [0usize; R];
    // The last, partial chunk runs through the same vectorized body, padded to LANES with
    // zero-force copies of the block's last point: their contributions to `acc` are exact zeros
    // (or flagged special and dropped below), their second outputs land in `ob` beyond `m`
    // (`MUTUAL_BLOCK` is a multiple of LANES) and are never read. A scalar tail would cost small
    // leaves (50 points: 12% of the pairs) about as much as the vectorized rest.
    let mut pad = [[0.0f64; LANES]; 6];
    let rem = m % LANES;
    if rem > 0 {
        let (src, last) = ([b.x, b.y, b.z, b.fx, b.fy, b.fz], m - 1);
        for (k, (pk, sk)) in pad.iter_mut().zip(src).enumerate() {
            for (l, v) in pk.iter_mut().enumerate() {
                *v = if l < rem {
                    sk[m - rem + l]
                } else if k < 3 {
                    sk[last]
                } else {
                    0.0
                };
            }
        }
    }
    let [obx, oby, obz] = ob;
    let mut j0 = 0;
    while j0 < m {
        let c = if j0 + LANES <= m {
            Chunk::at(b, j0)
        } else {
            Chunk { x: &pad[0], y: &pad[1], z: &pad[2], fx: &pad[3], fy: &pad[4], fz: &pad[5] }
        };
        let ox: &mut [f64; LANES] = (&mut obx[j0..j0 + LANES]).try_into().unwrap();
        let oy: &mut [f64; LANES] = (&mut oby[j0..j0 + LANES]).try_into().unwrap();
        let oz: &mut [f64; LANES] = (&mut obz[j0..j0 + LANES]).try_into().unwrap();
        let mut any = [false; R];
        if P::OSEEN_REGULAR && R == 1 {
            any[0] = oseen_chunk::<P, Q>(p, t[0], &c, &mut acc[0], Some((g[0], ox, oy, oz)));
        } else {
            for l in 0..LANES {
                for r in 0..R {
                    let (dx, dy, dz) = (t[r][0] - c.x[l], t[r][1] - c.y[l], t[r][2] - c.z[l]);
                    let (u, v, w, sp) = p.regular(dx, dy, dz, c.fx[l], c.fy[l], c.fz[l]);
                    let (u2, v2, w2, _) = p.regular(dx, dy, dz, g[r][0], g[r][1], g[r][2]);
                    acc[r].x[l] += u;
                    acc[r].y[l] += v;
                    acc[r].z[l] += w;
                    ox[l] += u2;
                    oy[l] += v2;
                    oz[l] += w2;
                    any[r] |= sp;
                }
            }
        }
        for r in 0..R {
            if any[r] {
                count[r] = compact_specials(p, t[r], &c, j0, &mut special[r], count[r]);
                // padding lanes come last in the chunk: drop them
                while count[r] > 0 && special[r][count[r] - 1] >= m {
                    count[r] -= 1;
                }
            }
        }
        j0 += LANES;
    }
    for r in 0..R {
        if count[r] > 0 {
            let ob = [&mut obx[..], &mut oby[..], &mut obz[..]];
            p.special_list_mutual(t[r], g[r], b, &special[r][..count[r]], &mut acc[r], ob);
        }
        let o = &mut out_a[i0 + r];
        o[0] += lane_sum(&acc[r].x);
        o[1] += lane_sum(&acc[r].y);
        o[2] += lane_sum(&acc[r].z);
    }
}

/// The previous (unblocked, one row) two-way loop, kept for the comparison bench only.
#[cfg(feature = "bench-variants")]
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn mutual_old_generic<P: PairKernel>(p: &P, a: &Sources<'_>, b: &Sources<'_>, out_a: &mut [Vec3], out_b: &mut [Vec3]) {
    let n = b.len();
    let (mut bx, mut by, mut bz) = (vec![0.0f64; n], vec![0.0f64; n], vec![0.0f64; n]);
    let mut special: Vec<usize> = Vec::with_capacity(64);
    let nfull = n - n % LANES;
    for i in 0..a.len() {
        let t = [a.x[i], a.y[i], a.z[i]];
        let (gx, gy, gz) = (a.fx[i], a.fy[i], a.fz[i]);
        let mut acc = Lanes { x: [0.0f64; LANES], y: [0.0f64; LANES], z: [0.0f64; LANES] };
        let mut count = 0usize;
        let mut j0 = 0;
        while j0 < nfull {
            let c = Chunk::at(b, j0);
            let ox: &mut [f64; LANES] = (&mut bx[j0..j0 + LANES]).try_into().unwrap();
            let oy: &mut [f64; LANES] = (&mut by[j0..j0 + LANES]).try_into().unwrap();
            let oz: &mut [f64; LANES] = (&mut bz[j0..j0 + LANES]).try_into().unwrap();
            let mut any = false;
            for l in 0..LANES {
                let (dx, dy, dz) = (t[0] - c.x[l], t[1] - c.y[l], t[2] - c.z[l]);
                let (u, v, w, sp) = p.regular(dx, dy, dz, c.fx[l], c.fy[l], c.fz[l]);
                let (u2, v2, w2, _) = p.regular(dx, dy, dz, gx, gy, gz);
                acc.x[l] += u;
                acc.y[l] += v;
                acc.z[l] += w;
                ox[l] += u2;
                oy[l] += v2;
                oz[l] += w2;
                any |= sp;
            }
            if any {
                count = compact_specials(p, t, &c, j0, &mut special, count);
            }
            j0 += LANES;
        }
        for j in nfull..n {
            let l = j - nfull;
            let (dx, dy, dz) = (t[0] - b.x[j], t[1] - b.y[j], t[2] - b.z[j]);
            let (u, v, w, sp) = p.regular(dx, dy, dz, b.fx[j], b.fy[j], b.fz[j]);
            if sp {
                if special.len() <= count {
                    special.resize(count + 1, 0);
                }
                special[count] = j;
                count += 1;
            } else {
                let (u2, v2, w2, _) = p.regular(dx, dy, dz, gx, gy, gz);
                acc.x[l] += u;
                acc.y[l] += v;
                acc.z[l] += w;
                bx[j] += u2;
                by[j] += v2;
                bz[j] += w2;
            }
        }
        if count > 0 {
            p.special_list(t, b, &special[..count], &mut acc);
            for &j in &special[..count] {
                let (u2, v2, w2) = p.special(t[0] - b.x[j], t[1] - b.y[j], t[2] - b.z[j], gx, gy, gz);
                bx[j] += u2;
                by[j] += v2;
                bz[j] += w2;
            }
        }
        out_a[i][0] += lane_sum(&acc.x);
        out_a[i][1] += lane_sum(&acc.y);
        out_a[i][2] += lane_sum(&acc.z);
    }
    for (j, o) in out_b.iter_mut().enumerate() {
        o[0] += bx[j];
        o[1] += by[j];
        o[2] += bz[j];
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
unsafe fn mutual_avx512<P: PairKernel>(p: &P, a: &Sources<'_>, b: &Sources<'_>, oa: &mut [Vec3], ob: &mut [Vec3]) {
    if fast_inv_sqrt() {
        mutual_generic::<P, Rsqrt14Newton>(p, a, b, oa, ob)
    } else {
        mutual_generic::<P, ExactInvSqrt>(p, a, b, oa, ob)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn mutual_avx2<P: PairKernel>(p: &P, a: &Sources<'_>, b: &Sources<'_>, oa: &mut [Vec3], ob: &mut [Vec3]) {
    if avx2_fma() {
        mutual_generic::<P, ExactInvSqrtFma>(p, a, b, oa, ob)
    } else {
        mutual_generic::<P, ExactInvSqrt>(p, a, b, oa, ob)
    }
}

/// [`mutual_generic`], dispatched on CPU features like [`accumulate_pairs`].
pub(crate) fn mutual_pairs<P: PairKernel>(
    p: &P,
    a: Sources<'_>,
    b: Sources<'_>,
    out_a: &mut [Vec3],
    out_b: &mut [Vec3],
) {
    a.check();
    b.check();
    assert!(out_a.len() == a.len() && out_b.len() == b.len(), "one output per point");
    #[cfg(target_arch = "x86_64")]
    {
        match simd_level() {
            // SAFETY: the features were detected at run time on this CPU.
            "avx512" => return unsafe { mutual_avx512(p, &a, &b, out_a, out_b) },
            "avx2" => return unsafe { mutual_avx2(p, &a, &b, out_a, out_b) },
            _ => {}
        }
    }
    mutual_generic::<P, ExactInvSqrt>(p, &a, &b, out_a, out_b)
}

/// Comparison bench only: variant 0 the previous unblocked one-row two-way loop, 1 the blocked
/// loop with one row, 2 with two rows (dispatched like [`mutual_pairs`]). Not part of the API:
/// only with the `bench-variants` feature (`cargo run --release -p lamina-fmm --example mutual
/// --features bench-variants`).
#[cfg(feature = "bench-variants")]
pub fn mutual_variant(
    spec: crate::KernelSpec,
    variant: usize,
    a: Sources<'_>,
    b: Sources<'_>,
    oa: &mut [Vec3],
    ob: &mut [Vec3],
) {
    #[inline(always)]
    fn run<P: PairKernel, R: InvSqrt>(
        p: &P,
        v: usize,
        a: &Sources<'_>,
        b: &Sources<'_>,
        oa: &mut [Vec3],
        ob: &mut [Vec3],
    ) {
        match v {
            0 => mutual_old_generic(p, a, b, oa, ob),
            1 => mutual_blocked::<P, R, 1>(p, a, b, oa, ob),
            _ => mutual_blocked::<P, R, 2>(p, a, b, oa, ob),
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
    unsafe fn v512<P: PairKernel>(p: &P, v: usize, a: &Sources<'_>, b: &Sources<'_>, oa: &mut [Vec3], ob: &mut [Vec3]) {
        if fast_inv_sqrt() {
            run::<P, Rsqrt14Newton>(p, v, a, b, oa, ob)
        } else {
            run::<P, ExactInvSqrt>(p, v, a, b, oa, ob)
        }
    }
    fn go<P: PairKernel>(p: &P, v: usize, a: &Sources<'_>, b: &Sources<'_>, oa: &mut [Vec3], ob: &mut [Vec3]) {
        #[cfg(target_arch = "x86_64")]
        if simd_level() == "avx512" {
            // SAFETY: the features were detected at run time on this CPU.
            return unsafe { v512(p, v, a, b, oa, ob) };
        }
        run::<P, ExactInvSqrt>(p, v, a, b, oa, ob)
    }
    match spec {
        crate::KernelSpec::Oseen => go(&crate::Oseen, variant, &a, &b, oa, ob),
        crate::KernelSpec::Regularized { kappa } => go(&crate::Regularized::new(kappa), variant, &a, &b, oa, ob),
        crate::KernelSpec::Brinkman { alpha, self_kappa } => {
            go(&crate::Brinkman::new(alpha, self_kappa), variant, &a, &b, oa, ob)
        }
    }
}

/// Targets per parallel task.
const PAR_BLOCK: usize = 32;

/// Below this many pairs a threaded sum runs serially: waking the pool costs more than it saves
/// (measured: a 221-node sheet spent a third of its time in scheduler calls).
pub const PAR_MIN_PAIRS: usize = 1 << 17;

/// Threaded accumulation: targets split over the rayon pool; bitwise equal to the serial sum.
pub(crate) fn par_over_targets<K: Kernel>(k: &K, targets: &[Vec3], s: Sources<'_>, out: &mut [Vec3]) {
    s.check();
    assert_eq!(targets.len(), out.len(), "one output per target");
    if targets.len().saturating_mul(s.len()) < PAR_MIN_PAIRS || rayon::current_num_threads() == 1 {
        return k.accumulate(targets, s, out);
    }
    out.par_chunks_mut(PAR_BLOCK).zip(targets.par_chunks(PAR_BLOCK)).for_each(|(o, t)| k.accumulate(t, s, o));
}

/// Accumulate with any kernel, serial or threaded.
pub fn accumulate_dyn<K: Kernel>(k: &K, targets: &[Vec3], s: Sources<'_>, out: &mut [Vec3], par: bool) {
    if par {
        k.accumulate_par(targets, s, out)
    } else {
        k.accumulate(targets, s, out)
    }
}

/// Points per block of the symmetric sum ([`accumulate_symmetric`]); a multiple of `LANES`
/// (the two-way loop's block of `b`, `MUTUAL_BLOCK`, so one task is one block pass). 64 was
/// slower at every size measured (0.84x to 0.94x of 128 below 1000 points); 256 about equal
/// serially but with fewer tasks per round to balance over threads.
pub const SYM_BLOCK: usize = 128;

/// Below this many points [`accumulate_symmetric`] runs the one-way sum ([`accumulate_dyn`]):
/// one-way / symmetric time measured 0.88 (145 points), 0.98 (313), 0.93 (481) and 1.01 to 1.04
/// (841; block 128, the example of [`accumulate_symmetric`]), i.e. no gain below about 6 blocks.
pub const SYM_MIN_POINTS: usize = 6 * SYM_BLOCK;

/// The symmetric direct sum for targets = sources: `out[i] += sum_j G(points[i] - points[j]) f_j`
/// with `points[i]` the position of source `i` (self pair `j = i` included: `G(0) f_i`, the
/// kernel's self mobility, zero for Oseen), each off-diagonal pair's kernel evaluated once for
/// both of its outputs. Threaded over the current rayon pool when `par`.
///
/// Scheme: the points are split into `nb` consecutive blocks of [`SYM_BLOCK`]. A diagonal block
/// `(I, I)` is one one-way sum ([`Kernel::accumulate`], which counts the self term once, exactly
/// as the one-way path); a block pair `I < J` is one two-way sum
/// ([`Kernel::accumulate_mutual`], `a` = block `I`, `b` = block `J`). The tasks are scheduled in
/// rounds: first all diagonal blocks, then the `nb - 1` (or `nb` for odd `nb`) rounds of the
/// round-robin ("circle") tournament on `nb` blocks, in which every block meets every other once
/// and no block appears twice within a round. The tasks of a round write disjoint blocks of
/// `out`, so they run in parallel straight into `out`; no buffers (memory O(1) beyond the
/// outputs, at every size).
///
/// Determinism: each task is serial with a summation order fixed by its inputs, the tasks of a
/// round touch disjoint outputs, and the rounds run in a fixed order, so every `out[i]` receives
/// the same contributions in the same order for every thread count, serial included (bitwise
/// identical; tested on 1, 2 and 3 threads). The order differs from the one-way sum's, so the two
/// agree to round-off only (tested at 1e-13 relative).
///
/// Below [`SYM_MIN_POINTS`] points this is the one-way sum (bitwise [`accumulate_dyn`]).
///
/// Measured (`cargo run --release -p lamina-kernels --example symmetric`, disc mesh nodes in ring
/// order, regularized kernel with `kappa = 2.1842 / 0.05 = 43.7`, AVX-512, the shared 2-core
/// machine under load 2.5 to 5, 2026-12-16; one-way time / symmetric time, medians of
/// interleaved repetitions): 841 nodes 1.01x to 1.10x, 3281 nodes 1.14x to 1.16x, 9941 nodes
/// 1.19x to 1.29x, on one thread and on two (the other core was busy: two threads were no faster
/// than one for either sum, so the two-thread ratios are not a scaling measurement). Less than
/// the 2x fewer evaluations: a two-way pair costs about 1.7x a one-way pair (`--kappa 10000`, no
/// special pairs: 1.15x to 1.17x at 3281 nodes), and at `kappa = 43.7` about 2% of the pairs
/// need the special (erf / series) formula, evaluated once per pair for both outputs
/// (`PairKernel::special_list_mutual`; with the previous scalar second direction the symmetric
/// sum was 0.8x to 0.95x of the one-way time).
pub fn accumulate_symmetric<K: Kernel>(k: &K, points: &[Vec3], s: Sources<'_>, out: &mut [Vec3], par: bool) {
    if s.len() < SYM_MIN_POINTS {
        return accumulate_dyn(k, points, s, out, par);
    }
    accumulate_symmetric_blocked(k, points, s, out, par, SYM_BLOCK)
}

/// [`accumulate_symmetric`] with block size `block` and no size threshold (for tests and the
/// block-size measurement).
#[doc(hidden)]
pub fn accumulate_symmetric_blocked<K: Kernel>(
    k: &K,
    points: &[Vec3],
    s: Sources<'_>,
    out: &mut [Vec3],
    par: bool,
    block: usize,
) {
    s.check();
    let n = s.len();
    assert!(points.len() == n && out.len() == n, "symmetric sum: one position and one output per source");
    assert!(block > 0, "symmetric sum: block size must be positive");
    if n == 0 {
        return;
    }
    let par = par && n.saturating_mul(n) >= 2 * PAR_MIN_PAIRS && rayon::current_num_threads() > 1;
    let range = |i: usize| i * block..((i + 1) * block).min(n);
    let mut blocks: Vec<Option<&mut [Vec3]>> = out.chunks_mut(block).map(Some).collect();
    let nb = blocks.len();
    // the diagonal blocks, one-way: the self pair once
    let diag = |(i, o): (usize, &mut Option<&mut [Vec3]>)| {
        let r = range(i);
        k.accumulate(&points[r.clone()], s.slice(r), o.as_deref_mut().expect("every block is home"))
    };
    if par {
        blocks.par_iter_mut().enumerate().for_each(diag);
    } else {
        blocks.iter_mut().enumerate().for_each(diag);
    }
    // the off-diagonal pairs, round-robin: m (even) players, player m - 1 fixed, the others
    // rotating; a pair with the dummy player nb (odd nb) is a bye
    let m = nb + nb % 2;
    let mut tasks: Vec<(usize, usize, &mut [Vec3], &mut [Vec3])> = Vec::with_capacity(m / 2);
    for round in 0..m - 1 {
        let pair = |q: usize| {
            if q == 0 {
                (round, m - 1)
            } else {
                ((round + q) % (m - 1), (round + m - 1 - q) % (m - 1))
            }
        };
        for q in 0..m / 2 {
            let (a, b) = pair(q);
            let (i, j) = (a.min(b), a.max(b));
            if j < nb {
                let oi = blocks[i].take().expect("a block meets one other per round");
                let oj = blocks[j].take().expect("a block meets one other per round");
                tasks.push((i, j, oi, oj));
            }
        }
        let two_way = |t: &mut (usize, usize, &mut [Vec3], &mut [Vec3])| {
            k.accumulate_mutual(s.slice(range(t.0)), s.slice(range(t.1)), t.2, t.3)
        };
        if par {
            tasks.par_iter_mut().for_each(two_way);
        } else {
            tasks.iter_mut().for_each(two_way);
        }
        for (i, j, oi, oj) in tasks.drain(..) {
            blocks[i] = Some(oi);
            blocks[j] = Some(oj);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Oseen, Regularized};

    #[test]
    fn code_paths_are_read_from_a_lookup_as_documented() {
        use std::ffi::OsString;
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| OsString::from(v))
        };
        assert_eq!(CodePaths::from_lookup(env(&[])), CodePaths::default());
        // the first switch is on when its variable is set at all, even to 0
        let c = CodePaths::from_lookup(env(&[("LAMINA_NO_SIMD_DISPATCH", "0")]));
        assert_eq!(c, CodePaths { no_simd_dispatch: true, ..CodePaths::default() });
        // the others need a value that is not empty and not 0
        let c = CodePaths::from_lookup(env(&[("LAMINA_EXACT_RSQRT", "0"), ("LAMINA_AVX2_NO_FMA", "")]));
        assert_eq!(c, CodePaths::default());
        let c = CodePaths::from_lookup(env(&[("LAMINA_EXACT_RSQRT", "1"), ("LAMINA_AVX2_NO_FMA", "1")]));
        assert_eq!(c, CodePaths { exact_rsqrt: true, avx2_no_fma: true, ..CodePaths::default() });
    }

    /// The exact `1/sqrt` through [`oseen_chunk`]'s array form (not [`InvSqrt::PER_LANE`]),
    /// unfused or fused: the reference the per-lane form must reproduce.
    struct ArrayForm<const F: bool>;
    impl<const F: bool> InvSqrt for ArrayForm<F> {
        const FMA: bool = F;
        fn lanes(x: &[f64; LANES]) -> [f64; LANES] {
            std::array::from_fn(|l| 1.0 / x[l].sqrt())
        }
    }

    /// Fused form of the exact `1/sqrt` on every CPU (`ExactInvSqrtFma` is x86-64 only).
    struct PerLaneFused;
    impl InvSqrt for PerLaneFused {
        const FMA: bool = true;
        const PER_LANE: bool = true;
        fn lanes(x: &[f64; LANES]) -> [f64; LANES] {
            std::array::from_fn(|l| 1.0 / x[l].sqrt())
        }
    }

    /// One chunk both ways: the lane sums, the second outputs and the special flag, as bits.
    fn chunk<P: PairKernel, R: InvSqrt>(p: &P, src: &[[f64; LANES]; 6], t: Vec3, g: Vec3) -> (Vec<u64>, bool) {
        let c = Chunk { x: &src[0], y: &src[1], z: &src[2], fx: &src[3], fy: &src[4], fz: &src[5] };
        let mut acc = Lanes { x: [0.25; LANES], y: [-0.5; LANES], z: [1.0; LANES] };
        let (mut ox, mut oy, mut oz) = ([0.125; LANES], [0.0; LANES], [-2.0; LANES]);
        let any = oseen_chunk::<P, R>(p, t, &c, &mut acc, Some((g, &mut ox, &mut oy, &mut oz)));
        let bits = [acc.x, acc.y, acc.z, ox, oy, oz].iter().flatten().map(|v| v.to_bits()).collect();
        (bits, any)
    }

    #[test]
    fn per_lane_form_equals_the_array_form_bit_for_bit() {
        // a fixed pseudo-random chunk with one coincident point (a dropped lane) and, for the
        // regularized kernel (kappa 50), close pairs that are special
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let t = [0.1, -0.2, 0.05];
        let g = [0.3, 0.7, -1.1];
        for scale in [1.0, 0.1, 1e-3] {
            let mut src = [[0.0; LANES]; 6];
            for l in 0..LANES {
                for k in 0..6 {
                    src[k][l] = if k < 3 { t[k] + scale * rnd() } else { rnd() };
                }
            }
            (0..3).for_each(|k| src[k][5] = t[k]);
            let reg = Regularized::new(50.0);
            for fused in [false, true] {
                let (a, b) = if fused {
                    (chunk::<_, ArrayForm<true>>(&Oseen, &src, t, g), chunk::<_, PerLaneFused>(&Oseen, &src, t, g))
                } else {
                    (chunk::<_, ArrayForm<false>>(&Oseen, &src, t, g), chunk::<_, ExactInvSqrt>(&Oseen, &src, t, g))
                };
                assert_eq!(a, b, "Oseen, scale {scale}, fused {fused}");
                assert!(!a.1, "Oseen has no special pairs");
                let (a, b) = if fused {
                    (chunk::<_, ArrayForm<true>>(&reg, &src, t, g), chunk::<_, PerLaneFused>(&reg, &src, t, g))
                } else {
                    (chunk::<_, ArrayForm<false>>(&reg, &src, t, g), chunk::<_, ExactInvSqrt>(&reg, &src, t, g))
                };
                assert_eq!(a, b, "regularized, scale {scale}, fused {fused}");
                assert!(a.1, "the coincident pair is special for the regularized kernel");
            }
        }
    }
}
