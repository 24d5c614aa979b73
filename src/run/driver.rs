//! Run folders and the run driver.
//!
//! ## A run folder
//! * `scene.toml`: the scene as set, the defaults and the values derived from the mesh (`kappa`,
//!   `dt`, ...) as comments ([`Scene::to_toml`]); rerun it gives the same run, and with another
//!   mesh the derived values follow their rules. `lamina run --resume --out DIR` reads it when no
//!   scene is given (also the fully resolved `scene.toml` of earlier versions).
//! * `manifest.json`: program and version, the resolved scene and its hash, thread count, the
//!   mesh quality, the kernel, wall time, the last observables, `status` (`"running"` while the
//!   run goes, `"finished"` at the end, `"interrupted"` after SIGINT/SIGTERM) and `outcome` (`"steady" | "unbounded" | "t_max" |
//!   "failed"`, `null` while running) with a `message`, and the `provenance`
//!   ([`crate::provenance`]: version, commit, command line, host, threads, start and end).
//!   Written at the start, rewritten at every checkpoint and at the end.
//! * `observables.csv`: one row per output time (see [`crate::model::observables`] for the columns).
//! * `sheet.pvd` + `frames/frame_NNNNN.vtp`: a ParaView time series (VTK PolyData, zlib-compressed
//!   binary or ascii by `output.vtk_format`, [`crate::io::vtk`]) with the fields of
//!   [`crate::io::folder::write_frame`]: node `velocity`, `force` (on the fluid), `normal`,
//!   `mean_curvature`, `bending_energy_density`, `tension1`, `tension2`, and per triangle
//!   `stretch1 >= stretch2` (principal stretches), `area_ratio`, `tension1`, `tension2`.
//! * `checkpoint.json`: positions (shortest round-trip decimals, so bitwise exact), time, step
//!   counters, the adaptive stepper's state, the output counters, the scene's trajectory hash
//!   and a hash of the rest mesh; written atomically after the step that reaches a multiple of
//!   `output.checkpoint_every`, on interruption, and at the end (also after a failure: then it
//!   holds the last good state). It holds the state at its step (`t`); a run that stopped
//!   between two steps also stores the time of its last output (`t_out`), the state there
//!   (`x_out`, what `init.from` starts from) and the state before the last step (`prev`, so
//!   that a resumed run produces that step's remaining outputs). Read back, every field is
//!   checked ([`validate_checkpoint`]).
//! * `bounded.json` ([`BOUNDED_FILE`]), only for an `unbounded` outcome: the last output state
//!   within `stop.max_stretch`, a checkpoint file for `init.from` (a hysteresis down case).
//! * `.lamina.lock`: the writer's lock ([`crate::io::folder::FolderLock`]) with its PID.
//!
//! ## Time stepping and output
//! Steps are never shortened for an output time (nor for `t_max`): the state at an output time
//! between two steps is the cubic Hermite interpolant of the states and velocities at the
//! step's ends ([`crate::integrate::explicit::hermite`], third order), so `output.*` cannot change the
//! trajectory. The sheet is recentred after every step (when `flow.recenter`), keeping an
//! adaptive stepper's first stage. Before anything is written the driver refuses a mesh with
//! near-coincident nodes (`sheet.min_edge_ratio`), an initial state that is already broken or
//! beyond `stop.max_stretch`, and a run whose estimated memory or output size is too large.
//!
//! ## Rules
//! * A missing output folder is created. An existing non-empty one is refused unless `--resume`
//!   (continue from its checkpoint; the scene must have the same trajectory hash, i.e. be equal
//!   except for `name`, `stop.*` and `output.*`) or `--force` (its lamina files are deleted first;
//!   other files are left alone). The folder is checked for writing before anything runs.
//! * One writer at a time: the run holds the folder's exclusive lock
//!   ([`crate::io::folder::FolderLock`]) from before it reads the folder (a resume) or deletes
//!   anything (`--force`) until it returns; another `lamina run` into the folder (fresh,
//!   `--resume` or `--force`) is refused, naming the holder's PID, and changes nothing.
//! * Frames listed in the checkpoint but deleted since (a removed `frames/`) are dropped from
//!   `sheet.pvd` on `--resume`, with a warning naming them; the run goes on (the frames cannot
//!   be recomputed, and its state and rows are whole). New frames take numbers after the last
//!   listed one, so none overwrites a listed frame.
//! * `init.from = "DIR"` starts a new run (at t = 0) from DIR's final state (its `checkpoint.json`),
//!   and says which (`Progress::Note`: the time, DIR's status and outcome). A DIR that has not
//!   finished (killed, interrupted or still running: its checkpoint is a latest state, not a
//!   final one) is refused unless `init.allow_unfinished = true`. The rest meshes are identical,
//!   or DIR ran another mesh of the same flat rest outline (the same `sheet.shape`, another
//!   `sheet.resolution`; for mesh files, each rest mesh within the other): its state is then
//!   interpolated onto this mesh (mesh sequencing, [`crate::run::setup::initial_state`]), a starting point for
//!   `lamina steady`.
//!
//! ## Stop criteria (checked at every observables row; they live here, not in `run::simulation`)
//! * `steady`: `resid < stop.steady_tol` (the largest node speed relative to the mean node
//!   velocity, over `rate * R_max`; so uniform translation does not count), and `l` changed by
//!   less than `steady_tol` relative over the last `stop.steady_window` (needs that much run time).
//!   and no departure from an invariant subspace (`mirror_x`, `mirror_y`, `mirror_z`, `lz / l`,
//!   [`symmetry_measures`]) grew by more than `steady_tol` relative over that window (above a
//!   round-off floor, [`SYMMETRY_FLOOR`]): a slowly unstable state is left along a mode that
//!   starts small, too slow for the speed test to see ([`growing_departure`]).
//!   A rotating sheet (shear) is never steady and ends at `t_max`. Rotation is accounted for: a
//!   sheet turning at angular speed `omega` has `resid >= omega / rate`, so `steady` bounds the
//!   turning rate by `steady_tol` (a square still turning towards its diagonal is not steady).
//!   What no local criterion can tell from a steady state is a saddle that a start in an
//!   invariant subspace (flat at z = 0, mirror symmetric: a sides-aligned square) reaches and
//!   leaves only through round-off; the `steady` message then says so
//!   ([`crate::model::observables::invariant_subspaces`]), and `lamina steady --eigs` decides.
//! * `unbounded`: `l > stop.max_stretch * l_rest`, `l_rest` the rest mesh's extent along the axis.
//! * `t_max`: the end time. It is reached exactly (a row at `t_max`): output events within
//!   `1e-9 min(output.every, t_max)` of each other or of a step's end are one, so an interval
//!   far above `t_max` (`output.every = 1e10`) neither ends the run early nor, at 1e308, loops:
//!   event counters advance in closed form (`first_after`), a step that passes several
//!   checkpoint times writes one checkpoint, and a signal is honoured after every step.
//! * `failed`: a non-finite value, an inverted or degenerate triangle, an unstable fixed step, or
//!   an adaptive step size underflow. Everything written so far is kept; the final frame and the
//!   checkpoint hold the last good state and the manifest the message.
//! * interrupted ([`RunOptions::interrupt`] set): after the current step, a checkpoint and a
//!   manifest with `status: "interrupted"`; resumable.

use crate::integrate::explicit::{Erk, Rk4, BS32, DP54};
use crate::integrate::rosenbrock::{Rosenbrock, SheetImplicit, ROS34PW2};
pub use crate::io::folder::Outcome;
use crate::io::folder::{
    io_err, mesh_hash, prepare_folder, read_checkpoint, read_observables, validate_checkpoint, write_atomic,
    write_frame, write_json, write_pvd, Checkpoint, FolderError, FolderLock, Manifest, CHECKPOINT_FORMAT,
};
use crate::model::mobility::Mobility;
use crate::model::observables::{self, Observables};
use crate::model::system::{SimError, System};
use crate::run::setup::{self, Purpose, Sheet};
use crate::run::simulation::{Simulation, Stepper};
use crate::scene::{Method, Scene};
use crate::Vec3;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Setup errors (before a run starts) and I/O errors while it runs.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Mesh(#[from] crate::model::mesh::MeshError),
    #[error("hydrodynamics: {0}")]
    Mobility(#[from] crate::model::mobility::MobilityError),
    #[error("setting up the sheet: {0}")]
    Setup(#[from] SimError),
    /// The run folder's files (manifest, checkpoint, observables, frames).
    #[error(transparent)]
    Folder(#[from] FolderError),
    /// The initial state (init.*) cannot be run.
    #[error("{0}")]
    Init(String),
}

/// Options of a run that are not part of the scene.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub out: PathBuf,
    pub resume: bool,
    pub force: bool,
    /// Checked after every step: a non-zero value (the signal number, as
    /// `signal_hook::flag::register_usize` stores it) stops the run cleanly with a checkpoint
    /// and `status: "interrupted"`.
    pub interrupt: Option<Arc<AtomicUsize>>,
}

impl RunOptions {
    /// A fresh run into `out` (no resume, no force, no interrupt flag).
    pub fn new(out: impl Into<PathBuf>) -> RunOptions {
        RunOptions { out: out.into(), resume: false, force: false, interrupt: None }
    }
}

/// What a run reports as it goes.
pub enum Progress<'a> {
    /// Set up; integrating from `t0` to `t_max`.
    Start { t0: f64, t_max: f64, n_nodes: usize, describe: &'a str },
    /// An output row was written.
    Row(&'a Observables),
    /// A checkpoint was written.
    Checkpoint(&'a Observables),
    /// Something the user should know before a long run (huge step count, huge output).
    Warning(&'a str),
    /// What the run starts from, where that is not the scene alone (the state `init.from` took).
    Note(&'a str),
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

/// About how many bytes a run needs per node (positions, velocities, forces and the stepper's
/// stages, the membrane's and the bending's per-element data, the sources of the direct sum).
/// Measured: `/usr/bin/time -v lamina run --set sheet.resolution=100 --set time.method=dp54
/// --set stop.t_max=2e-5` (20201 nodes, the stepper with the most stages, direct sum) peaks at
/// 46.9 MB, 2.3 kB per node with the program itself; rounded up. The FMM backend needs more
/// (its operators), so this is a lower bound there.
pub const RUN_BYTES_PER_NODE: u64 = 2500;

/// Rough size of the files a run writes: (observables rows, frames, bytes).
pub fn estimated_output(scene: &Scene, n_nodes: usize, _n_tris: usize) -> (f64, f64, f64) {
    let t = scene.stop.t_max;
    let rows = (t / scene.output.every).floor() + 2.0;
    let frames = if scene.output.frames_every > 0.0 { (t / scene.output.frames_every).floor() + 2.0 } else { 2.0 };
    // a row is 26 numbers of ~12 characters; a frame (point fields, two triangles per node with
    // theirs) measured by `lamina bench vtk`: 84 B per node zlib, 558 B ascii (841-node disc)
    let per_node = match scene.output.vtk_format {
        crate::io::vtk::VtkFormat::Zlib => 90.0,
        crate::io::vtk::VtkFormat::Ascii => 560.0,
    };
    let bytes = rows * 320.0 + frames * n_nodes as f64 * per_node;
    (rows, frames, bytes)
}

/// Output sizes above this are refused (a mistyped `output.every = 1e-9`), above
/// [`OUTPUT_WARN_BYTES`] warned about.
pub const OUTPUT_MAX_BYTES: f64 = 100e9;
pub const OUTPUT_WARN_BYTES: f64 = 1e9;
/// Fixed-step runs needing more steps than this are warned about (with the count).
pub const STEPS_WARN: f64 = 1e7;

/// The output events of a run: rows, frames, checkpoints, and the end time.
struct Events {
    every: f64,
    frames_every: f64,
    checkpoint_every: f64,
    t_max: f64,
    tol: f64,
    next_row: u64,
    next_frame: u64,
    next_ck: u64,
}

impl Events {
    fn row_time(&self, k: u64) -> f64 {
        k as f64 * self.every
    }
    fn frame_time(&self, k: u64) -> f64 {
        if self.frames_every > 0.0 {
            k as f64 * self.frames_every
        } else if k == 0 {
            0.0
        } else {
            f64::INFINITY
        }
    }
    fn ck_time(&self, k: u64) -> f64 {
        if self.checkpoint_every > 0.0 {
            k as f64 * self.checkpoint_every
        } else {
            f64::INFINITY
        }
    }
    /// Mark every row, frame and checkpoint at or before `t` (within the tolerance) done.
    /// Closed form, not one event at a time: an interval far below the time (a checkpoint
    /// interval of 1e-300, say) must not loop for ever.
    fn skip_past(&mut self, t: f64) {
        let t = t + self.tol;
        self.next_row = first_after(self.every, t, self.next_row);
        self.next_ck = first_after(self.checkpoint_every, t, self.next_ck);
        self.next_frame = if self.frames_every > 0.0 {
            first_after(self.frames_every, t, self.next_frame)
        } else if self.next_frame == 0 && t >= 0.0 {
            1
        } else {
            self.next_frame
        };
    }
    /// The next event time.
    fn next(&self) -> f64 {
        self.row_time(self.next_row)
            .min(self.frame_time(self.next_frame))
            .min(self.ck_time(self.next_ck))
            .min(self.t_max)
    }
}

/// The first `k >= k0` with `k * interval > t` (`k0` for an interval that is not positive and
/// finite). From `floor(t / interval)`, corrected for round-off by a bounded number of steps:
/// never a loop over the events themselves (`output.every = 1e308` or a tiny interval).
fn first_after(interval: f64, t: f64, k0: u64) -> u64 {
    if !(interval > 0.0 && interval.is_finite() && t.is_finite()) {
        return k0;
    }
    // `as` saturates: a quotient beyond u64 is u64::MAX, and a negative one 0
    let mut k = ((t / interval).floor() as u64).max(k0);
    for _ in 0..4 {
        if k > k0 && (k - 1) as f64 * interval > t {
            k -= 1;
        } else if k as f64 * interval <= t && k < u64::MAX {
            k += 1;
        } else {
            break;
        }
    }
    k
}

/// One step's ends for dense output: state and time before and after, derivatives when known.
struct Interval<'a> {
    t0: f64,
    x0: &'a [Vec3],
    f0: Option<&'a [Vec3]>,
    t1: f64,
    x1: &'a [Vec3],
    f1: Option<&'a [Vec3]>,
}

/// As [`run_scene`], optionally with a caller-supplied mobility operator (tests, experiments).
pub fn run_scene_with(
    scene: Scene,
    opts: &RunOptions,
    mobility: Option<Box<dyn Mobility>>,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<RunSummary, RunError> {
    let wall = Instant::now();
    // a step given in the scene (before the rules resolve it), and whether it must be its rule's:
    // a given rk4 step beside its given rule (an earlier lamina's scene.toml)
    let dt_given = scene.time.dt.is_some();
    let dt_check =
        dt_given && scene.time.method == Method::Rk4 && (scene.sets("time.dt_factor") || scene.sets("time.dt_max"));
    let Sheet { mut scene, mesh, l_min, flow, axis, l_rest, rest_area } = Sheet::new(scene, Purpose::Run)?;
    let mut warnings: Vec<String> = Vec::new();
    let mut rule_dt = scene.paper_dt(l_min);
    if scene.time.method == Method::Rk4 && (!dt_given || dt_check) && scene.time.stability_limit {
        // the paper's rule ignores bending: cap it at RK4's stability limit of the stiffest mode
        let paper = rule_dt;
        let k_b = crate::model::bending::kb_from_bending_modulus(scene.kb);
        let m0 = crate::solve::precond::self_mobility(&scene.kernel(), l_min);
        let membrane = crate::model::material::Membrane::new(&mesh, scene.law()).map_err(SimError::from)?;
        let bending = crate::model::bending::Bending::new(&mesh, k_b);
        let rate = crate::integrate::explicit::stiffest_rate(
            &membrane,
            (k_b != 0.0).then_some(&bending),
            &mesh.nodes,
            m0,
            scene.ca,
        );
        let limit = 0.9 * crate::integrate::explicit::RK4_REAL_STABILITY / rate;
        rule_dt = paper.min(limit);
        if limit < paper && !dt_given {
            warnings.push(format!(
                "rk4: the paper's step rule gives time.dt = {paper:.3e}, above RK4's stability limit for the \
                 stiffest elastic/bending mode of this mesh ({:.3e} = 2.785 / {rate:.3e}); using 0.9 x that, \
                 {limit:.3e}. time.stability_limit = false restores the paper's rule; time.method = \"imex\" takes \
                 steps set by the tolerance instead",
                limit / 0.9
            ));
            scene.time.dt = Some(limit);
        }
    }
    if let (true, Some(dt)) = (dt_check, scene.time.dt) {
        if !crate::scene::dt_agrees(dt, rule_dt) {
            return Err(RunError::Scene(crate::scene::SceneError::Invalid(format!(
                "time.dt = {dt} disagrees with its rule on this mesh: min(time.dt_factor * ca * l_min, time.dt_max){} \
                 = {rule_dt} (l_min = {l_min}). A scene.toml or --print-scene output of an earlier lamina held the \
                 resolved step beside its rule; remove time.dt to follow the rule, or time.dt_factor and \
                 time.dt_max to fix the step",
                if scene.time.stability_limit { ", capped at 0.9 x the stability limit," } else { "" }
            ))));
        }
    }
    let scene_hash = scene.trajectory_hash();
    let mhash = mesh_hash(&mesh);
    let dir = opts.out.clone();
    let n = mesh.nodes.len();
    let dt = scene.time.dt.expect("resolved");
    let t_max = scene.stop.t_max;
    {
        let (rows, frames, bytes) = estimated_output(&scene, n, mesh.tris.len());
        let what = format!(
            "output.every = {:e} and output.frames_every = {:e} to t_max = {t_max} would write about {rows:.2e} rows and {frames:.2e} frames ({:.1} GB)",
            scene.output.every,
            scene.output.frames_every,
            bytes / 1e9
        );
        if bytes > OUTPUT_MAX_BYTES {
            return Err(RunError::Scene(crate::scene::SceneError::Invalid(format!(
                "{what}, more than {:.0} GB; raise the intervals",
                OUTPUT_MAX_BYTES / 1e9
            ))));
        }
        if bytes > OUTPUT_WARN_BYTES {
            warnings.push(what);
        }
    }
    if scene.time.method == Method::Rk4 && t_max / dt > STEPS_WARN {
        warnings.push(format!(
            "rk4 at time.dt = {dt:.3e} (l_min = {l_min:.3e}) needs about {:.2e} steps to t_max = {t_max}; an adaptive \
             method (time.method = \"bs32\") may need far fewer",
            t_max / dt
        ));
    }

    // Everything that can fail on user input is checked before the folder is touched.
    let ck_path = dir.join("checkpoint.json");
    let man_path = dir.join("manifest.json");
    let csv_path = dir.join("observables.csv");
    // The folder's lock first: a resume reads the folder's state, which another writer would
    // change under it (a fresh run takes it below, before `--force` deletes anything).
    let mut lock = if opts.resume && dir.is_dir() { Some(FolderLock::acquire(&dir)?) } else { None };
    let prev_manifest: Option<Manifest> = if opts.resume {
        std::fs::read_to_string(&man_path).ok().and_then(|s| serde_json::from_str(&s).ok())
    } else {
        None
    };
    if opts.resume && !ck_path.exists() {
        let msg = match &prev_manifest {
            Some(m) if m.scene.output.checkpoint_every == 0.0 => format!(
                "--resume: this run (status \"{}\") has no checkpoint.json: it ran with output.checkpoint_every = 0, which writes a checkpoint only at its end, and it was killed before that. It cannot be resumed; start it again (--force)",
                m.status
            ),
            _ => "--resume: no checkpoint.json here to resume from".into(),
        };
        return Err(FolderError::Folder { path: dir.clone(), msg }.into());
    }
    let resume_ck = if opts.resume { Some(read_checkpoint(&dir)?) } else { None };
    if let Some(ck) = &resume_ck {
        if ck.scene_hash != scene_hash {
            return Err(FolderError::Checkpoint {
                path: ck_path.clone(),
                msg: format!(
                    "--resume: the scene differs from the one this run was started with (hash {} vs {}); only name, stop.* and output.* may change (see {}/scene.toml)",
                    ck.scene_hash, scene_hash, dir.display()
                ),
            }.into());
        }
        if ck.mesh_hash != mhash || ck.x.len() != mesh.nodes.len() {
            return Err(
                FolderError::Checkpoint { path: ck_path.clone(), msg: "--resume: the mesh differs".into() }.into()
            );
        }
        validate_checkpoint(ck, &ck_path, n)?;
        if ck.finished && ck.t_out.unwrap_or(ck.t) >= t_max {
            // Nothing to do, and nothing is rewritten: the manifest keeps its record.
            let m = prev_manifest.as_ref();
            let last = m.and_then(|m| m.last.clone()).unwrap_or_default();
            return Ok(RunSummary {
                outcome: m.and_then(|m| m.outcome).unwrap_or(Outcome::TMax),
                message: format!("already finished at t = {}; raise stop.t_max to continue", last.t),
                out: dir,
                t: last.t,
                steps: ck.steps,
                rejected_steps: ck.rejected_steps,
                wall_time_s: 0.0,
                last,
            });
        }
    }
    // Rows of a resumed run up to the checkpoint's last output time are kept; an unreadable
    // observables.csv is refused rather than losing them.
    let old_rows: Vec<Observables> = match &resume_ck {
        Some(ck) if csv_path.exists() => {
            let t_keep = ck.t_out.unwrap_or(ck.t);
            let rows = read_observables(&csv_path).map_err(|e| FolderError::Checkpoint {
                path: csv_path.clone(),
                msg: format!(
                    "--resume: {e}; the rows up to the checkpoint (t = {t_keep}) would be lost, so nothing was changed. Repair the file (or move it away to resume without those rows)"
                ),
            })?;
            rows.into_iter().filter(|o| o.t <= t_keep * (1.0 + 1e-12)).collect()
        }
        _ => Vec::new(),
    };
    let (x0, init_note) = match &resume_ck {
        Some(ck) => (ck.x.clone(), None),
        None => setup::initial_state(&scene, &mesh, l_min)?,
    };
    // invariant subspaces are kept by the dynamics, so the resumed state tells as well as the start
    let invariant = observables::invariant_subspaces(&x0);
    if resume_ck.is_none() {
        let l0 = observables::measure_shape(&x0, &mesh.tris, rest_area, axis).l;
        if l0 > scene.stop.max_stretch * l_rest {
            return Err(RunError::Init(format!(
                "the initial state (init.stretch / init.from) has l = {l0:.4e}, already beyond stop.max_stretch * l_rest = {:.4e} (l_rest = {l_rest:.4}, the rest mesh's extent along the flow axis); raise stop.max_stretch",
                scene.stop.max_stretch * l_rest
            )));
        }
    }
    let mut sys = setup::system(&scene, &mesh, flow, mobility)?;
    let describe = sys.mobility().describe();
    if resume_ck.is_none() {
        // A bad initial state is the scene's fault, not the step's: say so before any step.
        if let Err(e) = sys.compute_forces(&x0) {
            let cause = match &e {
                SimError::Element(el) => el.to_string(),
                other => other.to_string(),
            };
            return Err(RunError::Init(format!(
                "the initial state, before any step, is not valid: {cause}. It comes from init.stretch = {:?}, init.rotate = {:?}, init.noise = {} (in units of l_min){}; reduce init.noise or the stretch",
                scene.init.stretch,
                scene.init.rotate,
                scene.init.noise,
                scene.init.from.as_ref().map(|p| format!(", init.from = {}", p.display())).unwrap_or_default()
            )));
        }
    }
    let h_init = scene.time.h_init.unwrap_or(dt);
    let mut stepper = match scene.time.method {
        Method::Rk4 => Stepper::Rk4 { rk: Rk4::new(n), dt },
        Method::Imex => {
            let ros = Rosenbrock::new(&ROS34PW2, n, h_init, scene.time.rtol, scene.time.atol);
            let m0 = crate::solve::precond::self_mobility(&scene.kernel(), l_min);
            Stepper::Imex { ros: Box::new(ros), lin: Box::new(SheetImplicit::new(n, m0)) }
        }
        m => {
            let tab = if m == Method::Bs32 { &BS32 } else { &DP54 };
            Stepper::Erk(Erk::new(tab, n, h_init, scene.time.rtol, scene.time.atol))
        }
    };
    if let Some(ck) = &resume_ck {
        stepper.set_controller(ck.h, ck.err_prev);
        if let Some(st) = &ck.implicit {
            stepper.restore_reuse(st.clone());
        }
    }
    let t0 = resume_ck.as_ref().map(|c| c.t).unwrap_or(0.0);
    let mut sim = Simulation::new(sys, stepper, x0, t0, l_min);

    if lock.is_none() {
        lock = Some(FolderLock::acquire(&dir)?);
    }
    // held until this function returns: every file below is written under it
    let _lock = lock;
    prepare_folder(&opts.out, opts.resume, opts.force)?;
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
        t: resume_ck.as_ref().map(|c| c.t_out.unwrap_or(c.t)).unwrap_or(0.0),
        steps: 0,
        rejected_steps: 0,
        last: prev_manifest.as_ref().and_then(|m| m.last.clone()),
        invariant_start: Vec::new(),
        implicit: None,
        provenance: Some(crate::provenance::Provenance::capture(false)),
    };
    let wall_before = manifest.wall_time_total_s;
    write_json(&man_path, &manifest)?;
    let scene_path = dir.join("scene.toml");
    std::fs::write(&scene_path, scene.to_toml()).map_err(io_err(&scene_path))?;

    // Observables file: new, or the kept rows of a resumed run.
    let mut frames: Vec<(f64, String)> = Vec::new();
    let mut hist = History::default();
    let mut ev = Events {
        every: scene.output.every,
        frames_every: scene.output.frames_every,
        checkpoint_every: scene.output.checkpoint_every,
        t_max,
        // Events within this of each other, or of a step's end, are one. Relative to the row
        // interval, but never above 1e-9 t_max: with `output.every` far above `t_max` (1e10
        // with t_max = 50), a tolerance of the interval's size would end the run early and
        // report t_max reached.
        tol: 1e-9 * scene.output.every.min(t_max),
        next_row: 0,
        next_frame: 0,
        next_ck: 1,
    };
    let mut csv_text = String::new();
    csv_text.push_str(&Observables::csv_header());
    csv_text.push('\n');
    let mut last_h = sim.stepper.h();
    if let Some(ck) = &resume_ck {
        last_h = ck.h_last.unwrap_or(ck.h);
        sim.steps = ck.steps;
        sim.rejected = ck.rejected_steps;
        frames = ck.frames.clone();
        // Frames deleted since (a removed frames/ folder): sheet.pvd would list files that
        // are not there. They cannot be recomputed, and the run itself (checkpoint, rows) is
        // whole, so it goes on; the collection lists only the frames that exist, with a warning.
        let missing: Vec<String> =
            frames.iter().filter(|(_, f)| !dir.join(f).is_file()).map(|(_, f)| f.clone()).collect();
        if !missing.is_empty() {
            frames.retain(|(_, f)| dir.join(f).is_file());
            warnings.push(format!(
                "--resume: {} of the {} frames that sheet.pvd listed are missing ({}{}); sheet.pvd now lists the {} that exist, and the run goes on",
                missing.len(),
                ck.frames.len(),
                missing.iter().take(3).cloned().collect::<Vec<_>>().join(", "),
                if missing.len() > 3 { ", ..." } else { "" },
                frames.len()
            ));
        }
        hist = History { l: ck.l_history.clone(), sym: ck.sym_history.clone() };
        ev.next_row = ck.next_row;
        ev.next_frame = ck.next_frame;
        ev.next_ck = ck.next_checkpoint;
        for o in &old_rows {
            csv_text.push_str(&o.csv_row());
            csv_text.push('\n');
        }
    }
    write_atomic(&csv_path, csv_text.as_bytes())?;
    let mut csv =
        std::io::BufWriter::new(std::fs::OpenOptions::new().append(true).open(&csv_path).map_err(io_err(&csv_path))?);
    if resume_ck.is_some() {
        write_pvd(&dir.join("sheet.pvd"), &frames)?;
    }

    if let Some(n) = &init_note {
        progress(Progress::Note(n));
    }
    for w in &warnings {
        progress(Progress::Warning(w));
    }
    progress(Progress::Start { t0: manifest.t, t_max, n_nodes: n, describe: &describe });

    let mut v = vec![[0.0; 3]; n];
    let mut xe = vec![[0.0; 3]; n];
    let mut last = manifest.last.clone().unwrap_or_default();
    let mut outcome: Option<Outcome> = None;
    let mut message = String::new();
    let mut last_frame_t = f64::NEG_INFINITY;
    let mut t_out = manifest.t;
    // a resumed run's checkpoint state, if within the bound, until a row replaces it
    let mut bounded: Option<(f64, Vec<Vec3>)> = resume_ck
        .as_ref()
        .filter(|_| {
            observables::measure_shape(&sim.x, &mesh.tris, rest_area, axis).l <= scene.stop.max_stretch * l_rest
        })
        .map(|_| (sim.t, sim.x.clone()));

    // Measure a state at time t.
    let mut measure =
        |sys: &mut System, x: &[Vec3], v: &mut [Vec3], t: f64, steps: u64, h: f64| -> Result<Observables, SimError> {
            let d = sys.velocity(x, v)?;
            let mut o = observables::measure_shape(x, &mesh.tris, rest_area, axis);
            o.t = t;
            o.step = steps;
            o.h = h;
            o.e_elastic = d.elastic_energy;
            o.e_bending = d.bending_energy;
            let (vmax, resid) = observables::speeds(x, v, flow.speed_scale());
            o.vmax = vmax;
            o.resid = resid;
            let dp = observables::force_dipole(x, sys.force());
            o.dipole_xx = dp[0];
            o.dipole_yy = dp[1];
            o.dipole_zz = dp[2];
            o.dipole_xy = dp[3];
            Ok(o)
        };
    // Frame files are numbered in order of writing (a frame at the time of the last one replaces it).
    let vtk_format = scene.output.vtk_format;
    let mut frame =
        |sys: &System, x: &[Vec3], v: &[Vec3], t: f64, frames: &mut Vec<(f64, String)>| -> Result<(), RunError> {
            // the number after the last listed frame's (which is its index unless frames were
            // dropped on resume: then a new frame must not overwrite one still listed)
            let next_number = |frames: &[(f64, String)]| -> usize {
                frames.last().and_then(|(_, f)| frame_number(f)).map(|k| k + 1).unwrap_or(frames.len())
            };
            let name = match frames.last() {
                Some((tl, f)) if *tl == t => {
                    let f = f.clone();
                    frames.pop();
                    f
                }
                _ => format!("frames/frame_{:05}.vtp", next_number(frames).max(frames.len())),
            };
            write_frame(&dir.join(&name), sys, x, v, vtk_format, &[("TimeValue", t)])?;
            frames.push((t, name));
            Ok(write_pvd(&dir.join("sheet.pvd"), frames)?)
        };

    // Handle every output event in (iv.t0, iv.t1] (or at iv.t1 == iv.t0 for the start): the
    // state at an event time is interpolated (cubic Hermite) from the step's ends, so output
    // times never shorten a step. Returns whether a checkpoint is due.
    #[allow(clippy::too_many_arguments)]
    fn events_in(
        iv: &Interval<'_>,
        ev: &mut Events,
        sim: &mut Simulation,
        fbuf: &mut [Vec<Vec3>; 2],
        xe: &mut [Vec3],
        v: &mut [Vec3],
        last_h: f64,
        scene: &Scene,
        l_rest: f64,
        state: &mut LoopState<'_>,
        measure: &mut MeasureFn<'_>,
        frame: &mut FrameFn<'_>,
        csv: &mut dyn Write,
        csv_path: &Path,
        progress: &mut dyn FnMut(Progress<'_>),
    ) -> Result<bool, RunError> {
        let mut ck_due = false;
        let mut have_f = [iv.f0.is_some(), iv.f1.is_some()];
        if let Some(f) = iv.f0 {
            fbuf[0].copy_from_slice(f);
        }
        if let Some(f) = iv.f1 {
            fbuf[1].copy_from_slice(f);
        }
        while state.outcome.is_none() {
            let te = ev.next();
            if te > iv.t1 + ev.tol {
                break;
            }
            // te is the earliest pending event; every kind due within the tolerance fires now
            let on_row = ev.row_time(ev.next_row) <= te + ev.tol;
            let at_end = ev.t_max <= te + ev.tol;
            let is_row = on_row || at_end;
            let is_frame = ev.frame_time(ev.next_frame) <= te + ev.tol;
            let is_ck = ev.ck_time(ev.next_ck) <= te + ev.tol;
            if is_row || is_frame {
                // the state at te
                let h = iv.t1 - iv.t0;
                if (iv.t1 - te).abs() <= ev.tol || h <= 0.0 {
                    xe.copy_from_slice(iv.x1);
                } else if (te - iv.t0).abs() <= ev.tol {
                    xe.copy_from_slice(iv.x0);
                } else {
                    for (k, x) in [iv.x0, iv.x1].into_iter().enumerate() {
                        if !have_f[k] {
                            if let Err(e) = sim.sys.velocity(x, &mut fbuf[k]) {
                                state.fail(te, &e);
                                return Ok(ck_due);
                            }
                            have_f[k] = true;
                        }
                    }
                    let theta = ((te - iv.t0) / h).clamp(0.0, 1.0);
                    crate::integrate::explicit::hermite(iv.x0, &fbuf[0], iv.x1, &fbuf[1], h, theta, xe);
                }
                match measure(&mut sim.sys, xe, v, te, sim.steps, last_h) {
                    Ok(o) => *state.last = o,
                    Err(e) => {
                        state.fail(te, &e);
                        return Ok(ck_due);
                    }
                }
                *state.t_out = te;
            }
            let last = &*state.last;
            if is_row {
                writeln!(csv, "{}", last.csv_row()).map_err(io_err(csv_path))?;
                state.hist.l.push((last.t, last.l));
                state.hist.sym.push((last.t, symmetry_measures(last)));
                progress(Progress::Row(last));
                if on_row {
                    ev.next_row += 1;
                }
                // stop criteria
                if !last.l.is_finite() {
                    *state.outcome = Some(Outcome::Failed);
                    *state.message = format!("at t = {te:.6}: non-finite stretched length");
                } else if last.l > scene.stop.max_stretch * l_rest {
                    *state.outcome = Some(Outcome::Unbounded);
                    *state.message = format!(
                        "l = {:.4} exceeds stop.max_stretch * l_rest = {:.4}",
                        last.l,
                        scene.stop.max_stretch * l_rest
                    );
                } else {
                    // within the bound: the state a hysteresis down case starts from, should
                    // this run end unbounded ([`BOUNDED_FILE`])
                    match state.bounded.as_mut() {
                        Some((tb, xb)) => {
                            *tb = te;
                            xb.copy_from_slice(xe);
                        }
                        None => *state.bounded = Some((te, xe.to_vec())),
                    }
                }
                if state.outcome.is_none() && scene.stop.steady_tol > 0.0 && last.resid < scene.stop.steady_tol {
                    let w = scene.stop.steady_window;
                    let past = state.hist.l.iter().rev().find(|(t, _)| *t <= last.t - w + ev.tol);
                    let past_sym = state.hist.sym.iter().rev().find(|(t, _)| *t <= last.t - w + ev.tol);
                    if let (Some((_, lp)), Some((_, sp))) = (past, past_sym) {
                        let rel = (last.l - lp).abs() / last.l;
                        let growing = growing_departure(sp, &symmetry_measures(last), scene.stop.steady_tol);
                        if rel < scene.stop.steady_tol && growing.is_none() {
                            *state.outcome = Some(Outcome::Steady);
                            *state.message = format!(
                                "steady: resid = {:.3e} < {:.1e} and |dl|/l = {:.3e} over the last {} time units",
                                last.resid, scene.stop.steady_tol, rel, w
                            );
                        }
                    }
                }
                if state.outcome.is_none() && at_end {
                    *state.outcome = Some(Outcome::TMax);
                    *state.message = format!("reached t_max = {}", ev.t_max);
                }
                // keep only the history the steady check needs
                let keep_from = last.t - scene.stop.steady_window - 2.0 * ev.every;
                state.hist.l.retain(|(t, _)| *t >= keep_from);
                state.hist.sym.retain(|(t, _)| *t >= keep_from);
            }
            if is_frame {
                frame(&sim.sys, xe, v, te, state.frames)?;
                *state.last_frame_t = te;
                ev.next_frame += 1;
            }
            if is_ck {
                // one checkpoint after the step, however many multiples of the interval it
                // passed (a tiny output.checkpoint_every must not loop over them)
                ev.next_ck = first_after(ev.checkpoint_every, iv.t1.max(te) + ev.tol, ev.next_ck + 1);
                ck_due = true;
            }
        }
        Ok(ck_due)
    }

    let mut fbuf = [vec![[0.0; 3]; n], vec![[0.0; 3]; n]];
    let mut x_prev = sim.x.clone();
    let interrupted = |o: &RunOptions| o.interrupt.as_ref().map(|f| f.load(Ordering::SeqCst)).unwrap_or(0);

    // The first interval: the start itself (a fresh run's t = 0 events), or the pending events
    // of a resumed run's last step (a run that stopped between its last two steps).
    {
        let mut st = LoopState {
            outcome: &mut outcome,
            message: &mut message,
            last: &mut last,
            hist: &mut hist,
            frames: &mut frames,
            last_frame_t: &mut last_frame_t,
            t_out: &mut t_out,
            bounded: &mut bounded,
        };
        let x1 = sim.x.clone();
        let prev = resume_ck.as_ref().and_then(|c| c.prev.clone());
        let (t_a, x_a) = match &prev {
            Some((tp, xp)) => (*tp, xp.as_slice()),
            None => (sim.t, x1.as_slice()),
        };
        let iv = Interval { t0: t_a, x0: x_a, f0: None, t1: sim.t, x1: &x1, f1: None };
        events_in(
            &iv,
            &mut ev,
            &mut sim,
            &mut fbuf,
            &mut xe,
            &mut v,
            last_h,
            &scene,
            l_rest,
            &mut st,
            &mut measure,
            &mut frame,
            &mut csv,
            &csv_path,
            progress,
        )?;
    }
    if outcome.is_none() && scene.flow.recenter {
        if let Err(e) = sim.recenter_keeping_stages() {
            outcome = Some(Outcome::Failed);
            message = format!("at t = {:.6}: {e}", sim.t);
        }
    }
    let mut stop_prev: Option<(f64, Vec<Vec3>)> = None;
    while outcome.is_none() {
        x_prev.copy_from_slice(&sim.x);
        let t_prev = sim.t;
        match sim.step_once() {
            Ok(h) => last_h = h,
            Err(e) => {
                outcome = Some(Outcome::Failed);
                message = format!("at t = {:.6}: {e}", sim.t);
                break;
            }
        }
        let ck_due = if ev.next() <= sim.t + ev.tol {
            let mut st = LoopState {
                outcome: &mut outcome,
                message: &mut message,
                last: &mut last,
                hist: &mut hist,
                frames: &mut frames,
                last_frame_t: &mut last_frame_t,
                t_out: &mut t_out,
                bounded: &mut bounded,
            };
            let x1 = sim.x.clone();
            let (f0, f1) = {
                let (a, b) = sim.stepper.end_derivatives();
                (a.map(|v| v.to_vec()), b.map(|v| v.to_vec()))
            };
            let iv = Interval { t0: t_prev, x0: &x_prev, f0: f0.as_deref(), t1: sim.t, x1: &x1, f1: f1.as_deref() };
            events_in(
                &iv,
                &mut ev,
                &mut sim,
                &mut fbuf,
                &mut xe,
                &mut v,
                last_h,
                &scene,
                l_rest,
                &mut st,
                &mut measure,
                &mut frame,
                &mut csv,
                &csv_path,
                progress,
            )?
        } else {
            false
        };
        if outcome.is_some() {
            if t_out < sim.t {
                stop_prev = Some((t_prev, x_prev.clone()));
            }
            break;
        }
        let signal = interrupted(opts);
        if ck_due || signal != 0 {
            let ck = make_checkpoint(&sim, &scene_hash, &mhash, &ev, &frames, &hist, false, None, None, last_h);
            csv.flush().map_err(io_err(&csv_path))?;
            write_json(&ck_path, &ck)?;
            manifest.t = t_out;
            manifest.steps = sim.steps;
            manifest.rejected_steps = sim.rejected;
            manifest.last = Some(last.clone());
            manifest.wall_time_s = wall.elapsed().as_secs_f64();
            manifest.wall_time_total_s = wall_before + manifest.wall_time_s;
            if signal != 0 {
                manifest.status = "interrupted".into();
                manifest.message = format!(
                    "interrupted by signal {signal} at t = {:.6} (step {}); the checkpoint holds that state: continue with lamina run --resume --out {}",
                    sim.t,
                    sim.steps,
                    dir.display()
                );
                message = manifest.message.clone();
                manifest.provenance = Some(crate::provenance::Provenance::capture(true));
            }
            write_json(&man_path, &manifest)?;
            progress(Progress::Checkpoint(&last));
            if signal != 0 {
                outcome = Some(Outcome::Interrupted);
                break;
            }
        }
        if scene.flow.recenter {
            if let Err(e) = sim.recenter_keeping_stages() {
                outcome = Some(Outcome::Failed);
                message = format!("at t = {:.6}: {e}", sim.t);
                break;
            }
        }
    }
    let outcome = outcome.unwrap_or(Outcome::Failed);
    if outcome == Outcome::Steady && !invariant.is_empty() {
        // the run's own scene, with the start's perturbations reset (init.from applies them again)
        let mut reset = String::new();
        if scene.init.stretch != [1.0; 3] {
            reset.push_str(" --set 'init.stretch=[1, 1, 1]'");
        }
        if scene.init.rotate != [0.0; 3] {
            reset.push_str(" --set 'init.rotate=[0, 0, 0]'");
        }
        message.push_str(&format!(
            "; but the start lies in the invariant subspace(s) {} of the dynamics, so no instability out of them \
             could grow: this may be a saddle. Perturb the start (init.noise, init.rotate) or check its \
             eigenvalues (lamina steady {}/scene.toml --set init.from={}{reset} --eigs 4)",
            invariant.join(", "),
            dir.display(),
            dir.display()
        ));
        progress(Progress::Warning(&format!(
            "steady state from a start in the invariant subspace(s) {}: it may be a saddle",
            invariant.join(", ")
        )));
    }
    manifest.invariant_start = invariant.iter().map(|s| s.to_string()).collect();
    csv.flush().map_err(io_err(&csv_path))?;
    if outcome == Outcome::Interrupted {
        return Ok(RunSummary {
            outcome,
            message,
            out: dir,
            t: sim.t,
            steps: sim.steps,
            rejected_steps: sim.rejected,
            wall_time_s: wall.elapsed().as_secs_f64(),
            last,
        });
    }

    // Final frame unless one was just written: the last output state, or for a failure the
    // last good state.
    if outcome == Outcome::Failed {
        if last_frame_t != sim.t {
            let x = sim.x.clone();
            if sim.sys.velocity(&x, &mut v).is_err() {
                v.iter_mut().for_each(|p| *p = [f64::NAN; 3]);
            }
            let _ = frame(&sim.sys, &x, &v, sim.t, &mut frames);
        }
    } else if last_frame_t != t_out {
        let _ = frame(&sim.sys, &xe, &v, t_out, &mut frames);
    }
    // A failed run's events up to its last good state are done; a stopped one keeps the
    // state before its last step so that a resumed run can still produce the outputs of
    // that step after the stop time.
    if outcome == Outcome::Failed {
        t_out = sim.t;
        ev.skip_past(sim.t);
    } else {
        ev.next_ck = first_after(ev.checkpoint_every, t_out + ev.tol, ev.next_ck);
    }
    let mut ck = make_checkpoint(&sim, &scene_hash, &mhash, &ev, &frames, &hist, true, Some(t_out), stop_prev, last_h);
    if outcome != Outcome::Failed && xe != sim.x {
        ck.x_out = Some(xe.clone());
    }
    write_json(&ck_path, &ck)?;
    let bounded_path = dir.join(BOUNDED_FILE);
    match (&bounded, outcome) {
        (Some((tb, xb)), Outcome::Unbounded) => {
            let mut b = make_checkpoint(
                &sim,
                &scene_hash,
                &mhash,
                &ev,
                &[],
                &History::default(),
                true,
                Some(*tb),
                None,
                last_h,
            );
            b.t = *tb;
            b.x = xb.clone();
            write_json(&bounded_path, &b)?;
        }
        // a resumed run that ran away before any row within the bound keeps the earlier file
        (None, Outcome::Unbounded) => {}
        // a resumed run that no longer ends unbounded (another stop.max_stretch)
        _ if bounded_path.exists() => std::fs::remove_file(&bounded_path).map_err(io_err(&bounded_path))?,
        _ => {}
    }
    let wall_s = wall.elapsed().as_secs_f64();
    manifest.status = "finished".into();
    manifest.outcome = Some(outcome);
    manifest.message = message.clone();
    manifest.t = t_out;
    manifest.steps = sim.steps;
    manifest.rejected_steps = sim.rejected;
    manifest.last = Some(last.clone());
    manifest.implicit = sim.stepper.implicit_work();
    manifest.wall_time_s = wall_s;
    manifest.wall_time_total_s = wall_before + wall_s;
    manifest.provenance = Some(crate::provenance::Provenance::capture(true));
    write_json(&man_path, &manifest)?;
    Ok(RunSummary {
        outcome,
        message,
        out: dir,
        t: t_out,
        steps: sim.steps,
        rejected_steps: sim.rejected,
        wall_time_s: wall_s,
        last,
    })
}

/// What a run that ends `unbounded` writes besides its checkpoint: its last output state within
/// `stop.max_stretch * l_rest` (the row before `l` crossed it), as a checkpoint file whose `t`
/// and `x` are that row's (its counters are the run's end; it is not for `--resume`).
/// `init.from = "DIR/bounded.json"` starts from it: a hysteresis down-sweep case whose upper
/// neighbour ran away starts there, since its final state is beyond the bound that a start
/// must respect.
pub const BOUNDED_FILE: &str = "bounded.json";

/// `N` of `frames/frame_NNNNN.vtp`.
fn frame_number(name: &str) -> Option<usize> {
    name.strip_prefix("frames/frame_")?.strip_suffix(".vtp")?.parse().ok()
}

/// Measure a state: `(system, x, velocity out, t, steps, h)`.
type MeasureFn<'a> = dyn FnMut(&mut System, &[Vec3], &mut [Vec3], f64, u64, f64) -> Result<Observables, SimError> + 'a;
/// Write a frame: `(system, x, v, t, frames)`.
type FrameFn<'a> = dyn FnMut(&System, &[Vec3], &[Vec3], f64, &mut Vec<(f64, String)>) -> Result<(), RunError> + 'a;

/// What the steady test looks back on: `l` and the [`symmetry_measures`] at the output rows of
/// the last `stop.steady_window` (kept in the checkpoint, so a resumed run decides as the
/// uninterrupted one would).
#[derive(Default)]
struct History {
    l: Vec<(f64, f64)>,
    sym: Vec<(f64, [f64; 4])>,
}

/// Departures from the invariant subspaces (mirror symmetry about the three coordinate planes,
/// flatness): `mirror_x`, `mirror_y`, `mirror_z` and `lz / l`, all dimensionless.
pub fn symmetry_measures(o: &Observables) -> [f64; 4] {
    [o.mirror_x, o.mirror_y, o.mirror_z, if o.l > 0.0 { o.lz / o.l } else { 0.0 }]
}

/// Below this a symmetry measure is round-off (or a start in the invariant subspace, which the
/// `steady` message flags separately): its growth is not watched.
pub const SYMMETRY_FLOOR: f64 = 1e-10;

/// The first symmetry measure (index into [`symmetry_measures`]) that grew by more than `tol`
/// relative over the window, from `past` to `now`, and is above [`SYMMETRY_FLOOR`].
///
/// Why: a slowly unstable state is left along a mode that starts small. Its speed is its
/// amplitude times its growth rate, far below the approach's, so the node-speed and `l` tests
/// pass while the mode grows (`validation/rectangle-pitchfork`: `mirror_y` doubling every 5 time
/// units at 5e-6 when the old test said `steady` at t = 50). Every symmetry-breaking mode of
/// these sheets shows in one of the measures; growth only is tested, since a measure decaying
/// to zero (a stable symmetric state) changes by a large relative amount forever.
pub fn growing_departure(past: &[f64; 4], now: &[f64; 4], tol: f64) -> Option<usize> {
    (0..4).find(|&k| now[k] > SYMMETRY_FLOOR && now[k] - past[k] > tol * now[k])
}

/// The mutable state the event handler updates.
struct LoopState<'a> {
    outcome: &'a mut Option<Outcome>,
    message: &'a mut String,
    last: &'a mut Observables,
    hist: &'a mut History,
    frames: &'a mut Vec<(f64, String)>,
    last_frame_t: &'a mut f64,
    t_out: &'a mut f64,
    /// The last output state within `stop.max_stretch` (time, positions).
    bounded: &'a mut Option<(f64, Vec<Vec3>)>,
}

impl LoopState<'_> {
    fn fail(&mut self, t: f64, e: &SimError) {
        *self.outcome = Some(Outcome::Failed);
        *self.message = format!("at t = {t:.6}: {e}");
    }
}

#[allow(clippy::too_many_arguments)]
fn make_checkpoint(
    sim: &Simulation,
    scene_hash: &str,
    mesh_hash: &str,
    ev: &Events,
    frames: &[(f64, String)],
    hist: &History,
    finished: bool,
    t_out: Option<f64>,
    prev: Option<(f64, Vec<Vec3>)>,
    h_last: f64,
) -> Checkpoint {
    let (h, err_prev) = sim.stepper.controller();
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
        next_row: ev.next_row,
        next_frame: ev.next_frame,
        next_checkpoint: ev.next_ck,
        frames: frames.to_vec(),
        l_history: hist.l.clone(),
        sym_history: hist.sym.clone(),
        finished,
        x: sim.x.clone(),
        t_out,
        prev,
        h_last: Some(h_last),
        x_out: None,
        implicit: sim.stepper.reuse_state(),
    }
}
