//! `lamina run [SCENE.toml] [--out DIR] [--threads N] [--set KEY=VALUE]... [--resume] [--force]`
//!
//! Without a scene it runs the built-in default ([`lamina::scene::Scene::builtin`], the same as an
//! empty scene file: the paper's disc at Ca = 0.2 in planar extension on its 20-ring mesh, to its
//! steady state). Outputs go to
//! `--out` (default `runs/<scene name>-<UTC date-time>`); see `lamina::run::driver` for the folder's
//! contents and rules. Exit status 0 for the outcomes `steady`, `unbounded`, `t_max`; 1 for
//! `failed` and for errors before the run starts; 130 (SIGINT) or 143 (SIGTERM) for a run
//! interrupted by that signal, which first writes a checkpoint and a manifest with `status:
//! "interrupted"` (resume it with `--resume --out DIR`). A second SIGINT / SIGTERM while the
//! first is being handled exits at once with status 1. While it runs, the folder is locked: a
//! second `lamina run` into it (`--resume`, `--force` or fresh) is refused with the holder's
//! PID ([`lamina::io::folder::FolderLock`]).

use anyhow::Context;
use lamina::run::driver::{run_scene, Outcome, Progress, RunOptions};
use lamina::scene::Scene;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `lamina run`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file (TOML). Without it, the built-in default scene (or, with --resume, the run
    /// folder's scene.toml).
    pub scene: Option<PathBuf>,
    /// Output folder (default runs/<scene>-<date-time>).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Override a scene key, e.g. --set ca=0.3 --set flow.kind=biaxial (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Continue the run in --out (required) from its latest checkpoint.
    #[arg(long, requires = "out")]
    pub resume: bool,
    /// Overwrite the lamina files in a non-empty --out folder.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Print the scene as TOML and exit: the keys it sets, the defaults as comments, and the
    /// values derived from the mesh (kappa, dt, ...) as comments naming their rules; the file
    /// reruns the same physics, and with another mesh the derived values follow their rules.
    #[arg(long)]
    pub print_scene: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `YYYYmmdd-HHMMSS` in UTC.
/// The output folder of a command given no `--out`: `runs/<scene stem, or default><tag>-<UTC
/// time>` (`tag`: `""` for `run`, `"-steady"` for `steady`).
pub(super) fn default_out(scene: Option<&std::path::Path>, tag: &str) -> PathBuf {
    let stem =
        scene.and_then(|p| p.file_stem()).map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "default".into());
    PathBuf::from("runs").join(format!("{stem}{tag}-{}", utc_stamp()))
}

pub(super) fn utc_stamp() -> String {
    lamina::provenance::utc_stamp(std::time::SystemTime::now())
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let scene = match (&a.scene, a.resume, &a.out) {
        (Some(p), _, _) => Scene::from_file(p, &a.set)?,
        (None, true, Some(out)) => {
            let p = out.join("scene.toml");
            Scene::from_file(&p, &a.set).with_context(|| format!("--resume without a scene reads {}", p.display()))?
        }
        (None, true, None) => anyhow::bail!("--resume needs --out DIR (the run folder to continue)"),
        (None, false, _) => Scene::builtin(&a.set)?,
    };
    if a.print_scene {
        let mut s = scene.clone();
        let mesh = s.build_mesh()?;
        s.check_rules(mesh.l_min())?;
        s.resolve(mesh.l_min());
        print!("{}", s.to_toml());
        return Ok(());
    }
    let threads = super::init_threads(a.threads)?;
    let out = a.out.clone().unwrap_or_else(|| default_out(a.scene.as_deref(), ""));
    let interrupt = super::install_interrupt()?;
    let opts = RunOptions { out: out.clone(), resume: a.resume, force: a.force, interrupt: Some(interrupt) };
    if scene.output.checkpoint_every == 0.0 && !a.quiet {
        eprintln!(
            "note: output.checkpoint_every = 0: the only checkpoint is written at the end (or on SIGINT/SIGTERM); a run killed otherwise (kill -9, a crash, a power cut) cannot be resumed"
        );
    }

    let quiet = a.quiet;
    // progress towards the stop that will come: t_max, or the steady-state residual test
    // (super::progress: fraction, ETA)
    let steady_tol = scene.stop.steady_tol;
    let mut display = super::progress::Display::new(quiet);
    let start = Instant::now();
    let mut t_max = 1.0;
    let mut t0 = 0.0;
    let mut r0: f64 = 0.0;
    let mut state = String::new();
    let mut on_progress = |p: Progress<'_>| match p {
        Progress::Start { t0: s, t_max: tm, n_nodes, describe } => {
            t_max = tm;
            t0 = s;
            display.line(&format!(
                "lamina run: {} nodes, {describe}, {threads} threads, t = {s} .. {tm}, output in {}",
                n_nodes,
                out.display()
            ));
        }
        Progress::Row(o) => {
            let f_t = (o.t - t0) / (t_max - t0).max(1e-300);
            r0 = r0.max(o.resid);
            let f_r = super::progress::log_fraction(r0, o.resid, steady_tol);
            let towards = match f_r {
                Some(f) if f > f_t => format!("steady at resid {steady_tol:.0e}"),
                _ => format!("t_max {t_max}"),
            };
            display.set(Some(f_t.max(f_r.unwrap_or(0.0))), "");
            state = format!("towards {towards}{}", display.eta().map(|e| format!(", {e}")).unwrap_or_default());
            let msg = format!("t {:.3}/{t_max}  l {:.4}  resid {:.1e}  {state}", o.t, o.l, o.resid);
            display.set(None, &msg);
        }
        Progress::Warning(w) => display.line(&format!("warning: {w}")),
        Progress::Note(n) => display.line(&format!("note: {n}")),
        Progress::Checkpoint(o) => {
            if !display.has_bar() && !quiet {
                eprintln!(
                    "[{:>7.1} s] t = {:.3}  l = {:.5}  area = {:.4}  resid = {:.3e}  steps {}  ({state})",
                    start.elapsed().as_secs_f64(),
                    o.t,
                    o.l,
                    o.area,
                    o.resid,
                    o.step
                );
            }
        }
    };
    let summary = run_scene(scene, &opts, &mut on_progress);
    display.finish();
    let summary = summary?;
    let dir = summary.out.display();
    println!(
        "outcome: {} ({})\n  t = {:.4}, l = {:.5}, steps {} ({} rejected), wall time {:.1} s\n  outputs in {dir}/: observables.csv, sheet.pvd (ParaView), manifest.json, checkpoint.json",
        summary.outcome.as_str(),
        summary.message,
        summary.t,
        summary.last.l,
        summary.steps,
        summary.rejected_steps,
        summary.wall_time_s
    );
    if summary.outcome == Outcome::Interrupted {
        eprintln!("{}", summary.message);
        let sig = opts.interrupt.as_ref().map(|f| f.load(std::sync::atomic::Ordering::SeqCst)).unwrap_or(0);
        std::process::exit(128 + sig as i32);
    }
    if summary.outcome == Outcome::Failed {
        anyhow::bail!("the run failed: {} (everything up to the failure is in {dir})", summary.message);
    }
    Ok(())
}
