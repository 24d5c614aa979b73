//! What a run writes, behind a small [`Sink`]: the run loop ([`super::driver`]) hands it the
//! rows, frames and checkpoints, and the [`Recorder`] writes them into the run folder
//! (`observables.csv`, `frames/` with `sheet.pvd`, `checkpoint.json`, `manifest.json` beside
//! each checkpoint, and at the end `bounded.json`). The split follows rapier's
//! pipeline / event-handler one: the loop decides what happens when, the sink what is kept.

use crate::io::folder::{
    io_err, prepare_folder, write_atomic, write_frame, write_json, write_pvd, Checkpoint, FolderLock, Manifest,
    CHECKPOINT_FORMAT,
};
use crate::io::vtk::VtkFormat;
use crate::model::observables::Observables;
use crate::model::system::System;
use crate::run::error::RunError;
use crate::run::events::Events;
use crate::run::simulation::Simulation;
use crate::run::stop::History;
use crate::Vec3;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a run ending `unbounded` writes besides its checkpoint: its last output state within
/// `stop.max_stretch * l_rest` (the row before `l` crossed it), as a checkpoint file whose `t`
/// and `x` are that row's (its counters are the run's end; it is not for `--resume`).
/// `init.from = "DIR/bounded.json"` starts from it: a hysteresis down-sweep case whose upper
/// neighbour ran away starts there, since its final state is beyond the bound that a start
/// must respect.
pub const BOUNDED_FILE: &str = "bounded.json";

/// What a run loop hands out: rows, frames and checkpoints.
pub(super) trait Sink {
    /// An observables row.
    fn row(&mut self, o: &Observables) -> Result<(), RunError>;
    /// A frame of the state `x` with velocities `v` at time `t`.
    fn frame(&mut self, sys: &System, x: &[Vec3], v: &[Vec3], t: f64) -> Result<(), RunError>;
    /// The time of the last frame written (`-inf` before any).
    fn last_frame_t(&self) -> f64;
    /// A checkpoint of the run at `at` (after a step). With `signal != 0` the run stops there,
    /// interrupted: returns the message that says so (and how to resume).
    fn checkpoint(&mut self, at: &Snapshot<'_>, signal: usize) -> Result<Option<String>, RunError>;
}

/// The state of a run loop that a checkpoint keeps.
pub(super) struct Snapshot<'a> {
    pub sim: &'a Simulation,
    pub events: &'a Events,
    pub history: &'a History,
    /// The last step's size.
    pub h_last: f64,
    /// The time of the last output row.
    pub t_out: f64,
    /// The last output row.
    pub last: &'a Observables,
}

/// What a resumed run takes over from its folder.
pub(super) struct Resumed<'a> {
    /// Its checkpoint.
    pub ck: &'a Checkpoint,
    /// Its rows up to the checkpoint's last output time.
    pub rows: &'a [Observables],
}

/// The run folder's writer (module docs). It holds the folder's exclusive lock for as long as
/// it lives.
pub(super) struct Recorder {
    dir: PathBuf,
    ck_path: PathBuf,
    csv_path: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    /// The manifest as last written.
    pub manifest: Manifest,
    vtk_format: VtkFormat,
    wall: Instant,
    /// The wall time of the earlier invocations (a resumed run).
    wall_before: f64,
    /// The frames listed in `sheet.pvd`.
    frames: Vec<(f64, String)>,
    last_frame_t: f64,
    _lock: FolderLock,
}

impl Recorder {
    /// Open the run folder `dir` under `lock` (taken by the caller, or here): the empty /
    /// `--resume` / `--force` rule ([`prepare_folder`]), the manifest (`status: "running"`),
    /// `scene.toml`, `observables.csv` (with a resumed run's kept rows) and, on resume, the
    /// frames that still exist (a warning in `warnings` for those that do not).
    #[allow(clippy::too_many_arguments)]
    pub fn create(
        dir: &Path,
        resume: bool,
        force: bool,
        lock: Option<FolderLock>,
        manifest: Manifest,
        resumed: Option<Resumed<'_>>,
        wall: Instant,
        warnings: &mut Vec<String>,
    ) -> Result<Recorder, RunError> {
        let lock = match lock {
            Some(l) => l,
            None => FolderLock::acquire(dir)?,
        };
        prepare_folder(dir, resume, force)?;
        let ck_path = dir.join("checkpoint.json");
        let csv_path = dir.join("observables.csv");
        let wall_before = manifest.wall_time_total_s;
        manifest.write(dir)?;
        let scene_path = dir.join("scene.toml");
        std::fs::write(&scene_path, manifest.scene.to_toml()).map_err(io_err(&scene_path))?;
        let mut frames: Vec<(f64, String)> = Vec::new();
        let mut csv_text = String::new();
        csv_text.push_str(&Observables::csv_header());
        csv_text.push('\n');
        if let Some(r) = &resumed {
            frames = r.ck.frames.clone();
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
                    r.ck.frames.len(),
                    missing.iter().take(3).cloned().collect::<Vec<_>>().join(", "),
                    if missing.len() > 3 { ", ..." } else { "" },
                    frames.len()
                ));
            }
            for o in r.rows {
                csv_text.push_str(&o.csv_row());
                csv_text.push('\n');
            }
        }
        write_atomic(&csv_path, csv_text.as_bytes())?;
        let csv = std::io::BufWriter::new(
            std::fs::OpenOptions::new().append(true).open(&csv_path).map_err(io_err(&csv_path))?,
        );
        if resumed.is_some() {
            write_pvd(&dir.join("sheet.pvd"), &frames)?;
        }
        Ok(Recorder {
            dir: dir.to_path_buf(),
            ck_path,
            csv_path,
            csv,
            vtk_format: manifest.scene.output.vtk_format,
            manifest,
            wall,
            wall_before,
            frames,
            last_frame_t: f64::NEG_INFINITY,
            _lock: lock,
        })
    }

    /// The run folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The wall time of this invocation so far.
    pub fn wall_time_s(&self) -> f64 {
        self.wall.elapsed().as_secs_f64()
    }

    /// Write the buffered rows.
    pub fn flush(&mut self) -> Result<(), RunError> {
        Ok(self.csv.flush().map_err(io_err(&self.csv_path))?)
    }

    /// The checkpoint of `at` with the frames listed so far (module docs of
    /// [`crate::run::driver`]: `finished`, the last output time `t_out`, the state before the
    /// last step `prev`).
    pub fn checkpoint_of(
        &self,
        at: &Snapshot<'_>,
        finished: bool,
        t_out: Option<f64>,
        prev: Option<(f64, Vec<Vec3>)>,
    ) -> Checkpoint {
        self.make_checkpoint(at, &self.frames, at.history, finished, t_out, prev)
    }

    /// Write the final checkpoint `ck`.
    pub fn write_checkpoint(&self, ck: &Checkpoint) -> Result<(), RunError> {
        Ok(write_json(&self.ck_path, ck)?)
    }

    /// `bounded.json` ([`BOUNDED_FILE`]) for an `unbounded` outcome: the last
    /// output state `(tb, xb)` within the bound; removed when the run no longer ends unbounded.
    pub fn write_bounded(
        &self,
        at: &Snapshot<'_>,
        bounded: Option<&(f64, Vec<Vec3>)>,
        unbounded: bool,
    ) -> Result<(), RunError> {
        let bounded_path = self.dir.join(BOUNDED_FILE);
        match (bounded, unbounded) {
            (Some((tb, xb)), true) => {
                let mut b = self.make_checkpoint(at, &[], &History::default(), true, Some(*tb), None);
                b.t = *tb;
                b.x = xb.clone();
                write_json(&bounded_path, &b)?;
            }
            // a resumed run that ran away before any row within the bound keeps the earlier file
            (None, true) => {}
            // a resumed run that no longer ends unbounded (another stop.max_stretch)
            _ if bounded_path.exists() => std::fs::remove_file(&bounded_path).map_err(io_err(&bounded_path))?,
            _ => {}
        }
        Ok(())
    }

    /// The checkpoint of `at` with the frames `frames` and the history `hist`.
    fn make_checkpoint(
        &self,
        at: &Snapshot<'_>,
        frames: &[(f64, String)],
        hist: &History,
        finished: bool,
        t_out: Option<f64>,
        prev: Option<(f64, Vec<Vec3>)>,
    ) -> Checkpoint {
        let (sim, ev) = (at.sim, at.events);
        let (h, err_prev) = sim.stepper.controller();
        Checkpoint {
            format: CHECKPOINT_FORMAT.into(),
            version: 1,
            scene_hash: self.manifest.scene_hash.clone(),
            mesh_hash: self.manifest.mesh_hash.clone(),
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
            h_last: Some(at.h_last),
            x_out: None,
            implicit: sim.stepper.reuse_state(),
        }
    }

    /// Write the manifest as it stands (with this invocation's wall time).
    pub fn write_manifest(&mut self) -> Result<(), RunError> {
        let wall_s = self.wall_time_s();
        self.manifest.wall_time_s = wall_s;
        self.manifest.wall_time_total_s = self.wall_before + wall_s;
        Ok(self.manifest.write(&self.dir)?)
    }
}

impl Sink for Recorder {
    fn row(&mut self, o: &Observables) -> Result<(), RunError> {
        Ok(writeln!(self.csv, "{}", o.csv_row()).map_err(io_err(&self.csv_path))?)
    }

    /// Frame files are numbered in order of writing (a frame at the time of the last one
    /// replaces it).
    fn frame(&mut self, sys: &System, x: &[Vec3], v: &[Vec3], t: f64) -> Result<(), RunError> {
        let frames = &mut self.frames;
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
        write_frame(&self.dir.join(&name), sys, x, v, self.vtk_format, &[("TimeValue", t)])?;
        frames.push((t, name));
        write_pvd(&self.dir.join("sheet.pvd"), frames)?;
        self.last_frame_t = t;
        Ok(())
    }

    fn last_frame_t(&self) -> f64 {
        self.last_frame_t
    }

    fn checkpoint(&mut self, at: &Snapshot<'_>, signal: usize) -> Result<Option<String>, RunError> {
        let ck = self.make_checkpoint(at, &self.frames, at.history, false, None, None);
        self.flush()?;
        write_json(&self.ck_path, &ck)?;
        let m = &mut self.manifest;
        m.t = at.t_out;
        m.steps = at.sim.steps;
        m.rejected_steps = at.sim.rejected;
        m.last = Some(at.last.clone());
        let mut interrupted = None;
        if signal != 0 {
            m.status = crate::io::folder::Status::Interrupted;
            m.message = format!(
                "interrupted by signal {signal} at t = {:.6} (step {}); the checkpoint holds that state: continue with lamina run --resume --out {}",
                at.sim.t,
                at.sim.steps,
                self.dir.display()
            );
            interrupted = Some(m.message.clone());
            m.provenance = Some(crate::provenance::Provenance::capture(true));
        }
        self.write_manifest()?;
        Ok(interrupted)
    }
}

/// `N` of `frames/frame_NNNNN.vtp`.
fn frame_number(name: &str) -> Option<usize> {
    name.strip_prefix("frames/frame_")?.strip_suffix(".vtp")?.parse().ok()
}
