//! Every manifest carries its provenance (`lamina::provenance`): version, commit, command line,
//! host, threads, start and end; `lamina --version` names the commit and the SIMD level.

use std::path::{Path, PathBuf};
use std::process::Command;

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-prov-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn lamina(args: &[&str], cwd: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_lamina")).args(args).current_dir(cwd).output().unwrap();
    assert!(o.status.success(), "lamina {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// The commit of this checkout (what build.rs must have built in), or None outside one.
fn head() -> Option<String> {
    let o = Command::new("git").args(["-C", env!("CARGO_MANIFEST_DIR"), "rev-parse", "HEAD"]).output().ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn check(m: &serde_json::Value, what: &str, args: &[&str], threads: u64) {
    let p = &m["provenance"];
    assert_eq!(p["lamina_version"], env!("CARGO_PKG_VERSION"), "{what}: {m}");
    let commit = p["git_commit"].as_str().unwrap();
    let hex = commit.trim_end_matches("-dirty");
    assert!(commit == "unknown" || (hex.len() == 40 && hex.chars().all(|c| c.is_ascii_hexdigit())), "{what}: {commit}");
    // a checkout builds in its HEAD (the test runs on the binary built from it)
    if let Some(h) = head() {
        assert_eq!(hex, h, "{what}: the manifest's commit is this checkout's HEAD");
    }
    let cl: Vec<&str> = p["command_line"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(&cl[1..], args, "{what}: the full command line");
    assert!(p["host"]["cores"].as_u64().unwrap() >= 1, "{what}");
    assert!(["avx512", "avx2", "baseline"].contains(&p["host"]["simd"].as_str().unwrap()), "{what}");
    assert!(!p["host"]["cpu"].as_str().unwrap().is_empty(), "{what}");
    assert_eq!(p["threads"].as_u64(), Some(threads), "{what}");
    let (s, e) = (p["started_utc"].as_str().unwrap(), p["ended_utc"].as_str().unwrap());
    assert!(s.len() == 20 && s.ends_with('Z') && s <= e, "{what}: {s} .. {e}");
}

const TINY: &str = "kb = 0.0\nca = 0.1\n[sheet]\nresolution = 3\n[stop]\nt_max = 0.3\n[output]\nframes_every = 0.0\n";

#[test]
fn run_steady_continue_and_sweep_manifests_carry_provenance() {
    let d = tmpdir("all");
    std::fs::write(d.join("s.toml"), TINY).unwrap();
    let run = ["run", "s.toml", "--out", "r", "-q", "--threads", "1"];
    lamina(&run, &d);
    check(&json(&d.join("r/manifest.json")), "run", &run, 1);
    let steady = ["steady", "s.toml", "--out", "st", "-q", "--threads", "1"];
    lamina(&steady, &d);
    check(&json(&d.join("st/manifest.json")), "steady", &steady, 1);
    let cont = [
        "continue",
        "s.toml",
        "--param",
        "ca",
        "--from",
        "0.1",
        "--to",
        "0.11",
        "--ds",
        "0.01",
        "--eigs",
        "0",
        "--out",
        "c",
        "-q",
        "--threads",
        "1",
    ];
    lamina(&cont, &d);
    check(&json(&d.join("c/manifest.json")), "continue", &cont, 1);
    let sweep = ["sweep", "s.toml", "--grid", "ca=0.1,0.12", "--out", "sw", "--jobs", "1", "--threads", "1", "-q"];
    lamina(&sweep, &d);
    check(&json(&d.join("sw/sweep.json")), "sweep", &sweep, 1);
    // each case is a run whose manifest names its own command line (the sweep's child)
    let case = json(&d.join("sw/ca=0.1/manifest.json"));
    let cl = case["provenance"]["command_line"].as_array().unwrap();
    assert!(cl.iter().any(|v| v == "run") && cl.iter().any(|v| v == "--threads"), "{case}");
    // the written scene and the frames name the build
    let scene = std::fs::read_to_string(d.join("r/scene.toml")).unwrap();
    assert!(scene.contains(&format!("# written by lamina {}", env!("CARGO_PKG_VERSION"))), "{scene}");
    let frame = std::fs::read(d.join("r/frames/frame_00000.vtp")).unwrap();
    assert!(String::from_utf8_lossy(&frame[..200]).contains("<!-- written by lamina "));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn version_names_commit_and_simd() {
    let o = Command::new(env!("CARGO_BIN_EXE_lamina")).arg("--version").output().unwrap();
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && t.starts_with(&format!("lamina {} (commit ", env!("CARGO_PKG_VERSION"))), "{t}");
    assert!(t.contains("direct-sum SIMD "), "{t}");
    if let Some(h) = head() {
        assert!(t.contains(&h), "{t}");
    }
}
