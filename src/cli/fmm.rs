//! `lamina fmm precompute --tols 1e-6,1e-9` and `lamina fmm cache [--clear]`: the FMM's on-disk
//! operator cache (`lamina_fmm::cache`).
//!
//! The folder is, in order: the global flag `--fmm-cache DIR`, the environment variable
//! `LAMINA_FMM_CACHE`, `$XDG_CACHE_HOME/lamina/fmm`, `$HOME/.cache/lamina/fmm`. The value `off`
//! (flag or variable) disables the cache. Every FMM evaluation of the command line (`eval`, `run`,
//! `bench`) uses the same folder; the library itself only uses a folder its caller passes.

use anyhow::{bail, Context, Result};
use lamina_fmm::DiskCache;
use std::path::PathBuf;

/// Arguments of `lamina fmm`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// Compute the operator sets of the given tolerances and store them in the cache folder.
    Precompute(PrecomputeArgs),
    /// Show the cache folder and its size, or empty it.
    Cache(CacheArgs),
}

/// Arguments of `lamina fmm precompute`.
#[derive(clap::Args, Debug)]
pub struct PrecomputeArgs {
    /// Tolerances, comma-separated (each picks an order from the calibration).
    #[arg(long, value_delimiter = ',', required = true)]
    pub tols: Vec<f64>,
    /// The kernel (oseen and regularized share the Oseen far field's sets).
    #[arg(long, value_enum, default_value = "oseen")]
    pub kernel: lamina::scene::KernelKind,
    /// Regularization parameter (regularized; for brinkman, the self term's).
    #[arg(long)]
    pub kappa: Option<f64>,
    /// Brinkman screening parameter.
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Brinkman only: the side of the region the points will span (its operators are per box
    /// size, so they depend on it; default 2). The Oseen far field's sets are the unit box's.
    #[arg(long)]
    pub extent: Option<f64>,
    /// Threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Arguments of `lamina fmm cache`.
#[derive(clap::Args, Debug)]
pub struct CacheArgs {
    /// Remove every cached operator set (and the temporaries of interrupted writes); other
    /// files in the folder are left alone.
    #[arg(long)]
    pub clear: bool,
}

/// The operator cache folder the command line uses: `flag`, else `$LAMINA_FMM_CACHE`, else
/// the platform's cache folder + `lamina/fmm` (Linux: `$XDG_CACHE_HOME/lamina/fmm`, else
/// `$HOME/.cache/lamina/fmm`; macOS: `~/Library/Caches/lamina/fmm`); `off` disables it. An empty
/// `--fmm-cache ""` is refused (it would put the sets in the current folder); an empty variable
/// counts as unset, as usual.
pub fn resolve_cache(flag: Option<&str>) -> Result<Option<DiskCache>> {
    let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty());
    if flag.is_some_and(|f| f.trim().is_empty()) {
        bail!(
            "--fmm-cache: empty folder name (it would put the operator sets in the current folder); give a folder, \
             or `off` to disable the cache"
        );
    }
    let chosen: Option<PathBuf> = match flag {
        Some(f) => Some(PathBuf::from(f)),
        None => env("LAMINA_FMM_CACHE").map(PathBuf::from),
    };
    if let Some(c) = chosen {
        let s = c.to_string_lossy().to_ascii_lowercase();
        return Ok(if s == "off" || s == "none" { None } else { Some(DiskCache::new(c)) });
    }
    // the platform's cache folder (the dirs crate): on Linux `$XDG_CACHE_HOME` when it is an
    // absolute path, else `$HOME/.cache`; on macOS `~/Library/Caches`; on Windows the local
    // application data folder
    Ok(dirs::cache_dir().map(|b| DiskCache::new(b.join("lamina").join("fmm"))))
}

/// Check before computing that operator sets can be written to the cache folder: create it and
/// a probe file (named as the cache's temporaries, so that one left by a killed process is
/// cleaned as stale), then remove the probe.
fn check_writable(cache: &DiskCache) -> Result<()> {
    let dir = cache.dir();
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the operator cache folder {}", dir.display()))?;
    let probe = dir.join(format!(".tmp-probe-c2e-p0-0000000000000000.lfo-{}-0", std::process::id()));
    std::fs::File::create(&probe)
        .and_then(|mut f| std::io::Write::write_all(&mut f, b"LAMFMMOP"))
        .with_context(|| format!("cannot write to the operator cache folder {}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

fn gib(b: u64) -> f64 {
    b as f64 / (1u64 << 30) as f64
}

pub fn main(a: Args, cache: Option<DiskCache>) -> Result<()> {
    let Some(cache) = cache else {
        bail!("the FMM operator cache is off (--fmm-cache off or LAMINA_FMM_CACHE=off)");
    };
    match a.command {
        Command::Cache(c) => {
            if c.clear {
                let (n, bytes) = cache.clear().with_context(|| format!("clearing {}", cache.dir().display()))?;
                println!("removed {n} operator sets ({:.3} GiB) from {}", gib(bytes), cache.dir().display());
                let u = cache.usage_detail();
                if u.temps > 0 {
                    println!(
                        "  kept {} unfinished write(s) of running processes ({:.3} GiB)",
                        u.temps,
                        gib(u.temp_bytes)
                    );
                }
            } else {
                let u = cache.usage_detail();
                println!(
                    "{}: {} operator sets, {:.3} GiB (bound {:.1} GiB)",
                    cache.dir().display(),
                    u.sets,
                    gib(u.set_bytes + u.temp_bytes),
                    gib(cache.max_bytes())
                );
                if u.temps > 0 {
                    println!(
                        "  of which {} unfinished write(s), {:.3} GiB ({} stale, left by interrupted writers: removed by \
                         the next store or --clear)",
                        u.temps,
                        gib(u.temp_bytes),
                        u.stale_temps
                    );
                }
            }
            Ok(())
        }
        Command::Precompute(p) => {
            let threads = super::init_threads(p.threads)?;
            let kernel = super::eval::kernel_spec(p.kernel, p.kappa, p.alpha)?;
            let extent = match (kernel, p.extent) {
                (lamina_kernels::KernelSpec::Brinkman { .. }, e) => e.unwrap_or(2.0),
                (_, Some(_)) => bail!(
                    "--extent is for --kernel brinkman only: the Oseen far field's operator sets (also the regularized \
                     kernel's) are the unit box's, whatever the points span"
                ),
                (_, None) => 2.0,
            };
            if !(extent.is_finite() && extent > 0.0) {
                bail!("--extent must be finite and > 0, got {extent}");
            }
            let mut orders: Vec<usize> = Vec::new();
            for &tol in &p.tols {
                lamina_fmm::validate_tolerance(tol).with_context(|| format!("--tols {tol}"))?;
                if tol < lamina_fmm::MIN_TOL * (1.0 - 1e-12) {
                    bail!("--tols {tol:e}: below the calibrated floor {:e}", lamina_fmm::MIN_TOL);
                }
                let ord = lamina_fmm::calibration(tol).p;
                if !orders.contains(&ord) {
                    orders.push(ord);
                }
            }
            check_writable(&cache)?;
            for ord in orders {
                let t0 = std::time::Instant::now();
                let st = lamina_fmm::precompute(kernel, ord, &cache, extent)?;
                println!(
                    "order {ord}: {} sets computed, {} loaded, {} stored in {:.2} s (SVD {:.2} s, translations {:.2} s, \
                     M2L spectra {:.2} s), {threads} threads",
                    st.computed,
                    st.loaded,
                    st.stored,
                    t0.elapsed().as_secs_f64(),
                    st.t_c2e,
                    st.t_translations,
                    st.t_m2l
                );
                for n in &st.notes {
                    println!("  note: {n}");
                }
            }
            let (n, bytes) = cache.usage();
            println!("{}: {n} operator sets, {:.3} GiB", cache.dir().display(), gib(bytes));
            Ok(())
        }
    }
}
