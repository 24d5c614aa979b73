//! `lamina sweep` and `lamina collect` as a user calls them (tiny meshes, short runs).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::Guard;

fn lamina(args: &[&str], cwd: &Path) -> Output {
    lamina_env(args, cwd, &[])
}

fn lamina_env(args: &[&str], cwd: &Path, env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lamina"));
    c.args(args).current_dir(cwd);
    for v in ["SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN"] {
        c.env_remove(v);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run lamina")
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-sweep-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// The listed folders (5th column of `--list`), in order.
fn listed(o: &Output) -> Vec<String> {
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split('\t').nth(4).unwrap().to_string())
        .collect()
}

const TINY: &str = "kb = 0.0\n[sheet]\nresolution = 4\n[time]\nmethod = \"bs32\"\n[stop]\nt_max = 1.0\n[output]\nframes_every = 0.0\ncheckpoint_every = 0.25\n";

fn scene(d: &Path) -> String {
    let p = d.join("s.toml");
    std::fs::write(&p, TINY).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn list_names_the_product_and_selects_shards_and_cases() {
    let d = tmpdir("list");
    let s = scene(&d);
    let out = d.join("sw");
    let o = out.to_str().unwrap();
    let base = ["sweep", &s, "--grid", "ca=0.20:0.22:0.01", "--grid", "c=0,1e-4", "--out", o, "--list"];
    let r = lamina(&base, &d);
    assert!(r.status.success(), "{}", text(&r));
    let all = listed(&r);
    assert_eq!(
        all,
        ["ca=0.20,c=0", "ca=0.20,c=1e-4", "ca=0.21,c=0", "ca=0.21,c=1e-4", "ca=0.22,c=0", "ca=0.22,c=1e-4"]
    );
    assert!(String::from_utf8_lossy(&r.stdout).contains("\tnew\t"), "{}", text(&r));
    assert!(!out.exists(), "--list writes nothing");
    // --shard I/N: units with unit % N == I
    let r = lamina(&[&base[..], &["--shard", "1/4"]].concat(), &d);
    assert_eq!(listed(&r), [all[1].clone(), all[5].clone()], "{}", text(&r));
    // the same from the SLURM array variables (ID - MIN)
    let env = [("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_MIN", "2")];
    let r = lamina_env(&base, &d, &env);
    assert_eq!(listed(&r), [all[1].clone(), all[5].clone()], "{}", text(&r));
    // --case K
    let r = lamina(&[&base[..], &["--case", "3"]].concat(), &d);
    assert_eq!(listed(&r), [all[3].clone()]);
    // errors name the problem
    for (extra, expect) in [
        (vec!["--case", "6"], "--case 6"),
        (vec!["--shard", "4/4"], "--shard 4/4"),
        (vec!["--hysteresis", "kb"], "--hysteresis kb"),
        (vec!["--grid", "ca=0.3"], "swept twice"),
        (vec!["--set", "c=1"], "both set c"),
        (vec!["--grid", "speed=1,2"], "unknown field `speed`"),
    ] {
        let r = lamina(&[&base[..], &extra[..]].concat(), &d);
        assert_eq!(r.status.code(), Some(1), "{extra:?}: {}", text(&r));
        assert!(text(&r).contains(expect), "{extra:?}: {}", text(&r));
    }
    let r = lamina(&["sweep", &s, "--grid", "ca=0.3:0.2:0.01", "--out", o], &d);
    assert!(r.status.code() == Some(1) && text(&r).contains("STOP (0.2) is below START (0.3)"), "{}", text(&r));
    let r = lamina(&["sweep", &s, "--grid", "ca=0.2,0.3", "--out", o, "--jobs", "100000", "--threads", "1"], &d);
    assert!(r.status.code() == Some(1) && text(&r).contains("exceeds the"), "{}", text(&r));
    assert!(!out.exists());
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn cases_run_are_skipped_when_finished_and_resume_when_interrupted() {
    let d = tmpdir("run");
    let s = scene(&d);
    let out = d.join("sw");
    let o = out.to_str().unwrap();
    let args = ["sweep", &s, "--grid", "ca=0.2,0.25", "--out", o, "--jobs", "1", "--threads", "1"];
    // Case 1 was started earlier and killed at t = 0.5: its folder holds a checkpoint at 0.5 and a
    // manifest without an outcome (stop.t_max is not part of the trajectory, so this is the same run).
    let c1 = out.join("ca=0.25");
    let r = lamina(&["run", &s, "--out", c1.to_str().unwrap(), "--set", "ca=0.25", "--set", "stop.t_max=0.5"], &d);
    assert!(r.status.success(), "{}", text(&r));
    let mut m = json(&c1.join("manifest.json"));
    m["status"] = "running".into();
    m["outcome"] = serde_json::Value::Null;
    std::fs::write(c1.join("manifest.json"), m.to_string()).unwrap();
    let mut ck = json(&c1.join("checkpoint.json"));
    ck["finished"] = false.into();
    std::fs::write(c1.join("checkpoint.json"), ck.to_string()).unwrap();

    let r = lamina(&args, &d);
    assert!(r.status.success(), "{}", text(&r));
    let msg = text(&r);
    assert!(msg.contains("start ca=0.25 (resuming from its checkpoint)"), "{msg}");
    assert!(msg.contains("2 t_max"), "{msg}");
    let sw = json(&out.join("sweep.json"));
    assert_eq!(sw["cases"].as_array().unwrap().len(), 2);
    assert_eq!(sw["grid"][0]["values"], serde_json::json!(["0.2", "0.25"]));
    let m0 = json(&out.join("ca=0.2/manifest.json"));
    assert_eq!(m0["scene"]["ca"].as_f64(), Some(0.2));
    assert_eq!(m0["outcome"].as_str(), Some("t_max"));
    assert_eq!(m0["threads"].as_u64(), Some(1));
    let m1 = json(&c1.join("manifest.json"));
    assert_eq!((m1["resumed"].as_u64(), m1["t"].as_f64(), m1["outcome"].as_str()), (Some(1), Some(1.0), Some("t_max")));
    // the resumed case continues bitwise where an uninterrupted run goes
    let straight = d.join("straight");
    let r = lamina(&["run", &s, "--out", straight.to_str().unwrap(), "--set", "ca=0.25", "--threads", "1"], &d);
    assert!(r.status.success(), "{}", text(&r));
    assert_eq!(json(&straight.join("checkpoint.json"))["x"], json(&c1.join("checkpoint.json"))["x"]);
    let rows = std::fs::read_to_string(c1.join("observables.csv")).unwrap();
    assert_eq!(rows, std::fs::read_to_string(straight.join("observables.csv")).unwrap());

    // run again: both finished, nothing runs, nothing changes
    let before = std::fs::read_to_string(out.join("ca=0.2/manifest.json")).unwrap();
    let r = lamina(&args, &d);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("2 t_max (finished before)") && !text(&r).contains("start "), "{}", text(&r));
    assert_eq!(before, std::fs::read_to_string(out.join("ca=0.2/manifest.json")).unwrap());
    // a different grid into the same folder is refused
    let r = lamina(&["sweep", &s, "--grid", "ca=0.2,0.3", "--out", o], &d);
    assert!(r.status.code() == Some(1) && text(&r).contains("holds a different sweep"), "{}", text(&r));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn hysteresis_down_sweep_starts_from_its_neighbour_and_collect_tabulates_it() {
    let d = tmpdir("hyst");
    let s = scene(&d);
    let out = d.join("sw");
    let o = out.to_str().unwrap();
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let jobs = if cores >= 2 { "2" } else { "1" };
    // a tilted start for the up-sweep; the down-sweep must not tilt its inherited states again
    let args = [
        "sweep",
        &s,
        "--set",
        "init.rotate=[0.0, 0.0, 5.0]",
        "--grid",
        "ca=0.2:0.3:0.1",
        "--grid",
        "c=0,1e-4",
        "--hysteresis",
        "ca",
        "--out",
        o,
        "--jobs",
        jobs,
        "--threads",
        "1",
    ];
    let r = lamina(&[&args[..], &["--list"]].concat(), &d);
    assert_eq!(
        listed(&r),
        [
            "up/ca=0.2,c=0",
            "up/ca=0.2,c=1e-4",
            "up/ca=0.3,c=0",
            "up/ca=0.3,c=1e-4",
            "down/ca=0.3,c=0",
            "down/ca=0.3,c=1e-4",
            "down/ca=0.2,c=0",
            "down/ca=0.2,c=1e-4"
        ]
    );
    // the down branch alone cannot start before the up branch has finished
    let r = lamina(&[&args[..], &["--branch", "down"]].concat(), &d);
    assert_eq!(r.status.code(), Some(1), "{}", text(&r));
    assert!(text(&r).contains("has not finished"), "{}", text(&r));
    assert!(!out.join("down").exists(), "{}", text(&r));

    let r = lamina(&args, &d);
    assert!(r.status.success(), "{}", text(&r));
    let msg = text(&r);
    // the top value (0.3) is below the critical point here: the user is told
    assert!(msg.contains("warning: the down-sweep's top case down/ca=0.3,c=0"), "{msg}");
    for c in ["0", "1e-4"] {
        let top = json(&out.join(format!("down/ca=0.3,c={c}/manifest.json")));
        let low = json(&out.join(format!("down/ca=0.2,c={c}/manifest.json")));
        let up_dir = std::path::absolute(out.join(format!("up/ca=0.3,c={c}"))).unwrap();
        let nb_dir = std::path::absolute(out.join(format!("down/ca=0.3,c={c}"))).unwrap();
        assert_eq!(top["scene"]["init"]["from"].as_str(), Some(up_dir.to_str().unwrap()));
        assert_eq!(low["scene"]["init"]["from"].as_str(), Some(nb_dir.to_str().unwrap()));
        let up = json(&out.join(format!("up/ca=0.3,c={c}/manifest.json")));
        assert!(up["scene"]["init"].get("from").is_none());
        assert_eq!(up["scene"]["init"]["rotate"], serde_json::json!([0.0, 0.0, 5.0]));
        assert_eq!(low["scene"]["init"]["rotate"], serde_json::json!([0.0, 0.0, 0.0]));
        // each down case ran after its neighbour had finished: it starts at the neighbour's end
        let first_l = |dir: &str| -> f64 {
            let t = std::fs::read_to_string(out.join(dir).join("observables.csv")).unwrap();
            t.lines().nth(1).unwrap().split(',').nth(3).unwrap().parse().unwrap()
        };
        let l_up = json(&out.join(format!("up/ca=0.3,c={c}/manifest.json")))["last"]["l"].as_f64().unwrap();
        let l_top = top["last"]["l"].as_f64().unwrap();
        assert!((first_l(&format!("down/ca=0.3,c={c}")) - l_up).abs() < 1e-9 * l_up);
        assert!((first_l(&format!("down/ca=0.2,c={c}")) - l_top).abs() < 1e-9 * l_top);
        let pos_done = msg.find(&format!("down/ca=0.3,c={c}: t_max")).unwrap();
        let pos_start = msg.find(&format!("start down/ca=0.2,c={c}")).unwrap();
        assert!(pos_done < pos_start, "{msg}");
    }

    // a continuation branch and a plain run next to the sweep
    let cont = d.join("cont");
    std::fs::create_dir_all(&cont).unwrap();
    std::fs::write(
        cont.join("manifest.json"),
        r#"{"command": "continue", "param": "ca", "scene": {"ca": 0.3, "c": 2e-5}}"#,
    )
    .unwrap();
    std::fs::write(
        cont.join("branch.csv"),
        "param,l,lx,ly,lz,resid,unstable\n0.30,4.0,4.0,2.0,0.1,1e-9,0\n0.32,4.5,4.5,2.0,0.1,1e-9,0\n0.33,6.0,6.0,1.9,0.1,1e-9,1\n0.31,9.0,9.0,1.8,0.1,1e-9,1\n0.32,12.0,12.0,1.7,0.1,1e-9,0\n",
    )
    .unwrap();
    // one with a switched branch, still running
    let cont2 = d.join("cont2");
    std::fs::create_dir_all(&cont2).unwrap();
    std::fs::write(
        cont2.join("manifest.json"),
        r#"{"command": "continue", "status": "running", "param": "c", "scene": {"ca": 0.2, "c": 7e-5}}"#,
    )
    .unwrap();
    std::fs::write(
        cont2.join("branch.csv"),
        "param,l,lx,ly,lz,unstable,branch,branch_point\n7e-5,5.0,5.0,2,0,0,0,0\n8e-5,6.0,6.0,2,0,1,0,0\n7.5e-5,5.5,5.5,2,0,0,0,1\n7.6e-5,5.9,5.9,2,0,1,1,0\n8e-5,6.5,6.5,2,0,1,1,0\n",
    )
    .unwrap();
    let plain = d.join("plain");
    let r = lamina(&["run", &s, "--out", plain.to_str().unwrap(), "--set", "stop.t_max=0.2"], &d);
    assert!(r.status.success(), "{}", text(&r));

    let dd = d.to_str().unwrap();
    let r = lamina(&["collect", dd, "--out", d.join("t/table.csv").to_str().unwrap()], &d);
    assert!(r.status.success(), "{}", text(&r));
    let table = std::fs::read_to_string(d.join("t/table.csv")).unwrap();
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..6], ["folder", "ca", "c", "branch", "outcome", "status"], "{table}");
    for col in ["t", "l", "lx", "dmax", "resid", "dipole_xy", "unstable", "wall_time_s"] {
        assert!(header.contains(&col), "{col}: {header:?}");
    }
    let rows: Vec<Vec<String>> = lines
        .map(|l| {
            // the folder is quoted when it holds a comma
            let (f, rest) = if let Some(r) = l.strip_prefix('"') {
                let (f, rest) = r.split_once("\",").unwrap();
                (f.to_string(), rest)
            } else {
                let (f, rest) = l.split_once(',').unwrap();
                (f.to_string(), rest)
            };
            std::iter::once(f).chain(rest.split(',').map(String::from)).collect()
        })
        .collect();
    assert_eq!(rows.len(), 8 + 5 + 5 + 1, "{table}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let row = |folder: &str| rows.iter().find(|r| r[0] == folder).unwrap_or_else(|| panic!("{folder}: {table}"));
    let r = row("sw/down/ca=0.2,c=1e-4");
    assert_eq!((r[col("ca")].as_str(), r[col("c")].as_str(), r[col("branch")].as_str()), ("0.2", "0.0001", "down"));
    assert_eq!(r[col("outcome")], "t_max");
    let l: f64 = r[col("l")].parse().unwrap();
    let ml = json(&out.join("down/ca=0.2,c=1e-4/manifest.json"))["last"]["l"].as_f64().unwrap();
    assert_eq!(l, ml, "the final l, from the manifest");
    assert_eq!(row("sw/up/ca=0.3,c=0")[col("branch")], "up");
    assert_eq!(row("plain")[col("branch")], "none");
    let conts: Vec<&Vec<String>> = rows.iter().filter(|r| r[0] == "cont").collect();
    assert_eq!(conts.len(), 5);
    assert_eq!(
        conts.iter().map(|r| (r[col("ca")].as_str(), r[col("stability")].as_str())).collect::<Vec<_>>(),
        [("0.3", "stable"), ("0.32", "stable"), ("0.33", "unstable"), ("0.31", "unstable"), ("0.32", "stable")]
    );
    assert_eq!(conts[2][col("unstable")], "1");
    // stability has its own column: the outcome column is the continuation's (none here)
    assert!(conts.iter().all(|r| r[col("outcome")].is_empty()), "{table}");
    assert_eq!(conts[1][col("lx")], "4.5");
    let c2: Vec<(&str, &str, &str)> = rows
        .iter()
        .filter(|r| r[0] == "cont2")
        .map(|r| (r[col("branch")].as_str(), r[col("stability")].as_str(), r[col("status")].as_str()))
        .collect();
    assert_eq!(
        c2,
        [
            ("continuation", "stable", "running"),
            ("continuation", "unstable", "running"),
            ("continuation", "branch_point", "running"),
            ("continuation_branch_1", "unstable", "running"),
            ("continuation_branch_1", "unstable", "running"),
        ]
    );
    // plots: l against ca (4 curves: up/down x c), the phase diagram, the continuation
    let lsvg = std::fs::read_to_string(d.join("t/l_vs_ca.svg")).unwrap();
    for label in ["up c=0", "down c=1e-4"] {
        assert!(lsvg.contains(&format!(">{label}</text>")), "{label}: {lsvg}");
    }
    assert!(d.join("t/phase_ca_c.svg").is_file() && d.join("t/phase.csv").is_file());
    let phase = std::fs::read_to_string(d.join("t/phase.csv")).unwrap();
    assert_eq!(phase.lines().next(), Some("c,ca_c_below,ca_c,ca_s_below,ca_s"));
    assert_eq!(phase.lines().count(), 3, "{phase}");
    let csvg = std::fs::read_to_string(d.join("t/continue_l_vs_ca.svg")).unwrap();
    // stable, unstable (to the last point): two lines, the second dashed (+ the legend key)
    assert_eq!(csvg.matches("<polyline").count(), 2, "{csvg}");
    assert_eq!(csvg.matches("stroke-dasharray").count(), 2, "{csvg}");
    // the switched branch is its own curve, the branch point a marker
    let bsvg = std::fs::read_to_string(d.join("t/continue_l_vs_c.svg")).unwrap();
    assert!(bsvg.contains(">cont2 branch 1</text>") && bsvg.contains(">cont2 branch points</text>"), "{bsvg}");
    assert_eq!(bsvg.matches("<polyline").count(), 2, "branch 0 (one stable piece) and branch 1: {bsvg}");

    // The critical values, from outcomes set by hand (the tiny runs here all end at t_max):
    // up: 0.2 steady (l = 3), 0.3 unbounded; down, c = 0: 0.3 stretched (14), 0.2 compact
    // (3.1 < 1.1 x 3); down, c = 1e-4: 0.3 and 0.2 stretched (14, 10).
    for (case, outcome, l) in [
        ("up/ca=0.2,c=0", "steady", 3.0),
        ("up/ca=0.3,c=0", "unbounded", 40.0),
        ("down/ca=0.3,c=0", "steady", 14.0),
        ("down/ca=0.2,c=0", "steady", 3.1),
        ("up/ca=0.2,c=1e-4", "steady", 3.0),
        ("up/ca=0.3,c=1e-4", "unbounded", 40.0),
        ("down/ca=0.3,c=1e-4", "steady", 14.0),
        ("down/ca=0.2,c=1e-4", "steady", 10.0),
    ] {
        let p = out.join(case).join("manifest.json");
        let mut m = json(&p);
        m["outcome"] = outcome.into();
        m["last"]["l"] = l.into();
        std::fs::write(&p, m.to_string()).unwrap();
    }
    let r = lamina(&["collect", o, "--out", d.join("t2/table.csv").to_str().unwrap()], &d);
    assert!(r.status.success(), "{}", text(&r));
    let phase = std::fs::read_to_string(d.join("t2/phase.csv")).unwrap();
    assert_eq!(phase, "c,ca_c_below,ca_c,ca_s_below,ca_s\n0,0.2,0.3,0.2,0.3\n0.0001,0.2,0.3,,0.2\n");
    let psvg = std::fs::read_to_string(d.join("t2/phase_ca_c.svg")).unwrap();
    assert_eq!(psvg.matches("<polyline").count(), 2, "{psvg}");
    let lsvg = std::fs::read_to_string(d.join("t2/l_vs_ca.svg")).unwrap();
    // steady points: up 0.2 (x2), down 0.3 and 0.2 (x2): the up curves have one point each
    assert_eq!(lsvg.matches("<polyline").count(), 2, "{lsvg}");

    // plain run folders only: the differing keys are the columns
    let pd = d.join("plain2");
    for kb in ["0", "0.001"] {
        let r = lamina(
            &[
                "run",
                &s,
                "--out",
                pd.join(format!("kb{kb}")).to_str().unwrap(),
                "--set",
                &format!("kb={kb}"),
                "--set",
                "stop.t_max=0.1",
            ],
            &d,
        );
        assert!(r.status.success(), "{}", text(&r));
    }
    let r = lamina(&["collect", pd.to_str().unwrap(), "--no-plots"], &d);
    assert!(r.status.success(), "{}", text(&r));
    let t = std::fs::read_to_string(pd.join("table.csv")).unwrap();
    assert!(t.starts_with("folder,kb,branch,outcome,"), "{t}");
    assert!(t.contains("\nkb0,0,none,t_max,") && t.contains("\nkb0.001,0.001,none,t_max,"), "{t}");
    let r = lamina(&["collect", d.join("nothing").to_str().unwrap()], &d);
    assert_eq!(r.status.code(), Some(1));
    std::fs::remove_dir_all(&d).ok();
}

fn spawn(args: &[&str], cwd: &Path) -> Guard {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lamina"));
    c.args(args).current_dir(cwd);
    for v in ["SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN"] {
        c.env_remove(v);
    }
    Guard(Some(c.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap()))
}

/// Whether a process runs (a zombie does not).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => s.rsplit_once(')').map(|(_, r)| !r.trim_start().starts_with('Z')).unwrap_or(false),
        Err(_) => false,
    }
}

/// Waits (a hang detector, not a timing test) until `cond` holds.
fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = std::time::Instant::now();
    while !cond() {
        assert!(t0.elapsed().as_secs() < 120, "{what}: still not after 120 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// The PID written into a folder's lock file by the process that holds it.
fn holder(dir: &Path) -> Option<u32> {
    std::fs::read_to_string(dir.join(".lamina.lock")).ok()?.trim().parse().ok()
}

/// A long case (rk4 on the tiny disc): about a thousand steps per second here.
const LONG: &str = "kb = 0.0\n[sheet]\nresolution = 4\n[time]\nmethod = \"rk4\"\ndt = 2e-4\n[stop]\nt_max = 1000.0\nsteady_tol = 0.0\n[output]\nframes_every = 0.0\ncheckpoint_every = 0.05\n";

/// Issue 24, item 1: a second sweep into a running sweep's folder is refused; SIGTERM to the
/// sweep stops its cases (forwarded, waited for: none goes on) and leaves them resumable; the
/// rerun (here with a lower stop.t_max, which a sweep may change) ends every case with all
/// its rows, the last at t_max.
#[test]
fn a_stopped_sweep_stops_its_cases_and_a_second_sweep_is_refused() {
    let d = tmpdir("sigterm");
    std::fs::write(d.join("long.toml"), LONG).unwrap();
    let out = d.join("sw");
    let o = out.to_str().unwrap();
    let args = ["sweep", "long.toml", "--grid", "ca=0.2,0.25", "--out", o, "--jobs", "1", "--threads", "1"];
    let sweep = spawn(&args, &d);
    let case = out.join("ca=0.2");
    wait_until("the first case writes", || case.join("checkpoint.json").exists());
    let child = holder(&case).expect("the case's run holds its folder's lock");
    assert!(alive(child));
    // a second sweep into the same folder, whole or a shard of it: refused, nothing started
    for extra in [&[][..], &["--shard", "1/2"][..]] {
        let r = lamina(&[&args[..], extra].concat(), &d);
        assert_eq!(r.status.code(), Some(1), "{}", text(&r));
        assert!(text(&r).contains(&format!("(PID {})", sweep.id())), "{}", text(&r));
        assert!(text(&r).contains("lamina sweep"), "{}", text(&r));
    }
    assert!(!out.join("ca=0.25").exists());
    let st = Command::new("kill").args(["-TERM", &sweep.id().to_string()]).status().unwrap();
    assert!(st.success());
    let r = sweep.take().wait_with_output().unwrap();
    assert_eq!(r.status.code(), Some(143), "{}", text(&r));
    assert!(text(&r).contains("run the same command again"), "{}", text(&r));
    assert!(!alive(child), "the case's run outlived the sweep");
    let m = json(&case.join("manifest.json"));
    assert_eq!(m["status"].as_str(), Some("interrupted"), "{m}");
    assert!(!out.join("ca=0.25").exists(), "no case starts after the signal");
    // rerun: the stopped case resumes, the other starts
    let ck = json(&case.join("checkpoint.json"));
    let t_max = (ck["t"].as_f64().unwrap() / 0.05).ceil() * 0.05 + 0.05;
    let set = format!("stop.t_max={t_max}");
    let r = lamina(&[&args[..], &["--set", &set]].concat(), &d);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("start ca=0.2 (resuming from its checkpoint)"), "{}", text(&r));
    for c in ["ca=0.2", "ca=0.25"] {
        let m = json(&out.join(c).join("manifest.json"));
        assert_eq!((m["status"].as_str(), m["outcome"].as_str()), (Some("finished"), Some("t_max")), "{c}");
        let csv = std::fs::read_to_string(out.join(c).join("observables.csv")).unwrap();
        let ts: Vec<f64> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
        for (k, t) in ts.iter().enumerate() {
            assert!((t - k as f64 * 0.05).abs() < 1e-9, "{c}: row {k} at t = {t}");
        }
        assert!((ts.last().unwrap() - t_max).abs() < 1e-9 && ts.last() == m["t"].as_f64().as_ref(), "{c}: {ts:?}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24, item 1: a sweep killed with SIGKILL takes its cases with it (they get SIGTERM,
/// write a checkpoint and stop), so a rerun never meets a case still being written.
#[test]
fn the_cases_of_a_killed_sweep_stop() {
    let d = tmpdir("kill9");
    std::fs::write(d.join("long.toml"), LONG).unwrap();
    let out = d.join("sw");
    let args = ["sweep", "long.toml", "--grid", "ca=0.2", "--out", out.to_str().unwrap(), "--threads", "1"];
    let sweep = spawn(&args, &d);
    let case = out.join("ca=0.2");
    wait_until("the case writes", || case.join("checkpoint.json").exists());
    let child = holder(&case).expect("the case's run holds its folder's lock");
    drop(sweep); // SIGKILL, and reaped
    let t0 = std::time::Instant::now();
    while alive(child) && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if alive(child) {
        let _ = Command::new("kill").args(["-KILL", &child.to_string()]).status();
        panic!("the case's run (PID {child}) outlived the killed sweep");
    }
    assert_eq!(json(&case.join("manifest.json"))["status"].as_str(), Some("interrupted"));
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24, item 18: the README's hysteresis protocol with a top value whose case runs away
/// (ends `unbounded` beyond stop.max_stretch, as the neo-Hookean disc does past Ca_c): the
/// down-sweep starts from that case's last state within the bound (`bounded.json`) and both
/// chains run to the end. (stop.max_stretch = 2 on the tiny disc: the top cases run away in
/// about two time units.)
#[test]
fn hysteresis_runs_both_chains_when_the_top_case_runs_away() {
    let d = tmpdir("hyst-unbounded");
    let s = scene(&d);
    let out = d.join("sw");
    let o = out.to_str().unwrap();
    let args = [
        "sweep",
        &s,
        "--set",
        "stop.max_stretch=2",
        "--set",
        "stop.t_max=5",
        "--grid",
        "ca=0.26:0.36:0.1",
        "--grid",
        "c=0,2e-5",
        "--hysteresis",
        "ca",
        "--out",
        o,
        "--threads",
        "1",
    ];
    let r = lamina(&args, &d);
    assert!(r.status.success(), "{}", text(&r));
    for c in ["0", "2e-5"] {
        let up = out.join(format!("up/ca=0.36,c={c}"));
        let top = json(&up.join("manifest.json"));
        assert_eq!(top["outcome"].as_str(), Some("unbounded"), "{top}");
        let bound = 2.0 * top["l_rest"].as_f64().unwrap();
        assert!(top["last"]["l"].as_f64().unwrap() > bound);
        // bounded.json: the last row within the bound
        let b = lamina::io::folder::read_checkpoint(&up.join("bounded.json")).unwrap();
        let rows = lamina::io::folder::read_observables(&up.join("observables.csv")).unwrap();
        let within = rows.iter().rev().find(|o| o.l <= bound).unwrap();
        assert_eq!(b.t, within.t);
        for (case, from) in [
            (format!("down/ca=0.36,c={c}"), up.join("bounded.json")),
            (format!("down/ca=0.26,c={c}"), out.join(format!("down/ca=0.36,c={c}/bounded.json"))),
        ] {
            let m = json(&out.join(&case).join("manifest.json"));
            assert_eq!(m["status"].as_str(), Some("finished"), "{case}: {m}");
            let from = std::path::absolute(from).unwrap();
            assert_eq!(m["scene"]["init"]["from"].as_str(), Some(from.to_str().unwrap()), "{case}");
        }
        // the lower down case retracts: it ends at t_max within the bound
        let low = json(&out.join(format!("down/ca=0.26,c={c}/manifest.json")));
        assert_eq!(low["outcome"].as_str(), Some("t_max"), "{low}");
        let first =
            lamina::io::folder::read_observables(&out.join(format!("down/ca=0.36,c={c}/observables.csv"))).unwrap();
        assert_eq!(first[0].l, within.l, "the down-sweep's top case starts at that state");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// Issue 24, item 19: a finished sweep is extended in place: a raised stop.t_max continues
/// the cases that ended at t_max, and a new grid value adds its cases, leaving the finished
/// ones alone. A change of physics, or a value that changes a recorded hysteresis case's
/// start, is refused.
#[test]
fn a_finished_sweep_extends_by_t_max_and_new_values() {
    let d = tmpdir("extend");
    let s = scene(&d);
    let out = d.join("sw");
    let o = out.to_str().unwrap();
    let base = ["sweep", &s, "--out", o, "--threads", "1", "--set", "stop.steady_tol=0"];
    let r = lamina(&[&base[..], &["--grid", "ca=0.2", "--set", "stop.t_max=0.5"]].concat(), &d);
    assert!(r.status.success(), "{}", text(&r));
    let r = lamina(&[&base[..], &["--grid", "ca=0.2,0.25", "--set", "stop.t_max=1.0"]].concat(), &d);
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("start ca=0.2 (resuming from its checkpoint)"), "{}", text(&r));
    for c in ["ca=0.2", "ca=0.25"] {
        let m = json(&out.join(c).join("manifest.json"));
        assert_eq!((m["outcome"].as_str(), m["t"].as_f64()), (Some("t_max"), Some(1.0)), "{c}");
        let rows = lamina::io::folder::read_observables(&out.join(c).join("observables.csv")).unwrap();
        assert_eq!(rows.len(), 21, "{c}");
        assert_eq!(rows.last().unwrap().t, 1.0);
    }
    assert_eq!(json(&out.join("sweep.json"))["grid"][0]["values"], serde_json::json!(["0.2", "0.25"]));
    // nothing left to do
    let before = std::fs::read_to_string(out.join("ca=0.2/manifest.json")).unwrap();
    let r = lamina(&[&base[..], &["--grid", "ca=0.2,0.25", "--set", "stop.t_max=1.0"]].concat(), &d);
    assert!(r.status.success() && text(&r).contains("2 t_max (finished before)"), "{}", text(&r));
    assert_eq!(before, std::fs::read_to_string(out.join("ca=0.2/manifest.json")).unwrap());
    // physics: refused, naming it
    let r =
        lamina(&[&base[..], &["--grid", "ca=0.2,0.25", "--set", "stop.t_max=1.0", "--set", "kb=1e-3"]].concat(), &d);
    assert!(r.status.code() == Some(1) && text(&r).contains("--set differs"), "{}", text(&r));
    // hysteresis: a raised t_max would change the state a down case started from
    let h = d.join("h");
    let ho = h.to_str().unwrap();
    let hargs = ["sweep", &s, "--grid", "ca=0.2,0.25", "--hysteresis", "ca", "--out", ho, "--threads", "1"];
    let r = lamina(&[&hargs[..], &["--set", "stop.t_max=0.3"]].concat(), &d);
    assert!(r.status.success(), "{}", text(&r));
    let r = lamina(&[&hargs[..], &["--set", "stop.t_max=0.4"]].concat(), &d);
    assert!(r.status.code() == Some(1) && text(&r).contains("changes the final state that"), "{}", text(&r));
    // a value above the top changes the down-sweep's top case's start
    let r = lamina(
        &["sweep", &s, "--grid", "ca=0.2,0.25,0.3", "--hysteresis", "ca", "--out", ho, "--set", "stop.t_max=0.3"],
        &d,
    );
    assert!(r.status.code() == Some(1) && text(&r).contains("would start from"), "{}", text(&r));
    // one below the bottom does not
    let r = lamina(
        &[
            "sweep",
            &s,
            "--grid",
            "ca=0.15,0.2,0.25",
            "--hysteresis",
            "ca",
            "--out",
            ho,
            "--set",
            "stop.t_max=0.3",
            "--threads",
            "1",
        ],
        &d,
    );
    assert!(r.status.success(), "{}", text(&r));
    assert!(text(&r).contains("4 t_max (finished before)"), "{}", text(&r));
    std::fs::remove_dir_all(&d).ok();
}

/// The sweep's `--fmm-cache` reaches its cases (it was silently dropped: each case resolved its
/// own default), and each case's `sweep.log` starts with the command line that ran it.
#[test]
fn the_operator_cache_is_passed_to_the_cases() {
    let d = tmpdir("fmmcache");
    let s = scene(&d);
    let out = d.join("sw");
    let cache = d.join("my-cache");
    let r = lamina(
        &["--fmm-cache", cache.to_str().unwrap(), "sweep", &s, "--grid", "ca=0.2", "--out", out.to_str().unwrap()],
        &d,
    );
    assert!(r.status.success(), "{}", text(&r));
    let log = std::fs::read_to_string(out.join("ca=0.2/sweep.log")).unwrap();
    let first = log.lines().next().unwrap_or("");
    assert!(first.starts_with("# ") && first.contains(" run "), "{log}");
    assert!(first.contains(&format!("--fmm-cache {}", cache.display())), "{log}");
    // and `off` stays off
    let out2 = d.join("sw-off");
    let r = lamina(&["sweep", &s, "--grid", "ca=0.2", "--out", out2.to_str().unwrap(), "--fmm-cache", "off"], &d);
    assert!(r.status.success(), "{}", text(&r));
    let log = std::fs::read_to_string(out2.join("ca=0.2/sweep.log")).unwrap();
    assert!(log.lines().next().unwrap_or("").contains("--fmm-cache off"), "{log}");
    std::fs::remove_dir_all(&d).ok();
}

/// A hysteresis top case that ended in a stretched steady state (a Yeoh sheet past its critical
/// point) is what the protocol asks for: no warning, a note naming it. Only a compact steady
/// top (its extent below `STRETCHED_EXTENT` rest extents) is warned about. (The warning came for
/// every `steady` top, so the README's own `c = 2e-5` example warned wrongly.)
#[test]
fn a_stretched_steady_top_case_is_not_warned_about() {
    let d = tmpdir("hyst-top");
    let s = scene(&d);
    let out = d.join("sw");
    let o = out.to_str().unwrap();
    let args = [
        "sweep",
        &s,
        "--grid",
        "ca=0.2:0.3:0.1",
        "--grid",
        "c=0,1e-4",
        "--hysteresis",
        "ca",
        "--out",
        o,
        "--threads",
        "1",
    ];
    let r = lamina(&[&args[..], &["--branch", "up"]].concat(), &d);
    assert!(r.status.success(), "{}", text(&r));
    // make up/ca=0.3,c=0 (a short run to t_max) read as a stretched steady state (5 l_rest)
    let mp = out.join("up/ca=0.3,c=0/manifest.json");
    let mut m = json(&mp);
    m["outcome"] = "steady".into();
    let l_rest = m["l_rest"].as_f64().unwrap();
    m["last"]["l"] = (5.0 * l_rest).into();
    std::fs::write(&mp, m.to_string()).unwrap();
    let r = lamina(&[&args[..], &["--branch", "down"]].concat(), &d);
    assert!(r.status.success(), "{}", text(&r));
    let msg = text(&r);
    assert!(!msg.contains("warning: the down-sweep's top case down/ca=0.3,c=0 "), "{msg}");
    assert!(msg.contains("top case down/ca=0.3,c=0 starts from up/ca=0.3,c=0, a stretched steady state"), "{msg}");
    assert!(msg.contains("warning: the down-sweep's top case down/ca=0.3,c=1e-4 "), "{msg}");
    std::fs::remove_dir_all(&d).ok();
}
