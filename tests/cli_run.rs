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
    // the README's first command, with the adaptive stepper to keep the test short (the default
    // RK4 run takes ~20 s on 2 cores and ends in the same state)
    let d = tmpdir("builtin");
    let out = d.join("o");
    let o = lamina(&["run", "--out", out.to_str().unwrap(), "--set", "time.method=bs32"], &d);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("outcome: steady"), "{}", text(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["scene"]["sheet"]["resolution"].as_u64(), Some(10));
    let l = m["last"]["l"].as_f64().unwrap();
    assert!((l - 2.62).abs() < 0.01, "steady l = {l}");
    std::fs::remove_dir_all(&d).ok();
}
