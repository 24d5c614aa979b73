//! Flows, steppers, the right-hand side, and short end-to-end runs on coarse meshes.

use lamina::integrate::explicit::{Erk, Rk4, BS32, DP54};
use lamina::io::folder::{read_checkpoint, read_observables, Manifest};
use lamina::model::flow::{Flow, FlowKind};
use lamina::model::mesh::{Mesh, Shape};
use lamina::model::mobility::{Mobility, MobilityError};
use lamina::model::observables;
use lamina::model::system::{Rhs, SimError};
use lamina::run::driver::{run_scene, run_scene_with, Outcome, RunOptions};
use lamina::scene::Scene;
use lamina::Vec3;
use std::path::PathBuf;

// ---------------------------------------------------------------- helpers

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-sim-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn scene(sets: &[&str]) -> Scene {
    let mut all = vec!["sheet.resolution=4".to_string(), "output.frames_every=0".to_string()];
    all.extend(sets.iter().map(|s| s.to_string()));
    Scene::from_toml_str("", "test", &all).unwrap()
}

fn run(tag: &str, sets: &[&str]) -> (PathBuf, lamina::run::driver::RunSummary) {
    let out = tmpdir(tag);
    let opts = RunOptions { out: out.clone(), resume: false, force: false, interrupt: None };
    let s = run_scene(scene(sets), &opts, &mut |_| {}).unwrap();
    (out, s)
}

fn manifest(dir: &std::path::Path) -> Manifest {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

// ---------------------------------------------------------------- flows

#[test]
fn flows_match_their_gradients_and_are_traceless() {
    let pts: [Vec3; 3] = [[0.3, -1.2, 0.7], [1.0, 0.0, 0.0], [-2.0, 0.5, 3.0]];
    for kind in [FlowKind::Planar, FlowKind::Biaxial, FlowKind::Uniaxial, FlowKind::Shear] {
        let f = Flow::new(kind, 1.7);
        let g = f.gradient();
        assert!((g[0][0] + g[1][1] + g[2][2]).abs() < 1e-15, "{kind:?} not traceless");
        for p in pts {
            let v = f.velocity(p);
            for i in 0..3 {
                let gv: f64 = (0..3).map(|j| g[i][j] * p[j]).sum();
                assert!((v[i] - gv).abs() < 1e-14);
            }
        }
    }
    let p = [2.0, 3.0, 5.0];
    assert_eq!(Flow::new(FlowKind::Planar, 1.0).velocity(p), [2.0, 0.0, -5.0]);
    assert_eq!(Flow::new(FlowKind::Biaxial, 1.0).velocity(p), [1.0, 1.5, -5.0]);
    assert_eq!(Flow::new(FlowKind::Uniaxial, 1.0).velocity(p), [-1.0, -1.5, 5.0]);
    assert_eq!(Flow::new(FlowKind::Shear, 1.0).velocity(p), [3.0, 0.0, 0.0]);
    assert_eq!(Flow::new(FlowKind::Uniaxial, 1.0).extension_axis(), 2);
    assert_eq!(Flow::new(FlowKind::Planar, 1.0).extension_axis(), 0);
}

// ---------------------------------------------------------------- steppers

/// dx/dt = A x with A = [[-0.3, 1, 0], [-1, -0.3, 0], [0, 0, 0.5]]: a decaying rotation in x-y
/// and growth in z; exact solution known. Optionally fails (recoverably) when |x| is large.
struct Linear {
    fail_above: f64,
    evals: usize,
}

impl Rhs for Linear {
    fn len(&self) -> usize {
        2
    }
    fn eval(&mut self, x: &[Vec3], out: &mut [Vec3]) -> Result<(), SimError> {
        self.evals += 1;
        for (o, p) in out.iter_mut().zip(x) {
            if p.iter().any(|c| c.abs() > self.fail_above) {
                return Err(SimError::NonFinite { what: "test blow-up", node: 0 });
            }
            *o = [-0.3 * p[0] + p[1], -p[0] - 0.3 * p[1], 0.5 * p[2]];
        }
        Ok(())
    }
}

fn exact(x0: Vec3, t: f64) -> Vec3 {
    let d = (-0.3 * t).exp();
    let (s, c) = t.sin_cos();
    [d * (c * x0[0] + s * x0[1]), d * (-s * x0[0] + c * x0[1]), (0.5 * t).exp() * x0[2]]
}

fn max_err(x: &[Vec3], x0: &[Vec3], t: f64) -> f64 {
    x.iter()
        .zip(x0)
        .map(|(p, q)| {
            let e = exact(*q, t);
            (0..3).map(|k| (p[k] - e[k]).abs()).fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

#[test]
fn rk4_is_fourth_order() {
    let x0 = vec![[1.0, 0.5, 0.2], [-0.3, 0.8, -1.0]];
    let mut errs = vec![];
    for n in [20usize, 40, 80] {
        let mut x = x0.clone();
        let mut rk = Rk4::new(2);
        let mut f = Linear { fail_above: f64::INFINITY, evals: 0 };
        let h = 2.0 / n as f64;
        for _ in 0..n {
            rk.step(&mut f, &mut x, h).unwrap();
        }
        assert_eq!(f.evals, 4 * n);
        errs.push(max_err(&x, &x0, 2.0));
    }
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((order - 4.0).abs() < 0.15, "observed order {order} ({errs:?})");
    }
}

#[test]
fn adaptive_pairs_meet_their_tolerance_and_dp54_needs_fewer_steps() {
    let x0 = vec![[1.0, 0.5, 0.2], [-0.3, 0.8, -1.0]];
    let mut steps = vec![];
    for tab in [&BS32, &DP54] {
        for rtol in [1e-5, 1e-8] {
            let mut x = x0.clone();
            let mut e = Erk::new(tab, 2, 1e-3, rtol, 0.0);
            let mut f = Linear { fail_above: f64::INFINITY, evals: 0 };
            let mut t = 0.0;
            let mut n = 0;
            while t < 3.0 {
                let info = e.step(&mut f, &mut x, 3.0 - t).unwrap();
                t = if info.h >= 3.0 - t { 3.0 } else { t + info.h };
                n += 1;
            }
            let err = max_err(&x, &x0, 3.0);
            // global error within a modest multiple of the local tolerance (sheet size ~ 4.5)
            assert!(err < 50.0 * rtol * 4.5, "{}: rtol {rtol}: error {err}", tab.name);
            assert!(err > 1e-4 * rtol, "{}: suspiciously exact ({err})", tab.name);
            steps.push(n);
        }
    }
    // at the tight tolerance the fifth-order pair takes far fewer steps
    assert!(steps[3] * 3 < steps[1], "{steps:?}");
    // tighter tolerance, more steps
    assert!(steps[1] > steps[0] && steps[3] > steps[2], "{steps:?}");
}

#[test]
fn adaptive_stepper_recovers_from_failing_stages() {
    // a stage beyond |x| = 1.05 "fails" (like an inverted triangle): the stepper must retry
    // smaller steps and still follow the solution; z grows like e^(t/2) from 0.2 and stays < 1.05.
    let x0 = vec![[0.5, 0.5, 0.2], [0.1, -0.2, 0.3]];
    let mut x = x0.clone();
    let mut e = Erk::new(&BS32, 2, 5.0, 1e-6, 0.0); // absurd first step
    let mut f = Linear { fail_above: 1.05, evals: 0 };
    let info = e.step(&mut f, &mut x, 1.0).unwrap();
    assert!(info.rejected > 0, "the first attempt should have failed");
    assert!(max_err(&x, &x0, info.h) < 1e-5);
    // a state that always fails ends in a clear error, not a hang
    let mut f = Linear { fail_above: 0.0, evals: 0 };
    let mut x = vec![[0.5, 0.5, 0.2]; 2];
    let mut e = Erk::new(&BS32, 2, 1e-2, 1e-6, 0.0);
    let err = e.step(&mut f, &mut x, 1.0).unwrap_err().to_string();
    assert!(err.contains("step size"), "{err}");
}

// ---------------------------------------------------------------- the right-hand side

#[test]
fn sheet_at_rest_moves_with_the_imposed_flow() {
    let mesh = Mesh::generate(Shape::Disc, 4).unwrap();
    let s = scene(&[]);
    let mut s2 = s.clone();
    s2.resolve(mesh.l_min());
    let mob = lamina::model::mobility::build_mobility(s2.kernel(), s2.hydro.backend, 1e-6).unwrap();
    let flow = s2.flow();
    let mut sys = lamina::model::system::System::new(&mesh, s2.law(), 0.0, flow, mob, s2.ca).unwrap();
    let mut v = vec![[0.0; 3]; mesh.nodes.len()];
    let d = sys.velocity(&mesh.nodes, &mut v).unwrap();
    assert!(d.elastic_energy.abs() < 1e-14);
    for (p, u) in mesh.nodes.iter().zip(&v) {
        let w = flow.velocity(*p);
        for k in 0..3 {
            assert!((u[k] - w[k]).abs() < 1e-12, "{u:?} vs {w:?}");
        }
    }
    // a stretched sheet: forces sum to zero (no net force on a free sheet)
    let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [1.3 * p[0], 0.9 * p[1], 0.05 * p[0] * p[1]]).collect();
    sys.velocity(&x, &mut v).unwrap();
    let mut sum = [0.0; 3];
    for f in sys.force() {
        for k in 0..3 {
            sum[k] += f[k];
        }
    }
    let fmax = sys.force().iter().map(|f| f.iter().map(|c| c.abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
    assert!(fmax > 0.1);
    for k in 0..3 {
        assert!(sum[k].abs() < 1e-10 * fmax * mesh.nodes.len() as f64, "net force {sum:?}");
    }
}

#[test]
fn observables_of_a_rest_disc() {
    let mesh = Mesh::generate(Shape::Disc, 6).unwrap();
    let a0 = observables::area(&mesh.nodes, &mesh.tris);
    let o = observables::measure_shape(&mesh.nodes, &mesh.tris, a0, 0);
    assert!((o.l - 2.0).abs() < 1e-12 && (o.ly - 2.0).abs() < 1e-12 && o.lz == 0.0);
    assert!((o.dmax - 2.0).abs() < 1e-12);
    assert_eq!(o.area_ratio, 1.0);
    assert!(o.anisotropy < 1e-12, "{}", o.anisotropy);
    assert!(o.mirror_x < 1e-12 && o.mirror_y < 1e-12 && o.mirror_z < 1e-12, "{o:?}");
    assert!(o.normal_angle < 1e-6 && o.deflection < 1e-14);
    // stretched along a tilted in-plane direction: theta follows, mirror_y detects it
    let (s, c) = 30f64.to_radians().sin_cos();
    let x: Vec<Vec3> = mesh
        .nodes
        .iter()
        .map(|p| {
            let (u, w) = (2.0 * p[0], p[1]);
            [c * u - s * w, s * u + c * w, 0.0]
        })
        .collect();
    let o = observables::measure_shape(&x, &mesh.tris, a0, 0);
    assert!((o.theta - 30.0).abs() < 1e-6, "{}", o.theta);
    assert!(o.mirror_y > 0.1 && o.mirror_x > 0.1 && o.mirror_z < 1e-12, "{o:?}");
    assert!((o.area_ratio - 2.0).abs() < 1e-12);
    // rotated into the x-z plane: the normal is along y
    let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [p[0], 0.0, p[1]]).collect();
    let o = observables::measure_shape(&x, &mesh.tris, a0, 0);
    assert!((o.normal_angle - 90.0).abs() < 1e-6, "{}", o.normal_angle);
    // a bump: deflection is its height above the mean plane
    let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [p[0], p[1], 0.1 * (1.0 - p[0] * p[0] - p[1] * p[1])]).collect();
    let o = observables::measure_shape(&x, &mesh.tris, a0, 0);
    assert!(o.deflection > 0.04 && o.deflection < 0.1, "{}", o.deflection);
}

// ---------------------------------------------------------------- end to end

#[test]
fn disc_at_low_ca_reaches_a_steady_state_longer_than_at_rest() {
    let (out, s) = run("steady", &["ca=0.1", "kb=0", "time.method=rk4", "stop.t_max=30"]);
    assert_eq!(s.outcome, Outcome::Steady, "{}", s.message);
    let m = manifest(&out);
    assert_eq!(m.status, "finished");
    assert_eq!(m.outcome, Some(Outcome::Steady));
    assert_eq!(m.scene.sheet.resolution, Some(4));
    assert!(m.scene.hydro.kappa.unwrap() > 0.0 && m.scene.time.dt.unwrap() > 0.0);
    assert_eq!(m.version, env!("CARGO_PKG_VERSION"));
    assert!(m.threads >= 1 && m.wall_time_s > 0.0);
    let rows = read_observables(&out.join("observables.csv")).unwrap();
    assert!(rows.len() > 10);
    assert_eq!(rows[0].t, 0.0);
    assert!((rows[0].l - 2.0).abs() < 1e-12);
    assert!(rows.windows(2).all(|w| w[1].t > w[0].t));
    let last = rows.last().unwrap();
    assert_eq!(last.t, s.t);
    assert!(last.l > 2.05, "stretched: l = {}", last.l);
    assert!(last.resid < 1e-4);
    // it stretches along x, thins along y, stays flat
    assert!(last.ly < 2.0 && last.lz < 1e-12, "{last:?}");
    // planar extension keeps the disc mirror-symmetric (x -> -x, y -> -y and z -> -z)
    for r in &rows {
        assert!(r.mirror_x < 1e-9 && r.mirror_y < 1e-9 && r.mirror_z < 1e-9, "t = {}: {r:?}", r.t);
    }
    // the checkpoint holds the final state; the ParaView series has the first and last frames
    let ck = read_checkpoint(&out).unwrap();
    // (the last step may end a rounding short of the output time it lands on)
    assert!(ck.finished && ck.t >= s.t - 1e-9 && ck.t_out == Some(s.t));
    assert_eq!(ck.frames.len(), 2);
    let pvd = std::fs::read_to_string(out.join("sheet.pvd")).unwrap();
    assert!(pvd.contains("frames/frame_00000.vtp") && pvd.contains("frames/frame_00001.vtp"));
    let vtp = String::from_utf8_lossy(&std::fs::read(out.join("frames/frame_00001.vtp")).unwrap()).into_owned();
    for name in ["velocity", "force", "stretch1", "stretch2", "connectivity", "normal", "mean_curvature", "tension1"] {
        assert!(vtp.contains(&format!("Name=\"{name}\"")), "{name}");
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn adaptive_and_rk4_agree_on_the_steady_state() {
    let (o1, a) = run("agree-rk4", &["ca=0.1", "kb=0", "stop.t_max=30", "time.method=rk4"]);
    let (o2, b) = run("agree-bs32", &["ca=0.1", "kb=0", "stop.t_max=30", "time.method=bs32"]);
    let (o3, c) = run("agree-dp54", &["ca=0.1", "kb=0", "stop.t_max=30", "time.method=dp54"]);
    for s in [&a, &b, &c] {
        assert_eq!(s.outcome, Outcome::Steady);
    }
    assert!((a.last.l - b.last.l).abs() < 1e-4 * a.last.l, "{} vs {}", a.last.l, b.last.l);
    assert!((a.last.l - c.last.l).abs() < 1e-4 * a.last.l, "{} vs {}", a.last.l, c.last.l);
    assert!(b.steps * 5 < a.steps, "adaptive should need far fewer steps: {} vs {}", b.steps, a.steps);
    for o in [o1, o2, o3] {
        std::fs::remove_dir_all(&o).ok();
    }
}

#[test]
fn biaxial_flow_keeps_a_disc_axisymmetric() {
    let (out, s) = run("biaxial", &["ca=0.2", "kb=0", "flow.kind=biaxial", "time.method=bs32", "stop.t_max=30"]);
    assert_eq!(s.outcome, Outcome::Steady, "{}", s.message);
    let rows = read_observables(&out.join("observables.csv")).unwrap();
    let last = rows.last().unwrap();
    assert!(last.lx > 2.05, "{}", last.lx);
    // Symmetric to the stepper's tolerance (rtol 1e-6). Not to rounding: near the steady state
    // bs32's steps grow to its stability limit, where the asymmetric rounding noise grows
    // until the error controller holds it (from 1e-16 at t = 1.5 to 4e-9 at t = 2.5 here).
    for r in &rows {
        assert!(r.anisotropy < 1e-6, "t = {}: anisotropy {}", r.t, r.anisotropy);
        assert!((r.lx - r.ly).abs() < 1e-6 * r.lx, "t = {}: {} vs {}", r.t, r.lx, r.ly);
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn high_ca_neo_hookean_is_unbounded() {
    let (out, s) = run("unbounded", &["ca=1.0", "kb=0", "time.method=bs32", "stop.max_stretch=2.5", "stop.t_max=40"]);
    assert_eq!(s.outcome, Outcome::Unbounded, "{}", s.message);
    assert!(s.last.l > 5.0);
    assert_eq!(manifest(&out).outcome, Some(Outcome::Unbounded));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn resume_continues_bitwise_and_init_from_starts_from_a_final_state() {
    let sets = ["ca=0.15", "kb=0", "time.method=bs32", "output.checkpoint_every=0.5", "stop.steady_tol=0"];
    // uninterrupted to t = 2
    let mut full: Vec<&str> = sets.to_vec();
    full.push("stop.t_max=2");
    let (o_full, s_full) = run("full", &full);
    assert_eq!(s_full.outcome, Outcome::TMax);
    // to t = 1, then resumed to t = 2
    let mut half: Vec<&str> = sets.to_vec();
    half.push("stop.t_max=1");
    let (o_half, s_half) = run("half", &half);
    assert_eq!(s_half.outcome, Outcome::TMax);
    let opts = RunOptions { out: o_half.clone(), resume: true, force: false, interrupt: None };
    let s_res = run_scene(scene(&full), &opts, &mut |_| {}).unwrap();
    assert_eq!(s_res.outcome, Outcome::TMax);
    let a = read_checkpoint(&o_full).unwrap();
    let b = read_checkpoint(&o_half).unwrap();
    assert_eq!(a.x, b.x, "resumed run differs from the uninterrupted one");
    assert_eq!(a.steps, b.steps);
    let ra = read_observables(&o_full.join("observables.csv")).unwrap();
    let rb = read_observables(&o_half.join("observables.csv")).unwrap();
    assert_eq!(ra.len(), rb.len());
    assert_eq!(ra.last().unwrap(), rb.last().unwrap());
    assert_eq!(manifest(&o_half).resumed, 1);
    // resuming with a different physics scene is refused
    let mut other: Vec<&str> = full.clone();
    other.push("ca=0.2");
    let opts = RunOptions { out: o_half.clone(), resume: true, force: false, interrupt: None };
    let e = run_scene(scene(&other), &opts, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("scene differs"), "{e}");

    // init.from: a new run from o_full's final state, at another Ca
    let from = format!("init.from={}", o_full.display());
    let (o_from, s_from) = run("from", &["ca=0.1", "kb=0", "time.method=bs32", "stop.t_max=0.5", &from]);
    let rows = read_observables(&o_from.join("observables.csv")).unwrap();
    assert_eq!(rows[0].t, 0.0);
    assert_eq!(rows[0].l, ra.last().unwrap().l, "starts where the other run ended");
    assert!(s_from.last.l < rows[0].l, "relaxes at lower Ca");
    // another resolution of the same outline starts from the interpolated state (mesh
    // sequencing); another outline is refused, naming it
    let (o_seq, _) = run("from-seq", &["sheet.resolution=5", "stop.t_max=0.1", &from]);
    let rows = read_observables(&o_seq.join("observables.csv")).unwrap();
    let l_end = ra.last().unwrap().l;
    assert!((rows[0].l - l_end).abs() < 0.05 * l_end, "{} vs {l_end}", rows[0].l);
    assert!(rows[0].l > 2.05, "starts stretched, not at rest: {}", rows[0].l);
    let out = tmpdir("from-bad");
    let opts = RunOptions { out: out.clone(), resume: false, force: false, interrupt: None };
    let e = run_scene(scene(&["sheet.shape=\"square\"", &from]), &opts, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("outline"), "{e}");
    for o in [o_full, o_half, o_from, o_seq, out] {
        std::fs::remove_dir_all(&o).ok();
    }
}

/// A mobility that turns NaN after a number of calls.
struct NanAfter {
    inner: Box<dyn Mobility>,
    calls: usize,
    after: usize,
}

impl Mobility for NanAfter {
    fn describe(&self) -> String {
        "nan-injecting test mobility".into()
    }
    fn apply(&mut self, x: &[Vec3], f: &[Vec3], out: &mut [Vec3]) -> Result<(), MobilityError> {
        self.inner.apply(x, f, out)?;
        self.calls += 1;
        if self.calls > self.after {
            out[3][1] = f64::NAN;
        }
        Ok(())
    }
}

#[test]
fn nan_mid_run_fails_with_a_message_and_keeps_the_outputs() {
    let s = scene(&["ca=0.1", "kb=0", "time.method=rk4", "stop.t_max=10", "output.checkpoint_every=0.25"]);
    let mut r = s.clone();
    r.resolve(Mesh::generate(Shape::Disc, 4).unwrap().l_min());
    let inner = lamina::model::mobility::build_mobility(r.kernel(), r.hydro.backend, 1e-6).unwrap();
    let out = tmpdir("nan");
    let opts = RunOptions { out: out.clone(), resume: false, force: false, interrupt: None };
    let mob = Box::new(NanAfter { inner, calls: 0, after: 4 * 1500 });
    let sum = run_scene_with(s, &opts, Some(mob), &mut |_| {}).unwrap();
    assert_eq!(sum.outcome, Outcome::Failed);
    assert!(sum.message.contains("non-finite velocity at node 3"), "{}", sum.message);
    assert!(sum.t > 0.5 && sum.t < 1.0, "{}", sum.t);
    let m = manifest(&out);
    assert_eq!(m.outcome, Some(Outcome::Failed));
    assert_eq!(m.status, "finished");
    assert!(m.message.contains("non-finite"));
    let rows = read_observables(&out.join("observables.csv")).unwrap();
    assert!(rows.len() > 10 && rows.iter().all(|r| r.l.is_finite()));
    let ck = read_checkpoint(&out).unwrap();
    assert!(ck.x.iter().all(|p| p.iter().all(|c| c.is_finite())), "checkpoint holds the last good state");
    assert!(out.join("sheet.pvd").exists());
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn unstable_fixed_step_fails_cleanly() {
    let (out, s) = run("unstable", &["ca=0.05", "kb=0", "time.method=rk4", "time.dt=0.2", "stop.t_max=20"]);
    assert_eq!(s.outcome, Outcome::Failed);
    assert!(
        s.message.contains("unstable") || s.message.contains("triangle") || s.message.contains("non-finite"),
        "{}",
        s.message
    );
    assert!(s.message.contains("time.dt"), "the message says what to change: {}", s.message);
    assert_eq!(manifest(&out).outcome, Some(Outcome::Failed));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn output_folder_rules() {
    // non-empty without --resume/--force: refused; with --force: overwritten
    let out = tmpdir("folder");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let opts = RunOptions { out: out.clone(), resume: false, force: false, interrupt: None };
    let e = run_scene(scene(&["stop.t_max=0.1"]), &opts, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("not empty") && e.contains("--force"), "{e}");
    let opts = RunOptions { out: out.clone(), resume: false, force: true, interrupt: None };
    run_scene(scene(&["stop.t_max=0.1", "kb=0"]), &opts, &mut |_| {}).unwrap();
    assert!(out.join("notes.txt").exists(), "--force leaves other files alone");
    // --resume without a checkpoint
    let empty = tmpdir("folder-empty");
    let opts = RunOptions { out: empty.clone(), resume: true, force: false, interrupt: None };
    let e = run_scene(scene(&[]), &opts, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("checkpoint"), "{e}");
    // unwritable: a path below a regular file
    let blocked = out.join("notes.txt").join("run");
    let opts = RunOptions { out: blocked, resume: false, force: false, interrupt: None };
    let e = run_scene(scene(&[]), &opts, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("cannot create the output folder"), "{e}");
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&empty).ok();
}

#[test]
fn disc_started_in_the_xz_plane_flips_into_the_xy_plane() {
    // the paper's Fig. 2 (Ca = 0.2, K_B = 1e-3), coarse: a slightly perturbed disc in the x-z
    // plane turns until its normal is along z
    let (out, s) = run(
        "flip",
        &[
            "sheet.resolution=6",
            "time.method=bs32",
            "init.rotate=[90, 0, 0]",
            "init.noise=0.01",
            "stop.t_max=20",
            "output.every=0.5",
        ],
    );
    assert_eq!(s.outcome, Outcome::TMax, "{}", s.message);
    let rows = read_observables(&out.join("observables.csv")).unwrap();
    assert!(rows[0].normal_angle > 89.0, "{}", rows[0].normal_angle);
    let last = rows.last().unwrap();
    assert!(last.normal_angle < 5.0, "did not flip: normal at {} degrees", last.normal_angle);
    // (on this coarse mesh the compressed disc folds along x on the way and unfolds only slowly;
    // at 14 rings it ends flat with ly ~ 1.8, like a disc started in the x-y plane)
    assert!(last.lz < 0.5, "{last:?}");
    // recentering keeps the sheet at the stagnation point despite the asymmetric start
    assert!(last.vmax < 10.0, "drifting: vmax = {}", last.vmax);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn shear_never_counts_as_steady() {
    let (out, s) = run("shear", &["ca=0.1", "kb=0", "flow.kind=shear", "time.method=bs32", "stop.t_max=8"]);
    assert_eq!(s.outcome, Outcome::TMax, "{}", s.message);
    assert!(s.last.resid > 1e-2, "rotation is not a steady state: resid {}", s.last.resid);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn brinkman_screening_runs_and_changes_the_steady_state() {
    let (o1, a) = run("stokes", &["ca=0.1", "kb=0", "time.method=bs32", "stop.t_max=30"]);
    let (o2, b) = run(
        "brinkman",
        &["ca=0.1", "kb=0", "time.method=bs32", "stop.t_max=30", "hydro.kernel=brinkman", "hydro.alpha=10"],
    );
    assert_eq!(a.outcome, Outcome::Steady);
    assert_eq!(b.outcome, Outcome::Steady, "{}", b.message);
    // the kernel as users read it, not Rust's Debug form (`Brinkman { alpha: 10.0, .. }`)
    let k = manifest(&o2).kernel;
    assert!(k.starts_with("direct sum, brinkman (alpha = 10, self kappa = ") && !k.contains('{'), "{k}");
    assert!((a.last.l - b.last.l).abs() > 1e-3, "screening should matter: {} vs {}", a.last.l, b.last.l);
    for o in [o1, o2] {
        std::fs::remove_dir_all(&o).ok();
    }
}

#[test]
fn stiff_disc_in_biaxial_flow_has_about_the_rigid_force_dipole() {
    // Ca = 0.01: nearly rigid; the analytic rigid disc has sum x F_x = -16/3 (physics.md). A
    // coarse point-force discretization is off by O(h); just check sign and magnitude.
    let (out, s) = run(
        "dipole",
        &["ca=0.01", "kb=0", "flow.kind=biaxial", "sheet.resolution=6", "time.method=bs32", "stop.t_max=2"],
    );
    let d = s.last.dipole_xx;
    assert!(d < -16.0 / 3.0 * 0.7 && d > -16.0 / 3.0 * 1.3, "dipole_xx = {d} (rigid: {})", -16.0 / 3.0);
    assert!((s.last.dipole_xx - s.last.dipole_yy).abs() < 1e-9 * d.abs(), "{:?}", s.last);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn resume_after_a_crash_drops_rows_past_the_checkpoint() {
    let sets = ["ca=0.15", "kb=0", "time.method=bs32", "output.checkpoint_every=0.5", "stop.steady_tol=0"];
    let mut full: Vec<&str> = sets.to_vec();
    full.push("stop.t_max=1.5");
    let (o_full, _) = run("crash-full", &full);
    // a run "killed" at t ~ 1.2: checkpoint at 1.0, rows beyond it, manifest still running
    let mut part: Vec<&str> = sets.to_vec();
    part.push("stop.t_max=1.0");
    let (o_part, _) = run("crash-part", &part);
    let csv = o_part.join("observables.csv");
    let mut text = std::fs::read_to_string(&csv).unwrap();
    let last = text.lines().last().unwrap().to_string();
    for t in ["1.05e0", "1.1e0", "1.15e0"] {
        let fake: Vec<&str> = std::iter::once(t).chain(last.split(',').skip(1)).collect();
        text.push_str(&fake.join(","));
        text.push('\n');
    }
    std::fs::write(&csv, text).unwrap();
    let man = o_part.join("manifest.json");
    let m = std::fs::read_to_string(&man).unwrap().replace("\"finished\"", "\"running\"");
    std::fs::write(&man, m).unwrap();
    let opts = RunOptions { out: o_part.clone(), resume: true, force: false, interrupt: None };
    run_scene(scene(&full), &opts, &mut |_| {}).unwrap();
    let a = read_observables(&o_full.join("observables.csv")).unwrap();
    let b = read_observables(&o_part.join("observables.csv")).unwrap();
    assert_eq!(a, b);
    assert_eq!(manifest(&o_part).status, "finished");
    for o in [o_full, o_part] {
        std::fs::remove_dir_all(&o).ok();
    }
}

#[test]
fn fast_smooth_motion_is_not_mistaken_for_instability() {
    // without recentering, a perturbed disc drifts away along x exponentially (the stagnation
    // point is unstable): nodes move far more than an edge per step, smoothly
    let (out, s) = run(
        "drift",
        &[
            "ca=0.1",
            "kb=0",
            "flow.recenter=false",
            "init.noise=0.1",
            "time.dt_max=2e-3",
            "stop.t_max=12",
            "stop.steady_tol=0",
            "output.every=1",
        ],
    );
    assert_eq!(s.outcome, Outcome::TMax, "{}", s.message);
    assert!(s.last.vmax * 2e-3 > 1.0, "the scenario should move nodes > 1 per step: vmax = {}", s.last.vmax);
    std::fs::remove_dir_all(&out).ok();
}

/// `lamina eval --backend auto` decides for one call: the FMM's operator setup counts, so a few
/// thousand points stay on the direct sum even above the simulation crossover, while a million
/// points go to the FMM; tolerances below the calibrated floor never do.
#[test]
fn one_shot_auto_counts_the_fmm_setup() {
    use lamina::model::mobility::{fmm_crossover, oneshot_prefers_fmm};
    assert!(fmm_crossover(1e-6) < 8000);
    assert!(!oneshot_prefers_fmm(8000, 8000, 1e-6));
    assert!(oneshot_prefers_fmm(1_000_000, 1_000_000, 1e-6));
    assert!(oneshot_prefers_fmm(200_000, 200_000, 1e-10));
    assert!(!oneshot_prefers_fmm(1_000_000, 1_000_000, 1e-11));
    assert!(!oneshot_prefers_fmm(1_000_000, 1_000_000, f64::NAN));
    // monotone in N at a fixed tolerance
    let first = (1..200).map(|k| k * 1000).find(|&n| oneshot_prefers_fmm(n, n, 1e-6)).unwrap();
    assert!((2 * fmm_crossover(1e-6)..100_000).contains(&first), "{first}");
    assert!((first..200_000).step_by(1000).all(|n| oneshot_prefers_fmm(n, n, 1e-6)));
}

/// A steady state reached from a start in an invariant subspace (flat, mirror symmetric) says so;
/// a perturbed start does not.
#[test]
fn steady_from_an_invariant_subspace_warns() {
    let flat = Mesh::generate(Shape::Disc, 4).unwrap().nodes;
    let names = observables::invariant_subspaces(&flat);
    assert!(names.contains(&"z = 0 (flat)"), "{names:?}");
    assert!(names.contains(&"mirror x -> -x") && names.contains(&"mirror y -> -y"), "{names:?}");
    let mut tilted = flat.clone();
    for p in tilted.iter_mut() {
        p[2] = 0.1 * p[0] + 0.05 * p[1] * p[1];
    }
    let names = observables::invariant_subspaces(&tilted);
    assert!(!names.contains(&"z = 0 (flat)") && !names.contains(&"mirror x -> -x"), "{names:?}");
    assert!(names.contains(&"mirror y -> -y"), "z(x, y) above is even in y: {names:?}");

    let (o, s) = run("inv-flat", &["ca=0.1", "time.method=bs32", "stop.t_max=50"]);
    assert_eq!(s.outcome, Outcome::Steady, "{}", s.message);
    assert!(s.message.contains("invariant subspace") && s.message.contains("z = 0"), "{}", s.message);
    assert!(!manifest(&o).invariant_start.is_empty());
    let (o2, s2) = run("inv-noisy", &["ca=0.1", "time.method=bs32", "stop.t_max=50", "init.noise=0.01"]);
    assert_eq!(s2.outcome, Outcome::Steady, "{}", s2.message);
    assert!(!s2.message.contains("invariant"), "{}", s2.message);
    assert!(manifest(&o2).invariant_start.is_empty());
    for d in [o, o2] {
        std::fs::remove_dir_all(&d).ok();
    }
}

/// A slowly unstable state is not `steady`. The coarse rectangle (6 cells, c = 7e-5,
/// kb = 0.05) at Ca = 0.216 is past its pitchfork (`tests/newton.rs`): the symmetric compact
/// state is a saddle whose mirror-breaking mode grows slowly from the seeded noise. Before the
/// growth test the stop rule fired on that saddle (t = 38, l = 8.488, mirror_y ~ 1e-6: speeds
/// and l settle long before the mode shows); now the run goes on to the tilted state.
#[test]
fn a_slowly_growing_mode_is_not_steady() {
    let (o, s) = run(
        "slow-mode",
        &[
            "sheet.shape=rectangle",
            "sheet.resolution=6",
            "c=7e-5",
            "kb=0.05",
            "ca=0.216",
            "init.noise=0.01",
            "time.method=imex",
            "stop.t_max=400",
            "output.every=0.5",
        ],
    );
    assert_eq!(s.outcome, Outcome::Steady, "{}", s.message);
    assert!(s.last.mirror_y > 5e-3, "stopped on the symmetric saddle: mirror_y = {} at t = {}", s.last.mirror_y, s.t);
    assert!(s.last.l > 9.0, "l = {}", s.last.l);
    std::fs::remove_dir_all(&o).ok();
    // the rule itself: growth above the floor blocks, decay and round-off do not
    use lamina::run::driver::{growing_departure, SYMMETRY_FLOOR};
    assert_eq!(growing_departure(&[0.0, 4.7e-6, 0.0, 0.0], &[0.0, 5.4e-6, 0.0, 0.0], 1e-4), Some(1));
    assert_eq!(growing_departure(&[0.0, 5.4e-6, 0.0, 0.0], &[0.0, 4.7e-6, 0.0, 0.0], 1e-4), None);
    assert_eq!(growing_departure(&[0.0; 4], &[0.0, 0.0, SYMMETRY_FLOOR * 0.5, 0.0], 1e-4), None);
    assert_eq!(growing_departure(&[0.1; 4], &[0.1 * (1.0 + 1e-6); 4], 1e-4), None);
}
