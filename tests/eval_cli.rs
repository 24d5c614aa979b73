//! `lamina eval` end to end: .npy in, .npy out, errors for bad input.

use std::path::Path;
use std::process::Command;

/// The binary, with the FMM's operator cache off (tests must not fill the user's cache folder).
fn lamina() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lamina"));
    c.env("LAMINA_FMM_CACHE", "off");
    c
}

fn write(dir: &Path, name: &str, v: &[[f64; 3]]) -> String {
    let p = dir.join(name);
    lamina::io::npy::write_vec3(&p, v).unwrap();
    p.display().to_string()
}

fn tmpdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-eval-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn npy_roundtrip_and_format_errors() {
    let d = tmpdir("npy");
    let v = vec![[1.0, -2.5, 3.0e-300], [f64::MAX, 0.0, -0.0]];
    let p = d.join("a.npy");
    lamina::io::npy::write_vec3(&p, &v).unwrap();
    assert_eq!(lamina::io::npy::read_vec3(&p).unwrap(), v);
    std::fs::write(d.join("junk.npy"), b"not numpy").unwrap();
    let e = lamina::io::npy::read_vec3(&d.join("junk.npy")).unwrap_err().to_string();
    assert!(e.contains("junk.npy") && e.contains("magic"), "{e}");
    // truncated data
    let mut bytes = std::fs::read(&p).unwrap();
    bytes.truncate(bytes.len() - 3);
    std::fs::write(d.join("short.npy"), bytes).unwrap();
    let e = lamina::io::npy::read_vec3(&d.join("short.npy")).unwrap_err().to_string();
    assert!(e.contains("data bytes"), "{e}");
}

/// A `.npy` file with the given header text (padded as NumPy does) and data bytes.
fn npy_with_header(path: &Path, header: &str, data: &[u8]) {
    let mut h = header.to_string();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    b.extend_from_slice(data);
    std::fs::write(path, b).unwrap();
}

/// The header is read as the Python dict it is (issue 24 item 11): a structured dtype whose
/// field is named `<f8` (or `shape`) is refused as structured, not taken for float64; key order,
/// quotes and trailing commas are free; unknown or repeated keys are refused.
#[test]
fn npy_header_is_parsed_as_a_dict() {
    let d = tmpdir("npyhdr");
    let data: Vec<u8> = (0..6).flat_map(|i| (i as f64 * 0.5).to_le_bytes()).collect();
    let want = vec![[0.0, 0.5, 1.0], [1.5, 2.0, 2.5]];
    let p = d.join("h.npy");
    for ok in [
        "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }",
        "{'shape': (2, 3), 'fortran_order': False, 'descr': '<f8'}",
        "{\"descr\": \"<f8\", \"fortran_order\": False, \"shape\": (2,3)}",
    ] {
        npy_with_header(&p, ok, &data);
        assert_eq!(lamina::io::npy::read_vec3(&p).unwrap_or_else(|e| panic!("{ok}: {e}")), want, "{ok}");
    }
    for (bad, needle) in [
        // one record field named '<f8' of dtype float64: 6 records of 8 bytes
        ("{'descr': [('<f8', '<f8')], 'fortran_order': False, 'shape': (2, 3), }", "structured dtype"),
        ("{'descr': [('shape', '<f8')], 'fortran_order': False, 'shape': (2, 3), }", "structured dtype"),
        ("{'descr': [('x', '<f8'), ('y', '<f8')], 'fortran_order': False, 'shape': (1, 3), }", "'x', 'y'"),
        ("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", "dtype '<f4'"),
        ("{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }", "Fortran"),
        ("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), 'extra': 1}", "unexpected key 'extra'"),
        ("{'descr': '<f8', 'descr': '<f8', 'fortran_order': False, 'shape': (2, 3)}", "twice"),
        ("{'descr': '<f8', 'fortran_order': False}", "no 'shape'"),
        ("{'descr': '<f8', 'fortran_order': False, 'shape': (2, -3)}", "malformed shape"),
        ("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3)", "malformed header"),
        ("{'descr': '<f8' 'fortran_order': False, 'shape': (2, 3)}", "malformed header"),
        ("['descr', '<f8']", "not a dict"),
    ] {
        npy_with_header(&p, bad, &data);
        let e = lamina::io::npy::read_vec3(&p).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains("h.npy") && e.contains(needle), "{bad}: expected '{needle}' in: {e}");
    }
    // and through the command line
    npy_with_header(&p, "{'descr': [('<f8', '<f8')], 'fortran_order': False, 'shape': (2, 3), }", &data);
    let ok = d.join("ok.npy");
    lamina::io::npy::write_vec3(&ok, &want).unwrap();
    let o = lamina()
        .args(["eval", "--kernel", "oseen", "--points"])
        .arg(&p)
        .arg("--forces")
        .arg(&ok)
        .arg("--out")
        .arg(d.join("v.npy"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("structured dtype"), "{err}");
    assert!(!d.join("v.npy").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn eval_matches_library_and_reports_bad_input() {
    let d = tmpdir("cli");
    let n = 64;
    let pts: Vec<[f64; 3]> =
        (0..n).map(|i| [(i as f64 * 0.37).sin(), (i as f64 * 0.11).cos(), 0.01 * i as f64]).collect();
    let frc: Vec<[f64; 3]> = (0..n).map(|i| [1.0, (i as f64).sin(), -0.5]).collect();
    let p = write(&d, "p.npy", &pts);
    let f = write(&d, "f.npy", &frc);
    let out = d.join("v.npy").display().to_string();
    let st = lamina()
        .args([
            "eval",
            "--kernel",
            "regularized",
            "--kappa",
            "40",
            "--points",
            &p,
            "--forces",
            &f,
            "--out",
            &out,
            "--threads",
            "2",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    let v = lamina::io::npy::read_vec3(Path::new(&out)).unwrap();
    let k = lamina_kernels::KernelSpec::Regularized { kappa: 40.0 };
    let src = lamina_kernels::SourcesBuf::from_aos(&pts, &frc);
    let mut expect = vec![[0.0; 3]; n];
    k.accumulate(&pts, src.view(), &mut expect, false);
    assert_eq!(v, expect, "CLI result differs from the serial library sum");

    // FMM backend with separate targets, against the direct sum
    let tg: Vec<[f64; 3]> = (0..20).map(|i| [0.1 * i as f64 - 1.0, 0.3, -0.2]).collect();
    let t = write(&d, "t.npy", &tg);
    let (vd, vf) = (d.join("vd.npy").display().to_string(), d.join("vf.npy").display().to_string());
    for (backend, o) in [("direct", &vd), ("fmm", &vf)] {
        let st = lamina()
            .args([
                "eval",
                "--kernel",
                "oseen",
                "--points",
                &p,
                "--forces",
                &f,
                "--targets",
                &t,
                "--out",
                o,
                "--backend",
                backend,
                "--tol",
                "1e-6",
            ])
            .status()
            .unwrap();
        assert!(st.success(), "{backend}");
    }
    let (a, b) =
        (lamina::io::npy::read_vec3(Path::new(&vd)).unwrap(), lamina::io::npy::read_vec3(Path::new(&vf)).unwrap());
    let num: f64 = a.iter().zip(&b).map(|(x, y)| (0..3).map(|i| (x[i] - y[i]).powi(2)).sum::<f64>()).sum();
    let den: f64 = a.iter().map(|x| x.iter().map(|v| v * v).sum::<f64>()).sum();
    assert!((num / den).sqrt() < 1e-6, "fmm vs direct at separate targets: {}", (num / den).sqrt());

    let fail = |args: &[&str], needle: &str| {
        let o = lamina().args(args).output().unwrap();
        assert!(!o.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: expected '{needle}' in: {err}");
    };
    fail(&["eval", "--kernel", "regularized", "--points", &p, "--forces", &f, "--out", &out], "needs --kappa");
    fail(
        &["eval", "--kernel", "brinkman", "--kappa", "4", "--points", &p, "--forces", &f, "--out", &out],
        "needs --alpha",
    );
    fail(
        &["eval", "--kernel", "regularized", "--kappa=-3", "--points", &p, "--forces", &f, "--out", &out],
        "finite and > 0",
    );
    let short = write(&d, "short.npy", &frc[..10]);
    fail(&["eval", "--kernel", "oseen", "--points", &p, "--forces", &short, "--out", &out], "rows");
    let mut bad = pts.clone();
    bad[5][2] = f64::NAN;
    let nan = write(&d, "nan.npy", &bad);
    fail(&["eval", "--kernel", "oseen", "--points", &nan, "--forces", &f, "--out", &out], "row 5 is not finite");
    fail(
        &["eval", "--kernel", "oseen", "--points", "/nonexistent.npy", "--forces", &f, "--out", &out],
        "nonexistent.npy",
    );
    fail(
        &["eval", "--kernel", "oseen", "--points", &p, "--forces", &f, "--out", "/nonexistent-dir/v.npy"],
        "does not exist",
    );
}

/// `lamina fmm precompute` fills the folder given by `--fmm-cache`, `lamina fmm cache` reports it,
/// an evaluation uses it (bitwise the same result as without), `--clear` empties it; `--backend
/// fmm` on a tiny input says once that the direct sum is faster; one tolerance check.
#[test]
fn fmm_operator_cache_commands() {
    let d = tmpdir("fmmcache");
    let cache = d.join("cache");
    let cache_s = cache.display().to_string();
    let o = lamina().args(["--fmm-cache", &cache_s, "fmm", "precompute", "--tols", "1e-3"]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out} {}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("order 6") && out.contains("2 stored"), "{out}");
    let files = std::fs::read_dir(&cache).unwrap().count();
    assert_eq!(files, 2, "check-to-equivalent and M2L sets");
    // the environment variable names the folder too
    let o = lamina().env("LAMINA_FMM_CACHE", &cache).args(["fmm", "cache"]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && out.contains("2 operator sets"), "{out}");

    let n = 3000;
    let pts: Vec<[f64; 3]> =
        (0..n).map(|i| [(i as f64 * 0.37).sin(), (i as f64 * 0.71).cos(), 0.001 * i as f64]).collect();
    let frc: Vec<[f64; 3]> = (0..n).map(|i| [1.0, (i as f64).sin(), 0.5]).collect();
    let (p, f) = (write(&d, "p.npy", &pts), write(&d, "f.npy", &frc));
    let (warm, none) = (d.join("warm.npy").display().to_string(), d.join("none.npy").display().to_string());
    let base = ["eval", "--kernel", "oseen", "--points", &p, "--forces", &f, "--backend", "fmm", "--tol", "1e-3"];
    let o = lamina().args(base).args(["--out", &warm, "--fmm-cache", &cache_s, "--fmm-stats"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.matches("the direct sum is expected to be faster").count(), 1, "{err}");
    assert!(err.contains(" loaded, 0 computed") && !err.contains(" 0 loaded"), "operators from the cache: {err}");
    let o = lamina().args(base).args(["--out", &none]).output().unwrap();
    assert!(o.status.success());
    assert_eq!(std::fs::read(&warm).unwrap(), std::fs::read(&none).unwrap(), "cached and uncached results differ");

    let o = lamina().args(["--fmm-cache", &cache_s, "fmm", "cache", "--clear"]).output().unwrap();
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("removed 2"));
    assert_eq!(std::fs::read_dir(&cache).unwrap().count(), 0);
    let o = lamina().args(["fmm", "cache"]).output().unwrap();
    assert!(!o.status.success(), "cache off: nothing to show");

    // one tolerance check, its cause printed once
    let o = lamina()
        .args(["eval", "--kernel", "oseen", "--points", &p, "--forces", &f, "--backend", "fmm", "--tol", "0.5"])
        .args(["--out", &none])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(err.matches("(0, 0.1]").count(), 1, "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A tolerance below the FMM's calibrated floor names what the user can do (issue 24 item 25:
/// it suggested "an explicit order", which no flag sets); `auto` takes the direct sum there.
#[test]
fn tolerance_below_the_floor_names_the_remedy() {
    let d = tmpdir("tighttol");
    let pts: Vec<[f64; 3]> =
        (0..40).map(|i| [(i as f64 * 0.37).sin(), (i as f64 * 0.11).cos(), 0.02 * i as f64]).collect();
    let frc: Vec<[f64; 3]> = (0..40).map(|i| [1.0, (i as f64).sin(), -0.5]).collect();
    let (p, f) = (write(&d, "p.npy", &pts), write(&d, "f.npy", &frc));
    let out = d.join("v.npy").display().to_string();
    let base = ["eval", "--kernel", "oseen", "--points", &p, "--forces", &f, "--out", &out, "--tol", "1e-12"];
    let o = lamina().args(base).args(["--backend", "fmm"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("--backend direct") && err.contains("1e-10"), "{err}");
    assert!(!err.contains("explicit order"), "no flag sets an order: {err}");
    assert!(!Path::new(&out).exists());
    let o = lamina().args(base).args(["--backend", "auto"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && Path::new(&out).exists(), "auto takes the direct sum: {err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `lamina fmm cache --clear` removes the cache's own files only (issue 24 item 2), and the
/// temporaries that interrupted writers left, once stale (item 3); `fmm cache` reports them.
#[test]
fn fmm_cache_clear_leaves_foreign_files_and_cleans_stale_temporaries() {
    use lamina_fmm::cache::{OpKey, OpKind};
    use std::time::{Duration, SystemTime};
    let d = tmpdir("fmmforeign");
    let cache = d.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    let foreign: [(&str, &[u8]); 3] =
        [("notes.txt", b"my notes"), (".tmp-mynotes", b"draft"), ("thesis.lfo", b"%PDF-1.5 not an operator set")];
    for (name, bytes) in foreign {
        std::fs::write(cache.join(name), bytes).unwrap();
    }
    let disk = lamina_fmm::DiskCache::new(&cache);
    let key = |p| OpKey { kind: OpKind::C2E, kernel: "oseen", params: [0.0, 0.0], p, h: 1.0 };
    assert!(disk.store(&key(4), &[1.0; 100]).unwrap());
    // what `kill -9` of a writer leaves: a partial set under a temporary name, an hour old
    let mut partial = b"LAMFMMOP".to_vec();
    partial.extend([0u8; 5000]);
    let stale = cache.join(format!(".tmp-{}-4294967295-0", key(5).file_name()));
    std::fs::write(&stale, &partial).unwrap();
    let old = SystemTime::now() - Duration::from_secs(2 * 3600);
    std::fs::File::options().write(true).open(&stale).unwrap().set_modified(old).unwrap();
    let cache_s = cache.display().to_string();
    let o = lamina().args(["--fmm-cache", &cache_s, "fmm", "cache"]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && out.contains(": 1 operator sets") && out.contains("1 unfinished write(s)"), "{out}");
    assert!(out.contains("1 stale"), "{out}");
    let o = lamina().args(["--fmm-cache", &cache_s, "fmm", "cache", "--clear"]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && out.contains("removed 1 operator sets"), "{out}");
    assert!(!stale.exists(), "the stale temporary is removed");
    for (name, bytes) in foreign {
        assert_eq!(std::fs::read(cache.join(name)).unwrap(), bytes, "{name} was touched");
    }
    assert_eq!(std::fs::read_dir(&cache).unwrap().count(), 3);
    let _ = std::fs::remove_dir_all(&d);
}

/// `fmm precompute` that can store nothing fails with one error naming the folder (issue 24
/// item 23); `--fmm-cache ""` and an `--extent` that gives no operators are refused (item 12).
#[test]
fn fmm_precompute_refuses_what_it_cannot_store() {
    let d = tmpdir("fmmro");
    let file = d.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let fail = |args: &[&str], needles: &[&str]| {
        let o = lamina().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} should fail: {err} {}", String::from_utf8_lossy(&o.stdout));
        for n in needles {
            assert!(err.contains(n), "{args:?}: expected '{n}' in: {err}");
        }
        assert_eq!(err.lines().filter(|l| !l.trim().is_empty()).count(), 1, "one error: {err}");
        err.to_string()
    };
    // a folder under a regular file cannot be created (whoever runs the test)
    let under = file.join("cache").display().to_string();
    fail(&["--fmm-cache", &under, "fmm", "precompute", "--tols", "1e-3"], &[&under, "cannot create"]);
    // a read-only folder (only meaningful when permissions bind: not as root)
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let ro = d.join("ro");
        std::fs::create_dir_all(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        let privileged = std::fs::write(ro.join("probe"), b"").is_ok();
        if !privileged {
            let ro_s = ro.display().to_string();
            fail(&["--fmm-cache", &ro_s, "fmm", "precompute", "--tols", "1e-3"], &[&ro_s, "cannot write"]);
        }
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    // an empty folder name would be the current folder
    let o = lamina().current_dir(&d).args(["--fmm-cache", "", "fmm", "precompute", "--tols", "1e-3"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--fmm-cache: empty"), "{err}");
    let lfo = std::fs::read_dir(&d)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension() == Some("lfo".as_ref()))
        .count();
    assert_eq!(lfo, 0, "nothing stored in the current folder");
    // extents: meaningless for the Oseen far field, and one that gives no tree for Brinkman
    let ok = d.join("cache").display().to_string();
    fail(&["--fmm-cache", &ok, "fmm", "precompute", "--tols", "1e-3", "--extent", "1e-300"], &["brinkman only"]);
    fail(&["--fmm-cache", &ok, "fmm", "precompute", "--tols", "1e-3", "--kernel", "brinkman"], &["needs --alpha"]);
    let e = fail(
        &[
            "--fmm-cache",
            &ok,
            "fmm",
            "precompute",
            "--tols",
            "1e-3",
            "--kernel",
            "brinkman",
            "--alpha",
            "2",
            "--kappa",
            "5",
            "--extent",
            "1e-300",
        ],
        &["extent", "coincident"],
    );
    assert!(!e.contains("0 sets computed"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}
