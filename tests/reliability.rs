//! Issue 11: hostile inputs and faults. Each test fails without its fix (the defect number of
//! the issue is in the test's comment).

use lamina::io::folder::{read_checkpoint, read_observables, Manifest};
use lamina::model::mesh::{Mesh, Shape};
use lamina::run::driver::{run_scene, Outcome, RunOptions};
use lamina::scene::Scene;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::Guard;

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-rel-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn scene(sets: &[&str]) -> Scene {
    let mut all = vec!["sheet.resolution=4".to_string(), "output.frames_every=0".to_string(), "kb=0".to_string()];
    all.extend(sets.iter().map(|s| s.to_string()));
    Scene::from_toml_str("", "test", &all).unwrap()
}

fn run(out: &Path, sets: &[&str]) -> lamina::run::driver::RunSummary {
    run_scene(scene(sets), &RunOptions::new(out), &mut |_| {}).unwrap()
}

fn resume(out: &Path, sets: &[&str]) -> Result<lamina::run::driver::RunSummary, lamina::run::driver::RunError> {
    let opts = RunOptions { resume: true, ..RunOptions::new(out) };
    run_scene(scene(sets), &opts, &mut |_| {})
}

fn manifest(dir: &Path) -> Manifest {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

fn lamina(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lamina")).args(args).current_dir(cwd).output().expect("run lamina")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

const FAST: [&str; 3] = ["time.method=bs32", "stop.t_max=0.5", "stop.steady_tol=0"];

/// Defect 3: `--resume` of a finished run leaves its manifest alone and reports its real end.
#[test]
fn resuming_a_finished_run_keeps_its_record() {
    let out = tmpdir("finished");
    let s = run(&out, &FAST);
    assert_eq!(s.outcome, Outcome::TMax);
    let before = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    let csv_before = std::fs::read_to_string(out.join("observables.csv")).unwrap();
    let r = resume(&out, &FAST).unwrap();
    assert_eq!(r.last.l, s.last.l, "reports the run's last l, not 0");
    assert!(r.last.l > 1.0);
    assert!(r.message.contains("already finished"), "{}", r.message);
    assert_eq!(std::fs::read_to_string(out.join("manifest.json")).unwrap(), before, "manifest untouched");
    assert_eq!(std::fs::read_to_string(out.join("observables.csv")).unwrap(), csv_before);
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 4: an unparsable observables.csv stops `--resume` (nothing changed); a last line cut
/// off by a crash is dropped and the run goes on.
#[test]
fn resume_refuses_an_unreadable_observables_file() {
    let out = tmpdir("csv");
    let sets = ["time.method=bs32", "stop.t_max=0.6", "stop.steady_tol=0", "output.checkpoint_every=0.2"];
    run(&out, &sets);
    let csv = out.join("observables.csv");
    let good = std::fs::read_to_string(&csv).unwrap();
    let n_rows = good.lines().count() - 1;
    // a mangled row in the middle
    let mut lines: Vec<String> = good.lines().map(String::from).collect();
    lines[3] = "garbage,1,2".into();
    let bad = lines.join("\n") + "\n";
    std::fs::write(&csv, &bad).unwrap();
    let longer = ["time.method=bs32", "stop.t_max=1.0", "stop.steady_tol=0", "output.checkpoint_every=0.2"];
    let e = resume(&out, &longer).unwrap_err().to_string();
    assert!(e.contains("observables.csv") && e.contains("line 4") && e.contains("would be lost"), "{e}");
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), bad, "the file is kept as it was");
    // a torn last line (no newline) is the tail of a crash: dropped, the run continues
    let torn = good.clone() + "1.23e0,45,6.7";
    std::fs::write(&csv, torn).unwrap();
    resume(&out, &longer).unwrap();
    let rows = read_observables(&csv).unwrap();
    assert!(rows.len() > n_rows, "{} rows after resume, {n_rows} before", rows.len());
    assert!(rows.windows(2).all(|w| w[1].t > w[0].t));
    assert!((rows.last().unwrap().t - 1.0).abs() < 1e-12);
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 6: output times do not change the trajectory (rk4 and bs32): the same steps, the
/// same final state bit for bit, whatever `output.every`; the `h` column is the step taken.
#[test]
fn output_interval_does_not_change_the_trajectory() {
    for method in ["rk4", "bs32"] {
        let mut finals = Vec::new();
        for every in ["0.1", "0.02", "0.07"] {
            let out = tmpdir(&format!("every-{method}-{every}"));
            let m = format!("time.method={method}");
            let e = format!("output.every={every}");
            let sets = [m.as_str(), "time.dt=2e-3", "stop.t_max=0.7", "stop.steady_tol=0", e.as_str()];
            let s = run(&out, &sets);
            assert_eq!(s.outcome, Outcome::TMax, "{method} every {every}: {}", s.message);
            let ck = read_checkpoint(&out).unwrap();
            let rows = read_observables(&out.join("observables.csv")).unwrap();
            let every: f64 = every.parse().unwrap();
            for (k, r) in rows.iter().enumerate().take(rows.len() - 1) {
                assert!((r.t - k as f64 * every).abs() < 1e-12, "row {k} at t = {}", r.t);
            }
            if method == "rk4" {
                assert!(rows.iter().all(|r| r.h == 2e-3), "rk4 reports its real step");
            }
            finals.push((ck.x, ck.steps, rows.last().unwrap().l));
            std::fs::remove_dir_all(&out).ok();
        }
        for f in &finals[1..] {
            assert_eq!(f.1, finals[0].1, "{method}: step counts differ with output.every");
            assert_eq!(f.0, finals[0].0, "{method}: final states differ with output.every");
        }
        // interpolated outputs are accurate: the final l at t_max from a grid point and from
        // interpolation agree
        for f in &finals[1..] {
            assert!((f.2 - finals[0].2).abs() < 1e-6 * finals[0].2, "{method}: l {} vs {}", f.2, finals[0].2);
        }
    }
}

/// Defect 6, the other half: a resumed run with another output interval continues the same
/// trajectory.
#[test]
fn resume_with_another_output_interval_continues_the_same_trajectory() {
    let full = tmpdir("resume-every-full");
    let base = ["time.method=rk4", "time.dt=2e-3", "stop.steady_tol=0", "output.checkpoint_every=0.3"];
    let mut s_full: Vec<&str> = base.to_vec();
    s_full.push("stop.t_max=0.9");
    run(&full, &s_full);
    let part = tmpdir("resume-every-part");
    let mut s_part: Vec<&str> = base.to_vec();
    s_part.push("stop.t_max=0.4");
    run(&part, &s_part);
    let mut s_more = s_full.clone();
    s_more.push("output.every=0.03");
    resume(&part, &s_more).unwrap();
    let (a, b) = (read_checkpoint(&full).unwrap(), read_checkpoint(&part).unwrap());
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.x, b.x);
    for d in [full, part] {
        std::fs::remove_dir_all(&d).ok();
    }
}

/// Defect 7: two nodes 1e-13 apart (an unmerged crack) are refused before anything runs.
#[test]
fn near_coincident_nodes_are_refused_unless_asked() {
    let d = tmpdir("crack");
    std::fs::create_dir_all(&d).unwrap();
    // a square of four triangles cut along x = 0 without merging the nodes there
    let obj = "v -1 -1 0\nv 0 -1 0\nv 0 1 0\nv -1 1 0\nv 1e-13 -1 0\nv 1 -1 0\nv 1 1 0\nv 1e-13 1 0\n\
               f 1 2 3\nf 1 3 4\nf 5 6 7\nf 5 7 8\n";
    let mesh = d.join("crack.obj");
    std::fs::write(&mesh, obj).unwrap();
    let m = format!("sheet.mesh={}", mesh.display());
    let sets = vec![m.clone(), "output.frames_every=0".into(), "kb=0".into(), "stop.t_max=1e-12".into()];
    let sc = Scene::from_toml_str("", "test", &sets).unwrap();
    let e = run_scene(sc.clone(), &RunOptions::new(d.join("o")), &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("nodes") && e.contains("1.000e-13") && e.contains("sheet.min_edge_ratio"), "{e}");
    assert!(!d.join("o").exists(), "refused before the folder is made");
    // asked for: it runs (here for a few steps: rk4 at its stability limit; the adaptive
    // default's step collapses on this crack, and the event tolerance no longer ends a run
    // whose t_max is below it at t = 0, issue 24 item 8)
    let mut sets = sets;
    sets.push("sheet.min_edge_ratio=0".into());
    sets.push("time.method=rk4".into());
    let sc = Scene::from_toml_str("", "test", &sets).unwrap();
    let mut warned = Vec::new();
    let s = run_scene(sc, &RunOptions::new(d.join("o2")), &mut |p| {
        if let lamina::run::driver::Progress::Warning(w) = p {
            warned.push(w.to_string());
        }
    })
    .unwrap();
    assert_eq!(s.outcome, Outcome::TMax, "{}", s.message);
    assert!(s.steps > 0 && s.t >= 1e-12, "{} steps to t = {}", s.steps, s.t);
    // rk4 with t_max 100 would need ~1e16 steps: the run says so
    let mut sets2: Vec<String> = vec![m, "sheet.min_edge_ratio=0".into(), "kb=0".into(), "time.method=rk4".into()];
    sets2.push("stop.t_max=100".into());
    let sc = Scene::from_toml_str("", "test", &sets2).unwrap();
    let mut warned = Vec::new();
    let opts = RunOptions {
        interrupt: Some(std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(15))),
        ..RunOptions::new(d.join("o3"))
    };
    let s = run_scene(sc, &opts, &mut |p| {
        if let lamina::run::driver::Progress::Warning(w) = p {
            warned.push(w.to_string());
        }
    })
    .unwrap();
    assert_eq!(s.outcome, Outcome::Interrupted);
    assert!(warned.iter().any(|w| w.contains("steps") && w.contains("e16")), "{warned:?}");
    // the rstar query agrees with brute force
    let disc = Mesh::generate(Shape::Disc, 6).unwrap();
    let r = 0.5 * disc.l_min() + 0.6 * disc.median_edge();
    let fast = lamina::model::mesh::close_node_pairs(&disc.nodes, r);
    let mut slow = Vec::new();
    for i in 0..disc.nodes.len() {
        for j in i + 1..disc.nodes.len() {
            let p = disc.nodes[i];
            let q = disc.nodes[j];
            let dd = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            if dd < r {
                slow.push((i, j));
            }
        }
    }
    let mut f: Vec<(usize, usize)> = fast.iter().map(|p| (p.0, p.1)).collect();
    f.sort();
    assert_eq!(f, slow);
    assert!(!f.is_empty());
    std::fs::remove_dir_all(&d).ok();
}

/// Defect 8: an initial state that is already broken is blamed on init.*, not on the step.
#[test]
fn a_broken_initial_state_names_the_init_keys() {
    let out = tmpdir("noise");
    let e = run_scene(scene(&["init.noise=1"]), &RunOptions::new(&out), &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("initial state") && e.contains("init.noise"), "{e}");
    assert!(!e.contains("reduce time.dt"), "{e}");
    assert!(!out.exists());
}

/// Defect 9: keys that would be ignored are refused.
#[test]
fn ignored_keys_are_refused() {
    let d = tmpdir("ignored");
    std::fs::create_dir_all(&d).unwrap();
    Mesh::generate(Shape::Disc, 3).unwrap().write_obj(&d.join("m.obj")).unwrap();
    let m = format!("sheet.mesh={}", d.join("m.obj").display());
    for (extra, needle) in [("sheet.resolution=5", "sheet.resolution"), ("sheet.shape=square", "sheet.shape")] {
        let e = Scene::from_toml_str("", "t", &[m.clone(), extra.to_string()]).unwrap_err().to_string();
        assert!(e.contains(needle) && e.contains("sheet.mesh"), "{e}");
    }
    Scene::from_toml_str("", "t", &[m]).unwrap();
    let e =
        Scene::from_toml_str("", "t", &["time.h_init=1e-4".into(), "time.method=rk4".into()]).unwrap_err().to_string();
    assert!(e.contains("time.h_init") && e.contains("rk4"), "{e}");
    Scene::from_toml_str("", "t", &["time.h_init=1e-4".into(), "time.method=bs32".into()]).unwrap();
    std::fs::remove_dir_all(&d).ok();
}

/// Defect 10: a hand-edited checkpoint is checked before it is trusted.
#[test]
fn edited_checkpoints_are_refused() {
    let out = tmpdir("ck");
    let sets = ["time.method=bs32", "stop.t_max=0.4", "stop.steady_tol=0", "output.frames_every=0.2"];
    run(&out, &sets);
    let path = out.join("checkpoint.json");
    let good = std::fs::read_to_string(&path).unwrap();
    let ck: serde_json::Value = serde_json::from_str(&good).unwrap();
    let longer = ["time.method=bs32", "stop.t_max=0.8", "stop.steady_tol=0", "output.frames_every=0.2"];
    type Edit = Box<dyn Fn(&mut serde_json::Value)>;
    let edits: Vec<(&str, Edit, &str)> = vec![
        ("t", Box::new(|v| v["t"] = (-5.0).into()), "t = -5"),
        ("h", Box::new(|v| v["h"] = 0.0.into()), "h = 0"),
        ("frame ..", Box::new(|v| v["frames"][0][1] = "../../x".into()), "../../x"),
        ("frame abs", Box::new(|v| v["frames"][0][1] = "/tmp/x".into()), "/tmp/x"),
        ("x", Box::new(|v| v["x"].as_array_mut().unwrap().pop().map(|_| ()).unwrap_or(())), "mesh differs"),
    ];
    for (what, edit, needle) in edits {
        let mut v = ck.clone();
        edit(&mut v);
        std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
        let e = resume(&out, &longer).unwrap_err().to_string();
        assert!(e.contains(needle) && e.contains("checkpoint.json"), "{what}: {e}");
    }
    let pvd = std::fs::read_to_string(out.join("sheet.pvd")).unwrap();
    assert!(!pvd.contains("../") && !pvd.contains("/tmp/x"));
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 11: a header whose byte count overflows is an error, not one row.
#[test]
fn npy_header_size_overflow_is_an_error() {
    let d = tmpdir("npy");
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("big.npy");
    let mut header = "{'descr': '<f8', 'fortran_order': False, 'shape': (2305843009213693953, 3), }".to_string();
    while (10 + header.len() + 1) & 63 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    bytes.extend_from_slice(&[0u8; 24]);
    std::fs::write(&p, bytes).unwrap();
    let e = lamina::io::npy::read_vec3(&p).unwrap_err().to_string();
    assert!(e.contains("big.npy") && e.contains("too large"), "{e}");
    std::fs::remove_dir_all(&d).ok();
}

/// Defect 12: the smaller ones.
#[test]
fn smaller_defects() {
    // a node at 1e300 is named as such
    let m = Mesh { nodes: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1e300, 0.0]], tris: vec![[0, 1, 2]] };
    let e = m.validate().unwrap_err().to_string();
    assert!(e.contains("node 2") && e.contains("too far out"), "{e}");
    // an initial stretch beyond max_stretch is a clear error (max_stretch is relative to the rest length)
    let out = tmpdir("stretch");
    let e =
        run_scene(scene(&["init.stretch=[1e6, 1, 1]"]), &RunOptions::new(&out), &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("stop.max_stretch") && e.contains("init.stretch"), "{e}");
    assert!(!out.exists());
    let d = tmpdir("cli12");
    std::fs::create_dir_all(&d).unwrap();
    // the cause of an I/O error is printed once
    let o = lamina(&["run", "nope.toml"], &d);
    assert_eq!(o.status.code(), Some(1));
    let msg = text(&o);
    assert_eq!(msg.matches("No such file").count(), 1, "{msg}");
    let o = lamina(&["mesh", "--input", "nope.obj"], &d);
    assert_eq!(text(&o).matches("No such file").count(), 1, "{}", text(&o));
    // --resume needs --out
    std::fs::write(d.join("s.toml"), "").unwrap();
    let o = lamina(&["run", "s.toml", "--resume"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--out"), "{}", text(&o));
    assert!(!d.join("runs").exists(), "no fresh timestamped folder");
    // mesh --help says what the code does
    let o = lamina(&["mesh", "--help"], &d);
    assert!(!text(&o).contains("ignored with --input"), "{}", text(&o));
    let o = lamina(&["mesh", "--input", "x.obj", "--shape", "square"], &d);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&d).ok();
}

/// Defect 13, first two bullets: memory and output size are estimated and refused.
#[test]
fn resources_are_estimated_before_running() {
    let avail = lamina::limits::available_memory();
    let n = Shape::Disc.node_count(5000);
    assert_eq!(n, 1 + 2 * 5000 * 5001);
    assert_eq!(Shape::Disc.node_count(4) as usize, Mesh::generate(Shape::Disc, 4).unwrap().nodes.len());
    assert_eq!(Shape::Square.node_count(8) as usize, Mesh::generate(Shape::Square, 8).unwrap().nodes.len());
    assert_eq!(Shape::Rectangle.node_count(6) as usize, Mesh::generate(Shape::Rectangle, 6).unwrap().nodes.len());
    let e = lamina::limits::check_memory("x", 200e9 as u128, Some(24 << 30)).unwrap_err().to_string();
    assert!(e.contains("200.0 GB") && e.contains("available"), "{e}");
    assert!(lamina::limits::check_memory("x", 1 << 20, Some(24 << 30)).is_ok());
    if let Some(a) = avail {
        if (n * lamina::run::driver::RUN_BYTES_PER_NODE as u128) > a as u128 {
            let out = tmpdir("res5000");
            let e = run_scene(scene(&["sheet.resolution=5000"]), &RunOptions::new(&out), &mut |_| {})
                .unwrap_err()
                .to_string();
            assert!(e.contains("sheet.resolution") && e.contains("GB of memory"), "{e}");
        }
    }
    let out = tmpdir("every");
    let e = run_scene(scene(&["output.every=1e-9"]), &RunOptions::new(&out), &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("output.every") && e.contains("GB"), "{e}");
    assert!(!out.exists());
    let mut warned = Vec::new();
    let sc = scene(&["output.every=1e-5", "output.checkpoint_every=0"]);
    let opts = RunOptions {
        interrupt: Some(std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(2))),
        ..RunOptions::new(&out)
    };
    run_scene(sc, &opts, &mut |p| {
        if let lamina::run::driver::Progress::Warning(w) = p {
            warned.push(w.to_string());
        }
    })
    .unwrap();
    assert!(warned.iter().any(|w| w.contains("output.every")), "{warned:?}");
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 5: `lamina bench fmm` checks its arguments before it opens --out, writes under a
/// temporary name, and does not default to a committed file.
#[test]
fn bench_does_not_truncate_its_output_on_bad_arguments() {
    let d = tmpdir("bench");
    std::fs::create_dir_all(&d).unwrap();
    let csv = d.join("bench.csv");
    std::fs::write(&csv, "precious\n").unwrap();
    for bad in [vec!["--sizes", "0"], vec!["--tols", "1e-30"], vec!["--tols", "0"], vec!["--check", "0"]] {
        let mut args = vec!["bench", "fmm", "--out", csv.to_str().unwrap()];
        args.extend(bad.iter());
        let o = lamina(&args, &d);
        assert_eq!(o.status.code(), Some(1), "{bad:?}: {}", text(&o));
        assert_eq!(std::fs::read_to_string(&csv).unwrap(), "precious\n", "{bad:?}");
    }
    let o = lamina(
        &["bench", "fmm", "--sizes", "200", "--tols", "1e-3", "--repeat", "1", "--out", csv.to_str().unwrap()],
        &d,
    );
    assert!(o.status.success(), "{}", text(&o));
    let t = std::fs::read_to_string(&csv).unwrap();
    assert!(t.starts_with("impl,kernel") && t.contains("lamina_fmm"), "{t}");
    assert!(!d.join("bench.csv.partial").exists());
    let help = text(&lamina(&["bench", "--help"], &d));
    assert!(!help.contains("validation/"), "{help}");
    std::fs::remove_dir_all(&d).ok();
}

/// A long rk4 run (`d/s.toml`, t_max = 1000, no checkpoints before the end) into `d/run`,
/// returned once it has written a few rows.
fn long_run_started(d: &Path) -> (std::process::Child, PathBuf) {
    std::fs::create_dir_all(d).unwrap();
    let body = "kb = 0.0\n[sheet]\nresolution = 4\n[time]\nmethod = \"rk4\"\ndt = 2e-4\n[stop]\nt_max = 1000.0\nsteady_tol = 0.0\n[output]\nframes_every = 0.0\ncheckpoint_every = 0.0\n";
    std::fs::write(d.join("s.toml"), body).unwrap();
    let out = d.join("run");
    let child = Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["run", "s.toml", "--out", out.to_str().unwrap(), "--threads", "1", "--quiet"])
        .current_dir(d)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(out.join("observables.csv")).map(|s| s.lines().count()).unwrap_or(0) <= 3 {
        assert!(t0.elapsed().as_secs() < 120, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    (child, out)
}

/// Clean interruption: SIGTERM writes a checkpoint and an "interrupted" manifest and exits
/// non-zero; the resumed run ends exactly where an uninterrupted one does.
#[test]
fn sigterm_checkpoints_and_the_run_resumes_bitwise() {
    let d = tmpdir("sigterm");
    let (child, out) = long_run_started(&d);
    let st = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(143), "{}", text(&o));
    assert!(text(&o).contains("--resume"), "{}", text(&o));
    let m = manifest(&out);
    assert_eq!(m.status, "interrupted");
    assert!(m.message.contains("signal 15"), "{}", m.message);
    let ck = read_checkpoint(&out).unwrap();
    assert!(!ck.finished && ck.t > 0.0);
    // resume to a little later, and compare with an uninterrupted run to the same time
    let t_end = format!("stop.t_max={}", (ck.t / 0.05).ceil() * 0.05 + 0.1);
    let o = lamina(&["run", "--resume", "--out", out.to_str().unwrap(), "--set", &t_end, "--threads", "1", "-q"], &d);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(manifest(&out).status, "finished");
    let ref_out = d.join("ref");
    let o = lamina(&["run", "s.toml", "--out", ref_out.to_str().unwrap(), "--set", &t_end, "--threads", "1", "-q"], &d);
    assert!(o.status.success(), "{}", text(&o));
    let (a, b) = (read_checkpoint(&out).unwrap(), read_checkpoint(&ref_out).unwrap());
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.x, b.x, "the interrupted and resumed run differs from the uninterrupted one");
    let ra = read_observables(&out.join("observables.csv")).unwrap();
    let rb = read_observables(&ref_out.join("observables.csv")).unwrap();
    assert_eq!(ra, rb);
    std::fs::remove_dir_all(&d).ok();
}

/// Two SIGTERMs a moment apart (a batch system signalling every process of a job reaches a
/// sweep's case directly and through the sweep's forwarding) are one stop request: the run
/// still writes its checkpoint and an "interrupted" manifest. Before, the second signal exited
/// at once with status 1 and left the manifest "running".
#[test]
fn a_duplicate_sigterm_still_stops_cleanly() {
    let d = tmpdir("sigterm2");
    let (child, out) = long_run_started(&d);
    let pid = child.id().to_string();
    let st = Command::new("sh").args(["-c", &format!("kill -TERM {pid}; kill -TERM {pid}")]).status().unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(143), "{}", text(&o));
    let m = manifest(&out);
    assert_eq!(m.status, "interrupted", "{}", text(&o));
    let ck = read_checkpoint(&out).unwrap();
    assert!(!ck.finished && ck.t > 0.0);
    std::fs::remove_dir_all(&d).ok();
}

/// A run killed without a chance to write (kill -9) with checkpoint_every = 0 says plainly
/// that it cannot be resumed.
#[test]
fn a_killed_run_without_checkpoints_says_it_cannot_be_resumed() {
    let out = tmpdir("kill9");
    run(&out, &["time.method=bs32", "stop.t_max=0.2", "output.checkpoint_every=0"]);
    std::fs::remove_file(out.join("checkpoint.json")).unwrap();
    let e = resume(&out, &["time.method=bs32", "stop.t_max=0.4", "output.checkpoint_every=0"]).unwrap_err().to_string();
    assert!(e.contains("cannot be resumed") && e.contains("checkpoint_every = 0"), "{e}");
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 2 through the command line, and defect 12's last bullet: a Brinkman evaluation with
/// one point at 1e155 is finite; with separate targets `--kappa` is needed only when a target
/// sits on a source.
#[test]
fn eval_brinkman_far_point_and_optional_kappa() {
    let d = tmpdir("eval");
    std::fs::create_dir_all(&d).unwrap();
    let pts: Vec<[f64; 3]> = vec![[0.0, 0.0, 0.0], [0.5, 0.1, 0.0], [0.2, 0.7, 0.1], [1e155, 0.0, 0.0]];
    let f: Vec<[f64; 3]> = vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]];
    let tg: Vec<[f64; 3]> = vec![[0.3, 0.3, 0.3], [2.0, 0.0, 0.0]];
    for (name, v) in [("p.npy", &pts), ("f.npy", &f), ("t.npy", &tg)] {
        lamina::io::npy::write_vec3(&d.join(name), v).unwrap();
    }
    let o = lamina(
        &[
            "eval", "--kernel", "brinkman", "--alpha", "2", "--kappa", "5", "--points", "p.npy", "--forces", "f.npy",
            "--out", "u.npy",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", text(&o));
    let u = lamina::io::npy::read_vec3(&d.join("u.npy")).unwrap();
    assert!(u.iter().flatten().all(|c| c.is_finite()), "{u:?}");
    let o = lamina(
        &[
            "eval",
            "--kernel",
            "brinkman",
            "--alpha",
            "2",
            "--points",
            "p.npy",
            "--forces",
            "f.npy",
            "--targets",
            "t.npy",
            "--out",
            "v.npy",
        ],
        &d,
    );
    assert!(o.status.success(), "{}", text(&o));
    lamina::io::npy::write_vec3(&d.join("t2.npy"), &[[0.3, 0.3, 0.3], [0.5, 0.1, 0.0]]).unwrap();
    let o = lamina(
        &[
            "eval",
            "--kernel",
            "brinkman",
            "--alpha",
            "2",
            "--points",
            "p.npy",
            "--forces",
            "f.npy",
            "--targets",
            "t2.npy",
            "--out",
            "v.npy",
        ],
        &d,
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("target 1") && text(&o).contains("--kappa"), "{}", text(&o));
    std::fs::remove_dir_all(&d).ok();
}

/// Waits for `child` up to `secs` (a hang detector, not a timing test): kills it and panics
/// if it is still running then.
fn wait_or_kill(child: Guard, secs: u64, what: &str) -> Output {
    let mut child = child.take();
    let t0 = std::time::Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed().as_secs() > secs {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!("{what}: still running after {secs} s (killed): {}", text(&o));
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

fn spawn_lamina(args: &[&str], cwd: &Path) -> Guard {
    Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(args)
        .current_dir(cwd)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map(|c| Guard(Some(c)))
        .unwrap()
}

/// Issue 24, items 4 and 8: an output interval far above t_max (1e308, 1e20, 1e10) neither
/// hangs nor ends the run early: the last row is at t_max, and the manifest says so.
#[test]
fn huge_output_intervals_end_at_t_max() {
    let d = tmpdir("huge-every");
    std::fs::create_dir_all(&d).unwrap();
    for every in ["1e308", "1e20", "1e10"] {
        let out = d.join(every);
        let args = [
            "run",
            "--out",
            out.to_str().unwrap(),
            "-q",
            "--set",
            "sheet.resolution=4",
            "--set",
            "kb=0",
            "--set",
            "time.method=\"bs32\"",
            "--set",
            "stop.steady_tol=0",
            "--set",
            "stop.t_max=2.5",
            "--set",
            "output.checkpoint_every=1",
            "--set",
            &format!("output.every={every}"),
        ];
        let o = wait_or_kill(spawn_lamina(&args, &d), 120, every);
        assert!(o.status.success(), "{every}: {}", text(&o));
        let rows = read_observables(&out.join("observables.csv")).unwrap();
        assert_eq!(rows.len(), 2, "{every}: the start and t_max");
        assert_eq!(rows[1].t, 2.5, "{every}");
        let m = manifest(&out);
        assert_eq!((m.status.as_str(), m.outcome, m.t), ("finished", Some(Outcome::TMax), 2.5), "{every}");
        assert!(m.message.contains("t_max = 2.5"), "{every}: {}", m.message);
    }
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24, item 1: a run folder is locked while a process writes it. A second writer
/// (`--resume`, `--force`) is refused, names the holder's PID and changes nothing; once the
/// holder has stopped, the resume goes on.
#[test]
fn a_second_writer_is_refused_while_a_run_writes_its_folder() {
    let d = tmpdir("lock");
    std::fs::create_dir_all(&d).unwrap();
    let body = "kb = 0.0\n[sheet]\nresolution = 4\n[time]\nmethod = \"rk4\"\ndt = 2e-4\n[stop]\nt_max = 1000.0\nsteady_tol = 0.0\n[output]\nframes_every = 0.0\ncheckpoint_every = 0.05\n";
    std::fs::write(d.join("s.toml"), body).unwrap();
    let out = d.join("run");
    let o = out.to_str().unwrap();
    let child = spawn_lamina(&["run", "s.toml", "--out", o, "--threads", "1", "--quiet"], &d);
    let t0 = std::time::Instant::now();
    while !out.join("checkpoint.json").exists() {
        assert!(t0.elapsed().as_secs() < 120, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = child.id();
    for extra in [&["--resume"][..], &["--force"][..], &[][..]] {
        let r = lamina(&[&["run", "s.toml", "--out", o, "--threads", "1", "-q"][..], extra].concat(), &d);
        assert_eq!(r.status.code(), Some(1), "{extra:?}: {}", text(&r));
        let msg = text(&r);
        assert!(msg.contains(&format!("PID {pid}")) && msg.contains("is writing this folder"), "{extra:?}: {msg}");
    }
    assert!(out.join("checkpoint.json").exists() && out.join("observables.csv").exists());
    let st = Command::new("kill").args(["-TERM", &pid.to_string()]).status().unwrap();
    assert!(st.success());
    let r = wait_or_kill(child, 120, "the first run after SIGTERM");
    assert_eq!(r.status.code(), Some(143), "{}", text(&r));
    let ck = read_checkpoint(&out).unwrap();
    let t_end = format!("stop.t_max={}", (ck.t / 0.05).ceil() * 0.05 + 0.05);
    let r = lamina(&["run", "--resume", "--out", o, "--set", &t_end, "--threads", "1", "-q"], &d);
    assert!(r.status.success(), "{}", text(&r));
    let m = manifest(&out);
    let rows = read_observables(&out.join("observables.csv")).unwrap();
    assert_eq!(m.status, "finished");
    assert_eq!(rows.last().unwrap().t, m.t);
    for (k, row) in rows.iter().enumerate() {
        assert!((row.t - k as f64 * 0.05).abs() < 1e-9, "row {k} at t = {}", row.t);
    }
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24, item 14: frames deleted before `--resume` are dropped from sheet.pvd with a
/// warning; new frames do not overwrite the ones still listed.
#[test]
fn resume_drops_missing_frames_from_the_collection() {
    let out = tmpdir("frames");
    let sets = ["time.method=bs32", "stop.t_max=0.5", "stop.steady_tol=0", "output.frames_every=0.1"];
    run(&out, &sets);
    let ck = read_checkpoint(&out).unwrap();
    assert!(ck.frames.len() >= 5, "{:?}", ck.frames);
    // one frame lost, then the whole folder
    std::fs::remove_file(out.join(&ck.frames[1].1)).unwrap();
    let longer = ["time.method=bs32", "stop.t_max=0.7", "stop.steady_tol=0", "output.frames_every=0.1"];
    let mut warnings = Vec::new();
    let opts = RunOptions { resume: true, ..RunOptions::new(&out) };
    run_scene(scene(&longer), &opts, &mut |p| {
        if let lamina::run::driver::Progress::Warning(w) = p {
            warnings.push(w.to_string())
        }
    })
    .unwrap();
    assert!(warnings.iter().any(|w| w.contains("1 of the") && w.contains(&ck.frames[1].1)), "{warnings:?}");
    let check = |out: &Path| {
        let pvd = std::fs::read_to_string(out.join("sheet.pvd")).unwrap();
        let listed: Vec<&str> = pvd.split("file=\"").skip(1).map(|s| s.split('"').next().unwrap()).collect();
        assert!(!listed.is_empty());
        for f in &listed {
            assert!(out.join(f).is_file(), "{f} listed but missing: {pvd}");
        }
        let mut uniq = listed.clone();
        uniq.sort();
        uniq.dedup();
        assert_eq!(uniq.len(), listed.len(), "a file listed twice: {pvd}");
        listed.len()
    };
    let n = check(&out);
    assert_eq!(n, ck.frames.len() - 1 + 2, "the kept frames and those at 0.6 and 0.7");
    std::fs::remove_dir_all(out.join("frames")).unwrap();
    let longest = ["time.method=bs32", "stop.t_max=0.9", "stop.steady_tol=0", "output.frames_every=0.1"];
    resume(&out, &longest).unwrap();
    assert_eq!(check(&out), 2, "the frames at 0.8 and 0.9");
    std::fs::remove_dir_all(&out).ok();
}
