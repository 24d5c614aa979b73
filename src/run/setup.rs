//! One path from a scene to a sheet ready to run or solve: `lamina run` (and `lamina sweep`,
//! whose cases are runs), `lamina steady` and `lamina continue` all start here.
//!
//! * [`Sheet::new`]: the scene checked ([`Scene::validate`]), its rest mesh built and checked
//!   (a positive shortest edge `l_min`; for a time-stepping run also the memory estimate and
//!   near-coincident nodes, [`Purpose::Run`]), its rules checked and its derived values
//!   resolved (`kappa`, the resolution, the step, [`Scene::resolve`]); the flow, its extension
//!   axis, the rest extent `l_rest` along it ([`observables::extent`]) and the rest area.
//! * [`initial_state`]: the start (`init.*`): the rest state or `init.from`'s state (mesh
//!   sequencing onto another mesh of the same outline, `transfer_from_run`, through [`crate::model::transfer::transfer_state`]), then stretch,
//!   rotate, noise.
//! * [`system`]: the [`System`] of the scene on its mesh (law, bending constant, flow, mobility,
//!   `Ca`).
//!
//! The run driver ([`crate::run::driver`]) adds the step rules, the run folder and the resume;
//! [`crate::run::steady::prepare`] the phase condition, the preconditioner's self-mobility and
//! its coarse level.

use crate::io::folder::{mesh_hash, read_checkpoint, validate_checkpoint, Checkpoint, FolderError, ManifestView};
use crate::limits::{available_memory, check_memory};
use crate::model::bending::kb_from_bending_modulus;
use crate::model::flow::Flow;
use crate::model::mesh::{Mesh, MeshError};
use crate::model::mobility::{build_mobility, Mobility};
use crate::model::observables;
use crate::model::system::System;
use crate::run::error::RunError;
use crate::scene::Scene;
use crate::Vec3;

/// About how many bytes a run needs per node (positions, velocities, forces and the stepper's
/// stages, the membrane's and the bending's per-element data, the sources of the direct sum).
/// Measured: `/usr/bin/time -v lamina run --set sheet.resolution=100 --set time.method=dp54
/// --set stop.t_max=2e-5` (20201 nodes, the stepper with the most stages, direct sum) peaks at
/// 46.9 MB, 2.3 kB per node with the program itself; rounded up. The FMM backend needs more
/// (its operators), so this is a lower bound there.
pub const RUN_BYTES_PER_NODE: u64 = 2500;

/// What a sheet is set up for: which checks [`Sheet::new`] makes besides the common ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// A time-stepping run: the memory it needs ([`RUN_BYTES_PER_NODE`]) and no
    /// near-coincident nodes (`sheet.min_edge_ratio`: `l_min` sets `kappa` and the step).
    Run,
    /// A steady-state solve or a continuation.
    Solve,
}

/// A scene resolved on its rest mesh ([`Sheet::new`]).
pub struct Sheet {
    /// The resolved scene (`kappa`, the resolution and the step filled in).
    pub scene: Scene,
    /// The rest mesh.
    pub mesh: Mesh,
    /// Its shortest edge.
    pub l_min: f64,
    /// The imposed flow.
    pub flow: Flow,
    /// The flow's extension axis (where `l` is measured).
    pub axis: usize,
    /// The rest mesh's extent along `axis` (the unit of `stop.max_stretch`).
    pub l_rest: f64,
    /// The rest mesh's area.
    pub rest_area: f64,
}

impl Sheet {
    /// Check and resolve `scene` on its rest mesh (module docs).
    pub fn new(mut scene: Scene, purpose: Purpose) -> Result<Sheet, RunError> {
        scene.validate()?;
        if purpose == Purpose::Run && scene.sheet.mesh.is_none() {
            let n = scene.sheet.shape.node_count(scene.resolution());
            check_memory(
                &format!("a run on a {} mesh of resolution {} ({n} nodes)", scene.sheet.shape, scene.resolution()),
                n * RUN_BYTES_PER_NODE as u128,
                available_memory(),
            )
            .map_err(|err| RunError::Memory { err })?;
        }
        let mesh = scene.build_mesh()?;
        let l_min = mesh.l_min();
        if !(l_min.is_finite() && l_min > 0.0) {
            return Err(RunError::Mesh(MeshError::Invalid(format!("shortest edge l_min = {l_min}"))));
        }
        if purpose == Purpose::Run {
            check_close_nodes(&scene, &mesh)?;
        }
        scene.check_rules(l_min)?;
        scene.resolve(l_min);
        let flow = scene.flow();
        let axis = flow.extension_axis();
        let l_rest = observables::extent(&mesh.nodes, axis);
        let rest_area = observables::area(&mesh.nodes, &mesh.tris);
        Ok(Sheet { scene, mesh, l_min, flow, axis, l_rest, rest_area })
    }

    /// The scene's initial state ([`initial_state`]).
    pub fn initial_state(&self) -> Result<(Vec<Vec3>, Option<String>), RunError> {
        initial_state(&self.scene, &self.mesh, self.l_min)
    }

    /// The scene's system ([`system`]).
    pub fn system(&self, mobility: Option<Box<dyn Mobility>>) -> Result<System, RunError> {
        system(&self.scene, &self.mesh, self.flow, mobility)
    }
}

/// Refuse a mesh with near-coincident nodes: closer than `sheet.min_edge_ratio` times the
/// median edge (0 turns the check off).
fn check_close_nodes(scene: &Scene, mesh: &Mesh) -> Result<(), RunError> {
    let ratio = scene.sheet.min_edge_ratio.unwrap_or(crate::scene::MIN_EDGE_RATIO);
    if ratio > 0.0 {
        let median = mesh.median_edge();
        let close = crate::model::mesh::close_node_pairs(&mesh.nodes, ratio * median);
        if let Some(&(i, j, d)) = close.first() {
            return Err(RunError::Mesh(MeshError::Invalid(format!(
                "nodes {i} and {j} are {d:.3e} apart, below sheet.min_edge_ratio = {ratio:e} times the median edge {median:.3e} \
                 ({} such pairs; an unmerged crack or a tiny triangle?). l_min sets kappa and the time step, so this run would \
                 take about {:.1e} times as many steps; merge the nodes, or set sheet.min_edge_ratio = 0 to run anyway",
                close.len(),
                median / d.max(f64::MIN_POSITIVE)
            ))));
        }
    }
    Ok(())
}

/// The system of a (resolved) scene on `mesh`: its law, its bending constant `k_b` (from the
/// bending modulus, [`kb_from_bending_modulus`]), `flow`, `Ca`, and the mobility given or the
/// scene's (`hydro.*`).
pub fn system(scene: &Scene, mesh: &Mesh, flow: Flow, mobility: Option<Box<dyn Mobility>>) -> Result<System, RunError> {
    let mobility = match mobility {
        Some(m) => m,
        None => build_mobility(scene.kernel(), scene.hydro.backend, scene.hydro.tol)?,
    };
    let k_b = kb_from_bending_modulus(scene.kb);
    Ok(System::new(mesh, scene.law(), k_b, flow, mobility, scene.ca)?)
}

/// Initial positions: rest (or `init.from`'s state), then stretch, rotate, noise.
pub fn initial_positions(scene: &Scene, mesh: &Mesh, l_min: f64) -> Result<Vec<Vec3>, RunError> {
    initial_state(scene, mesh, l_min).map(|(x, _)| x)
}

/// The state `init.from` takes from a run folder, in words: which state (its time), and the
/// source's status and outcome from its manifest (read tolerantly: `lamina run`, `steady` and
/// `continue` manifests differ). `Err` with the message when the source has not finished (its
/// checkpoint is a killed or still running run's latest, not a final state) and
/// `init.allow_unfinished` is not set.
fn describe_source(dir: &std::path::Path, ck: &Checkpoint, allow_unfinished: bool) -> Result<String, RunError> {
    let folder =
        if dir.is_dir() { dir.to_path_buf() } else { dir.parent().map(|p| p.to_path_buf()).unwrap_or_default() };
    let m = ManifestView::read(&folder).unwrap_or_default();
    let status = m.status.unwrap_or_else(|| if ck.finished { "finished" } else { "unknown" }.to_string());
    let outcome = m.outcome.map(|o| format!(", outcome {o}")).unwrap_or_default();
    let command = m.command.map(|c| format!("lamina {c}, ")).unwrap_or_default();
    let t = if ck.x_out.is_some() { ck.t_out.unwrap_or(ck.t) } else { ck.t };
    if !ck.finished {
        let what = format!(
            "init.from = {}: that run has not finished ({command}status \"{status}\"{outcome}); its checkpoint holds the state at t = {t}, not a final state",
            dir.display()
        );
        if !allow_unfinished {
            return Err(RunError::Init(format!(
                "{what}. Let it finish (a killed run: lamina run --resume --out {}), or set init.allow_unfinished = true to start from that state",
                folder.display()
            )));
        }
        return Ok(format!("{what}; started from it (init.allow_unfinished = true)"));
    }
    Ok(format!("init.from = {}: its final state, t = {t} ({command}status \"{status}\"{outcome})", dir.display()))
}

/// [`initial_positions`], and the line naming the state that `init.from` took (`None` without
/// `init.from`).
pub fn initial_state(scene: &Scene, mesh: &Mesh, l_min: f64) -> Result<(Vec<Vec3>, Option<String>), RunError> {
    let mut note = None;
    let mut x = match &scene.init.from {
        Some(dir) => {
            let ck = read_checkpoint(dir)?;
            note = Some(describe_source(dir, &ck, scene.init.allow_unfinished)?);
            let mh = mesh_hash(mesh);
            if ck.x.len() == mesh.nodes.len() {
                let p = if dir.is_dir() { dir.join("checkpoint.json") } else { dir.clone() };
                validate_checkpoint(&ck, &p, mesh.nodes.len())?;
            }
            if ck.x.len() != mesh.nodes.len() || ck.mesh_hash != mh {
                // another mesh of the same flat rest shape: carry the state over (mesh sequencing)
                if let Some(x) = transfer_from_run(dir, &ck, scene, mesh)? {
                    x
                } else {
                    return Err(FolderError::Checkpoint {
                    path: dir.clone(),
                    msg: format!(
                        "init.from: that run's mesh ({} nodes, hash {}) differs from this scene's ({} nodes, hash {}); use the same sheet.shape and sheet.resolution",
                        ck.x.len(), ck.mesh_hash, mesh.nodes.len(), mh
                    ),
                }.into());
                }
            } else {
                ck.final_state().to_vec()
            }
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
    Ok((x, note))
}

/// `init.from` a run on another mesh: where that run's `scene.toml` rebuilds a flat rest mesh
/// of the same shape (the same `sheet.shape`, another `sheet.resolution`, or a mesh file of the same
/// outline) whose checkpoint it matches, its final state carried to `mesh` by linear
/// interpolation in the rest plane ([`crate::model::transfer::transfer_state`]). `Ok(None)` when the
/// run's mesh cannot be rebuilt or does not match its checkpoint (the caller reports the mismatch);
/// an error when the meshes are not flat, not coplanar, or of another outline (a node of `mesh`
/// far outside the other rest mesh).
///
/// The outline test is symmetric: every node of either rest mesh lies within the other (a disc
/// fits inside the square around it, so one direction alone took a square's state onto a disc).
/// Two generated meshes must moreover have the same `sheet.shape`.
fn transfer_from_run(
    dir: &std::path::Path,
    ck: &crate::io::folder::Checkpoint,
    scene: &Scene,
    mesh: &Mesh,
) -> Result<Option<Vec<Vec3>>, RunError> {
    let folder =
        if dir.is_dir() { dir.to_path_buf() } else { dir.parent().map(|p| p.to_path_buf()).unwrap_or_default() };
    let Ok(other) = Scene::from_file(&folder.join("scene.toml"), &[]) else { return Ok(None) };
    let Ok(from) = other.build_mesh() else { return Ok(None) };
    if from.nodes.len() != ck.x.len() || mesh_hash(&from) != ck.mesh_hash {
        return Ok(None);
    }
    validate_checkpoint(ck, &folder.join("checkpoint.json"), from.nodes.len())?;
    let other_outline = |why: String| {
        RunError::Init(format!(
            "init.from = {}: its rest mesh ({} nodes, {}) and this scene's ({} nodes, {}) are not one flat outline, so its state \
             cannot be carried over ({why}); use the same sheet.shape (another sheet.resolution is fine)",
            dir.display(),
            from.nodes.len(),
            describe_sheet(&other),
            mesh.nodes.len(),
            describe_sheet(scene),
        ))
    };
    if other.sheet.mesh.is_none() && scene.sheet.mesh.is_none() && other.sheet.shape != scene.sheet.shape {
        return Err(other_outline(format!("sheet.shape \"{}\" against \"{}\"", other.sheet.shape, scene.sheet.shape)));
    }
    // the reverse direction: this mesh's outline must cover the other's too
    if let Err(e) = crate::model::transfer::transfer_state(mesh, &mesh.nodes, &from) {
        let e = e.to_string();
        let e = e.trim_start_matches("coarse correction: ");
        return Err(other_outline(format!("its rest mesh reaches outside this scene's: {e}")));
    }
    crate::model::transfer::transfer_state(&from, ck.final_state(), mesh)
        .map(Some)
        .map_err(|e| {
            RunError::Init(format!(
                "init.from = {}: its rest mesh ({} nodes) and this scene's ({} nodes) are not one flat outline, so its state \
                 cannot be carried over ({}); use the same sheet.shape (another sheet.resolution is fine)",
                dir.display(),
                from.nodes.len(),
                mesh.nodes.len(),
                e.to_string().trim_start_matches("coarse correction: ")
            ))
        })
}

/// A scene's sheet in words: `disc, resolution 20` or `mesh file M`.
fn describe_sheet(scene: &Scene) -> String {
    match &scene.sheet.mesh {
        Some(m) => format!("mesh file {}", m.display()),
        None => format!("{}, resolution {}", scene.sheet.shape, scene.resolution()),
    }
}
