//! `lamina steady [SCENE.toml] [--out DIR] [--set KEY=VALUE]... [--tol 1e-10] [--eigs 3]
//! [--eig-threshold -0.05] [--modes N]`
//!
//! A steady state by Newton–Krylov from the scene's initial state (`init.*`, including
//! `init.from`), see `lamina::solve::newton`. Writes the run folder of `lamina::run::steady` plus
//! `newton.csv` (one row per accepted step: iteration, relative residual, GMRES iterations, ...).
//!
//! Every steady state gets a stability verdict by default (`--eigs 0` turns it off): every
//! eigenvalue of the Jacobian (shape subspace) right of `--eig-threshold` (and at least `--eigs`
//! of them) by `lamina::solve::eigs::rightmost_eigenvalues`, in `eigenvalues.csv` (each with its
//! residual with the true operator) and the manifest (`eigenvalues`: values, `certainty`, work,
//! wall time), with the verdict (`lamina::solve::eigs::Verdict`: `stable` / `unstable` with the
//! count / `unknown`, whether the count is certain and how it was obtained, neutral modes and the
//! disc's mesh-made material-rotation mode apart as `rotation_mode`), the same definition as
//! `lamina continue`'s `unstable` and `lamina collect`'s `stability`, printed as `stability: ...`.
//! The outcome line says `steady, stable`, `steady, unstable` or `steady, unknown`: a state with
//! unstable modes is never printed as just "steady". The element quality of the final state
//! (`lamina::model::mesh::StateQuality`: extreme angles, folded and inverted triangles) is printed
//! and written (`element_quality`) beside it, so a mesh-artefact state is recognisable. The
//! manifest has `newton_wall_time_s` and `eigenvalues_wall_time_s`, the verdict's cost beside the
//! solve's. `--modes N` writes the N rightmost eigenvectors on the final frame as point data
//! (`mode_K`: the displacement field, real part; `mode_K_imag` for a complex pair;
//! `mode_K_growth_rate`: the eigenvalue's real part at every point) and their eigenvalues as
//! field data (`mode_K_growth_rate`, `mode_K_frequency`, `mode_K_residual`, `mode_K_unstable`, ...:
//! `write_modes`).
//! `observables.csv` has two rows: the start (`step` 0)
//! and the final state (`step` = Newton steps; `t` is 0 in both: no physical time passes).
//! `--out` defaults to `runs/<scene name>-steady-<UTC date-time>` (`default` without a scene), as
//! `lamina run`'s.
//!
//! The manifest is written at the start (`status: "running"`) and at the end (`finished`). SIGINT
//! or SIGTERM stop Newton before its next step: the last iterate is written (frame, checkpoint,
//! observables), the eigenvalues are skipped, the manifest says `status: "interrupted"` and the
//! exit status is 128 + the signal; the message names the command that goes on from that iterate
//! (`init.from`; there is no `--resume`). A signal during the eigenvalue solve takes effect when
//! it ends; a second signal (more than a second after the first,
//! `cli::DUPLICATE_SIGNAL_MS`) exits at once with status 128 + signal.
//! Exit status 0 for the outcomes `steady` and `no_steady`, 1 for errors.

use anyhow::Context;
use lamina::io::csv::num;
use lamina::io::folder::Status;
use lamina::model::mesh::StateQuality;
use lamina::model::observables::Observables;
use lamina::run::manifest::{SteadyEigenvalues, SteadyManifest, SteadyResult};
use lamina::run::steady::{prepare, Folder};
use lamina::run::steady_state::{solve_steady, Stability, SteadyState, SteadyStateOptions};
use lamina::scene::Scene;
use lamina::solve::newton::{self, NewtonRecord};
use lamina::Vec3;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `lamina steady`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file (TOML); without it the built-in default scene.
    pub scene: Option<PathBuf>,
    /// Output folder (default runs/<scene>-steady-<date-time>).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Override a scene key (repeatable), as in `lamina run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Overwrite the lamina files in a non-empty --out folder.
    #[arg(long)]
    pub force: bool,
    /// Relative residual |G| / |v_inf| to reach (default 1e-10; with the FMM at `hydro.tol` tau,
    /// at least 0.1 tau, the accuracy the FMM resolves).
    #[arg(long)]
    pub tol: Option<f64>,
    /// Newton (pseudo-transient) steps allowed.
    #[arg(long, default_value_t = 200)]
    pub max_iter: usize,
    /// First pseudo-time step (default: 0.3 from the flat rest state, 0.1 from any other start).
    #[arg(long)]
    pub dt0: Option<f64>,
    /// Stability at the steady state: every eigenvalue right of --eig-threshold is computed,
    /// and at least this many listed (0: no stability).
    #[arg(long, default_value_t = 3)]
    pub eigs: usize,
    /// The threshold of the stability computation: every eigenvalue with a larger real part is
    /// computed (must be negative: the verdict needs all eigenvalues right of 0).
    #[arg(long, default_value_t = lamina::solve::eigs::DEFAULT_THRESHOLD, allow_negative_numbers = true)]
    pub eig_threshold: f64,
    /// Write the N rightmost eigenvectors as point data on the final frame (`mode_K`: the
    /// displacement field, real part, unit 2-norm; `mode_K_imag` for a complex pair;
    /// `mode_K_growth_rate`: its eigenvalue's real part at every point) and their eigenvalues
    /// as field data (`mode_K_growth_rate`, `mode_K_frequency`, `mode_K_residual`,
    /// `mode_K_unstable`), for ParaView.
    #[arg(long, default_value_t = 0)]
    pub modes: usize,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The flags' checks (before anything is read or written).
fn check_args(a: &Args) -> anyhow::Result<()> {
    if let Some(t) = a.tol {
        if !(t > 0.0 && t < 1.0) {
            anyhow::bail!("--tol {t}: must be in (0, 1)");
        }
    }
    if a.eig_threshold.is_nan() || a.eig_threshold >= 0.0 || a.eig_threshold <= -1e3 {
        anyhow::bail!("--eig-threshold {}: must be a negative number (above -1000)", a.eig_threshold);
    }
    if a.modes > 0 && a.eigs == 0 {
        anyhow::bail!("--modes {} with --eigs 0: modes need the eigenvalues (drop --eigs 0)", a.modes);
    }
    if let Some(d) = a.dt0 {
        if !(d > 0.0 && d.is_finite()) {
            anyhow::bail!("--dt0 {d}: must be a positive number");
        }
    }
    Ok(())
}

pub fn main(a: Args) -> anyhow::Result<()> {
    check_args(&a)?;
    let scene = match &a.scene {
        Some(p) => Scene::from_file(p, &a.set)?,
        None => Scene::builtin(&a.set)?,
    };
    let threads = super::init_threads(a.threads)?;
    let out = a.out.clone().unwrap_or_else(|| super::run::default_out(a.scene.as_deref(), "-steady"));
    let interrupt = super::install_interrupt()?;
    let wall = Instant::now();
    let mut p = prepare(scene)?;
    let mut folder = open_folder(&a, &mut p, &out, threads)?;
    let n = p.mesh.nodes.len();
    let floor = p.residual_floor();
    if let (Some(t), false) = (a.tol, a.quiet) {
        if t < floor {
            eprintln!(
                "warning: --tol {t:e} is below what {} resolves (about {floor:.0e}): Newton may stall there",
                p.sys.mobility().describe()
            );
        }
    }
    let opts = SteadyStateOptions {
        tol: a.tol,
        max_iter: a.max_iter,
        dt0: a.dt0,
        eigs: if a.eigs > 0 { a.eigs.max(a.modes) } else { 0 },
        eig_threshold: a.eig_threshold,
        interrupt: Some(interrupt.clone()),
    };
    let tol = opts.tol.unwrap_or_else(|| p.steady_options().tol);
    if tol > newton::TOL && a.tol.is_none() && !a.quiet {
        eprintln!("  tolerance {tol:.0e} (the FMM's accuracy; --tol to change)");
    }
    let mut st = solve_with_log(&mut p, &opts, &out, a.quiet)?;
    let x = &st.x;
    folder.frame(&mut p, x, st.newton_steps as f64)?;
    folder.checkpoint(&p, x)?;
    let mut csv = String::new();
    for line in [Observables::csv_header(), st.first.csv_row(), st.last.csv_row()] {
        csv.push_str(&line);
        csv.push('\n');
    }
    folder.write_text("observables.csv", &csv)?;

    // element quality of the final state, beside it (a mesh-artefact state shows here)
    let quality = StateQuality::of(&p.mesh.tris, x);
    let (outcome, newton_wall) = (st.outcome(), st.newton_wall_time_s);
    let stability = match st.stability.take() {
        Some(Ok(s)) => Some(s),
        Some(Err(e)) => return Err(e.into()),
        None => None,
    };
    let eig_json = match &stability {
        Some(s) => Some(write_stability(&a, &mut folder, &mut p, x, s)?),
        None => None,
    };
    let verdict = stability.as_ref().map(|s| &s.verdict);
    let eig_wall = stability.as_ref().map(|s| s.wall_time_s);
    let sig = interrupt.load(std::sync::atomic::Ordering::SeqCst);
    let result = SteadyResult {
        outcome: outcome.to_string(),
        message: st.message.clone(),
        n_nodes: n,
        n_tris: p.mesh.tris.len(),
        l_min: p.l_min,
        l_rest: p.l_rest,
        residual: st.residual,
        tol: st.tol,
        lambda: st.lambda,
        phase: p.phase,
        newton_steps: st.newton_steps,
        gmres_iterations: st.gmres_iterations,
        mobility_applications: st.mobility_applications,
        eigenvalues: eig_json,
        unstable: verdict.map(|v| v.unstable),
        stability: verdict.cloned(),
        element_quality: quality.clone(),
        newton_wall_time_s: newton_wall,
        eigenvalues_wall_time_s: eig_wall,
        wall_time_s: wall.elapsed().as_secs_f64(),
        last: st.last.clone(),
    };
    let status = if sig == 0 { Status::Finished } else { Status::Interrupted };
    SteadyManifest::new(status, p.scene.clone(), threads, p.sys.mobility().describe(), true, Some(result))
        .write(&out)?;
    print_summary(&a, &st, verdict, eig_wall, &quality, wall.elapsed().as_secs_f64(), &out);
    if sig != 0 {
        eprintln!(
            "steady: interrupted by signal {sig} after {} Newton steps; the last iterate is in {}/checkpoint.json. Go on from it with: {}",
            st.newton_steps,
            out.display(),
            go_on_command(&a, &p.scene, &out)
        );
        std::process::exit(128 + sig as i32);
    }
    Ok(())
}

/// The run folder at the start: `scene.toml`, a manifest (`status: "running"`, so that a killed
/// solve's folder says what it was) and the first frame (the initial state); the header line.
fn open_folder(
    a: &Args,
    p: &mut lamina::run::steady::Prepared,
    out: &std::path::Path,
    threads: usize,
) -> anyhow::Result<Folder> {
    let mut folder = Folder::create_without_resume(out, a.force)?;
    folder.write_text("scene.toml", &p.scene.to_toml())?;
    SteadyManifest::new(Status::Running, p.scene.clone(), threads, p.sys.mobility().describe(), false, None)
        .write(out)?;
    let x0 = p.x0.clone();
    folder.frame(p, &x0, 0.0)?;
    if !a.quiet {
        eprintln!(
            "lamina steady: {} nodes, {}, {threads} threads, Ca = {}, output in {}",
            p.mesh.nodes.len(),
            p.sys.mobility().describe(),
            p.scene.ca,
            out.display()
        );
        if let Some(note) = &p.init_note {
            eprintln!("  {note}");
        }
    }
    Ok(folder)
}

/// The outcome lines: a state with unstable modes is never printed as just "steady".
fn print_summary(
    a: &Args,
    st: &SteadyState,
    verdict: Option<&lamina::solve::eigs::Verdict>,
    eig_wall: Option<f64>,
    quality: &StateQuality,
    wall_s: f64,
    out: &std::path::Path,
) {
    let (outcome, newton_wall) = (st.outcome(), st.newton_wall_time_s);
    let stability = match verdict {
        Some(v) => format!(
            "\n  stability (eigenvalues.csv; {:.2} s beside {newton_wall:.2} s of Newton): {}",
            eig_wall.unwrap_or(0.0),
            v.describe()
        ),
        None if a.eigs > 0 && st.converged => "\n  stability: unknown (interrupted)".to_string(),
        None if a.eigs > 0 => "\n  stability: not computed (no steady state)".to_string(),
        None if st.converged => "\n  stability: unknown (not computed: --eigs 0)".to_string(),
        None => String::new(),
    };
    let shown = match (verdict, outcome) {
        (Some(v), "steady") => format!("steady, {}", v.verdict.as_str()),
        (None, "steady") => "steady, stability unknown".to_string(),
        _ => outcome.to_string(),
    };
    println!(
        "outcome: {shown} ({})\n  l = {:.6}, residual {:.3e}, {} Newton steps, {} GMRES iterations, {} mobility applications, wall time {wall_s:.2} s{stability}\n  {}\n  outputs in {}/: newton.csv, observables.csv, sheet.pvd, manifest.json, checkpoint.json",
        st.message,
        st.last.l,
        st.residual,
        st.newton_steps,
        st.gmres_iterations,
        st.mobility_applications,
        quality.describe(),
        out.display()
    );
}

/// [`solve_steady`] with its log: a `newton.csv` row per Newton step, and the progress (a line
/// per step, and on a terminal a bar: the residual's way down to the tolerance).
fn solve_with_log(
    p: &mut lamina::run::steady::Prepared,
    opts: &SteadyStateOptions,
    out: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<SteadyState> {
    let tol = opts.tol.unwrap_or_else(|| p.steady_options().tol);
    let npath = out.join("newton.csv");
    let mut ncsv = std::io::BufWriter::new(
        std::fs::File::create(&npath).with_context(|| format!("{}: cannot create", npath.display()))?,
    );
    writeln!(ncsv, "{}", NewtonRecord::CSV_HEADER)?;
    let mut io_err: Option<std::io::Error> = None;
    let mut display = super::progress::Display::new(quiet);
    let mut r0: f64 = 0.0;
    let mut on_iter = |r: &NewtonRecord| {
        if let Err(e) = writeln!(ncsv, "{}", r.csv_row()).and_then(|_| ncsv.flush()) {
            io_err.get_or_insert(e);
        }
        r0 = r0.max(r.residual);
        display.set(
            super::progress::log_fraction(r0, r.residual, tol),
            &format!("Newton step {}  residual {:.2e} -> {tol:.0e}", r.iter, r.residual),
        );
        display.line(&format!(
            "  step {:>3}  residual {:.3e}  gmres {:>4}  dt {:.2e}  l {:.5}",
            r.iter, r.residual, r.gmres_iters, r.dt, r.l
        ));
    };
    let st = solve_steady(p, opts, &mut on_iter);
    display.finish();
    ncsv.flush()?;
    if let Some(e) = io_err {
        return Err(e).with_context(|| format!("{}: writing", npath.display()));
    }
    Ok(st?)
}

/// The eigenvectors `eigs` on the final frame (`--modes`), for ParaView: per mode `K` the point
/// arrays `mode_K` (the real part, a 3-vector per node: the displacement field, mean-free, unit
/// 2-norm over all `3N` components), `mode_K_imag` (the imaginary part on the same scale; complex
/// pairs only) and `mode_K_growth_rate` (the eigenvalue's real part at every point, to colour by),
/// and the field data `mode_K_growth_rate`, `mode_K_frequency` (real and imaginary part of the
/// eigenvalue), `mode_K_residual`, `mode_K_unstable` (1 when the verdict counts it, 0 for a
/// stable, neutral or material-rotation mode), `mode_K_out_of_plane`, `mode_K_material_rotation`
/// (as in `eigenvalues.csv`) and `modes` (their number).
fn write_modes(
    folder: &mut Folder,
    p: &mut lamina::run::steady::Prepared,
    x: &[Vec3],
    eigs: &[lamina::solve::eigs::Eig],
) -> anyhow::Result<()> {
    let n = x.len();
    let to3 = |k: usize, what: &str, v: &[f64]| -> anyhow::Result<Vec<Vec3>> {
        if v.len() != 3 * n {
            anyhow::bail!("mode {k}: its {what} has {} values for {n} nodes (not written)", v.len());
        }
        Ok(v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
    };
    let mut fields = Vec::with_capacity(eigs.len());
    for (k, e) in eigs.iter().enumerate() {
        let im = if e.im != 0.0 { Some(to3(k, "imaginary part", &e.vector_im)?) } else { None };
        fields.push((to3(k, "eigenvector", &e.vector)?, im, vec![e.re; n]));
    }
    let names: Vec<[String; 3]> = (0..eigs.len())
        .map(|k| [format!("mode_{k}"), format!("mode_{k}_imag"), format!("mode_{k}_growth_rate")])
        .collect();
    let mut extra = Vec::new();
    for (k, (re, im, rate)) in fields.iter().enumerate() {
        extra.push(lamina::io::vtk::Array::vec3(&names[k][0], re));
        if let Some(im) = im {
            extra.push(lamina::io::vtk::Array::vec3(&names[k][1], im));
        }
        extra.push(lamina::io::vtk::Array::scalar(&names[k][2], rate));
    }
    let keys: Vec<[String; 5]> = (0..eigs.len())
        .map(|k| {
            ["frequency", "residual", "unstable", "out_of_plane", "material_rotation"].map(|w| format!("mode_{k}_{w}"))
        })
        .collect();
    let mut field: Vec<(&str, f64)> = vec![("modes", eigs.len() as f64)];
    for (k, e) in eigs.iter().enumerate() {
        let [f, r, u, z, m] = &keys[k];
        field.push((&names[k][2], e.re));
        field.extend([
            (f.as_str(), e.im),
            (r.as_str(), e.residual),
            (u.as_str(), f64::from(u8::from(e.is_unstable()))),
            (z.as_str(), e.out_of_plane),
            (m.as_str(), e.material_rotation),
        ]);
    }
    folder.rewrite_last_frame(p, x, &field, extra)?;
    Ok(())
}

/// `eigenvalues.csv`, the modes on the final frame (`--modes`), the printed eigenvalues, and
/// the manifest's `eigenvalues` entry.
fn write_stability(
    a: &Args,
    folder: &mut Folder,
    p: &mut lamina::run::steady::Prepared,
    x: &[Vec3],
    s: &Stability,
) -> anyhow::Result<SteadyEigenvalues> {
    let (sp, v) = (&s.spectrum, &s.verdict);
    let eigs = &sp.eigs;
    let mut text = String::from("k,re,im,residual,ritz_residual,neutral,converged,out_of_plane,material_rotation\n");
    for (k, e) in eigs.iter().enumerate() {
        text.push_str(&format!(
            "{k},{},{},{},{},{},{},{},{}\n",
            num(e.re),
            num(e.im),
            num(e.residual),
            num(e.ritz_residual),
            e.neutral,
            e.converged,
            num(e.out_of_plane),
            num(e.material_rotation)
        ));
    }
    folder.write_text("eigenvalues.csv", &text)?;
    if a.modes > 0 {
        write_modes(folder, p, x, &eigs[..a.modes.min(eigs.len())])?;
    }
    if !a.quiet {
        eprintln!(
            "  eigenvalues (every one right of {}, and at least {}): {}",
            sp.threshold,
            a.eigs,
            eigs.iter()
                .map(|e| {
                    format!(
                        "{:.5}{:+.5}i (residual {:.1e}, out of plane {:.2}, material rotation {:.2})",
                        e.re, e.im, e.residual, e.out_of_plane, e.material_rotation
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(SteadyEigenvalues {
        values: eigs.clone(),
        stats: sp.stats.clone(),
        certainty: sp.certainty.clone(),
        radius: sp.radius.is_finite().then_some(sp.radius),
        sigma: sp.sigma,
        threshold: sp.threshold,
        unstable: v.unstable,
        stable: v.stable,
        rotation_mode: v.rotation_mode.clone(),
        wall_time_s: s.wall_time_s,
    })
}

/// The command that starts a new steady solve from the state in the run folder `dir`: the same
/// scene and `--set`s, `init.from = dir`, and the `init.*` perturbations that were applied to
/// reach that state reset (`init.from` applies them again on top of it).
fn go_on_command(a: &Args, scene: &Scene, dir: &std::path::Path) -> String {
    let q = |s: &str| {
        if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c)) {
            s.to_string()
        } else {
            format!("'{}'", s.replace('\'', "'\\''"))
        }
    };
    let mut cmd = vec!["lamina".to_string(), "steady".to_string()];
    if let Some(s) = &a.scene {
        cmd.push(q(&s.display().to_string()));
    }
    for s in a.set.iter().filter(|s| !s.trim_start().starts_with("init.")) {
        cmd.push("--set".into());
        cmd.push(q(s));
    }
    cmd.push("--set".into());
    cmd.push(q(&format!("init.from={}", dir.display())));
    // the folder holds an interrupted solve's last iterate, not a finished state: init.from
    // refuses such a source unless told to take it
    cmd.push("--set".into());
    cmd.push("init.allow_unfinished=true".into());
    let d = lamina::scene::InitSpec::default();
    if scene.init.stretch != d.stretch {
        cmd.push("--set".into());
        cmd.push(q("init.stretch=[1, 1, 1]"));
    }
    if scene.init.rotate != d.rotate {
        cmd.push("--set".into());
        cmd.push(q("init.rotate=[0, 0, 0]"));
    }
    if scene.init.noise != d.noise {
        cmd.push("--set".into());
        cmd.push(q("init.noise=0"));
    }
    if a.eigs != 3 {
        cmd.push("--eigs".into());
        cmd.push(a.eigs.to_string());
    }
    if a.eig_threshold != lamina::solve::eigs::DEFAULT_THRESHOLD {
        cmd.push(format!("--eig-threshold={}", a.eig_threshold));
    }
    if a.modes > 0 {
        cmd.push("--modes".into());
        cmd.push(a.modes.to_string());
    }
    cmd.join(" ")
}
