//! The hydrodynamic mobility operator `u_i = sum_j G(x_i - x_j) F_j` (self term `j = i`
//! included where the kernel has one), matrix-free and swappable: a direct O(N^2) sum or the
//! FMM, behind one trait.

use lamina_kernels::{KernelSpec, SourcesBuf, Vec3};

/// Errors of a mobility evaluation.
#[derive(Debug, thiserror::Error)]
pub enum MobilityError {
    #[error("mobility: {0} positions but {1} forces")]
    Length(usize, usize),
    #[error("mobility: non-finite value in {what} at node {index}")]
    NonFinite { what: &'static str, index: usize },
    #[error("mobility backend: {0}")]
    Backend(String),
    /// A kernel parameter out of range (the cause in the message, not a `source`).
    #[error("mobility backend: {0}")]
    Kernel(lamina_kernels::KernelParamError),
    /// The FMM failed; its error is the source (so it is printed once, as the cause).
    #[error("FMM evaluation failed")]
    Fmm(#[source] lamina_fmm::FmmError),
}

impl From<lamina_fmm::FmmError> for MobilityError {
    fn from(e: lamina_fmm::FmmError) -> Self {
        MobilityError::Fmm(e)
    }
}

/// A matrix-free mobility operator. `Sync` so that a `&System` can be shared by work that runs
/// side by side (the preconditioner's coarse and local factorizations, `solve::precond`).
pub trait Mobility: Send + Sync {
    /// A short description (backend and kernel).
    fn describe(&self) -> String;
    /// `out[i] = sum_j G(x[i] - x[j]) f[j]` (overwrites `out`).
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError>;
    /// Several force vectors at the same positions: `outs[k] = M(x) fs[k]`. Each result is
    /// bitwise what [`Mobility::apply`] gives for that force vector. The default loops; the FMM
    /// shares its tree and operators.
    fn apply_many(&mut self, x: &[Vec3], fs: &[&[Vec3]], outs: &mut [&mut [Vec3]]) -> Result<(), MobilityError> {
        if fs.len() != outs.len() {
            return Err(MobilityError::Backend(format!("{} force vectors but {} outputs", fs.len(), outs.len())));
        }
        for (f, out) in fs.iter().zip(outs.iter_mut()) {
            self.apply(x, f, out)?;
        }
        Ok(())
    }
    /// Velocities at separate targets: `out[t] = sum_s G(targets[t] - x[s]) f[s]` (a target
    /// that coincides with a source gets the kernel's self term `G(0)`; none for Oseen).
    /// The default refuses (a backend that only knows its own nodes).
    fn apply_at(&mut self, x: &[Vec3], f: &[Vec3], targets: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        let _ = (x, f, targets, out);
        Err(MobilityError::Backend(format!("{} cannot evaluate at separate targets", self.describe())))
    }
    /// Freeze the operator for finite differences: while frozen, the FMM keeps its tree, leaf
    /// assignment and operators exactly (no rebuild) for positions that moved a little, so that
    /// `(M(x + eps v) F - M(x) F) / eps` is a smooth difference quotient; positions that moved
    /// too far (more than `lamina_fmm::engine::FROZEN_SLACK` leaf half-widths outside their
    /// leaves) give an error. No-op for the direct sum.
    fn set_frozen(&mut self, _frozen: bool) {}
    /// The kernel, where an application to `n` nodes is the exact direct sum (then the Jacobian's
    /// geometric term can be summed exactly too, `crate::solve::jacobian::geometric_direct`, at
    /// comparable O(N^2) cost); `None` for the FMM.
    fn direct_kernel(&self, _n: usize) -> Option<KernelSpec> {
        None
    }
    /// Statistics of the last FMM evaluation, where there is one (for the caller to report).
    fn fmm_stats(&self) -> Option<lamina_fmm::Stats> {
        None
    }
    /// The requested relative accuracy of an application to `n` nodes, where it is approximate
    /// (the FMM's `hydro.tol`); `None` for the exact direct sum. Solvers use it to floor their
    /// residual tolerances (`crate::solve::newton::residual_floor`).
    fn tolerance(&self, _n: usize) -> Option<f64> {
        None
    }
    /// The kernel this operator sums, exactly or approximately (`None` where the backend does not
    /// say). The preconditioner's near-field part ([`crate::solve::precond::LocalPart`]) evaluates
    /// it between neighbouring nodes.
    fn kernel(&self) -> Option<KernelSpec> {
        None
    }
}

/// The mobility bound to fixed positions: `M(x)` as one linear operator, applied to one or
/// several force vectors through `&self` (the Krylov solvers' and a Python binding's view).
///
/// Binding checks the positions once (finite; targets too, when given). The backend keeps what it
/// built for them between applications: the FMM its octree, leaf assignment and operators (the
/// positions do not move, so it never rebuilds), hence every application is the same linear map,
/// bit for bit, and `apply_many` shares the tree across the force vectors. With separate
/// `targets` it evaluates `sum_s G(t - x_s) f_s` there (`lamina eval --targets`).
///
/// ```
/// use lamina::model::mobility::{build_mobility, Backend, Bound};
/// use lamina::kernels::KernelSpec;
/// let mut m = build_mobility(KernelSpec::Regularized { kappa: 40.0 }, Backend::Direct, 1e-6).unwrap();
/// let x = vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]];
/// let op = Bound::new(m.as_mut(), &x).unwrap();
/// let (mut u, mut w) = (vec![[0.0; 3]; 2], vec![[0.0; 3]; 2]);
/// op.apply(&[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]], &mut u).unwrap();
/// op.apply(&[[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]], &mut w).unwrap();
/// assert_eq!(w[1][0], 2.0 * u[1][0]); // linear
/// ```
pub struct Bound<'a> {
    op: std::cell::RefCell<&'a mut dyn Mobility>,
    x: &'a [Vec3],
    targets: Option<&'a [Vec3]>,
}

impl<'a> Bound<'a> {
    /// Bind `op` to the positions `x` (targets = sources, self terms included).
    pub fn new(op: &'a mut dyn Mobility, x: &'a [Vec3]) -> Result<Bound<'a>, MobilityError> {
        finite("positions", x)?;
        Ok(Bound { op: std::cell::RefCell::new(op), x, targets: None })
    }
    /// Bind `op` to sources `x` and separate evaluation points `targets`.
    pub fn with_targets(
        op: &'a mut dyn Mobility,
        x: &'a [Vec3],
        targets: &'a [Vec3],
    ) -> Result<Bound<'a>, MobilityError> {
        finite("positions", x)?;
        finite("targets", targets)?;
        Ok(Bound { op: std::cell::RefCell::new(op), x, targets: Some(targets) })
    }
    /// Number of sources (the length of a force vector).
    pub fn n_sources(&self) -> usize {
        self.x.len()
    }
    /// Number of evaluation points (the length of an output).
    pub fn n_targets(&self) -> usize {
        self.targets.map_or(self.x.len(), |t| t.len())
    }
    /// `out = M f`.
    pub fn apply(&self, f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        let mut op = self.op.borrow_mut();
        match self.targets {
            None => op.apply(self.x, f, out),
            Some(t) => op.apply_at(self.x, f, t, out),
        }
    }
    /// `outs[k] = M fs[k]`; the FMM shares its tree and passes' geometry across them.
    pub fn apply_many(&self, fs: &[&[Vec3]], outs: &mut [&mut [Vec3]]) -> Result<(), MobilityError> {
        match self.targets {
            None => self.op.borrow_mut().apply_many(self.x, fs, outs),
            Some(_) => {
                if fs.len() != outs.len() {
                    return Err(MobilityError::Backend(format!(
                        "{} force vectors but {} outputs",
                        fs.len(),
                        outs.len()
                    )));
                }
                fs.iter().zip(outs.iter_mut()).try_for_each(|(f, o)| self.apply(f, o))
            }
        }
    }
    /// Statistics of the last FMM evaluation, where there is one.
    pub fn fmm_stats(&self) -> Option<lamina_fmm::Stats> {
        self.op.borrow().fmm_stats()
    }
    /// The backend's description.
    pub fn describe(&self) -> String {
        self.op.borrow().describe()
    }
}

fn finite(what: &'static str, a: &[Vec3]) -> Result<(), MobilityError> {
    match a.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        Some(index) => Err(MobilityError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Check lengths and finiteness of the inputs of a mobility evaluation.
pub fn check_inputs(x: &[Vec3], f: &[Vec3], out: &[Vec3]) -> Result<(), MobilityError> {
    if x.len() != f.len() || out.len() != x.len() {
        return Err(MobilityError::Length(x.len(), f.len()));
    }
    for (what, arr) in [("positions", x), ("forces", f)] {
        if let Some(i) = arr.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(MobilityError::NonFinite { what, index: i });
        }
    }
    Ok(())
}

/// Check the inputs of an evaluation at separate targets.
pub fn check_targets(x: &[Vec3], f: &[Vec3], targets: &[Vec3], out: &[Vec3]) -> Result<(), MobilityError> {
    if x.len() != f.len() {
        return Err(MobilityError::Length(x.len(), f.len()));
    }
    if out.len() != targets.len() {
        return Err(MobilityError::Backend(format!("{} targets but an output of length {}", targets.len(), out.len())));
    }
    for (what, arr) in [("positions", x), ("forces", f), ("targets", targets)] {
        if let Some(i) = arr.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(MobilityError::NonFinite { what, index: i });
        }
    }
    Ok(())
}

/// The direct sum, threaded (deterministic for any thread count). At the nodes themselves
/// ([`Mobility::apply`]) it is the symmetric sum `lamina_kernels::accumulate_symmetric`, each
/// pair evaluated once for both nodes (1.0x to 1.3x faster than the one-way sum at 841 to 9941
/// disc nodes, regularized kernel; see there); at separate targets ([`Mobility::apply_at`]) the one-way sum
/// threaded over targets.
#[derive(Debug)]
pub struct DirectMobility {
    pub kernel: KernelSpec,
    buf: SourcesBuf,
}

impl DirectMobility {
    pub fn new(kernel: KernelSpec) -> Self {
        DirectMobility { kernel, buf: SourcesBuf::default() }
    }
}

impl Mobility for DirectMobility {
    fn describe(&self) -> String {
        format!("direct sum, {}", self.kernel)
    }
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        check_inputs(x, f, out)?;
        self.buf.set(x, f);
        out.iter_mut().for_each(|o| *o = [0.0; 3]);
        // targets = sources: each pair's kernel once for both of its nodes (the one-way sum
        // below `SYM_MIN_POINTS` nodes), thread-count independent
        self.kernel.accumulate_symmetric(x, self.buf.view(), out, true);
        Ok(())
    }
    fn apply_at(&mut self, x: &[Vec3], f: &[Vec3], targets: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        check_targets(x, f, targets, out)?;
        // sources in Morton order: a target's near pairs then fall into few chunks of the
        // inner loop (see `SourcesBuf::from_aos_sorted`), which matters for unordered targets
        let src = SourcesBuf::from_aos_sorted(x, f);
        out.iter_mut().for_each(|o| *o = [0.0; 3]);
        self.kernel.accumulate(targets, src.view(), out, true);
        Ok(())
    }
    fn direct_kernel(&self, _n: usize) -> Option<KernelSpec> {
        Some(self.kernel)
    }
    fn kernel(&self) -> Option<KernelSpec> {
        Some(self.kernel)
    }
}

/// Which evaluation backend a scene asks for.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The O(N^2) direct sum.
    Direct,
    /// The kernel-independent FMM at the requested relative tolerance.
    Fmm,
    /// Direct below the measured crossover size, FMM above.
    Auto,
}

/// The FMM backend (`lamina_fmm::Fmm`): keeps its octree between calls while every node stays
/// inside its leaf box (time steps and RK stages move nodes a little), rebuilds it otherwise.
#[derive(Debug)]
pub struct FmmMobility {
    fmm: lamina_fmm::Fmm,
    /// Statistics of the last evaluation.
    pub last: lamina_fmm::Stats,
}

impl FmmMobility {
    /// The FMM at tolerance `tol`, with the process-wide operator cache folder
    /// ([`set_fmm_disk_cache`]) if one was set.
    pub fn new(kernel: KernelSpec, tol: f64) -> Result<Self, MobilityError> {
        Self::with_cache(kernel, tol, fmm_disk_cache())
    }
    /// The FMM at tolerance `tol` with an explicit operator cache folder (or none).
    pub fn with_cache(
        kernel: KernelSpec,
        tol: f64,
        disk_cache: Option<lamina_fmm::DiskCache>,
    ) -> Result<Self, MobilityError> {
        let opts = lamina_fmm::FmmOptions { tol, disk_cache, ..Default::default() };
        let fmm = lamina_fmm::Fmm::new(kernel, opts)?;
        Ok(FmmMobility { fmm, last: Default::default() })
    }
    /// A backend around an FMM built by the caller (its own options: order, leaf size).
    pub fn from_fmm(fmm: lamina_fmm::Fmm) -> Self {
        FmmMobility { fmm, last: Default::default() }
    }
    /// The FMM itself.
    pub fn fmm(&self) -> &lamina_fmm::Fmm {
        &self.fmm
    }
}

static FMM_DISK_CACHE: std::sync::RwLock<Option<lamina_fmm::DiskCache>> = std::sync::RwLock::new(None);

/// Set the operator cache folder that FMM backends built from now on use (`None`: none, the
/// default). The library never picks a folder nor reads the environment: the command line sets
/// this from `--fmm-cache` / `$LAMINA_FMM_CACHE` / the user cache folder.
pub fn set_fmm_disk_cache(cache: Option<lamina_fmm::DiskCache>) {
    *FMM_DISK_CACHE.write().unwrap_or_else(|e| e.into_inner()) = cache;
}

/// The operator cache folder set by [`set_fmm_disk_cache`].
pub fn fmm_disk_cache() -> Option<lamina_fmm::DiskCache> {
    FMM_DISK_CACHE.read().unwrap_or_else(|e| e.into_inner()).clone()
}

impl Mobility for FmmMobility {
    fn describe(&self) -> String {
        format!(
            "fmm (tol {:e}, order {}, leaf {}), {}",
            self.fmm.options().tol,
            self.fmm.order(),
            self.fmm.leaf_size(),
            self.fmm.kernel()
        )
    }
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        check_inputs(x, f, out)?;
        self.last = self.fmm.evaluate(x, f, out)?;
        Ok(())
    }
    fn apply_many(&mut self, x: &[Vec3], fs: &[&[Vec3]], outs: &mut [&mut [Vec3]]) -> Result<(), MobilityError> {
        if fs.len() != outs.len() {
            return Err(MobilityError::Backend(format!("{} force vectors but {} outputs", fs.len(), outs.len())));
        }
        for (f, out) in fs.iter().zip(outs.iter()) {
            check_inputs(x, f, out)?;
        }
        self.last = self.fmm.evaluate_many(x, fs, outs)?;
        Ok(())
    }
    fn apply_at(&mut self, x: &[Vec3], f: &[Vec3], targets: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        check_targets(x, f, targets, out)?;
        self.last = self.fmm.evaluate_targets(x, f, targets, out)?;
        Ok(())
    }
    fn set_frozen(&mut self, frozen: bool) {
        self.fmm.set_frozen(frozen)
    }
    fn fmm_stats(&self) -> Option<lamina_fmm::Stats> {
        Some(self.last.clone())
    }
    fn tolerance(&self, _n: usize) -> Option<f64> {
        Some(self.fmm.options().tol)
    }
    fn kernel(&self) -> Option<KernelSpec> {
        Some(self.fmm.kernel())
    }
}

/// `auto`: the direct sum below [`FMM_CROSSOVER`] nodes, the FMM above (decided per call, so a
/// mesh that is refined switches backend).
#[derive(Debug)]
pub struct AutoMobility {
    direct: DirectMobility,
    fmm: FmmMobility,
    crossover: usize,
    /// Whether the last call went to the FMM.
    fmm_last: bool,
}

/// Node count above which the FMM beats the direct sum at tolerance 1e-6 (measured by
/// `lamina bench fmm`, unit-disc points, 2 threads; `validation/fmm/bench_crossover.csv`).
pub const FMM_CROSSOVER: usize = 4100;

/// The measured crossover for a tolerance (`validation/fmm/bench_crossover.csv`, idle 2-core
/// machine: log-interpolated between 1e-3: 2.9k, 1e-4..1e-7: about 4k, 1e-8: 5.2k,
/// 1e-9: 12.5k, 1e-10: 14.2k; the operator setup of the first evaluation, up to about 15 s at
/// 1e-10, is not counted).
pub fn fmm_crossover(tol: f64) -> usize {
    const TABLE: [(f64, f64); 8] = [
        (3.0, 2900.0),
        (4.0, 4100.0),
        (5.0, 3900.0),
        (6.0, 4100.0),
        (7.0, 4000.0),
        (8.0, 5200.0),
        (9.0, 12500.0),
        (10.0, 14200.0),
    ];
    by_digits(&TABLE, tol) as usize
}

/// Log-interpolated lookup in a table of (digits = -log10 tol, value).
fn by_digits(table: &[(f64, f64)], tol: f64) -> f64 {
    let d = -tol.log10();
    if !d.is_finite() || d <= table[0].0 {
        return table[0].1;
    }
    for w in table.windows(2) {
        let ((d0, v0), (d1, v1)) = (w[0], w[1]);
        if d <= d1 {
            let s = (d - d0) / (d1 - d0);
            return (v0.ln() + s * (v1.ln() - v0.ln())).exp();
        }
    }
    table[table.len() - 1].1
}

/// A one-shot evaluation (`lamina eval --backend auto`): use the FMM only where its *first*
/// evaluation, operators included, is expected to beat the direct sum. A simulation amortizes the
/// operators over thousands of evaluations ([`fmm_crossover`]); one call does not: at 8000
/// points and 1e-6 the FMM's first call took 1.05 s against the direct sum's 0.08 s. Cold
/// operators (no disk cache, or not yet in it); see [`oneshot_prefers_fmm_cached`].
pub fn oneshot_prefers_fmm(n_targets: usize, n_sources: usize, tol: f64) -> bool {
    oneshot_prefers_fmm_cached(n_targets, n_sources, tol, false)
}

/// As [`oneshot_prefers_fmm`], with the operators' state: `warm` when the on-disk cache holds
/// them ([`fmm_operators_on_disk`]), so the first call loads them instead of computing them.
pub fn oneshot_prefers_fmm_cached(n_targets: usize, n_sources: usize, tol: f64, warm: bool) -> bool {
    if tol.is_nan() || tol < lamina_fmm::MIN_TOL || n_targets.max(n_sources) < fmm_crossover(tol) {
        return false;
    }
    let (direct, fmm) = oneshot_costs(n_targets, n_sources, tol, warm);
    fmm < direct
}

/// Expected seconds of one evaluation `(direct, fmm)`, the FMM's operator set-up included.
///
/// Model (idle 2-core machine, `validation/fmm/bench.csv`): direct `n_t n_s / 1.2e9` s; FMM
/// `setup(tol) + t_1e5(tol) max(n_t, n_s) / 1e5`, with `t_1e5` the measured time per evaluation
/// of 1e5 disc points and `setup` the operators' set-up. The set-up table was 1.3 times the
/// measured first evaluation of 1000 points (SVDs and M2L tables, the factor for the composed
/// M2M/L2L), then times 0.65 when octants 1-7 became reflections of octant 0; with the pseudo-inverses
/// from mirror-symmetry blocks (no composed translations) it is that table times
/// the measured ratio of the whole operator set-up, new over old, at each order (`cargo run
/// --release -p lamina-fmm --example setup_cost -- P` of both builds, alternated in one run:
/// `validation/fmm/setup_mirror.csv`; 0.41, 0.54, 0.25, 0.17, 0.16, 0.118, 0.087 at p 6, 7, 9,
/// 10, 11, 13, 14; loaded machine, not re-measured idle); since the M2L tables come from the
/// cube's symmetries (16 evaluated, 300 derived), times the measured ratio again
/// (`validation/fmm/setup_m2lsym.csv`, the same example, alternated per order on the quiet
/// Intel host: 0.62, 0.55, 0.72, 0.59, 0.64, 0.57, 0.67 at p 6, 7, 9, 10, 11, 13, 14). With the
/// operators on disk (`warm`), `setup` is the time to read them: their size
/// ([`fmm_operator_bytes`]) at the measured read rate [`DISK_READ_BYTES_PER_S`], plus deriving
/// the 316 M2L tables from the 16 read ([`M2L_DERIVE_BYTES_PER_S`]). Both scale alike on other
/// machines, so the decision does too.
pub fn oneshot_costs(n_targets: usize, n_sources: usize, tol: f64, warm: bool) -> (f64, f64) {
    const T_1E5: [(f64, f64); 8] = [
        (3.0, 0.233),
        (4.0, 0.342),
        (5.0, 0.380),
        (6.0, 0.433),
        (7.0, 0.525),
        (8.0, 0.624),
        (9.0, 0.999),
        (10.0, 1.03),
    ];
    const SETUP: [(f64, f64); 7] =
        [(3.0, 0.022), (4.0, 0.047), (6.0, 0.10), (7.0, 0.10), (8.0, 0.24), (9.0, 0.51), (10.0, 0.73)];
    let direct = n_targets as f64 * n_sources as f64 / 1.2e9;
    if tol.is_nan() || tol < lamina_fmm::MIN_TOL {
        return (direct, f64::INFINITY);
    }
    let setup = if warm {
        let p = lamina_fmm::calibration(tol).p;
        fmm_operator_bytes(p) as f64 / DISK_READ_BYTES_PER_S + m2l_table_bytes(p, 316) as f64 / M2L_DERIVE_BYTES_PER_S
    } else {
        by_digits(&SETUP, tol)
    };
    (direct, setup + by_digits(&T_1E5, tol) * n_targets.max(n_sources) as f64 / 1e5)
}

/// Rate of loading cached operator sets, bytes per second, file in the page cache, checksum
/// included: 3.1e8 to 5.4e8 measured on the shared 2-core machine (`cargo run --release -p
/// lamina-fmm --example cache_load -- DIR 9`; `validation/fmm/README.md`, "Operator cache");
/// the low end is used.
pub const DISK_READ_BYTES_PER_S: f64 = 3.0e8;

/// Rate of deriving M2L tables from their symmetry representatives (bytes of derived tables per
/// second): 0.10 s for the 99 MB of p 9 and 0.27-0.36 s for the 287 MB of p 13 measured
/// (`LAMINA_FMM_STATS=1 lamina eval`, warm cache, 1e5 points, quiet Intel host); the low end.
pub const M2L_DERIVE_BYTES_PER_S: f64 = 8.0e8;

/// Bytes of `count` M2L spectra at order `p` (`12 m^2 (m/2 + 1)` words each, `m = 2p`).
pub fn m2l_table_bytes(p: usize, count: u64) -> u64 {
    let m = 2 * p as u64;
    8 * count * 12 * m * m * (m / 2 + 1)
}

/// Bytes of the Oseen far field's cached operator sets at order `p`: the check-to-equivalent
/// factors (two factors of the eight mirror-symmetry blocks of about `3n / 8` rows each: at most
/// `(3n)^2 / 4` words, `n = 6 (p-1)^2 + 2` surface points) and the 16 M2L spectra of the V
/// list's symmetry representatives. (The translations are kernel matrices, built on the fly and
/// not stored, since cache format 3; the other 300 M2L tables are derived, since format 4.)
pub fn fmm_operator_bytes(p: usize) -> u64 {
    let n3 = 3 * (6 * (p - 1) * (p - 1) + 2) as u64;
    8 * (n3 * n3 / 4) + m2l_table_bytes(p, 16)
}

/// Whether the process-wide operator cache folder ([`set_fmm_disk_cache`]) holds the operators an
/// FMM for `kernel` at `tol` needs (always false for Brinkman, whose sets depend on the points).
pub fn fmm_operators_on_disk(kernel: KernelSpec, tol: f64) -> bool {
    match fmm_disk_cache() {
        Some(c) if tol >= lamina_fmm::MIN_TOL => {
            lamina_fmm::operators_on_disk(kernel, lamina_fmm::calibration(tol).p, &c)
        }
        _ => false,
    }
}

impl Mobility for AutoMobility {
    fn describe(&self) -> String {
        format!("auto (direct below {} nodes, else {})", self.crossover, self.fmm.describe())
    }
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        self.fmm_last = x.len() >= self.crossover;
        if self.fmm_last {
            self.fmm.apply(x, f, out)
        } else {
            self.direct.apply(x, f, out)
        }
    }
    fn apply_many(&mut self, x: &[Vec3], fs: &[&[Vec3]], outs: &mut [&mut [Vec3]]) -> Result<(), MobilityError> {
        self.fmm_last = x.len() >= self.crossover;
        if self.fmm_last {
            self.fmm.apply_many(x, fs, outs)
        } else {
            self.direct.apply_many(x, fs, outs)
        }
    }
    fn apply_at(&mut self, x: &[Vec3], f: &[Vec3], targets: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        self.fmm_last = x.len().max(targets.len()) >= self.crossover;
        if self.fmm_last {
            self.fmm.apply_at(x, f, targets, out)
        } else {
            self.direct.apply_at(x, f, targets, out)
        }
    }
    fn set_frozen(&mut self, frozen: bool) {
        self.fmm.set_frozen(frozen)
    }
    fn direct_kernel(&self, n: usize) -> Option<KernelSpec> {
        if n < self.crossover {
            self.direct.direct_kernel(n)
        } else {
            None
        }
    }
    fn fmm_stats(&self) -> Option<lamina_fmm::Stats> {
        self.fmm_last.then(|| self.fmm.last.clone())
    }
    fn kernel(&self) -> Option<KernelSpec> {
        self.direct.kernel()
    }
    fn tolerance(&self, n: usize) -> Option<f64> {
        if n < self.crossover {
            None
        } else {
            self.fmm.tolerance(n)
        }
    }
}

/// Build the mobility operator for a kernel, a backend and (for the FMM) a relative tolerance.
pub fn build_mobility(kernel: KernelSpec, backend: Backend, tol: f64) -> Result<Box<dyn Mobility>, MobilityError> {
    kernel.validate().map_err(MobilityError::Kernel)?;
    match backend {
        Backend::Direct => Ok(Box::new(DirectMobility::new(kernel))),
        // tighter than the FMM can deliver: auto means the direct sum
        Backend::Auto if tol < lamina_fmm::MIN_TOL => Ok(Box::new(DirectMobility::new(kernel))),
        Backend::Auto => Ok(Box::new(AutoMobility {
            direct: DirectMobility::new(kernel),
            fmm: FmmMobility::new(kernel, tol)?,
            crossover: fmm_crossover(tol),
            fmm_last: false,
        })),
        Backend::Fmm => Ok(Box::new(FmmMobility::new(kernel, tol)?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize) -> (Vec<Vec3>, Vec<Vec3>) {
        let x: Vec<Vec3> = (0..n)
            .map(|i| {
                let t = i as f64 * 0.61803398875;
                let r = (i as f64 / n as f64).sqrt();
                [r * (std::f64::consts::TAU * t).cos(), r * (std::f64::consts::TAU * t).sin(), 0.05 * (3.0 * t).sin()]
            })
            .collect();
        let f: Vec<Vec3> = (0..n).map(|i| [(i as f64).sin(), (i as f64 * 0.3).cos(), 0.2]).collect();
        (x, f)
    }

    #[test]
    fn fmm_backend_matches_direct() {
        let (x, f) = cloud(3000);
        for k in [KernelSpec::Oseen, KernelSpec::Regularized { kappa: 30.0 }] {
            let mut d = build_mobility(k, Backend::Direct, 1e-6).unwrap();
            let mut m = build_mobility(k, Backend::Fmm, 1e-5).unwrap();
            let (mut ud, mut um) = (vec![[0.0; 3]; x.len()], vec![[0.0; 3]; x.len()]);
            d.apply(&x, &f, &mut ud).unwrap();
            m.apply(&x, &f, &mut um).unwrap();
            let (l2, _) = lamina_fmm::rel_errors(&um, &ud);
            assert!(l2 <= 1e-5, "{k:?}: {l2}");
            assert!(m.describe().starts_with("fmm"));
        }
    }

    /// `apply_many` gives bitwise what k single `apply` calls give, for every backend, and the
    /// FMM's error keeps its source.
    #[test]
    fn apply_many_equals_single_calls_bitwise() {
        let (x, f0) = cloud(2500);
        let fs: Vec<Vec<Vec3>> =
            (0..3).map(|s| f0.iter().map(|v| [v[0] * (s as f64 + 1.0), v[1] - s as f64, v[2]]).collect()).collect();
        let k = KernelSpec::Regularized { kappa: 30.0 };
        for backend in [Backend::Direct, Backend::Fmm, Backend::Auto] {
            let mut m = build_mobility(k, backend, 1e-4).unwrap();
            let singles: Vec<Vec<Vec3>> = fs
                .iter()
                .map(|f| {
                    let mut u = vec![[0.0; 3]; x.len()];
                    build_mobility(k, backend, 1e-4).unwrap().apply(&x, f, &mut u).unwrap();
                    u
                })
                .collect();
            let mut outs = vec![vec![[0.0; 3]; x.len()]; fs.len()];
            let frefs: Vec<&[Vec3]> = fs.iter().map(|f| f.as_slice()).collect();
            let mut orefs: Vec<&mut [Vec3]> = outs.iter_mut().map(|o| o.as_mut_slice()).collect();
            m.apply_many(&x, &frefs, &mut orefs).unwrap();
            for (o, s) in outs.iter().zip(&singles) {
                assert!(o.iter().zip(s).all(|(a, b)| (0..3).all(|c| a[c].to_bits() == b[c].to_bits())), "{backend:?}");
            }
            assert!(m.apply_many(&x, &frefs, &mut []).is_err());
        }
        let e = build_mobility(KernelSpec::Oseen, Backend::Fmm, 1e-11).err().expect("too tight");
        assert!(std::error::Error::source(&e).is_some(), "the FMM error is kept as the source: {e:?}");
    }

    /// A bound operator is one linear map: repeated applications are bitwise equal, a bound
    /// FMM keeps its tree, `apply_many` equals single applications, and the targets path
    /// (`lamina eval --targets`) agrees with the direct sum and, at the nodes themselves, with
    /// the plain operator.
    #[test]
    fn bound_operator_is_one_linear_map_and_serves_targets() {
        let (x, f) = cloud(3000);
        let g: Vec<Vec3> = f.iter().map(|v| [v[1], -v[0], 0.5 * v[2]]).collect();
        let k = KernelSpec::Regularized { kappa: 30.0 };
        let bits =
            |a: &[Vec3], b: &[Vec3]| a.iter().zip(b).all(|(p, q)| (0..3).all(|c| p[c].to_bits() == q[c].to_bits()));
        let mut reference = vec![[0.0; 3]; x.len()];
        build_mobility(k, Backend::Direct, 1e-6).unwrap().apply(&x, &f, &mut reference).unwrap();
        for backend in [Backend::Direct, Backend::Fmm] {
            let mut m = build_mobility(k, backend, 1e-6).unwrap();
            let op = Bound::new(m.as_mut(), &x).unwrap();
            let (mut u1, mut u2, mut ug) = (vec![[0.0; 3]; x.len()], vec![[0.0; 3]; x.len()], vec![[0.0; 3]; x.len()]);
            op.apply(&f, &mut u1).unwrap();
            op.apply(&g, &mut ug).unwrap();
            op.apply(&f, &mut u2).unwrap();
            assert!(bits(&u1, &u2), "{backend:?}: the same force twice");
            if backend == Backend::Fmm {
                assert!(op.fmm_stats().unwrap().tree_reused, "a bound FMM never rebuilds");
            }
            let (l2, _) = lamina_fmm::rel_errors(&u1, &reference);
            assert!(l2 <= 1e-6, "{backend:?}: {l2}");
            let mut outs = vec![vec![[0.0; 3]; x.len()]; 2];
            let mut orefs: Vec<&mut [Vec3]> = outs.iter_mut().map(|o| o.as_mut_slice()).collect();
            op.apply_many(&[&f, &g], &mut orefs).unwrap();
            assert!(bits(&outs[0], &u1) && bits(&outs[1], &ug), "{backend:?}: apply_many");
        }
        // separate targets: a grid above the cloud, and the nodes themselves
        let t: Vec<Vec3> =
            (0..400).map(|i| [-1.0 + (i % 20) as f64 * 0.1, -1.0 + (i / 20) as f64 * 0.1, 0.3]).collect();
        let mut direct_t = vec![[0.0; 3]; t.len()];
        let mut d = build_mobility(k, Backend::Direct, 1e-6).unwrap();
        Bound::with_targets(d.as_mut(), &x, &t).unwrap().apply(&f, &mut direct_t).unwrap();
        let mut brute = vec![[0.0; 3]; t.len()];
        let src = SourcesBuf::from_aos(&x, &f);
        k.accumulate(&t, src.view(), &mut brute, false);
        let (l2, _) = lamina_fmm::rel_errors(&direct_t, &brute);
        assert!(l2 < 1e-13, "direct targets: {l2}");
        let mut m = build_mobility(k, Backend::Fmm, 1e-6).unwrap();
        let op = Bound::with_targets(m.as_mut(), &x, &t).unwrap();
        assert_eq!((op.n_sources(), op.n_targets()), (x.len(), t.len()));
        let mut fmm_t = vec![[0.0; 3]; t.len()];
        op.apply(&f, &mut fmm_t).unwrap();
        let (l2, _) = lamina_fmm::rel_errors(&fmm_t, &direct_t);
        assert!(l2 <= 1e-6, "fmm targets: {l2}");
        let mut at_nodes = vec![[0.0; 3]; x.len()];
        Bound::with_targets(d.as_mut(), &x, &x).unwrap().apply(&f, &mut at_nodes).unwrap();
        let (l2, _) = lamina_fmm::rel_errors(&at_nodes, &reference);
        assert!(l2 < 1e-13, "targets = nodes: {l2}");
        // bad input is an error naming it, not a panic
        let mut bad = x.clone();
        bad[7][1] = f64::NAN;
        let e = Bound::new(d.as_mut(), &bad).err().expect("NaN position");
        assert!(e.to_string().contains("positions") && e.to_string().contains('7'), "{e}");
        let op = Bound::with_targets(d.as_mut(), &x, &t).unwrap();
        assert!(op.apply(&f, &mut [[0.0; 3]; 3]).is_err());
    }

    /// Through the trait: frozen, a small move keeps the tree (the FMM's statistics say so);
    /// the direct backend ignores it.
    #[test]
    fn set_frozen_through_the_trait() {
        let (x, f) = cloud(3000);
        let moved: Vec<Vec3> = x.iter().map(|p| [p[0], p[1], p[2] + 1e-7]).collect();
        let mut m = build_mobility(KernelSpec::Oseen, Backend::Fmm, 1e-4).unwrap();
        let mut u = vec![[0.0; 3]; x.len()];
        m.set_frozen(true);
        m.apply(&x, &f, &mut u).unwrap();
        m.apply(&moved, &f, &mut u).unwrap();
        assert!(m.fmm_stats().unwrap().tree_reused);
        let mut d = build_mobility(KernelSpec::Oseen, Backend::Direct, 1e-4).unwrap();
        d.set_frozen(true);
        d.apply(&moved, &f, &mut u).unwrap();
        assert!(d.fmm_stats().is_none());
    }

    /// Only an approximate application reports a tolerance: the FMM always, `auto` from its
    /// crossover up, the direct sum never; the solvers' residual floor follows.
    #[test]
    fn tolerance_is_reported_where_the_application_is_approximate() {
        let d = build_mobility(KernelSpec::Oseen, Backend::Direct, 1e-6).unwrap();
        assert_eq!(d.tolerance(1_000_000), None);
        let f = build_mobility(KernelSpec::Oseen, Backend::Fmm, 1e-6).unwrap();
        assert_eq!(f.tolerance(10), Some(1e-6));
        let a = build_mobility(KernelSpec::Oseen, Backend::Auto, 1e-6).unwrap();
        let c = fmm_crossover(1e-6);
        assert_eq!(a.tolerance(c - 1), None);
        assert_eq!(a.tolerance(c), Some(1e-6));
        assert_eq!(crate::solve::newton::residual_floor(a.tolerance(c - 1)), 0.0);
        let fl = crate::solve::newton::residual_floor(a.tolerance(c));
        assert!(fl > crate::solve::newton::TOL && fl < 1e-6, "{fl}");
    }

    #[test]
    fn fmm_backend_rejects_bad_input() {
        assert!(build_mobility(KernelSpec::Oseen, Backend::Fmm, 0.0).is_err());
        let mut m = build_mobility(KernelSpec::Oseen, Backend::Fmm, 1e-6).unwrap();
        let mut out = vec![[0.0; 3]; 2];
        assert!(m.apply(&[[0.0; 3]; 2], &[[0.0; 3]; 1], &mut out).is_err());
        assert!(m.apply(&[[f64::NAN, 0.0, 0.0], [0.0; 3]], &[[0.0; 3]; 2], &mut out).is_err());
    }
}
