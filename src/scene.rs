//! Scenes: everything a run needs, read from TOML with a documented default for every key.
//!
//! Unknown keys are errors (`deny_unknown_fields`), so a typo never silently falls back to a
//! default. A scene file may be empty: it then means [`Scene::default`], which is also the built-in
//! scene of every command run without a scene file ([`Scene::builtin`]). Command-line overrides
//! (`--set key=value`, dotted keys, the value parsed as TOML or else taken as a string) are applied
//! to the parsed TOML before it is checked, so they obey the same rules as the file.
//!
//! Every key, its default and its meaning: [`KEYS`], printed by `lamina scene keys` and written
//! into `docs/scene-keys.md` (`lamina scene keys --markdown`; a test checks that the file is the
//! same text and that [`KEYS`] names every key of [`Scene`] with the code's default).
//!
//! ## Derived values
//! `sheet.resolution` (the shape's default), `hydro.kappa` (`kappa_lmin / l_min`), `time.dt` (the
//! paper's rule, capped for rk4) and `time.h_init` are derived from the rest mesh when not given
//! ([`Scene::resolve`]). A written scene (`--print-scene`, a run folder's `scene.toml`) holds every
//! input value, defaults and rules included (pinned, so that a later lamina with other defaults
//! reads the same scene; the shape's default `sheet.resolution` too), and the derived values only
//! as comments ([`Scene::to_toml`]); the resolved values are in the manifest. Rerunning a written scene reproduces the run bitwise; with
//! another `sheet.resolution` the derived values follow their rules. A derived value given beside
//! its given rule must agree with it on the mesh, else the scene is refused
//! ([`Scene::check_rules`]): `hydro.kappa` with `hydro.kappa_lmin`, and for rk4 `time.dt` with
//! `time.dt_factor` / `time.dt_max` (as the `scene.toml` of earlier versions held them). Given
//! alone, `hydro.kappa` and `time.dt` are fixed values.
//!
//! Output times never change the trajectory: steps are never shortened to meet them (rows and
//! frames between two steps are interpolated, see [`crate::run::driver`]), so `output.*` is left out
//! of the trajectory hash and may change on `--resume`. An output size estimate above 1 GB is
//! warned about, above 100 GB refused.

use crate::model::flow::{Flow, FlowKind};
use crate::model::mesh::{Mesh, Shape};
use crate::model::mobility::Backend;
use lamina_kernels::KernelSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The paper's `kappa l_min`.
pub const KAPPA_LMIN: f64 = 2.1842;

/// Default of `sheet.min_edge_ratio`: node pairs closer than this times the median edge are
/// refused. At 1e-3 such a mesh needs about 1000 times the steps of a clean one.
pub const MIN_EDGE_RATIO: f64 = 1e-3;

/// Errors in a scene: reading, parsing, unknown keys, out-of-range values.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The cause is in the message (not a `source`), so that `{:#}` does not print it twice.
    #[error("{path}: cannot read scene: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    #[error("{origin}: {msg}")]
    Parse { origin: String, msg: String },
    #[error("--set {0}: expected KEY=VALUE, e.g. --set ca=0.3 or --set flow.kind=biaxial")]
    Override(String),
    #[error("--set {key}: {msg}")]
    OverridePath { key: String, msg: String },
    #[error("scene: {0}")]
    Invalid(String),
}

/// A complete scene (see the module documentation for keys and defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    pub name: String,
    pub ca: f64,
    pub c: f64,
    pub kb: f64,
    pub sheet: SheetSpec,
    pub init: InitSpec,
    pub flow: FlowSpec,
    pub hydro: HydroSpec,
    pub time: TimeSpec,
    pub stop: StopSpec,
    pub output: OutputSpec,
    /// Where the values came from (not part of the scene's value: ignored by `==`, by
    /// serialization and so by the trajectory hash).
    #[serde(skip)]
    pub origin: Origin,
}

/// Bookkeeping of a [`Scene`]: the dotted keys its file and `--set` gave (whatever their value),
/// and the keys [`Scene::resolve`] derived from the mesh. [`Scene::to_toml`] writes every input
/// key, and the derived ones only as comments, so that a written scene read back is the same
/// input; [`Scene::check_rules`] refuses a given derived value that contradicts its given rule.
#[derive(Clone, Debug, Default)]
pub struct Origin {
    pub given: std::collections::BTreeSet<String>,
    pub derived: std::collections::BTreeSet<String>,
}

impl PartialEq for Origin {
    /// Always equal: two scenes with the same values are the same scene, however they were made.
    fn eq(&self, _: &Origin) -> bool {
        true
    }
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            name: String::new(),
            ca: 0.2,
            c: 0.0,
            kb: 1e-3,
            sheet: SheetSpec::default(),
            init: InitSpec::default(),
            flow: FlowSpec::default(),
            hydro: HydroSpec::default(),
            time: TimeSpec::default(),
            stop: StopSpec::default(),
            output: OutputSpec::default(),
            origin: Origin::default(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SheetSpec {
    pub shape: Shape,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resolution: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mesh: Option<PathBuf>,
    /// Default [`MIN_EDGE_RATIO`] (absent from the resolved scene unless given, so that the
    /// trajectory hashes of earlier runs stay valid).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_edge_ratio: Option<f64>,
}

impl Default for SheetSpec {
    fn default() -> Self {
        SheetSpec { shape: Shape::Disc, resolution: None, mesh: None, min_edge_ratio: None }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitSpec {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub from: Option<PathBuf>,
    pub stretch: [f64; 3],
    pub rotate: [f64; 3],
    pub noise: f64,
    pub seed: u64,
    /// Accept an `init.from` run that has not finished (its latest checkpoint); absent from the
    /// serialized scene unless true, so that the trajectory hashes of earlier runs stay valid.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub allow_unfinished: bool,
}

impl Default for InitSpec {
    fn default() -> Self {
        InitSpec { from: None, stretch: [1.0; 3], rotate: [0.0; 3], noise: 0.0, seed: 1, allow_unfinished: false }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowSpec {
    pub kind: FlowKind,
    pub rate: f64,
    pub recenter: bool,
}

impl Default for FlowSpec {
    fn default() -> Self {
        FlowSpec { kind: FlowKind::Planar, rate: 1.0, recenter: true }
    }
}

/// Which Green's function: the one kernel name of scenes (`hydro.kernel`) and of the command
/// line (`lamina eval --kernel`, `lamina fmm precompute --kernel`); its parameters live beside it
/// (`hydro.kappa`, `hydro.alpha`; `--kappa`, `--alpha`) and [`lamina_kernels::KernelSpec`] is
/// the pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum KernelKind {
    /// The singular Oseen tensor: `lamina eval` and the FMM only. A scene refuses it: a node
    /// has no self mobility under it (its `G(0)` is infinite).
    Oseen,
    /// The paper's regularized Stokeslet.
    Regularized,
    /// The Brinkmanlet between nodes, the regularized Stokeslet's self term.
    Brinkman,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HydroSpec {
    pub kernel: KernelKind,
    pub kappa_lmin: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kappa: Option<f64>,
    pub alpha: f64,
    pub backend: Backend,
    pub tol: f64,
}

impl Default for HydroSpec {
    fn default() -> Self {
        HydroSpec {
            kernel: KernelKind::Regularized,
            kappa_lmin: KAPPA_LMIN,
            kappa: None,
            alpha: 1.0,
            backend: Backend::Direct,
            tol: 1e-6,
        }
    }
}

/// Time integration method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Classical fixed-step fourth-order Runge-Kutta (the paper's).
    Rk4,
    /// Bogacki-Shampine 3(2), adaptive (PI controller).
    Bs32,
    /// Dormand-Prince 5(4), adaptive (PI controller).
    Dp54,
    /// Stiffly stable linearly implicit Rosenbrock-W (ROS34PW2), adaptive; elastic and bending
    /// response implicit (`crate::integrate::rosenbrock`).
    Imex,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeSpec {
    pub method: Method,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    pub dt_factor: f64,
    pub dt_max: f64,
    pub rtol: f64,
    pub atol: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub h_init: Option<f64>,
    /// `rk4` without `time.dt`: also cap the step at the explicit stability limit of the
    /// stiffest elastic/bending mode (`crate::integrate::explicit::stiffest_rate`); `false` keeps
    /// the paper's rule exactly.
    pub stability_limit: bool,
}

impl Default for TimeSpec {
    fn default() -> Self {
        TimeSpec {
            method: Method::Bs32,
            dt: None,
            dt_factor: 0.1,
            dt_max: 5e-4,
            rtol: 1e-6,
            atol: 1e-9,
            h_init: None,
            stability_limit: true,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StopSpec {
    pub t_max: f64,
    pub steady_tol: f64,
    pub steady_window: f64,
    pub max_stretch: f64,
}

impl Default for StopSpec {
    fn default() -> Self {
        StopSpec { t_max: 100.0, steady_tol: 1e-4, steady_window: 1.0, max_stretch: 20.0 }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    pub every: f64,
    pub frames_every: f64,
    pub checkpoint_every: f64,
    /// The frames' encoding: `zlib` (compressed binary, the default) or `ascii`.
    pub vtk_format: crate::io::vtk::VtkFormat,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec { every: 0.05, frames_every: 0.5, checkpoint_every: 1.0, vtk_format: Default::default() }
    }
}

/// One scene key of the reference ([`KEYS`]).
pub struct KeyDoc {
    /// Dotted key (`section.key`, or `key` at the top level).
    pub key: &'static str,
    /// The default of a key [`Scene::default`] leaves out (optional or derived keys), in words;
    /// `None`: the default is read from [`Scene::default`] (so it cannot drift).
    pub absent: Option<&'static str>,
    /// What it means: range, units, rules.
    pub meaning: &'static str,
}

const fn k(key: &'static str, meaning: &'static str) -> KeyDoc {
    KeyDoc { key, absent: None, meaning }
}

const fn opt(key: &'static str, absent: &'static str, meaning: &'static str) -> KeyDoc {
    KeyDoc { key, absent: Some(absent), meaning }
}

/// The key reference: every scene key in file order, its default and meaning. The one source of
/// `lamina scene keys` and `docs/scene-keys.md` ([`keys_text`], [`keys_markdown`]).
pub const KEYS: &[KeyDoc] = &[
    k("name", "free-form label, copied to the manifest"),
    k("ca", "capillary number Ca = eta epsdot a / G (> 0)"),
    k("c", "Yeoh cubic coefficient (0: neo-Hookean; >= 0)"),
    k("kb", "bending modulus K_B / (a^2 G) (>= 0); the dihedral constant is k_b = 3 sqrt(3)/2 K_B (Yu & Graham 2021, after Fedosov et al. 2010)"),
    k("sheet.shape", "disc (radius 1) | square (edge 2) | rectangle (1 x 2)"),
    opt("sheet.resolution", "the shape's: disc 20 rings (841 nodes), square 32, rectangle 16 cells", "mesh resolution (>= 1)"),
    opt("sheet.mesh", "none", "a Gmsh 4 ASCII or OBJ file instead of a generated shape (relative to the scene file); then sheet.shape and sheet.resolution must not be given"),
    opt("sheet.min_edge_ratio", "1e-3", "refuse a mesh with two nodes closer than this times its median edge (an unmerged crack, a tiny triangle: l_min sets kappa and the step); 0 accepts any mesh"),
    opt("init.from", "none", "start from that run's final state (its checkpoint.json; the same mesh, or the same shape at another resolution: interpolated); the run says which state it took"),
    opt("init.allow_unfinished", "false", "true: accept an init.from run that has not finished (killed, interrupted, running), starting from its latest checkpoint"),
    k("init.stretch", "scale x, y, z of the initial positions (first; each > 0)"),
    k("init.rotate", "then rotate, degrees, about x, then y, then z (fixed axes)"),
    k("init.noise", "then add a deterministic random displacement of this amplitude, in units of l_min (each component uniform in [-noise, noise]; >= 0)"),
    k("init.seed", "seed of that noise"),
    k("flow.kind", "planar [x,0,-z] | biaxial [x/2,y/2,-z] | uniaxial [-x/2,-y/2,z] | shear [y,0,0]"),
    k("flow.rate", "strain rate in units of epsdot (> 0)"),
    k("flow.recenter", "move the sheet's node centroid back to the origin after every step (the stagnation point is unstable: an off-centre sheet drifts away exponentially)"),
    k("hydro.kernel", "regularized (the paper's blob) | brinkman (screened, paper Sec. 3.3); oseen is for lamina eval only"),
    k("hydro.kappa_lmin", "kappa = kappa_lmin / l_min unless hydro.kappa is given (the paper's 2.1842)"),
    opt("hydro.kappa", "derived: hydro.kappa_lmin / l_min", "regularization parameter of the blob (also the Brinkman self term's); given alone, a fixed value (> 0)"),
    k("hydro.alpha", "Brinkman screening parameter (kernel = brinkman only; > 0)"),
    k("hydro.backend", "direct | fmm | auto (the FMM above the measured crossover)"),
    k("hydro.tol", "FMM relative tolerance, in (0, 0.1] (the FMM's own check; tighter than 1e-10 is refused)"),
    k("time.method", "bs32 (Bogacki-Shampine 3(2), adaptive) | dp54 (Dormand-Prince 5(4)) | imex (stiffly stable Rosenbrock-W ROS34PW2: its step does not shrink with the mesh) | rk4 (fixed step: the paper's)"),
    opt("time.dt", "derived: min(dt_factor Ca l_min, dt_max), for rk4 capped at 0.9 x its stability limit", "rk4 step (> 0)"),
    k("time.dt_factor", "the paper's step rule: dt = min(dt_factor Ca l_min, dt_max) (> 0)"),
    k("time.dt_max", "the rule's cap (> 0)"),
    k("time.rtol", "adaptive methods: relative error tolerance per node, |err_i| <= atol + rtol |x_i| (> 0)"),
    k("time.atol", "adaptive methods: absolute error tolerance (>= 0)"),
    opt("time.h_init", "derived: time.dt", "adaptive methods only (an error with rk4): first trial step (> 0)"),
    k("time.stability_limit", "rk4 without time.dt: cap the step at 0.9 x the explicit stability limit of the stiffest elastic/bending mode; false keeps the paper's rule"),
    k("stop.t_max", "end time (> 0)"),
    k("stop.steady_tol", "steady when the largest node speed relative to the imposed flow at the sheet's size is below this (0 disables) ..."),
    k("stop.steady_window", "... and l changed by less than steady_tol (relative) over this time, and no symmetry measure (mirror_x/y/z, lz/l) grew by more than that"),
    k("stop.max_stretch", "outcome unbounded once l exceeds max_stretch * l_rest (the rest mesh's extent along the flow's axis); > 1"),
    k("output.every", "observables.csv row interval, time units (> 0)"),
    k("output.frames_every", "ParaView frame interval (0: first and last only)"),
    k("output.checkpoint_every", "checkpoint interval (0: at the end only; a run killed by kill -9 or a crash then cannot be resumed)"),
    k("output.vtk_format", "frame encoding: zlib (compressed binary, VTK's vtkZLibDataCompressor) | ascii (text)"),
];

/// The default of a key as a scene file writes it (from [`Scene::default`]), or its
/// [`KeyDoc::absent`] text.
pub fn key_default(doc: &KeyDoc) -> String {
    if let Some(a) = doc.absent {
        return a.to_string();
    }
    toml::Table::try_from(Scene::default())
        .ok()
        .and_then(|t| at(&t, doc.key).map(value_text))
        .unwrap_or_else(|| "(missing)".into())
}

/// The key reference as plain text (`lamina scene keys`).
pub fn keys_text() -> String {
    let mut s = String::from("Scene keys (TOML; `--set key=value` on the command line). Unknown keys are errors.\n");
    let mut section = "";
    for d in KEYS {
        let sec = d.key.split_once('.').map(|(s, _)| s).unwrap_or("");
        if sec != section {
            s.push_str(&format!("\n[{sec}]\n"));
            section = sec;
        }
        s.push_str(&format!("  {} = {}\n      {}\n", d.key, key_default(d), d.meaning));
    }
    s
}

/// The key reference as Markdown (`docs/scene-keys.md`, `lamina scene keys --markdown`).
pub fn keys_markdown() -> String {
    let mut s = String::from(
        "# Scene keys\n\nGenerated by `lamina scene keys --markdown` from `lamina::scene::KEYS` (a test checks that \
         this file is its output). A scene is TOML; each key can also be given as `--set key=value`. Unknown keys \
         are errors; an empty scene is the default scene. Units: lengths in the sheet's size `a`, time in `1/epsdot`, \
         stresses in the shear modulus `G`.\n\n| key | default | meaning |\n|---|---|---|\n",
    );
    for d in KEYS {
        s.push_str(&format!(
            "| `{}` | `{}` | {} |\n",
            d.key,
            key_default(d).replace('|', "\\|"),
            d.meaning.replace('|', "\\|")
        ));
    }
    s
}

/// Parse one `KEY=VALUE` override into a dotted key and a TOML value (a bare word that is not
/// valid TOML, such as `biaxial`, is taken as a string).
pub fn parse_override(s: &str) -> Result<(Vec<String>, toml::Value), SceneError> {
    let (k, v) = s.split_once('=').ok_or_else(|| SceneError::Override(s.to_string()))?;
    let key: Vec<String> = k.trim().split('.').map(|p| p.trim().to_string()).collect();
    if key.iter().any(|p| p.is_empty()) {
        return Err(SceneError::Override(s.to_string()));
    }
    let v = v.trim();
    let value = match toml::from_str::<toml::Table>(&format!("v = {v}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(v.to_string())),
        Err(_) => toml::Value::String(v.to_string()),
    };
    Ok((key, value))
}

/// Set a dotted key in a TOML table, creating intermediate tables.
fn set_path(table: &mut toml::Table, key: &[String], value: toml::Value, raw: &str) -> Result<(), SceneError> {
    let (last, head) = key.split_last().expect("non-empty key");
    let mut t = table;
    for part in head {
        let entry = t.entry(part.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(tt) => tt,
            _ => {
                return Err(SceneError::OverridePath {
                    key: raw.to_string(),
                    msg: format!("`{part}` is a value, not a section"),
                })
            }
        };
    }
    t.insert(last.clone(), value);
    Ok(())
}

/// The dotted keys of a table's leaves (values and arrays; a section is not a leaf).
fn leaf_keys(table: &toml::Table, prefix: &str, out: &mut std::collections::BTreeSet<String>) {
    for (k, v) in table {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(t) => leaf_keys(t, &key, out),
            _ => {
                out.insert(key);
            }
        }
    }
}

/// The value at a dotted key of a table.
fn at<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let mut v = table.get(parts.next()?)?;
    for p in parts {
        v = v.as_table()?.get(p)?;
    }
    Some(v)
}

/// A TOML value as one line (strings quoted with the escapes TOML and JSON share).
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => serde_json::to_string(s).unwrap_or_else(|_| format!("{s:?}")),
        toml::Value::Array(a) => format!("[{}]", a.iter().map(value_text).collect::<Vec<_>>().join(", ")),
        // shortest round-trip decimals, exponent form for the small and the large (`1e-9`)
        toml::Value::Float(f) if f.is_nan() => "nan".into(),
        toml::Value::Float(f) if f.is_infinite() => (if *f > 0.0 { "inf" } else { "-inf" }).into(),
        toml::Value::Float(f) if *f != 0.0 && !(1e-4..1e15).contains(&f.abs()) => format!("{f:e}"),
        toml::Value::Float(f) if f.fract() == 0.0 => format!("{f:.1}"),
        toml::Value::Float(f) => format!("{f}"),
        other => other.to_string(),
    }
}

/// How [`Scene::resolve`] derives a key, for the comment beside it in a written scene.
/// The derived key a rule key derives (`hydro.kappa_lmin` -> `hydro.kappa`; `time.dt_factor`,
/// `time.dt_max` -> `time.dt`): where the derived key is given, its rule is not used.
fn rule_of(key: &str) -> Option<&'static str> {
    match key {
        "hydro.kappa_lmin" => Some("hydro.kappa"),
        "time.dt_factor" | "time.dt_max" => Some("time.dt"),
        _ => None,
    }
}

fn derivation(key: &str) -> &'static str {
    match key {
        "sheet.resolution" => "the shape's default",
        "hydro.kappa" => "hydro.kappa_lmin / l_min",
        "time.dt" => "min(time.dt_factor * ca * l_min, time.dt_max), for rk4 capped at its stability limit",
        "time.h_init" => "time.dt",
        _ => "the mesh",
    }
}

/// Paths inside a scene file are relative to the file's folder.
fn rebase_paths(table: &mut toml::Table, base: &Path) {
    for (section, key) in [("init", "from"), ("sheet", "mesh")] {
        if let Some(toml::Value::Table(t)) = table.get_mut(section) {
            if let Some(toml::Value::String(p)) = t.get_mut(key) {
                let pb = PathBuf::from(&*p);
                if pb.is_relative() && !base.as_os_str().is_empty() {
                    *p = base.join(pb).to_string_lossy().into_owned();
                }
            }
        }
    }
}

impl Scene {
    /// Parse a scene from TOML text (`origin` names it in messages), apply overrides, check it.
    pub fn from_toml_str(text: &str, origin: &str, overrides: &[String]) -> Result<Scene, SceneError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| SceneError::Parse { origin: origin.to_string(), msg: e.to_string() })?;
        Self::from_table(table, origin, overrides)
    }

    fn from_table(mut table: toml::Table, origin: &str, overrides: &[String]) -> Result<Scene, SceneError> {
        for o in overrides {
            let (key, value) = parse_override(o)?;
            set_path(&mut table, &key, value, o)?;
        }
        let what = if overrides.is_empty() { origin.to_string() } else { format!("{origin} with --set overrides") };
        let mut given = std::collections::BTreeSet::new();
        leaf_keys(&table, "", &mut given);
        let mut scene: Scene = Scene::deserialize(toml::Value::Table(table))
            .map_err(|e| SceneError::Parse { origin: what.clone(), msg: e.to_string().trim_end().to_string() })?;
        scene.origin.given = given;
        // range errors name the scene they come from
        scene.validate().map_err(|e| match e {
            SceneError::Invalid(msg) => SceneError::Invalid(format!("{what}: {msg}")),
            e => e,
        })?;
        Ok(scene)
    }

    /// Read a scene file (paths inside are taken relative to its folder), apply overrides, check.
    pub fn from_file(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io { path: path.to_path_buf(), err: e })?;
        let origin = path.display().to_string();
        let mut table: toml::Table =
            toml::from_str(&text).map_err(|e| SceneError::Parse { origin: origin.clone(), msg: e.to_string() })?;
        rebase_paths(&mut table, path.parent().unwrap_or(Path::new("")));
        Self::from_table(table, &origin, overrides)
    }

    /// The built-in scene of `lamina run` (and `steady`, `continue`, `sweep`) without a scene
    /// file: [`Scene::default`], exactly what an empty scene file gives (the paper's disc, 20
    /// rings, at Ca = 0.2 in planar extension), with the overrides.
    pub fn builtin(overrides: &[String]) -> Result<Scene, SceneError> {
        Self::from_table(toml::Table::new(), "built-in scene", overrides)
    }

    /// Check ranges; messages name the key.
    pub fn validate(&self) -> Result<(), SceneError> {
        fn pos(key: &str, v: f64) -> Result<(), SceneError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SceneError::Invalid(format!("{key} must be finite and > 0, got {v}")))
            }
        }
        fn nonneg(key: &str, v: f64) -> Result<(), SceneError> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(SceneError::Invalid(format!("{key} must be finite and >= 0, got {v}")))
            }
        }
        pos("ca", self.ca)?;
        nonneg("c", self.c)?;
        nonneg("kb", self.kb)?;
        if let Some(r) = self.sheet.resolution {
            if r == 0 {
                return Err(SceneError::Invalid("sheet.resolution must be at least 1".into()));
            }
        }
        if let Some(m) = &self.sheet.mesh {
            if let Some(r) = self.sheet.resolution {
                return Err(SceneError::Invalid(format!(
                    "sheet.resolution = {r} cannot be used with sheet.mesh = {} (the mesh file sets the resolution); remove one",
                    m.display()
                )));
            }
            if self.sheet.shape != SheetSpec::default().shape {
                return Err(SceneError::Invalid(format!(
                    "sheet.shape = \"{}\" cannot be used with sheet.mesh = {} (the mesh file sets the shape); remove one",
                    self.sheet.shape,
                    m.display()
                )));
            }
        }
        if let Some(r) = self.sheet.min_edge_ratio {
            nonneg("sheet.min_edge_ratio", r)?;
        }
        if self.time.method == Method::Rk4 {
            if let Some(h) = self.time.h_init {
                return Err(SceneError::Invalid(format!(
                    "time.h_init = {h} applies to the adaptive methods (bs32, dp54, imex) only; rk4 takes fixed steps of time.dt"
                )));
            }
        }
        for (i, s) in self.init.stretch.iter().enumerate() {
            pos(&format!("init.stretch[{i}]"), *s)?;
        }
        for (i, a) in self.init.rotate.iter().enumerate() {
            if !a.is_finite() {
                return Err(SceneError::Invalid(format!("init.rotate[{i}] must be finite, got {a}")));
            }
        }
        nonneg("init.noise", self.init.noise)?;
        pos("flow.rate", self.flow.rate)?;
        pos("hydro.kappa_lmin", self.hydro.kappa_lmin)?;
        if let Some(k) = self.hydro.kappa {
            pos("hydro.kappa", k)?;
        }
        pos("hydro.alpha", self.hydro.alpha)?;
        if self.hydro.kernel == KernelKind::Oseen {
            return Err(SceneError::Invalid(
                "hydro.kernel = \"oseen\": the singular Oseen tensor gives a node no self mobility (G(0) is infinite); use \"regularized\" (the paper's) or \"brinkman\"".into(),
            ));
        }
        // the one tolerance check, shared with the FMM and `lamina eval`
        lamina_fmm::validate_tolerance(self.hydro.tol).map_err(|e| SceneError::Invalid(format!("hydro.tol: {e}")))?;
        if let Some(dt) = self.time.dt {
            pos("time.dt", dt)?;
        }
        pos("time.dt_factor", self.time.dt_factor)?;
        pos("time.dt_max", self.time.dt_max)?;
        pos("time.rtol", self.time.rtol)?;
        nonneg("time.atol", self.time.atol)?;
        if let Some(h) = self.time.h_init {
            pos("time.h_init", h)?;
        }
        pos("stop.t_max", self.stop.t_max)?;
        nonneg("stop.steady_tol", self.stop.steady_tol)?;
        nonneg("stop.steady_window", self.stop.steady_window)?;
        if !(self.stop.max_stretch.is_finite() && self.stop.max_stretch > 1.0) {
            return Err(SceneError::Invalid(format!(
                "stop.max_stretch must be finite and > 1, got {}",
                self.stop.max_stretch
            )));
        }
        pos("output.every", self.output.every)?;
        nonneg("output.frames_every", self.output.frames_every)?;
        nonneg("output.checkpoint_every", self.output.checkpoint_every)?;
        Ok(())
    }

    /// Build the rest mesh the scene names.
    pub fn build_mesh(&self) -> Result<Mesh, crate::model::mesh::MeshError> {
        let mesh = match &self.sheet.mesh {
            Some(p) => Mesh::from_file(p)?,
            None => Mesh::generate(self.sheet.shape, self.resolution())?,
        };
        mesh.validate()?;
        Ok(mesh)
    }

    /// The mesh resolution (the shape's default unless given).
    pub fn resolution(&self) -> usize {
        self.sheet.resolution.unwrap_or_else(|| self.sheet.shape.default_resolution())
    }

    /// Fill every derived default from the rest mesh's `l_min`: resolution, `kappa`, `dt`, `h_init`
    /// (recorded in [`Origin::derived`], so that [`Scene::to_toml`] writes them as comments only);
    /// make `init.from` and `sheet.mesh` absolute.
    /// The result is what the manifest records ("fully resolved").
    pub fn resolve(&mut self, l_min: f64) {
        // paths become absolute, so the resolved scene (and its hash) reads the same from anywhere
        for p in [&mut self.init.from, &mut self.sheet.mesh].into_iter().flatten() {
            if p.is_relative() {
                if let Ok(a) = std::path::absolute(&*p) {
                    *p = a;
                }
            }
        }
        let derived = &mut self.origin.derived;
        if self.sheet.mesh.is_none() && self.sheet.resolution.is_none() {
            self.sheet.resolution = Some(self.sheet.shape.default_resolution());
            derived.insert("sheet.resolution".into());
        }
        if self.hydro.kappa.is_none() {
            self.hydro.kappa = Some(self.hydro.kappa_lmin / l_min);
            derived.insert("hydro.kappa".into());
        }
        let paper_dt = (self.time.dt_factor * self.ca * l_min).min(self.time.dt_max);
        if self.time.dt.is_none() {
            self.time.dt = Some(paper_dt);
            derived.insert("time.dt".into());
        }
        if self.time.method != Method::Rk4 && self.time.h_init.is_none() {
            self.time.h_init = Some(self.time.dt.unwrap_or(paper_dt));
            derived.insert("time.h_init".into());
        }
    }

    /// The paper's step rule `min(time.dt_factor * ca * l_min, time.dt_max)` (before the rk4
    /// stability cap of the run driver).
    pub fn paper_dt(&self, l_min: f64) -> f64 {
        (self.time.dt_factor * self.ca * l_min).min(self.time.dt_max)
    }

    /// Whether the scene sets `key` itself: its file or `--set` gave it, or its value differs from
    /// the default (a scene built in code).
    pub fn sets(&self, key: &str) -> bool {
        if self.origin.given.contains(key) {
            return true;
        }
        let (Ok(mine), Ok(default)) = (toml::Table::try_from(self), toml::Table::try_from(Scene::default())) else {
            return true;
        };
        at(&mine, key) != at(&default, key)
    }

    /// Refuse a given derived value that contradicts its given rule on this mesh (`l_min`):
    /// `hydro.kappa` beside `hydro.kappa_lmin` (a scene.toml written by lamina before the written
    /// scene left the derived values out held both; reused with another mesh it would silently
    /// keep the old blob). Call before [`Scene::resolve`]. Given alone, `hydro.kappa` is a fixed
    /// kappa, as documented. (The rk4 step's rule needs the stability cap: the run driver checks
    /// `time.dt` against `time.dt_factor` / `time.dt_max` the same way.)
    pub fn check_rules(&self, l_min: f64) -> Result<(), SceneError> {
        if let Some(k) = self.hydro.kappa {
            if self.sets("hydro.kappa_lmin") {
                let rule = self.hydro.kappa_lmin / l_min;
                if !agrees(k, rule) {
                    return Err(SceneError::Invalid(format!(
                        "hydro.kappa = {k} and hydro.kappa_lmin = {} disagree on this mesh: the rule gives kappa = \
                         kappa_lmin / l_min = {rule} (l_min = {l_min}). A scene.toml or --print-scene output of an \
                         earlier lamina held the resolved kappa beside its rule, so another sheet.resolution would \
                         keep the old blob. Remove hydro.kappa to follow the rule (kappa scales with the mesh), or \
                         hydro.kappa_lmin to fix kappa",
                        self.hydro.kappa_lmin
                    )));
                }
            }
        }
        Ok(())
    }

    /// The kernel (after [`Scene::resolve`]; before it, `kappa` falls back to `kappa_lmin`).
    pub fn kernel(&self) -> KernelSpec {
        let kappa = self.hydro.kappa.unwrap_or(self.hydro.kappa_lmin);
        match self.hydro.kernel {
            KernelKind::Oseen => KernelSpec::Oseen,
            KernelKind::Regularized => KernelSpec::Regularized { kappa },
            KernelKind::Brinkman => KernelSpec::Brinkman { alpha: self.hydro.alpha, self_kappa: kappa },
        }
    }

    /// The imposed flow.
    pub fn flow(&self) -> Flow {
        Flow::new(self.flow.kind, self.flow.rate)
    }

    /// The constitutive law.
    pub fn law(&self) -> crate::model::material::Law {
        if self.c == 0.0 {
            crate::model::material::Law::NeoHookean
        } else {
            crate::model::material::Law::Yeoh { c: self.c }
        }
    }

    /// The scene as TOML text (for `--print-scene` and the run folder's `scene.toml`): every
    /// input key with its value, defaults included (marked `# default`, and the shape's default
    /// `sheet.resolution`), so that a later lamina with other defaults reads the same scene; the
    /// values [`Scene::resolve`] derived from the mesh (`hydro.kappa`, `time.dt`, `time.h_init`)
    /// only as comments naming their rule, so that with another mesh they follow their rules;
    /// and a default rule whose derived value is given (`hydro.kappa_lmin` beside a fixed
    /// `hydro.kappa`) as a comment, since it is not used. Read back, the text is the same input.
    /// The resolved values are in the manifest (`manifest.json`, `scene`).
    pub fn to_toml(&self) -> String {
        let (Ok(mine), Ok(default)) = (toml::Table::try_from(self), toml::Table::try_from(Scene::default())) else {
            return toml::to_string(self).unwrap_or_else(|e| format!("# cannot write scene as TOML: {e}\n"));
        };
        // the keys in the order of the struct, then any the defaults lack (the optional ones)
        let order_text = toml::to_string(&Scene::default()).unwrap_or_default();
        let mut sections: Vec<(String, Vec<String>)> = vec![(String::new(), Vec::new())];
        for line in order_text.lines() {
            if let Some(sec) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                sections.push((sec.to_string(), Vec::new()));
            } else if let Some((k, _)) = line.split_once(" = ") {
                sections.last_mut().expect("non-empty").1.push(k.to_string());
            }
        }
        let mut out = String::from(
            "# lamina scene. Every input value, defaults included (marked `# default`: pinned, so this file means\n\
             # the same to a later lamina); commented out: the values derived from this mesh (read back, their\n\
             # rules derive them again, so another sheet.resolution gets its own; a run records the resolved\n\
             # values in manifest.json), and rules a given value overrides. Every key: `lamina scene keys`\n\
             # (docs/scene-keys.md).\n",
        );
        out.push_str(&format!("# written by {}\n", crate::provenance::header_line()));
        for (sec, keys) in &mut sections {
            let table = if sec.is_empty() { Some(&mine) } else { mine.get(sec.as_str()).and_then(|v| v.as_table()) };
            let Some(table) = table else { continue };
            for k in table.keys() {
                if !table[k].is_table() && !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
            if !sec.is_empty() {
                out.push_str(&format!("\n[{sec}]\n"));
            }
            for k in keys.iter() {
                let Some(v) = table.get(k) else { continue };
                let key = if sec.is_empty() { k.clone() } else { format!("{sec}.{k}") };
                let line = format!("{k} = {}", value_text(v));
                let is_default = at(&mine, &key) == at(&default, &key);
                let unused_rule = rule_of(&key).filter(|d| {
                    !self.origin.derived.contains(*d) && at(&mine, d).is_some() && !self.origin.given.contains(&key)
                });
                if key == "sheet.resolution" && self.origin.derived.contains(&key) {
                    // the shape's default resolution, pinned like every other default
                    out.push_str(&format!("{line}   # default for this shape\n"));
                } else if self.origin.derived.contains(&key) {
                    out.push_str(&format!("# {line}   # derived: {}\n", derivation(&key)));
                } else if let Some(d) = unused_rule.filter(|_| is_default) {
                    out.push_str(&format!("# {line}   # unused: {d} is given\n"));
                } else if is_default {
                    out.push_str(&format!("{line}   # default\n"));
                } else {
                    out.push_str(&format!("{line}\n"));
                }
            }
        }
        out
    }

    /// A 64-bit FNV-1a hash of the scene that identifies a trajectory: every key except
    /// `stop.*` and `output.*` (so a run can be resumed with a larger `t_max`) and `name`.
    pub fn trajectory_hash(&self) -> String {
        let mut s = self.clone();
        s.name = String::new();
        s.stop = StopSpec::default();
        s.output = OutputSpec::default();
        let text = serde_json::to_string(&s).unwrap_or_default();
        format!("{:016x}", fnv1a(text.as_bytes()))
    }
}

/// Two values of one derived quantity agree to round-off (a written value read back, or computed
/// by the same rule).
fn agrees(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// Whether a given `time.dt` agrees with its rule value (see [`Scene::check_rules`]).
pub fn dt_agrees(dt: f64, rule: f64) -> bool {
    agrees(dt, rule)
}

/// 64-bit FNV-1a.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}
