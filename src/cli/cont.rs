//! `lamina continue [SCENE.toml] --param ca --from A --to B --out DIR [--ds DS] [--eigs N] [--resume]`
//!
//! Follows a branch of steady states in a scene key (`ca`, `c`, `kb`, `hydro.alpha`) by
//! pseudo-arclength continuation (`lamina::solve::continuation`): a Newton steady state at
//! `--from` (from the scene's initial state), then steps towards `--to` through folds, until the
//! parameter leaves `[from, to]`, `--max-points` is reached, or the sheet stretches beyond
//! `stop.max_stretch`. Writes `branch.csv` (one row per point: `param, l, lx, ly, lz, dmax, area,
//! e_elastic, e_bending, unstable` (the count of the stability verdict `lamina::solve::eigs::Verdict`,
//! the same as `lamina steady --eigs` prints; empty without eigenvalues), then with `--eigs N > 0` `unstable_in_plane` (the unstable
//! eigenvectors mostly in the x-y plane), `unstable_shape` (those, less the disc's near-neutral
//! material-rotation mode: see `Prepared::material_rotation_generator`) and per eigenvalue
//! `eigK_re, eigK_im, eigK_oop` (out-of-plane share of the eigenvector), `eigK_rot` (overlap with
//! the material rotation); then `residual, ds, newton, gmres, fold, branch, branch_point`, and
//! the asymmetries `mirror_x, mirror_y, mirror_z` (`lamina::model::observables`; the tilted rectangle
//! of the paper's Fig. 10 has `mirror_y > 0`)),
//! `manifest.json` (`"folds"`, `"branch_points"`, with eigenvalues `"hopf_points"`:
//! `lamina::solve::continuation::HopfRecord`, and `state`: the file `hopf_K.json` holding a
//! located Hopf point's state, a checkpoint that `init.from` reads, `Folder::save_hopf_states`),
//! a frame per point in `sheet.pvd` (its "time" the point's index; field data the parameter,
//! `l`, `branch` and, where known, `unstable`, as in the row), `branch.svg`
//! (l against the parameter, stable solid, unstable dashed) and `checkpoint.json` (the last
//! point). The rows, frames and checkpoint are written as each point is accepted (`branch.svg`
//! and the final manifest at the end): a failed or killed continuation keeps its points (manifest `status`: `running`, then `finished`, `failed` or, after SIGINT / SIGTERM,
//! which stop it after the current point, `interrupted`).
//!
//! Resume: after each point's row, `continue-state.json` is written (atomically): the options,
//! the scene hash, the number of rows it covers, and where the continuation stands (the last
//! point of the branch being followed with its tangent and next step, the branch point
//! candidates not yet located, the branches still to follow, the folds and branch points so
//! far). `--resume --out DIR` (the scene: the one given, or `DIR/scene.toml`) refuses other
//! options or another scene, drops rows (and frames) written after the state (by a `kill -9`
//! between the two), computes the saved points' eigenvalues again (the same: the solve is
//! deterministic) and goes on, so the finished `branch.csv` is the uninterrupted one's.
//!
//! Refused before anything is written: step sizes that are not finite and positive, `--ds`
//! below the corrector's smallest step (`ContOptions::ds_min`, 1e-6) or above `--ds-max`,
//! `--ds-max` longer than the whole branch can be (the larger of `|to - from|` and
//! `stop.max_stretch * l_rest`); `--from` / `--to` outside the parameter's domain
//! (`lamina::run::steady::check_param`: `ca > 0`, `c >= 0`, `kb >= 0`, `hydro.alpha > 0` with the
//! Brinkman kernel only); `--branches` above 1 with `--eigs 0` (branch points are found by
//! eigenvalues; without `--branches`, `--eigs 0` follows one branch).
//!
//! Branch points: with `--eigs N > 0`, a change of the unstable count without a fold (or, in a
//! step with a fold, a real eigenvalue crossing besides the fold's own) is located
//! (`Continuation::locate_branch_point`: the crossing eigenvalue by regula falsi) and written
//! as a `branch_point` row (`branch_point = 1`; `kind: "branch_point"` in the manifest, with the
//! critical eigenvalue), or kept as a `branch_point_candidate` when no real eigenvalue crossing
//! is found. At each located one, up to `--branches` in all, the new branch is entered along the
//! critical eigenvector (`Continuation::switch_branch`) and followed like the first; its rows
//! have `branch = 1, 2, ...` (in the order found), and each branch gets up to `--max-points`.
//!
//! The continuation itself is the library's (`lamina::solve::continuation::follow_branches` on
//! `lamina::run::problem::SheetProblem`); this file parses, and its `Rows` observer writes the rows,
//! frames, checkpoint and resume state and prints. With `--fold-curve --param2 P2 --to2 C` the
//! fold curve in two parameters and its cusp are computed instead (`super::fold_curve`).

use anyhow::Context;
use lamina::io::csv::num;
use lamina::io::folder::{FolderLock, Status};
use lamina::io::plot::{Plot, Series};
use lamina::run::manifest::{ContinueManifest, ContinueSection, HopfEntry};
use lamina::run::problem::SheetProblem;
use lamina::run::steady::{check_param, get_param, prepare, Folder, ParamAxis, Prepared};
use lamina::scene::Scene;
use lamina::solve::continuation::{
    follow_branches, BranchSet, Candidate, ContOptions, Event, HopfRecord, Observer, ObserverError, Point, PointKind,
    Progress, Special, Start, State, Tangent,
};
use lamina::solve::eigs::{unstable_in_plane_count, unstable_shape_count, Verdict};
use lamina::solve::problem::SteadyProblem;
use lamina::Vec3;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::Ordering::SeqCst;
use std::time::Instant;

/// Arguments of `lamina continue`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file (TOML); without it the built-in default scene (or, with --resume, the
    /// folder's scene.toml).
    pub scene: Option<PathBuf>,
    /// The scene key to follow: ca, c, kb or hydro.alpha (Brinkman kernel only).
    #[arg(long)]
    pub param: String,
    /// Start value (default: the scene's).
    #[arg(long)]
    pub from: Option<f64>,
    /// End value.
    #[arg(long)]
    pub to: f64,
    /// Output folder: branch.csv, branch.svg, sheet.pvd with a frame per point, manifest.json,
    /// checkpoint.json, continue-state.json (required).
    #[arg(long, short)]
    pub out: PathBuf,
    /// First arclength step (finite, at least the corrector's smallest step 1e-6, at most
    /// --ds-max).
    #[arg(long, default_value_t = 0.02)]
    pub ds: f64,
    /// Largest arclength step (finite; at most the larger of |to - from| and
    /// stop.max_stretch * l_rest, the whole branch).
    #[arg(long, default_value_t = 0.3)]
    pub ds_max: f64,
    /// Points per branch, at most.
    #[arg(long, default_value_t = 200)]
    pub max_points: usize,
    /// Branches to follow, at most: the first, and one more for each located branch point
    /// (symmetry-breaking pitchfork) switched at. Needs `--eigs` > 0 above 1. Default: 2 with
    /// eigenvalues, 1 (no switching) with `--eigs 0`.
    #[arg(long)]
    pub branches: Option<usize>,
    /// Rightmost eigenvalues per point (0: no stability).
    #[arg(long, default_value_t = 3)]
    pub eigs: usize,
    /// In-plane eigenvalues only: for a branch of flat states (z = 0 exactly, e.g. from a flat
    /// start), where in- and out-of-plane modes decouple; follows an in-plane branch point when
    /// out-of-plane modes crowd the rightmost eigenvalues. Out-of-plane stability is then not
    /// computed, and `unstable` counts in-plane modes only.
    #[arg(long)]
    pub eigs_in_plane: bool,
    /// Threads (default: all cores); results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Override a scene key (repeatable), e.g. --set c=2e-5 (see `lamina scene keys`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Overwrite the lamina files in a non-empty --out folder.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Go on with the interrupted (or killed) continuation in --out from its last accepted
    /// point, with the same options (refused if they or the scene differ).
    #[arg(long)]
    pub resume: bool,
    /// No progress lines (errors and the final summary stay).
    #[arg(long, short)]
    pub quiet: bool,
    /// Follow the fold curve in --param and --param2 from a fold of the first branch, through
    /// its cusp (where two folds meet and bistability ends): writes fold_curve.csv,
    /// fold_curve.svg and the cusp in manifest.json (see `lamina::solve::fold_curve`).
    #[arg(long, conflicts_with = "resume")]
    pub fold_curve: bool,
    /// The fold curve's second parameter (ca, c, kb or hydro.alpha; not --param); it starts at
    /// the scene's value (set it with --set).
    #[arg(long, requires = "fold_curve")]
    pub param2: Option<String>,
    /// Where the fold curve's second parameter goes (it ends where the parameter leaves the
    /// range between its start and --to2).
    #[arg(long, requires = "fold_curve")]
    pub to2: Option<f64>,
    /// The fold curve's first step in its chart (the null-direction displacement, RMS per node,
    /// against --param2 over the range |to2 - start|).
    #[arg(long, default_value_t = 0.05)]
    pub ds2: f64,
    /// The fold curve's largest step.
    #[arg(long, default_value_t = 0.2)]
    pub ds2_max: f64,
    /// Which fold of the first branch the fold curve starts from (0: the first met).
    #[arg(long, default_value_t = 0)]
    pub fold: usize,
}

/// The options a resumed continuation must share with the one it goes on with.
type Opts = lamina::run::manifest::BranchOptions;

/// The options of this invocation (the start value and branch count resolved).
fn opts_of(a: &Args, from: f64, branches: usize) -> Opts {
    Opts {
        param: a.param.clone(),
        from,
        to: a.to,
        ds: a.ds,
        ds_max: a.ds_max,
        max_points: a.max_points,
        branches,
        eigs: a.eigs,
        eigs_in_plane: a.eigs_in_plane,
    }
}

/// The file that holds what a resume needs, written after each accepted point.
const STATE_FILE: &str = "continue-state.json";
const STATE_FORMAT: &str = "lamina-continue-state";

/// A state as [`STATE_FILE`] keeps it (node positions as triples).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct SavedState {
    x: Vec<Vec3>,
    lam: f64,
    p: f64,
}

/// A point as [`STATE_FILE`] keeps it; its eigenvalues are computed again on resume (the same
/// values: the eigensolver is deterministic).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct SavedPoint {
    state: SavedState,
    tangent: Tangent,
    residual: f64,
    newton: usize,
    gmres: usize,
    ds: f64,
    branch: usize,
}

impl SavedPoint {
    fn of(p: &Point) -> SavedPoint {
        SavedPoint {
            state: SavedState { x: SheetProblem::positions(&p.state.x).to_vec(), lam: p.state.lam, p: p.state.p },
            tangent: p.tangent.clone(),
            residual: p.residual,
            newton: p.newton,
            gmres: p.gmres,
            ds: p.ds,
            branch: p.branch,
        }
    }
    /// The point, without its eigenvalues (the continuation computes them again).
    fn restore(self) -> Point {
        Point {
            state: State { x: SheetProblem::flat(&self.state.x), lam: self.state.lam, p: self.state.p },
            tangent: self.tangent,
            residual: self.residual,
            newton: self.newton,
            gmres: self.gmres,
            eigs: Vec::new(),
            unstable: None,
            ds: self.ds,
            fold: false,
            branch: self.branch,
            branch_point: false,
        }
    }
}

#[derive(serde::Serialize, serde::Deserialize)]
struct SavedCandidate {
    a: SavedPoint,
    b: SavedPoint,
    ds: f64,
    fold_null: Option<Vec<f64>>,
}

/// The state of a continuation after its last accepted point ([`STATE_FILE`]).
#[derive(serde::Serialize, serde::Deserialize)]
struct Saved {
    format: String,
    version: u32,
    options: Opts,
    scene_hash: String,
    /// Rows of `branch.csv` (and frames) that belong to this state; later ones are dropped on
    /// resume and computed again.
    rows: usize,
    created: usize,
    messages: Vec<String>,
    folds: Vec<Special>,
    bps: Vec<Special>,
    /// Hopf points so far.
    #[serde(default)]
    hopf: Vec<HopfRecord>,
    /// The branch being followed: its last point, the next step and its points so far.
    current: Option<(SavedPoint, f64, usize)>,
    candidates: Vec<SavedCandidate>,
    cand_branch: usize,
    todo: Vec<(SavedPoint, f64)>,
}

impl Saved {
    /// Where the continuation `work` stands after the `rows` points written so far.
    fn of(work: &Progress, options: &Opts, scene_hash: &str, rows: usize) -> Saved {
        Saved {
            format: STATE_FORMAT.into(),
            version: 1,
            options: options.clone(),
            scene_hash: scene_hash.into(),
            rows,
            created: work.created,
            messages: work.messages.clone(),
            folds: work.folds.clone(),
            bps: work.bps.clone(),
            hopf: work.hopf.clone(),
            current: work.current.as_ref().map(|(p, ds, n)| (SavedPoint::of(p), *ds, *n)),
            candidates: work
                .candidates
                .iter()
                .map(|c| SavedCandidate {
                    a: SavedPoint::of(&c.a),
                    b: SavedPoint::of(&c.b),
                    ds: c.ds,
                    fold_null: c.fold_null.clone(),
                })
                .collect(),
            cand_branch: work.cand_branch,
            todo: work.todo.iter().map(|(p, ds)| (SavedPoint::of(p), *ds)).collect(),
        }
    }

    /// The continuation's progress to resume from (its points' eigenvalues are computed again).
    fn into_progress(self) -> Progress {
        Progress {
            current: self.current.map(|(p, ds, n)| (p.restore(), ds, n)),
            candidates: self
                .candidates
                .into_iter()
                .map(|c| Candidate { a: c.a.restore(), b: c.b.restore(), ds: c.ds, fold_null: c.fold_null })
                .collect(),
            cand_branch: self.cand_branch,
            todo: self.todo.into_iter().map(|(p, ds)| (p.restore(), ds)).collect(),
            created: self.created,
            messages: self.messages,
            folds: self.folds,
            bps: self.bps,
            hopf: self.hopf,
        }
    }
}

/// A number as a user typed it: plain in the usual range, exponent form for the very large or
/// small (`1e300`, not 301 digits).
fn short(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The arclength step options: finite, positive, `ds_min <= ds <= ds_max`, and `ds_max` no
/// longer than the whole branch can be (`reach`: the larger of the parameter range and the
/// largest RMS displacement before `stop.max_stretch` ends it).
fn check_steps(ds: f64, ds_max: f64, ds_min: f64, reach: f64) -> anyhow::Result<()> {
    for (name, v) in [("--ds", ds), ("--ds-max", ds_max)] {
        if !(v.is_finite() && v > 0.0) {
            anyhow::bail!("{name} {v}: must be a finite positive number (an arclength step)");
        }
    }
    if ds < ds_min {
        anyhow::bail!("--ds {ds:e}: below the smallest step the corrector halves down to ({ds_min:e})");
    }
    if ds > ds_max {
        anyhow::bail!(
            "--ds {} --ds-max {}: need ds <= ds_max (raise --ds-max, or lower --ds)",
            short(ds),
            short(ds_max)
        );
    }
    if ds_max > reach {
        anyhow::bail!(
            "--ds-max {ds_max:e}: longer than the whole branch can be ({reach:.4}: the larger of |to - from| and the \
             RMS displacement stop.max_stretch * l_rest); use at most that"
        );
    }
    Ok(())
}

/// The scene of this invocation with the `--set` values `sets`: the file given, or with
/// `--resume` and none the folder's `scene.toml`, or the built-in one.
pub(super) fn read_scene(a: &Args, sets: &[String]) -> anyhow::Result<Scene> {
    Ok(match (&a.scene, a.resume) {
        (Some(p), _) => Scene::from_file(p, sets)?,
        (None, true) => {
            let p = a.out.join("scene.toml");
            Scene::from_file(&p, sets).with_context(|| format!("--resume without a scene reads {}", p.display()))?
        }
        (None, false) => Scene::builtin(sets)?,
    })
}

/// The columns of `branch.csv` (module docs).
fn branch_header(eigs: usize) -> String {
    let mut cols: Vec<String> = ["param", "l", "lx", "ly", "lz", "dmax", "area", "e_elastic", "e_bending", "unstable"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if eigs > 0 {
        cols.push("unstable_in_plane".into());
        cols.push("unstable_shape".into());
    }
    for k in 0..eigs {
        cols.push(format!("eig{k}_re"));
        cols.push(format!("eig{k}_im"));
        cols.push(format!("eig{k}_oop"));
        cols.push(format!("eig{k}_rot"));
    }
    cols.extend(
        ["residual", "ds", "newton", "gmres", "fold", "branch", "branch_point", "mirror_x", "mirror_y", "mirror_z"]
            .iter()
            .map(|s| s.to_string()),
    );
    cols.join(",")
}

/// `branch.csv` opened for appending rows: written afresh with its header, or, on resume, cut
/// to the rows of the saved state (a row written after it, by a run killed before it saved, is
/// dropped: it is computed again); with the plot points of the kept rows.
#[allow(clippy::type_complexity)]
fn open_branch_csv(
    folder: &Folder,
    header: &str,
    resume_rows: Option<usize>,
) -> anyhow::Result<(std::io::BufWriter<std::fs::File>, Vec<(f64, f64, bool, usize)>)> {
    let bpath = folder.dir.join("branch.csv");
    match resume_rows {
        None => {
            let mut f =
                std::io::BufWriter::new(std::fs::File::create(&bpath).with_context(|| format!("{}", bpath.display()))?);
            writeln!(f, "{header}")?;
            f.flush()?;
            Ok((f, Vec::new()))
        }
        Some(rows) => {
            let text = std::fs::read_to_string(&bpath).with_context(|| format!("--resume: {}", bpath.display()))?;
            let lines: Vec<&str> = text.lines().collect();
            if lines.first().copied() != Some(header) || lines.len() < 1 + rows {
                anyhow::bail!(
                    "--resume: {} has {} rows and another header than this continuation writes, or fewer rows than its \
                     saved state ({}): it was changed; start again (--force)",
                    bpath.display(),
                    lines.len().saturating_sub(1),
                    rows
                );
            }
            let kept = lines[..1 + rows].join("\n") + "\n";
            let plot_pts = plot_points(&lines[..1 + rows]);
            folder.write_text("branch.csv", &kept)?;
            let f = std::io::BufWriter::new(
                std::fs::OpenOptions::new()
                    .append(true)
                    .open(&bpath)
                    .with_context(|| format!("{}", bpath.display()))?,
            );
            Ok((f, plot_pts))
        }
    }
}

/// `branch.svg`: l against the parameter, one line per branch and stability segment (stable
/// solid, unstable dashed), branch points and folds marked.
fn write_branch_plot(
    path: &std::path::Path,
    param: &str,
    mut plot_pts: Vec<(f64, f64, bool, usize)>,
    folds: &[Special],
    bps: &[Special],
) -> anyhow::Result<()> {
    // one run of points per branch, in the order they were found
    plot_pts.sort_by_key(|q| q.3);
    let mut plot = Plot {
        title: format!("steady states: l against {param}"),
        xlabel: param.to_string(),
        ylabel: "l".into(),
        series: Vec::new(),
        log_x: false,
        log_y: false,
    };
    let label = |b: usize, un: bool| {
        let st = if un { "unstable" } else { "stable" };
        if b == 0 {
            st.to_string()
        } else {
            format!("branch {b}, {st}")
        }
    };
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let (mut cur_unst, mut cur_b) = plot_pts.first().map(|q| (q.2, q.3)).unwrap_or((false, 0));
    for &(x, y, un, b) in &plot_pts {
        if (un != cur_unst || b != cur_b) && !cur.is_empty() {
            let lastpt = *cur.last().unwrap();
            plot.series.push(Series {
                label: label(cur_b, cur_unst),
                points: std::mem::take(&mut cur),
                dashed: cur_unst,
                markers: false,
            });
            if b == cur_b {
                cur.push(lastpt);
            }
            cur_unst = un;
            cur_b = b;
        }
        cur.push((x, y));
    }
    if !cur.is_empty() {
        plot.series.push(Series { label: label(cur_b, cur_unst), points: cur, dashed: cur_unst, markers: false });
    }
    for b in bps.iter().filter(|b| b.kind == "branch_point") {
        plot.series.push(Series {
            label: "branch point".into(),
            points: vec![(b.param, b.l)],
            dashed: false,
            markers: true,
        });
    }
    for f in folds {
        plot.series.push(Series { label: "fold".into(), points: vec![(f.param, f.l)], dashed: false, markers: true });
    }
    plot.write_svg(path).with_context(|| "branch.svg")
}

/// The branch count `--branches` asks for (default: 2 with eigenvalues, 1 without), refused
/// where it would do nothing.
fn branch_count(a: &Args) -> anyhow::Result<usize> {
    Ok(match a.branches {
        Some(0) => anyhow::bail!("--branches 0: need at least 1 (the first branch)"),
        Some(b) if b > 1 && a.eigs == 0 => anyhow::bail!(
            "--branches {b} with --eigs 0: branch points are found by eigenvalues crossing zero, so switching \
             needs them: give --eigs N (N > 0), or --branches 1"
        ),
        Some(b) => b,
        None if a.eigs == 0 => 1,
        None => 2,
    })
}

/// The steady state at `--from` that a fresh continuation starts from
/// ([`lamina::run::steady_state::first_state`]: Newton from the scene's initial state; with the
/// FMM, residuals are resolved only to about a tenth of its tolerance,
/// `newton::FMM_RESIDUAL_FLOOR`); with `--eigs-in-plane` it must be flat.
pub(super) fn first_state(
    a: &Args,
    p: &mut Prepared,
    from: f64,
    interrupt: &std::sync::Arc<std::sync::atomic::AtomicUsize>,
) -> anyhow::Result<Start> {
    let (start, x) = lamina::run::steady_state::first_state(p, &a.param, from, Some(interrupt.clone()))?;
    if a.eigs_in_plane && x.iter().any(|q| q[2] != 0.0) {
        anyhow::bail!(
            "--eigs-in-plane needs a flat branch (every node at z = 0), but the steady state at {} = {from} is not flat \
             (largest |z| {:.3e}): start flat (no init.rotate out of the plane, no init.noise) or drop --eigs-in-plane",
            a.param,
            x.iter().fold(0.0f64, |m, q| m.max(q[2].abs()))
        );
    }
    Ok(start)
}

/// The flags' checks on the scene given: the parameter, the range in its domain, the steps
/// and the branch count; returns the parameter, the start value and the branch count.
pub(super) fn check_args(a: &Args, scene: &Scene) -> anyhow::Result<(ParamAxis, f64, usize)> {
    let axis: ParamAxis = a.param.parse()?;
    let p0 = get_param(scene, axis);
    let from = a.from.unwrap_or(p0);
    if !(from.is_finite() && a.to.is_finite() && from != a.to) {
        anyhow::bail!("--from {from} --to {}: need two different finite values", a.to);
    }
    // the whole range in the parameter's domain (c >= 0, ca > 0, ...), and hydro.alpha only
    // with the Brinkman kernel
    check_param(scene, axis, from).map_err(|m| anyhow::anyhow!("--from {from}: {m}"))?;
    check_param(scene, axis, a.to).map_err(|m| anyhow::anyhow!("--to {}: {m}", a.to))?;
    check_steps(a.ds, a.ds_max, ContOptions::default().ds_min, f64::INFINITY)?;
    Ok((axis, from, branch_count(a)?))
}

/// The continuation's closing message: its own messages, what an interruption by `sig` left
/// undone, and a failure.
fn end_message(set: &BranchSet, sig: usize, computed: &anyhow::Result<()>) -> String {
    let mut messages = set.messages.clone();
    if sig != 0 {
        let rest = match (&set.rest.current, set.rest.candidates.len(), set.rest.todo.len()) {
            (Some((pt, _, _)), _, _) => format!("branch {} not finished", pt.branch),
            (None, c, _) if c > 0 => {
                format!("{c} branch point candidate(s) of branch {} not located", set.rest.cand_branch)
            }
            (None, _, t) if t > 0 => format!("{t} branch(es) not followed"),
            _ => "nothing left".into(),
        };
        messages.push(format!("interrupted by signal {sig}: {rest}"));
    }
    let message = messages.join("; ");
    match computed {
        Err(e) if message.is_empty() => format!("failed: {e:#}"),
        Err(e) => format!("{message}; failed: {e:#}"),
        Ok(()) => message,
    }
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let scene = read_scene(&a, &a.set)?;
    let (axis, from, branches) = check_args(&a, &scene)?;
    let ds_min = ContOptions::default().ds_min;
    debug_assert!(!a.fold_curve, "--fold-curve goes to cli::fold_curve::run");
    let mut sets = a.set.clone();
    sets.push(format!("{}={from}", a.param));
    let scene = read_scene(&a, &sets)?;
    let threads = super::init_threads(a.threads)?;
    let interrupt = super::install_interrupt()?;
    let wall = Instant::now();
    let mut p = prepare(scene)?;
    check_steps(a.ds, a.ds_max, ds_min, (a.to - from).abs().max(p.cont_options().max_size))?;
    let options = opts_of(&a, from, branches);
    let scene_hash = p.scene.trajectory_hash();
    // on --resume: what the folder holds, checked before anything is written
    // (under the folder's lock, taken first: another process may be writing it)
    let lock = if a.resume && a.out.is_dir() { Some(FolderLock::acquire(&a.out)?) } else { None };
    let saved: Option<Saved> = if a.resume { Some(read_saved(&a.out, &options, &scene_hash)?) } else { None };
    let mut folder = match (&saved, lock) {
        (Some(s), Some(lock)) => Folder::reopen(&a.out, s.rows, lock)?,
        _ => Folder::create(&a.out, a.force)?,
    };
    if saved.is_none() {
        folder.write_text("scene.toml", &p.scene.to_toml())?;
    }
    if !a.quiet {
        eprintln!(
            "lamina continue: {} nodes, {} from {from} to {}, {threads} threads, output in {}{}",
            p.mesh.nodes.len(),
            a.param,
            a.to,
            a.out.display(),
            match &saved {
                Some(s) => format!(", resumed after {} points", s.rows),
                None => String::new(),
            }
        );
        if let Some(note) = &p.init_note {
            eprintln!("  {note}");
        }
    }
    let resume_rows = saved.as_ref().map(|s| s.rows);
    let rows0 = resume_rows.unwrap_or(0);
    let (folds0, bps0) = saved.as_ref().map_or((Vec::new(), Vec::new()), |s| (s.folds.clone(), s.bps.clone()));
    let start = match saved {
        None => first_state(&a, &mut p, from, &interrupt)?,
        Some(s) => Start::Resume(Box::new(s.into_progress())),
    };
    let opts = ContOptions {
        from,
        to: a.to,
        ds: a.ds,
        ds_max: a.ds_max,
        max_points: a.max_points,
        eigs: a.eigs,
        branches,
        ..p.cont_options()
    };
    let header = branch_header(a.eigs);
    let (bcsv, plot_pts) = open_branch_csv(&folder, &header, resume_rows)?;
    let kernel = p.sys.mobility().describe();
    let manifest_of = |status: Status,
                       message: &str,
                       n: usize,
                       folds: &[Special],
                       bps: &[Special],
                       apps: usize,
                       p: &Prepared| {
        let section = ContinueSection {
            param: a.param.clone(),
            from,
            to: a.to,
            options: options.clone(),
            message: message.to_string(),
            n_nodes: p.mesh.nodes.len(),
            points: n,
            folds: folds.to_vec(),
            branch_points: bps.to_vec(),
            eigs: a.eigs,
            eigs_in_plane: a.eigs_in_plane,
            mobility_applications: apps,
            wall_time_s: wall.elapsed().as_secs_f64(),
            hopf_points: None,
            stability: None,
        };
        let mut m =
            ContinueManifest::new(status, p.scene.clone(), threads, kernel.clone(), status != Status::Running, section);
        // the hash of the scene the continuation started from (a resume checks it)
        m.scene_hash = scene_hash.clone();
        m
    };
    // a manifest from the start, so a killed run's folder says what it was
    manifest_of(Status::Running, "", rows0, &folds0, &bps0, 0, &p).write(&a.out)?;
    let mut problem = SheetProblem::new(p, axis)?;
    problem.eigs_in_plane = a.eigs_in_plane;
    let mut out = Rows {
        csv: bcsv,
        folder: &mut folder,
        eigs: a.eigs,
        param: a.param.clone(),
        plot_pts,
        n: rows0,
        options: options.clone(),
        scene_hash: scene_hash.clone(),
        quiet: a.quiet,
        interrupt: &interrupt,
    };
    let (set, computed) = match follow_branches(&mut problem, start, &opts, &mut out) {
        Ok(set) => (set, Ok(())),
        Err(e) => (*e.partial, Err(anyhow::Error::new(e.error))),
    };
    let sig = interrupt.load(SeqCst);
    let message = end_message(&set, sig, &computed);
    let (folds, bps) = (set.folds, set.branch_points);
    let plot_pts = std::mem::take(&mut out.plot_pts);
    let n_points = out.n;
    drop(out);
    // every point is already in branch.csv, sheet.pvd and checkpoint.json
    write_branch_plot(&a.out.join("branch.svg"), &a.param, plot_pts, &folds, &bps)?;
    let status = match (&computed, sig) {
        (Err(_), _) => Status::Failed,
        (Ok(()), 0) => Status::Finished,
        (Ok(()), _) => Status::Interrupted,
    };
    let mut manifest = manifest_of(status, &message, n_points, &folds, &bps, set.applications, &problem.prep);
    // Hopf points (lamina::solve::continuation, "Hopf points"): with eigenvalues only; each
    // located one's state saved as hopf_K.json, named in its entry's `state`
    if a.eigs > 0 {
        let states = folder.save_hopf_states(&problem.prep, &set.hopf)?;
        let hopf = set.hopf.iter().cloned().zip(states).map(|(record, state)| HopfEntry { record, state }).collect();
        manifest.hopf_points = Some(hopf);
        manifest.stability = Some(problem.stability_stats.clone());
    }
    manifest.write(&a.out)?;
    computed?;
    if sig != 0 {
        eprintln!(
            "continue: interrupted by signal {sig} after {n_points} points; they are in {}. Go on with: {}",
            a.out.display(),
            resume_command()
        );
        std::process::exit(128 + sig as i32);
    }
    print_summary(&a, n_points, &folds, &bps, &set.hopf, &message, wall.elapsed().as_secs_f64());
    Ok(())
}

/// The last line of a continuation: points, folds, branch points, Hopf points (with
/// eigenvalues), the end message, the wall time and the outputs.
fn print_summary(
    a: &Args,
    n_points: usize,
    folds: &[Special],
    bps: &[Special],
    hopf: &[HopfRecord],
    message: &str,
    wall_s: f64,
) {
    println!(
        "continue: {} points, {} fold(s){}, {} branch point candidate(s){}; {message}; wall time {:.1} s\n  outputs in {}/: branch.csv, branch.svg, sheet.pvd, manifest.json",
        n_points,
        folds.len(),
        folds.iter().map(|f| format!(" at {} = {:.7}", a.param, f.param)).collect::<String>(),
        bps.len(),
        if a.eigs > 0 {
            format!(
                ", {} Hopf point(s){}",
                hopf.len(),
                hopf.iter().map(|h| format!(" at {} = {:.7} (omega {:.5})", a.param, h.param, h.omega)).collect::<String>()
            )
        } else {
            String::new()
        },
        wall_s,
        a.out.display()
    );
}

/// This process's command line with `--resume` (and without `--force`), quoted for a shell.
fn resume_command() -> String {
    let q = |s: &str| {
        if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c)) {
            s.to_string()
        } else {
            format!("'{}'", s.replace('\'', "'\\''"))
        }
    };
    let mut args: Vec<String> = std::env::args().skip(1).filter(|s| s != "--force").collect();
    if !args.iter().any(|s| s == "--resume") {
        args.push("--resume".into());
    }
    std::iter::once("lamina".to_string()).chain(args.iter().map(|s| q(s))).collect::<Vec<_>>().join(" ")
}

/// The saved state of the continuation in `out`, checked against this invocation's options and
/// scene (a resume goes on with the same ones).
fn read_saved(out: &std::path::Path, options: &Opts, scene_hash: &str) -> anyhow::Result<Saved> {
    let mpath = out.join("manifest.json");
    if let Ok(text) = std::fs::read_to_string(&mpath) {
        if let Ok(m) = lamina::io::folder::ManifestView::parse(&text) {
            if let Some(c) = m.command.as_deref().filter(|c| *c != "continue") {
                anyhow::bail!("--resume: {} is a `lamina {c}` folder, not a continuation", out.display());
            }
            if m.status.as_deref() == Some("finished") {
                anyhow::bail!(
                    "--resume: the continuation in {} finished (manifest status \"finished\"): nothing to resume",
                    out.display()
                );
            }
        }
    }
    let path = out.join(STATE_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!("--resume: no {STATE_FILE} in {} to resume from (not a continuation folder, or its first point was not reached); start it again (--force)", out.display())
    })?;
    let s: Saved = serde_json::from_str(&text)
        .with_context(|| format!("--resume: {}: not a continuation state", path.display()))?;
    if s.format != STATE_FORMAT || s.version != 1 {
        anyhow::bail!(
            "--resume: {}: format {} version {}, expected {STATE_FORMAT} version 1",
            path.display(),
            s.format,
            s.version
        );
    }
    let d = options.differences(&s.options);
    if !d.is_empty() {
        anyhow::bail!(
            "--resume: the options differ from those of the continuation in {}: {}; resume with the same options",
            out.display(),
            d.join(", ")
        );
    }
    if s.scene_hash != scene_hash {
        anyhow::bail!(
            "--resume: the scene differs from the one the continuation in {} was started with (hash {scene_hash} vs {}); resume with the same scene and --set (or none: its scene.toml is read)",
            out.display(),
            s.scene_hash
        );
    }
    Ok(s)
}

/// `(param, l, unstable > 0, branch)` of the rows (after the header) of a `branch.csv`, branch
/// points left out, for `branch.svg`.
fn plot_points(lines: &[&str]) -> Vec<(f64, f64, bool, usize)> {
    let head: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name);
    let (Some(iu), Some(ib), Some(ibp)) = (col("unstable"), col("branch"), col("branch_point")) else {
        return Vec::new();
    };
    let mut pts = Vec::new();
    for l in &lines[1..] {
        let v: Vec<&str> = l.split(',').collect();
        let num = |i: usize| v.get(i).and_then(|s| s.parse::<f64>().ok());
        if v.get(ibp) == Some(&"1") {
            continue;
        }
        if let (Some(x), Some(y)) = (num(0), num(1)) {
            let un = v.get(iu).and_then(|s| s.parse::<usize>().ok()).is_some_and(|u| u > 0);
            pts.push((x, y, un, v.get(ib).and_then(|s| s.parse().ok()).unwrap_or(0)));
        }
    }
    pts
}

/// The outputs of a continuation, written as each point is accepted: a `branch.csv` row
/// (flushed), a frame in `sheet.pvd`, `checkpoint.json` holding that point, and (by
/// [`Observer::progress`]) the state a resume goes on from. A run that fails or is killed keeps
/// every point it computed. It also prints the progress lines (without `-q`) and stops the
/// continuation after SIGINT / SIGTERM.
struct Rows<'f> {
    csv: std::io::BufWriter<std::fs::File>,
    folder: &'f mut Folder,
    eigs: usize,
    param: String,
    /// (param, l, unstable, branch) of every point but branch points, for `branch.svg`.
    plot_pts: Vec<(f64, f64, bool, usize)>,
    n: usize,
    options: Opts,
    scene_hash: String,
    quiet: bool,
    /// Set by SIGINT / SIGTERM: stop after the current point.
    interrupt: &'f std::sync::atomic::AtomicUsize,
}

impl Rows<'_> {
    fn emit(&mut self, p: &mut Prepared, pt: &Point) -> anyhow::Result<()> {
        let x = SheetProblem::positions(&pt.state.x);
        let (o, _) = p.measure(x)?;
        let mut row = vec![
            num(pt.state.p),
            num(o.l),
            num(o.lx),
            num(o.ly),
            num(o.lz),
            num(o.dmax),
            num(o.area),
            num(o.e_elastic),
            num(o.e_bending),
            pt.unstable.map(|u| u.to_string()).unwrap_or_default(),
        ];
        if self.eigs > 0 {
            let has = pt.unstable.is_some();
            row.push(if has { unstable_in_plane_count(&pt.eigs).to_string() } else { String::new() });
            row.push(if has { unstable_shape_count(&pt.eigs).to_string() } else { String::new() });
        }
        for q in 0..self.eigs {
            match pt.eigs.get(q) {
                Some(e) => {
                    row.push(num(e.re));
                    row.push(num(e.im));
                    row.push(num(e.out_of_plane));
                    row.push(num(e.material_rotation));
                }
                None => {
                    for _ in 0..4 {
                        row.push(String::new());
                    }
                }
            }
        }
        row.extend([
            num(pt.residual),
            num(pt.ds),
            pt.newton.to_string(),
            pt.gmres.to_string(),
            u8::from(pt.fold).to_string(),
            pt.branch.to_string(),
            u8::from(pt.branch_point).to_string(),
            num(o.mirror_x),
            num(o.mirror_y),
            num(o.mirror_z),
        ]);
        // the frame and the checkpoint first, the row last: a run killed in between never has a
        // row without its frame
        // the frame's field data: what ParaView shows while scrubbing along the branch
        let mut fields = vec![(self.param.as_str(), pt.state.p), ("l", o.l), ("branch", pt.branch as f64)];
        if let Some(u) = pt.unstable {
            fields.push(("unstable", u as f64));
        }
        self.folder.frame_with(p, x, self.n as f64, &fields)?;
        self.folder.checkpoint(p, x)?;
        writeln!(self.csv, "{}", row.join(","))?;
        self.csv.flush()?;
        if !pt.branch_point {
            self.plot_pts.push((pt.state.p, o.l, pt.unstable.map(|u| u > 0).unwrap_or(false), pt.branch));
        }
        self.n += 1;
        Ok(())
    }
}

impl Observer<SheetProblem> for Rows<'_> {
    fn point(&mut self, problem: &mut SheetProblem, pt: &Point, kind: PointKind) -> Result<(), ObserverError> {
        if kind == PointKind::Regular && !self.quiet {
            let (s, e, u, branch, param) = (&pt.state, &pt.eigs, pt.unstable, pt.branch, &self.param);
            eprintln!(
                "  point {:>3}  {}{param} = {:.6}  l = {:.5}  newton {}  gmres {}  ds {:.3e}  unstable {}{}  eigs {}",
                self.n + 1,
                if branch > 0 { format!("[branch {branch}] ") } else { String::new() },
                s.p,
                problem.size(&s.x),
                pt.newton,
                pt.gmres,
                pt.ds,
                u.map_or("?".to_string(), |u| u.to_string()),
                match Verdict::of(e).rotation_mode {
                    Some(r) => format!(" (rotation mode {:+.2e})", r.re),
                    None => String::new(),
                },
                e.iter()
                    .map(|v| format!(
                        "{:.5}{:+.5}i(z {:.2} rot {:.2})",
                        v.re, v.im, v.out_of_plane, v.material_rotation
                    ))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
        Ok(self.emit(&mut problem.prep, pt)?)
    }

    /// Write [`STATE_FILE`]: `work` after the `n` points written so far (atomically; after the
    /// point's row, so that a row is never missing from a saved state).
    fn progress(&mut self, work: &Progress) -> Result<(), ObserverError> {
        self.folder.write_json(STATE_FILE, &Saved::of(work, &self.options, &self.scene_hash, self.n))?;
        Ok(())
    }

    fn event(&mut self, problem: &SheetProblem, event: &Event) {
        if self.quiet {
            return;
        }
        let param = &self.param;
        match event {
            Event::Fold(sp) => eprintln!(
                "  fold at {param} = {:.8}, l = {:.5} ({} mobility applications)",
                sp.param,
                sp.l,
                sp.mobility_applications.unwrap_or(0)
            ),
            Event::Candidate(sp) => eprintln!(
                "  branch point candidate between {param} = {:.6} and {:.6}: no eigenvalue crossing located",
                sp.bracket[0], sp.bracket[1]
            ),
            Event::BranchPoint(sp, bp) => eprintln!(
                "  branch point at {param} = {:.8}, l = {:.5}, critical eigenvalue {:.3e} (z {:.2}), {} secant steps ({} mobility applications)",
                bp.state.p, sp.l, bp.eig.re, bp.eig.out_of_plane, bp.iterations, sp.mobility_applications.unwrap_or(0)
            ),
            Event::Switched { branch, state } => eprintln!(
                "  switched onto branch {branch} at {param} = {:.8}, l = {:.5}",
                state.p,
                problem.size(&state.x)
            ),
            Event::SwitchFailed { p } => eprintln!("  branch switching at {param} = {p:.8} failed (corrector)"),
            Event::Hopf(h) => eprintln!(
                "  Hopf point {} {param} = {:.8}, l = {:.5}: pair {:.3e} +- {:.6}i (omega {:.6}), {} ({} mobility applications)",
                if h.located { "at" } else { "(not located; secant estimate) near" },
                h.param,
                h.l,
                h.eigenvalue[0],
                h.eigenvalue[1],
                h.omega,
                if h.direction > 0 { "becoming unstable" } else { "becoming stable" },
                h.mobility_applications
            ),
        }
    }

    fn stop(&self) -> bool {
        self.interrupt.load(SeqCst) != 0
    }
}
