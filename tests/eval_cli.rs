//! `lamina eval` end to end: .npy in, .npy out, errors for bad input.

use std::path::Path;
use std::process::Command;

fn lamina() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lamina"))
}

fn write(dir: &Path, name: &str, v: &[[f64; 3]]) -> String {
    let p = dir.join(name);
    lamina::npy::write_vec3(&p, v).unwrap();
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
    lamina::npy::write_vec3(&p, &v).unwrap();
    assert_eq!(lamina::npy::read_vec3(&p).unwrap(), v);
    std::fs::write(d.join("junk.npy"), b"not numpy").unwrap();
    let e = lamina::npy::read_vec3(&d.join("junk.npy")).unwrap_err().to_string();
    assert!(e.contains("junk.npy") && e.contains("magic"), "{e}");
    // truncated data
    let mut bytes = std::fs::read(&p).unwrap();
    bytes.truncate(bytes.len() - 3);
    std::fs::write(d.join("short.npy"), bytes).unwrap();
    let e = lamina::npy::read_vec3(&d.join("short.npy")).unwrap_err().to_string();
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
    let v = lamina::npy::read_vec3(Path::new(&out)).unwrap();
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
    let (a, b) = (lamina::npy::read_vec3(Path::new(&vd)).unwrap(), lamina::npy::read_vec3(Path::new(&vf)).unwrap());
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
