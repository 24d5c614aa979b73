//! The drivers of `lamina steady` and `lamina continue`: a scene becomes a [`Prepared`] problem
//! (mesh, system, start state, phase condition), and the solvers of [`crate::solve`] write a run
//! folder like `lamina run`'s: `scene.toml`, `manifest.json`, `observables.csv`, `sheet.pvd` with
//! `frames/`, and `checkpoint.json` holding the final state (so `init.from` can start a run, a
//! steady solve or a continuation from it).
//!
//! The scalar parameters a continuation can follow are [`ParamAxis`]: `ca`, `c` (Yeoh), `kb`
//! (bending modulus `K_B`) and `hydro.alpha` (Brinkman screening). Changing one rebuilds only the
//! part of the system it enters (`Ca` is a number in the residual; `c` the membrane law; `kb`
//! the bending; `alpha` the mobility).

use crate::io::folder::{
    mesh_hash, prepare_folder, write_atomic, write_frame, write_json, write_pvd, Checkpoint, FolderLock,
    CHECKPOINT_FORMAT,
};
use crate::model::bending::kb_from_bending_modulus;
use crate::model::flow::Flow;
use crate::model::material::Law;
use crate::model::mesh::Mesh;
use crate::model::mobility::build_mobility;
use crate::model::observables::{self, Observables};
pub use crate::model::param::{ParamAxis, ParamError};
use crate::model::system::{SimError, System};
use crate::run::driver::RunError;
use crate::run::setup::{Purpose, Sheet};
use crate::scene::{KernelKind, Scene};
use crate::solve::newton::Phase;
use crate::solve::precond::coarse::CoarseSpace;
use crate::solve::precond::self_mobility;
use crate::Vec3;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A scene made ready for the solvers.
pub struct Prepared {
    /// The resolved scene (kappa and resolution filled in).
    pub scene: Scene,
    pub mesh: Mesh,
    pub l_min: f64,
    pub flow: Flow,
    /// Extension axis (where `l` is measured).
    pub axis: usize,
    /// Rest extent along `axis`.
    pub l_rest: f64,
    pub rest_area: f64,
    /// Self-mobility for the preconditioner.
    pub m0: f64,
    pub sys: System,
    /// The scene's initial state (`init.*`).
    pub x0: Vec<Vec3>,
    /// Which state `init.from` took, in words (time, the source's status and outcome); `None`
    /// without `init.from`. The commands print it, as `lamina run` does.
    pub init_note: Option<String>,
    pub phase: Phase,
    /// The preconditioner's coarse-mesh correction ([`coarse_space`]).
    pub coarse: Option<Arc<CoarseSpace>>,
}

/// Build the problem of a scene: its sheet ([`Sheet::new`], [`Purpose::Solve`]), the phase
/// condition of its flow, its initial state and system ([`crate::run::setup`]), the
/// preconditioner's self-mobility and coarse level.
pub fn prepare(scene: Scene) -> Result<Prepared, RunError> {
    let sheet = Sheet::new(scene, Purpose::Solve)?;
    let phase = Phase::for_flow(&sheet.flow)?;
    let (x0, init_note) = sheet.initial_state()?;
    let sys = sheet.system(None)?;
    let Sheet { scene, mesh, l_min, flow, axis, l_rest, rest_area } = sheet;
    let m0 = self_mobility(&scene.kernel(), l_min);
    let coarse = coarse_space(&scene, &mesh, l_min);
    Ok(Prepared { scene, mesh, l_min, flow, axis, l_rest, rest_area, m0, sys, x0, init_note, phase, coarse })
}

/// A process-wide choice of the preconditioner's coarse level, for comparisons (the converged
/// states do not depend on it, only the GMRES iterations do): set by the command line from
/// `LAMINA_COARSE` ([`CoarseChoice::parse`]); the library itself reads no environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoarseChoice {
    /// [`coarse_resolution`]'s rule.
    Auto,
    /// No coarse level.
    Off,
    /// This coarse resolution (used where it is below the fine one).
    Resolution(usize),
}

/// A [`CoarseChoice`] that does not parse: the text given.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0:?}: expected `off`, `auto` or a positive coarse resolution")]
pub struct CoarseChoiceError(pub String);

impl CoarseChoice {
    /// `off`, `auto` or a positive resolution.
    pub fn parse(v: &str) -> Result<CoarseChoice, CoarseChoiceError> {
        match v.trim() {
            "off" => Ok(CoarseChoice::Off),
            "auto" | "" => Ok(CoarseChoice::Auto),
            t => match t.parse::<usize>() {
                Ok(r) if r > 0 => Ok(CoarseChoice::Resolution(r)),
                _ => Err(CoarseChoiceError(v.to_string())),
            },
        }
    }
}

/// 0: auto, 1: off, r + 2: resolution r.
static COARSE_CHOICE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Set the process's [`CoarseChoice`] (default [`CoarseChoice::Auto`]).
pub fn set_coarse_choice(c: CoarseChoice) {
    let v = match c {
        CoarseChoice::Auto => 0,
        CoarseChoice::Off => 1,
        CoarseChoice::Resolution(r) => r.saturating_add(2),
    };
    COARSE_CHOICE.store(v, std::sync::atomic::Ordering::Relaxed);
}

/// The process's [`CoarseChoice`].
pub fn coarse_choice() -> CoarseChoice {
    match COARSE_CHOICE.load(std::sync::atomic::Ordering::Relaxed) {
        0 => CoarseChoice::Auto,
        1 => CoarseChoice::Off,
        v => CoarseChoice::Resolution(v - 2),
    }
}

/// The coarse resolution for a generated mesh of `resolution` (`None`: no coarse level).
///
/// [`coarse_choice`] overrides it (`LAMINA_COARSE=off` or `=N` on the command line). The default
/// rule is measured in validation/newton/README.md ("Coarse correction").
pub fn coarse_resolution(shape: crate::model::mesh::Shape, resolution: usize) -> Option<usize> {
    coarse_resolution_with(coarse_choice(), shape, resolution)
}

/// [`coarse_resolution`] under a given choice.
pub fn coarse_resolution_with(
    choice: CoarseChoice,
    shape: crate::model::mesh::Shape,
    resolution: usize,
) -> Option<usize> {
    use crate::model::mesh::Shape;
    match choice {
        CoarseChoice::Off => return None,
        CoarseChoice::Resolution(r) => return (r < resolution).then_some(r),
        CoarseChoice::Auto => {}
    }
    // the finest coarse mesh with at most half the fine resolution and COARSE_MAX_NODES nodes
    // (grids need an even number of cells)
    let step = if shape == Shape::Disc { 1 } else { 2 };
    let mut r = resolution / 2;
    r -= r % step;
    while r >= 4 && shape.node_count(r) > COARSE_MAX_NODES as u128 {
        r -= step;
    }
    (r >= 4).then_some(r)
}

/// The largest coarse mesh of [`coarse_resolution`]'s rule: its dense operator (`3 n_c` square)
/// is assembled and factorized at every fine factorization, `O(n_c^3)`: measured (loaded machine,
/// one thread) 0.07 s at 221 nodes and 0.4 s at 545, against 65-87 GMRES iterations for the
/// 40-ring steady state with 221 coarse nodes and 64 with 545 (validation/newton/README.md).
pub const COARSE_MAX_NODES: usize = 300;

/// The coarse-mesh correction of the preconditioner for a scene's generated mesh
/// ([`crate::solve::precond::coarse`]): the same shape at [`coarse_resolution`], with the regularization
/// of [`coarse_kappa`]. `None` for meshes read from files, and where it cannot be built.
pub fn coarse_space(scene: &Scene, mesh: &Mesh, l_min: f64) -> Option<Arc<CoarseSpace>> {
    if scene.sheet.mesh.is_some() {
        return None;
    }
    let rc = coarse_resolution(scene.sheet.shape, scene.resolution())?;
    let coarse = Mesh::generate(scene.sheet.shape, rc).ok()?;
    let lc = coarse.l_min();
    let kl = scene.hydro.kappa_lmin;
    use lamina_kernels::KernelSpec as K;
    let kernel = match scene.kernel() {
        K::Oseen => K::Oseen,
        K::Regularized { kappa } => K::Regularized { kappa: coarse_kappa(kappa, l_min, lc, kl) },
        K::Brinkman { alpha, self_kappa } => K::Brinkman { alpha, self_kappa: coarse_kappa(self_kappa, l_min, lc, kl) },
    };
    CoarseSpace::new(mesh, coarse, kernel).ok().map(Arc::new)
}

/// The coarse mesh's regularization `kappa_c` for a fine sheet with `kappa` on spacing `l_min`,
/// the coarse spacing `l_min_c` and the scene's rule `kappa_lmin`.
///
/// A coarse node stands for a patch of fine nodes of size `l_min_c`, so to represent the smooth
/// modes it needs the blob that the scene's rule gives its own spacing, `kappa_lmin / l_min_c`,
/// unless the sheet's own blob is larger still: `kappa_c = min(kappa, kappa_lmin / l_min_c)`.
/// With the default rule (`kappa = kappa_lmin / l_min`) that is the fine `kappa` scaled by
/// `l_min / l_min_c`, which is what is returned then (bitwise the value used before this rule).
///
/// Why not always the scaled value: with `kappa` fixed while the mesh is refined
/// (`hydro.kappa`, `kappa l_min` below the rule's), scaling keeps `kappa l_min` on the coarse
/// mesh, so the coarse blob is `l_min_c / l_min` times the sheet's, the coarse mobility of the
/// smooth modes too small, and the correction poor. Measured on the fixed-kappa disc
/// (`kappa = 43.684`, Ca = 0.3, Newton from the 28-ring state, direct sum):
/// validation/mesh-convergence/README.md, "Fixed kappa: the coarse level's blob".
pub fn coarse_kappa(kappa: f64, l_min: f64, l_min_c: f64, kappa_lmin: f64) -> f64 {
    let scaled = kappa * (l_min / l_min_c);
    let own = (kappa_lmin / l_min_c).min(kappa);
    if own > scaled * (1.0 + 1e-9) {
        own
    } else {
        scaled
    }
}

/// The value of a continuation parameter in a scene.
pub fn get_param(scene: &Scene, axis: ParamAxis) -> f64 {
    match axis {
        ParamAxis::Ca => scene.ca,
        ParamAxis::YeohC => scene.c,
        ParamAxis::BendingModulus => scene.kb,
        ParamAxis::BrinkmanAlpha => scene.hydro.alpha,
    }
}

/// Whether `value` lies in the domain of the continuation parameter `axis` for `scene`: `ca > 0`,
/// `c >= 0` (0: neo-Hookean), `kb >= 0`, and `hydro.alpha > 0` only with the Brinkman kernel (the
/// other kernels have no screening length). The message names the parameter and its domain.
pub fn check_param(scene: &Scene, axis: ParamAxis, value: f64) -> Result<(), ParamError> {
    if axis == ParamAxis::BrinkmanAlpha && scene.hydro.kernel != KernelKind::Brinkman {
        return Err(ParamError::NotBrinkman(format!("{:?}", scene.hydro.kernel).to_lowercase()));
    }
    axis.check(value)
}

impl Prepared {
    /// The first pseudo-time step of Newton from the scene's initial state:
    /// [`crate::solve::newton::DT0_FROM_REST`] when that is the rest state (no `init.*` key set),
    /// [`crate::solve::newton::DT0`] otherwise.
    pub fn default_dt0(&self) -> f64 {
        if self.scene.init == crate::scene::InitSpec::default() {
            crate::solve::newton::DT0_FROM_REST
        } else {
            crate::solve::newton::DT0
        }
    }

    /// Set a continuation parameter (see the module docs); rebuilds what depends on it. A value
    /// outside the parameter's domain ([`check_param`]) is refused.
    pub fn set_param(&mut self, axis: ParamAxis, value: f64) -> Result<(), ParamError> {
        check_param(&self.scene, axis, value)?;
        match axis {
            ParamAxis::Ca => {
                self.scene.ca = value;
                self.sys.set_ca(value)?;
            }
            ParamAxis::YeohC => {
                self.scene.c = value;
                let law = if value == 0.0 { Law::NeoHookean } else { Law::Yeoh { c: value } };
                self.sys.set_law(law)?;
            }
            ParamAxis::BendingModulus => {
                self.scene.kb = value;
                self.sys.set_k_b(kb_from_bending_modulus(value))?;
            }
            ParamAxis::BrinkmanAlpha => {
                self.scene.hydro.alpha = value;
                let m = build_mobility(self.scene.kernel(), self.scene.hydro.backend, self.scene.hydro.tol)?;
                self.sys.set_mobility(m);
            }
        }
        Ok(())
    }

    /// The material-rotation generator at the state `x`, for a generated disc (whose rest state
    /// is invariant under rotations about z); `None` for other sheets.
    ///
    /// Rotating the material labels of a steady state, `x(X) -> x(R_theta X)`, gives another
    /// steady state of the continuum model (same shape, same stresses): an exactly neutral
    /// in-plane mode with generator `g(X) = (dx/dX) (z x X)`. The paper's mesh (rings of `4k`
    /// nodes) keeps only the 90-degree rotations, so the discrete mode is near-neutral (a small
    /// eigenvalue of either sign, a mesh artefact, not a change of shape). `g` is the area-weighted
    /// nodal average of the per-triangle deformation gradient applied to `z x X`, made mean-free
    /// and of unit length.
    pub fn material_rotation_generator(&self, x: &[Vec3]) -> Option<Vec<f64>> {
        if self.scene.sheet.shape != crate::model::mesh::Shape::Disc || self.scene.sheet.mesh.is_some() {
            return None;
        }
        let rest = &self.mesh.nodes;
        let n = rest.len();
        if x.len() != n {
            return None;
        }
        let mut g = vec![0.0; 3 * n];
        let mut w = vec![0.0; n];
        for t in &self.mesh.tris {
            let [a, b, c] = *t;
            let e1 = [rest[b][0] - rest[a][0], rest[b][1] - rest[a][1]];
            let e2 = [rest[c][0] - rest[a][0], rest[c][1] - rest[a][1]];
            let det = e1[0] * e2[1] - e2[0] * e1[1];
            if det == 0.0 {
                continue;
            }
            let area = 0.5 * det.abs();
            // [e1 e2]^-1
            let inv = [[e2[1] / det, -e2[0] / det], [-e1[1] / det, e1[0] / det]];
            for q in [a, b, c] {
                let r = [-rest[q][1], rest[q][0]];
                // (dX-frame coefficients of r) then F r = [f1 f2] inv r
                let s0 = inv[0][0] * r[0] + inv[0][1] * r[1];
                let s1 = inv[1][0] * r[0] + inv[1][1] * r[1];
                for k in 0..3 {
                    let f1 = x[b][k] - x[a][k];
                    let f2 = x[c][k] - x[a][k];
                    g[3 * q + k] += area * (f1 * s0 + f2 * s1);
                }
                w[q] += area;
            }
        }
        for q in 0..n {
            if w[q] > 0.0 {
                for k in 0..3 {
                    g[3 * q + k] /= w[q];
                }
            }
        }
        crate::solve::eigs::project_mean_free(&mut g);
        let s = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(s > 0.0 && s.is_finite()) {
            return None;
        }
        g.iter_mut().for_each(|v| *v /= s);
        Some(g)
    }

    /// Observables of the state `x` (also evaluates `G` there; `resid` is the run's steady residual).
    pub fn measure(&mut self, x: &[Vec3]) -> Result<(Observables, Vec<Vec3>), SimError> {
        let mut v = vec![[0.0; 3]; x.len()];
        let d = self.sys.velocity(x, &mut v)?;
        let mut o = observables::measure_shape(x, &self.mesh.tris, self.rest_area, self.axis);
        o.e_elastic = d.elastic_energy;
        o.e_bending = d.bending_energy;
        let (vmax, resid) = observables::speeds(x, &v, self.flow.speed_scale());
        o.vmax = vmax;
        o.resid = resid;
        let dp = observables::force_dipole(x, self.sys.force());
        o.dipole_xx = dp[0];
        o.dipole_yy = dp[1];
        o.dipole_zz = dp[2];
        o.dipole_xy = dp[3];
        Ok((o, v))
    }
}

/// Frames, `sheet.pvd` and the final checkpoint of a solver's run folder.
///
/// It holds the folder's exclusive [`FolderLock`] for as long as it lives, so that a second
/// `lamina steady` or `lamina continue` (or a `lamina run`) into the same folder is refused,
/// naming this process's PID, instead of the two interleaving their files.
pub struct Folder {
    pub dir: PathBuf,
    pub frames: Vec<(f64, String)>,
    _lock: FolderLock,
}

impl Folder {
    /// Create (or, with `force`, clear) the folder; refuses a non-empty one otherwise, and one
    /// that another process writes (before anything is deleted).
    pub fn create(out: &Path, force: bool) -> Result<Folder, RunError> {
        let lock = FolderLock::acquire(out)?;
        prepare_folder(out, false, force)?;
        Ok(Folder { dir: out.to_path_buf(), frames: Vec::new(), _lock: lock })
    }

    /// [`Folder::create`] for a command that has no `--resume` (`lamina steady`): the refusal of
    /// a non-empty folder names only what works (`--force`, another `--out`).
    pub fn create_without_resume(out: &Path, force: bool) -> Result<Folder, RunError> {
        match Folder::create(out, force) {
            Err(RunError::Folder(crate::io::folder::FolderError::Folder { path, msg })) if msg.contains("--resume") => {
                Err(RunError::Folder(crate::io::folder::FolderError::Folder {
                    path,
                    msg: "the output folder is not empty; pass --force to overwrite it, or choose another --out".into(),
                }))
            }
            r => r,
        }
    }

    /// Reopen the folder of an interrupted `lamina continue` to resume it: its first `frames`
    /// frames (`frames/frame_K.vtp` labelled `K`, one per point) stand, later ones are written
    /// over. Needs its `checkpoint.json`, and the folder's lock, taken by the caller before it
    /// read the folder's state (a state read without it may be replaced by another writer).
    pub fn reopen(out: &Path, frames: usize, lock: FolderLock) -> Result<Folder, RunError> {
        prepare_folder(out, true, false)?;
        let frames: Vec<(f64, String)> = (0..frames).map(|k| (k as f64, format!("frames/frame_{k:05}.vtp"))).collect();
        write_pvd(&out.join("sheet.pvd"), &frames)?;
        Ok(Folder { dir: out.to_path_buf(), frames, _lock: lock })
    }

    /// Write a frame of state `x` labelled `t` (a point index or pseudo-time).
    pub fn frame(&mut self, p: &mut Prepared, x: &[Vec3], t: f64) -> Result<(), RunError> {
        self.frame_with(p, x, t, &[])
    }

    /// [`Folder::frame`] with values of the whole frame in its field data besides `TimeValue`
    /// (`t`): a continuation point's parameter and `l`, e.g. `&[("ca", 0.31), ("l", 3.8)]`,
    /// which ParaView shows in its information panel and can annotate. The branch's series is
    /// `sheet.pvd`, one frame per call, labelled `t` (the point index, as the parameter may turn back).
    pub fn frame_with(&mut self, p: &mut Prepared, x: &[Vec3], t: f64, fields: &[(&str, f64)]) -> Result<(), RunError> {
        let mut v = vec![[0.0; 3]; x.len()];
        if p.sys.velocity(x, &mut v).is_err() {
            v.iter_mut().for_each(|q| *q = [f64::NAN; 3]);
        }
        let name = format!("frames/frame_{:05}.vtp", self.frames.len());
        let mut field = vec![("TimeValue", t)];
        field.extend_from_slice(fields);
        write_frame(&self.dir.join(&name), &p.sys, x, &v, p.scene.output.vtk_format, &field)?;
        self.frames.push((t, name));
        Ok(write_pvd(&self.dir.join("sheet.pvd"), &self.frames)?)
    }

    /// Write the last frame (of state `x`) again, with more point arrays (`extra`, e.g. the
    /// eigenvectors of `lamina steady --modes`) and field data (`fields`, after `TimeValue`);
    /// the frame list is unchanged.
    pub fn rewrite_last_frame(
        &mut self,
        p: &mut Prepared,
        x: &[Vec3],
        fields: &[(&str, f64)],
        extra: Vec<crate::io::vtk::Array<'_>>,
    ) -> Result<(), RunError> {
        let Some((t, name)) = self.frames.last() else { return Ok(()) };
        let mut v = vec![[0.0; 3]; x.len()];
        if p.sys.velocity(x, &mut v).is_err() {
            v.iter_mut().for_each(|q| *q = [f64::NAN; 3]);
        }
        let mut field = vec![("TimeValue", *t)];
        field.extend_from_slice(fields);
        Ok(crate::io::folder::write_frame_with(
            &self.dir.join(name),
            &p.sys,
            x,
            &v,
            p.scene.output.vtk_format,
            &field,
            extra,
        )?)
    }

    /// A finished checkpoint holding `x`, so that `init.from` can start from it.
    ///
    /// It must pass [`crate::io::folder::validate_checkpoint`] as `init.from` reads it: time `t = 0`,
    /// a positive step `h` (the scene's rk4 step; a solver has none, and a run started from
    /// here takes its own), and no frames (their "times" are iteration or point numbers, past
    /// `t`; the frames are listed in `sheet.pvd`).
    pub fn checkpoint(&self, p: &Prepared, x: &[Vec3]) -> Result<(), RunError> {
        self.checkpoint_as(p, x, "checkpoint.json")
    }

    /// [`Folder::checkpoint`] into the file `name` of the folder (e.g. `hopf_0.json`) instead of
    /// `checkpoint.json`: a state that a later run starts from with `init.from = "DIR/name"`.
    pub fn checkpoint_as(&self, p: &Prepared, x: &[Vec3], name: &str) -> Result<(), RunError> {
        let h = p.scene.time.dt.filter(|d| d.is_finite() && *d > 0.0).unwrap_or(p.scene.time.dt_max);
        let ck = Checkpoint {
            format: CHECKPOINT_FORMAT.into(),
            version: 1,
            scene_hash: p.scene.trajectory_hash(),
            mesh_hash: mesh_hash(&p.mesh),
            t: 0.0,
            steps: 0,
            rejected_steps: 0,
            h,
            err_prev: 0.0,
            next_row: 0,
            next_frame: 0,
            next_checkpoint: 0,
            frames: Vec::new(),
            l_history: Vec::new(),
            sym_history: Vec::new(),
            finished: true,
            x: x.to_vec(),
            t_out: None,
            prev: None,
            h_last: None,
            x_out: None,
            implicit: None,
        };
        self.write_json(name, &ck)
    }

    /// The states of the located Hopf points `hopf` of a continuation (`lamina continue`, its
    /// manifest's `hopf_points`), each as the checkpoint `hopf_K.json` (`K` its index in
    /// `hopf`; [`Folder::checkpoint_as`]), so that a later run starts from it (`init.from`, with
    /// the parameter set to the point's). A record without a state (not located, or one from
    /// before a `--resume`, whose state was written then) writes nothing. Returns, per record,
    /// the file's name where the folder has it.
    pub fn save_hopf_states(
        &self,
        p: &Prepared,
        hopf: &[crate::solve::continuation::HopfRecord],
    ) -> Result<Vec<Option<String>>, RunError> {
        let mut names = Vec::with_capacity(hopf.len());
        for (k, h) in hopf.iter().enumerate() {
            let name = format!("hopf_{k}.json");
            if let Some(st) = h.state.as_ref().filter(|_| h.located) {
                let x: Vec<Vec3> = st.x.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
                self.checkpoint_as(p, &x, &name)?;
            }
            names.push(self.dir.join(&name).is_file().then_some(name));
        }
        Ok(names)
    }

    /// Write a JSON file atomically.
    pub fn write_json<T: serde::Serialize>(&self, name: &str, v: &T) -> Result<(), RunError> {
        Ok(write_json(&self.dir.join(name), v)?)
    }

    /// Write a text file atomically (temporary file, then rename).
    pub fn write_text(&self, name: &str, text: &str) -> Result<(), RunError> {
        Ok(write_atomic(&self.dir.join(name), text.as_bytes())?)
    }
}

#[cfg(test)]
mod tests {
    use super::{coarse_choice, coarse_kappa, coarse_resolution_with, set_coarse_choice, CoarseChoice};
    use crate::scene::KAPPA_LMIN;

    #[test]
    fn the_coarse_blob_follows_the_rule_but_is_never_smaller_than_the_sheets() {
        // 56 rings on the 11-ring coarse mesh, roughly (the 20-ring spacing is 0.05)
        let (l, lc) = (0.05 * 20.0 / 56.0, 0.05 * 20.0 / 11.0);
        // the default rule: the fine kappa scaled by l / lc, bitwise
        let k = KAPPA_LMIN / l;
        assert_eq!(coarse_kappa(k, l, lc, KAPPA_LMIN).to_bits(), (k * (l / lc)).to_bits());
        // a fixed kappa below the rule on the fine mesh: the coarse mesh gets its own spacing's
        // blob, not kappa scaled with the spacing (that blob would be 2.8x larger still)
        let kfix = 43.684;
        assert!(kfix * l < KAPPA_LMIN);
        let kc = coarse_kappa(kfix, l, lc, KAPPA_LMIN);
        assert!((kc - KAPPA_LMIN / lc).abs() < 1e-12 * kc, "{kc}");
        assert!(kc > 2.0 * kfix * (l / lc));
        // a sheet's blob larger than the coarse rule's: the sheet's
        let kbig = 10.0;
        assert!(kbig < KAPPA_LMIN / lc);
        assert_eq!(coarse_kappa(kbig, l, lc, KAPPA_LMIN), kbig);
        // a kappa above the rule (a smaller blob than the rule's on the fine mesh): scaled
        let ksmall = 4.0 * KAPPA_LMIN / l;
        assert_eq!(coarse_kappa(ksmall, l, lc, KAPPA_LMIN), ksmall * (l / lc));
    }

    #[test]
    fn coarse_choice_parses_and_overrides_the_rule() {
        use crate::model::mesh::Shape;
        assert_eq!(CoarseChoice::parse("off"), Ok(CoarseChoice::Off));
        assert_eq!(CoarseChoice::parse(" 8 "), Ok(CoarseChoice::Resolution(8)));
        assert_eq!(CoarseChoice::parse("auto"), Ok(CoarseChoice::Auto));
        for bad in ["0", "-3", "of", "8.5"] {
            assert!(CoarseChoice::parse(bad).is_err(), "{bad}");
        }
        let with = |c| coarse_resolution_with(c, Shape::Disc, 20);
        assert_eq!(with(CoarseChoice::Auto), Some(10));
        assert_eq!(with(CoarseChoice::Off), None);
        assert_eq!(with(CoarseChoice::Resolution(6)), Some(6));
        assert_eq!(
            coarse_resolution_with(CoarseChoice::Resolution(6), Shape::Disc, 6),
            None,
            "below the fine one only"
        );
        // the process-wide value round-trips (left at its default)
        set_coarse_choice(CoarseChoice::Auto);
        assert_eq!(coarse_choice(), CoarseChoice::Auto);
    }
}
