//! `lamina sweep [SCENE] [--set KEY=VALUE]... --grid KEY=VALUES... --out DIR`
//!
//! A grid of scene overrides, one self-contained run folder per case.
//!
//! * `--grid KEY=START:STOP:STEP` is an inclusive range (`ca=0.30:0.36:0.01` gives 7 values; the
//!   count is `round((STOP - START) / STEP) + 1` when that quotient is within 1e-6 of an integer,
//!   so float round-off neither drops nor adds the end point; values are written with the
//!   decimals of START and STEP, `0.30, 0.31, ...`, so they are the decimal numbers asked for).
//!   `--grid KEY=V1,V2,...` is a list (any TOML value, e.g. `c=0,2e-5,1e-4` or
//!   `sheet.shape=disc,square`), taken as written. Several `--grid`s give the cartesian product,
//!   the first one varying slowest. `--set` works as in `lamina run` and applies to every case.
//! * Case folders are `DIR/KEY=VALUE,KEY=VALUE` (characters other than letters, digits and
//!   `. _ - + =` become `_`), e.g. `runs/sweep/ca=0.30,c=2e-5`; with `--hysteresis` they are under
//!   `DIR/up/` and `DIR/down/`. `DIR/sweep.json` records the scene, the overrides, the grid and
//!   the case list (index, folder, branch, parameters, starting state, scheduling unit).
//! * Extending: the same DIR takes the same scene and physics again, with `stop.t_max` and
//!   `output.*` changed in `--set` and with new grid values (the keys, their order and the
//!   recorded values stay). A case that ended `t_max` before a raised `stop.t_max` continues
//!   (`lamina run --resume`); other finished cases are skipped; new values' cases run. Refused,
//!   naming the difference: another scene file, another `--set` (beyond `stop.t_max` and
//!   `output.*`), another physics, a recorded value left out, a new value that changes the
//!   starting state of a recorded hysteresis case (one above the top of the down-sweep, or
//!   between two values), and a raised `stop.t_max` that would continue a case whose final
//!   state a hysteresis case has already started from (delete those to rerun them).
//! * Each case runs as a child process of the same binary, `lamina --fmm-cache C run [SCENE]
//!   --out CASE --threads T --set ...` (C: the sweep's operator cache, or `off`), so cases are
//!   isolated; its output goes to `CASE/sweep.log`, after a first line `# ` + that command.
//!   `--jobs N` runs N cases at a time with `--threads T` each (default `cores / N`); `N x T`
//!   may not exceed the cores.
//! * Resumable: a case whose `manifest.json` has status `finished` and an outcome is skipped
//!   (a `failed` one too: delete its folder to run it again); one with a `checkpoint.json` but no
//!   final outcome (killed) continues with `lamina run --resume`; others start afresh.
//! * One sweep per folder: the sweep holds DIR's lock ([`lamina::io::folder::FolderLock`]),
//!   exclusive when it runs the whole sweep, shared for a part (`--shard`, `--case`,
//!   `--branch`, so the tasks of a SLURM array run at once); a second whole sweep, or a part
//!   while a whole one runs, is refused naming the holder's PID. Each case's run locks its own
//!   folder, so two parts that overlap never write one case at once (the second is refused).
//! * Signals: SIGINT / SIGTERM are forwarded once to the running cases, which stop after their
//!   current step with a checkpoint (`status: "interrupted"`); the sweep waits for them, starts
//!   no other case and exits 130 / 143; running the same command again resumes them. A second
//!   signal exits at once. The cases run in their own process group (a Ctrl-C at a terminal
//!   reaches the sweep alone) and, on Linux, get SIGTERM when the sweep dies in any way
//!   (`PR_SET_PDEATHSIG`: `kill -9` of the sweep stops them the same way).
//! * `--list` prints the cases (index, branch, state, folder, starting state) and runs nothing;
//!   `--case K` runs case K only; `--shard I/N` runs the scheduling units with `unit % N == I`
//!   (0-based). Without `--shard` and `--case`, `SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN` and
//!   `SLURM_ARRAY_TASK_COUNT` give the shard when set (a contiguous `--array=0-(N-1)`).
//! * **Hysteresis** (`--hysteresis KEY`, KEY one of the grid keys, numeric): an up-sweep, every
//!   case from the scene's own initial state (the compact rest shape, or whatever `init` says),
//!   and a down-sweep in which each case starts from its upper neighbour's final state
//!   (`init.from` = that folder): the top case of the down-sweep starts from the up-sweep's top
//!   case. A down case starts from exactly that state: its `init.stretch`, `init.rotate` and
//!   `init.noise` are reset (they describe the up-sweep's start and would be applied again).
//!   Where the starting case ran away (`unbounded`: its final state lies beyond
//!   `stop.max_stretch`, where no run may start), the down case starts from that case's last
//!   output state within the bound, its `bounded.json` ([`lamina::run::driver::BOUNDED_FILE`]):
//!   the most stretched state the run had below the bound, so the down branch still starts
//!   stretched, with every case under the same stop rules. If it stretches on it runs away
//!   again (`unbounded`, after a short run), and the next lower case starts from its bounded
//!   state in turn; the chain goes on down to where the sheet retracts.
//!   Pick a top KEY value past the critical point, so that this case ends stretched
//!   (`unbounded`, or steady beyond [`STRETCHED_EXTENT`] rest extents: a stretched steady
//!   state); a warning is printed when it ended otherwise (a compact steady state). The down-sweep's cases therefore
//!   run one after another along KEY; chains for different values of the other keys run in
//!   parallel. Scheduling units: each up case is one, each down chain is one (so a shard runs a
//!   whole chain). `--branch up|down` runs one branch only (a SLURM recipe runs the up branch as
//!   one array and the down branch as a second array that depends on it). A case whose starting
//!   state is not finished and not run by this invocation is left for later (exit status 1); one
//!   whose starting state `failed` is not run.
//!
//! Shards and `--case` never overlap, and the locks refuse what would.
//!
//! Exit status 0 when every selected case has finished with an outcome other than `failed`.

use anyhow::{bail, Context, Result};
use lamina::io::folder::{write_atomic, FolderError, FolderLock, ManifestView};
use lamina::run::driver::BOUNDED_FILE;
use lamina::scene::Scene;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Arguments of `lamina sweep`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene file (TOML); without it, the built-in default scene (as `lamina run`).
    pub scene: Option<PathBuf>,
    /// Override a scene key in every case (repeatable), as in `lamina run`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// A swept key: KEY=START:STOP:STEP (inclusive) or KEY=V1,V2,... (repeatable: the product).
    #[arg(long = "grid", value_name = "KEY=VALUES")]
    pub grid: Vec<String>,
    /// The sweep folder.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Print the cases and their folders, run nothing.
    #[arg(long)]
    pub list: bool,
    /// Run case K only (see --list).
    #[arg(long, conflicts_with = "shard")]
    pub case: Option<usize>,
    /// Run shard I of N (0-based, I/N); default from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Cases run at a time.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Threads per case (default: cores / jobs).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Hysteresis protocol along this grid key: an up-sweep and a down-sweep (see the docs).
    #[arg(long, value_name = "KEY")]
    pub hysteresis: Option<String>,
    /// With --hysteresis: run only this branch (up or down).
    #[arg(long, value_name = "up|down")]
    pub branch: Option<String>,
    /// Print only the summary.
    #[arg(long, short)]
    pub quiet: bool,
}

/// One swept key and its values as written (what `--set KEY=VALUE` receives).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridAxis {
    pub key: String,
    pub spec: String,
    pub values: Vec<String>,
}

/// One case of a sweep (an entry of `sweep.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseSpec {
    pub index: usize,
    /// Folder relative to the sweep folder.
    pub folder: String,
    /// `up`, `down` (hysteresis) or `none`.
    pub branch: String,
    /// (key, value as passed to --set), in grid order.
    pub params: Vec<(String, String)>,
    /// The folder (relative to the sweep folder) whose final state this case starts from.
    pub init_from: Option<String>,
    /// Scheduling unit (the case itself, or its down-sweep chain): `--shard` selects units.
    pub unit: usize,
}

/// `sweep.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepFile {
    pub program: String,
    pub version: String,
    pub command: String,
    /// The scene file (absolute), or null for the built-in scene.
    pub scene: Option<String>,
    /// The base scene's trajectory hash (with the --set overrides).
    pub scene_hash: String,
    pub set: Vec<String>,
    pub grid: Vec<GridAxis>,
    pub hysteresis: Option<String>,
    pub cases: Vec<CaseSpec>,
    /// The invocation that wrote the file last (`lamina::provenance`; `threads` is each case's
    /// `--threads`); not compared by [`SweepFile::extends`]. Absent in files of earlier versions.
    #[serde(default)]
    pub provenance: Option<lamina::provenance::Provenance>,
}

impl SweepFile {
    /// Whether `new` (this invocation) may run in the folder of `self` (its `sweep.json`): the
    /// same scene file, physics (`scene_hash`) and `--hysteresis`; the same `--set` except
    /// `stop.t_max` and `output.*` (which change no trajectory); the same grid keys in the same
    /// order, each with at least the values it had; and every recorded case still there with
    /// the same folder, parameters and starting state (so a new value may not change the
    /// starting state of a hysteresis case already recorded). Err names the first difference.
    fn extends(&self, new: &SweepFile) -> std::result::Result<(), String> {
        if self.scene != new.scene {
            return Err(format!("the scene file differs ({:?} then, {:?} now)", self.scene, new.scene));
        }
        if self.hysteresis != new.hysteresis {
            return Err(format!("--hysteresis differs ({:?} then, {:?} now)", self.hysteresis, new.hysteresis));
        }
        let kept = |set: &[String]| -> Vec<String> {
            set.iter()
                .filter(|s| {
                    let k = s.split_once('=').map(|(k, _)| k.trim()).unwrap_or(s.trim());
                    k != "stop.t_max" && !k.starts_with("output.")
                })
                .map(|s| s.trim().to_string())
                .collect()
        };
        if kept(&self.set) != kept(&new.set) {
            return Err(format!(
                "--set differs beyond stop.t_max and output.* ({:?} then, {:?} now)",
                self.set, new.set
            ));
        }
        if self.scene_hash != new.scene_hash {
            return Err("the scene's physics differs (its trajectory hash: the scene file was edited?)".into());
        }
        let keys = |g: &[GridAxis]| g.iter().map(|a| a.key.clone()).collect::<Vec<_>>();
        if keys(&self.grid) != keys(&new.grid) {
            return Err(format!("the --grid keys differ ({:?} then, {:?} now)", keys(&self.grid), keys(&new.grid)));
        }
        for (a, b) in self.grid.iter().zip(&new.grid) {
            if let Some(v) = a.values.iter().find(|v| !b.values.contains(v)) {
                return Err(format!("--grid {}: the value {v} of the recorded sweep is missing", a.key));
            }
        }
        for c in &self.cases {
            match new.cases.iter().find(|n| n.folder == c.folder) {
                Some(n) if n.params == c.params && n.branch == c.branch && n.init_from == c.init_from => {}
                Some(n) => {
                    return Err(format!(
                        "the case {} would start from {} instead of {} (a new value next to it in the hysteresis chain); delete that case's folder, and those after it in its chain, to rerun them",
                        c.folder,
                        n.init_from.as_deref().unwrap_or("its initial state"),
                        c.init_from.as_deref().unwrap_or("its initial state")
                    ))
                }
                None => return Err(format!("the recorded case {} is not in this grid", c.folder)),
            }
        }
        Ok(())
    }

    /// Read `DIR/sweep.json`.
    pub fn read(dir: &Path) -> Result<SweepFile> {
        let p = dir.join("sweep.json");
        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}: not a lamina sweep.json", p.display()))
    }
}

/// Decimal places of a number as written (`0.30` -> 2); None for exponent notation.
fn decimals(text: &str) -> Option<usize> {
    if text.contains(['e', 'E']) {
        return None;
    }
    Some(text.split_once('.').map(|(_, f)| f.len()).unwrap_or(0))
}

/// Parse `KEY=START:STOP:STEP` or `KEY=V1,V2,...`.
pub fn parse_grid(s: &str) -> Result<GridAxis> {
    let (key, spec) = s.split_once('=').with_context(|| {
        format!("--grid {s}: expected KEY=START:STOP:STEP or KEY=V1,V2,..., e.g. --grid ca=0.30:0.36:0.01")
    })?;
    let key = key.trim().to_string();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        bail!("--grid {s}: the key is empty or malformed");
    }
    let spec = spec.trim().to_string();
    let values: Vec<String> = if spec.contains(':') && !spec.contains(',') {
        let parts: Vec<&str> = spec.split(':').map(str::trim).collect();
        if parts.len() != 3 {
            bail!("--grid {s}: a range is START:STOP:STEP (three numbers), got {} parts", parts.len());
        }
        let num = |t: &str, what: &str| -> Result<f64> {
            let v: f64 = t.parse().with_context(|| format!("--grid {s}: {what} `{t}` is not a number"))?;
            if !v.is_finite() {
                bail!("--grid {s}: {what} `{t}` is not finite");
            }
            Ok(v)
        };
        let (a, b, step) = (num(parts[0], "START")?, num(parts[1], "STOP")?, num(parts[2], "STEP")?);
        if step <= 0.0 {
            bail!("--grid {s}: STEP must be > 0, got {step}");
        }
        if b < a {
            bail!("--grid {s}: STOP ({b}) is below START ({a})");
        }
        let q = (b - a) / step;
        let n = if (q - q.round()).abs() < 1e-6 { q.round() } else { q.floor() };
        if n > 100_000.0 {
            bail!("--grid {s}: {} values is too many", n + 1.0);
        }
        let dec = match (decimals(parts[0]), decimals(parts[2])) {
            (Some(x), Some(y)) => Some(x.max(y)),
            _ => None,
        };
        (0..=n as usize)
            .map(|k| {
                let v = a + k as f64 * step;
                match dec {
                    Some(d) => format!("{v:.d$}"),
                    None => {
                        let r: f64 = format!("{v:.11e}").parse().unwrap_or(v);
                        format!("{r:e}")
                    }
                }
            })
            .collect()
    } else {
        let v: Vec<String> = spec.split(',').map(|t| t.trim().to_string()).collect();
        if v.iter().any(|t| t.is_empty()) {
            bail!("--grid {s}: an empty value in the list");
        }
        v
    };
    let mut seen = std::collections::HashSet::new();
    for v in &values {
        if !seen.insert(v) {
            bail!("--grid {s}: the value {v} is listed twice");
        }
    }
    Ok(GridAxis { key, spec, values })
}

/// A safe folder-name piece: letters, digits and `. _ - + =` kept, everything else `_`.
pub fn safe_name(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || ".-_+=".contains(c) { c } else { '_' }).collect()
}

fn case_name(params: &[(String, String)]) -> String {
    params.iter().map(|(k, v)| format!("{}={}", safe_name(k), safe_name(v))).collect::<Vec<_>>().join(",")
}

/// The cartesian product of the axes, first axis slowest.
fn product(axes: &[GridAxis]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![vec![]];
    for ax in axes {
        let mut next = Vec::with_capacity(out.len() * ax.values.len());
        for p in &out {
            for v in &ax.values {
                let mut q = p.clone();
                q.push((ax.key.clone(), v.clone()));
                next.push(q);
            }
        }
        out = next;
    }
    out
}

/// The case list: the product (no hysteresis), or the up-sweep and the down-sweep.
pub fn build_cases(axes: &[GridAxis], hysteresis: Option<&str>) -> Result<Vec<CaseSpec>> {
    let Some(hk) = hysteresis else {
        let cases: Vec<CaseSpec> = product(axes)
            .into_iter()
            .enumerate()
            .map(|(i, p)| CaseSpec {
                index: i,
                folder: case_name(&p),
                branch: "none".into(),
                params: p,
                init_from: None,
                unit: i,
            })
            .collect();
        check_unique(&cases)?;
        return Ok(cases);
    };
    let hi = axes
        .iter()
        .position(|a| a.key == hk)
        .with_context(|| format!("--hysteresis {hk}: not one of the --grid keys ({})", keys_of(axes)))?;
    let mut num: Vec<(f64, String)> = Vec::new();
    for v in &axes[hi].values {
        let x: f64 = v.parse().map_err(|_| anyhow::anyhow!("--hysteresis {hk}: the value {v} is not a number"))?;
        num.push((x, v.clone()));
    }
    num.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut up_axes = axes.to_vec();
    up_axes[hi].values = num.iter().map(|p| p.1.clone()).collect();
    let mut down_axes = up_axes.clone();
    down_axes[hi].values.reverse();
    let mut cases = Vec::new();
    for p in product(&up_axes) {
        let i = cases.len();
        cases.push(CaseSpec {
            index: i,
            folder: format!("up/{}", case_name(&p)),
            branch: "up".into(),
            params: p,
            init_from: None,
            unit: i,
        });
    }
    let n_up = cases.len();
    // chains: the other keys' values
    let mut chains: Vec<Vec<(String, String)>> = Vec::new();
    for p in product(&down_axes) {
        let others: Vec<(String, String)> = p.iter().filter(|(k, _)| k != hk).cloned().collect();
        let chain = match chains.iter().position(|c| *c == others) {
            Some(c) => c,
            None => {
                chains.push(others);
                chains.len() - 1
            }
        };
        let v = &p[hi].1;
        let pos = down_axes[hi].values.iter().position(|x| x == v).expect("value of the axis");
        let init_from = if pos == 0 {
            format!("up/{}", case_name(&p))
        } else {
            let mut q = p.clone();
            q[hi].1 = down_axes[hi].values[pos - 1].clone();
            format!("down/{}", case_name(&q))
        };
        cases.push(CaseSpec {
            index: cases.len(),
            folder: format!("down/{}", case_name(&p)),
            branch: "down".into(),
            params: p,
            init_from: Some(init_from),
            unit: n_up + chain,
        });
    }
    check_unique(&cases)?;
    Ok(cases)
}

fn keys_of(axes: &[GridAxis]) -> String {
    axes.iter().map(|a| a.key.as_str()).collect::<Vec<_>>().join(", ")
}

fn check_unique(cases: &[CaseSpec]) -> Result<()> {
    let mut seen = std::collections::HashMap::new();
    for c in cases {
        if let Some(j) = seen.insert(c.folder.clone(), c.index) {
            bail!(
                "cases {j} and {} get the same folder name {} (values that differ only in characters replaced by _)",
                c.index,
                c.folder
            );
        }
    }
    Ok(())
}

/// The state of a case folder.
#[derive(Clone, Debug, PartialEq)]
pub enum CaseState {
    New,
    /// A checkpoint, no final outcome: resume.
    Partial,
    /// Finished with this outcome.
    Finished(String),
}

impl CaseState {
    fn describe(&self) -> String {
        match self {
            CaseState::New => "new".into(),
            CaseState::Partial => "partial".into(),
            CaseState::Finished(o) => format!("finished:{o}"),
        }
    }
}

/// Read a run folder's state from its manifest and checkpoint.
/// The extent along the extension axis, in rest extents, from which a steady top case of a
/// hysteresis sweep counts as stretched (so that its down branch starts on the stretched
/// branch). Compact steady states stay below about 2.6 `l_rest` (the paper's disc at its
/// critical Ca: l = 5.13 with l_rest = 2), stretched ones lie above 5 `l_rest` (the Yeoh disc,
/// c = 2e-5, Ca = 0.33: l = 14.3; README "Validation"); 4 lies between with room either side.
/// Only the warning depends on it, never a result.
pub const STRETCHED_EXTENT: f64 = 4.0;

/// A finished case's final extent `l` and its rest extent `l_rest` (manifest `last.l`, `l_rest`).
fn final_extent(dir: &Path) -> Option<(f64, f64)> {
    let m = ManifestView::read(dir)?;
    let (l, r) = (m.last?.l, m.l_rest?);
    (l.is_finite() && r.is_finite() && r > 0.0).then_some((l, r))
}

pub fn case_state(dir: &Path) -> CaseState {
    if let Some(m) = ManifestView::read(dir) {
        if m.status.as_deref() == Some("finished") {
            if let Some(o) = m.outcome {
                return CaseState::Finished(o);
            }
        }
    }
    if dir.join("checkpoint.json").is_file() {
        CaseState::Partial
    } else {
        CaseState::New
    }
}

/// A finished case that ended at `t_max` before its scene's `stop.t_max` (raised since): it
/// continues with `lamina run --resume`.
fn extendable(plan: &Plan, c: &CaseSpec) -> bool {
    let dir = plan.case_dir(c);
    if case_state(&dir) != CaseState::Finished("t_max".into()) {
        return false;
    }
    let Some(t) = ManifestView::read(&dir).and_then(|m| m.t) else {
        return false;
    };
    plan.scene_of(c).map(|s| t < s.stop.t_max * (1.0 - 1e-12)).unwrap_or(false)
}

/// Continuing a case (a raised `stop.t_max`) changes its final state: refused when a
/// hysteresis case that started from that state has run already.
fn refuse_stale_dependents(plan: &Plan) -> Result<()> {
    for c in &plan.cases {
        if !extendable(plan, c) {
            continue;
        }
        for d in plan.cases.iter().filter(|d| d.init_from.as_deref() == Some(c.folder.as_str())) {
            if case_state(&plan.case_dir(d)) != CaseState::New {
                bail!(
                    "stop.t_max was raised: {} would continue past its end (t_max), which changes the final state that {} started from. Delete {} and the cases after it in its chain to rerun them from the continued state, or keep stop.t_max",
                    c.folder,
                    d.folder,
                    plan.case_dir(d).display()
                );
            }
        }
    }
    Ok(())
}

/// The last line of a case's `sweep.log` that starts with `error:` (why its run stopped).
fn last_error(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("sweep.log")).ok()?;
    text.lines().rev().find(|l| l.starts_with("error:")).map(|l| l.trim().to_string())
}

/// A TOML string literal (for `--set init.from=...`).
fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// Parse `I/N`.
fn parse_shard(s: &str, origin: &str) -> Result<(usize, usize)> {
    let (i, n) = s.split_once('/').with_context(|| format!("{origin} {s}: expected I/N, e.g. 0/4"))?;
    let i: usize = i.trim().parse().with_context(|| format!("{origin} {s}: I is not a non-negative integer"))?;
    let n: usize = n.trim().parse().with_context(|| format!("{origin} {s}: N is not a positive integer"))?;
    if n == 0 || i >= n {
        bail!("{origin} {s}: need 0 <= I < N");
    }
    Ok((i, n))
}

fn shard_from_env() -> Result<Option<(usize, usize)>> {
    let (Ok(id), Ok(count)) = (std::env::var("SLURM_ARRAY_TASK_ID"), std::env::var("SLURM_ARRAY_TASK_COUNT")) else {
        return Ok(None);
    };
    let num = |name: &str, v: &str| -> Result<usize> {
        v.trim().parse().with_context(|| format!("{name}={v}: not a non-negative integer"))
    };
    let id = num("SLURM_ARRAY_TASK_ID", &id)?;
    let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
    let min = match std::env::var("SLURM_ARRAY_TASK_MIN") {
        Ok(m) => num("SLURM_ARRAY_TASK_MIN", &m)?,
        Err(_) => 0,
    };
    let i = id.checked_sub(min).with_context(|| format!("SLURM_ARRAY_TASK_ID {id} < SLURM_ARRAY_TASK_MIN {min}"))?;
    if count == 0 || i >= count {
        bail!("SLURM_ARRAY_TASK_ID {id} - SLURM_ARRAY_TASK_MIN {min} is not below SLURM_ARRAY_TASK_COUNT {count}: use a contiguous array (--array=0-{})", count.max(1) - 1);
    }
    Ok(Some((i, count)))
}

/// Everything the sweep needs to run its cases.
struct Plan {
    dir: PathBuf,
    scene: Option<PathBuf>,
    set: Vec<String>,
    cases: Vec<CaseSpec>,
}

impl Plan {
    fn case_dir(&self, c: &CaseSpec) -> PathBuf {
        self.dir.join(&c.folder)
    }

    /// The `--set` overrides of a case: the sweep's, the grid values, the starting state.
    fn case_sets(&self, c: &CaseSpec) -> Vec<String> {
        let mut s = self.set.clone();
        for (k, v) in &c.params {
            s.push(format!("{k}={v}"));
        }
        if let Some(f) = &c.init_from {
            // A starting case that ran away ended beyond stop.max_stretch, where no run may
            // start: this one starts from its last state within the bound (BOUNDED_FILE), the
            // most stretched state it had there.
            let from = self.dir.join(f);
            let bounded = from.join(BOUNDED_FILE);
            let from = if case_state(&from) == CaseState::Finished("unbounded".into()) && bounded.is_file() {
                bounded
            } else {
                from
            };
            s.push(format!("init.from={}", toml_string(&from.to_string_lossy())));
            // exactly that state: the scene's initial stretch, rotation and noise are for the
            // up-sweep's rest-shape start, and would otherwise be applied again to it
            s.push("init.stretch=[1.0, 1.0, 1.0]".into());
            s.push("init.rotate=[0.0, 0.0, 0.0]".into());
            s.push("init.noise=0.0".into());
        }
        s
    }

    fn scene_of(&self, c: &CaseSpec) -> Result<Scene> {
        let sets = self.case_sets(c);
        let s = match &self.scene {
            Some(p) => Scene::from_file(p, &sets),
            None => Scene::builtin(&sets),
        };
        s.with_context(|| format!("case {} ({})", c.index, c.folder))
    }
}

/// The grid axes of `--grid`, with the flags' checks against them (`--set`, `--branch`,
/// `--hysteresis`).
fn parse_axes(a: &Args) -> Result<Vec<GridAxis>> {
    if a.grid.is_empty() {
        bail!("give at least one --grid KEY=VALUES, e.g. --grid ca=0.30:0.36:0.01 (a single run is `lamina run`)");
    }
    let mut axes: Vec<GridAxis> = Vec::new();
    for g in &a.grid {
        let ax = parse_grid(g)?;
        if axes.iter().any(|x| x.key == ax.key) {
            bail!("--grid {}: the key {} is swept twice", g, ax.key);
        }
        if let Some(s) = a.set.iter().find(|s| s.split_once('=').map(|(k, _)| k.trim()) == Some(ax.key.as_str())) {
            bail!("--set {s} and --grid {g} both set {}", ax.key);
        }
        axes.push(ax);
    }
    if a.branch.is_some() && a.hysteresis.is_none() {
        bail!("--branch needs --hysteresis KEY");
    }
    if let Some(b) = &a.branch {
        if b != "up" && b != "down" {
            bail!("--branch {b}: expected up or down");
        }
    }
    if let Some(hk) = &a.hysteresis {
        if a.set.iter().chain(a.grid.iter()).any(|s| s.trim_start().starts_with("init.from")) {
            bail!("--hysteresis {hk}: the down-sweep sets init.from itself; do not --set or --grid it");
        }
    }
    Ok(axes)
}

/// A shard `(I, N)`: the cases whose unit is `I` modulo `N`.
type Shard = (usize, usize);

/// The cases this invocation runs (`--case`, `--shard` or SLURM's array task, `--branch`), and
/// the shard.
fn select(a: &Args, plan: &Plan) -> Result<(Option<Shard>, Vec<usize>)> {
    let shard = match (&a.shard, a.case) {
        (Some(s), _) => Some(parse_shard(s, "--shard")?),
        (None, None) => shard_from_env()?,
        (None, Some(_)) => None,
    };
    let mut selected: Vec<usize> = match a.case {
        Some(k) => {
            if k >= plan.cases.len() {
                bail!("--case {k}: the sweep has cases 0..{} (see --list)", plan.cases.len() - 1);
            }
            vec![k]
        }
        None => {
            plan.cases.iter().filter(|c| shard.map(|(i, n)| c.unit % n == i).unwrap_or(true)).map(|c| c.index).collect()
        }
    };
    if let Some(b) = &a.branch {
        selected.retain(|&k| plan.cases[k].branch == *b);
    }

    Ok((shard, selected))
}

/// `--list`: the selected cases, their folders, states and starting states.
fn list(plan: &Plan, shard: Option<Shard>, selected: &[usize]) {
    let dir = &plan.dir;
    println!(
        "# {} cases in {}{}; {} selected",
        plan.cases.len(),
        dir.display(),
        shard.map(|(i, n)| format!(", shard {i}/{n}")).unwrap_or_default(),
        selected.len()
    );
    println!("# index\tunit\tbranch\tstate\tfolder\tstarts from");
    for &k in selected {
        let c = &plan.cases[k];
        println!(
            "{}\t{}\t{}\t{}\t{}\t{}",
            c.index,
            c.unit,
            c.branch,
            case_state(&plan.case_dir(c)).describe(),
            c.folder,
            c.init_from.as_deref().unwrap_or("-")
        );
    }
}

/// The threads per case: `--threads`, or the cores shared by `--jobs`; refused above the
/// cores.
fn threads_per_case(a: &Args) -> Result<usize> {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    if a.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let threads = a.threads.unwrap_or((cores / a.jobs).max(1));
    if threads == 0 {
        bail!("--threads must be at least 1");
    }
    if a.jobs * threads > cores {
        bail!(
            "--jobs {} x --threads {threads} = {} exceeds the {cores} cores; lower --jobs or --threads",
            a.jobs,
            a.jobs * threads
        );
    }
    Ok(threads)
}

pub fn main(a: Args) -> Result<()> {
    let axes = parse_axes(&a)?;
    let cases = build_cases(&axes, a.hysteresis.as_deref())?;
    let scene_abs = match &a.scene {
        Some(p) => Some(std::path::absolute(p).with_context(|| format!("{}", p.display()))?),
        None => None,
    };
    let dir = std::path::absolute(&a.out).with_context(|| format!("--out {}", a.out.display()))?;
    let plan = Plan { dir: dir.clone(), scene: scene_abs.clone(), set: a.set.clone(), cases };
    // Every case's scene is checked before anything runs (unknown keys, bad values).
    let base = match &plan.scene {
        Some(p) => Scene::from_file(p, &plan.set)?,
        None => Scene::builtin(&plan.set)?,
    };
    for c in &plan.cases {
        plan.scene_of(c)?;
    }
    let file = SweepFile {
        program: "lamina".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        command: "sweep".into(),
        scene: scene_abs.as_ref().map(|p| p.to_string_lossy().into_owned()),
        scene_hash: base.trajectory_hash(),
        set: a.set.clone(),
        grid: axes.clone(),
        hysteresis: a.hysteresis.clone(),
        cases: plan.cases.clone(),
        provenance: None,
    };
    let sweep_json = dir.join("sweep.json");
    let check_recorded = || -> Result<()> {
        if sweep_json.exists() {
            let old = SweepFile::read(&dir)?;
            if let Err(why) = old.extends(&file) {
                bail!(
                    "{} holds a different sweep: {why}. Into one folder, a sweep may only raise stop.t_max, change output.*, and add grid values; choose another --out",
                    sweep_json.display()
                );
            }
        }
        Ok(())
    };
    check_recorded()?;

    // Selection: --case, --shard, SLURM, --branch.
    let (shard, selected) = select(&a, &plan)?;

    if a.list {
        list(&plan, shard, &selected);
        return Ok(());
    }

    let threads = threads_per_case(&a)?;
    // The sweep folder's lock (created with the folder): exclusive for the whole sweep, so a
    // second sweep into this folder is refused; shared for a part of it (--shard, --case,
    // --branch: the array tasks of one sweep run at once), whose cases are each locked by their
    // own run. Held until the cases have been reaped.
    let whole = a.case.is_none() && shard.is_none() && a.branch.is_none();
    let lock = if whole { FolderLock::acquire(&dir) } else { FolderLock::acquire_shared(&dir) };
    let _lock = lock.map_err(|e| match e {
        FolderError::Locked { pid, .. } => anyhow::anyhow!(
            "{}: {} lamina sweep{} is running in this folder; two sweeps into one folder would run the same cases at once. Wait for it to end or stop it first",
            dir.display(),
            if whole { "another" } else { "a whole-folder" },
            pid.map(|p| format!(" (PID {p})")).unwrap_or_default(),
        ),
        e => e.into(),
    })?;
    check_recorded()?;
    refuse_stale_dependents(&plan)?;
    let mut file = file;
    let provenance = |ended: bool| {
        let mut p = lamina::provenance::Provenance::capture(ended);
        p.threads = threads;
        Some(p)
    };
    file.provenance = provenance(false);
    write_atomic(&sweep_json, serde_json::to_string_pretty(&file)?.as_bytes())?;
    let exe = std::env::current_exe().context("cannot find the lamina executable to run the cases")?;
    let interrupt = super::install_interrupt()?;
    let result = run_cases(&plan, &selected, &exe, a.jobs, threads, a.quiet, &interrupt);
    file.provenance = provenance(true);
    write_atomic(&sweep_json, serde_json::to_string_pretty(&file)?.as_bytes())?;
    result
}

/// What happened to one selected case in this invocation.
#[derive(Clone, Debug, PartialEq)]
enum Fate {
    Skipped(String),
    Ran(String),
    Error(String),
    NotRun(String),
    /// Stopped by the signal forwarded to it (resumable), or not started after the signal.
    Interrupted(String),
}

/// Send `sig` to a child (it stops after its current step, with a checkpoint).
fn forward(child: &Child, sig: usize) {
    #[cfg(unix)]
    // SAFETY: kill(2) on the PID of a child that has not been reaped yet (so not reused)
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig as libc::c_int);
    }
    #[cfg(not(unix))]
    let _ = (child, sig);
}

fn run_cases(
    plan: &Plan,
    selected: &[usize],
    exe: &Path,
    jobs: usize,
    threads: usize,
    quiet: bool,
    interrupt: &Arc<AtomicUsize>,
) -> Result<()> {
    let mut s = Scheduler::new(plan, selected, exe, jobs, threads, quiet);
    loop {
        // SIGINT / SIGTERM: forwarded once to every running case, none started after it
        let sig = interrupt.load(Ordering::SeqCst);
        if sig != 0 && s.forwarded == 0 {
            s.forward_signal(sig);
        }
        let (ready, changed) = s.classify();
        let started = s.start(ready);
        if s.running.is_empty() {
            if s.pending.is_empty() {
                break;
            }
            if started == 0 && !changed {
                // nothing can start: should not happen (chains end at finished or dropped cases)
                for k in s.pending.drain(..) {
                    s.fate.insert(k, Fate::NotRun("its starting state could not be run".into()));
                }
                break;
            }
            continue;
        }
        s.wait(interrupt);
    }
    s.display.finish();
    s.summary()
}

/// The cases of a sweep invocation as they run: those still to start (`pending`), the running
/// children, and the fate of each; at most `jobs` at a time, a hysteresis case after the case
/// whose state it starts from.
struct Scheduler<'p> {
    plan: &'p Plan,
    exe: &'p Path,
    jobs: usize,
    threads: usize,
    quiet: bool,
    by_folder: std::collections::HashMap<&'p str, usize>,
    fate: std::collections::BTreeMap<usize, Fate>,
    pending: Vec<usize>,
    running: Vec<(usize, Child, Instant)>,
    /// Progress: a line per event, and on a terminal a bar (cases done) with the counts.
    display: super::progress::Display,
    total: usize,
    done: usize,
    failed: usize,
    /// The signal forwarded to the running cases (0: none yet).
    forwarded: usize,
}

impl<'p> Scheduler<'p> {
    fn new(
        plan: &'p Plan,
        selected: &[usize],
        exe: &'p Path,
        jobs: usize,
        threads: usize,
        quiet: bool,
    ) -> Scheduler<'p> {
        let by_folder = plan.cases.iter().map(|c| (c.folder.as_str(), c.index)).collect();
        let mut fate = std::collections::BTreeMap::new();
        let mut pending: Vec<usize> = Vec::new();
        for &k in selected {
            match case_state(&plan.case_dir(&plan.cases[k])) {
                CaseState::Finished(_) if extendable(plan, &plan.cases[k]) => pending.push(k),
                CaseState::Finished(o) => {
                    fate.insert(k, Fate::Skipped(o));
                }
                _ => pending.push(k),
            }
        }
        let total = selected.len();
        let display = super::progress::Display::new(quiet);
        if !quiet {
            display.line(&format!(
                "lamina sweep: {} cases selected of {} ({} already finished), {} at a time x {threads} threads, in {}",
                total,
                plan.cases.len(),
                total - pending.len(),
                jobs,
                plan.dir.display()
            ));
        }
        let done = total - pending.len();
        Scheduler {
            plan,
            exe,
            jobs,
            threads,
            quiet,
            by_folder,
            fate,
            pending,
            running: Vec::new(),
            display,
            total,
            done,
            failed: 0,
            forwarded: 0,
        }
    }

    /// Forward `sig` to every running case; none is started after it.
    fn forward_signal(&mut self, sig: usize) {
        self.forwarded = sig;
        if !self.quiet {
            self.display.line(&format!(
                "lamina sweep: signal {sig}: stopping the {} running case(s) after their current step (each writes a checkpoint); run the same command again to continue",
                self.running.len()
            ));
        }
        for (_, child, _) in &self.running {
            forward(child, sig);
        }
        for k in self.pending.drain(..) {
            self.fate.insert(k, Fate::Interrupted("not started (the sweep was interrupted)".into()));
        }
    }

    /// The pending cases that can start now (their starting state has finished); those whose
    /// starting state failed or will not finish here are dropped. Returns the ready ones and
    /// whether any was dropped.
    fn classify(&mut self) -> (Vec<usize>, bool) {
        let plan = self.plan;
        let mut ready = Vec::new();
        let mut drop = Vec::new();
        for &k in &self.pending {
            let c = &plan.cases[k];
            let Some(dep) = &c.init_from else {
                ready.push(k);
                continue;
            };
            let dep_dir = plan.dir.join(dep);
            let dep_k = self.by_folder.get(dep.as_str()).copied();
            // a starting state whose run is still going (it may have written its final manifest
            // and not yet exited) is not ready until that run has been reaped
            // (or is still to be run here: a finished case continued to a raised stop.t_max)
            if dep_k.is_some_and(|d| self.running.iter().any(|r| r.0 == d) || self.pending.contains(&d)) {
                continue;
            }
            match case_state(&dep_dir) {
                CaseState::Finished(o) if o == "failed" => {
                    drop.push((k, Fate::NotRun(format!("its starting state {dep} failed"))));
                }
                CaseState::Finished(_) => ready.push(k),
                _ => {
                    let in_play = dep_k
                        .map(|d| self.pending.contains(&d) || self.running.iter().any(|r| r.0 == d))
                        .unwrap_or(false);
                    if !in_play {
                        drop.push((k, Fate::NotRun(format!("its starting state {dep} has not finished (not run by this invocation); run again after it"))));
                    }
                }
            }
        }
        let changed = !drop.is_empty();
        for (k, f) in drop {
            self.pending.retain(|&p| p != k);
            if !self.quiet {
                if let Fate::NotRun(m) = &f {
                    self.display.line(&format!("not run: {}: {m}", plan.cases[k].folder));
                }
            }
            self.fate.insert(k, f);
        }
        (ready, changed)
    }

    /// Start the `ready` cases while fewer than `jobs` run; returns how many started.
    fn start(&mut self, ready: Vec<usize>) -> usize {
        let plan = self.plan;
        let mut started = 0;
        for k in ready {
            if self.running.len() >= self.jobs {
                break;
            }
            let c = &plan.cases[k];
            let cdir = plan.case_dir(c);
            let resume = case_state(&cdir) == CaseState::Partial || extendable(plan, c);
            self.check_down_start(c);
            match spawn_case(plan, c, self.exe, self.threads, resume) {
                Ok(child) => {
                    if !self.quiet {
                        self.display.line(&format!(
                            "start {}{}",
                            c.folder,
                            if resume { " (resuming from its checkpoint)" } else { "" }
                        ));
                    }
                    if !self.quiet && c.init_from.is_some() {
                        let from = plan.case_sets(c).into_iter().find(|s| s.starts_with("init.from="));
                        if let Some(f) = from.filter(|f| f.contains(BOUNDED_FILE)) {
                            self.display.line(&format!(
                                "  {} starts from {}: its upper neighbour ran past stop.max_stretch, so from its last state within it",
                                c.folder,
                                &f["init.from=".len()..]
                            ));
                        }
                    }
                    self.running.push((k, child, Instant::now()));
                    let msg = format!(
                        "{}/{} cases done, {} running, {} failed",
                        self.done,
                        self.total,
                        self.running.len(),
                        self.failed
                    );
                    self.display.set(None, &msg);
                    self.pending.retain(|&p| p != k);
                    started += 1;
                }
                Err(e) => {
                    self.pending.retain(|&p| p != k);
                    self.fate.insert(k, Fate::Error(format!("{e:#}")));
                    self.done += 1;
                }
            }
        }
        started
    }

    /// The down-sweep's top case starts from an up case: say whether that state is stretched
    /// (a warning when it is not: the down branch may only repeat the up branch).
    fn check_down_start(&self, c: &CaseSpec) {
        let plan = self.plan;
        let Some(dep) = c.init_from.as_deref().filter(|d| d.starts_with("up/")) else { return };
        let CaseState::Finished(o) = case_state(&plan.dir.join(dep)) else { return };
        if o == "unbounded" {
            return;
        }
        let ext = final_extent(&plan.dir.join(dep));
        let at = ext.map(|(l, r)| format!(" at l = {l:.4} ({:.2} l_rest)", l / r)).unwrap_or_default();
        match ext {
            Some((l, r)) if o == "steady" && l >= STRETCHED_EXTENT * r => {
                if !self.quiet {
                    self.display.line(&format!(
                        "  the down-sweep's top case {} starts from {dep}, a stretched steady state{at}",
                        c.folder
                    ));
                }
            }
            _ => self.display.line(&format!(
                "warning: the down-sweep's top case {} starts from {dep}, which ended `{o}`{at}, not stretched \
                 (`unbounded`, or steady beyond {STRETCHED_EXTENT} l_rest): the down branch may only repeat the up \
                 branch; choose a top value past the critical point",
                c.folder
            )),
        }
    }

    /// Wait until a running case ends (or a signal arrives, to be forwarded), and record it.
    fn wait(&mut self, interrupt: &AtomicUsize) {
        let mut finished_any = false;
        while !finished_any {
            let mut i = 0;
            while i < self.running.len() {
                match self.running[i].1.try_wait() {
                    Ok(Some(status)) => {
                        let (k, _, t0) = self.running.swap_remove(i);
                        self.done += 1;
                        finished_any = true;
                        self.reaped(k, status, t0);
                    }
                    Ok(None) => i += 1,
                    Err(e) => {
                        let (k, _, _) = self.running.swap_remove(i);
                        self.done += 1;
                        finished_any = true;
                        self.fate.insert(k, Fate::Error(format!("waiting for the child: {e}")));
                    }
                }
            }
            if !finished_any {
                if self.forwarded == 0 && interrupt.load(Ordering::SeqCst) != 0 {
                    break; // forward it at the top of the loop
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }

    /// Case `k` ended with `status` (started at `t0`): its fate, from its manifest.
    fn reaped(&mut self, k: usize, status: std::process::ExitStatus, t0: Instant) {
        let c = &self.plan.cases[k];
        let cdir = self.plan.case_dir(c);
        let f = match case_state(&cdir) {
            CaseState::Finished(o) => Fate::Ran(o),
            _ if self.forwarded != 0 && status.code() == Some(128 + self.forwarded as i32) => {
                Fate::Interrupted("stopped by the signal, with a checkpoint (resumable)".into())
            }
            _ => Fate::Error(format!(
                "lamina run exited with {status} without a final outcome{} (see {})",
                last_error(&cdir).map(|e| format!(": {e}")).unwrap_or_default(),
                cdir.join("sweep.log").display()
            )),
        };
        if matches!(&f, Fate::Error(_)) || matches!(&f, Fate::Ran(o) if o == "failed") {
            self.failed += 1;
        }
        let (done, total, failed) = (self.done, self.total, self.failed);
        if !self.quiet {
            let l = read_last_l(&cdir).map(|l| format!(", l = {l:.4}")).unwrap_or_default();
            let counts = format!("[{done}/{total}, {} running, {failed} failed]", self.running.len());
            match &f {
                Fate::Ran(o) => self.display.line(&format!(
                    "{counts} {}: {o}{l} ({:.1} s){}",
                    c.folder,
                    t0.elapsed().as_secs_f64(),
                    // a failed run's reason, from its manifest
                    if o == "failed" {
                        failure_message(&cdir).map(|m| format!(": {m}")).unwrap_or_default()
                    } else {
                        String::new()
                    }
                )),
                Fate::Error(m) => self.display.line(&format!("{counts} {}: error: {m}", c.folder)),
                Fate::Interrupted(m) => self.display.line(&format!("{counts} {}: {m}", c.folder)),
                _ => {}
            }
        }
        let msg = format!("{done}/{total} cases done, {} running, {failed} failed", self.running.len());
        self.display.set(Some(done as f64 / total.max(1) as f64), &msg);
        self.fate.insert(k, f);
    }

    /// The summary line, and the exit: 128 + the signal after one, an error when a case did
    /// not finish cleanly.
    fn summary(&self) -> Result<()> {
        let plan = self.plan;
        let mut counts: std::collections::BTreeMap<String, usize> = std::collections::BTreeMap::new();
        let mut bad = Vec::new();
        for (k, f) in &self.fate {
            let key = match f {
                Fate::Skipped(o) => format!("{o} (finished before)"),
                Fate::Ran(o) => o.clone(),
                Fate::Error(_) => "error".into(),
                Fate::NotRun(_) => "not run".into(),
                Fate::Interrupted(_) => "interrupted".into(),
            };
            *counts.entry(key).or_default() += 1;
            match f {
                Fate::Ran(o) | Fate::Skipped(o) if o == "failed" => bad.push(format!(
                    "{}: failed{}",
                    plan.cases[*k].folder,
                    failure_message(&plan.case_dir(&plan.cases[*k])).map(|m| format!(": {m}")).unwrap_or_default()
                )),
                Fate::Error(m) | Fate::NotRun(m) => bad.push(format!("{}: {m}", plan.cases[*k].folder)),
                _ => {}
            }
        }
        let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
        let summary = if summary.is_empty() { "no case selected".to_string() } else { summary.join(", ") };
        println!("sweep {}: {summary}", plan.dir.display());
        if self.forwarded != 0 {
            self.display.line(&format!(
                "lamina sweep: interrupted by signal {}; every case folder is resumable: run the same command again to continue",
                self.forwarded
            ));
            std::process::exit(128 + self.forwarded as i32);
        }
        if !bad.is_empty() {
            bail!("{} of {} cases did not finish cleanly:\n  {}", bad.len(), self.total, bad.join("\n  "));
        }
        Ok(())
    }
}

/// The `message` of a case's manifest (why a failed run failed).
fn failure_message(dir: &Path) -> Option<String> {
    ManifestView::read(dir)?.message
}

fn read_last_l(dir: &Path) -> Option<f64> {
    Some(ManifestView::read(dir)?.last?.l)
}

fn spawn_case(plan: &Plan, c: &CaseSpec, exe: &Path, threads: usize, resume: bool) -> Result<Child> {
    let cdir = plan.case_dir(c);
    std::fs::create_dir_all(&cdir).with_context(|| format!("creating {}", cdir.display()))?;
    let log_path = cdir.join("sweep.log");
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    let log2 = log.try_clone().with_context(|| format!("opening {}", log_path.display()))?;
    let mut cmd = Command::new(exe);
    // the sweep's operator cache (its --fmm-cache, or the default it resolved), passed on
    // explicitly: the cases use the cache the sweep was told to use
    match lamina::model::mobility::fmm_disk_cache() {
        Some(c) => cmd.arg("--fmm-cache").arg(c.dir()),
        None => cmd.arg("--fmm-cache").arg("off"),
    };
    cmd.arg("run");
    if let Some(s) = &plan.scene {
        cmd.arg(s);
    }
    cmd.arg("--out").arg(&cdir).arg("--threads").arg(threads.to_string()).arg("--quiet");
    for s in plan.case_sets(c) {
        cmd.arg("--set").arg(s);
    }
    // A fresh start may overwrite the remains of a case killed before its first checkpoint
    // (--force deletes only lamina's files; sweep.log stays).
    cmd.arg(if resume { "--resume" } else { "--force" });
    // the case's command line first in its log: what ran, to rerun or inspect it by hand
    {
        use std::io::Write;
        let mut line = format!("# {}", exe.display());
        for a in cmd.get_args() {
            line.push(' ');
            line.push_str(&a.to_string_lossy());
        }
        writeln!(&log, "{line}").with_context(|| format!("writing {}", log_path.display()))?;
    }
    cmd.stdin(Stdio::null()).stdout(log).stderr(log2);
    // The child dies with the sweep: its own process group (a Ctrl-C at the terminal reaches
    // the sweep alone, which forwards it once), and on Linux SIGTERM when the sweep dies in
    // any way (kill -9 included), so that no case goes on writing unwatched, and a rerun
    // never meets a case still being written (the case's lock would refuse it anyway).
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        cmd.process_group(0);
        #[cfg(target_os = "linux")]
        {
            // SAFETY: getpid before the fork; prctl and getppid are async-signal-safe
            let parent = unsafe { libc::getpid() };
            unsafe {
                cmd.pre_exec(move || {
                    if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    // the sweep died between the fork and the prctl
                    if libc::getppid() != parent {
                        return Err(std::io::Error::other("the sweep exited"));
                    }
                    Ok(())
                });
            }
        }
    }
    cmd.spawn().with_context(|| format!("starting {} for {}", exe.display(), c.folder))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_inclusive_and_keep_their_decimals() {
        let g = parse_grid("ca=0.30:0.36:0.01").unwrap();
        assert_eq!(g.values, ["0.30", "0.31", "0.32", "0.33", "0.34", "0.35", "0.36"]);
        // 0.1 * 3 = 0.30000000000000004 and (0.7 - 0.1) / 0.2 = 2.9999999999999996
        assert_eq!(parse_grid("x=0.1:0.7:0.2").unwrap().values, ["0.1", "0.3", "0.5", "0.7"]);
        assert_eq!(parse_grid("x=0:1:0.3").unwrap().values, ["0.0", "0.3", "0.6", "0.9"]);
        assert_eq!(parse_grid("x=1e-5:3e-5:1e-5").unwrap().values, ["1e-5", "2e-5", "3e-5"]);
        assert_eq!(parse_grid("x=2:2:1").unwrap().values, ["2"]);
        assert_eq!(parse_grid("c=0,2e-5,1e-4").unwrap().values, ["0", "2e-5", "1e-4"]);
        for bad in
            ["ca", "ca=", "=1,2", "ca=1:2", "ca=1:0:0.1", "ca=0:1:0", "ca=0:1:-1", "ca=a:1:0.1", "ca=1,,2", "ca=1,1"]
        {
            assert!(parse_grid(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn product_names_and_hysteresis_chains() {
        let axes = [parse_grid("ca=0.30:0.32:0.01").unwrap(), parse_grid("c=0,2e-5").unwrap()];
        let cs = build_cases(&axes, None).unwrap();
        let names: Vec<&str> = cs.iter().map(|c| c.folder.as_str()).collect();
        assert_eq!(
            names,
            ["ca=0.30,c=0", "ca=0.30,c=2e-5", "ca=0.31,c=0", "ca=0.31,c=2e-5", "ca=0.32,c=0", "ca=0.32,c=2e-5"]
        );
        let hs = build_cases(&axes, Some("ca")).unwrap();
        assert_eq!(hs.len(), 12);
        let down: Vec<(&str, &str, usize)> = hs
            .iter()
            .filter(|c| c.branch == "down")
            .map(|c| (c.folder.as_str(), c.init_from.as_deref().unwrap(), c.unit))
            .collect();
        assert_eq!(
            down,
            [
                ("down/ca=0.32,c=0", "up/ca=0.32,c=0", 6),
                ("down/ca=0.32,c=2e-5", "up/ca=0.32,c=2e-5", 7),
                ("down/ca=0.31,c=0", "down/ca=0.32,c=0", 6),
                ("down/ca=0.31,c=2e-5", "down/ca=0.32,c=2e-5", 7),
                ("down/ca=0.30,c=0", "down/ca=0.31,c=0", 6),
                ("down/ca=0.30,c=2e-5", "down/ca=0.31,c=2e-5", 7),
            ]
        );
        assert!(build_cases(&axes, Some("kb")).is_err());
        let s = [parse_grid("sheet.shape=disc,square").unwrap()];
        assert!(build_cases(&s, Some("sheet.shape")).is_err());
        assert_eq!(safe_name("a/b c\"d"), "a_b_c_d");
        let clash = [parse_grid("name=a/b,a_b").unwrap()];
        assert!(build_cases(&clash, None).is_err());
    }

    #[test]
    fn shards_parse() {
        assert_eq!(parse_shard("1/4", "--shard").unwrap(), (1, 4));
        for bad in ["4/4", "1", "a/2", "0/0"] {
            assert!(parse_shard(bad, "--shard").is_err(), "{bad}");
        }
    }
}
