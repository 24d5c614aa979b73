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
}

/// A matrix-free mobility operator.
pub trait Mobility: Send {
    /// A short description (backend and kernel).
    fn describe(&self) -> String;
    /// `out[i] = sum_j G(x[i] - x[j]) f[j]` (overwrites `out`).
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError>;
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

/// The direct sum, threaded over targets (deterministic for any thread count).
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
        format!("direct sum, {:?}", self.kernel)
    }
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        check_inputs(x, f, out)?;
        self.buf.set(x, f);
        out.iter_mut().for_each(|o| *o = [0.0; 3]);
        self.kernel.accumulate(x, self.buf.view(), out, true);
        Ok(())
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
    pub fn new(kernel: KernelSpec, tol: f64) -> Result<Self, MobilityError> {
        let opts = lamina_fmm::FmmOptions { tol, ..Default::default() };
        let fmm = lamina_fmm::Fmm::new(kernel, opts).map_err(|e| MobilityError::Backend(e.to_string()))?;
        Ok(FmmMobility { fmm, last: Default::default() })
    }
}

impl Mobility for FmmMobility {
    fn describe(&self) -> String {
        format!(
            "fmm (tol {:e}, order {}, leaf {}), {:?}",
            self.fmm.options().tol,
            self.fmm.order(),
            self.fmm.leaf_size(),
            self.fmm.kernel()
        )
    }
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        check_inputs(x, f, out)?;
        self.last = self.fmm.evaluate(x, f, out).map_err(|e| MobilityError::Backend(e.to_string()))?;
        if std::env::var_os("LAMINA_FMM_STATS").is_some() {
            // diagnostic: one line per evaluation on stderr
            let s = &self.last;
            eprintln!(
                "fmm: n {} reused {} boxes {} setup {:.4} up {:.4} down {:.4} leaf {:.4} total {:.4} s",
                s.n_sources, s.tree_reused, s.boxes, s.t_setup, s.t_up, s.t_down, s.t_leaf, s.t_total
            );
        }
        Ok(())
    }
}

/// `auto`: the direct sum below [`FMM_CROSSOVER`] nodes, the FMM above (decided per call, so a
/// mesh that is refined switches backend).
#[derive(Debug)]
pub struct AutoMobility {
    direct: DirectMobility,
    fmm: FmmMobility,
    crossover: usize,
}

/// Node count above which the FMM beats the direct sum at tolerance 1e-6 (measured by
/// `lamina bench fmm`, unit-disc points, 2 threads; `validation/fmm/bench_crossover.csv`).
pub const FMM_CROSSOVER: usize = 4100;

/// The measured crossover for a tolerance (`validation/fmm/bench_crossover.csv`, idle 2-core
/// machine, 2026-12-13: log-interpolated between 1e-3: 2.9k, 1e-4..1e-7: about 4k, 1e-8: 5.2k,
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
/// points and 1e-6 the FMM's first call took 1.05 s against the direct sum's 0.08 s.
///
/// Model (idle 2-core machine, `validation/fmm/bench.csv`): direct `n_t n_s / 1.2e9` s; FMM
/// `setup(tol) + t_1e5(tol) max(n_t, n_s) / 1e5`, with `t_1e5` the measured time per evaluation
/// of 1e5 disc points and `setup` twice the measured first evaluation of 1000 points (SVDs and
/// M2L tables; the factor 2 covers the composed M2M/L2L matrices, built on first use). Both scale
/// alike on other machines, so the decision does too.
pub fn oneshot_prefers_fmm(n_targets: usize, n_sources: usize, tol: f64) -> bool {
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
        [(3.0, 0.13), (4.0, 0.25), (6.0, 0.84), (7.0, 1.56), (8.0, 3.65), (9.0, 11.7), (10.0, 19.3)];
    if !(tol >= lamina_fmm::MIN_TOL) || n_targets.max(n_sources) < fmm_crossover(tol) {
        return false;
    }
    let direct = n_targets as f64 * n_sources as f64 / 1.2e9;
    let fmm = by_digits(&SETUP, tol) + by_digits(&T_1E5, tol) * n_targets.max(n_sources) as f64 / 1e5;
    fmm < direct
}

impl Mobility for AutoMobility {
    fn describe(&self) -> String {
        format!("auto (direct below {} nodes, else {})", self.crossover, self.fmm.describe())
    }
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        if x.len() < self.crossover {
            self.direct.apply(x, f, out)
        } else {
            self.fmm.apply(x, f, out)
        }
    }
}

/// Build the mobility operator for a kernel, a backend and (for the FMM) a relative tolerance.
pub fn build_mobility(kernel: KernelSpec, backend: Backend, tol: f64) -> Result<Box<dyn Mobility>, MobilityError> {
    kernel.validate().map_err(MobilityError::Backend)?;
    match backend {
        Backend::Direct => Ok(Box::new(DirectMobility::new(kernel))),
        // tighter than the FMM can deliver: auto means the direct sum
        Backend::Auto if tol < lamina_fmm::MIN_TOL => Ok(Box::new(DirectMobility::new(kernel))),
        Backend::Auto => Ok(Box::new(AutoMobility {
            direct: DirectMobility::new(kernel),
            fmm: FmmMobility::new(kernel, tol)?,
            crossover: fmm_crossover(tol),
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

    #[test]
    fn fmm_backend_rejects_bad_input() {
        assert!(build_mobility(KernelSpec::Oseen, Backend::Fmm, 0.0).is_err());
        let mut m = build_mobility(KernelSpec::Oseen, Backend::Fmm, 1e-6).unwrap();
        let mut out = vec![[0.0; 3]; 2];
        assert!(m.apply(&[[0.0; 3]; 2], &[[0.0; 3]; 1], &mut out).is_err());
        assert!(m.apply(&[[f64::NAN, 0.0, 0.0], [0.0; 3]], &[[0.0; 3]; 2], &mut out).is_err());
    }
}
