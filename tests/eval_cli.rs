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
