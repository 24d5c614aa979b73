//! `lamina continue [SCENE.toml] --param ca --from A --to B --out DIR [--ds DS] [--eigs N]`
//!
//! Follows a branch of steady states in a scene key (`ca`, `c`, `kb`, `hydro.alpha`) by
//! pseudo-arclength continuation (`lamina::solve::continuation`): a Newton steady state at
//! `--from` (from the scene's initial state), then steps towards `--to` through folds, until the
//! parameter leaves `[from, to]`, `--max-points` is reached, or the sheet stretches beyond
//! `stop.max_stretch`. Writes `branch.csv` (one row per point: `param, l, lx, ly, lz, dmax, area,
//! e_elastic, e_bending, unstable`, then with `--eigs N > 0` `unstable_in_plane` (the unstable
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
//! Branch points: with `--eigs N > 0`, a change of the unstable count without a fold (or, in a
//! step with a fold, a real eigenvalue crossing besides the fold's own) is located
//! (`Continuation::locate_branch_point`: the crossing eigenvalue by regula falsi) and written
//! as a `branch_point` row (`branch_point = 1`; `kind: "branch_point"` in the manifest, with the
//! critical eigenvalue), or kept as a `branch_point_candidate` when no real eigenvalue crossing
//! is found. At each located one, up to `--branches` in all, the new branch is entered along the
//! critical eigenvector (`Continuation::switch_branch`) and followed like the first; its rows
//! have `branch = 1, 2, ...` (in the order found), and each branch gets up to `--max-points`.

use anyhow::Context;
use lamina::io::plot::{Plot, Series};
use lamina::run::steady::{get_param, prepare, Folder, Prepared};
use lamina::scene::Scene;
use lamina::solve::continuation::{
    crossings_besides_fold, sign_changes, ContOptions, Continuation, Point, Special, State,
};
use lamina::solve::eigs::{unstable_deforming_count, unstable_in_plane_count, unstable_shape_count};
use lamina::solve::newton::{self, extent, residual_floor, solve_steady, SteadyOptions};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `lamina continue`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file (TOML); without it the built-in default scene.
    pub scene: Option<PathBuf>,
    /// The scene key to follow: ca, c, kb or hydro.alpha.
    #[arg(long)]
    pub param: String,
    /// Start value (default: the scene's).
    #[arg(long)]
    pub from: Option<f64>,
    /// End value.
    #[arg(long)]
    pub to: f64,
    #[arg(long, short)]
    pub out: PathBuf,
    /// First arclength step.
    #[arg(long, default_value_t = 0.02)]
    pub ds: f64,
    /// Largest arclength step.
    #[arg(long, default_value_t = 0.3)]
    pub ds_max: f64,
    /// Points per branch, at most.
    #[arg(long, default_value_t = 200)]
    pub max_points: usize,
    /// Branches to follow, at most: the first, and one more for each located branch point
    /// (symmetry-breaking pitchfork) switched at (needs `--eigs` > 0). 1: no switching.
    #[arg(long, default_value_t = 2)]
    pub branches: usize,
    /// Rightmost eigenvalues per point (0: no stability).
    #[arg(long, default_value_t = 3)]
    pub eigs: usize,
    /// In-plane eigenvalues only: for a branch of flat states (z = 0 exactly, e.g. from a flat
    /// start), where in- and out-of-plane modes decouple; follows an in-plane branch point when
    /// out-of-plane modes crowd the rightmost eigenvalues. Out-of-plane stability is then not
    /// computed, and `unstable` counts in-plane modes only.
    #[arg(long)]
    pub eigs_in_plane: bool,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    #[arg(long)]
    pub force: bool,
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let mut scene = match &a.scene {
        Some(p) => Scene::from_file(p, &a.set)?,
        None => Scene::builtin(&a.set)?,
    };
    let p0 = get_param(&scene, &a.param).map_err(anyhow::Error::msg)?;
    let from = a.from.unwrap_or(p0);
    if !(from.is_finite() && a.to.is_finite() && from != a.to) {
        anyhow::bail!("--from {from} --to {}: need two different finite values", a.to);
    }
    if !(a.ds > 0.0 && a.ds_max >= a.ds) {
        anyhow::bail!("--ds {} --ds-max {}: need 0 < ds <= ds_max", a.ds, a.ds_max);
    }
    let set_from = format!("{}={from}", a.param);
    let mut sets = a.set.clone();
    sets.push(set_from);
    scene = match &a.scene {
        Some(p) => Scene::from_file(p, &sets)?,
        None => Scene::builtin(&sets)?,
    };
    if a.branches == 0 {
        anyhow::bail!("--branches 0: need at least 1 (the first branch)");
    }
    let threads = super::init_threads(a.threads)?;
    let interrupt = super::install_interrupt()?;
    let wall = Instant::now();
    let mut p = prepare(scene)?;
    let mut folder = Folder::create(&a.out, a.force)?;
    folder.write_text("scene.toml", &p.scene.to_toml())?;
    let (axis, l_rest, max_stretch) = (p.axis, p.l_rest, p.scene.stop.max_stretch);
    let dir = (a.to - from).signum();
    let lo = from.min(a.to);
    let hi = from.max(a.to);
    if !a.quiet {
        eprintln!(
            "lamina continue: {} nodes, {} from {from} to {}, {threads} threads, output in {}",
            p.mesh.nodes.len(),
            a.param,
            a.to,
            a.out.display()
        );
    }
    // the first point: a steady state at `from`; with the FMM, residuals are resolved only to
    // about a tenth of its tolerance (`newton::FMM_RESIDUAL_FLOOR`)
    let floor = residual_floor(p.sys.mobility.tolerance(p.mesh.nodes.len()));
    let so = SteadyOptions {
        tol: newton::TOL.max(floor),
        l_rest,
        axis,
        m0: p.m0,
        max_stretch,
        dt0: p.default_dt0(),
        coarse: p.coarse.clone(),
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
    let x_ref = r.x.clone();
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
    let bpath = a.out.join("branch.csv");
    let mut bcsv =
        std::io::BufWriter::new(std::fs::File::create(&bpath).with_context(|| format!("{}", bpath.display()))?);
    writeln!(bcsv, "{}", cols.join(","))?;
    bcsv.flush()?;
    // a manifest from the start, so a killed run's folder says what it was
    let manifest_of =
        |status: &str, message: &str, n: usize, folds: &[Special], bps: &[Special], apps: usize, p: &Prepared| {
            serde_json::json!({
                "program": "lamina",
                "version": env!("CARGO_PKG_VERSION"),
                "command": "continue",
                "status": status,
                "param": a.param,
                "from": from,
                "to": a.to,
                "message": message,
                "scene": p.scene,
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
    folder.write_json("manifest.json", &manifest_of("running", "", 0, &[], &[], 0, &p))?;
    let mut out =
        Rows { csv: bcsv, folder: &mut folder, eigs: a.eigs, param: a.param.clone(), plot_pts: Vec::new(), n: 0 };

    let mut points: Vec<Point> = Vec::new();
    let mut folds: Vec<Special> = Vec::new();
    let mut bps: Vec<Special> = Vec::new();
    let mut messages: Vec<String> = Vec::new();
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
        // every point is written (row, frame, checkpoint) as it is accepted
        out.emit(cont.prep, &first)?;
        // branches still to follow (first in, first out), and the number created so far
        let mut todo: Vec<(Point, f64)> = vec![(first, a.ds)];
        let mut created = 1;
        while let Some((first, ds0)) = todo.pop() {
            if lim.interrupt.load(std::sync::atomic::Ordering::SeqCst) != 0 {
                messages.push(format!("interrupted: branch {} and later not followed", first.branch));
                break;
            }
            let branch = first.branch;
            points.push(first);
            let f = follow(&mut cont, &mut points, &mut out, &mut folds, ds0, &lim, quiet)?;
            messages.push(if branch == 0 { f.message.clone() } else { format!("branch {branch}: {}", f.message) });
            // branch points: locate each candidate, switch at the first ones (up to --branches)
            for Candidate { k, end, ds, fold_null } in f.candidates {
                if lim.interrupt.load(std::sync::atomic::Ordering::SeqCst) != 0 {
                    break;
                }
                // every real eigenvalue that changed sign in the interval: two pitchforks can fall
                // between two points (the paper-mesh rectangle has a second one 0.0014 past the first)
                let pairs = match &fold_null {
                    Some(v) => crossings_besides_fold(&points[k].eigs, &points[end].eigs, v),
                    None => sign_changes(&points[k].eigs, &points[end].eigs),
                };
                let jobs: Vec<Option<(usize, usize)>> =
                    if pairs.is_empty() { vec![None] } else { pairs.into_iter().map(Some).collect() };
                for pair in jobs {
                    let (pa, pb) = (&points[k], &points[end]);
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
                            let (sa, ta, ea, eb) =
                                (pa.state.clone(), pa.tangent.clone(), pa.eigs[i].clone(), pb.eigs[j].clone());
                            let apps0 = cont.mobility_applications;
                            let r = cont.locate_branch_point(&sa, &ta, ds, &ea, &eb)?;
                            sp.mobility_applications = Some(cont.mobility_applications - apps0);
                            r
                        }
                        None => None,
                    };
                    let Some(bp) = located else {
                        if !quiet {
                            eprintln!("  branch point candidate between {param} = {:.6} and {:.6}: no eigenvalue crossing located", sp.bracket[0], sp.bracket[1]);
                        }
                        bps.push(sp);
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
                    points.push(bpt);
                    let next = created;
                    if next < a.branches {
                        match cont.switch_branch(&bp, a.ds)? {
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
                                created += 1;
                                let pt = Point {
                                    state: s,
                                    tangent: t,
                                    residual: res,
                                    newton: nit,
                                    gmres: gm,
                                    eigs: e,
                                    unstable: u,
                                    ds: a.ds,
                                    fold: false,
                                    branch: next,
                                    branch_point: false,
                                };
                                out.emit(cont.prep, &pt)?;
                                todo.insert(0, (pt, a.ds));
                            }
                            None => {
                                if !quiet {
                                    eprintln!("  branch switching at {param} = {:.8} failed (corrector)", bp.state.p);
                                }
                            }
                        }
                    }
                    bps.push(sp);
                }
            }
        }
        mobility_applications = cont.mobility_applications;
        Ok(())
    })();
    let mut message = messages.join("; ");
    if let Err(e) = &computed {
        message = if message.is_empty() { format!("failed: {e:#}") } else { format!("{message}; failed: {e:#}") };
    }
    // one run of points per branch, in the order they were found
    let mut plot_pts = std::mem::take(&mut out.plot_pts);
    plot_pts.sort_by_key(|q| q.3);
    let n_points = out.n;
    drop(out);
    let _ = points; // every point is already in branch.csv, sheet.pvd and checkpoint.json
                    // plot: split where the stability changes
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
    let sig = interrupt.load(std::sync::atomic::Ordering::SeqCst);
    let status = match (&computed, sig) {
        (Err(_), _) => "failed",
        (Ok(()), 0) => "finished",
        (Ok(()), _) => "interrupted",
    };
    let manifest = manifest_of(status, &message, n_points, &folds, &bps, mobility_applications, &p);
    folder.write_json("manifest.json", &manifest)?;
    computed?;
    if sig != 0 {
        eprintln!("continue: interrupted by signal {sig} after {n_points} points; they are in {}", a.out.display());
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
    /// Index in `points` of the point before it and of the point after it (the next one, or the
    /// one after a fold located inside the step).
    k: usize,
    end: usize,
    /// Arclength from `points[k]` to `points[end]`.
    ds: f64,
    /// The fold's null vector (its tangent's shape part) when a fold lies inside: that crossing
    /// is the fold's own and not a branch point.
    fold_null: Option<Vec<f64>>,
}

/// One followed branch: its branch point candidates and why it ended.
struct Followed {
    candidates: Vec<Candidate>,
    message: String,
}

/// The outputs of a continuation, written as each point is accepted: a `branch.csv` row
/// (flushed), a frame in `sheet.pvd`, and `checkpoint.json` holding that point. A run that
/// fails or is killed keeps every point it computed.
struct Rows<'f> {
    csv: std::io::BufWriter<std::fs::File>,
    folder: &'f mut Folder,
    eigs: usize,
    param: String,
    /// (param, l, unstable, branch) of every point but branch points, for `branch.svg`.
    plot_pts: Vec<(f64, f64, bool, usize)>,
    n: usize,
}

impl Rows<'_> {
    fn emit(&mut self, p: &mut Prepared, pt: &Point) -> anyhow::Result<()> {
        p.set_param(&self.param, pt.state.p).map_err(anyhow::Error::msg)?;
        let (o, _) = p.measure(&pt.state.x)?;
        let mut row = vec![
            format!("{:.10}", pt.state.p),
            format!("{:.8}", o.l),
            format!("{:.8}", o.lx),
            format!("{:.8}", o.ly),
            format!("{:.8}", o.lz),
            format!("{:.8}", o.dmax),
            format!("{:.8}", o.area),
            format!("{:.8e}", o.e_elastic),
            format!("{:.8e}", o.e_bending),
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
                    row.push(format!("{:.8e}", e.re));
                    row.push(format!("{:.8e}", e.im));
                    row.push(format!("{:.3}", e.out_of_plane));
                    row.push(format!("{:.3}", e.material_rotation));
                }
                None => {
                    for _ in 0..4 {
                        row.push(String::new());
                    }
                }
            }
        }
        row.extend([
            format!("{:.3e}", pt.residual),
            format!("{:.4e}", pt.ds),
            pt.newton.to_string(),
            pt.gmres.to_string(),
            u8::from(pt.fold).to_string(),
            pt.branch.to_string(),
            u8::from(pt.branch_point).to_string(),
            format!("{:.4e}", o.mirror_x),
            format!("{:.4e}", o.mirror_y),
            format!("{:.4e}", o.mirror_z),
        ]);
        // the frame and the checkpoint first, the row last: a run killed in between never has a
        // row without its frame
        self.folder.frame(p, &pt.state.x, self.n as f64)?;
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

/// Follow a branch from its first point (already computed, the last of `points`) with first
/// step `ds`, through folds (appended to `folds`), until a limit of `lim` ends it. Each point
/// is appended to `points` and written by `out` as it is accepted.
fn follow(
    cont: &mut Continuation,
    points: &mut Vec<Point>,
    out: &mut Rows,
    folds: &mut Vec<Special>,
    ds: f64,
    lim: &Limits,
    quiet: bool,
) -> anyhow::Result<Followed> {
    let first = points.last().expect("the first point").clone();
    let branch = first.branch;
    let axis = lim.axis;
    let param = out.param.clone();
    let start = points.len() - 1;
    let mut candidates = Vec::new();
    let mut ds = ds;
    let message;
    loop {
        let sig = lim.interrupt.load(std::sync::atomic::Ordering::SeqCst);
        if sig != 0 {
            message = format!("interrupted by signal {sig}");
            break;
        }
        if points.len() - start >= lim.max_points {
            message = format!("reached --max-points {}", lim.max_points);
            break;
        }
        let last = points.last().expect("one point").clone();
        let Some((s, res, nit, gm)) = cont.correct(&last.state, &last.tangent, ds)? else {
            ds *= 0.5;
            if ds < lim.ds_min {
                message = format!("the corrector failed down to ds = {ds:.2e} at {param} = {:.6}", last.state.p);
                break;
            }
            continue;
        };
        let (t, _) = cont.tangent(&s, Some(&last.tangent), 0.0)?;
        // a fold between last and s?
        let mut folded = false;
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
                folds.push(Special {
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
                points.push(fp);
                folded = true;
            }
        }
        let (e, u) = cont.stability(&s)?;
        if let (Some(a0), Some(b0)) = (last.unstable, u) {
            let k = if folded { points.len() - 2 } else { points.len() - 1 };
            if a0 != b0 && !folded {
                candidates.push(Candidate { k, end: k + 1, ds, fold_null: None });
            } else if folded {
                // a fold moves exactly one real eigenvalue through zero; any other crossing in the
                // same step is a branch point (the Fig. 10b rectangle's pitchfork lies 1.2e-4 in
                // Ca from its fold)
                let null = &points[k + 1].tangent.x;
                if !crossings_besides_fold(&last.eigs, &e, null).is_empty() {
                    candidates.push(Candidate { k, end: k + 2, ds, fold_null: Some(null.clone()) });
                }
            }
        }
        let l = extent(&s.x, axis);
        if !quiet {
            eprintln!(
                "  {}{param} = {:.6}  l = {l:.5}  newton {nit}  gmres {gm}  ds {ds:.3e}  unstable {:?}  eigs {}",
                if branch > 0 { format!("[branch {branch}] ") } else { String::new() },
                s.p,
                u,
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
        out.emit(cont.prep, &np)?;
        points.push(np);
        if outside {
            message = format!("{param} left [{}, {}]", lim.lo, lim.hi);
            break;
        }
        if l > lim.max_stretch {
            message = format!("l = {l:.3} exceeds stop.max_stretch * l_rest");
            break;
        }
        if nit <= 4 {
            ds = (ds * 1.5).min(lim.ds_max);
        }
    }
    Ok(Followed { candidates, message })
}
