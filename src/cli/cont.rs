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
//! `manifest.json` (`"folds"`, `"branch_points"`), a frame per point in `sheet.pvd`, `branch.svg`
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

use anyhow::Context;
use lamina::io::csv::num;
use lamina::io::folder::FolderLock;
use lamina::io::plot::{Plot, Series};
use lamina::run::steady::{check_param, get_param, prepare, Folder, Prepared};
use lamina::scene::Scene;
use lamina::solve::continuation::{
    crossings_besides_fold, sign_changes, ContOptions, Continuation, Point, Special, State, Tangent,
};
use lamina::solve::eigs::{unstable_deforming_count, unstable_in_plane_count, unstable_shape_count, Verdict};
use lamina::solve::newton::{self, extent, residual_floor, solve_steady, SteadyOptions};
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
}

/// The options a resumed continuation must share with the one it goes on with.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Opts {
    param: String,
    from: f64,
    to: f64,
    ds: f64,
    ds_max: f64,
    max_points: usize,
    branches: usize,
    eigs: usize,
    eigs_in_plane: bool,
}

impl Opts {
    /// The options that differ from `o`'s, as `--name new (was old)`.
    fn differences(&self, o: &Opts) -> Vec<String> {
        let mut d = Vec::new();
        let mut cmp = |name: &str, a: String, b: String| {
            if a != b {
                d.push(format!("--{name} {a} (was {b})"));
            }
        };
        cmp("param", self.param.clone(), o.param.clone());
        cmp("from", self.from.to_string(), o.from.to_string());
        cmp("to", self.to.to_string(), o.to.to_string());
        cmp("ds", self.ds.to_string(), o.ds.to_string());
        cmp("ds-max", self.ds_max.to_string(), o.ds_max.to_string());
        cmp("max-points", self.max_points.to_string(), o.max_points.to_string());
        cmp("branches", self.branches.to_string(), o.branches.to_string());
        cmp("eigs", self.eigs.to_string(), o.eigs.to_string());
        cmp("eigs-in-plane", self.eigs_in_plane.to_string(), o.eigs_in_plane.to_string());
        d
    }
}

/// The file that holds what a resume needs, written after each accepted point.
const STATE_FILE: &str = "continue-state.json";
const STATE_FORMAT: &str = "lamina-continue-state";

/// A point as [`STATE_FILE`] keeps it; its eigenvalues are computed again on resume (the same
/// values: the eigensolver is deterministic).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct SavedPoint {
    state: State,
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
            state: p.state.clone(),
            tangent: p.tangent.clone(),
            residual: p.residual,
            newton: p.newton,
            gmres: p.gmres,
            ds: p.ds,
            branch: p.branch,
        }
    }
    fn restore(self, cont: &mut Continuation) -> anyhow::Result<Point> {
        let (eigs, unstable) = cont.stability(&self.state)?;
        Ok(Point {
            state: self.state,
            tangent: self.tangent,
            residual: self.residual,
            newton: self.newton,
            gmres: self.gmres,
            eigs,
            unstable,
            ds: self.ds,
            fold: false,
            branch: self.branch,
            branch_point: false,
        })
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
    /// The branch being followed: its last point, the next step and its points so far.
    current: Option<(SavedPoint, f64, usize)>,
    candidates: Vec<SavedCandidate>,
    cand_branch: usize,
    todo: Vec<(SavedPoint, f64)>,
}

/// Where a continuation stands: what [`STATE_FILE`] saves.
#[derive(Default)]
struct Work {
    /// The branch being followed: its last point, the next step, and its points so far.
    current: Option<(Point, f64, usize)>,
    /// Branch point candidates of the branch `cand_branch`, not yet located.
    candidates: Vec<Candidate>,
    cand_branch: usize,
    /// Branches still to follow (first in, first out: inserted at 0, taken from the end).
    todo: Vec<(Point, f64)>,
    /// Branches created so far.
    created: usize,
    /// Why each followed branch ended.
    messages: Vec<String>,
    folds: Vec<Special>,
    bps: Vec<Special>,
}

impl Work {
    fn saved(&self, options: &Opts, scene_hash: &str, rows: usize) -> Saved {
        Saved {
            format: STATE_FORMAT.into(),
            version: 1,
            options: options.clone(),
            scene_hash: scene_hash.into(),
            rows,
            created: self.created,
            messages: self.messages.clone(),
            folds: self.folds.clone(),
            bps: self.bps.clone(),
            current: self.current.as_ref().map(|(p, ds, n)| (SavedPoint::of(p), *ds, *n)),
            candidates: self
                .candidates
                .iter()
                .map(|c| SavedCandidate {
                    a: SavedPoint::of(&c.a),
                    b: SavedPoint::of(&c.b),
                    ds: c.ds,
                    fold_null: c.fold_null.clone(),
                })
                .collect(),
            cand_branch: self.cand_branch,
            todo: self.todo.iter().map(|(p, ds)| (SavedPoint::of(p), *ds)).collect(),
        }
    }

    fn restore(s: Saved, cont: &mut Continuation) -> anyhow::Result<Work> {
        let current = match s.current {
            Some((p, ds, n)) => Some((p.restore(cont)?, ds, n)),
            None => None,
        };
        let mut candidates = Vec::new();
        for c in s.candidates {
            candidates.push(Candidate {
                a: c.a.restore(cont)?,
                b: c.b.restore(cont)?,
                ds: c.ds,
                fold_null: c.fold_null,
            });
        }
        let mut todo = Vec::new();
        for (p, ds) in s.todo {
            todo.push((p.restore(cont)?, ds));
        }
        Ok(Work {
            current,
            candidates,
            cand_branch: s.cand_branch,
            todo,
            created: s.created,
            messages: s.messages,
            folds: s.folds,
            bps: s.bps,
        })
    }
}

/// The arclength step options: finite, positive, `ds_min <= ds <= ds_max`, and `ds_max` no
/// longer than the whole branch can be (`reach`: the larger of the parameter range and the
/// largest RMS displacement before `stop.max_stretch` ends it).
/// A number as a user typed it: plain in the usual range, exponent form for the very large or
/// small (`1e300`, not 301 digits).
fn short(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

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

pub fn main(a: Args) -> anyhow::Result<()> {
    let read_scene = |sets: &[String]| -> anyhow::Result<Scene> {
        Ok(match (&a.scene, a.resume) {
            (Some(p), _) => Scene::from_file(p, sets)?,
            (None, true) => {
                let p = a.out.join("scene.toml");
                Scene::from_file(&p, sets).with_context(|| format!("--resume without a scene reads {}", p.display()))?
            }
            (None, false) => Scene::builtin(sets)?,
        })
    };
    let scene = read_scene(&a.set)?;
    let p0 = get_param(&scene, &a.param).map_err(anyhow::Error::msg)?;
    let from = a.from.unwrap_or(p0);
    if !(from.is_finite() && a.to.is_finite() && from != a.to) {
        anyhow::bail!("--from {from} --to {}: need two different finite values", a.to);
    }
    // the whole range in the parameter's domain (c >= 0, ca > 0, ...), and hydro.alpha only
    // with the Brinkman kernel
    check_param(&scene, &a.param, from).map_err(|m| anyhow::anyhow!("--from {from}: {m}"))?;
    check_param(&scene, &a.param, a.to).map_err(|m| anyhow::anyhow!("--to {}: {m}", a.to))?;
    let ds_min = ContOptions::default().ds_min;
    check_steps(a.ds, a.ds_max, ds_min, f64::INFINITY)?;
    let branches = match a.branches {
        Some(0) => anyhow::bail!("--branches 0: need at least 1 (the first branch)"),
        Some(b) if b > 1 && a.eigs == 0 => anyhow::bail!(
            "--branches {b} with --eigs 0: branch points are found by eigenvalues crossing zero, so switching \
             needs them: give --eigs N (N > 0), or --branches 1"
        ),
        Some(b) => b,
        None if a.eigs == 0 => 1,
        None => 2,
    };
    let mut sets = a.set.clone();
    sets.push(format!("{}={from}", a.param));
    let scene = read_scene(&sets)?;
    let threads = super::init_threads(a.threads)?;
    let interrupt = super::install_interrupt()?;
    let wall = Instant::now();
    let mut p = prepare(scene)?;
    let (axis, l_rest, max_stretch) = (p.axis, p.l_rest, p.scene.stop.max_stretch);
    check_steps(a.ds, a.ds_max, ds_min, (a.to - from).abs().max(max_stretch * l_rest))?;
    let options = Opts {
        param: a.param.clone(),
        from,
        to: a.to,
        ds: a.ds,
        ds_max: a.ds_max,
        max_points: a.max_points,
        branches,
        eigs: a.eigs,
        eigs_in_plane: a.eigs_in_plane,
    };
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
    let dir = (a.to - from).signum();
    let lo = from.min(a.to);
    let hi = from.max(a.to);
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
    // the first point: a steady state at `from`; with the FMM, residuals are resolved only to
    // about a tenth of its tolerance (`newton::FMM_RESIDUAL_FLOOR`)
    let floor = residual_floor(p.sys.mobility.tolerance(p.mesh.nodes.len()));
    let first = if saved.is_none() {
        let so = SteadyOptions {
            tol: newton::TOL.max(floor),
            l_rest,
            axis,
            m0: p.m0,
            max_stretch,
            dt0: p.default_dt0(),
            coarse: p.coarse.clone(),
            interrupt: Some(interrupt.clone()),
            ..Default::default()
        };
        let x0 = p.x0.clone();
        let phase = p.phase;
        let r = solve_steady(&mut p.sys, &x0, phase, &so, &mut |_| {})?;
        if !r.converged {
            anyhow::bail!("no steady state at {} = {from} to start from: {}", a.param, r.reason);
        }
        if a.eigs_in_plane && r.x.iter().any(|q| q[2] != 0.0) {
            anyhow::bail!(
                "--eigs-in-plane needs a flat branch (every node at z = 0), but the steady state at {} = {from} is not flat \
                 (largest |z| {:.3e}): start flat (no init.rotate out of the plane, no init.noise) or drop --eigs-in-plane",
                a.param,
                r.x.iter().fold(0.0f64, |m, q| m.max(q[2].abs()))
            );
        }
        Some(r)
    } else {
        None
    };
    let x_ref = match (&first, &saved) {
        (Some(r), _) => r.x.clone(),
        (None, Some(s)) => s
            .current
            .as_ref()
            .map(|c| c.0.state.x.clone())
            .or_else(|| s.candidates.first().map(|c| c.a.state.x.clone()))
            .or_else(|| s.todo.last().map(|t| t.0.state.x.clone()))
            .unwrap_or_else(|| p.x0.clone()),
        (None, None) => unreachable!(),
    };
    let opts = ContOptions {
        param: a.param.clone(),
        from,
        to: a.to,
        ds: a.ds,
        ds_max: a.ds_max,
        max_points: a.max_points,
        eigs: a.eigs,
        eigs_in_plane: a.eigs_in_plane,
        max_stretch,
        tol: ContOptions::default().tol.max(floor),
        ..Default::default()
    };
    let mut cols: Vec<String> = ["param", "l", "lx", "ly", "lz", "dmax", "area", "e_elastic", "e_bending", "unstable"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if a.eigs > 0 {
        cols.push("unstable_in_plane".into());
        cols.push("unstable_shape".into());
    }
    for k in 0..a.eigs {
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
    let header = cols.join(",");
    let bpath = a.out.join("branch.csv");
    let mut plot_pts = Vec::new();
    let bcsv = match &saved {
        None => {
            let mut f =
                std::io::BufWriter::new(std::fs::File::create(&bpath).with_context(|| format!("{}", bpath.display()))?);
            writeln!(f, "{header}")?;
            f.flush()?;
            f
        }
        Some(s) => {
            // the rows of the saved state (a row written after it, by a run killed before it
            // saved, is dropped: it is computed again)
            let text = std::fs::read_to_string(&bpath).with_context(|| format!("--resume: {}", bpath.display()))?;
            let lines: Vec<&str> = text.lines().collect();
            if lines.first().copied() != Some(header.as_str()) || lines.len() < 1 + s.rows {
                anyhow::bail!(
                    "--resume: {} has {} rows and another header than this continuation writes, or fewer rows than its \
                     saved state ({}): it was changed; start again (--force)",
                    bpath.display(),
                    lines.len().saturating_sub(1),
                    s.rows
                );
            }
            let kept = lines[..1 + s.rows].join("\n") + "\n";
            plot_pts = plot_points(&lines[..1 + s.rows]);
            folder.write_text("branch.csv", &kept)?;
            std::io::BufWriter::new(
                std::fs::OpenOptions::new()
                    .append(true)
                    .open(&bpath)
                    .with_context(|| format!("{}", bpath.display()))?,
            )
        }
    };
    // a manifest from the start, so a killed run's folder says what it was
    let manifest_of =
        |status: &str, message: &str, n: usize, folds: &[Special], bps: &[Special], apps: usize, p: &Prepared| {
            serde_json::json!({
                "program": "lamina",
                "version": env!("CARGO_PKG_VERSION"),
                "command": "continue",
                "status": status,
                "provenance": lamina::provenance::Provenance::capture(status != "running"),
                "param": a.param,
                "from": from,
                "to": a.to,
                "options": options,
                "message": message,
                "scene": p.scene,
                "scene_hash": scene_hash,
                "n_nodes": p.mesh.nodes.len(),
                "points": n,
                "folds": folds,
                "branch_points": bps,
                "eigs": a.eigs,
                "eigs_in_plane": a.eigs_in_plane,
                "mobility_applications": apps,
                "threads": threads,
                "wall_time_s": wall.elapsed().as_secs_f64(),
            })
        };
    let rows0 = saved.as_ref().map_or(0, |s| s.rows);
    {
        let (f, b) = saved.as_ref().map_or((&[][..], &[][..]), |s| (&s.folds[..], &s.bps[..]));
        folder.write_json("manifest.json", &manifest_of("running", "", rows0, f, b, 0, &p))?;
    }
    let mut out = Rows {
        csv: bcsv,
        folder: &mut folder,
        eigs: a.eigs,
        param: a.param.clone(),
        plot_pts,
        n: rows0,
        options: options.clone(),
        scene_hash: scene_hash.clone(),
    };

    let mut work = Work::default();
    let mut mobility_applications = 0;
    let param = a.param.clone();
    let quiet = a.quiet;
    let lim = Limits {
        lo,
        hi,
        max_points: a.max_points,
        max_stretch: max_stretch * l_rest,
        ds_max: a.ds_max,
        ds_min: opts.ds_min,
        axis,
        interrupt: &interrupt,
    };
    let computed = (|| -> anyhow::Result<()> {
        let mut cont = Continuation::new(&mut p, opts.clone(), &x_ref);
        match (first, saved) {
            (Some(r), _) => {
                let s0 = State { x: r.x.clone(), lam: r.lambda, p: from };
                let (t0, _) = cont.tangent(&s0, None, dir)?;
                let (e0, u0) = cont.stability(&s0)?;
                let first = Point {
                    state: s0,
                    tangent: t0,
                    residual: r.residual,
                    newton: r.history.len(),
                    gmres: r.gmres_iterations,
                    eigs: e0,
                    unstable: u0,
                    ds: 0.0,
                    fold: false,
                    branch: 0,
                    branch_point: false,
                };
                // every point is written (row, frame, checkpoint, state) as it is accepted
                out.emit(cont.prep, &first)?;
                work.current = Some((first, a.ds, 1));
                work.created = 1;
                out.save(&work)?;
            }
            (None, Some(s)) => work = Work::restore(s, &mut cont)?,
            (None, None) => unreachable!(),
        }
        let stop = || lim.interrupt.load(SeqCst) != 0;
        loop {
            if let Some(branch) = work.current.as_ref().map(|c| c.0.branch) {
                let Some(m) = follow(&mut cont, &mut work, &mut out, &lim, quiet)? else { break };
                work.messages.push(if branch == 0 { m } else { format!("branch {branch}: {m}") });
                work.cand_branch = branch;
                out.save(&work)?;
            }
            // branch points: locate each candidate, switch at the first ones (up to --branches)
            while !work.candidates.is_empty() && !stop() {
                let c = work.candidates.remove(0);
                locate_and_switch(&mut cont, &mut work, &mut out, c, branches, a.ds, &lim, quiet)?;
                out.save(&work)?;
            }
            if stop() {
                break;
            }
            let Some((next, ds0)) = work.todo.pop() else { break };
            work.current = Some((next, ds0, 1));
            out.save(&work)?;
        }
        mobility_applications = cont.mobility_applications;
        Ok(())
    })();
    let sig = interrupt.load(SeqCst);
    if sig != 0 {
        let rest = match (&work.current, work.candidates.len(), work.todo.len()) {
            (Some((pt, _, _)), _, _) => format!("branch {} not finished", pt.branch),
            (None, c, _) if c > 0 => {
                format!("{c} branch point candidate(s) of branch {} not located", work.cand_branch)
            }
            (None, _, t) if t > 0 => format!("{t} branch(es) not followed"),
            _ => "nothing left".into(),
        };
        work.messages.push(format!("interrupted by signal {sig}: {rest}"));
    }
    let mut message = work.messages.join("; ");
    if let Err(e) = &computed {
        message = if message.is_empty() { format!("failed: {e:#}") } else { format!("{message}; failed: {e:#}") };
    }
    let (folds, bps) = (std::mem::take(&mut work.folds), std::mem::take(&mut work.bps));
    // one run of points per branch, in the order they were found
    let mut plot_pts = std::mem::take(&mut out.plot_pts);
    plot_pts.sort_by_key(|q| q.3);
    let n_points = out.n;
    drop(out);
    // every point is already in branch.csv, sheet.pvd and checkpoint.json; the plot splits
    // where the stability changes
    let mut plot = Plot {
        title: format!("steady states: l against {param}"),
        xlabel: param.clone(),
        ylabel: "l".into(),
        series: Vec::new(),
        log_x: false,
        log_y: false,
    };
    // one line per branch and stability segment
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
    for f in &folds {
        plot.series.push(Series { label: "fold".into(), points: vec![(f.param, f.l)], dashed: false, markers: true });
    }
    plot.write_svg(&a.out.join("branch.svg")).with_context(|| "branch.svg")?;
    let status = match (&computed, sig) {
        (Err(_), _) => "failed",
        (Ok(()), 0) => "finished",
        (Ok(()), _) => "interrupted",
    };
    let manifest = manifest_of(status, &message, n_points, &folds, &bps, mobility_applications, &p);
    folder.write_json("manifest.json", &manifest)?;
    computed?;
    if sig != 0 {
        eprintln!(
            "continue: interrupted by signal {sig} after {n_points} points; they are in {}. Go on with: {}",
            a.out.display(),
            resume_command()
        );
        std::process::exit(128 + sig as i32);
    }
    println!(
        "continue: {} points, {} fold(s){}, {} branch point candidate(s); {message}; wall time {:.1} s\n  outputs in {}/: branch.csv, branch.svg, sheet.pvd, manifest.json",
        n_points,
        folds.len(),
        folds.iter().map(|f| format!(" at {} = {:.7}", param, f.param)).collect::<String>(),
        bps.len(),
        wall.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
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
        if let Ok(m) = serde_json::from_str::<serde_json::Value>(&text) {
            if m["command"].as_str().is_some_and(|c| c != "continue") {
                anyhow::bail!(
                    "--resume: {} is a `lamina {}` folder, not a continuation",
                    out.display(),
                    m["command"].as_str().unwrap_or("?")
                );
            }
            if m["status"] == "finished" {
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

/// What ends a branch.
struct Limits<'i> {
    /// Set by SIGINT / SIGTERM: stop after the current point.
    interrupt: &'i std::sync::atomic::AtomicUsize,
    lo: f64,
    hi: f64,
    max_points: usize,
    /// Largest `l` (`stop.max_stretch * l_rest`).
    max_stretch: f64,
    ds_max: f64,
    ds_min: f64,
    axis: usize,
}

/// An interval of a followed branch where an eigenvalue may cross zero at a branch point.
struct Candidate {
    /// The point before it and the point after it (the next one, or the one after a fold
    /// located inside the step).
    a: Point,
    b: Point,
    /// Arclength from `a` to `b`.
    ds: f64,
    /// The fold's null vector (its tangent's shape part) when a fold lies inside: that crossing
    /// is the fold's own and not a branch point.
    fold_null: Option<Vec<f64>>,
}

/// The outputs of a continuation, written as each point is accepted: a `branch.csv` row
/// (flushed), a frame in `sheet.pvd`, `checkpoint.json` holding that point, and (by
/// [`Rows::save`]) the state a resume goes on from. A run that fails or is killed keeps every
/// point it computed.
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
}

impl Rows<'_> {
    /// Write [`STATE_FILE`]: `work` after the `n` points written so far (atomically; after the
    /// point's row, so that a row is never missing from a saved state).
    fn save(&mut self, work: &Work) -> anyhow::Result<()> {
        self.folder.write_json(STATE_FILE, &work.saved(&self.options, &self.scene_hash, self.n))?;
        Ok(())
    }

    fn emit(&mut self, p: &mut Prepared, pt: &Point) -> anyhow::Result<()> {
        p.set_param(&self.param, pt.state.p).map_err(anyhow::Error::msg)?;
        let (o, _) = p.measure(&pt.state.x)?;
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
        self.folder.frame_with(p, &pt.state.x, self.n as f64, &[(self.param.as_str(), pt.state.p), ("l", o.l)])?;
        self.folder.checkpoint(p, &pt.state.x)?;
        writeln!(self.csv, "{}", row.join(","))?;
        self.csv.flush()?;
        if !pt.branch_point {
            self.plot_pts.push((pt.state.p, o.l, pt.unstable.map(|u| u > 0).unwrap_or(false), pt.branch));
        }
        self.n += 1;
        Ok(())
    }
}

/// Follow the branch of `work.current` (its last point, next step and points so far) through
/// folds (appended to `work.folds`) until a limit of `lim` ends it: `Some(why)`, with
/// `work.current` cleared and the branch point candidates in `work.candidates`; `None` when
/// interrupted (`work.current` is then the last point). Each point is written by `out` as it is
/// accepted, and the state saved.
fn follow(
    cont: &mut Continuation,
    work: &mut Work,
    out: &mut Rows,
    lim: &Limits,
    quiet: bool,
) -> anyhow::Result<Option<String>> {
    let (mut last, mut ds, mut count) = work.current.clone().expect("a branch to follow");
    let branch = last.branch;
    let axis = lim.axis;
    let param = out.param.clone();
    loop {
        if lim.interrupt.load(SeqCst) != 0 {
            return Ok(None);
        }
        if count >= lim.max_points {
            work.current = None;
            return Ok(Some(format!("reached --max-points {}", lim.max_points)));
        }
        let Some((s, res, nit, gm)) = cont.correct(&last.state, &last.tangent, ds)? else {
            ds *= 0.5;
            if ds < lim.ds_min {
                work.current = None;
                return Ok(Some(format!(
                    "the corrector failed down to ds = {ds:.2e} at {param} = {:.6}",
                    last.state.p
                )));
            }
            continue;
        };
        let (t, _) = cont.tangent(&s, Some(&last.tangent), 0.0)?;
        // a fold between last and s?
        let mut fold_null = None;
        if t.p.signum() != last.tangent.p.signum() && last.tangent.p != 0.0 {
            let apps0 = cont.mobility_applications;
            if let Some((fs, ft)) = cont.locate_fold(&last.state, &last.tangent, ds, &s, &t)? {
                let l = extent(&fs.x, axis);
                if !quiet {
                    eprintln!(
                        "  fold at {param} = {:.8}, l = {l:.5} ({} mobility applications)",
                        fs.p,
                        cont.mobility_applications - apps0
                    );
                }
                work.folds.push(Special {
                    param: fs.p,
                    l,
                    kind: "fold".into(),
                    bracket: [fs.p, fs.p],
                    branch,
                    eigenvalue: None,
                    switched_to: None,
                    mobility_applications: Some(cont.mobility_applications - apps0),
                });
                let (e, u) = cont.stability(&fs)?;
                fold_null = Some(ft.x.clone());
                let fp = Point {
                    state: fs,
                    tangent: ft,
                    residual: res,
                    newton: 0,
                    gmres: 0,
                    eigs: e,
                    unstable: u,
                    ds,
                    fold: true,
                    branch,
                    branch_point: false,
                };
                out.emit(cont.prep, &fp)?;
                count += 1;
            }
        }
        let (e, u) = cont.stability(&s)?;
        let l = extent(&s.x, axis);
        if !quiet {
            eprintln!(
                "  point {:>3}  {}{param} = {:.6}  l = {l:.5}  newton {nit}  gmres {gm}  ds {ds:.3e}  unstable {}{}  eigs {}",
                out.n + 1,
                if branch > 0 { format!("[branch {branch}] ") } else { String::new() },
                s.p,
                u.map_or("?".to_string(), |u| u.to_string()),
                match Verdict::of(&e).rotation_mode {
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
        let outside = s.p < lim.lo - 1e-12 || s.p > lim.hi + 1e-12;
        let np = Point {
            state: s,
            tangent: t,
            residual: res,
            newton: nit,
            gmres: gm,
            eigs: e,
            unstable: u,
            ds,
            fold: false,
            branch,
            branch_point: false,
        };
        if let (Some(a0), Some(b0)) = (last.unstable, np.unstable) {
            match &fold_null {
                None if a0 != b0 => {
                    work.candidates.push(Candidate { a: last.clone(), b: np.clone(), ds, fold_null: None })
                }
                // a fold moves exactly one real eigenvalue through zero; any other crossing in the
                // same step is a branch point (the Fig. 10b rectangle's pitchfork lies 1.2e-4 in
                // Ca from its fold)
                Some(null) if !crossings_besides_fold(&last.eigs, &np.eigs, null).is_empty() => work
                    .candidates
                    .push(Candidate { a: last.clone(), b: np.clone(), ds, fold_null: Some(null.clone()) }),
                _ => {}
            }
        }
        out.emit(cont.prep, &np)?;
        count += 1;
        if outside {
            work.current = None;
            return Ok(Some(format!("{param} left [{}, {}]", lim.lo, lim.hi)));
        }
        if l > lim.max_stretch {
            work.current = None;
            return Ok(Some(format!("l = {l:.3} exceeds stop.max_stretch * l_rest")));
        }
        if nit <= 4 {
            ds = (ds * 1.5).min(lim.ds_max);
        }
        last = np;
        work.current = Some((last.clone(), ds, count));
        out.save(work)?;
    }
}

/// Locate the branch point(s) of the candidate `c` (of branch `work.cand_branch`), write each
/// located one as a `branch_point` row, and switch onto the new branch there while fewer than
/// `branches` exist (its first point, at arclength `ds` from the branch point, joins
/// `work.todo`).
#[allow(clippy::too_many_arguments)]
fn locate_and_switch(
    cont: &mut Continuation,
    work: &mut Work,
    out: &mut Rows,
    c: Candidate,
    branches: usize,
    ds_switch: f64,
    lim: &Limits,
    quiet: bool,
) -> anyhow::Result<()> {
    let Candidate { a: pa, b: pb, ds, fold_null } = c;
    let (axis, branch) = (lim.axis, work.cand_branch);
    let param = out.param.clone();
    // every real eigenvalue that changed sign in the interval: two pitchforks can fall between
    // two points (the paper-mesh rectangle has a second one 0.0014 past the first)
    let pairs = match &fold_null {
        Some(v) => crossings_besides_fold(&pa.eigs, &pb.eigs, v),
        None => sign_changes(&pa.eigs, &pb.eigs),
    };
    let jobs: Vec<Option<(usize, usize)>> =
        if pairs.is_empty() { vec![None] } else { pairs.into_iter().map(Some).collect() };
    for pair in jobs {
        let mut sp = Special {
            param: pb.state.p,
            l: extent(&pb.state.x, axis),
            kind: "branch_point_candidate".into(),
            bracket: [pa.state.p, pb.state.p],
            branch,
            eigenvalue: None,
            switched_to: None,
            mobility_applications: None,
        };
        let located = match pair {
            Some((i, j)) => {
                let apps0 = cont.mobility_applications;
                let r = cont.locate_branch_point(&pa.state, &pa.tangent, ds, &pa.eigs[i], &pb.eigs[j])?;
                sp.mobility_applications = Some(cont.mobility_applications - apps0);
                r
            }
            None => None,
        };
        let Some(bp) = located else {
            if !quiet {
                eprintln!(
                    "  branch point candidate between {param} = {:.6} and {:.6}: no eigenvalue crossing located",
                    sp.bracket[0], sp.bracket[1]
                );
            }
            work.bps.push(sp);
            continue;
        };
        sp.kind = "branch_point".into();
        sp.param = bp.state.p;
        sp.l = extent(&bp.state.x, axis);
        sp.eigenvalue = Some(bp.eig.re);
        if !quiet {
            eprintln!(
                "  branch point at {param} = {:.8}, l = {:.5}, critical eigenvalue {:.3e} (z {:.2}), {} secant steps ({} mobility applications)",
                bp.state.p, sp.l, bp.eig.re, bp.eig.out_of_plane, bp.iterations, sp.mobility_applications.unwrap_or(0)
            );
        }
        let u = unstable_deforming_count(&bp.eigs);
        let bpt = Point {
            state: bp.state.clone(),
            tangent: bp.tangent.clone(),
            residual: bp.residual,
            newton: 0,
            gmres: 0,
            eigs: bp.eigs.clone(),
            unstable: Some(u),
            ds,
            fold: false,
            branch,
            branch_point: true,
        };
        out.emit(cont.prep, &bpt)?;
        let next = work.created;
        if next < branches {
            match cont.switch_branch(&bp, ds_switch)? {
                Some((s, t, res, nit, gm)) => {
                    let (e, u) = cont.stability(&s)?;
                    if !quiet {
                        eprintln!(
                            "  switched onto branch {next} at {param} = {:.8}, l = {:.5}",
                            s.p,
                            extent(&s.x, axis)
                        );
                    }
                    sp.switched_to = Some(next);
                    work.created += 1;
                    let pt = Point {
                        state: s,
                        tangent: t,
                        residual: res,
                        newton: nit,
                        gmres: gm,
                        eigs: e,
                        unstable: u,
                        ds: ds_switch,
                        fold: false,
                        branch: next,
                        branch_point: false,
                    };
                    out.emit(cont.prep, &pt)?;
                    work.todo.insert(0, (pt, ds_switch));
                }
                None => {
                    if !quiet {
                        eprintln!("  branch switching at {param} = {:.8} failed (corrector)", bp.state.p);
                    }
                }
            }
        }
        work.bps.push(sp);
    }
    Ok(())
}
