//! Direct sums: structure-of-arrays sources, a chunked inner loop that vectorizes, run-time
//! dispatch on CPU features, and deterministic threading over targets.

use crate::{Kernel, Vec3};
use rayon::prelude::*;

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

/// One kernel as the inner loop sees it: a branch-free "regular" formula that vectorizes, a flag
/// for the pairs it does not cover, and an exact scalar formula for those.
pub(crate) trait PairKernel: Sync {
    /// Velocity from one source on one target, `d = x_t - x_s`, for a regular pair; also
    /// returns true when the pair is special (then the returned velocity must be 0).
    fn regular(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64, bool);
    /// Exact velocity for a special pair.
    fn special(&self, dx: f64, dy: f64, dz: f64, fx: f64, fy: f64, fz: f64) -> (f64, f64, f64);
}

/// Sources per chunk of the inner loop (also the number of partial-sum lanes).
const LANES: usize = 16;

/// The velocity at one target. Sums run over fixed lanes in a fixed order, then lanes are
/// added in order: the result depends only on the inputs, never on threads.
#[inline(always)]
fn target_sum<P: PairKernel>(p: &P, t: Vec3, s: &Sources<'_>) -> Vec3 {
    let n = s.len();
    let mut ax = [0.0f64; LANES];
    let mut ay = [0.0f64; LANES];
    let mut az = [0.0f64; LANES];
    let nfull = n - n % LANES;
    let mut j0 = 0;
    while j0 < nfull {
        let xs = &s.x[j0..j0 + LANES];
        let ys = &s.y[j0..j0 + LANES];
        let zs = &s.z[j0..j0 + LANES];
        let fxs = &s.fx[j0..j0 + LANES];
        let fys = &s.fy[j0..j0 + LANES];
        let fzs = &s.fz[j0..j0 + LANES];
        let mut any = false;
        for l in 0..LANES {
            let (u, v, w, sp) = p.regular(t[0] - xs[l], t[1] - ys[l], t[2] - zs[l], fxs[l], fys[l], fzs[l]);
            ax[l] += u;
            ay[l] += v;
            az[l] += w;
            any |= sp;
        }
        if any {
            for l in 0..LANES {
                let (dx, dy, dz) = (t[0] - xs[l], t[1] - ys[l], t[2] - zs[l]);
                if p.regular(dx, dy, dz, 0.0, 0.0, 0.0).3 {
                    let (u, v, w) = p.special(dx, dy, dz, fxs[l], fys[l], fzs[l]);
                    ax[l] += u;
                    ay[l] += v;
                    az[l] += w;
                }
            }
        }
        j0 += LANES;
    }
    for j in nfull..n {
        let l = j - nfull;
        let (dx, dy, dz) = (t[0] - s.x[j], t[1] - s.y[j], t[2] - s.z[j]);
        let (u, v, w, sp) = p.regular(dx, dy, dz, s.fx[j], s.fy[j], s.fz[j]);
        let (u, v, w) = if sp { p.special(dx, dy, dz, s.fx[j], s.fy[j], s.fz[j]) } else { (u, v, w) };
        ax[l] += u;
        ay[l] += v;
        az[l] += w;
    }
    [lane_sum(&ax), lane_sum(&ay), lane_sum(&az)]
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
fn block_generic<P: PairKernel>(p: &P, targets: &[Vec3], s: &Sources<'_>, out: &mut [Vec3]) {
    for (t, o) in targets.iter().zip(out.iter_mut()) {
        let u = target_sum(p, *t, s);
        o[0] += u[0];
        o[1] += u[1];
        o[2] += u[2];
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
unsafe fn block_avx512<P: PairKernel>(p: &P, targets: &[Vec3], s: &Sources<'_>, out: &mut [Vec3]) {
    block_generic(p, targets, s, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2<P: PairKernel>(p: &P, targets: &[Vec3], s: &Sources<'_>, out: &mut [Vec3]) {
    block_generic(p, targets, s, out)
}

/// The instruction set the direct sums use on this CPU (`"avx512"`, `"avx2"` or `"baseline"`).
pub fn simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::env::var_os("LAMINA_NO_SIMD_DISPATCH").is_none() {
            if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512dq") && is_x86_feature_detected!("avx512vl") && is_x86_feature_detected!("fma") {
                return "avx512";
            }
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                return "avx2";
            }
        }
    }
    "baseline"
}

/// Serial accumulation `out[t] += sum_s G(targets[t] - s) f_s`, dispatched on CPU features.
pub(crate) fn accumulate_pairs<P: PairKernel>(p: &P, targets: &[Vec3], s: Sources<'_>, out: &mut [Vec3]) {
    s.check();
    assert_eq!(targets.len(), out.len(), "one output per target");
    #[cfg(target_arch = "x86_64")]
    {
        static LEVEL: std::sync::OnceLock<&'static str> = std::sync::OnceLock::new();
        match *LEVEL.get_or_init(simd_level) {
            // SAFETY: the features were detected at run time on this CPU.
            "avx512" => return unsafe { block_avx512(p, targets, &s, out) },
            "avx2" => return unsafe { block_avx2(p, targets, &s, out) },
            _ => {}
        }
    }
    block_generic(p, targets, &s, out)
}

/// Targets per parallel task.
const PAR_BLOCK: usize = 32;

/// Threaded accumulation: targets split over the rayon pool; bitwise equal to the serial sum.
pub(crate) fn par_over_targets<K: Kernel + ?Sized>(k: &K, targets: &[Vec3], s: Sources<'_>, out: &mut [Vec3]) {
    s.check();
    assert_eq!(targets.len(), out.len(), "one output per target");
    out.par_chunks_mut(PAR_BLOCK)
        .zip(targets.par_chunks(PAR_BLOCK))
        .for_each(|(o, t)| k.accumulate(t, s, o));
}

/// Accumulate with any kernel, serial or threaded.
pub fn accumulate_dyn<K: Kernel>(k: &K, targets: &[Vec3], s: Sources<'_>, out: &mut [Vec3], par: bool) {
    if par {
        k.accumulate_par(targets, s, out)
    } else {
        k.accumulate(targets, s, out)
    }
}
