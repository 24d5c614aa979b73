//! `lamina collect` (issue 24 items 17, 22, 13): numeric order, broken lines at missing cases,
//! the phase plot's axis, steady and continuation folders, unknown `--keys`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lamina(args: &[&str], cwd: &Path) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lamina"));
    c.args(args).current_dir(cwd);
    for v in ["SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN"] {
        c.env_remove(v);
    }
    c.output().expect("run lamina")
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-collect-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "{}", text(&o));
    o
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

const TINY: &str = "kb = 0.0\n[sheet]\nresolution = 4\n[stop]\nt_max = 0.05\n[output]\nframes_every = 0.0\n";

/// Set a case's outcome and final l by hand (the tiny runs all end at t_max).
fn set_outcome(dir: &Path, outcome: &str, l: f64) {
    let p = dir.join("manifest.json");
    let mut m = json(&p);
    m["outcome"] = outcome.into();
    m["last"]["l"] = l.into();
    std::fs::write(&p, m.to_string()).unwrap();
}

/// A column of a CSV (the first field may be quoted: a folder holding a comma).
fn column(csv: &str, name: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name}: {header:?}"));
    lines
        .map(|l| {
            let (first, rest) = match l.strip_prefix('"') {
                Some(r) => r.split_once("\",").unwrap(),
                None => l.split_once(',').unwrap_or((l, "")),
            };
            let fields: Vec<&str> = std::iter::once(first).chain(rest.split(',')).collect();
            fields.get(i).unwrap_or(&"").to_string()
        })
        .collect()
}

#[test]
fn numbers_sort_as_numbers_lines_break_at_missing_cases_and_the_phase_axis_spans_the_grid() {
    let d = tmpdir("sweep");
    std::fs::write(d.join("s.toml"), TINY).unwrap();
    ok(lamina(
        &[
            "sweep",
            "s.toml",
            "--grid",
            "ca=0.2,0.25,0.3",
            "--grid",
            "c=0,2e-5,1e-4",
            "--out",
            "sw",
            "--jobs",
            "1",
            "--threads",
            "1",
        ],
        &d,
    ));
    let sw = d.join("sw");
    for (case, outcome, l) in [
        ("ca=0.2,c=0", "steady", 3.0),
        ("ca=0.25,c=0", "steady", 3.5),
        ("ca=0.3,c=0", "unbounded", 40.0),
        ("ca=0.2,c=2e-5", "steady", 3.0),
        ("ca=0.3,c=2e-5", "steady", 4.0),
        ("ca=0.2,c=1e-4", "steady", 2.9),
        ("ca=0.25,c=1e-4", "steady", 3.4),
        ("ca=0.3,c=1e-4", "steady", 3.9),
    ] {
        set_outcome(&sw.join(case), outcome, l);
    }
    // a missing case: its line must not join 0.2 and 0.3
    std::fs::remove_dir_all(sw.join("ca=0.25,c=2e-5")).unwrap();
    ok(lamina(&["collect", "sw"], &d));
    let table = std::fs::read_to_string(sw.join("table.csv")).unwrap();
    // numeric order of c within each ca (as text it was 0, 0.0001, 2e-5)
    let cs: Vec<String> = column(&table, "c");
    assert_eq!(cs, ["0", "2e-5", "0.0001", "0", "0.0001", "0", "2e-5", "0.0001"], "{table}");
    let phase = std::fs::read_to_string(sw.join("phase.csv")).unwrap();
    assert_eq!(column(&phase, "c"), ["0", "2e-5", "0.0001"], "{phase}");
    // the legend in numeric order of c
    let lsvg = std::fs::read_to_string(sw.join("l_vs_ca.svg")).unwrap();
    let at = |label: &str| lsvg.find(&format!(">{label}</text>")).unwrap_or_else(|| panic!("{label}: {lsvg}"));
    assert!(at("c=0") < at("c=2e-5") && at("c=2e-5") < at("c=1e-4"), "{lsvg}");
    // lines: c=0 through 0.2 and 0.25 (0.3 is unbounded), c=1e-4 through all three; c=2e-5 has
    // no case at 0.25, so its two points are not joined
    assert_eq!(lsvg.matches("<polyline").count(), 2, "{lsvg}");
    // the phase diagram: one critical value (c = 0), on an axis over the grid's c values, not
    // the made-up -1 .. 1 around a single point
    let psvg = std::fs::read_to_string(sw.join("phase_ca_c.svg")).unwrap();
    assert!(!psvg.contains(">-1</text>") && !psvg.contains(">-0.5</text>"), "{psvg}");
    assert!(psvg.contains(">2e-5</text>") && psvg.contains(">8e-5</text>"), "{psvg}");

    // a second key with one value: no phase diagram of one point, and a note saying so
    ok(lamina(
        &[
            "sweep",
            "s.toml",
            "--grid",
            "ca=0.2,0.3",
            "--grid",
            "c=2e-5",
            "--out",
            "one",
            "--jobs",
            "1",
            "--threads",
            "1",
        ],
        &d,
    ));
    set_outcome(&d.join("one/ca=0.2,c=2e-5"), "steady", 3.0);
    set_outcome(&d.join("one/ca=0.3,c=2e-5"), "unbounded", 40.0);
    let o = ok(lamina(&["collect", "one"], &d));
    assert!(!d.join("one/phase_ca_c.svg").exists(), "{}", text(&o));
    assert!(text(&o).contains("note: no phase_ca_c.svg"), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(d.join("one/phase.csv")).unwrap(),
        "c,ca_c_below,ca_c,ca_s_below,ca_s\n2e-5,0.2,0.3,,\n"
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn steady_and_continuation_folders_are_collected() {
    let d = tmpdir("steady");
    std::fs::write(d.join("s.toml"), TINY).unwrap();
    std::fs::create_dir_all(d.join("all")).unwrap();
    ok(lamina(&["steady", "s.toml", "--out", "all/st", "--eigs", "2", "-q", "--threads", "1"], &d));
    // a steady manifest of another version: an outcome no_steady, a field this one does not know
    std::fs::create_dir_all(d.join("all/st2")).unwrap();
    let mut m = json(&d.join("all/st/manifest.json"));
    m["outcome"] = "no_steady".into();
    m["eigenvalues"] = serde_json::Value::Null;
    m["unstable"] = serde_json::Value::Null;
    m["stability"] = serde_json::json!({"verdict": "unknown"});
    m["scene"]["ca"] = 0.3.into();
    std::fs::write(d.join("all/st2/manifest.json"), m.to_string()).unwrap();
    let o = ok(lamina(&["collect", "all", "--no-plots"], &d));
    assert!(!text(&o).contains("warning"), "{}", text(&o));
    let table = std::fs::read_to_string(d.join("all/table.csv")).unwrap();
    assert_eq!(column(&table, "folder"), ["st", "st2"], "{table}");
    assert_eq!(column(&table, "outcome"), ["steady", "no_steady"], "{table}");
    assert_eq!(column(&table, "ca"), ["0.2", "0.3"], "{table}");
    let st = column(&table, "stability");
    assert!(st[0] == "stable" || st[0] == "unstable", "{table}");
    // the verdict's own label is read (it was ignored: an empty cell)
    assert_eq!(st[1], "unknown");
    assert!(!column(&table, "l")[0].is_empty(), "{table}");

    // a continuation folder, collected itself: legends name it, branches keep their index,
    // stability has its own column
    let c = d.join("mycont");
    std::fs::create_dir_all(&c).unwrap();
    std::fs::write(
        c.join("manifest.json"),
        r#"{"command": "continue", "status": "finished", "outcome": "reached --to", "param": "c", "scene": {"ca": 0.2, "c": 7e-5}}"#,
    )
    .unwrap();
    std::fs::write(
        c.join("branch.csv"),
        "param,l,lx,ly,lz,unstable,branch,branch_point\n7e-5,5.0,5.0,2,0,0,0,0\n8e-5,6.0,6.0,2,0,1,0,0\n7.5e-5,5.5,5.5,2,0,0,0,1\n7.6e-5,5.9,5.9,2,0,0,1,0\n8e-5,6.5,6.5,2,0,0,1,0\n",
    )
    .unwrap();
    ok(lamina(&["collect", "mycont"], &d));
    let table = std::fs::read_to_string(c.join("table.csv")).unwrap();
    assert_eq!(
        column(&table, "branch"),
        ["continuation", "continuation", "continuation", "continuation_branch_1", "continuation_branch_1"],
        "{table}"
    );
    assert_eq!(column(&table, "stability"), ["stable", "unstable", "branch_point", "stable", "stable"], "{table}");
    assert!(column(&table, "outcome").iter().all(|o| o == "reached --to"), "{table}");
    let svg = std::fs::read_to_string(c.join("continue_l_vs_c.svg")).unwrap();
    assert!(svg.contains(">mycont</text>") && svg.contains(">mycont branch 1</text>"), "{svg}");
    assert!(!svg.contains(">.</text>") && !svg.contains(">. branch"), "{svg}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn an_unknown_key_is_refused() {
    let d = tmpdir("keys");
    std::fs::write(d.join("s.toml"), TINY).unwrap();
    ok(lamina(&["run", "s.toml", "--out", "runs/a", "-q"], &d));
    let o = lamina(&["collect", "runs", "--keys", "ca,nonexistent.key"], &d);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("--keys nonexistent.key: not a scene key"), "{}", text(&o));
    assert!(!d.join("runs/table.csv").exists());
    // scene keys, optional ones too, are fine
    ok(lamina(&["collect", "runs", "--keys", "ca,hydro.kappa,init.from,sheet.resolution", "--no-plots"], &d));
    let t = std::fs::read_to_string(d.join("runs/table.csv")).unwrap();
    assert!(t.starts_with("folder,ca,hydro.kappa,init.from,sheet.resolution,branch,"), "{t}");
    std::fs::remove_dir_all(&d).ok();
}

/// Manifests of earlier versions, as committed in validation/ (a `lamina run`, a `lamina steady
/// --eigs` and a `lamina continue` folder, none with the typed manifest's newer keys), are
/// collected: their status, outcome, scene, final extent and stability read as they say.
#[test]
fn committed_manifests_of_earlier_versions_are_collected() {
    let d = tmpdir("old");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let copy = |from: &str, to: &str| {
        let to = d.join("old").join(to);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(repo.join(from), &to).unwrap_or_else(|e| panic!("{from}: {e}"));
    };
    let run = "validation/critical-ca/results/xcheck/lamina_res10_ca0.32_manifest.json";
    let steady = "validation/eig-recheck/results/nh_ca0.30/manifest.json";
    let cont = "validation/yeoh-s-curve/results/c1e-4";
    copy(run, "run/manifest.json");
    copy(steady, "steady/manifest.json");
    copy(&format!("{cont}/manifest.json"), "cont/manifest.json");
    copy(&format!("{cont}/branch.csv"), "cont/branch.csv");
    for f in [run, steady] {
        assert!(json(&repo.join(f)).get("provenance").is_none(), "{f}: an old manifest (no provenance)");
    }
    let o = ok(lamina(&["collect", "old", "--no-plots"], &d));
    assert!(!text(&o).contains("warning"), "{}", text(&o));
    let table = std::fs::read_to_string(d.join("old/table.csv")).unwrap();
    let rows: Vec<String> = column(&table, "folder");
    for (name, f) in [("run", run), ("steady", steady)] {
        let m = json(&repo.join(f));
        let i = rows.iter().position(|r| r == name).unwrap_or_else(|| panic!("{name} not collected: {table}"));
        assert_eq!(column(&table, "status")[i], m["status"].as_str().unwrap(), "{table}");
        assert_eq!(column(&table, "outcome")[i], m["outcome"].as_str().unwrap(), "{table}");
        assert_eq!(column(&table, "ca")[i].parse::<f64>().unwrap(), m["scene"]["ca"].as_f64().unwrap(), "{table}");
        let l: f64 = column(&table, "l")[i].parse().unwrap();
        assert!((l - m["last"]["l"].as_f64().unwrap()).abs() < 1e-9, "{table}");
    }
    // the steady solve's verdict: its unstable count in the old layout
    let i = rows.iter().position(|r| r == "steady").unwrap();
    let unstable = json(&repo.join(steady))["unstable"].as_u64().unwrap();
    assert_eq!(column(&table, "stability")[i], if unstable == 0 { "stable" } else { "unstable" }, "{table}");
    // the continuation's rows, one per branch.csv row, with its manifest's status
    let n_rows = std::fs::read_to_string(repo.join(cont).join("branch.csv")).unwrap().lines().count() - 1;
    let c: Vec<usize> = (0..rows.len()).filter(|&k| rows[k] == "cont").collect();
    assert_eq!(c.len(), n_rows, "{table}");
    let status = json(&repo.join(cont).join("manifest.json"))["status"].as_str().unwrap().to_string();
    assert!(c.iter().all(|&k| column(&table, "status")[k] == status), "{table}");
    std::fs::remove_dir_all(&d).ok();
}
