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

use crate::integrate::explicit::{BS32, DP54};
pub use crate::io::folder::Outcome;
use crate::io::folder::{
    mesh_hash, read_checkpoint, read_observables, validate_checkpoint, Checkpoint, FolderError, FolderLock, Manifest,
    RunSection, Status,
};
use crate::model::mobility::Mobility;
use crate::model::observables::{self, Observables};
use crate::model::system::{SimError, System};
use crate::run::events::{first_after, Dense, Events, Interval};
use crate::run::recorder::{Recorder, Resumed, Sink, Snapshot};
use crate::run::setup::{self, Purpose, Sheet};
use crate::run::simulation::{Simulation, Stepper};
pub use crate::run::stop::{growing_departure, symmetry_measures, SYMMETRY_FLOOR};
use crate::run::stop::{History, StopRules};
use crate::scene::{Method, Scene};
use crate::Vec3;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

pub use super::error::RunError;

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

pub use super::setup::RUN_BYTES_PER_NODE;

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

pub use super::recorder::BOUNDED_FILE;

/// As [`run_scene`], optionally with a caller-supplied mobility operator (tests, experiments).
///
/// The parts: `RunPlan::plan` (the scene on its mesh, the step rules, the output estimates and
/// a resume's folder, all checked before anything is written), `RunPlan::simulation` (the
/// start, the system and the stepper), the `Recorder` (the folder's files, behind the loop's
/// sink), the `RunLoop` (steps, output events, stop rules) and `RunLoop::finish`.
pub fn run_scene_with(
    scene: Scene,
    opts: &RunOptions,
    mobility: Option<Box<dyn Mobility>>,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<RunSummary, RunError> {
    let wall = Instant::now();
    let mut plan = match RunPlan::plan(scene, opts)? {
        Planned::Run(p) => *p,
        Planned::Finished(s) => return Ok(*s),
    };
    let start = plan.simulation(mobility)?;
    let resumed = plan.resume_ck.as_ref().map(|ck| Resumed { ck, rows: &plan.old_rows });
    let mut rec = Recorder::create(
        &plan.dir,
        opts.resume,
        opts.force,
        plan.lock.take(),
        plan.manifest(&start.describe),
        resumed,
        wall,
        &mut plan.warnings,
    )?;
    if let Some(n) = &start.init_note {
        progress(Progress::Note(n));
    }
    for w in &plan.warnings {
        progress(Progress::Warning(w));
    }
    let n = plan.sheet.mesh.nodes.len();
    progress(Progress::Start { t0: rec.manifest.t, t_max: plan.t_max, n_nodes: n, describe: &start.describe });
    let mut lp = RunLoop::new(&plan, start.sim, &rec.manifest);
    let stop_prev = lp.run(plan.resume_ck.as_ref().and_then(|c| c.prev.clone()), &mut rec, opts, progress)?;
    lp.finish(&plan, &start.invariant, stop_prev, &mut rec, progress)
}

/// [`RunPlan::plan`]: a run to do, or a resumed run that has nothing left to do.
enum Planned {
    Run(Box<RunPlan>),
    Finished(Box<RunSummary>),
}

/// A run checked and planned before anything is written: the scene resolved on its mesh with
/// its step rules, and for `--resume` the folder's checkpoint, manifest and rows (under the
/// folder's lock).
struct RunPlan {
    sheet: Sheet,
    warnings: Vec<String>,
    scene_hash: String,
    mesh_hash: String,
    dir: PathBuf,
    dt: f64,
    t_max: f64,
    /// Taken before a resume reads the folder (a fresh run takes it in [`Recorder::create`]).
    lock: Option<FolderLock>,
    prev_manifest: Option<Manifest>,
    resume_ck: Option<Checkpoint>,
    /// A resumed run's rows up to its checkpoint's last output time.
    old_rows: Vec<Observables>,
}

/// The simulation a run starts with ([`RunPlan::simulation`]).
struct Start {
    sim: Simulation,
    /// The mobility in words.
    describe: String,
    /// Which state `init.from` took.
    init_note: Option<String>,
    /// The invariant subspaces the start lies in.
    invariant: Vec<&'static str>,
}

impl RunPlan {
    /// Everything that can fail on user input, checked before the folder is touched.
    fn plan(scene: Scene, opts: &RunOptions) -> Result<Planned, RunError> {
        // a step given in the scene (before the rules resolve it), and whether it must be its
        // rule's: a given rk4 step beside its given rule (an earlier lamina's scene.toml)
        let dt_given = scene.time.dt.is_some();
        let dt_check =
            dt_given && scene.time.method == Method::Rk4 && (scene.sets("time.dt_factor") || scene.sets("time.dt_max"));
        let mut sheet = Sheet::new(scene, Purpose::Run)?;
        let mut warnings: Vec<String> = Vec::new();
        step_rules(&mut sheet, dt_given, dt_check, &mut warnings)?;
        let scene = &sheet.scene;
        let (mesh, l_min) = (&sheet.mesh, sheet.l_min);
        let scene_hash = scene.trajectory_hash();
        let mhash = mesh_hash(mesh);
        let dir = opts.out.clone();
        let n = mesh.nodes.len();
        let dt = scene.time.dt.expect("resolved");
        let t_max = scene.stop.t_max;
        {
            let (rows, frames, bytes) = estimated_output(scene, n, mesh.tris.len());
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
        let mut plan = RunPlan {
            sheet,
            warnings,
            scene_hash,
            mesh_hash: mhash,
            dir,
            dt,
            t_max,
            lock: None,
            prev_manifest: None,
            resume_ck: None,
            old_rows: Vec::new(),
        };
        if opts.resume {
            if let Some(done) = plan.read_resume()? {
                return Ok(Planned::Finished(Box::new(done)));
            }
        }
        Ok(Planned::Run(Box::new(plan)))
    }

    /// `--resume`: the folder's lock, manifest, checkpoint (checked against this scene and
    /// mesh) and rows; a summary when the run has finished already (nothing is rewritten).
    fn read_resume(&mut self) -> Result<Option<RunSummary>, RunError> {
        let dir = &self.dir;
        let ck_path = dir.join("checkpoint.json");
        let man_path = dir.join("manifest.json");
        let csv_path = dir.join("observables.csv");
        // The folder's lock first: a resume reads the folder's state, which another writer would
        // change under it (a fresh run takes it later, before `--force` deletes anything).
        if dir.is_dir() {
            self.lock = Some(FolderLock::acquire(dir)?);
        }
        self.prev_manifest = std::fs::read_to_string(&man_path).ok().and_then(|s| serde_json::from_str(&s).ok());
        if !ck_path.exists() {
            let msg = match &self.prev_manifest {
                Some(m) if m.scene.output.checkpoint_every == 0.0 => format!(
                    "--resume: this run (status \"{}\") has no checkpoint.json: it ran with output.checkpoint_every = 0, which writes a checkpoint only at its end, and it was killed before that. It cannot be resumed; start it again (--force)",
                    m.status
                ),
                _ => "--resume: no checkpoint.json here to resume from".into(),
            };
            return Err(FolderError::Folder { path: dir.clone(), msg }.into());
        }
        let ck = read_checkpoint(dir)?;
        if ck.scene_hash != self.scene_hash {
            return Err(FolderError::Checkpoint {
                path: ck_path.clone(),
                msg: format!(
                    "--resume: the scene differs from the one this run was started with (hash {} vs {}); only name, stop.* and output.* may change (see {}/scene.toml)",
                    ck.scene_hash, self.scene_hash, dir.display()
                ),
            }.into());
        }
        let n = self.sheet.mesh.nodes.len();
        if ck.mesh_hash != self.mesh_hash || ck.x.len() != n {
            return Err(
                FolderError::Checkpoint { path: ck_path.clone(), msg: "--resume: the mesh differs".into() }.into()
            );
        }
        validate_checkpoint(&ck, &ck_path, n)?;
        if ck.finished && ck.t_out.unwrap_or(ck.t) >= self.t_max {
            // Nothing to do, and nothing is rewritten: the manifest keeps its record.
            let m = self.prev_manifest.as_ref();
            let last = m.and_then(|m| m.last.clone()).unwrap_or_default();
            return Ok(Some(RunSummary {
                outcome: m.and_then(|m| m.outcome).unwrap_or(Outcome::TMax),
                message: format!("already finished at t = {}; raise stop.t_max to continue", last.t),
                out: dir.clone(),
                t: last.t,
                steps: ck.steps,
                rejected_steps: ck.rejected_steps,
                wall_time_s: 0.0,
                last,
            }));
        }
        // Rows of a resumed run up to the checkpoint's last output time are kept; an unreadable
        // observables.csv is refused rather than losing them.
        if csv_path.exists() {
            let t_keep = ck.t_out.unwrap_or(ck.t);
            let rows = read_observables(&csv_path).map_err(|e| FolderError::Checkpoint {
                path: csv_path.clone(),
                msg: format!(
                    "--resume: {e}; the rows up to the checkpoint (t = {t_keep}) would be lost, so nothing was changed. Repair the file (or move it away to resume without those rows)"
                ),
            })?;
            self.old_rows = rows.into_iter().filter(|o| o.t <= t_keep * (1.0 + 1e-12)).collect();
        }
        self.resume_ck = Some(ck);
        Ok(None)
    }

    /// The start (the checkpoint's state, or the scene's initial state, checked), the system
    /// (the mobility given or the scene's) and the stepper.
    fn simulation(&self, mobility: Option<Box<dyn Mobility>>) -> Result<Start, RunError> {
        let Sheet { scene, mesh, l_min, flow, axis, l_rest, rest_area } = &self.sheet;
        let (x0, init_note) = match &self.resume_ck {
            Some(ck) => (ck.x.clone(), None),
            None => setup::initial_state(scene, mesh, *l_min)?,
        };
        // invariant subspaces are kept by the dynamics, so the resumed state tells as well as the start
        let invariant = observables::invariant_subspaces(&x0);
        if self.resume_ck.is_none() {
            let l0 = observables::measure_shape(&x0, &mesh.tris, *rest_area, *axis).l;
            if l0 > scene.stop.max_stretch * l_rest {
                return Err(RunError::Init(format!(
                    "the initial state (init.stretch / init.from) has l = {l0:.4e}, already beyond stop.max_stretch * l_rest = {:.4e} (l_rest = {l_rest:.4}, the rest mesh's extent along the flow axis); raise stop.max_stretch",
                    scene.stop.max_stretch * l_rest
                )));
            }
        }
        let mut sys = setup::system(scene, mesh, *flow, mobility)?;
        let describe = sys.mobility().describe();
        if self.resume_ck.is_none() {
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
        let mut stepper = stepper(scene, mesh.nodes.len(), *l_min, self.dt);
        if let Some(ck) = &self.resume_ck {
            stepper.set_controller(ck.h, ck.err_prev);
            if let Some(st) = &ck.implicit {
                stepper.restore_reuse(st.clone());
            }
        }
        let t0 = self.resume_ck.as_ref().map(|c| c.t).unwrap_or(0.0);
        let sim = Simulation::new(sys, stepper, x0, t0, *l_min);
        Ok(Start { sim, describe, init_note, invariant })
    }

    /// The manifest at the start (`status: "running"`).
    fn manifest(&self, describe: &str) -> Manifest {
        let Sheet { scene, mesh, l_min, l_rest, .. } = &self.sheet;
        let prev = self.prev_manifest.as_ref();
        let section = RunSection {
            outcome: None,
            message: String::new(),
            mesh_hash: self.mesh_hash.clone(),
            n_nodes: mesh.nodes.len(),
            n_tris: mesh.tris.len(),
            mesh: serde_json::to_value(mesh.quality()).unwrap_or(serde_json::Value::Null),
            l_min: *l_min,
            l_rest: *l_rest,
            wall_time_s: 0.0,
            wall_time_total_s: prev.map(|m| m.wall_time_total_s).unwrap_or(0.0),
            started_unix: unix_now(),
            resumed: prev.map(|m| m.resumed + 1).unwrap_or(0),
            t: self.resume_ck.as_ref().map(|c| c.t_out.unwrap_or(c.t)).unwrap_or(0.0),
            steps: 0,
            rejected_steps: 0,
            last: prev.and_then(|m| m.last.clone()),
            invariant_start: Vec::new(),
            implicit: None,
        };
        let m = Manifest::new(
            Status::Running,
            scene.clone(),
            rayon::current_num_threads(),
            describe.to_string(),
            false,
            section,
        );
        debug_assert_eq!(m.scene_hash, self.scene_hash);
        m
    }
}

/// The step rules on the resolved sheet: rk4's step capped at its stability limit for the
/// stiffest mode (`time.stability_limit`, with a warning where that changes the paper's step),
/// and a step given beside its rule (`dt_check`) checked against the rule.
fn step_rules(sheet: &mut Sheet, dt_given: bool, dt_check: bool, warnings: &mut Vec<String>) -> Result<(), RunError> {
    let Sheet { scene, mesh, l_min, .. } = sheet;
    let l_min = *l_min;
    let mut rule_dt = scene.paper_dt(l_min);
    if scene.time.method == Method::Rk4 && (!dt_given || dt_check) && scene.time.stability_limit {
        // the paper's rule ignores bending: cap it at RK4's stability limit of the stiffest mode
        let paper = rule_dt;
        let k_b = crate::model::bending::kb_from_bending_modulus(scene.kb);
        let m0 = crate::solve::precond::self_mobility(&scene.kernel(), l_min);
        let membrane = crate::model::material::Membrane::new(mesh, scene.law()).map_err(SimError::from)?;
        let bending = crate::model::bending::Bending::new(mesh, k_b);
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
    Ok(())
}

/// The stepper `time.method` asks for, on `n` nodes with the step `dt` (rk4) or the first
/// trial step `time.h_init` (default `dt`).
fn stepper(scene: &Scene, n: usize, l_min: f64, dt: f64) -> Stepper {
    let h_init = scene.time.h_init.unwrap_or(dt);
    match scene.time.method {
        Method::Rk4 => Stepper::rk4(n, dt),
        Method::Imex => {
            let m0 = crate::solve::precond::self_mobility(&scene.kernel(), l_min);
            Stepper::imex(n, h_init, scene.time.rtol, scene.time.atol, m0)
        }
        m => {
            let tab = if m == Method::Bs32 { &BS32 } else { &DP54 };
            Stepper::embedded(tab, n, h_init, scene.time.rtol, scene.time.atol)
        }
    }
}

/// How an output state is measured: the observables of the shape, the energies, the speeds
/// and the force dipole.
struct Measure<'a> {
    tris: &'a [[usize; 3]],
    rest_area: f64,
    axis: usize,
    speed_scale: f64,
}

impl Measure<'_> {
    /// The observables of `x` at time `t` (`v` gets the velocities).
    fn at(
        &self,
        sys: &mut System,
        x: &[Vec3],
        v: &mut [Vec3],
        t: f64,
        steps: u64,
        h: f64,
    ) -> Result<Observables, SimError> {
        let d = sys.velocity(x, v)?;
        let mut o = observables::measure_shape(x, self.tris, self.rest_area, self.axis);
        o.t = t;
        o.step = steps;
        o.h = h;
        o.e_elastic = d.elastic_energy;
        o.e_bending = d.bending_energy;
        let (vmax, resid) = observables::speeds(x, v, self.speed_scale);
        o.vmax = vmax;
        o.resid = resid;
        let dp = observables::force_dipole(x, sys.force());
        o.dipole_xx = dp[0];
        o.dipole_yy = dp[1];
        o.dipole_zz = dp[2];
        o.dipole_xy = dp[3];
        Ok(o)
    }
}

/// The run loop: the simulation, its output events and dense output, the stop rules, and the
/// loop's state (the last row, the outcome, the last state within the bound).
struct RunLoop<'a> {
    sim: Simulation,
    ev: Events,
    stop: StopRules,
    measure: Measure<'a>,
    dense: Dense,
    /// The state at the last output event and its velocities.
    xe: Vec<Vec3>,
    v: Vec<Vec3>,
    last: Observables,
    outcome: Option<Outcome>,
    message: String,
    /// The time of the last output row.
    t_out: f64,
    /// The last output state within `stop.max_stretch` (time, positions).
    bounded: Option<(f64, Vec<Vec3>)>,
    last_h: f64,
    recenter: bool,
}

impl<'a> RunLoop<'a> {
    /// The loop of `plan` from `sim`, where the manifest `m` (at the start) says it stands; a
    /// resumed run takes its counters, events and history from its checkpoint.
    fn new(plan: &'a RunPlan, mut sim: Simulation, m: &Manifest) -> RunLoop<'a> {
        let Sheet { scene, mesh, flow, axis, l_rest, rest_area, .. } = &plan.sheet;
        let n = mesh.nodes.len();
        let mut ev = Events::new(scene);
        let mut stop = StopRules::new(scene, *l_rest, ev.tol);
        let mut last_h = sim.stepper.h();
        if let Some(ck) = &plan.resume_ck {
            last_h = ck.h_last.unwrap_or(ck.h);
            sim.steps = ck.steps;
            sim.rejected = ck.rejected_steps;
            stop.history = History { l: ck.l_history.clone(), sym: ck.sym_history.clone() };
            ev.next_row = ck.next_row;
            ev.next_frame = ck.next_frame;
            ev.next_ck = ck.next_checkpoint;
        }
        let measure = Measure { tris: &mesh.tris, rest_area: *rest_area, axis: *axis, speed_scale: flow.speed_scale() };
        // a resumed run's checkpoint state, if within the bound, until a row replaces it
        let bounded = plan
            .resume_ck
            .as_ref()
            .filter(|_| {
                observables::measure_shape(&sim.x, measure.tris, measure.rest_area, measure.axis).l <= stop.max_l()
            })
            .map(|_| (sim.t, sim.x.clone()));
        RunLoop {
            sim,
            ev,
            stop,
            measure,
            dense: Dense::new(n),
            xe: vec![[0.0; 3]; n],
            v: vec![[0.0; 3]; n],
            last: m.last.clone().unwrap_or_default(),
            outcome: None,
            message: String::new(),
            t_out: m.t,
            bounded,
            last_h,
            recenter: scene.flow.recenter,
        }
    }

    fn fail(&mut self, t: f64, e: &dyn std::fmt::Display) {
        self.outcome = Some(Outcome::Failed);
        self.message = format!("at t = {t:.6}: {e}");
    }

    fn snapshot(&self) -> Snapshot<'_> {
        Snapshot {
            sim: &self.sim,
            events: &self.ev,
            history: &self.stop.history,
            h_last: self.last_h,
            t_out: self.t_out,
            last: &self.last,
        }
    }

    /// Step until a stop rule, a failure or a signal ends the run. The first interval is the
    /// start itself (a fresh run's t = 0 events), or the pending events of a resumed run's
    /// last step (`prev`: the state before it, for a run that stopped between its last two
    /// steps). Returns the state before the last step where the run stopped before its end.
    fn run(
        &mut self,
        prev: Option<(f64, Vec<Vec3>)>,
        sink: &mut dyn Sink,
        opts: &RunOptions,
        progress: &mut dyn FnMut(Progress<'_>),
    ) -> Result<Option<(f64, Vec<Vec3>)>, RunError> {
        let interrupted = |o: &RunOptions| o.interrupt.as_ref().map(|f| f.load(Ordering::SeqCst)).unwrap_or(0);
        {
            let x1 = self.sim.x.clone();
            let (t_a, x_a) = match &prev {
                Some((tp, xp)) => (*tp, xp.as_slice()),
                None => (self.sim.t, x1.as_slice()),
            };
            let iv = Interval { t0: t_a, x0: x_a, f0: None, t1: self.sim.t, x1: &x1, f1: None };
            self.events_in(&iv, sink, progress)?;
        }
        if self.outcome.is_none() && self.recenter {
            if let Err(e) = self.sim.recenter_keeping_stages() {
                self.fail(self.sim.t, &e);
            }
        }
        let mut x_prev = self.sim.x.clone();
        let mut stop_prev: Option<(f64, Vec<Vec3>)> = None;
        while self.outcome.is_none() {
            x_prev.copy_from_slice(&self.sim.x);
            let t_prev = self.sim.t;
            match self.sim.step_once() {
                Ok(h) => self.last_h = h,
                Err(e) => {
                    self.fail(self.sim.t, &e);
                    break;
                }
            }
            let ck_due = if self.ev.next() <= self.sim.t + self.ev.tol {
                let x1 = self.sim.x.clone();
                let (f0, f1) = {
                    let (a, b) = self.sim.stepper.end_derivatives();
                    (a.map(|v| v.to_vec()), b.map(|v| v.to_vec()))
                };
                let iv =
                    Interval { t0: t_prev, x0: &x_prev, f0: f0.as_deref(), t1: self.sim.t, x1: &x1, f1: f1.as_deref() };
                self.events_in(&iv, sink, progress)?
            } else {
                false
            };
            if self.outcome.is_some() {
                if self.t_out < self.sim.t {
                    stop_prev = Some((t_prev, x_prev.clone()));
                }
                break;
            }
            let signal = interrupted(opts);
            if ck_due || signal != 0 {
                let stopped = sink.checkpoint(&self.snapshot(), signal)?;
                progress(Progress::Checkpoint(&self.last));
                if let Some(m) = stopped {
                    self.message = m;
                    self.outcome = Some(Outcome::Interrupted);
                    break;
                }
            }
            if self.recenter {
                if let Err(e) = self.sim.recenter_keeping_stages() {
                    self.fail(self.sim.t, &e);
                    break;
                }
            }
        }
        Ok(stop_prev)
    }

    /// Handle every output event in `(iv.t0, iv.t1]` (or at `iv.t1 == iv.t0` for the start):
    /// the state at an event time is interpolated ([`Dense`]) from the step's ends, so output
    /// times never shorten a step. Returns whether a checkpoint is due.
    fn events_in(
        &mut self,
        iv: &Interval<'_>,
        sink: &mut dyn Sink,
        progress: &mut dyn FnMut(Progress<'_>),
    ) -> Result<bool, RunError> {
        let mut ck_due = false;
        self.dense.begin(iv);
        while self.outcome.is_none() {
            let te = self.ev.next();
            if te > iv.t1 + self.ev.tol {
                break;
            }
            let due = self.ev.due(te);
            if due.is_row || due.is_frame {
                let (steps, h) = (self.sim.steps, self.last_h);
                let measured = match self.dense.state_at(iv, te, self.ev.tol, &mut self.sim.sys, &mut self.xe) {
                    Ok(()) => self.measure.at(&mut self.sim.sys, &self.xe, &mut self.v, te, steps, h),
                    Err(e) => Err(e),
                };
                match measured {
                    Ok(o) => self.last = o,
                    Err(e) => {
                        self.fail(te, &e);
                        return Ok(ck_due);
                    }
                }
                self.t_out = te;
            }
            if due.is_row {
                sink.row(&self.last)?;
                self.stop.record(&self.last);
                progress(Progress::Row(&self.last));
                if due.on_row {
                    self.ev.next_row += 1;
                }
                let verdict = self.stop.at_row(&self.last, te, due.at_end);
                if verdict.within_bound {
                    // the state a hysteresis down case starts from, should this run end
                    // unbounded ([`BOUNDED_FILE`])
                    match self.bounded.as_mut() {
                        Some((tb, xb)) => {
                            *tb = te;
                            xb.copy_from_slice(&self.xe);
                        }
                        None => self.bounded = Some((te, self.xe.clone())),
                    }
                }
                if let Some((outcome, message)) = verdict.stop {
                    self.outcome = Some(outcome);
                    self.message = message;
                }
            }
            if due.is_frame {
                sink.frame(&self.sim.sys, &self.xe, &self.v, te)?;
                self.ev.next_frame += 1;
            }
            if due.is_ck {
                // one checkpoint after the step, however many multiples of the interval it
                // passed (a tiny output.checkpoint_every must not loop over them)
                self.ev.next_ck =
                    first_after(self.ev.checkpoint_every, iv.t1.max(te) + self.ev.tol, self.ev.next_ck + 1);
                ck_due = true;
            }
        }
        Ok(ck_due)
    }

    /// The end of a run: the `steady` message's saddle warning, the final frame, the final
    /// checkpoint, `bounded.json` and the final manifest (an interrupted run has written its
    /// checkpoint and manifest already).
    fn finish(
        mut self,
        plan: &RunPlan,
        invariant: &[&str],
        stop_prev: Option<(f64, Vec<Vec3>)>,
        rec: &mut Recorder,
        progress: &mut dyn FnMut(Progress<'_>),
    ) -> Result<RunSummary, RunError> {
        let outcome = self.outcome.unwrap_or(Outcome::Failed);
        if outcome == Outcome::Steady && !invariant.is_empty() {
            self.message.push_str(&saddle_note(&plan.sheet.scene, invariant, rec.dir()));
            progress(Progress::Warning(&format!(
                "steady state from a start in the invariant subspace(s) {}: it may be a saddle",
                invariant.join(", ")
            )));
        }
        rec.manifest.invariant_start = invariant.iter().map(|s| s.to_string()).collect();
        rec.flush()?;
        if outcome == Outcome::Interrupted {
            return Ok(RunSummary {
                outcome,
                message: self.message,
                out: rec.dir().to_path_buf(),
                t: self.sim.t,
                steps: self.sim.steps,
                rejected_steps: self.sim.rejected,
                wall_time_s: rec.wall_time_s(),
                last: self.last,
            });
        }
        // Final frame unless one was just written: the last output state, or for a failure the
        // last good state.
        if outcome == Outcome::Failed {
            if rec.last_frame_t() != self.sim.t {
                let x = self.sim.x.clone();
                if self.sim.sys.velocity(&x, &mut self.v).is_err() {
                    self.v.iter_mut().for_each(|p| *p = [f64::NAN; 3]);
                }
                let _ = rec.frame(&self.sim.sys, &x, &self.v, self.sim.t);
            }
        } else if rec.last_frame_t() != self.t_out {
            let _ = rec.frame(&self.sim.sys, &self.xe, &self.v, self.t_out);
        }
        // A failed run's events up to its last good state are done; a stopped one keeps the
        // state before its last step so that a resumed run can still produce the outputs of
        // that step after the stop time.
        if outcome == Outcome::Failed {
            self.t_out = self.sim.t;
            self.ev.skip_past(self.sim.t);
        } else {
            self.ev.next_ck = first_after(self.ev.checkpoint_every, self.t_out + self.ev.tol, self.ev.next_ck);
        }
        let at = self.snapshot();
        let mut ck = rec.checkpoint_of(&at, true, Some(self.t_out), stop_prev);
        if outcome != Outcome::Failed && self.xe != self.sim.x {
            ck.x_out = Some(self.xe.clone());
        }
        rec.write_checkpoint(&ck)?;
        rec.write_bounded(&at, self.bounded.as_ref(), outcome == Outcome::Unbounded)?;
        let sim = &self.sim;
        let m = &mut rec.manifest;
        m.status = Status::Finished;
        m.outcome = Some(outcome);
        m.message = self.message.clone();
        m.t = self.t_out;
        m.steps = sim.steps;
        m.rejected_steps = sim.rejected;
        m.last = Some(self.last.clone());
        m.implicit = sim.stepper.implicit_work();
        m.provenance = Some(crate::provenance::Provenance::capture(true));
        rec.write_manifest()?;
        Ok(RunSummary {
            outcome,
            message: self.message,
            out: rec.dir().to_path_buf(),
            t: self.t_out,
            steps: sim.steps,
            rejected_steps: sim.rejected,
            wall_time_s: rec.manifest.wall_time_s,
            last: self.last,
        })
    }
}

/// What the `steady` message adds for a start in an invariant subspace: it may be a saddle,
/// and the command that checks its eigenvalues (the run's own scene, with the start's
/// perturbations reset: `init.from` applies them again).
fn saddle_note(scene: &Scene, invariant: &[&str], dir: &Path) -> String {
    let mut reset = String::new();
    if scene.init.stretch != [1.0; 3] {
        reset.push_str(" --set 'init.stretch=[1, 1, 1]'");
    }
    if scene.init.rotate != [0.0; 3] {
        reset.push_str(" --set 'init.rotate=[0, 0, 0]'");
    }
    format!(
        "; but the start lies in the invariant subspace(s) {} of the dynamics, so no instability out of them \
         could grow: this may be a saddle. Perturb the start (init.noise, init.rotate) or check its \
         eigenvalues (lamina steady {}/scene.toml --set init.from={}{reset} --eigs 4)",
        invariant.join(", "),
        dir.display(),
        dir.display()
    )
}
