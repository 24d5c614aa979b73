//! `lamina continue --fold-curve --param P1 --from A --to B --param2 P2 --to2 C --out DIR`
//!
//! The fold curve in two parameters and its cusp (`lamina::solve::fold_curve`): a continuation in
//! `--param` from `--from` towards `--to` at the scene's value of `--param2` (`--set` it) finds
//! its folds (no eigenvalues); from fold number `--fold` (0: the first) the fold curve is followed
//! in `--param2` towards `--to2`, through a cusp (where the two folds of the one-parameter branch
//! meet: the bistable window closes) and back along the other fold, until `--param2` leaves the
//! range between its start and `--to2`, or `--max-points`. Steps in the chart: `--ds2` (first),
//! `--ds2-max`.
//!
//! Writes `fold_curve.csv` (one row per point: `param2, param, l, f, kappa, f_q, t_sigma, t_q,
//! h, evals, cusp`: the fold test function, the cusp test function, `df/dparam2`, the curve's
//! tangent in the chart, the step and its evaluations; `cusp = 1` on a located cusp),
//! `fold_curve.svg` (param against param2, the cusp marked), `manifest.json` (`"cusps"`, the
//! start fold, `"status"`), `scene.toml` and `checkpoint.json` (the cusp's state, else the last
//! point's). SIGINT / SIGTERM stop it after the current point (status `interrupted`); there is
//! no `--resume`.

use super::cont::{check_args, first_state, read_scene, Args};
use anyhow::Context;
use lamina::io::folder::Status;
use lamina::io::plot::{Plot, Series};
use lamina::run::manifest::{CuspRecord, FoldCurveManifest, FoldCurveSection, StartFold};
use lamina::run::problem::SheetProblem;
use lamina::run::steady::{check_param, get_param, prepare, Folder, ParamAxis};
use lamina::solve::continuation::{follow_branches, ContOptions, Event, Observer, ObserverError, Point, PointKind};
use lamina::solve::fold_curve::{follow_fold_curve, FoldCurveOptions, FoldPoint};
use lamina::solve::problem::{SteadyProblem, TwoParamProblem};
use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
use std::time::Instant;

/// The first continuation: stops after fold number `want`, prints its folds.
struct UntilFold<'i> {
    want: usize,
    folds: usize,
    quiet: bool,
    param: String,
    interrupt: &'i AtomicUsize,
}

impl Observer<SheetProblem> for UntilFold<'_> {
    fn point(&mut self, _: &mut SheetProblem, _: &Point, kind: PointKind) -> Result<(), ObserverError> {
        if kind == PointKind::Fold {
            self.folds += 1;
        }
        Ok(())
    }
    fn event(&mut self, _: &SheetProblem, event: &Event) {
        if let (Event::Fold(sp), false) = (event, self.quiet) {
            eprintln!("  fold at {} = {:.8}, l = {:.5}", self.param, sp.param, sp.l);
        }
    }
    fn stop(&self) -> bool {
        self.folds > self.want || self.interrupt.load(SeqCst) != 0
    }
}

/// A `fold_curve.csv` row.
fn row(fp: &FoldPoint, l: f64) -> String {
    format!(
        "{:.10e},{:.10},{:.8},{:.3e},{:.6e},{:.6e},{:.6},{:.6},{:.4e},{},{}",
        fp.p2,
        fp.state.p,
        l,
        fp.f,
        fp.kappa,
        fp.f_q,
        fp.t[0],
        fp.t[1],
        fp.h,
        fp.evals,
        u8::from(fp.cusp)
    )
}

/// The fold curve's second parameter, checked: its name and axis, the scene (with `--param` set
/// to `from`), where it starts (the scene's value) and where it goes (`--to2`).
struct Second {
    name2: String,
    axis2: ParamAxis,
    scene: lamina::scene::Scene,
    from2: f64,
    to2: f64,
}

/// The flags of `--fold-curve` checked ([`Second`]), and the steps of its chart.
fn second_param(a: &Args, axis: ParamAxis, from: f64) -> anyhow::Result<Second> {
    if a.resume {
        anyhow::bail!("--fold-curve has no --resume: start it again (--force)");
    }
    let name2 =
        a.param2.as_deref().context("--fold-curve needs --param2 (the second parameter: ca, c, kb, hydro.alpha)")?;
    let axis2: ParamAxis = name2.parse()?;
    if axis2 == axis {
        anyhow::bail!("--param2 {name2}: the same as --param; a fold curve needs two different parameters");
    }
    let to2 = a.to2.context("--fold-curve needs --to2 (where the second parameter goes)")?;
    let mut sets = a.set.clone();
    sets.push(format!("{}={from}", a.param));
    let scene = read_scene(a, &sets)?;
    let from2 = get_param(&scene, axis2);
    if !(to2.is_finite() && to2 != from2) {
        anyhow::bail!("--to2 {to2}: need a finite value other than the scene's {name2} = {from2}");
    }
    check_param(&scene, axis2, from2).map_err(|m| anyhow::anyhow!("{name2} = {from2}: {m}"))?;
    check_param(&scene, axis2, to2).map_err(|m| anyhow::anyhow!("--to2 {to2}: {m}"))?;
    for (name, v) in [("--ds2", a.ds2), ("--ds2-max", a.ds2_max)] {
        if !(v.is_finite() && v > 0.0) {
            anyhow::bail!("{name} {v}: must be a finite positive number (a step in the fold curve's chart)");
        }
    }
    if a.ds2 > a.ds2_max {
        anyhow::bail!("--ds2 {} --ds2-max {}: need ds2 <= ds2_max", a.ds2, a.ds2_max);
    }
    Ok(Second { name2: name2.to_string(), axis2, scene, from2, to2 })
}

/// `fold_curve.svg`: `--param` against `--param2`, the cusps marked.
fn write_plot(
    a: &Args,
    name2: &str,
    pts: Vec<(f64, f64)>,
    curve: Option<&lamina::solve::fold_curve::FoldCurve>,
) -> anyhow::Result<()> {
    // the plot: param against param2, the cusp marked
    let mut plot = Plot {
        title: format!("fold curve: {} against {name2}", a.param),
        xlabel: name2.to_string(),
        ylabel: a.param.clone(),
        series: vec![Series { label: "folds".into(), points: pts, dashed: false, markers: false }],
        log_x: false,
        log_y: false,
    };
    for c in curve.iter().flat_map(|c| &c.cusps) {
        plot.series.push(Series {
            label: "cusp".into(),
            points: vec![(c.point.p2, c.point.state.p)],
            dashed: false,
            markers: true,
        });
    }
    plot.write_svg(&a.out.join("fold_curve.svg")).context("fold_curve.svg")?;
    Ok(())
}

/// The manifest's `cusps`: each cusp's parameters, extent, curvature, bracket and trials.
fn cusps_of(curve: Option<&lamina::solve::fold_curve::FoldCurve>, problem: &SheetProblem) -> Vec<CuspRecord> {
    curve
        .iter()
        .flat_map(|c| &c.cusps)
        .map(|c| CuspRecord {
            param: c.point.state.p,
            param2: c.point.p2,
            l: problem.size(&c.point.state.x),
            kappa: c.point.kappa,
            bracket2: c.bracket2,
            trials: c.trials,
        })
        .collect()
}

/// `lamina continue --fold-curve` (module docs); `axis` and `from` are checked by the caller.
/// `lamina continue --fold-curve`: the parameters checked as `continue` checks them, then
/// [`main`].
pub fn run(a: Args) -> anyhow::Result<()> {
    let scene = read_scene(&a, &a.set)?;
    let (axis, from, _) = check_args(&a, &scene)?;
    main(&a, axis, from)
}

pub fn main(a: &Args, axis: ParamAxis, from: f64) -> anyhow::Result<()> {
    let Second { name2, axis2, scene, from2, to2 } = second_param(a, axis, from)?;
    let name2 = name2.as_str();
    let threads = super::init_threads(a.threads)?;
    let interrupt = super::install_interrupt()?;
    let wall = Instant::now();
    let mut p = prepare(scene)?;
    let scene_hash = p.scene.trajectory_hash();
    let folder = Folder::create(&a.out, a.force)?;
    folder.write_text("scene.toml", &p.scene.to_toml())?;
    if !a.quiet {
        eprintln!(
            "lamina continue --fold-curve: {} nodes, the folds in {} (from {from} towards {}) followed in {name2} from {from2} towards {to2}, {threads} threads, output in {}",
            p.mesh.nodes.len(),
            a.param,
            a.to,
            a.out.display()
        );
    }
    let start = first_state(a, &mut p, from, &interrupt)?;
    let n_nodes = p.mesh.nodes.len();
    let copts = ContOptions {
        from,
        to: a.to,
        ds: a.ds,
        ds_max: a.ds_max,
        max_points: a.max_points,
        eigs: 0,
        branches: 1,
        ..p.cont_options()
    };
    let mut problem = SheetProblem::new(p, axis)?.with_second(axis2)?;
    let mut until = UntilFold { want: a.fold, folds: 0, quiet: a.quiet, param: a.param.clone(), interrupt: &interrupt };
    let set = follow_branches(&mut problem, start, &copts, &mut until).map_err(|e| anyhow::Error::new(e.error))?;
    let Some(fold) = set.points.iter().filter(|q| q.fold).nth(a.fold).cloned() else {
        anyhow::bail!(
            "no fold number {} (counting from 0) on the branch in {} from {from} towards {} at {name2} = {from2} ({} found; {}): \
             choose --from/--to around a fold, or another --fold",
            a.fold,
            a.param,
            a.to,
            set.folds.len(),
            set.messages.join("; ")
        );
    };
    // the curve
    let path = a.out.join("fold_curve.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&path).with_context(|| format!("{}", path.display()))?);
    writeln!(csv, "{name2},{},l,f,kappa,f_q,t_sigma,t_q,h,evals,cusp", a.param)?;
    let fo = FoldCurveOptions {
        from2,
        to2,
        ds: a.ds2,
        ds_max: a.ds2_max,
        max_points: a.max_points,
        tol: copts.tol,
        ..Default::default()
    };
    let mut write_err: Option<std::io::Error> = None;
    let mut pts: Vec<(f64, f64)> = Vec::new();
    let quiet = a.quiet;
    let param = a.param.clone();
    let curve = follow_fold_curve(&mut problem, &fold, &copts, &fo, &mut |pr, fp| {
        let l = pr.size(&fp.state.x);
        if let Err(e) = writeln!(csv, "{}", row(fp, l)).and_then(|_| csv.flush()) {
            write_err.get_or_insert(e);
        }
        if !fp.cusp {
            pts.push((fp.p2, fp.state.p));
        }
        if !quiet {
            eprintln!(
                "  {}{name2} = {:.6e}  {param} = {:.8}  l = {l:.5}  kappa {:+.4e}  h {:.3e}  evals {}",
                if fp.cusp { "cusp: " } else { "" },
                fp.p2,
                fp.state.p,
                fp.kappa,
                fp.h,
                fp.evals
            );
        }
        write_err.is_none() && interrupt.load(SeqCst) == 0
    });
    drop(csv);
    if let Some(e) = write_err {
        return Err(anyhow::Error::new(e).context(format!("{}", path.display())));
    }
    let sig = interrupt.load(SeqCst);
    let (status, message, curve) = match curve {
        Ok(c) if sig != 0 => (Status::Interrupted, format!("interrupted by signal {sig}"), Some(c)),
        Ok(c) => (Status::Finished, c.message.clone(), Some(c)),
        Err(e) => (Status::Failed, format!("failed: {e:#}"), None),
    };
    let cusps = cusps_of(curve.as_ref(), &problem);
    write_plot(a, name2, pts, curve.as_ref())?;
    if let Some(c) = &curve {
        let last = c.cusps.first().map(|q| &q.point).or(c.points.last());
        if let Some(fp) = last {
            problem.set_param2(fp.p2)?;
            problem.set_param(fp.state.p)?;
            folder.checkpoint(&problem.prep, SheetProblem::positions(&fp.state.x))?;
        }
    }
    let section = FoldCurveSection {
        mode: FoldCurveSection::MODE.into(),
        message: message.clone(),
        param: a.param.clone(),
        param2: name2.to_string(),
        from,
        to: a.to,
        from2,
        to2,
        start_fold: StartFold { param: fold.state.p, param2: from2, l: problem.size(&fold.state.x), index: a.fold },
        cusps,
        points: curve.as_ref().map_or(0, |c| c.points.len()),
        mobility_applications: set.applications + curve.as_ref().map_or(0, |c| c.applications),
        n_nodes,
        wall_time_s: wall.elapsed().as_secs_f64(),
    };
    let kernel = problem.prep.sys.mobility().describe();
    let mut manifest = FoldCurveManifest::new(status, problem.prep.scene.clone(), threads, kernel, true, section);
    // the hash of the scene the curve started from, as `lamina continue` writes it
    manifest.scene_hash = scene_hash;
    manifest.write(&a.out)?;
    if sig != 0 {
        eprintln!("continue --fold-curve: interrupted by signal {sig}; the points so far are in {}", a.out.display());
        std::process::exit(128 + sig as i32);
    }
    if status == Status::Failed {
        anyhow::bail!("continue --fold-curve {message}");
    }
    let c = curve.expect("a curve when not failed");
    println!(
        "continue --fold-curve: {} points, {} cusp(s){}; {message}; wall time {:.1} s\n  outputs in {}/: fold_curve.csv, fold_curve.svg, manifest.json",
        c.points.len(),
        c.cusps.len(),
        c.cusps
            .iter()
            .map(|q| format!(" at {name2} = {:.6e}, {} = {:.7}", q.point.p2, a.param, q.point.state.p))
            .collect::<String>(),
        wall.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
