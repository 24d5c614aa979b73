//! `lamina eval`: velocities `u(t_i) = sum_j G(t_i - x_j) F_j` from `.npy` points and forces.
//!
//! Targets default to the points themselves (then the self term `j = i` is the kernel's
//! `G(0)`: `kappa / (2 pi^1.5) I` for the regularized kernels, skipped for Oseen).

use anyhow::{bail, Context, Result};
use lamina::io::npy;
use lamina::model::mobility::{build_mobility, Backend, Bound};
use lamina::scene::KernelKind;
use lamina_kernels::{KernelSpec, Vec3};
use std::path::PathBuf;

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum BackendArg {
    Direct,
    Fmm,
    Auto,
}

/// Arguments of `lamina eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The Green's function.
    #[arg(long, value_enum)]
    kernel: KernelKind,
    /// Regularization parameter kappa (regularized kernel; for brinkman, the self term's kappa).
    #[arg(long)]
    kappa: Option<f64>,
    /// Brinkman screening parameter alpha.
    #[arg(long)]
    alpha: Option<f64>,
    /// Source points, N x 3 float64 .npy.
    #[arg(long)]
    points: PathBuf,
    /// Forces at the sources, N x 3 float64 .npy.
    #[arg(long)]
    forces: PathBuf,
    /// Target points, M x 3 float64 .npy (default: the source points).
    #[arg(long)]
    targets: Option<PathBuf>,
    /// Output velocities, M x 3 float64 .npy.
    #[arg(short = 'o', long)]
    out: PathBuf,
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Evaluation backend.
    #[arg(long, value_enum, default_value = "direct")]
    backend: BackendArg,
    /// Relative tolerance of the FMM backend (1e-10 to 0.1; below 1e-10 `auto` uses the direct sum
    /// and `fmm` is refused).
    #[arg(long, default_value_t = 1e-6)]
    tol: f64,
    /// Print the FMM's statistics (passes, operator set-up) to stderr; also LAMINA_FMM_STATS=1.
    #[arg(long)]
    fmm_stats: bool,
}

/// One line of FMM statistics.
pub fn stats_line(s: &lamina_fmm::Stats) -> String {
    format!(
        "fmm: n {} p {} reused {} boxes {} setup {:.4} (operators: svd {:.4} translations {:.4} m2l {:.4}; {} loaded, {} \
         computed, {} stored) up {:.4} down {:.4} leaf {:.4} total {:.4} s",
        s.n_sources,
        s.order,
        s.tree_reused,
        s.boxes,
        s.t_setup,
        s.ops.t_c2e,
        s.ops.t_translations,
        s.ops.t_m2l,
        s.ops.loaded,
        s.ops.computed,
        s.ops.stored,
        s.t_up,
        s.t_down,
        s.t_leaf,
        s.t_total
    )
}

fn positive(name: &str, v: Option<f64>, kernel: &str) -> Result<f64> {
    match v {
        None => bail!("--kernel {kernel} needs --{name}"),
        Some(v) if !(v.is_finite() && v > 0.0) => bail!("--{name} must be finite and > 0, got {v}"),
        Some(v) => Ok(v),
    }
}

fn check_finite(what: &str, path: &std::path::Path, v: &[Vec3]) -> Result<()> {
    if let Some(i) = v.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        bail!("{}: {what} row {i} is not finite: {:?}", path.display(), v[i]);
    }
    Ok(())
}

/// The kernel named by the arguments, with its parameters checked.
pub fn kernel_spec(kernel: KernelKind, kappa: Option<f64>, alpha: Option<f64>) -> Result<KernelSpec> {
    Ok(match kernel {
        KernelKind::Oseen => KernelSpec::Oseen,
        KernelKind::Regularized => KernelSpec::Regularized { kappa: positive("kappa", kappa, "regularized")? },
        KernelKind::Brinkman => KernelSpec::Brinkman {
            alpha: positive("alpha", alpha, "brinkman")?,
            self_kappa: positive("kappa", kappa, "brinkman (the regularized self term)")?,
        },
    })
}

pub fn main(a: Args) -> Result<()> {
    let threads = super::init_threads(a.threads)?;
    // Brinkman with separate targets: --kappa (the self term) matters only for a target that
    // sits exactly on a source; it is required then, and otherwise any value serves.
    let brinkman_needs_kappa = matches!(a.kernel, KernelKind::Brinkman) && a.kappa.is_none() && a.targets.is_some();
    let kappa = if brinkman_needs_kappa { Some(1.0) } else { a.kappa };
    let spec = kernel_spec(a.kernel, kappa, a.alpha)?;
    lamina_fmm::validate_tolerance(a.tol).context("--tol")?;
    if matches!(a.backend, BackendArg::Fmm) && a.tol < lamina_fmm::MIN_TOL * (1.0 - 1e-12) {
        bail!(
            "--tol {:e} is below the FMM's calibrated floor {:e}: use --backend direct (the exact sum; --backend auto \
             picks it at such tolerances), or --backend fmm with a --tol of at least {:e}",
            a.tol,
            lamina_fmm::MIN_TOL,
            lamina_fmm::MIN_TOL
        );
    }
    let show_stats = a.fmm_stats || std::env::var_os("LAMINA_FMM_STATS").is_some();
    let points = npy::read_vec3(&a.points)?;
    let forces = npy::read_vec3(&a.forces)?;
    if points.len() != forces.len() {
        bail!("{} has {} rows but {} has {}", a.points.display(), points.len(), a.forces.display(), forces.len());
    }
    check_finite("point", &a.points, &points)?;
    check_finite("force", &a.forces, &forces)?;
    let targets = match &a.targets {
        Some(t) => {
            let v = npy::read_vec3(t)?;
            check_finite("target", t, &v)?;
            if brinkman_needs_kappa {
                let bits = |p: &Vec3| p.map(|c| (c + 0.0).to_bits());
                let src: std::collections::HashSet<[u64; 3]> = points.iter().map(bits).collect();
                if let Some(i) = v.iter().position(|p| src.contains(&bits(p))) {
                    bail!(
                        "{}: target {i} coincides with a source, where the Brinkmanlet uses the regularized self term: give its --kappa",
                        t.display()
                    );
                }
            }
            Some(v)
        }
        None => None,
    };
    // Check that the output can be written before computing.
    let out_dir = a.out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    if !out_dir.is_dir() {
        bail!("output folder {} does not exist", out_dir.display());
    }
    let t0 = std::time::Instant::now();
    let backend = match a.backend {
        BackendArg::Direct => Backend::Direct,
        BackendArg::Fmm => Backend::Fmm,
        BackendArg::Auto => Backend::Auto,
    };
    let n_targets = targets.as_ref().map_or(points.len(), |t| t.len());
    // auto: decided for one call (the operators' setup counts, cold or from the disk cache), not
    // for a simulation; --backend fmm where the direct sum is expected to be faster says so once
    let warm = lamina::model::mobility::fmm_operators_on_disk(spec, a.tol);
    let (t_direct, t_fmm) = lamina::model::mobility::oneshot_costs(n_targets, points.len(), a.tol, warm);
    let backend = match backend {
        Backend::Auto if lamina::model::mobility::oneshot_prefers_fmm_cached(n_targets, points.len(), a.tol, warm) => {
            Backend::Fmm
        }
        Backend::Auto => Backend::Direct,
        Backend::Fmm if t_direct < t_fmm => {
            eprintln!(
                "note: --backend fmm on {n_targets} targets x {} sources: the direct sum is expected to be faster \
                 (about {t_direct:.2} s against {t_fmm:.2} s with {} operators); --backend auto picks it",
                points.len(),
                if warm { "cached" } else { "uncached" }
            );
            Backend::Fmm
        }
        b => b,
    };
    // one path for both cases: the mobility bound to the sources (and the targets, if given)
    let mut mob = build_mobility(spec, backend, a.tol)?;
    let op = match &targets {
        None => Bound::new(mob.as_mut(), &points)?,
        Some(t) => Bound::with_targets(mob.as_mut(), &points, t)?,
    };
    let mut velocities = vec![[0.0; 3]; op.n_targets()];
    op.apply(&forces, &mut velocities)?;
    if let Some(s) = op.fmm_stats() {
        s.ops.notes.iter().for_each(|n| eprintln!("note: {n}"));
        if show_stats {
            eprintln!("{}", stats_line(&s));
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    npy::write_vec3(&a.out, &velocities).with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!(
        "lamina eval: {} targets x {} sources, {}, {} backend, {threads} threads, {secs:.3} s -> {}",
        velocities.len(),
        points.len(),
        spec,
        format!("{backend:?}").to_lowercase(),
        a.out.display()
    );
    Ok(())
}
