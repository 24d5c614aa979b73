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

/// Build the mobility operator for a kernel, a backend and (for the FMM) a relative tolerance.
pub fn build_mobility(kernel: KernelSpec, backend: Backend, tol: f64) -> Result<Box<dyn Mobility>, MobilityError> {
    kernel.validate().map_err(MobilityError::Backend)?;
    let _ = tol;
    match backend {
        Backend::Direct => Ok(Box::new(DirectMobility::new(kernel))),
        // FMM backend lands with the lamina-fmm crate (issue 4); until then auto == direct.
        Backend::Auto => Ok(Box::new(DirectMobility::new(kernel))),
        Backend::Fmm => Err(MobilityError::Backend("the FMM backend is not built yet".into())),
    }
}
