//! `lamina collect DIR [--out table.csv] [--plots DIR] [--keys k1,k2]`
//!
//! Gathers every run under DIR (searched recursively: `lamina sweep` folders, plain `lamina run`
//! folders, `lamina steady` folders, `lamina continue` folders) into one CSV and draws the paper's
//! figure types as SVG (with [`lamina::io::plot`]). Manifests are read tolerantly: a field
//! another version lacks or adds is no reason to skip a folder.
//!
//! ## The table (`--out`, default `DIR/table.csv`)
//! One row per run folder, and one per point of a continuation branch. Columns:
//! * `folder`: the run folder relative to DIR;
//! * one column per swept scene key, under its own name (`ca`, `c`, `flow.kind`, ...), read from
//!   the run's manifest (the fully resolved scene): the keys of every `sweep.json` found (in grid
//!   order), the `param` of every continuation, and, among runs that belong to no sweep, every
//!   scene key whose value differs between them (except `name`, `init.from` and the derived
//!   `hydro.kappa`, `time.dt`, `time.h_init`); `--keys` gives the list instead (a key that is
//!   no scene key is refused);
//! * `branch`: `up` / `down` (a hysteresis sweep, from its `sweep.json`), `none` (a plain sweep
//!   or run), `continuation` (its first branch) and `continuation_branch_K` (the branch that
//!   `lamina continue` switched onto at its K-th branch point: the `branch` column of
//!   `branch.csv`);
//! * `outcome` (`steady`, `unbounded`, `t_max`, `failed`; `steady` / `no_steady` for a `lamina
//!   steady` folder; empty while running; for a continuation point its manifest's, if any) and
//!   `status` (`finished` / `running` / `failed`, for a continuation its manifest's);
//! * the final observables, the manifest's `last` block, under the names of `observables.csv`
//!   (`t`, `step`, `h`, `l`, `lx`, ..., `dipole_xy`; see [`lamina::model::observables`]); for a
//!   continuation point the columns of its `branch.csv` with those names;
//! * `stability` (`stable` / `unstable` / `unknown` for a continuation point or a `lamina steady`
//!   folder: the label of `lamina::solve::eigs::Verdict`, `stable` only where the count is
//!   certain; `branch_point` for a located branch point), `unstable` (their number of unstable
//!   eigenvalues) and `wall_time_s`.
//!
//! Rows of runs are ordered by sweep, branch (`up`, `down`, others) and then by the key columns,
//! numbers as numbers (`c = 0, 2e-5, 1e-4`), text as text; continuation points follow in the
//! order of their `branch.csv`.
//!
//! ## The plots (in `--plots`, default the table's folder; `--no-plots` to skip)
//! For each sweep (file names prefixed by the sweep's folder when DIR holds several):
//! * `l_vs_KEY.svg`: the steady states' `l` against the hysteresis key (else the first grid
//!   key), one curve per branch and per value of the other keys. Runs that did not end `steady`
//!   are in the table, not on the curve (an `unbounded` run's `l` is only where it was stopped):
//!   the curve breaks at a grid value without a steady state (a missing case too), rather than
//!   joining its neighbours. Curves are in numeric order of the other keys' values.
//! * `phase.csv` (any sweep) and, with two grid keys, `phase_K1_K2.svg`: for each value of the
//!   second key, `K1_c`, the smallest K1 whose up-branch (or plain) run ended `unbounded`, with
//!   `K1_c_below`, the largest smaller K1 that ended `steady`; and `K1_s`, the smallest K1 whose
//!   down-branch run ended in a *stretched* steady state, with `K1_s_below`, the largest smaller K1
//!   on the down branch that did not. A down-branch steady state counts as stretched when the
//!   up-branch run at the same parameters did not end steady, or ended steady with an `l` more
//!   than 10% shorter. K1 is the hysteresis key (else the first grid key). The true critical
//!   values lie in `(K1_c_below, K1_c]` and `(K1_s_below, K1_s]`. Rows in numeric order of the
//!   second key. The SVG's axis spans the second key's grid values, its lines break at a value
//!   without a critical value; a second key with one value gets no SVG (one point is no diagram).
//!
//! For continuation folders (`manifest.json` with `"command": "continue"` and `"param": KEY`,
//! and `branch.csv` whose header starts `param,l,lx,ly,lz` and has an integer column `unstable`):
//! `continue_l_vs_KEY.svg`, every branch of that parameter, stable stretches solid and unstable
//! ones dashed (the polyline is split where the number of unstable eigenvalues changes from or
//! to zero), labelled by the folder (DIR's own name when DIR is the continuation folder) and
//! `branch K` for a switched branch.

use super::sweep::{safe_name, SweepFile};
use anyhow::{bail, Context, Result};
use lamina::io::folder::ManifestView;
use lamina::io::plot::{Plot, Series};
use lamina::model::observables::Observables;
use lamina::model::observables::COLUMNS;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `lamina collect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder to search (recursively) for run folders.
    pub dir: PathBuf,
    /// The CSV table (default DIR/table.csv).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Folder for the SVG plots and phase.csv (default: the table's folder).
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Scene keys to tabulate (comma separated; default: the swept ones).
    #[arg(long, value_delimiter = ',')]
    pub keys: Vec<String>,
    /// Write only the table.
    #[arg(long)]
    pub no_plots: bool,
}

/// A continuation branch (`lamina continue`).
struct Continuation {
    rel: String,
    param: String,
    scene: serde_json::Value,
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
    /// The manifest's `status` (`running` while it computes, `failed`, `finished`).
    status: String,
    /// The manifest's `outcome`, if it has one (how the continuation ended).
    outcome: String,
    /// The name in legends: the folder relative to DIR, or DIR's own name for DIR itself.
    name: String,
}

impl Continuation {
    fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }
    /// The branch of row `r` (0 without a `branch` column).
    fn branch(&self, r: &[f64]) -> usize {
        self.col("branch").map(|i| r[i]).filter(|b| b.is_finite() && *b >= 0.0).map_or(0, |b| b as usize)
    }
    /// Whether row `r` is a located branch point (not a point of a branch's curve).
    fn is_branch_point(&self, r: &[f64]) -> bool {
        self.col("branch_point").is_some_and(|i| r[i] == 1.0)
    }
}

/// A run folder: `lamina run` or `lamina steady` (their manifests differ; read tolerantly).
struct Run {
    rel: String,
    scene: serde_json::Value,
    outcome: String,
    status: String,
    last: Option<Observables>,
    wall: Option<f64>,
    /// `lamina steady --eigs`: the number of unstable eigenvalues, and the verdict.
    unstable: Option<i64>,
    stability: String,
}

/// A `lamina run` or `lamina steady` manifest as a [`Run`]; `None` when it is neither (no
/// `scene` object or no `status`). Fields a version lacks or adds are tolerated
/// ([`ManifestView`]).
fn read_run(rel: String, v: &ManifestView) -> Option<Run> {
    if v.scene.is_none() || v.status.is_none() {
        return None;
    }
    let eigs = v.eigenvalues.as_ref();
    let unstable = v.unstable.or_else(|| eigs.and_then(|e| e.unstable));
    // the verdict's own label (`lamina::solve::eigs::Verdict`: stable / unstable / unknown);
    // older manifests have only `stable` and the count
    let label = v.stability.as_ref().and_then(|s| s.verdict.clone());
    let verdict = v.stable.or_else(|| eigs.and_then(|e| e.stable)).or(unstable.map(|u| u == 0));
    Some(Run {
        rel,
        scene: v.scene_value(),
        outcome: v.outcome.clone().unwrap_or_default(),
        status: v.status.clone().unwrap_or_default(),
        last: v.last.clone(),
        wall: v.wall_time_total_s.or(v.wall_time_s),
        unstable,
        stability: match (label, verdict) {
            (Some(l), _) => l,
            (None, Some(true)) => "stable".into(),
            (None, Some(false)) => "unstable".into(),
            (None, None) => String::new(),
        },
    })
}

#[derive(Default)]
struct Found {
    sweeps: Vec<(String, SweepFile)>,
    runs: Vec<Run>,
    continuations: Vec<Continuation>,
    warnings: Vec<String>,
}

fn rel_of(root: &Path, p: &Path) -> String {
    let r = p.strip_prefix(root).unwrap_or(p).to_string_lossy().replace('\\', "/");
    if r.is_empty() {
        ".".into()
    } else {
        r
    }
}

/// A folder's name in legends: `rel`, or for the collected folder itself (`.`) its own name.
fn display_name(dir: &Path, rel: &str) -> String {
    if rel != "." {
        return rel.to_string();
    }
    let abs = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    abs.components()
        .rev()
        .find_map(|c| match c {
            std::path::Component::Normal(n) => Some(n.to_string_lossy().into_owned()),
            _ => None,
        })
        .unwrap_or_else(|| rel.to_string())
}

fn read_continuation(dir: &Path, rel: String, m: &ManifestView) -> Result<Continuation> {
    let param = m.param.clone().with_context(|| {
        format!("{}: a continue manifest without a \"param\" string", dir.join("manifest.json").display())
    })?;
    let p = dir.join("branch.csv");
    // The csv crate (RFC 4180: quoted fields, CRLF), so that a branch.csv saved back by a
    // spreadsheet still reads; empty cells are NaN.
    let mut rd = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(&p)
        .with_context(|| format!("reading {}", p.display()))?;
    let header: Vec<String> =
        rd.headers().with_context(|| format!("reading {}", p.display()))?.iter().map(str::to_string).collect();
    if header.len() < 5 || header[..5] != ["param", "l", "lx", "ly", "lz"] {
        bail!("{}: the header must start param,l,lx,ly,lz, got {}", p.display(), header.join(","));
    }
    if !header.iter().any(|h| h == "unstable") {
        bail!("{}: no `unstable` column", p.display());
    }
    let mut rows = Vec::new();
    for rec in rd.records() {
        let rec = rec.with_context(|| format!("reading {}", p.display()))?;
        let line = rec.position().map_or(0, |q| q.line());
        if rec.iter().all(str::is_empty) {
            continue;
        }
        let vals: Vec<f64> = rec
            .iter()
            .map(|s| if s.is_empty() { Ok(f64::NAN) } else { s.parse::<f64>() })
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow::anyhow!("{} line {line}: {e}", p.display()))?;
        if vals.len() != header.len() {
            bail!("{} line {line}: {} values for {} columns", p.display(), vals.len(), header.len());
        }
        rows.push(vals);
    }
    let status = m.status.clone().unwrap_or_else(|| "finished".into());
    let outcome = m.outcome.clone().unwrap_or_default();
    let name = display_name(dir, &rel);
    Ok(Continuation { rel, param, scene: m.scene_value(), header, rows, status, outcome, name })
}

fn walk(root: &Path, dir: &Path, found: &mut Found) -> Result<()> {
    if dir.join("sweep.json").is_file() {
        match SweepFile::read(dir) {
            Ok(s) => found.sweeps.push((rel_of(root, dir), s)),
            Err(e) => found.warnings.push(format!("{e:#}")),
        }
    }
    let mp = dir.join("manifest.json");
    if mp.is_file() {
        let parsed: Result<ManifestView> = std::fs::read_to_string(&mp)
            .with_context(|| format!("reading {}", mp.display()))
            .and_then(|t| ManifestView::parse(&t).with_context(|| format!("{}: not JSON", mp.display())));
        match parsed {
            Ok(v) if v.command.as_deref() == Some("continue") => match read_continuation(dir, rel_of(root, dir), &v) {
                Ok(c) => found.continuations.push(c),
                Err(e) => found.warnings.push(format!("{e:#}")),
            },
            Ok(v) => match read_run(rel_of(root, dir), &v) {
                Some(r) => found.runs.push(r),
                None => found
                    .warnings
                    .push(format!("{}: not a lamina run manifest (no \"scene\" object or \"status\")", mp.display())),
            },
            Err(e) => found.warnings.push(format!("{e:#}")),
        }
        return Ok(());
    }
    let mut subs: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir() && p.file_name().map(|n| n != "frames").unwrap_or(false))
        .collect();
    subs.sort();
    for s in subs {
        walk(root, &s, found)?;
    }
    Ok(())
}

/// A scene value at a dotted key, as text (numbers in Rust's shortest round-trip form).
fn lookup(scene: &serde_json::Value, key: &str) -> Option<String> {
    let mut v = scene;
    for part in key.split('.') {
        v = v.get(part)?;
    }
    Some(match v {
        serde_json::Value::Null => return None,
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Number(n) => match n.as_i64() {
            Some(i) => i.to_string(),
            None => n.as_f64().map(fmt_num).unwrap_or_else(|| n.to_string()),
        },
        other => other.to_string(),
    })
}

/// Every scalar (or array) leaf of a scene with its dotted key.
fn flatten(v: &serde_json::Value, prefix: &str, out: &mut BTreeMap<String, String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(x, &key, out);
            }
        }
        serde_json::Value::Null => {}
        other => {
            out.insert(prefix.to_string(), lookup(other, "").unwrap_or_else(|| other.to_string()));
        }
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// One row of the table.
struct Row {
    folder: String,
    keys: BTreeMap<String, String>,
    branch: String,
    outcome: String,
    status: String,
    obs: BTreeMap<String, f64>,
    /// `stable` / `unstable` (a continuation point, a `steady --eigs` folder), `branch_point`.
    stability: String,
    unstable: Option<i64>,
    wall: Option<f64>,
    /// Index of its sweep, if any.
    sweep: Option<usize>,
    /// The sweep's values as written on the command line (for labels).
    params: BTreeMap<String, String>,
}

/// The CSV number format ([`lamina::io::csv::num`]); NaN (no value) is an empty field.
fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        lamina::io::csv::num(v)
    }
}

/// Order key values as numbers where both are numbers (0 < 2e-5 < 1e-4), else as text; numbers
/// before text, a missing value last.
fn cmp_values(a: &[Option<String>], b: &[Option<String>]) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    for (x, y) in a.iter().zip(b) {
        let o = match (x, y) {
            (None, None) => Ordering::Equal,
            (None, Some(_)) => Ordering::Greater,
            (Some(_), None) => Ordering::Less,
            (Some(x), Some(y)) => match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(p), Ok(q)) => p.total_cmp(&q),
                (Ok(_), Err(_)) => Ordering::Less,
                (Err(_), Ok(_)) => Ordering::Greater,
                (Err(_), Err(_)) => x.cmp(y),
            },
        };
        if o != Ordering::Equal {
            return o;
        }
    }
    a.len().cmp(&b.len())
}

/// Every dotted scene key: those of a scene with every optional key given, and those of the
/// collected runs' scenes (a key of another version).
fn known_keys(found: &Found) -> std::collections::BTreeSet<String> {
    let mut s = lamina::scene::Scene::default();
    s.resolve(1.0);
    s.sheet.mesh = Some("m".into());
    s.sheet.min_edge_ratio = Some(0.0);
    s.init.from = Some("r".into());
    s.init.allow_unfinished = true;
    let mut flat = BTreeMap::new();
    flatten(&serde_json::to_value(&s).unwrap_or_default(), "", &mut flat);
    for sc in found.runs.iter().map(|r| &r.scene).chain(found.continuations.iter().map(|c| &c.scene)) {
        flatten(sc, "", &mut flat);
    }
    let mut keys: std::collections::BTreeSet<String> = flat.into_keys().collect();
    keys.extend(found.continuations.iter().map(|c| c.param.clone()));
    keys
}

fn num(s: Option<&String>) -> Option<f64> {
    s.and_then(|t| t.parse::<f64>().ok())
}

/// Which sweep (its index in `found.sweeps`) a run folder belongs to, with its case's branch and
/// values as written.
type CaseOf = (usize, String, Vec<(String, String)>);

/// The sweep, branch and case values of the run folder `rel` (relative to the collected folder).
fn sweep_of(found: &Found, rel: &str) -> Option<CaseOf> {
    found.sweeps.iter().enumerate().find_map(|(i, (srel, s))| {
        let inner =
            if srel == "." { Some(rel) } else { rel.strip_prefix(srel.as_str()).and_then(|r| r.strip_prefix('/')) };
        inner.and_then(|inner| {
            s.cases.iter().find(|c| c.folder == inner).map(|c| (i, c.branch.clone(), c.params.clone()))
        })
    })
}

pub fn main(a: Args) -> Result<()> {
    if !a.dir.is_dir() {
        bail!("{}: not a folder", a.dir.display());
    }
    let mut found = Found::default();
    walk(&a.dir, &a.dir, &mut found)?;
    for w in &found.warnings {
        eprintln!("warning: {w}");
    }
    if found.runs.is_empty() && found.continuations.is_empty() {
        bail!("{}: no lamina run folders (manifest.json) found", a.dir.display());
    }
    let keys = key_columns(&found, &a.keys)?;
    let mut rows = run_rows(&found, &keys);
    rows.extend(continuation_rows(&found, &keys));

    // the table
    let out = a.out.clone().unwrap_or_else(|| a.dir.join("table.csv"));
    if let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))?;
    }
    std::fs::write(&out, table_text(&keys, &rows)).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} ({} rows: {} runs, {} continuation points; key columns: {})",
        out.display(),
        rows.len(),
        found.runs.len(),
        rows.len() - found.runs.len(),
        if keys.is_empty() { "none".into() } else { keys.join(", ") }
    );
    if a.no_plots {
        return Ok(());
    }
    let plots = a.plots.clone().unwrap_or_else(|| out.parent().map(Path::to_path_buf).unwrap_or_default());
    std::fs::create_dir_all(&plots).with_context(|| format!("creating {}", plots.display()))?;
    let mut written = Vec::new();
    let several = found.sweeps.len() > 1;
    for (si, (srel, s)) in found.sweeps.iter().enumerate() {
        let prefix = if several { format!("{}_", safe_name(&srel.replace('/', "_"))) } else { String::new() };
        let srows: Vec<&Row> = rows.iter().filter(|r| r.sweep == Some(si)).collect();
        written.extend(sweep_plots(s, srel, &srows, &plots, &prefix)?);
    }
    written.extend(continuation_plots(&found.continuations, &plots)?);
    for w in &written {
        println!("wrote {}", w.display());
    }
    Ok(())
}

/// The key columns (module docs): `--keys` (each a scene key), or the swept keys, the
/// continuations' parameters and the keys that differ between runs outside any sweep.
fn key_columns(found: &Found, given: &[String]) -> Result<Vec<String>> {
    let mut keys: Vec<String> = Vec::new();
    let push_key = |k: &str, keys: &mut Vec<String>| {
        if !keys.iter().any(|x| x == k) {
            keys.push(k.to_string());
        }
    };
    if !given.is_empty() {
        let known = known_keys(found);
        for k in given {
            let k = k.trim();
            if !known.contains(k) {
                bail!(
                    "--keys {k}: not a scene key (nor in any collected run's scene); the keys are those of \
                     `lamina run --print-scene`, dotted: ca, c, kb, sheet.resolution, flow.kind, hydro.kappa, ..."
                );
            }
            push_key(k, &mut keys);
        }
        return Ok(keys);
    }
    for (_, s) in &found.sweeps {
        for g in &s.grid {
            push_key(&g.key, &mut keys);
        }
    }
    for c in &found.continuations {
        push_key(&c.param, &mut keys);
    }
    let loose: Vec<&Run> = found.runs.iter().filter(|r| sweep_of(found, &r.rel).is_none()).collect();
    if loose.len() > 1 {
        let flat: Vec<BTreeMap<String, String>> = loose
            .iter()
            .map(|r| {
                let mut m = BTreeMap::new();
                flatten(&r.scene, "", &mut m);
                m
            })
            .collect();
        let mut all: Vec<&String> = flat.iter().flat_map(|m| m.keys()).collect();
        all.sort();
        all.dedup();
        let skip = ["name", "init.from", "hydro.kappa", "time.dt", "time.h_init"];
        for k in all {
            if skip.contains(&k.as_str()) {
                continue;
            }
            let first = flat[0].get(k);
            if flat.iter().any(|m| m.get(k) != first) {
                push_key(k, &mut keys);
            }
        }
    }
    Ok(keys)
}

/// The rows of the run folders, ordered by sweep, branch (`up`, `down`, others), then by the
/// key columns in numeric order (0, 2e-5, 1e-4; not as text).
fn run_rows(found: &Found, keys: &[String]) -> Vec<Row> {
    let mut rows: Vec<Row> = Vec::new();
    for r in &found.runs {
        let (sweep, branch, params) = match sweep_of(found, &r.rel) {
            Some((i, b, p)) => (Some(i), b, p.into_iter().collect()),
            None => (None, "none".to_string(), BTreeMap::new()),
        };
        let mut obs = BTreeMap::new();
        if let Some(o) = &r.last {
            for (name, v) in COLUMNS.iter().zip(o.values()) {
                obs.insert(name.to_string(), v);
            }
        }
        rows.push(Row {
            folder: r.rel.clone(),
            keys: keys.iter().filter_map(|k| lookup(&r.scene, k).map(|v| (k.clone(), v))).collect(),
            branch,
            outcome: r.outcome.clone(),
            status: r.status.clone(),
            obs,
            stability: r.stability.clone(),
            unstable: r.unstable,
            wall: r.wall,
            sweep,
            params,
        });
    }
    let rank = |b: &str| match b {
        "up" => 0,
        "down" => 1,
        _ => 2,
    };
    rows.sort_by(|x, y| {
        let vals = |r: &Row| keys.iter().map(|k| r.keys.get(k).cloned()).collect::<Vec<_>>();
        x.sweep
            .unwrap_or(usize::MAX)
            .cmp(&y.sweep.unwrap_or(usize::MAX))
            .then(rank(&x.branch).cmp(&rank(&y.branch)))
            .then_with(|| cmp_values(&vals(x), &vals(y)))
            .then_with(|| x.folder.cmp(&y.folder))
    });
    rows
}

/// The rows of the continuation points, in the order of their `branch.csv`.
fn continuation_rows(found: &Found, keys: &[String]) -> Vec<Row> {
    let mut rows = Vec::new();
    for c in &found.continuations {
        let ui = c.header.iter().position(|h| h == "unstable").expect("checked");
        for vals in &c.rows {
            let mut k: BTreeMap<String, String> =
                keys.iter().filter_map(|k| lookup(&c.scene, k).map(|v| (k.clone(), v))).collect();
            k.insert(c.param.clone(), fmt_num(vals[0]));
            let unstable = vals[ui];
            let obs = c
                .header
                .iter()
                .zip(vals)
                .filter(|(h, _)| COLUMNS.contains(&h.as_str()))
                .map(|(h, v)| (h.clone(), *v))
                .collect();
            rows.push(Row {
                folder: c.rel.clone(),
                keys: k,
                branch: match c.branch(vals) {
                    0 => "continuation".into(),
                    b => format!("continuation_branch_{b}"),
                },
                outcome: c.outcome.clone(),
                stability: if c.is_branch_point(vals) {
                    "branch_point".into()
                } else if unstable.is_nan() {
                    String::new()
                } else if unstable > 0.0 {
                    "unstable".into()
                } else {
                    "stable".into()
                },
                status: c.status.clone(),
                obs,
                unstable: if unstable.is_finite() { Some(unstable as i64) } else { None },
                wall: None,
                sweep: None,
                params: BTreeMap::new(),
            });
        }
    }
    rows
}

/// The table's text (module docs, "The table").
fn table_text(keys: &[String], rows: &[Row]) -> String {
    let mut text = String::new();
    let mut header: Vec<String> = vec!["folder".into()];
    header.extend(keys.iter().cloned());
    header.extend(["branch", "outcome", "status"].map(String::from));
    header.extend(COLUMNS.iter().map(|c| c.to_string()));
    header.extend(["stability", "unstable", "wall_time_s"].map(String::from));
    text.push_str(&header.iter().map(|h| csv_field(h)).collect::<Vec<_>>().join(","));
    text.push('\n');
    for r in rows {
        let mut f: Vec<String> = vec![csv_field(&r.folder)];
        for k in keys {
            f.push(csv_field(r.keys.get(k).map(|s| s.as_str()).unwrap_or("")));
        }
        f.push(r.branch.clone());
        f.push(r.outcome.clone());
        f.push(r.status.clone());
        for c in COLUMNS {
            f.push(r.obs.get(*c).map(|v| fmt_num(*v)).unwrap_or_default());
        }
        f.push(r.stability.clone());
        f.push(r.unstable.map(|u| u.to_string()).unwrap_or_default());
        f.push(r.wall.map(fmt_num).unwrap_or_default());
        text.push_str(&f.join(","));
        text.push('\n');
    }
    text
}

/// " (sweep DIR)" for a sweep below the collected folder, nothing for the folder itself.
fn in_sweep(srel: &str) -> String {
    if srel == "." {
        String::new()
    } else {
        format!(" (sweep {srel})")
    }
}

/// The key whose values are the x axis, and the others.
fn sweep_axes(s: &SweepFile) -> (String, Vec<String>) {
    let xk = s.hysteresis.clone().unwrap_or_else(|| s.grid[0].key.clone());
    let others = s.grid.iter().map(|g| g.key.clone()).filter(|k| *k != xk).collect();
    (xk, others)
}

/// A sweep's axes for its plots: the x key (the hysteresis key, else the first grid key) and
/// the others.
struct SweepAxes<'s> {
    s: &'s SweepFile,
    xk: String,
    others: Vec<String>,
}

impl SweepAxes<'_> {
    /// The other keys' values of a row, as `k=v k2=v2` (a curve's label).
    fn other_text(&self, r: &Row) -> String {
        self.others
            .iter()
            .map(|k| format!("{k}={}", r.params.get(k).or(r.keys.get(k)).map(|s| s.as_str()).unwrap_or("?")))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The other keys' values of a row (a curve's order).
    fn other_vals(&self, r: &Row) -> Vec<Option<String>> {
        self.others.iter().map(|k| r.params.get(k).or(r.keys.get(k)).cloned()).collect()
    }

    /// The values of a grid key, as numbers in numeric order (the cases a curve passes through).
    fn grid_values(&self, k: &str) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .s
            .grid
            .iter()
            .filter(|g| g.key == k)
            .flat_map(|g| g.values.iter().filter_map(|x| x.parse::<f64>().ok()))
            .collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    }
}

fn sweep_plots(s: &SweepFile, srel: &str, rows: &[&Row], dir: &Path, prefix: &str) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if s.grid.is_empty() {
        return Ok(written);
    }
    let (xk, others) = sweep_axes(s);
    let ax = SweepAxes { s, xk, others };
    let xk = &ax.xk;
    let p = l_plot(&ax, srel, rows);
    let path = dir.join(format!("{prefix}l_vs_{}.svg", safe_name(xk)));
    p.write_svg(&path).with_context(|| format!("writing {}", path.display()))?;
    written.push(path);
    let (table, phase) = phase_table(&ax, rows);
    let path = dir.join(format!("{prefix}phase.csv"));
    std::fs::write(&path, table).with_context(|| format!("writing {}", path.display()))?;
    written.push(path);
    // the phase diagram needs two values of the second key (one point is no diagram: its axis
    // would be made up); its axis spans the grid's values, and a value without a critical value
    // breaks the line there
    let others = &ax.others;
    let k2s = others.first().map(|k| ax.grid_values(k)).unwrap_or_default();
    if others.len() == 1 && k2s.len() < 2 {
        println!(
            "note: no phase_{}_{}.svg{}: {} has {} numeric value(s) in the grid (phase.csv has the critical values)",
            safe_name(xk),
            safe_name(&others[0]),
            in_sweep(srel),
            others[0],
            k2s.len()
        );
    }
    if others.len() == 1 && k2s.len() >= 2 {
        let k2 = &others[0];
        let mut p = Plot::new(format!("critical {xk} against {k2}{}", in_sweep(srel)), k2.clone(), xk.clone());
        let cs: Vec<(f64, f64)> = phase.iter().filter_map(|(k, c, _)| Some((((*k)?), (*c)?))).collect();
        let ss: Vec<(f64, f64)> = phase.iter().filter_map(|(k, _, s)| Some((((*k)?), (*s)?))).collect();
        p.series.push(Series {
            label: format!("{xk}_c (up: smallest unbounded)"),
            points: with_gaps(cs, &k2s),
            dashed: false,
            markers: true,
        });
        p.series.push(Series {
            label: format!("{xk}_s (down: smallest stretched steady)"),
            points: with_gaps(ss, &k2s),
            dashed: false,
            markers: true,
        });
        let path = dir.join(format!("{prefix}phase_{}_{}.svg", safe_name(xk), safe_name(k2)));
        p.write_svg(&path).with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// `l_vs_KEY.svg`: the steady states' `l` against the x key; one curve per branch and value of
/// the other keys, in numeric order of those values.
fn l_plot(ax: &SweepAxes<'_>, srel: &str, rows: &[&Row]) -> Plot {
    let (xk, others) = (&ax.xk, &ax.others);
    let xs = ax.grid_values(xk);
    let rank = |b: &str| match b {
        "up" => 0,
        "down" => 1,
        _ => 2,
    };
    // (legend label, its order: branch rank and the other keys' values, the steady points)
    type Group = (String, (usize, Vec<Option<String>>), Vec<(f64, f64)>);
    let mut groups: Vec<Group> = Vec::new();
    for r in rows {
        let label = match (r.branch.as_str(), others.is_empty()) {
            ("none", true) => "steady states".to_string(),
            ("none", false) => ax.other_text(r),
            (b, true) => b.to_string(),
            (b, false) => format!("{b} {}", ax.other_text(r)),
        };
        let gi = match groups.iter().position(|g| g.0 == label) {
            Some(i) => i,
            None => {
                groups.push((label, (rank(&r.branch), ax.other_vals(r)), vec![]));
                groups.len() - 1
            }
        };
        if r.outcome == "steady" {
            if let (Some(x), Some(l)) = (num(r.keys.get(xk)), r.obs.get("l")) {
                groups[gi].2.push((x, *l));
            }
        }
    }
    groups.sort_by(|a, b| a.1 .0.cmp(&b.1 .0).then_with(|| cmp_values(&a.1 .1, &b.1 .1)));
    let mut p = Plot::new(
        format!("steady-state l against {xk}{}", in_sweep(srel)),
        xk.clone(),
        "l (extent along the extension axis)",
    );
    for (label, _, pts) in groups {
        p.series.push(Series { label, points: with_gaps(pts, &xs), dashed: false, markers: true });
    }
    p
}

/// A critical value's bracket of a phase row: (the second key's value, `K1_c`, `K1_s`).
type PhaseRow = (Option<f64>, Option<f64>, Option<f64>);

/// `phase.csv` (module docs): the critical values of the x key for each value of the other
/// keys, in numeric order of those; with the rows of the phase diagram.
fn phase_table(ax: &SweepAxes<'_>, rows: &[&Row]) -> (String, Vec<PhaseRow>) {
    let (xk, others) = (&ax.xk, &ax.others);
    let mut combo_keys: Vec<(String, Vec<Option<String>>)> = Vec::new();
    for r in rows {
        let t = ax.other_text(r);
        if !combo_keys.iter().any(|c| c.0 == t) {
            combo_keys.push((t, ax.other_vals(r)));
        }
    }
    combo_keys.sort_by(|a, b| cmp_values(&a.1, &b.1));
    let combos: Vec<String> = combo_keys.into_iter().map(|c| c.0).collect();
    let mut table = format!(
        "{}{xk}_c_below,{xk}_c,{xk}_s_below,{xk}_s\n",
        others.iter().map(|k| format!("{k},")).collect::<String>()
    );
    let mut phase: Vec<PhaseRow> = Vec::new();
    for combo in &combos {
        let mine: Vec<&&Row> = rows.iter().filter(|r| ax.other_text(r) == *combo).collect();
        let pick = |branch: &[&str]| -> Vec<(f64, &Row)> {
            let mut v: Vec<(f64, &Row)> = mine
                .iter()
                .filter(|r| branch.contains(&r.branch.as_str()))
                .filter_map(|r| num(r.keys.get(xk)).map(|x| (x, **r)))
                .collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            v
        };
        let up = pick(&["up", "none"]);
        let down = pick(&["down"]);
        let c = up.iter().find(|(_, r)| r.outcome == "unbounded").map(|p| p.0);
        let c_below = up
            .iter()
            .rev()
            .filter(|(x, r)| r.outcome == "steady" && c.map(|c| *x < c).unwrap_or(true))
            .map(|p| p.0)
            .next();
        let stretched = |x: f64, r: &Row| -> bool {
            if r.outcome != "steady" {
                return false;
            }
            match up.iter().find(|(xu, _)| *xu == x) {
                Some((_, u)) if u.outcome == "steady" => match (r.obs.get("l"), u.obs.get("l")) {
                    (Some(ld), Some(lu)) => *ld > 1.1 * lu,
                    _ => false,
                },
                Some(_) => true,
                None => false,
            }
        };
        let s_ = down.iter().find(|(x, r)| stretched(*x, r)).map(|p| p.0);
        let s_below =
            s_.and_then(|s| down.iter().rev().filter(|(x, r)| *x < s && !stretched(*x, r)).map(|p| p.0).next());
        let o = |v: Option<f64>| v.map(fmt_num).unwrap_or_default();
        let combo_vals: String = others
            .iter()
            .map(|k| {
                let r = mine[0];
                format!("{},", csv_field(r.keys.get(k).map(|s| s.as_str()).unwrap_or("")))
            })
            .collect();
        table.push_str(&format!("{combo_vals}{},{},{},{}\n", o(c_below), o(c), o(s_below), o(s_)));
        let k2 = if others.len() == 1 { num(mine[0].keys.get(&others[0])) } else { None };
        phase.push((k2, c, s_));
    }
    (table, phase)
}

/// A curve through the grid values `xs`: its points in numeric order, and `(x, NaN)` at each grid
/// value without a point (a missing case, or one that did not end as the curve needs), so that the
/// line breaks there instead of joining its neighbours, and the axis spans the grid.
fn with_gaps(mut pts: Vec<(f64, f64)>, xs: &[f64]) -> Vec<(f64, f64)> {
    for &x in xs {
        if !pts.iter().any(|p| p.0 == x) {
            pts.push((x, f64::NAN));
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts
}

/// Split a branch into pieces of equal stability; each piece ends at the next piece's first
/// point, so the curve stays connected. Returns (points, unstable).
pub fn stability_pieces(points: &[(f64, f64, bool)]) -> Vec<(Vec<(f64, f64)>, bool)> {
    let mut out: Vec<(Vec<(f64, f64)>, bool)> = Vec::new();
    for &(x, y, u) in points {
        match out.last_mut() {
            Some((pts, pu)) if *pu == u => pts.push((x, y)),
            Some((pts, _)) => {
                pts.push((x, y));
                out.push((vec![(x, y)], u));
            }
            None => out.push((vec![(x, y)], u)),
        }
    }
    out
}

fn continuation_plots(conts: &[Continuation], dir: &Path) -> Result<Vec<PathBuf>> {
    let mut params: Vec<&str> = conts.iter().map(|c| c.param.as_str()).collect();
    params.sort();
    params.dedup();
    let mut written = Vec::new();
    for param in params {
        let mut p = Plot::new(format!("continuation in {param}: l (solid stable, dashed unstable)"), param, "l");
        for c in conts.iter().filter(|c| c.param == param) {
            let ui = c.col("unstable").expect("checked");
            let mut branches: Vec<usize> = c.rows.iter().map(|r| c.branch(r)).collect();
            branches.sort_unstable();
            branches.dedup();
            // one curve per branch, in file order; branch points are markers, not curve points
            for b in branches {
                let pts: Vec<(f64, f64, bool)> = c
                    .rows
                    .iter()
                    .filter(|r| c.branch(r) == b && !c.is_branch_point(r))
                    .map(|r| (r[0], r[1], r[ui] > 0.0))
                    .collect();
                let label = if b == 0 { c.name.clone() } else { format!("{} branch {b}", c.name) };
                let pieces = stability_pieces(&pts);
                let n = pieces.len();
                // a last piece of one point is already the end of the piece before it
                for (piece, unstable) in pieces.into_iter().filter(|(q, _)| n == 1 || q.len() > 1) {
                    p.series.push(Series { label: label.clone(), points: piece, dashed: unstable, markers: false });
                }
            }
            let bp: Vec<(f64, f64)> = c.rows.iter().filter(|r| c.is_branch_point(r)).map(|r| (r[0], r[1])).collect();
            if !bp.is_empty() {
                p.series.push(Series {
                    label: format!("{} branch points", c.name),
                    points: bp,
                    dashed: false,
                    markers: true,
                });
            }
        }
        p.series.push(Series { label: "dashed: unstable".into(), points: vec![], dashed: true, markers: false });
        let path = dir.join(format!("continue_l_vs_{}.svg", safe_name(param)));
        p.write_svg(&path).with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_split_at_stability_changes_and_stay_connected() {
        let pts = [(0.0, 1.0, false), (1.0, 2.0, false), (2.0, 3.0, true), (3.0, 4.0, true), (4.0, 5.0, false)];
        let p = stability_pieces(&pts);
        assert_eq!(p.len(), 3);
        assert_eq!(p[0], (vec![(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)], false));
        assert_eq!(p[1], (vec![(2.0, 3.0), (3.0, 4.0), (4.0, 5.0)], true));
        assert_eq!(p[2], (vec![(4.0, 5.0)], false));
    }

    #[test]
    fn lookup_and_csv_quoting() {
        let v: serde_json::Value = serde_json::json!({"ca": 0.3, "c": 2e-5, "sheet": {"resolution": 6, "shape": "disc"}, "init": {"from": null}});
        assert_eq!(lookup(&v, "ca").as_deref(), Some("0.3"));
        assert_eq!(lookup(&v, "c").as_deref(), Some("2e-5"));
        assert_eq!(fmt_num(-2.370435630063691e-11), "-2.370435630063691e-11");
        assert_eq!(fmt_num(0.0001), "0.0001");
        assert_eq!(fmt_num(11.350000000000001), "11.350000000000001");
        assert_eq!(fmt_num(f64::NAN), "");
        assert_eq!(lookup(&v, "sheet.resolution").as_deref(), Some("6"));
        assert_eq!(lookup(&v, "sheet.shape").as_deref(), Some("disc"));
        assert_eq!(lookup(&v, "init.from"), None);
        assert_eq!(lookup(&v, "nope.x"), None);
        assert_eq!(csv_field("ca=0.30,c=0"), "\"ca=0.30,c=0\"");
        assert_eq!(csv_field("a\"b"), "\"a\"\"b\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}
