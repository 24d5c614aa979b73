//! `lamina steady` and `lamina continue` at the command line: one stability verdict for both,
//! options refused up front, signals, `continue --resume`, the follow-up command a run suggests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn lamina() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lamina"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-sc-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Run to the end or `secs`, then kill: a command that hangs fails its test instead of hanging it.
fn output_within(cmd: &mut Command, secs: u64) -> Output {
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!("still running after {secs} s: {}", text(&o));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Rows of a CSV file so far (0 while it does not exist).
fn rows(p: &Path) -> usize {
    std::fs::read_to_string(p).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0)
}

fn sigterm(pid: u32) {
    assert!(Command::new("kill").args(["-TERM", &pid.to_string()]).status().unwrap().success());
}

/// The default disc's steady state has the mesh-made material-rotation mode at a small positive
/// eigenvalue. `steady` counted it as unstable ("stable": false, "unstable": 1) where
/// `continue` said `unstable 0`: both now use `eigs::Verdict`, which reports it apart.
#[test]
fn steady_and_continue_give_one_stability_verdict_with_the_rotation_mode_apart() {
    let base = tmp("verdict");
    let st = base.join("steady");
    let o = lamina()
        .args(["steady", "--eigs", "4", "--threads", "1", "--set", "sheet.resolution=6", "--out"])
        .arg(&st)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let m = json(&st.join("manifest.json"));
    let v = &m["stability"];
    let rot = &v["rotation_mode"];
    // the case of the report: the rotation mode is the rightmost eigenvalue, and positive
    assert!(rot["re"].as_f64().unwrap() > 0.0 && rot["overlap"].as_f64().unwrap() > 0.9, "{v}");
    assert_eq!(rot["index"], 0, "{v}");
    assert_eq!(v["stable"], true, "{v}");
    assert_eq!(v["unstable"], 0, "{v}");
    assert_eq!(m["eigenvalues"]["stable"], true, "{m}");
    assert_eq!(m["unstable"], 0, "{m}");
    // printed, with the rotation mode apart
    let out = String::from_utf8_lossy(&o.stdout);
    // (the count now says it is certain, and how it was obtained)
    assert!(out.contains("outcome: steady, stable"), "{out}");
    assert!(out.contains("of Newton): stable [certain: all ") && out.contains("; material-rotation mode +"), "{out}");
    assert_eq!(v["verdict"], "stable", "{v}");
    assert_eq!(v["certain"], true, "{v}");

    // the same state as the first point of a continuation
    let co = base.join("cont");
    let o = lamina()
        .args(["continue", "--param", "ca", "--from", "0.2", "--to", "0.21", "--max-points", "2", "--eigs", "4"])
        .args(["--threads", "1", "--set", "sheet.resolution=6", "--out"])
        .arg(&co)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let csv = std::fs::read_to_string(co.join("branch.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    assert_eq!(row[col("unstable")], v["unstable"].to_string(), "{csv}");
    // the same state, and the same eigenvalues to the last bit: both solve the shift-invert
    // systems by the dense J_c's LU (steady used GMRES, 8e-12 apart)
    let eigs = std::fs::read_to_string(st.join("eigenvalues.csv")).unwrap();
    let last_obs = std::fs::read_to_string(st.join("observables.csv")).unwrap();
    let l_steady = last_obs.lines().last().unwrap().split(',').nth(3).unwrap().to_string();
    assert_eq!(row[col("l")], l_steady, "{csv}");
    for (k, line) in eigs.lines().skip(1).take(4).enumerate() {
        assert_eq!(row[col(&format!("eig{k}_re"))], line.split(',').nth(1).unwrap(), "eigenvalue {k}: {csv}\n{eigs}");
    }
    // the continuation's first point saw the same rotation mode
    let rot_c: f64 = row[col("eig0_rot")].parse().unwrap();
    assert!(rot_c > 0.9, "{csv}");
    // and printed its count as a number (it printed `unstable Some(0)`)
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("unstable 0 (rotation mode +") && !e.contains("Some("), "{e}");
    let _ = std::fs::remove_dir_all(&base);
}

/// `--ds inf --ds-max inf` made no progress after the first point (the step halved from
/// infinity forever); `--ds 1e300` failed with "non-finite value in forces". Every step size
/// is checked before anything is written.
#[test]
fn continue_refuses_step_sizes_that_are_not_finite_positive_and_ordered() {
    let out = tmp("ds");
    for (args, expect) in [
        (&["--ds", "inf", "--ds-max", "inf"][..], "--ds inf: must be a finite positive number"),
        (&["--ds", "1e300", "--ds-max", "1e300"][..], "--ds-max 1e300: longer than the whole branch"),
        (&["--ds", "0"][..], "--ds 0: must be a finite positive number"),
        (&["--ds=-0.01"][..], "--ds -0.01: must be a finite positive number"),
        (&["--ds-max", "NaN"][..], "--ds-max NaN: must be a finite positive number"),
        (&["--ds", "1e-9"][..], "--ds 1e-9: below the smallest step"),
        (&["--ds", "0.5", "--ds-max", "0.1"][..], "need ds <= ds_max"),
        (&["--ds", "1e300"][..], "--ds 1e300 --ds-max 0.3: need ds <= ds_max"),
    ] {
        let o = output_within(
            lamina()
                .args(["continue", "--param", "ca", "--from", "0.2", "--to", "0.3", "--eigs", "0", "--threads", "1"])
                .args(["--set", "sheet.resolution=4", "--out"])
                .arg(&out)
                .args(args),
            30,
        );
        assert!(!o.status.success(), "{args:?}: {}", text(&o));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(expect), "{args:?}: {e}");
        assert!(!e.contains("lamina continue:"), "{args:?}: the header was printed: {e}");
        assert!(!out.exists(), "{args:?}: the folder was written");
    }
}

/// Messages name the real problem, before any header: a parameter of another kernel, and a
/// range that leaves the parameter's domain (it ended with "corrector failed down to ds = ...").
#[test]
fn continue_refuses_parameters_outside_their_domain_up_front() {
    let out = tmp("domain");
    for (args, expect) in [
        (
            &["--param", "hydro.alpha", "--from", "1", "--to", "2"][..],
            "hydro.alpha is a parameter only of the brinkman kernel",
        ),
        (&["--param", "c", "--from", "0", "--to=-1e-4"][..], "c must be >= 0"),
        (&["--param", "ca", "--from", "0.1", "--to=-0.1"][..], "ca must be > 0"),
        (&["--param", "ca", "--from", "0", "--to", "0.1"][..], "ca must be > 0"),
        (&["--param", "kb", "--from", "0.001", "--to=-1"][..], "kb must be >= 0"),
        (&["--param", "nope", "--to", "1"][..], "not a continuation parameter"),
    ] {
        let o = output_within(
            lamina()
                .args(["continue", "--eigs", "0", "--threads", "1", "--set", "sheet.resolution=4", "--out"])
                .arg(&out)
                .args(args),
            30,
        );
        assert!(!o.status.success(), "{args:?}: {}", text(&o));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(expect), "{args:?}: {e}");
        assert!(!e.contains("lamina continue:") && !e.contains("invalid mesh"), "{args:?}: {e}");
        assert!(!out.exists(), "{args:?}: the folder was written");
    }
    // hydro.alpha with the Brinkman kernel is accepted (two points)
    let o = output_within(
        lamina()
            .args(["continue", "--param", "hydro.alpha", "--from", "1", "--to", "1.1", "--max-points", "2"])
            .args(["--eigs", "0", "--threads", "1", "--set", "sheet.resolution=4"])
            .args(["--set", "hydro.kernel=\"brinkman\"", "--set", "hydro.alpha=1", "--out"])
            .arg(&out),
        60,
    );
    assert!(o.status.success(), "{}", text(&o));
    // without eigenvalues the count is unknown: `unstable ?`, not `unstable None`
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("unstable ?") && !e.contains("None"), "{e}");
    let _ = std::fs::remove_dir_all(&out);
}

/// `--branches 3 --eigs 0` turned branch switching off without a word; `--fmm-cache` was taken
/// by `mesh` and `collect`, which use no FMM.
#[test]
fn options_that_would_do_nothing_are_refused() {
    let out = tmp("noop");
    let o = output_within(
        lamina()
            .args(["continue", "--param", "ca", "--from", "0.2", "--to", "0.3", "--eigs", "0", "--branches", "3"])
            .args(["--set", "sheet.resolution=4", "--out"])
            .arg(&out),
        30,
    );
    assert!(!o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--branches 3 with --eigs 0"), "{}", text(&o));
    assert!(!out.exists());

    let cache = tmp("noop-cache");
    let o = lamina().args(["mesh", "--resolution", "4", "--fmm-cache"]).arg(&cache).output().unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("`lamina mesh` uses no FMM"), "{}", text(&o));
    let o = lamina().arg("--fmm-cache").arg(&cache).args(["collect"]).arg(&out).output().unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("`lamina collect` uses no FMM"), "{}", text(&o));
    assert!(!cache.exists());
    // mesh without it still works
    let o = lamina().args(["mesh", "--resolution", "4"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
}

/// The command a run suggests for a steady state from an invariant start works as printed (it
/// failed for want of `--out`): steady has run's default output folder rule.
#[test]
fn the_steady_command_a_run_suggests_works_as_printed() {
    let cwd = tmp("suggest");
    std::fs::create_dir_all(&cwd).unwrap();
    let o = lamina()
        .current_dir(&cwd)
        .args(["run", "-q", "--threads", "1", "--set", "sheet.resolution=4", "--out", "r"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    let start = s.find("lamina steady").unwrap_or_else(|| panic!("no suggestion: {s}"));
    let end = start + s[start..].find("--eigs 4").unwrap() + "--eigs 4".len();
    let cmd = &s[start..end];
    let bin = Path::new(env!("CARGO_BIN_EXE_lamina")).parent().unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let o = Command::new("sh").current_dir(&cwd).env("PATH", path).args(["-c", cmd]).output().unwrap();
    assert!(o.status.success(), "`{cmd}`: {}", text(&o));
    // its folder under runs/, with the verdict
    let runs: Vec<PathBuf> = std::fs::read_dir(cwd.join("runs")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    assert!(runs[0].file_name().unwrap().to_string_lossy().starts_with("scene-steady-"), "{runs:?}");
    let m = json(&runs[0].join("manifest.json"));
    assert_eq!(m["status"], "finished", "{m}");
    assert_eq!(m["outcome"], "steady", "{m}");
    assert!(m["stability"]["stable"].is_boolean(), "{m}");
    let _ = std::fs::remove_dir_all(&cwd);
}

/// SIGTERM to `lamina steady` exited 143 with no manifest, and advised a `--resume` that does
/// not exist. Now: the manifest says `interrupted`, the last iterate is in the checkpoint, and
/// the advice is a command that works.
#[test]
fn a_terminated_steady_solve_says_interrupted_and_keeps_its_iterate() {
    let out = tmp("steady-term");
    // tiny pseudo-time steps: thousands of Newton steps, stopped by the signal
    let child = lamina()
        .args(["steady", "--threads", "1", "--dt0", "1e-4", "--max-iter", "100000", "--set", "sheet.resolution=8"])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let csv = out.join("newton.csv");
    let t0 = Instant::now();
    while rows(&csv) < 3 && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(Duration::from_millis(20));
    }
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["status"], "running", "{m}");
    sigterm(child.id());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(128 + 15), "{}", text(&o));
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["status"], "interrupted", "{m}");
    assert_eq!(m["outcome"], "no_steady", "{m}");
    assert!(m["message"].as_str().unwrap().contains("interrupted by signal 15"), "{m}");
    let steps = m["newton_steps"].as_u64().unwrap() as usize;
    assert!(steps >= 2 && rows(&csv) == steps + 1, "{steps} steps, newton.csv {}", rows(&csv));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("--resume"), "{e}");
    assert!(e.contains("init.from="), "{e}");
    // the folder is unfinished, so init.from takes it only when told to (issue 24 item 10)
    assert!(e.contains("init.allow_unfinished=true"), "{e}");
    // the checkpoint holds the last iterate, and init.from starts from it
    let ck = lamina::io::folder::read_checkpoint(&out).unwrap();
    lamina::io::folder::validate_checkpoint(&ck, &out.join("checkpoint.json"), ck.x.len()).unwrap();
    // steady into its own folder again: the refusal names what works, not a --resume it lacks
    let o = lamina().args(["steady", "--set", "sheet.resolution=8", "--out"]).arg(&out).output().unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("not empty") && e.contains("--force") && !e.contains("--resume"), "{e}");
    let _ = std::fs::remove_dir_all(&out);
}

const CONT: &[&str] = &[
    "continue",
    "--param",
    "ca",
    "--from",
    "0.1",
    "--to",
    "0.2",
    "--ds",
    "0.01",
    "--ds-max",
    "0.01",
    "--eigs",
    "0",
    "-q",
    "--threads",
    "1",
    "--set",
    "sheet.resolution=6",
];

/// SIGTERM to a continuation after a few points, then `--resume`: it goes on from the last
/// accepted point to the end, and `branch.csv` is the uninterrupted one's, row for row (no
/// point twice, none missing). A resume with other options, or of a finished continuation, is
/// refused.
#[test]
fn a_terminated_continuation_resumes_to_the_same_branch() {
    let base = tmp("resume");
    let (reference, out) = (base.join("ref"), base.join("cont"));
    let o = lamina().args(CONT).arg("--out").arg(&reference).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let n_ref = rows(&reference.join("branch.csv"));
    assert!(n_ref >= 10, "{n_ref} points");

    let child =
        lamina().args(CONT).arg("--out").arg(&out).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let csv = out.join("branch.csv");
    let t0 = Instant::now();
    while rows(&csv) < 3 && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(Duration::from_millis(10));
    }
    sigterm(child.id());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(128 + 15), "{}", text(&o));
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["status"], "interrupted", "{m}");
    let n_int = m["points"].as_u64().unwrap() as usize;
    assert!(n_int >= 3 && n_int < n_ref, "interrupted after {n_int} of {n_ref} points: make it longer");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--resume"), "{e}");

    // other options: refused, nothing changed
    let o = lamina().args(CONT).args(["--max-points", "50", "--resume", "--out"]).arg(&out).output().unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--max-points 50 (was 200)"), "{}", text(&o));
    assert_eq!(rows(&csv), n_int);

    let o = lamina().args(CONT).args(["--resume", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        std::fs::read_to_string(reference.join("branch.csv")).unwrap(),
        "the resumed branch differs from the uninterrupted one"
    );
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["status"], "finished", "{m}");
    assert_eq!(m["points"].as_u64().unwrap() as usize, n_ref, "{m}");
    assert_eq!(m["message"], json(&reference.join("manifest.json"))["message"], "{m}");
    let pvd = std::fs::read_to_string(out.join("sheet.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), n_ref, "{pvd}");

    // finished: nothing to resume
    let o = lamina().args(CONT).args(["--resume", "--out"]).arg(&out).output().unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nothing to resume"), "{}", text(&o));

    // kill -9 (no chance to clean up; a row may be written after the last saved state): the
    // resume drops what the state does not cover and gives the same branch
    let killed = base.join("killed");
    let mut child =
        lamina().args(CONT).arg("--out").arg(&killed).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let csv = killed.join("branch.csv");
    let t0 = Instant::now();
    while rows(&csv) < 4 && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    assert!(!child.wait().unwrap().success(), "finished before the kill: make it longer");
    assert_eq!(json(&killed.join("manifest.json"))["status"], "running");
    let o = lamina().args(CONT).args(["--resume", "--out"]).arg(&killed).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        std::fs::read_to_string(reference.join("branch.csv")).unwrap(),
        "the branch resumed after kill -9 differs from the uninterrupted one"
    );
    let _ = std::fs::remove_dir_all(&base);
}

/// A warning printed while `lamina run`'s progress bar is drawn lands on its own line, not after
/// the bar's text (the bar is drawn only on a terminal: run under `script`, where available).
#[test]
fn a_warning_does_not_land_on_the_progress_bar_line() {
    if Command::new("script").arg("--version").output().is_err() {
        eprintln!("skipped: no `script` to run under a terminal");
        return;
    }
    let out = tmp("bar");
    let cmd =
        format!("{} run --threads 1 --set sheet.resolution=4 --out {}", env!("CARGO_BIN_EXE_lamina"), out.display());
    let o = Command::new("script").args(["-qec", &cmd, "/dev/null"]).output().unwrap();
    let s = String::from_utf8_lossy(&o.stdout).to_string();
    // the default disc from rest: a start in the invariant subspaces, warned about at the end
    let at = s.find("warning: steady state from a start").unwrap_or_else(|| panic!("no warning: {s:?}"));
    let before = &s[..at];
    let line_start = before.rfind(['\n', '\r']).map_or(0, |i| i + 1);
    let on_line = before[line_start..].replace("\x1b[2K", "");
    assert!(on_line.trim().is_empty(), "the warning follows {on_line:?} on its line");
    assert!(before.contains("resid"), "no progress bar was drawn before the warning: {s:?}");
    let _ = std::fs::remove_dir_all(&out);
}

/// One writer per folder for the solver commands too (issue 24 item 1): while a `lamina steady`
/// writes its folder, a second `steady --force`, a `continue --resume` and a `run --force` into
/// it are refused, naming the holder's PID, and change nothing.
#[test]
fn a_second_writer_is_refused_while_steady_writes_its_folder() {
    let out = tmp("steady-lock");
    let mut child = lamina()
        .args([
            "steady",
            "--threads",
            "1",
            "--dt0",
            "1e-4",
            "--max-iter",
            "100000",
            "--set",
            "sheet.resolution=8",
            "-q",
        ])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let csv = out.join("newton.csv");
    let t0 = Instant::now();
    while rows(&csv) < 2 && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(rows(&csv) >= 2, "the steady solve did not start");
    let pid = child.id().to_string();
    let before = std::fs::read_to_string(out.join("scene.toml")).unwrap();
    let tries: [&[&str]; 3] = [
        &["steady", "--force", "--set", "sheet.resolution=8", "-q"],
        &["continue", "--param", "ca", "--to", "0.3", "--resume", "-q"],
        &["run", "--force", "--set", "sheet.resolution=8", "-q"],
    ];
    for args in tries {
        let o = output_within(lamina().args(args).arg("--out").arg(&out), 60);
        let t = text(&o);
        assert!(!o.status.success(), "{args:?}: {t}");
        assert!(t.contains("another process") && t.contains(&pid), "{args:?} should name PID {pid}: {t}");
    }
    // the running solve's files are untouched
    assert!(out.join("newton.csv").exists());
    assert_eq!(std::fs::read_to_string(out.join("scene.toml")).unwrap(), before);
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&out);
}

/// `lamina steady` gives every steady state a verdict by default (`--eigs 0` turns it off, and
/// then says the stability is unknown), the element quality beside it, and with `--modes N` the
/// eigenvectors as point data of the final frame.
#[test]
fn steady_gives_a_verdict_by_default_and_writes_modes() {
    let base = tmp("modes");
    let st = base.join("m");
    let o = lamina()
        .args(["steady", "--modes", "2", "--threads", "1", "--set", "sheet.resolution=4"])
        // text frames, so that the growth rate can be read back below
        .args(["--set", "output.vtk_format=ascii", "-q", "--out"])
        .arg(&st)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("outcome: steady, stable") || out.contains("outcome: steady, unstable"), "{out}");
    assert!(out.contains("elements: min angle"), "{out}");
    let m = json(&st.join("manifest.json"));
    assert!(m["element_quality"]["min_angle_deg"].as_f64().unwrap() > 0.0, "{m}");
    assert_eq!(m["element_quality"]["folded_edges"], 0, "{m}");
    assert!(m["eigenvalues_wall_time_s"].as_f64().is_some() && m["newton_wall_time_s"].as_f64().is_some(), "{m}");
    assert_eq!(m["eigenvalues"]["certainty"]["kind"], "certain", "{m}");
    // the final frame (frame 1) carries the two modes and their growth rates
    let vtp = std::fs::read_to_string(st.join("frames/frame_00001.vtp")).unwrap();
    for name in ["mode_0", "mode_1", "mode_0_growth_rate", "mode_1_growth_rate"] {
        assert!(vtp.contains(&format!("Name=\"{name}\"")), "{name} missing");
    }
    let e0 = m["eigenvalues"]["values"][0]["re"].as_f64().unwrap();
    assert!(vtp.contains(&format!("{e0:e}")), "the growth rate {e0:e} is not written");
    // --eigs 0: no verdict, said so
    let st0 = base.join("e0");
    let o = lamina()
        .args(["steady", "--eigs", "0", "--threads", "1", "--set", "sheet.resolution=4", "-q", "--out"])
        .arg(&st0)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("outcome: steady, stability unknown") && out.contains("--eigs 0"), "{out}");
    assert!(!st0.join("eigenvalues.csv").exists());
    // --modes needs eigenvalues; a threshold must be negative
    for (args, expect) in [
        (&["--eigs", "0", "--modes", "1"][..], "--modes 1 with --eigs 0"),
        (&["--eig-threshold", "0.1"][..], "--eig-threshold 0.1: must be a negative number"),
    ] {
        let o = lamina().arg("steady").args(args).args(["--out"]).arg(base.join("refused")).output().unwrap();
        assert!(!o.status.success() && text(&o).contains(expect), "{args:?}: {}", text(&o));
    }
    let _ = std::fs::remove_dir_all(&base);
}

/// A located Hopf point's state is saved as `hopf_K.json` (`Folder::save_hopf_states`, which
/// `lamina continue` calls on its `BranchSet::hopf` and names in the manifest's `hopf_points`),
/// a checkpoint that a later run starts from by `init.from`. No sheet scene with a Hopf point is
/// known (validation/hopf), so the records here are made by hand.
#[test]
fn located_hopf_states_are_saved_for_init_from() {
    use lamina::run::steady::{prepare, Folder};
    use lamina::solve::continuation::{HopfRecord, State};
    let dir = tmp("hopf-states");
    let p = prepare(lamina::scene::Scene::builtin(&["sheet.resolution=4".to_string()]).unwrap()).unwrap();
    let folder = Folder::create(&dir, true).unwrap();
    // the rest disc stretched by 1.1 in the plane: a state no run starts from by itself
    let x: Vec<f64> = p.mesh.nodes.iter().flat_map(|q| [1.1 * q[0], 1.1 * q[1], q[2]]).collect();
    let rec = |located: bool, state: Option<State>| HopfRecord {
        param: 0.2,
        l: 0.0,
        branch: 0,
        point: 1,
        bracket: [0.1, 0.3],
        omega: 0.5,
        eigenvalue: [0.0, 0.5],
        lambda_a: [-0.1, 0.5],
        lambda_b: [0.1, 0.5],
        direction: 1,
        located,
        evaluations: 1,
        mobility_applications: 1,
        state,
    };
    let st = State { x, lam: 0.0, p: 0.2 };
    // located with a state; the secant estimate (no state); not located but with one (not saved)
    let hopf = [rec(true, Some(st.clone())), rec(false, None), rec(false, Some(st))];
    let names = folder.save_hopf_states(&p, &hopf).unwrap();
    assert_eq!(names, [Some("hopf_0.json".to_string()), None, None]);
    assert!(!dir.join("hopf_2.json").exists());
    drop(folder);
    let first_l = |out: &Path, from: Option<&Path>| -> (f64, String) {
        let mut cmd = lamina();
        cmd.args(["steady", "--eigs", "0", "--max-iter", "1", "--threads", "1", "--set", "sheet.resolution=4"]);
        if let Some(f) = from {
            cmd.arg("--set").arg(format!("init.from=\"{}\"", f.display()));
        }
        let o = cmd.arg("--out").arg(out).output().unwrap();
        let obs = std::fs::read_to_string(out.join("observables.csv")).unwrap();
        let row: Vec<String> = obs.lines().nth(1).unwrap().split(',').map(str::to_string).collect();
        (row[3].parse().unwrap(), text(&o))
    };
    let (l_rest, _) = first_l(&dir.join("rest"), None);
    let (l_hopf, t) = first_l(&dir.join("later"), Some(&dir.join("hopf_0.json")));
    assert!(t.contains("hopf_0.json: its final state"), "{t}");
    assert!((l_hopf - 1.1 * l_rest).abs() < 1e-12 * l_rest, "started at l = {l_hopf}, rest {l_rest}: {t}");
    let _ = std::fs::remove_dir_all(&dir);
}
