//! The run folder: `manifest.json`, `checkpoint.json`, `observables.csv`, the frames and
//! `sheet.pvd`, written atomically (temporary file + rename) so that a crash never leaves a torn
//! manifest or checkpoint; the rule for reusing a folder (empty, `--resume`, `--force`); and the
//! checks a checkpoint passes before it is trusted (it may have been edited by hand); and the
//! exclusive lock ([`FolderLock`]) a writer holds on its folder for as long as it writes it.

use crate::io::vtk::{pvd_xml, Array, PolyData, VtkFormat};
use crate::model::mesh::Mesh;
use crate::model::observables::Observables;
use crate::scene::{fnv1a, Scene};
use crate::Vec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Steady,
    Unbounded,
    TMax,
    Failed,
    /// Stopped by SIGINT / SIGTERM ([`crate::run::driver::RunOptions::interrupt`]); resumable.
    Interrupted,
}

impl Outcome {
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Steady => "steady",
            Outcome::Unbounded => "unbounded",
            Outcome::TMax => "t_max",
            Outcome::Failed => "failed",
            Outcome::Interrupted => "interrupted",
        }
    }
}

/// Errors of the run folder's files.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    #[error("{path}: {msg}")]
    Folder { path: PathBuf, msg: String },
    /// The cause is part of the message (not a `source`), so that `{:#}` does not print it twice.
    #[error("{path}: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    #[error("{path}: {msg}")]
    Checkpoint { path: PathBuf, msg: String },
    /// Another process holds the folder's [`FolderLock`].
    #[error("{path}: another process{} is writing this folder (it holds {LOCK_FILE}); wait for it to end, or stop it first{}", .pid.map(|p| format!(" (PID {p})")).unwrap_or_default(), .pid.map(|p| format!(" (kill {p})")).unwrap_or_default())]
    Locked { path: PathBuf, pid: Option<u32> },
}

/// The lock file of a folder that a process writes ([`FolderLock`]).
pub const LOCK_FILE: &str = ".lamina.lock";

/// An exclusive (or shared) advisory lock on a folder, held for as long as the value lives.
///
/// Every process that writes a folder holds one, so that a second writer (a `lamina run
/// --resume` or `--force` into a folder whose run is still going, a second `lamina sweep` into
/// one sweep folder) is refused before it changes anything, instead of the two interleaving
/// their files. It is `flock(2)` on `DIR/.lamina.lock` (created if missing, never deleted: a
/// deleted lock file could be locked twice): the kernel releases it when the holder exits in
/// any way (`kill -9` included), so a stale lock never blocks a resume. The holder's PID is
/// written into the file, and a refusal ([`FolderError::Locked`]) names it. The file is opened
/// close-on-exec, so child processes do not inherit the lock.
///
/// Use:
/// ```no_run
/// # use lamina::io::folder::FolderLock;
/// # fn f(dir: &std::path::Path) -> Result<(), lamina::io::folder::FolderError> {
/// let _lock = FolderLock::acquire(dir)?; // refused if another process writes dir
/// // ... read, then write the folder's files ...
/// # Ok(()) }
/// // released when `_lock` is dropped (or the process ends)
/// ```
/// Take it before the folder's state is read (a checkpoint read before the lock may be
/// replaced by the other writer), and before anything is deleted (`--force`). Advisory: only
/// processes that take it are excluded. On network file systems `flock` is as reliable as the
/// server's locking; on non-Unix systems no lock is taken (the file and PID are written).
#[derive(Debug)]
pub struct FolderLock {
    file: std::fs::File,
    path: PathBuf,
}

impl FolderLock {
    /// Take the exclusive lock of `dir` (created with its parents if it does not exist), without
    /// waiting: [`FolderError::Locked`] if another process holds it (exclusive or shared).
    pub fn acquire(dir: &Path) -> Result<FolderLock, FolderError> {
        Self::take(dir, true)
    }

    /// Take a shared lock of `dir`: any number of shared holders at once, but none while an
    /// exclusive holder has it (and the other way round). `lamina sweep` takes it for a part of
    /// a sweep (`--shard`, `--case`, `--branch`), whose runs are each locked exclusively, and
    /// the exclusive lock for the whole sweep.
    pub fn acquire_shared(dir: &Path) -> Result<FolderLock, FolderError> {
        Self::take(dir, false)
    }

    fn take(dir: &Path, exclusive: bool) -> Result<FolderLock, FolderError> {
        use std::io::{Read, Seek, Write};
        if dir.exists() && !dir.is_dir() {
            return Err(FolderError::Folder { path: dir.to_path_buf(), msg: "exists and is not a folder".into() });
        }
        std::fs::create_dir_all(dir).map_err(|e| FolderError::Folder {
            path: dir.to_path_buf(),
            msg: format!("cannot create the output folder: {e}"),
        })?;
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io_err(&path))?;
        if !lock_file(&file, exclusive).map_err(io_err(&path))? {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            return Err(FolderError::Locked { path: dir.to_path_buf(), pid: text.trim().parse().ok() });
        }
        let write_pid = |f: &mut std::fs::File| -> std::io::Result<()> {
            f.set_len(0)?;
            f.seek(std::io::SeekFrom::Start(0))?;
            writeln!(f, "{}", std::process::id())
        };
        write_pid(&mut file).map_err(io_err(&path))?;
        Ok(FolderLock { file, path })
    }

    /// The lock file (`DIR/.lamina.lock`).
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // still holding it: nobody else can have written the file
        let _ = self.file.set_len(0);
        // closing the file releases the lock
    }
}

/// `flock(LOCK_EX or LOCK_SH | LOCK_NB)`: Ok(false) when another process holds it.
#[cfg(unix)]
fn lock_file(f: &std::fs::File, exclusive: bool) -> std::io::Result<bool> {
    use std::os::unix::io::AsRawFd;
    let op = if exclusive { libc::LOCK_EX } else { libc::LOCK_SH } | libc::LOCK_NB;
    loop {
        // SAFETY: flock on a valid, open file descriptor owned by `f`
        if unsafe { libc::flock(f.as_raw_fd(), op) } == 0 {
            return Ok(true);
        }
        let e = std::io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EWOULDBLOCK) => return Ok(false),
            Some(libc::EINTR) => continue,
            _ => return Err(e),
        }
    }
}

#[cfg(not(unix))]
fn lock_file(_f: &std::fs::File, _exclusive: bool) -> std::io::Result<bool> {
    Ok(true)
}

/// Map an I/O error to [`FolderError::Io`] at `path`.
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> FolderError + '_ {
    move |err| FolderError::Io { path: path.to_path_buf(), err }
}

/// Which command wrote a manifest (its `"command"` key; absent for `lamina run`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    /// `lamina steady`.
    Steady,
    /// `lamina continue`, with or without `--fold-curve` (the fold curve's section says `"mode":
    /// "fold-curve"`).
    Continue,
}

/// A manifest's `"status"`: `running` from the start (so that a killed command's folder says
/// what it was), then how the command ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The command is computing (or was killed).
    Running,
    /// It ended by its own rules (a run's [`Outcome`] says how).
    Finished,
    /// Stopped by SIGINT / SIGTERM; resumable.
    Interrupted,
    /// A continuation that stopped on an error (its points so far are kept).
    Failed,
}

impl Status {
    /// The name written in the manifest.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Running => "running",
            Status::Finished => "finished",
            Status::Interrupted => "interrupted",
            Status::Failed => "failed",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PartialEq<&str> for Status {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

impl PartialEq<str> for Status {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

/// The command-specific part of a [`Manifest`]: its fields sit beside the shared ones in the
/// same JSON object (`#[serde(flatten)]`), and the type says which command wrote it.
pub trait ManifestSection: Serialize {
    /// The manifest's `"command"` (`None`: `lamina run`, whose manifests have never had one).
    const COMMAND: Option<Command>;
}

/// Every command's `manifest.json`: the fields all share, then the command's own typed section
/// `S` ([`ManifestSection`]), written by one writer ([`Manifest::write`], atomic).
///
/// * `lamina run`: `Manifest<`[`RunSection`]`>`, the default (`Manifest` alone), which
///   `lamina run --resume` and `init.from` read back;
/// * `lamina steady`, `lamina continue` and `lamina continue --fold-curve`: the sections in
///   [`crate::run::manifest`], written only (their readers take [`ManifestView`]).
///
/// The section's fields read as the manifest's own (`m.t`, `m.steps`: [`std::ops::Deref`]).
/// Readers of every command's manifests, and of earlier versions', use the tolerant
/// [`ManifestView`] of the same file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest<S = RunSection> {
    /// `lamina`.
    pub program: String,
    /// The crate's version.
    pub version: String,
    /// The command (absent for `lamina run`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Command>,
    /// `running`, then how it ended.
    pub status: Status,
    /// Version, commit, command line, host, threads, start and end of the invocation that
    /// wrote this manifest ([`crate::provenance`]; absent in manifests of earlier versions).
    #[serde(default)]
    pub provenance: Option<crate::provenance::Provenance>,
    /// The resolved scene.
    pub scene: Scene,
    /// Its hash ([`Scene::trajectory_hash`]).
    pub scene_hash: String,
    /// The thread count.
    pub threads: usize,
    /// The mobility, as users read it (`MobilityOp::describe`).
    pub kernel: String,
    /// The command's own fields.
    #[serde(flatten)]
    pub section: S,
}

impl<S: ManifestSection> Manifest<S> {
    /// The manifest of `scene` computed on `threads` threads with `kernel` (the mobility's
    /// description): program, version, command and scene hash filled in; the provenance captured
    /// now (`ended`: whether the command has ended).
    pub fn new(status: Status, scene: Scene, threads: usize, kernel: String, ended: bool, section: S) -> Manifest<S> {
        Manifest {
            program: "lamina".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            command: S::COMMAND,
            status,
            provenance: Some(crate::provenance::Provenance::capture(ended)),
            scene_hash: scene.trajectory_hash(),
            scene,
            threads,
            kernel,
            section,
        }
    }

    /// Write `DIR/manifest.json` (atomically: [`write_json`]).
    pub fn write(&self, dir: &Path) -> Result<(), FolderError> {
        write_json(&dir.join("manifest.json"), self)
    }
}

impl<S> std::ops::Deref for Manifest<S> {
    type Target = S;
    fn deref(&self) -> &S {
        &self.section
    }
}

impl<S> std::ops::DerefMut for Manifest<S> {
    fn deref_mut(&mut self) -> &mut S {
        &mut self.section
    }
}

/// `lamina run`'s section of the manifest.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunSection {
    /// How it ended (`None` while running).
    pub outcome: Option<Outcome>,
    /// The outcome's message (why a failed run failed).
    pub message: String,
    /// [`mesh_hash`] of the rest mesh.
    pub mesh_hash: String,
    /// Nodes and triangles of the mesh.
    pub n_nodes: usize,
    pub n_tris: usize,
    /// The rest mesh's quality ([`crate::model::mesh::Mesh::quality`]).
    pub mesh: serde_json::Value,
    /// The smallest edge and the extent along the flow axis of the rest mesh.
    pub l_min: f64,
    pub l_rest: f64,
    /// Wall time of this invocation.
    pub wall_time_s: f64,
    /// Wall time of all invocations (resumed runs add up).
    pub wall_time_total_s: f64,
    /// When this invocation started (Unix seconds).
    pub started_unix: u64,
    /// How many times it was resumed.
    pub resumed: u32,
    /// The time reached (the last output time), steps taken and rejected.
    pub t: f64,
    pub steps: u64,
    pub rejected_steps: u64,
    /// The observables of the last output.
    pub last: Option<Observables>,
    /// The invariant subspaces (flat, mirror symmetric) the start lies in
    /// ([`crate::model::observables::invariant_subspaces`]): a `steady` outcome then may be a saddle.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub invariant_start: Vec<String>,
    /// The implicit stepper's work (`time.method = "imex"`), of this invocation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implicit: Option<crate::integrate::rosenbrock::ImplicitWork>,
}

impl ManifestSection for RunSection {
    const COMMAND: Option<Command> = None;
}

/// Any run folder's `manifest.json` as its readers take it (`lamina collect`, `lamina sweep`,
/// `init.from`, `lamina continue --resume`): every command writes a [`Manifest`], each with its
/// own section (`lamina run`'s [`RunSection`], the others' in [`crate::run::manifest`]); this is
/// what they share and what the readers use, typed.
///
/// Every field is optional and unknown fields are ignored, so that the manifests of every
/// command and of earlier versions read; a field whose value is not of its type (a `null`, an
/// older layout) reads as absent rather than refusing the file.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct ManifestView {
    /// `steady` or `continue` (also `lamina continue --fold-curve`); absent for `lamina run`.
    #[serde(default, deserialize_with = "lenient")]
    pub command: Option<String>,
    /// `running`, `finished`, `interrupted` (and `failed` for a continuation).
    #[serde(default, deserialize_with = "lenient")]
    pub status: Option<String>,
    /// How it ended: a run's [`Outcome`], `steady` / `no_steady` for a steady solve.
    #[serde(default, deserialize_with = "lenient")]
    pub outcome: Option<String>,
    /// The outcome's message (why a failed run failed).
    #[serde(default, deserialize_with = "lenient")]
    pub message: Option<String>,
    /// The resolved scene, as JSON (its keys are looked up by name: a key of another version
    /// is no reason to refuse the file).
    #[serde(default, deserialize_with = "lenient")]
    pub scene: Option<serde_json::Map<String, serde_json::Value>>,
    /// The observables of the final (or last output) state.
    #[serde(default, deserialize_with = "lenient")]
    pub last: Option<Observables>,
    /// A run's time reached (its last output time).
    #[serde(default, deserialize_with = "lenient")]
    pub t: Option<f64>,
    /// The rest mesh's extent along the flow axis.
    #[serde(default, deserialize_with = "lenient")]
    pub l_rest: Option<f64>,
    /// This invocation's wall time.
    #[serde(default, deserialize_with = "lenient")]
    pub wall_time_s: Option<f64>,
    /// All invocations' wall time (a resumed run).
    #[serde(default, deserialize_with = "lenient")]
    pub wall_time_total_s: Option<f64>,
    /// A continuation's parameter.
    #[serde(default, deserialize_with = "lenient")]
    pub param: Option<String>,
    /// A steady solve's number of unstable eigenvalues.
    #[serde(default, deserialize_with = "lenient")]
    pub unstable: Option<i64>,
    /// A steady solve's stability flag (older manifests).
    #[serde(default, deserialize_with = "lenient")]
    pub stable: Option<bool>,
    /// A steady solve's eigenvalues: their `unstable` count and `stable` flag.
    #[serde(default, deserialize_with = "lenient")]
    pub eigenvalues: Option<EigenvaluesView>,
    /// A steady solve's stability verdict: its label (`stable` / `unstable` / `unknown`).
    #[serde(default, deserialize_with = "lenient")]
    pub stability: Option<StabilityView>,
}

/// The `eigenvalues` block of a steady solve's manifest, as [`ManifestView`] reads it.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct EigenvaluesView {
    #[serde(default, deserialize_with = "lenient")]
    pub unstable: Option<i64>,
    #[serde(default, deserialize_with = "lenient")]
    pub stable: Option<bool>,
}

/// The `stability` block (the verdict) of a steady solve's manifest, as [`ManifestView`] reads it.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct StabilityView {
    /// `stable`, `unstable` or `unknown`.
    #[serde(default, deserialize_with = "lenient")]
    pub verdict: Option<String>,
}

/// A value that does not parse as `T` reads as `None` ([`ManifestView`]).
fn lenient<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::de::DeserializeOwned,
{
    let v = serde_json::Value::deserialize(d)?;
    Ok(serde_json::from_value(v).ok())
}

impl ManifestView {
    /// Parse a manifest's text (an error only for text that is not a JSON object).
    pub fn parse(text: &str) -> Result<ManifestView, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// The manifest of the run folder `dir`, if it has a readable one.
    pub fn read(dir: &Path) -> Option<ManifestView> {
        std::fs::read_to_string(dir.join("manifest.json")).ok().and_then(|t| ManifestView::parse(&t).ok())
    }

    /// The scene as a JSON value (`null` without one).
    pub fn scene_value(&self) -> serde_json::Value {
        self.scene.clone().map(serde_json::Value::Object).unwrap_or(serde_json::Value::Null)
    }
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
    /// The symmetry measures at the same rows (`run::driver::symmetry_measures`); absent in
    /// checkpoints older than the growth test, which then waits one window after a resume.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sym_history: Vec<(f64, [f64; 4])>,
    pub finished: bool,
    pub x: Vec<Vec3>,
    /// Output events up to this time are done (absent: up to `t`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_out: Option<f64>,
    /// A run that stopped between two steps (at `t_out < t`): the state before the last step,
    /// from which a resumed run interpolates that step's remaining outputs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prev: Option<(f64, Vec<Vec3>)>,
    /// The last step taken (the `h` column).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h_last: Option<f64>,
    /// A finished run whose last output lies between two steps: the state at `t_out` (what
    /// `init.from` starts from; `x` is the state at `t`, what `--resume` continues).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_out: Option<Vec<Vec3>>,
    /// The implicit stepper's factorization state (`time.method = "imex"`), so that a resumed
    /// run refactorizes exactly where the uninterrupted one would have kept its factorization.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implicit: Option<crate::integrate::rosenbrock::LinReuse>,
}

impl Checkpoint {
    /// The state at the run's last output time (its "final state").
    pub fn final_state(&self) -> &[Vec3] {
        self.x_out.as_deref().unwrap_or(&self.x)
    }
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
pub fn read_checkpoint(dir_or_file: &Path) -> Result<Checkpoint, FolderError> {
    let path = if dir_or_file.is_dir() { dir_or_file.join("checkpoint.json") } else { dir_or_file.to_path_buf() };
    let text = std::fs::read_to_string(&path).map_err(|e| FolderError::Checkpoint {
        path: path.clone(),
        msg: format!("cannot read checkpoint ({e}); is this a lamina run folder?"),
    })?;
    let ck: Checkpoint = serde_json::from_str(&text)
        .map_err(|e| FolderError::Checkpoint { path: path.clone(), msg: format!("not a valid checkpoint: {e}") })?;
    if ck.format != CHECKPOINT_FORMAT || ck.version != 1 {
        return Err(FolderError::Checkpoint {
            path,
            msg: format!("unknown checkpoint format {} v{}", ck.format, ck.version),
        });
    }
    Ok(ck)
}

/// Write `bytes` to `path` through a temporary file and a rename, so that a reader never sees
/// a partial file. The temporary file (`NAME.tmp.PID`) is the writing process's own, so that two
/// processes replacing one file (shards of a sweep updating its `sweep.json`) never write into
/// each other's.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FolderError> {
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// [`write_atomic`] of pretty-printed JSON.
pub fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), FolderError> {
    let s = serde_json::to_string_pretty(v).map_err(|e| FolderError::Io { path: path.to_path_buf(), err: e.into() })?;
    write_atomic(path, s.as_bytes())
}

/// Files a run writes (deleted by `--force`).
const RUN_FILES: &[&str] =
    &["manifest.json", "observables.csv", "checkpoint.json", "sheet.pvd", "scene.toml", "bounded.json"];

/// Prepare the output folder: create it, enforce the empty / `--resume` / `--force` rule, and
/// check it can be written.
pub fn prepare_folder(dir: &Path, resume: bool, force: bool) -> Result<(), FolderError> {
    let dir = &dir.to_path_buf();
    if dir.exists() && !dir.is_dir() {
        return Err(FolderError::Folder { path: dir.clone(), msg: "exists and is not a folder".into() });
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| FolderError::Folder { path: dir.clone(), msg: format!("cannot create the output folder: {e}") })?;
    // the lock file of the writer (this process: take the lock first) does not count
    let non_empty =
        std::fs::read_dir(dir).map_err(io_err(dir))?.any(|e| e.map(|e| e.file_name() != LOCK_FILE).unwrap_or(true));
    if resume {
        if !dir.join("checkpoint.json").exists() {
            return Err(FolderError::Folder {
                path: dir.clone(),
                msg: "--resume: no checkpoint.json here to resume from".into(),
            });
        }
    } else if non_empty {
        if force {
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
            return Err(FolderError::Folder {
                path: dir.clone(),
                msg: "the output folder is not empty; pass --resume to continue that run, --force to overwrite it, or choose another --out".into(),
            });
        }
    }
    let probe = dir.join(".lamina-write-test");
    std::fs::write(&probe, b"x").map_err(|e| FolderError::Folder {
        path: dir.clone(),
        msg: format!("the output folder is not writable: {e}"),
    })?;
    let _ = std::fs::remove_file(&probe);
    std::fs::create_dir_all(dir.join("frames"))
        .map_err(|e| FolderError::Folder { path: dir.clone(), msg: format!("cannot create frames/: {e}") })?;
    Ok(())
}

/// Write one frame of state `x` of `sys` (its forces are those of the last evaluation at `x`)
/// in `format`: positions; per node `velocity` `v` and `force` (on the fluid), and the surface
/// fields of [`crate::model::fields`] (`normal`, `mean_curvature`, `bending_energy_density`,
/// `tension1`, `tension2`); per triangle the principal stretches `stretch1 >= stretch2`, their
/// product `area_ratio` and the principal tensions `tension1 >= tension2`; `field` as the
/// dataset's field data (`TimeValue`, a continuation point's parameter and `l`).
pub fn write_frame(
    path: &Path,
    sys: &crate::model::system::System,
    x: &[Vec3],
    v: &[Vec3],
    format: VtkFormat,
    field: &[(&str, f64)],
) -> Result<(), FolderError> {
    write_frame_with(path, sys, x, v, format, field, Vec::new())
}

/// [`write_frame`] with more point arrays after the standard ones (e.g. the eigenvectors of
/// `lamina steady --modes`).
pub fn write_frame_with(
    path: &Path,
    sys: &crate::model::system::System,
    x: &[Vec3],
    v: &[Vec3],
    format: VtkFormat,
    field: &[(&str, f64)],
    extra: Vec<Array<'_>>,
) -> Result<(), FolderError> {
    let tris = sys.membrane().tris();
    let stretch = sys.membrane().stretches(x);
    let fields = crate::model::fields::surface_fields(
        x,
        tris,
        sys.bending().hinges(),
        sys.k_b(),
        sys.membrane().law(),
        &stretch,
    );
    let s1: Vec<f64> = stretch.iter().map(|s| s[0]).collect();
    let s2: Vec<f64> = stretch.iter().map(|s| s[1]).collect();
    let area: Vec<f64> = stretch.iter().map(|s| s[0] * s[1]).collect();
    let pd = PolyData {
        points: x,
        tris,
        point_data: {
            let mut pd = vec![
                Array::vec3("velocity", v),
                Array::vec3("force", sys.force()),
                Array::vec3("normal", &fields.normal),
                Array::scalar("mean_curvature", &fields.mean_curvature),
                Array::scalar("bending_energy_density", &fields.bending_energy_density),
                Array::scalar("tension1", &fields.tension1),
                Array::scalar("tension2", &fields.tension2),
            ];
            pd.extend(extra);
            pd
        },
        cell_data: vec![
            Array::scalar("stretch1", &s1),
            Array::scalar("stretch2", &s2),
            Array::scalar("area_ratio", &area),
            Array::scalar("tension1", &fields.tri_tension1),
            Array::scalar("tension2", &fields.tri_tension2),
        ],
        field_data: field.to_vec(),
    };
    pd.check().map_err(|e| FolderError::Folder { path: path.to_path_buf(), msg: e.to_string() })?;
    write_atomic(path, &pd.to_bytes(format))
}

/// Write the ParaView collection for the given frames.
pub fn write_pvd(path: &Path, frames: &[(f64, String)]) -> Result<(), FolderError> {
    write_atomic(path, pvd_xml(frames).as_bytes())
}

/// Read `observables.csv` back (header checked). Every row must parse, except that a last line
/// without its newline (cut off by a crash while it was being written) is dropped.
pub fn read_observables(path: &Path) -> Result<Vec<Observables>, FolderError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let complete = text.ends_with('\n');
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    if header.trim() != Observables::csv_header() {
        return Err(FolderError::Checkpoint {
            path: path.to_path_buf(),
            msg: "unexpected observables.csv header".into(),
        });
    }
    let body: Vec<&str> = lines.collect();
    let n = body.len();
    let mut rows = Vec::with_capacity(n);
    for (i, l) in body.iter().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        match Observables::from_csv_row(l) {
            Some(o) => rows.push(o),
            None if i + 1 == n && !complete => {}
            None => {
                return Err(FolderError::Checkpoint {
                    path: path.to_path_buf(),
                    msg: format!("line {}: cannot parse as an observables row", i + 2),
                })
            }
        }
    }
    Ok(rows)
}

/// Check what a checkpoint says before trusting it (it may have been edited by hand):
/// finite non-negative times, a positive step, finite positions for `n_nodes` nodes, frame
/// files of the form `frames/frame_NNNNN.vtp` (no other paths reach `sheet.pvd`).
pub fn validate_checkpoint(ck: &Checkpoint, path: &Path, n_nodes: usize) -> Result<(), FolderError> {
    let bad = |msg: String| Err(FolderError::Checkpoint { path: path.to_path_buf(), msg });
    if !(ck.t.is_finite() && ck.t >= 0.0) {
        return bad(format!("t = {} (must be finite and >= 0)", ck.t));
    }
    if !(ck.h.is_finite() && ck.h > 0.0) {
        return bad(format!("h = {} (must be finite and > 0)", ck.h));
    }
    if !(ck.err_prev.is_finite() && ck.err_prev >= 0.0) {
        return bad(format!("err_prev = {} (must be finite and >= 0)", ck.err_prev));
    }
    if ck.x.len() != n_nodes {
        return bad(format!("{} positions for a mesh of {n_nodes} nodes", ck.x.len()));
    }
    if let Some(i) = ck.x.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return bad(format!("position of node {i} is not finite: {:?}", ck.x[i]));
    }
    if let Some(t_out) = ck.t_out {
        // an output within the event tolerance of the last step may lie a rounding above it
        if !(t_out.is_finite() && t_out >= 0.0 && t_out <= ck.t + 1e-9 * ck.t.max(1.0)) {
            return bad(format!("t_out = {t_out} (must be finite, >= 0 and <= t = {})", ck.t));
        }
    }
    if let Some((tp, xp)) = &ck.prev {
        if !(tp.is_finite() && *tp >= 0.0 && *tp < ck.t)
            || xp.len() != n_nodes
            || !xp.iter().flatten().all(|c| c.is_finite())
        {
            return bad("the previous step's state (prev) is inconsistent".into());
        }
    }
    if let Some(xo) = &ck.x_out {
        if xo.len() != n_nodes || !xo.iter().flatten().all(|c| c.is_finite()) {
            return bad("the final output state (x_out) is inconsistent".into());
        }
    }
    for (i, (t, f)) in ck.frames.iter().enumerate() {
        let ok_name = f.len() == "frames/frame_00000.vtp".len()
            && f.starts_with("frames/frame_")
            && f.ends_with(".vtp")
            && f["frames/frame_".len()..f.len() - 4].bytes().all(|b| b.is_ascii_digit());
        if !ok_name {
            return bad(format!("frame {i}: file {f:?} is not of the form frames/frame_NNNNN.vtp"));
        }
        if !(t.is_finite() && *t >= 0.0 && *t <= ck.t) {
            return bad(format!("frame {i}: time {t} outside [0, t = {}]", ck.t));
        }
    }
    if ck.l_history.iter().any(|(t, l)| !(t.is_finite() && *t <= ck.t && l.is_finite())) {
        return bad("l_history holds a non-finite value or a time past t".into());
    }
    if ck.sym_history.iter().any(|(t, m)| !(t.is_finite() && *t <= ck.t && m.iter().all(|v| v.is_finite()))) {
        return bad("sym_history holds a non-finite value or a time past t".into());
    }
    Ok(())
}
