//! The stiffly stable stepper (`time.method = "imex"`) and the explicit steppers' safety checks,
//! end to end on coarse meshes, from tilted starts (a flat start at z = 0 never engages bending).

use lamina::io::folder::{read_checkpoint, read_observables, Manifest};
use lamina::run::driver::{run_scene, Outcome, RunOptions, RunSummary};
use lamina::scene::Scene;
use std::path::{Path, PathBuf};

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-imex-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn scene(sets: &[&str]) -> Scene {
    let mut all = vec!["output.frames_every=0".to_string()];
    all.extend(sets.iter().map(|s| s.to_string()));
    Scene::from_toml_str("", "test", &all).unwrap()
}

fn run(tag: &str, sets: &[&str]) -> (PathBuf, RunSummary) {
    let out = tmpdir(tag);
    let opts = RunOptions::new(out.clone());
    let s = run_scene(scene(sets), &opts, &mut |_| {}).unwrap();
    (out, s)
}

fn manifest(dir: &Path) -> Manifest {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

const TILTED: [&str; 6] =
    ["init.rotate=[30,15,0]", "ca=0.3", "stop.steady_tol=0", "output.every=0.1", "time.rtol=1e-6", "time.atol=1e-9"];

fn with<S: AsRef<str>, T: AsRef<str>>(base: &[S], more: &[T]) -> Vec<String> {
    base.iter().map(|s| s.as_ref().to_string()).chain(more.iter().map(|s| s.as_ref().to_string())).collect()
}

fn run_s(tag: &str, sets: &[String]) -> (PathBuf, RunSummary) {
    let v: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
    run(tag, &v)
}

/// imex and bs32 follow the same trajectory to the requested tolerance, out of the plane.
#[test]
fn imex_matches_bs32_on_a_tilted_disc() {
    let (oa, sa) = run_s("match-bs32", &with(&TILTED, &["sheet.resolution=6", "time.method=bs32", "stop.t_max=1"]));
    let (ob, sb) = run_s("match-imex", &with(&TILTED, &["sheet.resolution=6", "time.method=imex", "stop.t_max=1"]));
    assert_eq!(sa.outcome, Outcome::TMax);
    assert_eq!(sb.outcome, Outcome::TMax);
    let ra = read_observables(&oa.join("observables.csv")).unwrap();
    let rb = read_observables(&ob.join("observables.csv")).unwrap();
    assert_eq!(ra.len(), rb.len());
    let mut lz_max: f64 = 0.0;
    for (a, b) in ra.iter().zip(&rb) {
        assert_eq!(a.t, b.t);
        assert!((a.l - b.l).abs() <= 2e-5 * a.l, "t = {}: l {} vs {}", a.t, a.l, b.l);
        assert!((a.lz - b.lz).abs() <= 2e-5, "t = {}: lz {} vs {}", a.t, a.lz, b.lz);
        lz_max = lz_max.max(a.lz);
    }
    assert!(lz_max > 0.5, "the sheet must be out of its plane (lz {lz_max})");
    let m = manifest(&ob);
    let w = m.implicit.expect("the manifest records the implicit work");
    assert!(w.linear_solves >= 4 * m.steps && w.gmres_iterations >= w.linear_solves, "{w:?}");
    assert!(w.factorizations >= 1 && w.factorizations <= m.steps, "{w:?}");
    for o in [oa, ob] {
        std::fs::remove_dir_all(&o).ok();
    }
}

/// The point of imex: its step does not shrink with the mesh where bending is stiff, while
/// bs32's does (like l_min^3).
#[test]
fn imex_step_is_set_by_the_tolerance_not_the_mesh() {
    let base = with(&TILTED, &["kb=0.05", "stop.t_max=0.5"]);
    let mut steps = Vec::new();
    for (m, r) in [("imex", 5), ("imex", 10), ("bs32", 5), ("bs32", 10)] {
        let (o, s) = run_s(
            &format!("mesh-{m}-{r}"),
            &with(&base, &[format!("time.method={m}"), format!("sheet.resolution={r}")]),
        );
        assert_eq!(s.outcome, Outcome::TMax, "{m} {r}: {}", s.message);
        steps.push(s.steps as f64);
        std::fs::remove_dir_all(&o).ok();
    }
    let (imex, bs32) = (steps[1] / steps[0], steps[3] / steps[2]);
    assert!(imex < 1.5, "imex steps 5 -> 10 rings grew by {imex} ({steps:?})");
    assert!(bs32 > 3.0, "bs32 should be stiffness-limited here (else the test shows nothing): {bs32} ({steps:?})");
}

/// A resumed imex run repeats the uninterrupted one bit for bit.
#[test]
fn imex_resume_is_bitwise() {
    let base = with(&TILTED, &["sheet.resolution=5", "time.method=imex", "output.checkpoint_every=0.2"]);
    let (o_full, s_full) = run_s("res-full", &with(&base, &["stop.t_max=0.6"]));
    let (o_half, _) = run_s("res-half", &with(&base, &["stop.t_max=0.3"]));
    let full: Vec<&str> = base.iter().map(|s| s.as_str()).chain(["stop.t_max=0.6"]).collect();
    let opts = RunOptions { resume: true, ..RunOptions::new(o_half.clone()) };
    let s_res = run_scene(scene(&full), &opts, &mut |_| {}).unwrap();
    assert_eq!(s_full.outcome, Outcome::TMax);
    assert_eq!(s_res.outcome, Outcome::TMax);
    let a = read_checkpoint(&o_full).unwrap();
    let b = read_checkpoint(&o_half).unwrap();
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.x, b.x, "resumed imex run differs from the uninterrupted one");
    for o in [o_full, o_half] {
        std::fs::remove_dir_all(&o).ok();
    }
}

/// rk4 with a step above its stability limit: the mode that grows is caught by the node-speed
/// growth check, with a message, and what was computed is kept.
#[test]
fn growing_mode_of_a_fixed_step_stops_the_run() {
    let (o, s) = run(
        "growth",
        &[
            "sheet.resolution=10",
            "init.rotate=[30,15,0]",
            "ca=0.3",
            "kb=0.3",
            "time.method=rk4",
            "time.dt=3e-4",
            "stop.t_max=0.3",
        ],
    );
    assert_eq!(s.outcome, Outcome::Failed);
    assert!(s.message.contains("node speed grew"), "{}", s.message);
    assert!(s.message.contains("imex"), "the message points to the stiff stepper: {}", s.message);
    let rows = read_observables(&o.join("observables.csv")).unwrap();
    assert!(!rows.is_empty() && rows.iter().all(|r| r.l.is_finite()));
    std::fs::remove_dir_all(&o).ok();
}

/// rk4's default step is capped at the stiffest mode's stability limit (with a warning) and
/// the run is then stable; time.stability_limit = false keeps the paper's rule.
#[test]
fn rk4_default_step_respects_the_stability_limit() {
    let sets =
        ["sheet.resolution=10", "init.rotate=[30,15,0]", "ca=0.3", "kb=0.3", "time.method=rk4", "stop.t_max=0.05"];
    let (o, s) = run("rk4-default", &sets);
    assert_eq!(s.outcome, Outcome::TMax, "{}", s.message);
    let m = manifest(&o);
    let dt = m.scene.time.dt.unwrap();
    // measured: 2.2e-4 is stable on this mesh, 3e-4 is not
    assert!(dt < 2.2e-4, "dt {dt}");
    let paper = (0.1 * 0.3 * m.l_min).min(5e-4);
    assert!(dt < paper, "the cap applies here: {dt} vs the paper's {paper}");
    let (o2, _) = run("rk4-paper", &[&sets[..], &["time.stability_limit=false", "stop.t_max=0.001"]].concat());
    assert_eq!(manifest(&o2).scene.time.dt.unwrap(), paper);
    for d in [o, o2] {
        std::fs::remove_dir_all(&d).ok();
    }
}
