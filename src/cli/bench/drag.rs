//! `lamina bench drag`: the broadside and edgewise drags of a rigid flat sheet on lamina's meshes
//! ([`lamina::model::rigid`]: the mobility problem `M F = U`, dense Cholesky), against the exact
//! disc drags `16 eta a U` and `32/3 eta a U`, over a series of resolutions: the hydrodynamic
//! discretization's convergence check.
//!
//! The blob follows the scene's rule (`kappa = kappa_lmin / l_min`, default 2.1842, so it shrinks
//! with the mesh) or is fixed (`--kappa`), which separates the mesh's error from the blob's.
//! One CSV row per resolution: drags, relative errors against the exact disc values (empty for the
//! square and rectangle, which have no closed form), the observed order from the previous
//! resolution `log(e_prev / e) / log(h_prev / h)` with `h = 1 / resolution`, the solves'
//! residuals and the wall time.

use anyhow::{bail, Context, Result};
use lamina::io::csv::num;
use lamina::model::mesh::{Mesh, Shape};
use lamina::model::rigid::{sheet_drags, DISC_BROADSIDE, DISC_EDGEWISE};
use lamina_kernels::KernelSpec;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `lamina bench drag`.
#[derive(clap::Args, Debug)]
pub struct DragArgs {
    /// Rest shape (the exact drags exist for the disc only).
    #[arg(long, value_enum, default_value = "disc")]
    pub shape: Shape,
    /// Resolutions (disc: rings; square, rectangle: cells; comma separated). Memory: 8 (2N)^2
    /// bytes for N nodes (0.35 GB at 40 rings, 1.3 GB at 56).
    #[arg(long, value_delimiter = ',', default_value = "10,14,20,28,40")]
    pub resolutions: Vec<usize>,
    /// The blob rule: kappa = KAPPA_LMIN / l_min on each mesh (the scene's default, the paper's 2.1842).
    #[arg(long, default_value_t = lamina::scene::KAPPA_LMIN, conflicts_with = "kappa")]
    pub kappa_lmin: f64,
    /// A fixed kappa on every mesh instead of the rule (the blob held while the mesh is refined).
    #[arg(long)]
    pub kappa: Option<f64>,
    /// Output CSV (written as OUT.partial, a row per resolution as it finishes, and renamed when
    /// complete).
    #[arg(short = 'o', long, default_value = "runs/bench-drag.csv")]
    pub out: PathBuf,
    /// Threads for the assembly and the residual (the factorization runs on one; default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `log(e_prev / e) / log(h_prev / h)` where both errors are nonzero and of one sign.
fn order(prev: Option<(f64, f64)>, h: f64, e: f64) -> String {
    match prev {
        Some((hp, ep)) if ep * e > 0.0 && hp != h => num((ep / e).ln() / (hp / h).ln()),
        _ => String::new(),
    }
}

/// Run the benchmark.
pub fn main(a: DragArgs) -> Result<()> {
    if a.resolutions.is_empty() {
        bail!("--resolutions: give at least one resolution, e.g. 10,20,40");
    }
    if let Some(k) = a.kappa {
        if !(k.is_finite() && k > 0.0) {
            bail!("--kappa must be finite and > 0, got {k}");
        }
    }
    if !(a.kappa_lmin.is_finite() && a.kappa_lmin > 0.0) {
        bail!("--kappa-lmin must be finite and > 0, got {}", a.kappa_lmin);
    }
    // every mesh is built first, so that a bad resolution is refused before any solve
    let meshes: Vec<Mesh> = a
        .resolutions
        .iter()
        .map(|&r| Mesh::generate(a.shape, r).with_context(|| format!("--resolutions: {} {r}", a.shape)))
        .collect::<Result<_>>()?;
    let threads = super::super::init_threads(a.threads)?;
    if let Some(dir) = a.out.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    let mut name = a.out.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    let tmp = a.out.with_file_name(name);
    let mut w =
        std::io::BufWriter::new(std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?);
    writeln!(
        w,
        "shape,resolution,nodes,l_min,kappa,kappa_lmin,broadside,broadside_exact,broadside_rel_err,broadside_order,\
         edgewise,edgewise_exact,edgewise_rel_err,edgewise_order,residual_broadside,residual_edgewise,wall_s,threads,cpu"
    )?;
    let cpu = lamina::provenance::cpu_model().replace(',', ";");
    let disc = a.shape == Shape::Disc;
    let (mut prev_b, mut prev_e) = (None, None);
    println!(
        "{:>5} {:>6} {:>9} {:>10} {:>9} {:>10} {:>9} {:>8}",
        "res", "nodes", "kappa", "broadside", "err", "edgewise", "err", "wall_s"
    );
    for (&res, mesh) in a.resolutions.iter().zip(&meshes) {
        let l_min = mesh.l_min();
        let kappa = a.kappa.unwrap_or(a.kappa_lmin / l_min);
        let t0 = Instant::now();
        let d = sheet_drags(mesh, KernelSpec::Regularized { kappa })
            .with_context(|| format!("{} {res} (kappa = {kappa})", a.shape))?;
        let wall = t0.elapsed().as_secs_f64();
        let h = 1.0 / res as f64;
        let (eb, ee) = (d.broadside / DISC_BROADSIDE - 1.0, d.edgewise / DISC_EDGEWISE - 1.0);
        let (exact_b, err_b, ord_b, exact_e, err_e, ord_e) = if disc {
            (num(DISC_BROADSIDE), num(eb), order(prev_b, h, eb), num(DISC_EDGEWISE), num(ee), order(prev_e, h, ee))
        } else {
            Default::default()
        };
        writeln!(
            w,
            "{},{res},{},{},{},{},{},{exact_b},{err_b},{ord_b},{},{exact_e},{err_e},{ord_e},{},{},{},{threads},{cpu}",
            a.shape,
            d.nodes,
            num(l_min),
            num(kappa),
            num(kappa * l_min),
            num(d.broadside),
            num(d.edgewise),
            num(d.residual_broadside),
            num(d.residual_edgewise),
            num(wall)
        )?;
        w.flush().with_context(|| format!("writing {}", tmp.display()))?;
        let pct = |e: f64| if disc { format!("{:+.3}%", 100.0 * e) } else { String::new() };
        println!(
            "{res:>5} {:>6} {kappa:>9.4} {:>10.6} {:>9} {:>10.6} {:>9} {wall:>8.2}",
            d.nodes,
            d.broadside,
            pct(eb),
            d.edgewise,
            pct(ee)
        );
        prev_b = Some((h, eb));
        prev_e = Some((h, ee));
    }
    drop(w);
    std::fs::rename(&tmp, &a.out).with_context(|| format!("renaming {} to {}", tmp.display(), a.out.display()))?;
    println!("wrote {}", a.out.display());
    Ok(())
}
