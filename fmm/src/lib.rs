//! # lamina-fmm: a kernel-independent octree FMM for 3x3 Stokes-type kernels
//!
//! After Ying, Biros & Zorin, *A kernel-independent adaptive fast multipole algorithm in two and
//! three dimensions*, J. Comput. Phys. 196 (2004). Far fields are represented by equivalent
//! densities on cube surfaces, fitted by kernel evaluations only, so the same code serves every
//! kernel of `lamina-kernels`:
//!
//! * [`KernelSpec::Oseen`]: homogeneous of degree -1, one operator set scaled per level;
//! * [`KernelSpec::Regularized`]: the regularized near field (U list) is summed directly with the
//!   regularized kernel, self term included; the far field uses the Oseen tensor. The tree never
//!   creates a box narrower than `far_field_radius(tol / 10)` (where `G_k` equals the Oseen tensor
//!   to `tol / 10`), and every far-field pair is separated by at least one width of the smaller
//!   box, so no pair closer than that radius is left to the far field;
//! * [`KernelSpec::Brinkman`]: not scale-invariant, so its check-to-equivalent operators and M2L
//!   tables are built per box size (levels 2 and deeper only); M2M and L2L run by kernel
//!   evaluation instead of stored kernel matrices (see `engine::stored_translations`); no
//!   interaction is skipped.
//!
//! ```no_run
//! use lamina_fmm::{Fmm, FmmOptions};
//! use lamina_kernels::KernelSpec;
//! let pts = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
//! let f = vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
//! let mut u = vec![[0.0; 3]; 2];
//! let mut fmm = Fmm::new(KernelSpec::Oseen, FmmOptions { tol: 1e-6, ..Default::default() }).unwrap();
//! let stats = fmm.evaluate(&pts, &f, &mut u).unwrap();
//! ```
//!
//! Accuracy: the requested relative tolerance picks the surface order `p` (points per cube edge)
//! and the leaf size from [`calibration`], a table measured against the direct sum (see
//! `validation/fmm/`).

pub mod cache;
pub mod engine;
pub mod fftm2l;
pub mod ops;
pub mod setup;
pub mod tree;

pub use cache::DiskCache;
use engine::Engine;
use lamina_kernels::{Brinkman, Kernel, KernelSpec, Oseen, Regularized, Vec3};
pub use ops::SetupStats;
pub use tree::{Tree, TreeParams};

/// Errors of the FMM.
#[derive(Debug, thiserror::Error)]
pub enum FmmError {
    #[error("fmm: {0} sources but {1} forces")]
    Length(usize, usize),
    #[error("fmm: {0} targets but an output of length {1}")]
    OutLength(usize, usize),
    #[error("fmm: non-finite value in {what} at index {index}")]
    NonFinite { what: &'static str, index: usize },
    #[error("fmm: tolerance must be in (0, 0.1], got {0}")]
    Tolerance(f64),
    /// A tolerance below [`MIN_TOL`] without an explicit [`FmmOptions::order`].
    #[error(
        "fmm: tolerance {0:e} is below the calibrated floor 1e-10: use the direct sum, or a tolerance of at least \
         1e-10 (library callers may set FmmOptions::order, whose accuracy is then not calibrated)"
    )]
    TooTight(f64),
    #[error("fmm: {0}")]
    Options(String),
    /// A kernel parameter out of range (the cause in the message, not a `source`).
    #[error("fmm: {0}")]
    Kernel(lamina_kernels::KernelParamError),
    /// Operators could not be built (e.g. an SVD that fails for a box far beyond the kernel's
    /// length scale).
    #[error("fmm: {0}")]
    Operators(String),
    /// A frozen tree ([`Fmm::set_frozen`]) cannot serve these points.
    #[error("fmm: frozen tree: {0}")]
    Frozen(String),
    /// [`precompute`] could not fill the operator cache.
    #[error("fmm: operator cache: {0}")]
    Cache(String),
}

/// The one check of a requested FMM tolerance (the CLI and scenes use it too): finite and in
/// `(0, 0.1]`. Whether the calibration reaches it ([`MIN_TOL`]) is checked by [`Fmm::new`].
pub fn validate_tolerance(tol: f64) -> Result<(), FmmError> {
    if tol.is_finite() && tol > 0.0 && tol <= 0.1 {
        Ok(())
    } else {
        Err(FmmError::Tolerance(tol))
    }
}

/// FMM options: a relative tolerance, optional overrides of what the calibration picks, and
/// where to keep operators on disk.
#[derive(Clone, Debug)]
pub struct FmmOptions {
    /// Requested relative L2 error of the velocities against the direct sum (1e-3 to 1e-10 are
    /// calibrated).
    pub tol: f64,
    /// Override the surface order (points per cube edge, 2 to 16).
    pub order: Option<usize>,
    /// Override the leaf size (points per leaf before a split).
    pub leaf_size: Option<usize>,
    /// Deepest tree level (at most 21).
    pub max_depth: u32,
    /// An on-disk operator cache ([`cache`]); `None`: operators live in this process only.
    pub disk_cache: Option<DiskCache>,
}

impl Default for FmmOptions {
    fn default() -> Self {
        FmmOptions { tol: 1e-6, order: None, leaf_size: None, max_depth: 21, disk_cache: None }
    }
}

/// What one evaluation did and how long each pass took (seconds).
#[derive(Clone, Debug, Default)]
pub struct Stats {
    pub n_sources: usize,
    pub n_targets: usize,
    pub order: usize,
    pub leaf_size: usize,
    pub levels: usize,
    pub boxes: usize,
    pub leaves: usize,
    pub m2l_pairs: usize,
    pub p2p_pairs: usize,
    pub tree_reused: bool,
    pub t_setup: f64,
    pub t_up: f64,
    pub t_down: f64,
    pub t_leaf: f64,
    pub t_total: f64,
    /// Where the operators of a new tree came from and what they cost (part of `t_setup`;
    /// all zero when the tree was reused).
    pub ops: SetupStats,
    /// Where the passes' time went, phase by phase.
    pub phases: Phases,
}

/// The passes' time by phase (seconds). The upward and downward ones are the wall time of each
/// level-wide parallel step, summed over levels (so `p2m + m2m + up_c2e` is about `t_up`, and
/// the downward ones about `t_down`); the leaf pass's two are thread time summed over leaves
/// (about `threads x t_leaf` together).
#[derive(Clone, Debug, Default)]
pub struct Phases {
    /// P2M: sources on the leaves' upward check surfaces (and M2M by kernel evaluation, for a
    /// kernel with a length scale).
    pub p2m: f64,
    /// M2M through the stored kernel matrix (blocked products).
    pub m2m: f64,
    /// Upward check-to-equivalent products.
    pub up_c2e: f64,
    /// Forward FFTs of the upward equivalent densities (for the M2L).
    pub fft_fwd: f64,
    /// P2L (X list) kernel evaluations (and L2L by kernel evaluation).
    pub p2l: f64,
    /// M2L Hadamard products.
    pub m2l: f64,
    /// Inverse FFTs of the M2L sums onto the downward check surfaces.
    pub fft_inv: f64,
    /// L2L through the stored kernel matrix (blocked products).
    pub l2l: f64,
    /// Downward check-to-equivalent products.
    pub down_c2e: f64,
    /// L2P and M2P (W list) kernel evaluations at the leaves' targets, thread seconds.
    pub leaf_far: f64,
    /// P2P (U list), thread seconds.
    pub p2p: f64,
}

impl Phases {
    /// Add another evaluation's phases.
    pub fn add(&mut self, o: &Phases) {
        self.p2m += o.p2m;
        self.m2m += o.m2m;
        self.up_c2e += o.up_c2e;
        self.fft_fwd += o.fft_fwd;
        self.p2l += o.p2l;
        self.m2l += o.m2l;
        self.fft_inv += o.fft_inv;
        self.l2l += o.l2l;
        self.down_c2e += o.down_c2e;
        self.leaf_far += o.leaf_far;
        self.p2p += o.p2p;
    }
}

/// One row of the calibration table: tolerances down to `tol` use order `p` and `leaf_size`.
#[derive(Clone, Copy, Debug)]
pub struct Calibration {
    pub tol: f64,
    pub p: usize,
    pub leaf_size: usize,
}

/// The calibrated table (`validation/fmm/calibration.csv`, made by `lamina bench fmm --calibrate`):
/// for each tolerance the smallest order whose worst measured relative L2 error over every point
/// set and kernel tried (disc, the paper's meshes, a 60-ring disc mesh, stretched, wrinkled and
/// folded sheets, clustered points, two sheets far apart, a 3-D cloud; Oseen and regularized;
/// leaf size 48, so trees are deep) stayed below the tolerance. Worst errors measured: p 6:
/// 7.3e-5, p 7: 4.8e-6, p 8: 1.0e-6 (too close to 1e-6), p 9: 1.3e-7, p 10: 4.2e-8, p 11: 4.8e-9,
/// p 12: 1.3e-9, p 13: 1.5e-10, p 14: 5.1e-11; the worst set is always the structured 60-ring
/// mesh. Leaf sizes: the fastest measured for 1e5 disc points (`validation/fmm/leaf_scan.csv`).
pub const CALIBRATION: &[Calibration] = &[
    Calibration { tol: 1e-3, p: 6, leaf_size: LEAF_P6 },
    Calibration { tol: 1e-4, p: 7, leaf_size: LEAF_P7 },
    Calibration { tol: 1e-5, p: 7, leaf_size: LEAF_P7 },
    Calibration { tol: 1e-6, p: 9, leaf_size: LEAF_P9 },
    Calibration { tol: 1e-7, p: 10, leaf_size: LEAF_P10 },
    Calibration { tol: 1e-8, p: 11, leaf_size: LEAF_P11 },
    Calibration { tol: 2e-9, p: 12, leaf_size: LEAF_P12 },
    Calibration { tol: 1e-9, p: 13, leaf_size: LEAF_P13 },
    Calibration { tol: MIN_TOL, p: 14, leaf_size: LEAF_P14 },
];

/// Leaf sizes (sources + targets per leaf before a split, so about half as many points when they
/// coincide), the fastest of 256..8192 for 1e5 unit-disc points on the 2-core development machine
/// (`validation/fmm/leaf_scan.csv`, `LEAVES=... cargo run --release -p lamina-fmm --example quick
/// 100000 P`). 2048 puts about 460 points in a leaf at 1e5 and 310 at 1e6 (a sheet's boxes hold 4x
/// fewer points per level); at p 6 the far field is cheap enough for 4x smaller leaves.
const LEAF_P6: usize = 512;
const LEAF_P7: usize = 2048;
const LEAF_P9: usize = 2048;
const LEAF_P10: usize = 2048;
const LEAF_P11: usize = 2048;
const LEAF_P12: usize = 2048;
const LEAF_P13: usize = 2048;
const LEAF_P14: usize = 2048;

/// The tightest tolerance the calibration supports (the issue's range ends here; p 14 measured
/// 5.1e-11 at worst). Tighter requests are refused rather than silently missed.
pub const MIN_TOL: f64 = 1e-10;

/// The calibration row for a tolerance (the first row with `row.tol <= tol`, the last for
/// tighter tolerances).
pub fn calibration(tol: f64) -> Calibration {
    *CALIBRATION.iter().find(|c| c.tol <= tol * (1.0 + 1e-9)).unwrap_or(CALIBRATION.last().unwrap())
}

enum Inner {
    Oseen(Engine<Oseen>),
    Regularized(Engine<Regularized>),
    Brinkman(Engine<Brinkman>),
}

/// The FMM for one kernel and tolerance. Keeps its tree between evaluations while every point
/// stays inside its leaf box; operators are cached process-wide.
pub struct Fmm {
    spec: KernelSpec,
    opts: FmmOptions,
    inner: Inner,
}

impl std::fmt::Debug for Fmm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fmm({:?}, tol {:e}, p {}, leaf {})", self.spec, self.opts.tol, self.order(), self.leaf_size())
    }
}

fn check_finite(what: &'static str, a: &[Vec3]) -> Result<(), FmmError> {
    match a.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        Some(index) => Err(FmmError::NonFinite { what, index }),
        None => Ok(()),
    }
}

impl Fmm {
    pub fn new(kernel: KernelSpec, opts: FmmOptions) -> Result<Fmm, FmmError> {
        kernel.validate().map_err(FmmError::Kernel)?;
        validate_tolerance(opts.tol)?;
        if opts.tol < MIN_TOL * (1.0 - 1e-12) && opts.order.is_none() {
            return Err(FmmError::TooTight(opts.tol));
        }
        let cal = calibration(opts.tol);
        let p = opts.order.unwrap_or(cal.p);
        if !(2..=16).contains(&p) {
            return Err(FmmError::Options(format!("order must be in 2..=16, got {p}")));
        }
        let leaf_size = opts.leaf_size.unwrap_or(cal.leaf_size);
        if leaf_size == 0 {
            return Err(FmmError::Options("leaf size must be at least 1".into()));
        }
        let mut params =
            TreeParams { leaf_size, max_depth: opts.max_depth.min(tree::KEY_LEVELS), min_width: 0.0, pow2_side: false };
        let disk = opts.disk_cache.clone();
        let inner = match kernel {
            KernelSpec::Oseen => Inner::Oseen(Engine::new(Oseen, p, params, disk)),
            KernelSpec::Regularized { kappa } => {
                let k = Regularized::new(kappa);
                params.min_width = k.far_field_radius(0.1 * opts.tol);
                Inner::Regularized(Engine::new(k, p, params, disk))
            }
            KernelSpec::Brinkman { alpha, self_kappa } => {
                params.pow2_side = true;
                Inner::Brinkman(Engine::new(Brinkman::new(alpha, self_kappa), p, params, disk))
            }
        };
        Ok(Fmm { spec: kernel, opts, inner })
    }

    pub fn kernel(&self) -> KernelSpec {
        self.spec
    }
    pub fn options(&self) -> &FmmOptions {
        &self.opts
    }
    pub fn order(&self) -> usize {
        match &self.inner {
            Inner::Oseen(e) => e.p,
            Inner::Regularized(e) => e.p,
            Inner::Brinkman(e) => e.p,
        }
    }
    pub fn leaf_size(&self) -> usize {
        self.params().leaf_size
    }
    pub fn params(&self) -> TreeParams {
        match &self.inner {
            Inner::Oseen(e) => e.params,
            Inner::Regularized(e) => e.params,
            Inner::Brinkman(e) => e.params,
        }
    }
    /// The current tree, if one was built.
    pub fn tree(&self) -> Option<&Tree> {
        match &self.inner {
            Inner::Oseen(e) => e.tree(),
            Inner::Regularized(e) => e.tree(),
            Inner::Brinkman(e) => e.tree(),
        }
    }
    /// Forget the tree: the next evaluation builds a fresh one.
    pub fn reset(&mut self) {
        match &mut self.inner {
            Inner::Oseen(e) => e.reset(),
            Inner::Regularized(e) => e.reset(),
            Inner::Brinkman(e) => e.reset(),
        }
    }

    /// Freeze (or unfreeze) the tree, for finite differences: while frozen, evaluations keep the
    /// tree, leaf assignment and operators of the last one even when the points moved (by at
    /// most [`engine::FROZEN_SLACK`] leaf half-widths outside their leaves; beyond that, or for
    /// another point count, [`FmmError::Frozen`]). The first evaluation after freezing builds a
    /// tree if there is none.
    pub fn set_frozen(&mut self, frozen: bool) {
        match &mut self.inner {
            Inner::Oseen(e) => e.set_frozen(frozen),
            Inner::Regularized(e) => e.set_frozen(frozen),
            Inner::Brinkman(e) => e.set_frozen(frozen),
        }
    }

    /// Sources = targets: evaluate each near-field (P2P) pair once for both of its points
    /// (`true`, the default) or by one-way sums per leaf (`false`: the reference that the two-way
    /// pass is measured and tested against). Either is deterministic and independent of the
    /// thread count; they agree to round-off.
    pub fn set_p2p_two_way(&mut self, on: bool) {
        match &mut self.inner {
            Inner::Oseen(e) => e.set_p2p_two_way(on),
            Inner::Regularized(e) => e.set_p2p_two_way(on),
            Inner::Brinkman(e) => e.set_p2p_two_way(on),
        }
    }

    /// Several force vectors on the same points (targets = sources): `outs[k][i] = sum_j
    /// G(points[i] - points[j]) forces[k][j]`. The tree, shifted coordinates and operators are
    /// set up once; each result is bitwise what [`Fmm::evaluate`] gives for that force vector.
    /// The statistics sum the passes over the force vectors.
    pub fn evaluate_many(
        &mut self,
        points: &[Vec3],
        forces: &[&[Vec3]],
        outs: &mut [&mut [Vec3]],
    ) -> Result<Stats, FmmError> {
        if forces.len() != outs.len() {
            return Err(FmmError::Options(format!("{} force vectors but {} outputs", forces.len(), outs.len())));
        }
        for (f, o) in forces.iter().zip(outs.iter()) {
            if f.len() != points.len() {
                return Err(FmmError::Length(points.len(), f.len()));
            }
            if o.len() != points.len() {
                return Err(FmmError::OutLength(points.len(), o.len()));
            }
        }
        check_finite("sources", points)?;
        for f in forces {
            check_finite("forces", f)?;
        }
        if points.is_empty() || forces.is_empty() {
            return Ok(Stats::default());
        }
        match &mut self.inner {
            Inner::Oseen(e) => e.evaluate_many(points, forces, points, outs),
            Inner::Regularized(e) => e.evaluate_many(points, forces, points, outs),
            Inner::Brinkman(e) => e.evaluate_many(points, forces, points, outs),
        }
    }

    /// `out[i] = sum_j G(points[i] - points[j]) forces[j]` (self term as the kernel defines it;
    /// `out` is overwritten).
    pub fn evaluate(&mut self, points: &[Vec3], forces: &[Vec3], out: &mut [Vec3]) -> Result<Stats, FmmError> {
        self.run(points, forces, None, out)
    }

    /// `out[t] = sum_s G(targets[t] - sources[s]) forces[s]` for separate targets.
    pub fn evaluate_targets(
        &mut self,
        sources: &[Vec3],
        forces: &[Vec3],
        targets: &[Vec3],
        out: &mut [Vec3],
    ) -> Result<Stats, FmmError> {
        self.run(sources, forces, Some(targets), out)
    }

    fn run(
        &mut self,
        sources: &[Vec3],
        forces: &[Vec3],
        targets: Option<&[Vec3]>,
        out: &mut [Vec3],
    ) -> Result<Stats, FmmError> {
        if sources.len() != forces.len() {
            return Err(FmmError::Length(sources.len(), forces.len()));
        }
        let tg = targets.unwrap_or(sources);
        if tg.len() != out.len() {
            return Err(FmmError::OutLength(tg.len(), out.len()));
        }
        check_finite("sources", sources)?;
        check_finite("forces", forces)?;
        if targets.is_some() {
            check_finite("targets", tg)?;
        }
        if tg.is_empty() {
            return Ok(Stats::default());
        }
        if sources.is_empty() {
            out.iter_mut().for_each(|o| *o = [0.0; 3]);
            return Ok(Stats { n_targets: tg.len(), ..Default::default() });
        }
        match &mut self.inner {
            Inner::Oseen(e) => e.evaluate(sources, forces, tg, out),
            Inner::Regularized(e) => e.evaluate(sources, forces, tg, out),
            Inner::Brinkman(e) => e.evaluate(sources, forces, tg, out),
        }
    }
}

/// Whether `disk` holds every operator set a kernel needs at an order (checked by header, not
/// checksum): for a homogeneous far kernel (Oseen, regularized) the unit box's two sets (check-to-equivalent and M2L; the translations are kernel matrices, never stored); a
/// kernel with a length scale (Brinkman) needs sets per box size, which depend on the points, so
/// it reports `false`. For the cost model of a one-shot evaluation.
pub fn operators_on_disk(kernel: KernelSpec, p: usize, disk: &DiskCache) -> bool {
    fn homog<K: Kernel>(k: &K, p: usize, disk: &DiskCache) -> bool {
        use cache::OpKind::*;
        matches!(k.scaling(), lamina_kernels::Scaling::Homogeneous { .. })
            && [C2E, M2L].iter().all(|&kind| disk.contains(&ops::disk_key(kind, k, p, 1.0)))
    }
    match kernel {
        KernelSpec::Oseen | KernelSpec::Regularized { .. } => homog(&Oseen, p, disk),
        KernelSpec::Brinkman { .. } => false,
    }
}

/// Fill `disk` with the operator sets of a kernel at an order (for a homogeneous far kernel:
/// the unit box's check-to-equivalent operators and M2L spectra, whatever `extent`; for
/// Brinkman, the sets of the box sizes a tree over `extent` (the side of the points' bounding
/// cube) meets). Returns where the sets came from.
///
/// Errors ([`FmmError::Cache`]) when a set could not be written to `disk` (a folder that cannot
/// be created or written, a full disk), and ([`FmmError::Options`]) when `extent` is not finite
/// and positive or gives a tree with no level that needs operators (an extent so small that the
/// tree takes the points for coincident, below about 1e-300).
pub fn precompute(kernel: KernelSpec, p: usize, disk: &DiskCache, extent: f64) -> Result<SetupStats, FmmError> {
    if !(extent.is_finite() && extent > 0.0) {
        return Err(FmmError::Options(format!("precompute: extent must be finite and > 0, got {extent:e}")));
    }
    // the regularized kernel's far field is the Oseen tensor's: the same sets, and a homogeneous
    // kernel's sets are the unit box's whatever the extent
    let (kernel, extent) = match kernel {
        KernelSpec::Regularized { .. } | KernelSpec::Oseen => (KernelSpec::Oseen, 2.0),
        k => (k, extent),
    };
    let opts = FmmOptions {
        tol: 1e-3,
        order: Some(p),
        leaf_size: Some(1),
        disk_cache: Some(disk.clone()),
        ..Default::default()
    };
    let mut fmm = Fmm::new(kernel, opts)?;
    // a small regular cloud spanning `extent`, leaf size 1 so that the tree has several levels
    // (and, for Brinkman, every box size down to the cloud's spacing / 4)
    let m = 6;
    let pts: Vec<Vec3> = (0..m * m * m)
        .map(|i| {
            let (a, b, c) = (i / (m * m), (i / m) % m, i % m);
            [a, b, c].map(|v| extent * (v as f64 + 0.5) / m as f64 - 0.5 * extent)
        })
        .collect();
    let f = vec![[1.0, 0.0, 0.0]; pts.len()];
    let mut out = vec![[0.0; 3]; pts.len()];
    let st = fmm.evaluate(&pts, &f, &mut out)?;
    if st.levels < 3 {
        return Err(FmmError::Options(format!(
            "precompute: points spanning an extent of {extent:e} give a tree of {} level(s), none of which needs \
             operators (the tree takes points closer than about 1e-300 for coincident); give the extent the points \
             will span",
            st.levels
        )));
    }
    if st.ops.store_failures > 0 {
        let why = st.ops.notes.iter().find(|n| n.contains("could not be stored")).cloned().unwrap_or_default();
        return Err(FmmError::Cache(format!("could not store operator sets in {}: {why}", disk.dir().display())));
    }
    Ok(st.ops)
}

/// Relative L2 and max errors of `a` against the reference `b`: `(|a - b|_2 / |b|_2,
/// max_i |a_i - b_i| / max_i |b_i|)`.
pub fn rel_errors(a: &[Vec3], b: &[Vec3]) -> (f64, f64) {
    let (mut num, mut den, mut mx, mut mb) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        let d2 = (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f64>();
        let b2 = (0..3).map(|k| y[k] * y[k]).sum::<f64>();
        num += d2;
        den += b2;
        mx = mx.max(d2.sqrt());
        mb = mb.max(b2.sqrt());
    }
    (if den > 0.0 { (num / den).sqrt() } else { num.sqrt() }, if mb > 0.0 { mx / mb } else { mx })
}
