//! `benches/fmm3d_compare.py` checks its inputs and writes only where it is told (issue 24 item
//! 29: it ran without its points and rewrote the tracked `validation/fmm/bench.csv` by default).
//! Skipped where no `python3` is found; the checks run before numpy or FMM3D is loaded.

use std::path::{Path, PathBuf};
use std::process::Command;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/fmm3d_compare.py")
}

fn python() -> Option<Command> {
    let ok = Command::new("python3").arg("--version").output().is_ok_and(|o| o.status.success());
    ok.then(|| Command::new("python3"))
}

#[test]
fn fmm3d_compare_needs_its_inputs_and_writes_nothing_by_default() {
    let Some(_) = python() else {
        eprintln!("no python3: skipped");
        return;
    };
    let d = std::env::temp_dir().join(format!("lamina-fmm3d-script-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.join("pts")).unwrap();
    let csv = d.join("bench.csv");
    let text =
        "impl,kernel,points,n,tol,order,leaf,t_first_s,t_eval_s,rel_l2,rel_max,err_targets,direct_estimated,machine\n\
                direct,oseen,disc,1000,,,,0.00139,0.00139,0,0,1000,0,test\n";
    std::fs::write(&csv, text).unwrap();
    // the tracked file, as it is before the script runs (it must be left alone in every case)
    let tracked = Path::new(env!("CARGO_MANIFEST_DIR")).join("validation/fmm/bench.csv");
    let before = std::fs::read(&tracked).ok();
    let run = |args: &[&std::ffi::OsStr]| {
        let o = python().unwrap().arg(script()).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().unwrap();
        (o.status.success(), String::from_utf8_lossy(&o.stderr).to_string())
    };
    let (pts, missing, csv_s) = (d.join("pts"), d.join("no-such-dir"), csv.as_os_str());
    // no --points-dir, no --csv: refused by the argument parser
    let (ok, err) = run(&[]);
    assert!(!ok && err.contains("--points-dir") && err.contains("--csv"), "{err}");
    let (ok, err) = run(&["--points-dir".as_ref(), pts.as_os_str()]);
    assert!(!ok && err.contains("required") && err.contains("--csv"), "{err}");
    // a --points-dir that does not exist
    let (ok, err) = run(&["--points-dir".as_ref(), missing.as_os_str(), "--csv".as_ref(), csv_s]);
    assert!(!ok && err.contains("no such folder"), "{err}");
    // one that holds none of the CSV's sizes: nothing to do, nothing written
    let (ok, err) = run(&["--points-dir".as_ref(), pts.as_os_str(), "--csv".as_ref(), csv_s]);
    assert!(!ok && err.contains("none of the CSV's sizes") && err.contains("nothing written"), "{err}");
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), text);
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 2, "no output file besides the inputs");
    assert_eq!(std::fs::read(&tracked).ok(), before, "the tracked validation/fmm/bench.csv was rewritten");
    let _ = std::fs::remove_dir_all(&d);
}
