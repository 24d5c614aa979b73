//! # lamina-kernels: Green's functions of Stokes flow
//!
//! Three 3x3 tensor kernels (viscosity 1, nondimensional), all symmetric
//! (`G(x) = G(-x) = G(x)^T`):
//!
//! * [`Oseen`]: the Stokeslet `G(x) = (I + x x^T / r^2) / (8 pi r)`.
//! * [`Regularized`]: the regularized Stokeslet of Yu & Graham (2021) / Hernandez-Ortiz et al.
//!   (2007) with blob `delta_k(r) = k^3 / pi^1.5 exp(-k^2 r^2) (5/2 - k^2 r^2)`:
//!   `G_k(x) = erf(k r) / (8 pi r) (I + x x^T / r^2) + k exp(-k^2 r^2) / (4 pi^1.5) (I - x x^T / r^2)`,
//!   finite at `r = 0`: `G_k(0) = k / (2 pi^1.5) I`.
//! * [`Brinkman`]: the Brinkmanlet with screening parameter `alpha` (paper, Sec. 3.3):
//!   `B(x) = 2 / (8 pi alpha^2 r^3) [2 (1 - (1 + R) e^-R) x x^T / r^2 + ((1 + R + R^2) e^-R - 1)(I - x x^T / r^2)]`,
//!   `R = alpha r`. It is singular at `r = 0`; its self term is the regularized Stokeslet's
//!   `k / (2 pi^1.5) I` with a caller-chosen `kappa` (see [`Brinkman`]).
//!
//! The [`Kernel`] trait is what an FMM needs to drive any of them: the tensor for one
//! displacement, accumulation of velocities from sources carrying forces into a caller-owned
//! buffer (serial and threaded), the kernel's scaling (homogeneous or with a length scale), and
//! the radius beyond which it equals a plain far-field kernel to a given tolerance.
//!
//! ## Direct sums
//! Sources are passed as a structure of arrays ([`Sources`]), so the inner loop over sources
//! vectorizes. The loop runs over fixed-size chunks of sources: pairs that need the special
//! (series / erf) form are masked out of the vectorized far formula and handled in a scalar
//! pass over the few chunks that contain one. Threaded sums split the *targets* across
//! threads; each target's sum runs over all sources in the same fixed order, so results are
//! bitwise identical for every thread count. For targets = sources, [`accumulate_symmetric`]
//! evaluates each pair once for both of its points (block pairs through the two-way loop of
//! [`Kernel::accumulate_mutual`], scheduled in round-robin rounds that write disjoint blocks:
//! thread-count independent too).
//!
//! The vectorized loops are compiled several times (baseline x86-64, AVX2+FMA, AVX-512) and the
//! best version is chosen at run time from the CPU's features; no `target-cpu=native` needed.

mod brinkman;
mod direct;
mod oseen;
mod regularized;
pub mod series;

pub use brinkman::Brinkman;
#[cfg(feature = "bench-variants")]
pub use direct::mutual_variant;
pub use direct::{
    accumulate_dyn, accumulate_symmetric, accumulate_symmetric_blocked, fast_inv_sqrt, inv_sqrt_fast_lanes,
    morton_order, set_code_paths, simd_level as direct_simd_level, CodePaths, Sources, SourcesBuf, SYM_BLOCK,
    SYM_MIN_POINTS,
};
pub use oseen::Oseen;
pub use regularized::Regularized;

/// A point or vector in 3-D.
pub type Vec3 = [f64; 3];
/// A 3x3 matrix, row-major (`m[row][col]`).
pub type Mat3 = [[f64; 3]; 3];

/// `1 / (8 pi)`.
pub const INV_8PI: f64 = 1.0 / (8.0 * std::f64::consts::PI);

/// How a kernel behaves under a change of length scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scaling {
    /// `G(s x) = s^degree G(x)` for every `s > 0` (the Oseen tensor: degree -1). One set of FMM
    /// operators serves every octree level, scaled by `2^(-level * degree)`.
    Homogeneous { degree: i32 },
    /// The kernel carries a length scale (`1/kappa` or `1/alpha`): FMM operators are per level.
    LengthScale { length: f64 },
}

/// A 3x3 tensor kernel of Stokes type: `u(x_t) += G(x_t - x_s) f_s`.
///
/// Implementations must be symmetric (`G(x) = G(-x) = G(x)^T`) and smooth away from the origin;
/// `tensor([0,0,0])` returns the self mobility (zero for a singular kernel whose self term is
/// skipped, such as [`Oseen`]).
pub trait Kernel: Send + Sync + Clone + std::fmt::Debug + 'static {
    /// The kernel that this one equals beyond [`Kernel::far_field_radius`]; used by the FMM for
    /// the far field. For [`Regularized`] it is [`Oseen`]; for the others, the kernel itself.
    type Far: Kernel;

    /// A short name (`"oseen"`, `"regularized"`, `"brinkman"`).
    fn name(&self) -> &'static str;

    /// The kernel's parameters by value (unused slots 0): with [`Kernel::name`] they identify
    /// the kernel, e.g. as the key of cached FMM operators. Oseen: `[0, 0]`; regularized:
    /// `[kappa, 0]`; Brinkman: `[alpha, self_kappa]`.
    fn parameters(&self) -> [f64; 2];

    /// The tensor `G(d)` for displacement `d = x_target - x_source`.
    fn tensor(&self, d: Vec3) -> Mat3;

    /// The self mobility `G(0)` (a multiple of the identity), or 0 where the kernel skips it.
    fn self_mobility(&self) -> f64;

    /// Homogeneous (and of which degree) or carrying a length scale.
    fn scaling(&self) -> Scaling;

    /// The far-field kernel (see [`Kernel::Far`]).
    fn far_kernel(&self) -> Self::Far;

    /// The radius beyond which `|G(x) - G_far(x)| <= rtol * |G_far(x)|` for every direction
    /// (0 when the kernel is its own far field).
    fn far_field_radius(&self, rtol: f64) -> f64;

    /// `out[t] += sum_s G(targets[t] - src_s) f_s`, serial, sources in their given order.
    fn accumulate(&self, targets: &[Vec3], src: Sources<'_>, out: &mut [Vec3]);

    /// Mutual sums between two disjoint point sets `a` and `b` (positions and forces):
    /// `out_a[i] += sum_j G(a_i - b_j) f_b[j]`, `out_b[j] += sum_i G(b_j - a_i) f_a[i]`.
    /// Equal to two [`Kernel::accumulate`] calls to round-off, and deterministic (a fixed
    /// summation order). The kernels of this crate evaluate each pair once for both outputs, in
    /// blocks of `b` that stay in L1 (1.3x to 1.6x the pairs per second of two one-way calls,
    /// `validation/fmm/p2p_two_way.csv`). The default makes two calls.
    fn accumulate_mutual(&self, a: Sources<'_>, b: Sources<'_>, out_a: &mut [Vec3], out_b: &mut [Vec3]) {
        let pa: Vec<Vec3> = (0..a.len()).map(|i| [a.x[i], a.y[i], a.z[i]]).collect();
        let pb: Vec<Vec3> = (0..b.len()).map(|j| [b.x[j], b.y[j], b.z[j]]).collect();
        self.accumulate(&pa, b, out_a);
        self.accumulate(&pb, a, out_b);
    }

    /// As [`Kernel::accumulate`], with targets split across the current rayon pool. Bitwise
    /// identical to the serial result for every thread count.
    fn accumulate_par(&self, targets: &[Vec3], src: Sources<'_>, out: &mut [Vec3]) {
        direct::par_over_targets(self, targets, src, out)
    }
}

/// Which kernel, with its parameters: a plain value that scenes, the CLI and tests pass around.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KernelSpec {
    Oseen,
    Regularized { kappa: f64 },
    Brinkman { alpha: f64, self_kappa: f64 },
}

/// Six significant digits in the shortest form (`21.842`, `4.3684e-5`): kernel parameters as
/// users read them in messages and manifests (the exact values are in the resolved scene).
fn short(v: f64) -> String {
    match format!("{v:.5e}").parse::<f64>() {
        Ok(r) => format!("{r}"),
        Err(_) => format!("{v}"),
    }
}

/// `oseen`, `regularized (kappa = 21.842)`, `brinkman (alpha = 1, self kappa = 21.842)`: the
/// scene's kernel names with their parameters, for messages and the manifest's `kernel` field.
impl std::fmt::Display for KernelSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            KernelSpec::Oseen => write!(f, "oseen"),
            KernelSpec::Regularized { kappa } => write!(f, "regularized (kappa = {})", short(kappa)),
            KernelSpec::Brinkman { alpha, self_kappa } => {
                write!(f, "brinkman (alpha = {}, self kappa = {})", short(alpha), short(self_kappa))
            }
        }
    }
}

/// A kernel parameter that is not finite and positive ([`KernelSpec::validate`]).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("kernel parameter {name} must be finite and > 0, got {value}")]
pub struct KernelParamError {
    /// The parameter, as the scene names it.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

impl KernelSpec {
    /// Check the parameters: finite and positive.
    pub fn validate(&self) -> Result<(), KernelParamError> {
        let bad = |name: &'static str, value: f64| {
            if !(value.is_finite() && value > 0.0) {
                Err(KernelParamError { name, value })
            } else {
                Ok(())
            }
        };
        match *self {
            KernelSpec::Oseen => Ok(()),
            KernelSpec::Regularized { kappa } => bad("kappa", kappa),
            KernelSpec::Brinkman { alpha, self_kappa } => {
                bad("alpha", alpha)?;
                bad("self_kappa (kappa of the self term)", self_kappa)
            }
        }
    }

    /// Evaluate `out[t] += sum_s G(targets[t] - s) f_s` with this kernel (threaded when `par`).
    pub fn accumulate(&self, targets: &[Vec3], src: Sources<'_>, out: &mut [Vec3], par: bool) {
        match *self {
            KernelSpec::Oseen => accumulate_dyn(&Oseen, targets, src, out, par),
            KernelSpec::Regularized { kappa } => accumulate_dyn(&Regularized::new(kappa), targets, src, out, par),
            KernelSpec::Brinkman { alpha, self_kappa } => {
                accumulate_dyn(&Brinkman::new(alpha, self_kappa), targets, src, out, par)
            }
        }
    }

    /// The symmetric direct sum for targets = sources, `out[i] += sum_j G(points[i] - points[j]) f_j`
    /// (`points[i]` the position of source `i`, self terms included), each pair evaluated once
    /// for both of its outputs; threaded when `par`, bitwise identical for every thread count.
    /// See [`accumulate_symmetric`] for the scheme and its measured speed.
    pub fn accumulate_symmetric(&self, points: &[Vec3], src: Sources<'_>, out: &mut [Vec3], par: bool) {
        match *self {
            KernelSpec::Oseen => accumulate_symmetric(&Oseen, points, src, out, par),
            KernelSpec::Regularized { kappa } => accumulate_symmetric(&Regularized::new(kappa), points, src, out, par),
            KernelSpec::Brinkman { alpha, self_kappa } => {
                accumulate_symmetric(&Brinkman::new(alpha, self_kappa), points, src, out, par)
            }
        }
    }

    /// [`KernelSpec::accumulate_symmetric`] with block size `block` and no size threshold.
    #[doc(hidden)]
    pub fn accumulate_symmetric_blocked(
        &self,
        points: &[Vec3],
        src: Sources<'_>,
        out: &mut [Vec3],
        par: bool,
        block: usize,
    ) {
        match *self {
            KernelSpec::Oseen => accumulate_symmetric_blocked(&Oseen, points, src, out, par, block),
            KernelSpec::Regularized { kappa } => {
                accumulate_symmetric_blocked(&Regularized::new(kappa), points, src, out, par, block)
            }
            KernelSpec::Brinkman { alpha, self_kappa } => {
                accumulate_symmetric_blocked(&Brinkman::new(alpha, self_kappa), points, src, out, par, block)
            }
        }
    }

    /// The tensor for one displacement.
    pub fn tensor(&self, d: Vec3) -> Mat3 {
        match *self {
            KernelSpec::Oseen => Oseen.tensor(d),
            KernelSpec::Regularized { kappa } => Regularized::new(kappa).tensor(d),
            KernelSpec::Brinkman { alpha, self_kappa } => Brinkman::new(alpha, self_kappa).tensor(d),
        }
    }
}

/// `a * I + b * d d^T`, the form every kernel here takes.
#[inline(always)]
pub(crate) fn iso_plus_dyad(a: f64, b: f64, d: Vec3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        // b = 0 (a dyad that underflowed, e.g. a Brinkman pair beyond r ~ 1e62) must not meet
        // an overflowing d_i d_j (r beyond ~1e154): 0 * inf would be NaN.
        if b != 0.0 {
            for j in 0..3 {
                m[i][j] = b * (d[i] * d[j]);
            }
        }
        m[i][i] += a;
    }
    m
}
