//! Run folders and the run driver.
//!
//! ## A run folder
//! * `scene.toml`: the fully resolved scene (every default filled in, `kappa` and `dt` computed);
//!   `lamina run --resume --out DIR` reads it when no scene is given.
//! * `manifest.json`: program and version, the resolved scene and its hash, thread count, the
//!   mesh quality, the kernel, wall time, the last observables, `status` (`"running"` while the
//!   run goes, `"finished"` at the end) and `outcome` (`"steady" | "unbounded" | "t_max" |
//!   "failed"`, `null` while running) with a `message`. Written at the start, rewritten at
//!   every checkpoint and at the end.
//! * `observables.csv`: one row per output time (see [`crate::observables`] for the columns).
//! * `sheet.pvd` + `frames/frame_NNNNN.vtp`: a ParaView time series (ASCII VTK PolyData) with
//!   node `velocity` and `force` (on the fluid) and per-triangle `stretch1 >= stretch2` (principal
//!   stretches) and `area_ratio`.
//! * `checkpoint.json`: positions (shortest round-trip decimals, so bitwise exact), time, step
//!   counters, the adaptive stepper's state, the output counters, the scene's trajectory hash
//!   and a hash of the rest mesh; written atomically every `output.checkpoint_every` and at the
//!   end (also after a failure: then it holds the last good state).
//!
//! ## Rules
//! * A missing output folder is created. An existing non-empty one is refused unless `--resume`
//!   (continue from its checkpoint; the scene must have the same trajectory hash, i.e. be equal
//!   except for `name`, `stop.*` and `output.*`) or `--force` (its lamina files are deleted first;
//!   other files are left alone). The folder is checked for writing before anything runs.
//! * `init.from = "DIR"` starts a new run (at t = 0) from DIR's `checkpoint.json` (its final state
//!   once DIR has finished); the rest meshes must be identical.
//!
//! ## Stop criteria (checked at every output time)
//! * `steady`: `resid < stop.steady_tol` (the largest node speed relative to the mean node
//!   velocity, over `rate * R_max`; so uniform translation does not count), and `l` changed by
//!   less than `steady_tol` relative over the last `stop.steady_window` (needs that much run time).
//!   A rotating sheet (shear) is never steady and ends at `t_max`.
//! * `unbounded`: `l > stop.max_stretch * l_rest`, `l_rest` the rest mesh's extent along the axis.
//! * `t_max`: the end time.
//! * `failed`: a non-finite value, an inverted or degenerate triangle, an unstable fixed step, or
//!   an adaptive step size underflow. Everything written so far is kept; the final frame and the
//!   checkpoint hold the last good state and the manifest the message.

use crate::mesh::Mesh;
use crate::mobility::{build_mobility, Mobility};
use crate::observables::{self, Observables};
use crate::scene::{fnv1a, Method, Scene};
use crate::sim::{Erk, Rk4, SimError, Simulation, Stepper, System, BS32, DP54};
use crate::Vec3;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Setup errors (before a run starts) and I/O errors while it runs.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    #[error("hydrodynamics: {0}")]
    Mobility(#[from] crate::mobility::MobilityError),
    #[error("setting up the sheet: {0}")]
    Setup(#[from] SimError),
    #[error("{path}: {msg}")]
    Folder { path: PathBuf, msg: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {msg}")]
    Checkpoint { path: PathBuf, msg: String },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io { path: path.to_path_buf(), source }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Steady,
    Unbounded,
    TMax,
    Failed,
}

impl Outcome {
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Steady => "steady",
            Outcome::Unbounded => "unbounded",
            Outcome::TMax => "t_max",
            Outcome::Failed => "failed",
        }
    }
}

/// Options of a run that are not part of the scene.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub out: PathBuf,
    pub resume: bool,
    pub force: bool,
}

/// What a run reports as it goes.
pub enum Progress<'a> {
    /// Set up; integrating from `t0` to `t_max`.
    Start { t0: f64, t_max: f64, n_nodes: usize, describe: &'a str },
    /// An output row was written.
    Row(&'a Observables),
    /// A checkpoint was written.
    Checkpoint(&'a Observables),
}

/// The end of a run.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    pub outcome: Outcome,
    pub message: String,
    pub out: PathBuf,
    pub t: f64,
    pub steps: u64,
    pub rejected_steps: u64,
    pub wall_time_s: f64,
    pub last: Observables,
}

/// The manifest (`manifest.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    pub program: String,
    pub version: String,
    pub status: String,
    pub outcome: Option<Outcome>,
    pub message: String,
    pub scene: Scene,
    pub scene_hash: String,
    pub mesh_hash: String,
    pub threads: usize,
    pub kernel: String,
    pub n_nodes: usize,
    pub n_tris: usize,
    pub mesh: serde_json::Value,
    pub l_min: f64,
    pub l_rest: f64,
    /// Wall time of this invocation.
    pub wall_time_s: f64,
    /// Wall time of all invocations (resumed runs add up).
    pub wall_time_total_s: f64,
    pub started_unix: u64,
    pub resumed: u32,
    pub t: f64,
    pub steps: u64,
    pub rejected_steps: u64,
    pub last: Option<Observables>,
}

/// The checkpoint (`checkpoint.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    pub format: String,
    pub version: u32,
    pub scene_hash: String,
    pub mesh_hash: String,
    pub t: f64,
    pub steps: u64,
    pub rejected_steps: u64,
    /// Adaptive stepper: next trial step and controller memory.
    pub h: f64,
    pub err_prev: f64,
    pub next_row: u64,
    pub next_frame: u64,
    pub next_checkpoint: u64,
    pub frames: Vec<(f64, String)>,
    pub l_history: Vec<(f64, f64)>,
    pub finished: bool,
    pub x: Vec<Vec3>,
}

pub const CHECKPOINT_FORMAT: &str = "lamina-checkpoint";

/// A hash of the rest mesh (node coordinates' bits and triangles).
pub fn mesh_hash(mesh: &Mesh) -> String {
    let mut bytes = Vec::with_capacity(mesh.nodes.len() * 24 + mesh.tris.len() * 24);
    for p in &mesh.nodes {
        for c in p {
            bytes.extend_from_slice(&c.to_bits().to_le_bytes());
        }
    }
    for t in &mesh.tris {
        for i in t {
            bytes.extend_from_slice(&(*i as u64).to_le_bytes());
        }
    }
    format!("{:016x}", fnv1a(&bytes))
}

/// Read `DIR/checkpoint.json` (or a checkpoint file given directly).
pub fn read_checkpoint(dir_or_file: &Path) -> Result<Checkpoint, RunError> {
    let path = if dir_or_file.is_dir() { dir_or_file.join("checkpoint.json") } else { dir_or_file.to_path_buf() };
    let text = std::fs::read_to_string(&path).map_err(|e| RunError::Checkpoint {
        path: path.clone(),
        msg: format!("cannot read checkpoint ({e}); is this a lamina run folder?"),
    })?;
    let ck: Checkpoint = serde_json::from_str(&text)
        .map_err(|e| RunError::Checkpoint { path: path.clone(), msg: format!("not a valid checkpoint: {e}") })?;
    if ck.format != CHECKPOINT_FORMAT || ck.version != 1 {
        return Err(RunError::Checkpoint {
            path,
            msg: format!("unknown checkpoint format {} v{}", ck.format, ck.version),
        });
    }
    Ok(ck)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), RunError> {
    let s = serde_json::to_string_pretty(v).map_err(|e| RunError::Io { path: path.to_path_buf(), source: e.into() })?;
    write_atomic(path, s.as_bytes())
}

/// Files a run writes (deleted by `--force`).
const RUN_FILES: &[&str] = &["manifest.json", "observables.csv", "checkpoint.json", "sheet.pvd", "scene.toml"];

/// Prepare the output folder: create it, enforce the empty / `--resume` / `--force` rule, and
/// check it can be written.
pub fn prepare_folder(opts: &RunOptions) -> Result<(), RunError> {
    let dir = &opts.out;
    if dir.exists() && !dir.is_dir() {
        return Err(RunError::Folder { path: dir.clone(), msg: "exists and is not a folder".into() });
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| RunError::Folder { path: dir.clone(), msg: format!("cannot create the output folder: {e}") })?;
    let non_empty = std::fs::read_dir(dir).map_err(io_err(dir))?.next().is_some();
    if opts.resume {
        if !dir.join("checkpoint.json").exists() {
            return Err(RunError::Folder {
                path: dir.clone(),
                msg: "--resume: no checkpoint.json here to resume from".into(),
            });
        }
    } else if non_empty {
        if opts.force {
            for f in RUN_FILES {
                let p = dir.join(f);
                if p.exists() {
                    std::fs::remove_file(&p).map_err(io_err(&p))?;
                }
            }
            let frames = dir.join("frames");
            if frames.is_dir() {
                std::fs::remove_dir_all(&frames).map_err(io_err(&frames))?;
            }
        } else {
            return Err(RunError::Folder {
                path: dir.clone(),
                msg: "the output folder is not empty; pass --resume to continue that run, --force to overwrite it, or choose another --out".into(),
            });
        }
    }
    let probe = dir.join(".lamina-write-test");
    std::fs::write(&probe, b"x")
        .map_err(|e| RunError::Folder { path: dir.clone(), msg: format!("the output folder is not writable: {e}") })?;
    let _ = std::fs::remove_file(&probe);
    std::fs::create_dir_all(dir.join("frames"))
        .map_err(|e| RunError::Folder { path: dir.clone(), msg: format!("cannot create frames/: {e}") })?;
    Ok(())
}

/// Initial positions: rest (or `init.from`'s state), then stretch, rotate, noise.
pub fn initial_positions(scene: &Scene, mesh: &Mesh, l_min: f64) -> Result<Vec<Vec3>, RunError> {
    let mut x = match &scene.init.from {
        Some(dir) => {
            let ck = read_checkpoint(dir)?;
            let mh = mesh_hash(mesh);
            if ck.x.len() != mesh.nodes.len() || ck.mesh_hash != mh {
                return Err(RunError::Checkpoint {
                    path: dir.clone(),
                    msg: format!(
                        "init.from: that run's mesh ({} nodes, hash {}) differs from this scene's ({} nodes, hash {}); use the same sheet.shape and sheet.resolution",
                        ck.x.len(), ck.mesh_hash, mesh.nodes.len(), mh
                    ),
                });
            }
            ck.x
        }
        None => mesh.nodes.clone(),
    };
    let s = scene.init.stretch;
    for p in x.iter_mut() {
        for k in 0..3 {
            p[k] *= s[k];
        }
    }
    let r = scene.init.rotate;
    for (axis, deg) in r.iter().enumerate() {
        if *deg != 0.0 {
            let (sn, cs) = deg.to_radians().sin_cos();
            let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
            for p in x.iter_mut() {
                let (a, b) = (p[i], p[j]);
                p[i] = cs * a - sn * b;
                p[j] = sn * a + cs * b;
            }
        }
    }
    if scene.init.noise > 0.0 {
        let mut state = scene.init.seed ^ 0x9e37_79b9_7f4a_7c15;
        let amp = scene.init.noise * l_min;
        for p in x.iter_mut() {
            for c in p.iter_mut() {
                state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
                let mut z = state;
                z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
                z ^= z >> 31;
                let u = (z >> 11) as f64 / (1u64 << 53) as f64; // [0, 1)
                *c += amp * (2.0 * u - 1.0);
            }
        }
    }
    Ok(x)
}

/// Write one ASCII VTK PolyData frame.
pub fn write_vtp(
    path: &Path,
    x: &[Vec3],
    tris: &[[usize; 3]],
    v: &[Vec3],
    f: &[Vec3],
    stretch: &[[f64; 2]],
) -> Result<(), RunError> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(x.len() * 120 + tris.len() * 80);
    let _ = writeln!(
        s,
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>"
    );
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{}\" NumberOfPolys=\"{}\">", x.len(), tris.len());
    let vec3 = |s: &mut String, name: &str, a: &[Vec3]| {
        let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\" format=\"ascii\">");
        for p in a {
            let _ = writeln!(s, "{:e} {:e} {:e}", p[0], p[1], p[2]);
        }
        let _ = writeln!(s, "</DataArray>");
    };
    let _ = writeln!(s, "<PointData Vectors=\"velocity\">");
    vec3(&mut s, "velocity", v);
    vec3(&mut s, "force", f);
    let _ = writeln!(s, "</PointData>\n<CellData Scalars=\"stretch1\">");
    for (k, name) in ["stretch1", "stretch2"].iter().enumerate() {
        let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"{name}\" format=\"ascii\">");
        for st in stretch {
            let _ = writeln!(s, "{:e}", st[k]);
        }
        let _ = writeln!(s, "</DataArray>");
    }
    let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"area_ratio\" format=\"ascii\">");
    for st in stretch {
        let _ = writeln!(s, "{:e}", st[0] * st[1]);
    }
    let _ = writeln!(s, "</DataArray>\n</CellData>\n<Points>");
    vec3(&mut s, "points", x);
    let _ = writeln!(s, "</Points>\n<Polys>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">");
    for t in tris {
        let _ = writeln!(s, "{} {} {}", t[0], t[1], t[2]);
    }
    let _ = writeln!(s, "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">");
    for i in 0..tris.len() {
        let _ = writeln!(s, "{}", 3 * (i + 1));
    }
    let _ = writeln!(s, "</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>");
    write_atomic(path, s.as_bytes())
}

/// Write the ParaView collection for the given frames.
pub fn write_pvd(path: &Path, frames: &[(f64, String)]) -> Result<(), RunError> {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n");
    for (t, f) in frames {
        s.push_str(&format!("<DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{f}\"/>\n"));
    }
    s.push_str("</Collection>\n</VTKFile>\n");
    write_atomic(path, s.as_bytes())
}

/// Read `observables.csv` back (header checked).
pub fn read_observables(path: &Path) -> Result<Vec<Observables>, RunError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    if header.trim() != Observables::csv_header() {
        return Err(RunError::Checkpoint { path: path.to_path_buf(), msg: "unexpected observables.csv header".into() });
    }
    lines
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            Observables::from_csv_row(l).ok_or_else(|| RunError::Checkpoint {
                path: path.to_path_buf(),
                msg: format!("line {}: cannot parse", i + 2),
            })
        })
        .collect()
}

fn unix_now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

/// Run a scene into `opts.out` (see the module docs). Setup problems are errors; a run that
/// fails part way returns `Ok` with outcome `Failed` and its message.
pub fn run_scene(
    scene: Scene,
    opts: &RunOptions,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<RunSummary, RunError> {
    run_scene_with(scene, opts, None, progress)
}

/// As [`run_scene`], optionally with a caller-supplied mobility operator (tests, experiments).
pub fn run_scene_with(
    mut scene: Scene,
    opts: &RunOptions,
    mobility: Option<Box<dyn Mobility>>,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<RunSummary, RunError> {
    let wall = Instant::now();
    scene.validate()?;
    let mesh = scene.build_mesh()?;
    let l_min = mesh.l_min();
    if !(l_min.is_finite() && l_min > 0.0) {
        return Err(RunError::Mesh(crate::mesh::MeshError::Invalid(format!("shortest edge l_min = {l_min}"))));
    }
    scene.resolve(l_min);
    let flow = scene.flow();
    let axis = flow.extension_axis();
    let scene_hash = scene.trajectory_hash();
    let mhash = mesh_hash(&mesh);
    let dir = opts.out.clone();

    // Everything that can fail on user input is checked before the folder is touched.
    let resume_ck = if opts.resume { Some(read_checkpoint(&dir)?) } else { None };
    if let Some(ck) = &resume_ck {
        if ck.scene_hash != scene_hash {
            return Err(RunError::Checkpoint {
                path: dir.join("checkpoint.json"),
                msg: format!(
                    "--resume: the scene differs from the one this run was started with (hash {} vs {}); only name, stop.* and output.* may change (see {}/scene.toml)",
                    ck.scene_hash, scene_hash, dir.display()
                ),
            });
        }
        if ck.mesh_hash != mhash || ck.x.len() != mesh.nodes.len() {
            return Err(RunError::Checkpoint {
                path: dir.join("checkpoint.json"),
                msg: "--resume: the mesh differs".into(),
            });
        }
    }
    let x0 = match &resume_ck {
        Some(ck) => ck.x.clone(),
        None => initial_positions(&scene, &mesh, l_min)?,
    };
    let mobility = match mobility {
        Some(m) => m,
        None => build_mobility(scene.kernel(), scene.hydro.backend, scene.hydro.tol)?,
    };
    let describe = mobility.describe();
    let k_b = crate::bending::kb_from_bending_modulus(scene.kb);
    let sys = System::new(&mesh, scene.law(), k_b, flow, mobility, scene.ca)?;
    let n = mesh.nodes.len();
    let dt = scene.time.dt.expect("resolved");
    let stepper = match scene.time.method {
        Method::Rk4 => Stepper::Rk4 { rk: Rk4::new(n), dt },
        m => {
            let tab = if m == Method::Bs32 { &BS32 } else { &DP54 };
            let mut e = Erk::new(tab, n, scene.time.h_init.unwrap_or(dt), scene.time.rtol, scene.time.atol);
            if let Some(ck) = &resume_ck {
                e.h = ck.h;
                e.err_prev = ck.err_prev;
            }
            Stepper::Erk(e)
        }
    };
    let t0 = resume_ck.as_ref().map(|c| c.t).unwrap_or(0.0);
    let mut sim = Simulation::new(sys, stepper, x0, t0, l_min);
    let rest_area = observables::area(&mesh.nodes, &mesh.tris);
    let l_rest = {
        let (lo, hi) = mesh
            .nodes
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[axis]), hi.max(p[axis])));
        hi - lo
    };

    prepare_folder(opts)?;
    let prev_manifest: Option<Manifest> = if opts.resume {
        std::fs::read_to_string(dir.join("manifest.json")).ok().and_then(|s| serde_json::from_str(&s).ok())
    } else {
        None
    };
    let started_unix = unix_now();
    let mut manifest = Manifest {
        program: "lamina".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        status: "running".into(),
        outcome: None,
        message: String::new(),
        scene: scene.clone(),
        scene_hash: scene_hash.clone(),
        mesh_hash: mhash.clone(),
        threads: rayon::current_num_threads(),
        kernel: describe.clone(),
        n_nodes: n,
        n_tris: mesh.tris.len(),
        mesh: serde_json::to_value(mesh.quality()).unwrap_or(serde_json::Value::Null),
        l_min,
        l_rest,
        wall_time_s: 0.0,
        wall_time_total_s: prev_manifest.as_ref().map(|m| m.wall_time_total_s).unwrap_or(0.0),
        started_unix,
        resumed: prev_manifest.as_ref().map(|m| m.resumed + 1).unwrap_or(0),
        t: t0,
        steps: 0,
        rejected_steps: 0,
        last: None,
    };
    let wall_before = manifest.wall_time_total_s;
    let man_path = dir.join("manifest.json");
    write_json(&man_path, &manifest)?;
    std::fs::write(dir.join("scene.toml"), scene.to_toml()).map_err(io_err(&dir.join("scene.toml")))?;

    // Observables file: new, or truncated to the checkpoint's time on resume.
    let csv_path = dir.join("observables.csv");
    let mut frames: Vec<(f64, String)> = Vec::new();
    let mut l_history: Vec<(f64, f64)> = Vec::new();
    let (mut next_row, mut next_frame, mut next_ck) = (0u64, 0u64, 1u64);
    let mut csv_text = String::new();
    csv_text.push_str(&Observables::csv_header());
    csv_text.push('\n');
    if let Some(ck) = &resume_ck {
        sim.steps = ck.steps;
        sim.rejected = ck.rejected_steps;
        frames = ck.frames.clone();
        l_history = ck.l_history.clone();
        next_row = ck.next_row;
        next_frame = ck.next_frame;
        next_ck = ck.next_checkpoint;
        if let Ok(old) = read_observables(&csv_path) {
            for o in old.iter().filter(|o| o.t <= ck.t) {
                csv_text.push_str(&o.csv_row());
                csv_text.push('\n');
            }
        }
    }
    std::fs::write(&csv_path, &csv_text).map_err(io_err(&csv_path))?;
    let mut csv =
        std::io::BufWriter::new(std::fs::OpenOptions::new().append(true).open(&csv_path).map_err(io_err(&csv_path))?);
    if resume_ck.is_some() {
        write_pvd(&dir.join("sheet.pvd"), &frames)?;
    }

    let t_max = scene.stop.t_max;
    progress(Progress::Start { t0, t_max, n_nodes: n, describe: &describe });

    let every = scene.output.every;
    let fe = scene.output.frames_every;
    let ce = scene.output.checkpoint_every;
    let tol_t = 1e-9 * every;
    let row_time = |k: u64| k as f64 * every;
    let frame_time = |k: u64| {
        if fe > 0.0 {
            k as f64 * fe
        } else if k == 0 {
            0.0
        } else {
            f64::INFINITY
        }
    };
    let ck_time = |k: u64| if ce > 0.0 { k as f64 * ce } else { f64::INFINITY };
    // skip output times before the start (a resumed run's counters are already right)
    if resume_ck.is_none() {
        next_row = 0;
        next_frame = 0;
        next_ck = 1;
    }

    let mut v = vec![[0.0; 3]; n];
    let mut last = Observables::default();
    let mut outcome: Option<Outcome> = None;
    let mut message = String::new();
    let mut last_frame_t = f64::NEG_INFINITY;
    let already_finished = resume_ck.as_ref().map(|c| c.finished && c.t >= t_max).unwrap_or(false);

    // Measure the current state; returns None (and sets the failure) when it cannot be evaluated.
    let measure = |sim: &mut Simulation, v: &mut [Vec3]| -> Result<Observables, SimError> {
        let x = sim.x.clone();
        let d = sim.sys.velocity(&x, v)?;
        let mut o = observables::measure_shape(&x, &mesh.tris, rest_area, axis);
        o.t = sim.t;
        o.step = sim.steps;
        o.h = sim.stepper.h();
        o.e_elastic = d.elastic_energy;
        o.e_bending = d.bending_energy;
        let (vmax, resid) = observables::speeds(&x, v, flow.speed_scale());
        o.vmax = vmax;
        o.resid = resid;
        let dp = observables::force_dipole(&x, sim.sys.force());
        o.dipole_xx = dp[0];
        o.dipole_yy = dp[1];
        o.dipole_zz = dp[2];
        o.dipole_xy = dp[3];
        Ok(o)
    };
    // Frame files are numbered in order of writing (a frame at the time of the last one replaces it).
    let frame =
        |sim: &System, x: &[Vec3], v: &[Vec3], t: f64, frames: &mut Vec<(f64, String)>| -> Result<(), RunError> {
            if frames.last().map(|(tl, _)| *tl == t).unwrap_or(false) {
                frames.pop();
            }
            let name = format!("frames/frame_{:05}.vtp", frames.len());
            let stretch = sim.membrane.stretches(x);
            write_vtp(&dir.join(&name), x, &mesh.tris, v, sim.force(), &stretch)?;
            frames.push((t, name));
            write_pvd(&dir.join("sheet.pvd"), frames)
        };

    if already_finished {
        outcome = prev_manifest.as_ref().and_then(|m| m.outcome).or(Some(Outcome::TMax));
        message = "already finished; raise stop.t_max to continue".into();
    }
    while outcome.is_none() {
        // the next event time
        let t_row = row_time(next_row);
        let t_frame = frame_time(next_frame);
        let t_ck = ck_time(next_ck);
        let target = t_row.min(t_frame).min(t_ck).min(t_max);
        if target > sim.t + tol_t {
            if let Err(e) = sim.advance_to(target) {
                outcome = Some(Outcome::Failed);
                message = format!("at t = {:.6}: {e}", sim.t);
                break;
            }
        }
        let now = sim.t;
        let at = |te: f64| (now - te).abs() <= tol_t || now > te;
        let on_row = at(t_row);
        let at_end = at(t_max);
        let is_row = on_row || at_end;
        let is_frame = at(t_frame);
        let is_ck = at(t_ck);
        if is_row || is_frame || is_ck {
            if scene.flow.recenter {
                sim.recenter();
            }
            match measure(&mut sim, &mut v) {
                Ok(o) => last = o,
                Err(e) => {
                    outcome = Some(Outcome::Failed);
                    message = format!("at t = {:.6}: {e}", sim.t);
                    break;
                }
            }
        }
        if is_row {
            writeln!(csv, "{}", last.csv_row()).map_err(io_err(&csv_path))?;
            l_history.push((last.t, last.l));
            progress(Progress::Row(&last));
            if on_row {
                next_row += 1;
            }
            // stop criteria
            if !last.l.is_finite() {
                outcome = Some(Outcome::Failed);
                message = format!("at t = {:.6}: non-finite stretched length", sim.t);
            } else if last.l > scene.stop.max_stretch * l_rest {
                outcome = Some(Outcome::Unbounded);
                message = format!(
                    "l = {:.4} exceeds stop.max_stretch * l_rest = {:.4}",
                    last.l,
                    scene.stop.max_stretch * l_rest
                );
            } else if scene.stop.steady_tol > 0.0 && last.resid < scene.stop.steady_tol {
                let w = scene.stop.steady_window;
                let past = l_history.iter().rev().find(|(t, _)| *t <= last.t - w + tol_t);
                if let Some((_, lp)) = past {
                    let rel = (last.l - lp).abs() / last.l;
                    if rel < scene.stop.steady_tol {
                        outcome = Some(Outcome::Steady);
                        message = format!(
                            "steady: resid = {:.3e} < {:.1e} and |dl|/l = {:.3e} over the last {} time units",
                            last.resid, scene.stop.steady_tol, rel, w
                        );
                    }
                }
            }
            if outcome.is_none() && at_end {
                outcome = Some(Outcome::TMax);
                message = format!("reached t_max = {t_max}");
            }
            // keep only the history the steady check needs
            let keep_from = last.t - scene.stop.steady_window - 2.0 * every;
            l_history.retain(|(t, _)| *t >= keep_from);
        }
        if is_frame {
            let x = sim.x.clone();
            frame(&sim.sys, &x, &v, sim.t, &mut frames)?;
            last_frame_t = sim.t;
            next_frame += 1;
        }
        if is_ck && outcome.is_none() {
            next_ck += 1;
            let ck =
                make_checkpoint(&sim, &scene_hash, &mhash, next_row, next_frame, next_ck, &frames, &l_history, false);
            csv.flush().map_err(io_err(&csv_path))?;
            write_json(&dir.join("checkpoint.json"), &ck)?;
            manifest.t = sim.t;
            manifest.steps = sim.steps;
            manifest.rejected_steps = sim.rejected;
            manifest.last = Some(last.clone());
            manifest.wall_time_s = wall.elapsed().as_secs_f64();
            manifest.wall_time_total_s = wall_before + manifest.wall_time_s;
            write_json(&man_path, &manifest)?;
            progress(Progress::Checkpoint(&last));
        }
    }
    let outcome = outcome.unwrap_or(Outcome::Failed);
    csv.flush().map_err(io_err(&csv_path))?;

    // Final frame (of the last good state) unless one was just written.
    if !already_finished && last_frame_t != sim.t {
        let x = sim.x.clone();
        let ok = sim.sys.velocity(&x, &mut v).is_ok();
        if !ok {
            v.iter_mut().for_each(|p| *p = [f64::NAN; 3]);
        }
        let _ = frame(&sim.sys, &x, &v, sim.t, &mut frames);
    }
    if !already_finished {
        // A resumed run must not repeat events at the final time (bitwise continuation).
        while row_time(next_row) <= sim.t + tol_t {
            next_row += 1;
        }
        while frame_time(next_frame) <= sim.t + tol_t {
            next_frame += 1;
        }
        while ck_time(next_ck) <= sim.t + tol_t {
            next_ck += 1;
        }
        let ck = make_checkpoint(&sim, &scene_hash, &mhash, next_row, next_frame, next_ck, &frames, &l_history, true);
        write_json(&dir.join("checkpoint.json"), &ck)?;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    manifest.status = "finished".into();
    manifest.outcome = Some(outcome);
    manifest.message = message.clone();
    manifest.t = sim.t;
    manifest.steps = sim.steps;
    manifest.rejected_steps = sim.rejected;
    manifest.last = Some(last.clone());
    manifest.wall_time_s = wall_s;
    manifest.wall_time_total_s = wall_before + wall_s;
    write_json(&man_path, &manifest)?;
    Ok(RunSummary {
        outcome,
        message,
        out: dir,
        t: sim.t,
        steps: sim.steps,
        rejected_steps: sim.rejected,
        wall_time_s: wall_s,
        last,
    })
}

#[allow(clippy::too_many_arguments)]
fn make_checkpoint(
    sim: &Simulation,
    scene_hash: &str,
    mesh_hash: &str,
    next_row: u64,
    next_frame: u64,
    next_checkpoint: u64,
    frames: &[(f64, String)],
    l_history: &[(f64, f64)],
    finished: bool,
) -> Checkpoint {
    let (h, err_prev) = match &sim.stepper {
        Stepper::Rk4 { dt, .. } => (*dt, 0.0),
        Stepper::Erk(e) => (e.h, e.err_prev),
    };
    Checkpoint {
        format: CHECKPOINT_FORMAT.into(),
        version: 1,
        scene_hash: scene_hash.into(),
        mesh_hash: mesh_hash.into(),
        t: sim.t,
        steps: sim.steps,
        rejected_steps: sim.rejected,
        h,
        err_prev,
        next_row,
        next_frame,
        next_checkpoint,
        frames: frames.to_vec(),
        l_history: l_history.to_vec(),
        finished,
        x: sim.x.clone(),
    }
}
