//! Continuation as a library call, in-process: small analytic problems with known folds, a
//! known branch point and its switched branch, a stopped continuation resumed, and fold curves
//! with a known cusp; and the sheet itself on a coarse mesh.

use lamina::model::system::SimError;
use lamina::solve::continuation::{
    follow_branches, real_eig, BranchSet, ContOptions, Observer, ObserverError, Point, PointKind, Start, State,
};
use lamina::solve::eigs::Eig;
use lamina::solve::fold_curve::{follow_fold_curve, FoldCurveOptions};
use lamina::solve::problem::{InnerSolve, Residual, SteadyProblem, TwoParamProblem};

/// `dx/dt = G(x; p)` on `R^2` with an analytic Jacobian and `dG/dp`.
struct Analytic {
    g: fn(&[f64], f64, f64) -> [f64; 2],
    j: fn(&[f64], f64, f64) -> [[f64; 2]; 2],
    gp: fn(&[f64], f64, f64) -> [f64; 2],
    p: f64,
    /// A second parameter (fold curves).
    q: f64,
    evals: usize,
}

/// No preconditioning.
struct NoPc;
impl InnerSolve for NoPc {
    fn solve_in_place(&mut self, _v: &mut [f64]) {}
}

/// The eigenpairs of a real 2x2 matrix with real eigenvalues, rightmost first (unit vectors).
fn eig2(m: [[f64; 2]; 2]) -> Vec<Eig> {
    let tr = m[0][0] + m[1][1];
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
    let mut out = Vec::new();
    for l in [0.5 * tr + disc, 0.5 * tr - disc] {
        // a null vector of m - l I: the larger of its rows' perpendiculars
        let r0 = [m[0][0] - l, m[0][1]];
        let r1 = [m[1][0], m[1][1] - l];
        let (a, b) = if r0[0].hypot(r0[1]) >= r1[0].hypot(r1[1]) { (r0[0], r0[1]) } else { (r1[0], r1[1]) };
        let v = if a.hypot(b) < 1e-14 { [1.0, 0.0] } else { [-b, a] };
        let n = v[0].hypot(v[1]);
        out.push(real_eig(l, vec![v[0] / n, v[1] / n]));
    }
    out
}

impl SteadyProblem for Analytic {
    type Lin = Vec<f64>;
    type Pc = NoPc;
    fn dim(&self) -> usize {
        2
    }
    fn param_name(&self) -> String {
        "p".into()
    }
    fn param(&self) -> f64 {
        self.p
    }
    fn set_param(&mut self, p: f64) -> Result<(), SimError> {
        self.p = p;
        Ok(())
    }
    fn linearize(&mut self, x: &[f64]) -> Result<Vec<f64>, SimError> {
        self.evals += 1;
        Ok(x.to_vec())
    }
    fn residual(
        &mut self,
        x: &[f64],
        _lam: f64,
        _t: Option<&[f64]>,
        _x_ref: &[f64],
    ) -> Result<Residual<Vec<f64>>, SimError> {
        self.evals += 1;
        let g = (self.g)(x, self.p, self.q);
        Ok(Residual { lin: x.to_vec(), r: g.to_vec(), rel: g[0].hypot(g[1]) })
    }
    fn dgdp(&mut self, x: &[f64], p: f64, _lin: &Vec<f64>) -> Result<Vec<f64>, SimError> {
        Ok((self.gp)(x, p, self.q).to_vec())
    }
    fn begin_products(&mut self, _exact: bool) -> bool {
        true
    }
    fn jvp(&mut self, lin: &Vec<f64>, w: &[f64], out: &mut [f64]) -> Result<(), SimError> {
        let m = (self.j)(lin, self.p, self.q);
        out[0] = m[0][0] * w[0] + m[0][1] * w[1];
        out[1] = m[1][0] * w[0] + m[1][1] * w[1];
        Ok(())
    }
    fn preconditioner(&mut self, _lin: &Vec<f64>, _kept: Option<NoPc>) -> Result<NoPc, SimError> {
        Ok(NoPc)
    }
    fn stability(&mut self, x: &[f64], count: usize) -> Result<(Vec<Eig>, Option<usize>), SimError> {
        let mut e = eig2((self.j)(x, self.p, self.q));
        e.truncate(count);
        let u = e.iter().filter(|v| v.re > 0.0).count();
        Ok((e, Some(u)))
    }
    fn applications(&self) -> usize {
        self.evals
    }
}

impl TwoParamProblem for Analytic {
    fn param2_name(&self) -> String {
        "q".into()
    }
    fn param2(&self) -> f64 {
        self.q
    }
    fn set_param2(&mut self, v: f64) -> Result<(), SimError> {
        self.q = v;
        Ok(())
    }
}

/// The S-curve `p = x^3 - 3x` (`G_0 = p - x^3 + 3x`) with a slaved stable `y = x^2 / 2`
/// (`G_1 = x^2 - 2y`): folds at `p = 2` (x = -1) and `p = -2` (x = 1), unstable between them.
fn s_curve(p: f64) -> Analytic {
    Analytic {
        g: |x, p, _| [p - x[0].powi(3) + 3.0 * x[0], x[0] * x[0] - 2.0 * x[1]],
        j: |x, _, _| [[3.0 - 3.0 * x[0] * x[0], 0.0], [2.0 * x[0], -2.0]],
        gp: |_, _, _| [1.0, 0.0],
        p,
        q: 0.0,
        evals: 0,
    }
}

/// The supercritical pitchfork `G_0 = p x - x^3` with `G_1 = x^2 - y`: the trivial branch loses
/// stability at the branch point `p = 0`, where the branch `x^2 = p, y = p` leaves it (stable).
fn pitchfork(p: f64) -> Analytic {
    Analytic {
        g: |x, p, _| [p * x[0] - x[0].powi(3), x[0] * x[0] - x[1]],
        j: |x, p, _| [[p - 3.0 * x[0] * x[0], 0.0], [2.0 * x[0], -1.0]],
        gp: |x, _, _| [x[0], 0.0],
        p,
        q: 0.0,
        evals: 0,
    }
}

/// Records each point and its kind; stops after `stop_after` points.
#[derive(Default)]
struct Record {
    kinds: Vec<PointKind>,
    ps: Vec<f64>,
    stop_after: Option<usize>,
    progress_calls: usize,
}

impl<P: SteadyProblem> Observer<P> for Record {
    fn point(&mut self, problem: &mut P, pt: &Point, kind: PointKind) -> Result<(), ObserverError> {
        // the problem is at the point's parameter
        assert_eq!(problem.param(), pt.state.p);
        self.kinds.push(kind);
        self.ps.push(pt.state.p);
        Ok(())
    }
    fn progress(&mut self, _: &lamina::solve::continuation::Progress) -> Result<(), ObserverError> {
        self.progress_calls += 1;
        Ok(())
    }
    fn stop(&self) -> bool {
        self.stop_after.is_some_and(|n| self.kinds.len() >= n)
    }
}

/// Newton on `G(., p) = 0` from `x` (analytic Jacobian).
fn newton(pr: &Analytic, mut x: [f64; 2]) -> [f64; 2] {
    for _ in 0..50 {
        let g = (pr.g)(&x, pr.p, pr.q);
        let m = (pr.j)(&x, pr.p, pr.q);
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        let dx0 = (g[0] * m[1][1] - g[1] * m[0][1]) / det;
        let dx1 = (m[0][0] * g[1] - m[1][0] * g[0]) / det;
        x = [x[0] - dx0, x[1] - dx1];
    }
    x
}

fn start(pr: &Analytic, x: [f64; 2]) -> Start {
    let x = newton(pr, x);
    Start::Steady { state: State { x: x.to_vec(), lam: 0.0, p: pr.p }, residual: 0.0, newton: 0, gmres: 0 }
}

fn opts(from: f64, to: f64) -> ContOptions {
    ContOptions { from, to, ds: 0.1, ds_max: 0.3, eigs: 2, fold_tol: 1e-10, tol: 1e-12, ..Default::default() }
}

#[test]
fn an_s_curve_passes_both_folds_at_their_known_parameters() {
    let mut pr = s_curve(-3.0);
    let st = start(&pr, [-2.0, 2.0]);
    let mut rec = Record::default();
    let set = follow_branches(&mut pr, st, &opts(-3.0, 3.0), &mut rec).unwrap();
    assert_eq!(set.messages, vec!["p left [-3, 3]".to_string()], "{:?}", set.messages);
    assert_eq!(set.folds.len(), 2, "{:?}", set.folds);
    // in order along the branch: p = 2 at x = -1, then p = -2 at x = 1
    assert!((set.folds[0].param - 2.0).abs() < 1e-8, "{:?}", set.folds[0]);
    assert!((set.folds[1].param + 2.0).abs() < 1e-8, "{:?}", set.folds[1]);
    let fold_pts: Vec<&Point> = set.points.iter().filter(|p| p.fold).collect();
    assert_eq!(fold_pts.len(), 2);
    assert!((fold_pts[0].state.x[0] + 1.0).abs() < 1e-4 && (fold_pts[1].state.x[0] - 1.0).abs() < 1e-4);
    for f in &fold_pts {
        assert!(f.tangent.p.abs() < 1e-4, "tau_p at the fold: {}", f.tangent.p);
    }
    assert!(set.branch_points.is_empty(), "{:?}", set.branch_points);
    // every point on the curve; stable outside the folds, one unstable mode between them
    for pt in &set.points {
        let x = pt.state.x[0];
        assert!((pt.state.p - (x.powi(3) - 3.0 * x)).abs() < 1e-9, "off the curve: {pt:?}");
        assert!((pt.state.x[1] - 0.5 * x * x).abs() < 1e-9);
        if (x.abs() - 1.0).abs() > 1e-3 {
            assert_eq!(pt.unstable, Some(usize::from(x.abs() < 1.0)), "x = {x}");
        }
    }
    // the observer saw every point, in order, the first one first
    assert_eq!(rec.kinds.len(), set.points.len());
    assert_eq!(rec.kinds[0], PointKind::First);
    assert_eq!(rec.kinds.iter().filter(|k| **k == PointKind::Fold).count(), 2);
    assert_eq!(rec.ps, set.points.iter().map(|p| p.state.p).collect::<Vec<_>>());
    assert!(rec.progress_calls >= set.points.len() - 2);
    assert!(!set.interrupted && set.applications > 0);
}

#[test]
fn a_pitchfork_is_located_and_its_branch_followed() {
    let mut pr = pitchfork(-0.5);
    let st = start(&pr, [0.0, 0.0]);
    let o = ContOptions { branches: 2, ds: 0.05, ..opts(-0.5, 0.5) };
    let set = follow_branches(&mut pr, st, &o, &mut Record::default()).unwrap();
    let bps: Vec<_> = set.branch_points.iter().filter(|b| b.kind == "branch_point").collect();
    assert_eq!(bps.len(), 1, "{:?}", set.branch_points);
    assert!(bps[0].param.abs() < 1e-8, "branch point at {}", bps[0].param);
    assert!(bps[0].eigenvalue.unwrap().abs() < 1e-8);
    assert_eq!(bps[0].switched_to, Some(1));
    assert_eq!(set.branches, 2);
    let (main, new): (Vec<&Point>, Vec<&Point>) = set.points.iter().partition(|p| p.branch == 0);
    assert!(new.len() >= 3, "{new:?}");
    for pt in main.iter().filter(|p| !p.branch_point) {
        assert!(pt.state.x[0].abs() < 1e-12, "the trivial branch: {pt:?}");
        if pt.state.p.abs() > 1e-6 {
            assert_eq!(pt.unstable, Some(usize::from(pt.state.p > 0.0)), "{pt:?}");
        }
    }
    for pt in &new {
        let (x, p) = (pt.state.x[0], pt.state.p);
        assert!(x.abs() > 1e-3 && p > 0.0, "{pt:?}");
        assert!((x * x - p).abs() < 1e-9 && (pt.state.x[1] - p).abs() < 1e-9, "off x^2 = p: {pt:?}");
        assert_eq!(pt.unstable, Some(0), "the new branch is stable: {pt:?}");
    }
    assert_eq!(set.messages.len(), 2, "{:?}", set.messages);
    assert!(set.messages[1].starts_with("branch 1: "), "{:?}", set.messages);
}

/// Stopped after some points and resumed from its progress, a continuation gives the
/// uninterrupted one's points, bitwise.
#[test]
fn a_stopped_continuation_resumes_to_the_same_points() {
    let run = |stop: Option<usize>| -> (BranchSet, Record) {
        let mut pr = pitchfork(-0.5);
        let st = start(&pr, [0.0, 0.0]);
        let o = ContOptions { branches: 2, ds: 0.05, ..opts(-0.5, 0.5) };
        let mut rec = Record { stop_after: stop, ..Default::default() };
        let set = follow_branches(&mut pr, st, &o, &mut rec).unwrap();
        (set, rec)
    };
    let (full, _) = run(None);
    for k in [3, 9, full.points.len() - 2] {
        let (part, _) = run(Some(k));
        // stopped before the next step: after the k-th point, or after the step that holds it
        // (a step can give two points: a fold and its own, a branch point and the new branch's first)
        assert!(part.interrupted && part.points.len() >= k && part.points.len() <= k + 1, "{k}: {}", part.points.len());
        let mut pr = pitchfork(-0.5);
        let o = ContOptions { branches: 2, ds: 0.05, ..opts(-0.5, 0.5) };
        let rest =
            follow_branches(&mut pr, Start::Resume(Box::new(part.rest.clone())), &o, &mut Record::default()).unwrap();
        let got: Vec<(u64, u64, usize)> = part
            .points
            .iter()
            .chain(&rest.points)
            .map(|p| (p.state.p.to_bits(), p.state.x[0].to_bits(), p.branch))
            .collect();
        let want: Vec<(u64, u64, usize)> =
            full.points.iter().map(|p| (p.state.p.to_bits(), p.state.x[0].to_bits(), p.branch)).collect();
        assert_eq!(got, want, "stopped after {k}");
        assert_eq!(rest.messages, full.messages);
        assert_eq!(rest.branch_points.len(), full.branch_points.len());
    }
}

/// The sheet through the same call, in-process: the coarse disc's fold in Ca (as
/// `tests/newton.rs::continuation_passes_a_fold_and_locates_it` finds it by the command).
#[test]
fn the_sheet_continues_through_its_fold_in_process() {
    use lamina::run::problem::SheetProblem;
    use lamina::run::steady::prepare;
    use lamina::run::steady_state::{solve_steady, SteadyStateOptions};
    let scene = lamina::scene::Scene::builtin(&["sheet.resolution=4".into(), "ca=0.3".into()]).unwrap();
    let mut prep = prepare(scene).unwrap();
    // the steady state at Ca = 0.3 with its stability: the compact branch, stable
    let so = SteadyStateOptions { eigs: 2, ..Default::default() };
    let mut steps = 0;
    let steady = solve_steady(&mut prep, &so, &mut |_| steps += 1).unwrap();
    assert!(steady.converged, "{}", steady.message);
    assert_eq!(steady.outcome(), "steady");
    assert_eq!(steps, steady.newton_steps + 1, "every accepted step and the start are reported");
    let stab = steady.stability.expect("asked for").unwrap();
    let eigs = &stab.spectrum.eigs;
    assert!(stab.verdict.stable && stab.verdict.unstable == 0, "{:?}", eigs.iter().map(|e| e.re).collect::<Vec<_>>());
    // at least the 2 asked for: every eigenvalue right of the threshold ([`EigOptions::threshold`])
    assert!(eigs.len() >= 2, "{}", eigs.len());
    assert!(steady.last.resid < 1e-6 && steady.first.resid > 1e-3, "{} {}", steady.first.resid, steady.last.resid);
    let st = Start::Steady {
        state: State { x: SheetProblem::flat(&steady.x), lam: steady.lambda, p: 0.3 },
        residual: steady.residual,
        newton: 0,
        gmres: 0,
    };
    let mut pr = SheetProblem::new(prep, lamina::ParamAxis::Ca).unwrap();
    let o = ContOptions { from: 0.3, to: 0.45, ds: 0.05, ds_max: 0.3, max_points: 14, eigs: 0, ..Default::default() };
    let set = follow_branches(&mut pr, st, &o, &mut lamina::solve::continuation::Quiet).unwrap();
    assert_eq!(set.folds.len(), 1, "{:?}", set.folds);
    let ca_f = set.folds[0].param;
    assert!(ca_f > 0.3 && ca_f < 0.45, "{ca_f}");
    let last = set.points.last().unwrap();
    assert!(last.state.p < ca_f - 1e-3 && pr.size(&last.state.x) > set.folds[0].l, "the branch turns back");
    assert_eq!(set.messages, vec!["reached --max-points 14".to_string()]);
}

/// The cusp normal form `dx/dt = b + a x - x^3` (`p = b`, `q = a`; `G_1 = x^2 - y` slaved):
/// for `a > 0` the branch in `b` has two folds, at `x = -+sqrt(a/3)`, on the fold curve
/// `27 b^2 = 4 a^3`, which ends in the cusp `a = b = 0`: there bistability ends.
fn cusp(b: f64, a: f64) -> Analytic {
    Analytic {
        g: |x, b, a| [b + a * x[0] - x[0].powi(3), x[0] * x[0] - x[1]],
        j: |x, _, a| [[a - 3.0 * x[0] * x[0], 0.0], [2.0 * x[0], -1.0]],
        gp: |_, _, _| [1.0, 0.0],
        p: b,
        q: a,
        evals: 0,
    }
}

/// From a fold found by a continuation in `b` at `a = 1`, the fold curve in `a` goes down to
/// the cusp at `a = 0`, is located there, and comes back up along the other fold; every point
/// lies on `27 b^2 = 4 a^3`.
#[test]
fn a_fold_curve_finds_the_cusp_of_the_normal_form() {
    let mut pr = cusp(-1.0, 1.0);
    let st = start(&pr, [-1.2, 1.4]);
    let o = ContOptions { eigs: 0, ..opts(-1.0, 1.0) };
    let set = follow_branches(&mut pr, st, &o, &mut Record::default()).unwrap();
    assert_eq!(set.folds.len(), 2, "{:?}", set.folds);
    let b_fold = 2.0 / (3.0 * 3f64.sqrt());
    assert!((set.folds[0].param - b_fold).abs() < 1e-8, "{:?}", set.folds[0]);
    let fold = set.points.iter().find(|p| p.fold).unwrap().clone();
    pr.set_param2(1.0).unwrap();
    let fo = FoldCurveOptions { from2: 1.0, to2: -0.5, ds: 0.05, ds_max: 0.2, ..Default::default() };
    let mut seen = 0;
    let curve = follow_fold_curve(&mut pr, &fold, &o, &fo, &mut |p, fp| {
        assert_eq!((p.param(), p.param2()), (fp.state.p, fp.p2));
        seen += 1;
        true
    })
    .unwrap();
    assert_eq!(seen, curve.points.len());
    assert_eq!(
        curve.cusps.len(),
        1,
        "{}: {:?}",
        curve.message,
        curve.points.iter().map(|p| (p.p2, p.state.p)).collect::<Vec<_>>()
    );
    let c = &curve.cusps[0].point;
    assert!(
        c.p2.abs() < 1e-6 && c.state.p.abs() < 1e-6 && c.state.x[0].abs() < 1e-3,
        "cusp at a = {}, b = {}, x = {}",
        c.p2,
        c.state.p,
        c.state.x[0]
    );
    assert!(curve.cusps[0].bracket2[0] <= c.p2 && c.p2 <= curve.cusps[0].bracket2[1]);
    // on the fold curve, on both of its sides, and back out of [-0.5, 1] above a = 1
    for fp in &curve.points {
        let (a, b) = (fp.p2, fp.state.p);
        assert!((27.0 * b * b - 4.0 * a.powi(3)).abs() < 1e-6, "off the fold curve: a = {a}, b = {b}");
        assert!((3.0 * fp.state.x[0].powi(2) - a).abs() < 1e-6, "not a fold: {fp:?}");
    }
    assert!(curve.points.iter().any(|p| p.state.p > 0.1) && curve.points.iter().any(|p| p.state.p < -0.1));
    assert!(curve.message.contains("left"), "{}", curve.message);
    assert!(curve.points.last().unwrap().p2 > 1.0);
    // the cusp test function changes sign at the cusp only
    let ks: Vec<f64> = curve.points.iter().filter(|p| !p.cusp).map(|p| p.kappa).collect();
    assert_eq!(ks.windows(2).filter(|w| w[0] * w[1] < 0.0).count(), 1, "{ks:?}");
}

fn lamina_cli(args: &[&str], out: &std::path::Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_lamina")).args(args).arg("--out").arg(out).output().unwrap()
}

fn json(p: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// `lamina continue --fold-curve` on a coarse Yeoh disc (6 rings): the fold curve in (c, Ca)
/// from the upper fold at c = 2e-5 passes a cusp and comes back along the lower fold, which it
/// crosses at c = 2e-5 where a plain continuation finds that fold; plain continuations just
/// below and above the cusp's c find two folds and none (the bistable window closes there).
#[test]
fn the_fold_curve_command_finds_where_the_discs_bistability_ends() {
    let base = std::env::temp_dir().join(format!("lamina-fold-curve-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let common = ["--eigs", "0", "-q", "--threads", "1", "--set", "sheet.resolution=6", "--ds", "0.02"];
    let cont = |c: f64, out: &std::path::Path| -> Vec<f64> {
        let cs = format!("c={c}");
        let o = lamina_cli(
            &[&["continue", "--param", "ca", "--from", "0.25", "--to", "0.5", "--set", &cs][..], &common].concat(),
            out,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        json(&out.join("manifest.json"))["folds"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["param"].as_f64().unwrap())
            .collect()
    };
    let fc = base.join("fc");
    let args = ["continue", "--fold-curve", "--param", "ca", "--from", "0.25", "--to", "0.5", "--set", "c=2e-5"];
    let o = lamina_cli(&[&args[..], &["--param2", "c", "--to2", "6e-5"], &common].concat(), &fc);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&fc.join("manifest.json"));
    assert_eq!(m["status"], "finished", "{m}");
    let cusps = m["cusps"].as_array().unwrap();
    assert_eq!(cusps.len(), 1, "{m}");
    let (c_star, ca_star) = (cusps[0]["param2"].as_f64().unwrap(), cusps[0]["param"].as_f64().unwrap());
    let br = [cusps[0]["bracket2"][0].as_f64().unwrap(), cusps[0]["bracket2"][1].as_f64().unwrap()];
    assert!(br[0] <= c_star && c_star <= br[1] && br[1] - br[0] < 1e-3 * c_star, "{br:?} {c_star}");
    assert!(c_star > 2e-5 && c_star < 6e-5, "{c_star}");
    assert!(fc.join("fold_curve.svg").exists() && fc.join("checkpoint.json").exists());
    // rows: (c, ca); the curve's two ends at c = 2e-5 are the two folds of the S-curve there
    let csv = std::fs::read_to_string(fc.join("fold_curve.csv")).unwrap();
    let rows: Vec<(f64, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').take(2).map(|s| s.parse().unwrap()).collect();
            (v[0], v[1])
        })
        .collect();
    let cusp_rows: Vec<&str> = csv.lines().filter(|l| l.ends_with(",1")).collect();
    assert_eq!(cusp_rows.len(), 1, "{csv}");
    let v: Vec<f64> = cusp_rows[0].split(',').take(2).map(|s| s.parse().unwrap()).collect();
    assert!((v[0] - c_star).abs() < 1e-9 * c_star && (v[1] - ca_star).abs() < 1e-9, "{v:?} {c_star} {ca_star}");
    let folds = cont(2e-5, &base.join("s"));
    assert_eq!(folds.len(), 2, "{folds:?}");
    assert!(
        rows[0].0 == 2e-5 && (rows[0].1 - folds[0]).abs() < 1e-9,
        "the curve starts at the first fold: {:?} {folds:?}",
        rows[0]
    );
    let back = rows.windows(2).find(|w| w[0].0 >= 2e-5 && w[1].0 < 2e-5).expect("the curve comes back below c = 2e-5");
    let ca_back = back[0].1 + (back[1].1 - back[0].1) * (2e-5 - back[0].0) / (back[1].0 - back[0].0);
    assert!((ca_back - folds[1]).abs() < 2e-4, "the curve's other end {ca_back} against the second fold {}", folds[1]);
    // below the cusp two folds, above none
    assert_eq!(cont(0.9 * c_star, &base.join("below")).len(), 2);
    assert_eq!(cont(1.1 * c_star, &base.join("above")).len(), 0);
    // refused up front: no second parameter, the same parameter twice
    let o = lamina_cli(&[&args[..], &["--to2", "6e-5"], &common].concat(), &base.join("bad"));
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("needs --param2"));
    let o = lamina_cli(&[&args[..], &["--param2", "ca", "--to2", "0.4"], &common].concat(), &base.join("bad"));
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("two different parameters"));
    let _ = std::fs::remove_dir_all(&base);
}

/// The fold curve under the rotation phase condition: a biaxial Yeoh disc (6 rings), whose
/// rotation about z is neutral, so every corrector and tangent of the curve carries the
/// bordered phase condition. From the upper fold at c = 1e-4 the curve passes a cusp and comes
/// back along the lower fold, which it crosses at c = 1e-4 where a plain continuation finds it;
/// plain continuations just below and above the cusp's c find two folds and none
/// (validation/fold-curves runs the same on the paper meshes).
#[test]
fn the_fold_curve_command_finds_the_cusp_of_a_biaxial_disc() {
    let base = std::env::temp_dir().join(format!("lamina-fold-curve-biaxial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let common = [
        "--eigs",
        "0",
        "-q",
        "--threads",
        "1",
        "--set",
        "sheet.resolution=6",
        "--set",
        "flow.kind=biaxial",
        "--ds",
        "0.02",
    ];
    let folds_at = |c: f64, out: &std::path::Path| -> Vec<f64> {
        let cs = format!("c={c}");
        let o = lamina_cli(
            &[&["continue", "--param", "ca", "--from", "0.3", "--to", "0.5", "--set", &cs][..], &common].concat(),
            out,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        json(&out.join("manifest.json"))["folds"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["param"].as_f64().unwrap())
            .collect()
    };
    let fc = base.join("fc");
    let args = ["continue", "--fold-curve", "--param", "ca", "--from", "0.3", "--to", "0.5", "--set", "c=1e-4"];
    let o = lamina_cli(&[&args[..], &["--param2", "c", "--to2", "3e-4"], &common].concat(), &fc);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&fc.join("manifest.json"));
    assert_eq!(m["status"], "finished", "{m}");
    let cusps = m["cusps"].as_array().unwrap();
    assert_eq!(cusps.len(), 1, "{m}");
    let c_star = cusps[0]["param2"].as_f64().unwrap();
    let br = [cusps[0]["bracket2"][0].as_f64().unwrap(), cusps[0]["bracket2"][1].as_f64().unwrap()];
    assert!(br[0] <= c_star && c_star <= br[1], "{br:?} {c_star}");
    assert!(c_star > 1e-4 && c_star < 2e-4, "{c_star}");
    // rows: (c, ca, kappa) of the curve's points but the cusp
    let csv = std::fs::read_to_string(fc.join("fold_curve.csv")).unwrap();
    let pts: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .filter(|l| !l.ends_with(",1"))
        .map(|l| l.split(',').take(5).map(|s| s.parse().unwrap()).collect())
        .collect();
    let rows: Vec<(f64, f64)> = pts.iter().map(|v| (v[0], v[1])).collect();
    // the cusp: kappa vanishes there (the locator stops at 1e-6 of its bracket's ends), it
    // changes sign once along the curve, and the curve turns in c there
    let k_min = pts.iter().map(|v| v[4].abs()).fold(f64::INFINITY, f64::min);
    let k_star = cusps[0]["kappa"].as_f64().unwrap();
    assert!(k_star.abs() <= 1e-6 * k_min, "kappa {k_star} at the cusp, {k_min} elsewhere");
    assert_eq!(pts.windows(2).filter(|w| w[0][4] * w[1][4] < 0.0).count(), 1, "{csv}");
    assert!(rows.iter().all(|r| r.0 <= c_star), "{csv}");
    let folds = folds_at(1e-4, &base.join("s"));
    assert_eq!(folds.len(), 2, "{folds:?}");
    assert!((rows[0].1 - folds[0]).abs() < 1e-9, "the curve starts at the first fold: {:?} {folds:?}", rows[0]);
    let back = rows.windows(2).find(|w| w[0].0 >= 1e-4 && w[1].0 < 1e-4).expect("the curve comes back below c = 1e-4");
    let ca_back = back[0].1 + (back[1].1 - back[0].1) * (1e-4 - back[0].0) / (back[1].0 - back[0].0);
    assert!((ca_back - folds[1]).abs() < 2e-4, "the curve's other end {ca_back} against the second fold {}", folds[1]);
    assert_eq!(folds_at(0.9 * c_star, &base.join("below")).len(), 2);
    assert_eq!(folds_at(1.1 * c_star, &base.join("above")).len(), 0);
    let _ = std::fs::remove_dir_all(&base);
}

/// The Brusselator `x' = a - (b + 1) x + x^2 y`, `y' = b x - x^2 y` with a slaved stable
/// `z' = -z`, in the parameter `b`: the steady branch `(a, b / a, 0)` has the complex pair of
/// `[[b - 1, a^2], [-b, -a^2]]`, which crosses the imaginary axis at the Hopf point
/// `b = 1 + a^2` with frequency `omega = a` (Kuznetsov, Example 3.1 in its form of 3.4).
struct Brusselator {
    a: f64,
    b: f64,
    evals: usize,
}

impl Brusselator {
    fn jac(&self, x: &[f64]) -> [[f64; 3]; 3] {
        let (u, v) = (x[0], x[1]);
        [[-(self.b + 1.0) + 2.0 * u * v, u * u, 0.0], [self.b - 2.0 * u * v, -u * u, 0.0], [0.0, 0.0, -1.0]]
    }
}

impl SteadyProblem for Brusselator {
    type Lin = Vec<f64>;
    type Pc = NoPc;
    fn dim(&self) -> usize {
        3
    }
    fn param_name(&self) -> String {
        "b".into()
    }
    fn param(&self) -> f64 {
        self.b
    }
    fn set_param(&mut self, p: f64) -> Result<(), SimError> {
        self.b = p;
        Ok(())
    }
    fn linearize(&mut self, x: &[f64]) -> Result<Vec<f64>, SimError> {
        self.evals += 1;
        Ok(x.to_vec())
    }
    fn residual(
        &mut self,
        x: &[f64],
        _lam: f64,
        _t: Option<&[f64]>,
        _x_ref: &[f64],
    ) -> Result<Residual<Vec<f64>>, SimError> {
        self.evals += 1;
        let (u, v) = (x[0], x[1]);
        let g = vec![self.a - (self.b + 1.0) * u + u * u * v, self.b * u - u * u * v, -x[2]];
        let rel = g.iter().map(|q| q * q).sum::<f64>().sqrt();
        Ok(Residual { lin: x.to_vec(), r: g, rel })
    }
    fn dgdp(&mut self, x: &[f64], _p: f64, _lin: &Vec<f64>) -> Result<Vec<f64>, SimError> {
        Ok(vec![-x[0], x[0], 0.0])
    }
    fn begin_products(&mut self, _exact: bool) -> bool {
        true
    }
    fn jvp(&mut self, lin: &Vec<f64>, w: &[f64], out: &mut [f64]) -> Result<(), SimError> {
        let m = self.jac(lin);
        for r in 0..3 {
            out[r] = (0..3).map(|c| m[r][c] * w[c]).sum();
        }
        Ok(())
    }
    fn preconditioner(&mut self, _lin: &Vec<f64>, _kept: Option<NoPc>) -> Result<NoPc, SimError> {
        Ok(NoPc)
    }
    /// The eigenvalues of the Jacobian in closed form (the 2x2 block's pair, or two real ones,
    /// and -1), with eigenvectors.
    fn stability(&mut self, x: &[f64], _count: usize) -> Result<(Vec<Eig>, Option<usize>), SimError> {
        let m = self.jac(x);
        let tr = m[0][0] + m[1][1];
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        let disc = 0.25 * tr * tr - det;
        let mut e = Vec::new();
        if disc < 0.0 {
            let (mu, om) = (0.5 * tr, (-disc).sqrt());
            for s in [1.0, -1.0] {
                // (m00 - lambda) v0 + m01 v1 = 0: v = (m01, lambda - m00)
                let (vr, vi) = (vec![m[0][1], mu - m[0][0], 0.0], vec![0.0, s * om, 0.0]);
                let n = (vr.iter().chain(&vi).map(|q| q * q).sum::<f64>()).sqrt();
                let mut ev = real_eig(mu, vr.iter().map(|q| q / n).collect());
                ev.im = s * om;
                ev.vector_im = vi.iter().map(|q| q / n).collect();
                e.push(ev);
            }
        } else {
            for l in [0.5 * tr + disc.sqrt(), 0.5 * tr - disc.sqrt()] {
                let v = [m[0][1], l - m[0][0]];
                let n = v[0].hypot(v[1]);
                e.push(real_eig(l, vec![v[0] / n, v[1] / n, 0.0]));
            }
        }
        e.push(real_eig(-1.0, vec![0.0, 0.0, 1.0]));
        e.sort_by(|p, q| q.re.total_cmp(&p.re).then(q.im.total_cmp(&p.im)));
        let u = e.iter().filter(|v| v.re > 0.0).count();
        Ok((e, Some(u)))
    }
    fn applications(&self) -> usize {
        self.evals
    }
}

/// The Brusselator's Hopf point is found between two points of the branch and located to 1e-8,
/// with its frequency; the stability change it makes is no branch point candidate. Without Hopf
/// detection the change is (wrongly) a candidate and no Hopf point is reported.
#[test]
fn the_brusselator_hopf_point_is_found_along_its_branch() {
    let a = 0.7;
    let b_star = 1.0 + a * a;
    let run = |hopf: bool| -> BranchSet {
        let mut pr = Brusselator { a, b: 1.2, evals: 0 };
        let start = Start::Steady {
            state: State { x: vec![a, 1.2 / a, 0.0], lam: 0.0, p: 1.2 },
            residual: 0.0,
            newton: 0,
            gmres: 0,
        };
        let o = ContOptions { hopf, eigs: 3, ds: 0.1, ds_max: 0.2, ..opts(1.2, 1.8) };
        follow_branches(&mut pr, start, &o, &mut Record::default()).unwrap()
    };
    let set = run(true);
    assert_eq!(set.hopf.len(), 1, "{:?}", set.hopf);
    let h = &set.hopf[0];
    assert!(h.located && h.direction == 1, "{h:?}");
    assert!((h.param - b_star).abs() < 1e-8, "{h:?}");
    assert!((h.omega - a).abs() < 1e-8 && h.eigenvalue[0].abs() < 1e-8, "{h:?}");
    assert!(h.bracket[0] < b_star && h.bracket[1] > b_star, "{h:?}");
    // the located state is the steady state there: (a, b* / a, 0)
    let st = h.state.as_ref().unwrap();
    assert!((st.x[0] - a).abs() < 1e-8 && (st.x[1] - b_star / a).abs() < 1e-8, "{st:?}");
    // the point after the crossing
    let pt = &set.points[h.point];
    assert!(pt.state.p == h.bracket[1] && pt.unstable == Some(2), "{:?}", pt.state.p);
    assert!(set.branch_points.is_empty(), "{:?}", set.branch_points);
    // without Hopf detection: a candidate (no real crossing to locate), no Hopf point
    let set = run(false);
    assert!(set.hopf.is_empty());
    assert_eq!(set.branch_points.len(), 1, "{:?}", set.branch_points);
    assert_eq!(set.branch_points[0].kind, "branch_point_candidate");
}
