//! `lamina run` as a user calls it: exit codes, messages, overrides, threads, resume.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lamina(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lamina")).args(args).current_dir(cwd).output().expect("run lamina")
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-cli-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

const COARSE: &str =
    "kb = 0.0\n[sheet]\nresolution = 4\n[time]\nmethod = \"bs32\"\n[stop]\nt_max = 1.0\n[output]\nframes_every = 0.0\n";

#[test]
fn bad_scenes_give_clear_errors_and_exit_1() {
    let d = tmpdir("bad");
    for (name, body, expect) in [
        ("unknown.toml", "ca = 0.2\nspeed = 3\n", "unknown field `speed`"),
        ("malformed.toml", "ca = 0.2\n[flow\n", "unknown.toml"),
        ("negative.toml", "ca = -0.2\n", "ca must be finite and > 0"),
    ] {
        let p = d.join(name);
        std::fs::write(&p, body).unwrap();
        let o = lamina(&["run", p.to_str().unwrap(), "--out", d.join("o").to_str().unwrap()], &d);
        assert_eq!(o.status.code(), Some(1), "{name}: {}", text(&o));
        let msg = text(&o);
        let expect = if name == "malformed.toml" { "malformed.toml" } else { expect };
        assert!(msg.contains("error:") && msg.contains(expect), "{name}: {msg}");
        assert!(!d.join("o").exists(), "{name}: nothing is written for a bad scene");
    }
    let o = lamina(&["run", "--set", "flow.kind=sideways"], &d);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("sideways"), "{}", text(&o));
    let o = lamina(&["run", d.join("nope.toml").to_str().unwrap()], &d);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("cannot read scene"), "{}", text(&o));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn unwritable_output_folder_fails_before_running() {
    let d = tmpdir("unwritable");
    std::fs::write(d.join("file"), "x").unwrap();
    let scene = d.join("s.toml");
    std::fs::write(&scene, COARSE).unwrap();
    let o = lamina(&["run", scene.to_str().unwrap(), "--out", d.join("file/run").to_str().unwrap()], &d);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("cannot create the output folder"), "{}", text(&o));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn overrides_threads_and_resume_from_the_command_line() {
    let d = tmpdir("run");
    let scene = d.join("s.toml");
    std::fs::write(&scene, COARSE).unwrap();
    let s = scene.to_str().unwrap();
    // the same run on 1 and 2 threads: bitwise identical final states
    let mut states = vec![];
    for n in ["1", "2"] {
        let out = d.join(format!("t{n}"));
        let o = lamina(&["run", s, "--out", out.to_str().unwrap(), "--threads", n, "--set", "ca=0.25"], &d);
        assert!(o.status.success(), "{}", text(&o));
        let msg = text(&o);
        assert!(msg.contains("outcome: t_max") && msg.contains(out.to_str().unwrap()), "{msg}");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
        assert_eq!(m["threads"].as_u64().unwrap().to_string(), n);
        assert_eq!(m["scene"]["ca"].as_f64(), Some(0.25));
        assert_eq!(m["outcome"].as_str(), Some("t_max"));
        let ck: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint.json")).unwrap()).unwrap();
        states.push(ck["x"].clone());
    }
    assert_eq!(states[0], states[1], "results depend on the thread count");
    // a second run into the same folder is refused; --resume (no scene: the folder's) continues it
    let out = d.join("t1");
    let o = lamina(&["run", s, "--out", out.to_str().unwrap(), "--set", "ca=0.25"], &d);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("not empty"), "{}", text(&o));
    let o = lamina(&["run", "--resume", "--out", out.to_str().unwrap(), "--set", "stop.t_max=1.5"], &d);
    assert!(o.status.success(), "{}", text(&o));
    let rows = std::fs::read_to_string(out.join("observables.csv")).unwrap();
    let last_t: f64 = rows.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
    assert_eq!(last_t, 1.5);
    // init.from with a path relative to the working directory; that run resumes without a scene
    let from = d.join("from");
    let o = lamina(&["run", s, "--out", "from", "--set", "init.from=t2", "--set", "stop.t_max=0.5"], &d);
    assert!(o.status.success(), "{}", text(&o));
    let o = lamina(&["run", "--resume", "--out", from.to_str().unwrap(), "--set", "stop.t_max=0.8"], &d);
    assert!(o.status.success(), "{}", text(&o));
    // --print-scene shows the resolved scene
    let o = lamina(&["run", s, "--print-scene", "--set", "flow.kind=biaxial"], &d);
    assert!(o.status.success());
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(t.contains("kind = \"biaxial\"") && t.contains("kappa = ") && t.contains("dt = "), "{t}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_failed_run_exits_1_and_keeps_its_outputs() {
    let d = tmpdir("failed");
    let scene = d.join("s.toml");
    std::fs::write(
        &scene,
        "ca = 0.05\nkb = 0.0\n[sheet]\nresolution = 4\n[time]\nmethod = \"rk4\"\ndt = 0.2\n[stop]\nt_max = 20.0\n",
    )
    .unwrap();
    let out = d.join("o");
    let o = lamina(&["run", scene.to_str().unwrap(), "--out", out.to_str().unwrap()], &d);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("the run failed"), "{}", text(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["outcome"].as_str(), Some("failed"));
    assert!(!m["message"].as_str().unwrap().is_empty());
    assert!(
        out.join("observables.csv").exists() && out.join("sheet.pvd").exists() && out.join("checkpoint.json").exists()
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn builtin_scene_reaches_its_steady_state() {
    // the README's first command on a coarser mesh, to keep the test short (the default, the
    // paper's 20 rings, takes ~20 s on 2 cores)
    let d = tmpdir("builtin");
    let out = d.join("o");
    let o = lamina(&["run", "--out", out.to_str().unwrap(), "--set", "sheet.resolution=10"], &d);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("outcome: steady"), "{}", text(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["scene"]["sheet"]["resolution"].as_u64(), Some(10));
    let l = m["last"]["l"].as_f64().unwrap();
    assert!((l - 2.62).abs() < 0.01, "steady l = {l}");
    // the kernel as users read it (issue 24 item 26), not Rust's Debug form
    assert_eq!(m["kernel"].as_str(), Some("direct sum, regularized (kappa = 21.842)"));
    std::fs::remove_dir_all(&d).ok();
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

fn final_x(dir: &Path) -> serde_json::Value {
    let ck: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("checkpoint.json")).unwrap()).unwrap();
    ck["x"].clone()
}

/// Issue 24 item 7: no scene file and an empty scene file are one default scene.
#[test]
fn no_scene_and_an_empty_scene_are_the_same_scene() {
    let d = tmpdir("default");
    std::fs::write(d.join("empty.toml"), "").unwrap();
    let a = lamina(&["run", "--print-scene"], &d);
    let b = lamina(&["run", "empty.toml", "--print-scene"], &d);
    assert!(a.status.success() && b.status.success(), "{}{}", text(&a), text(&b));
    assert_eq!(String::from_utf8_lossy(&a.stdout), String::from_utf8_lossy(&b.stdout));
    assert!(
        String::from_utf8_lossy(&a.stdout).contains("\nresolution = 20   # default for this shape\n"),
        "{}",
        text(&a)
    );
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24 item 6: a run folder's scene.toml reruns the same physics bitwise; with another
/// sheet.resolution kappa and dt follow their rules; an earlier version's scene.toml (the resolved
/// values beside the rules) still resumes, and is refused with another mesh.
#[test]
fn a_saved_scene_reruns_the_same_physics_and_follows_the_rules_on_another_mesh() {
    let d = tmpdir("saved");
    let scene = d.join("s.toml");
    std::fs::write(&scene, COARSE.replace("t_max = 1.0", "t_max = 0.3")).unwrap();
    let run = |args: &[&str]| {
        let o = lamina(args, &d);
        assert!(o.status.success(), "{args:?}: {}", text(&o));
        o
    };
    run(&["run", scene.to_str().unwrap(), "--out", "a", "--set", "ca=0.25"]);
    let saved = std::fs::read_to_string(d.join("a/scene.toml")).unwrap();
    for key in ["kappa", "dt", "h_init"] {
        assert!(!saved.lines().any(|l| l.starts_with(&format!("{key} = "))), "{key} as a value:\n{saved}");
    }
    // the printed scene is the same text
    let p = run(&["run", scene.to_str().unwrap(), "--print-scene", "--set", "ca=0.25"]);
    assert_eq!(String::from_utf8_lossy(&p.stdout), saved);
    // rerun from the saved scene: the same resolved scene and bitwise the same final state
    run(&["run", "a/scene.toml", "--out", "b"]);
    let (ma, mb) = (manifest(&d.join("a")), manifest(&d.join("b")));
    assert_eq!(ma["scene"], mb["scene"]);
    assert_eq!(ma["scene_hash"], mb["scene_hash"]);
    assert_eq!(final_x(&d.join("a")), final_x(&d.join("b")));
    // with another resolution: kappa = kappa_lmin / l_min on the new mesh, the step by its rule
    run(&["run", "a/scene.toml", "--out", "c", "--set", "sheet.resolution=6", "--set", "stop.t_max=0.05"]);
    let mc = manifest(&d.join("c"));
    let (kappa, l_min) = (mc["scene"]["hydro"]["kappa"].as_f64().unwrap(), mc["l_min"].as_f64().unwrap());
    assert!((kappa * l_min - 2.1842).abs() < 1e-12, "kappa {kappa} on l_min {l_min}");
    assert_ne!(mc["scene"]["hydro"]["kappa"], ma["scene"]["hydro"]["kappa"]);
    assert_eq!(mc["scene"]["time"]["dt"].as_f64(), Some((0.1 * 0.25 * l_min).min(5e-4)));
    // an earlier version's folder: scene.toml held the resolved scene (the manifest's, as TOML)
    let resolved: lamina::scene::Scene = serde_json::from_value(ma["scene"].clone()).unwrap();
    let old = toml::to_string(&resolved).unwrap();
    assert!(old.contains("kappa = ") && old.contains("kappa_lmin = "), "{old}");
    std::fs::write(d.join("a/scene.toml"), &old).unwrap();
    run(&["run", "--resume", "--out", "a", "--set", "stop.t_max=0.4"]);
    assert_eq!(manifest(&d.join("a"))["t"].as_f64(), Some(0.4));
    std::fs::write(d.join("old.toml"), &old).unwrap();
    let o = lamina(&["run", "old.toml", "--out", "e", "--set", "sheet.resolution=6"], &d);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("hydro.kappa = ") && text(&o).contains("disagree"), "{}", text(&o));
    assert!(!d.join("e").exists());
    let o = lamina(&["run", "old.toml", "--print-scene", "--set", "sheet.resolution=6"], &d);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    // rk4: an earlier version's scene.toml held the step beside its rule too
    // (at ca = 0.01 the paper's rule 0.1 ca l_min is below time.dt_max, so it follows the mesh)
    let rk4 =
        COARSE.replace("bs32", "rk4").replace("t_max = 1.0", "t_max = 0.02").replace("kb = 0.0", "kb = 0.0\nca = 0.01");
    std::fs::write(d.join("rk4.toml"), rk4).unwrap();
    run(&["run", "rk4.toml", "--out", "r"]);
    let mr = manifest(&d.join("r"));
    let resolved: lamina::scene::Scene = serde_json::from_value(mr["scene"].clone()).unwrap();
    let mut old = toml::to_string(&resolved).unwrap();
    std::fs::write(d.join("rk4-old.toml"), &old).unwrap();
    run(&["run", "rk4-old.toml", "--out", "r2"]);
    assert_eq!(manifest(&d.join("r2"))["scene"]["time"]["dt"], mr["scene"]["time"]["dt"]);
    old = old.lines().filter(|l| !l.starts_with("kappa = ")).collect::<Vec<_>>().join("\n");
    std::fs::write(d.join("rk4-old.toml"), &old).unwrap();
    let o = lamina(&["run", "rk4-old.toml", "--out", "r3", "--set", "sheet.resolution=6"], &d);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("time.dt = ") && text(&o).contains("disagrees"), "{}", text(&o));
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24 item 9: init.from requires one outline both ways (a disc fits inside a square, which
/// once let a square's state onto a disc); another resolution of the same shape is carried over.
#[test]
fn init_from_needs_the_same_shape_both_ways() {
    let d = tmpdir("shape");
    let scene = d.join("s.toml");
    std::fs::write(&scene, COARSE.replace("t_max = 1.0", "t_max = 0.05")).unwrap();
    let s = scene.to_str().unwrap();
    for (name, sets) in [("disc", vec![]), ("square", vec!["--set", "sheet.shape=square"])] {
        let o = lamina(&[&["run", s, "--out", name][..], &sets[..]].concat(), &d);
        assert!(o.status.success(), "{}", text(&o));
    }
    for (from, shape) in [("square", "disc"), ("disc", "square")] {
        let o = lamina(
            &[
                "run",
                s,
                "--out",
                &format!("{from}-to-{shape}"),
                "--set",
                &format!("init.from={from}"),
                "--set",
                &format!("sheet.shape={shape}"),
            ],
            &d,
        );
        assert_eq!(o.status.code(), Some(1), "{from} -> {shape}: {}", text(&o));
        assert!(text(&o).contains("not one flat outline") && text(&o).contains("sheet.shape"), "{}", text(&o));
        assert!(!d.join(format!("{from}-to-{shape}")).exists());
    }
    // the same shape at another resolution is carried over (mesh sequencing)
    let o = lamina(&["run", s, "--out", "finer", "--set", "init.from=disc", "--set", "sheet.resolution=6"], &d);
    assert!(o.status.success(), "{}", text(&o));
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24 item 10: init.from names the state it takes; a run that has not finished is refused
/// unless init.allow_unfinished = true.
#[test]
fn init_from_names_its_state_and_refuses_an_unfinished_run() {
    let d = tmpdir("unfinished");
    let scene = d.join("s.toml");
    std::fs::write(&scene, COARSE.replace("t_max = 1.0", "t_max = 0.2")).unwrap();
    let s = scene.to_str().unwrap();
    let o = lamina(&["run", s, "--out", "src"], &d);
    assert!(o.status.success(), "{}", text(&o));
    let o = lamina(&["run", s, "--out", "a", "--set", "init.from=src"], &d);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("src: its final state, t = 0.2 (status \"finished\", outcome t_max)"), "{}", text(&o));
    // the source as a killed run leaves it: status running, checkpoint not finished
    let mut m = manifest(&d.join("src"));
    m["status"] = "running".into();
    m["outcome"] = serde_json::Value::Null;
    std::fs::write(d.join("src/manifest.json"), m.to_string()).unwrap();
    let mut ck: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("src/checkpoint.json")).unwrap()).unwrap();
    ck["finished"] = false.into();
    std::fs::write(d.join("src/checkpoint.json"), ck.to_string()).unwrap();
    let o = lamina(&["run", s, "--out", "b", "--set", "init.from=src"], &d);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("has not finished") && t.contains("\"running\"") && t.contains("init.allow_unfinished"), "{t}");
    assert!(!d.join("b").exists());
    let o = lamina(&["run", s, "--out", "b", "--set", "init.from=src", "--set", "init.allow_unfinished=true"], &d);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("note: init.from = ") && text(&o).contains("src: that run has not finished"),
        "{}",
        text(&o)
    );
    // the same rule for lamina steady
    let o = lamina(&["steady", s, "--out", "st", "--set", "init.from=src", "-q"], &d);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("has not finished"), "{}", text(&o));
    // and, told to take it, steady names the state it took, as run does
    let o = lamina(
        &[
            "steady",
            s,
            "--out",
            "st",
            "--set",
            "init.from=src",
            "--set",
            "init.allow_unfinished=true",
            "--max-iter",
            "1",
        ],
        &d,
    );
    assert!(text(&o).contains("src: that run has not finished"), "{}", text(&o));
    std::fs::remove_dir_all(&d).ok();
}

/// `lamina ... | head` (stdout closed before lamina writes): the process ends quietly, as a Unix
/// filter does, instead of panicking with "failed printing to stdout: Broken pipe".
#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_quietly_without_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["run", "--print-scene"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away at once
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("panicked"), "{e}");
    assert!(o.status.success() || o.status.signal() == Some(13), "{:?}: {e}", o.status);
}
