//! The manifest sections of `lamina steady`, `lamina continue` and `lamina continue
//! --fold-curve`: the typed command-specific parts of [`Manifest`] (whose shared fields, the
//! writer and `lamina run`'s section are in [`crate::io::folder`]).
//!
//! They live here, above `io`, because they hold the solvers' and the problem's own records
//! (eigenvalues, verdicts, special points, stability work). They are written only: every reader
//! of these manifests (`lamina collect`, `init.from`, `continue --resume`) takes the tolerant
//! [`crate::io::folder::ManifestView`] of the same file, which also reads the manifests of earlier
//! versions.
//!
//! The keys are those the commands wrote as untyped JSON before (each field's name is its key);
//! values a command does not know yet are `null` where the key was always written (`eigenvalues`
//! without `--eigs`), and absent where it was not (`hopf_points` without eigenvalues).

use crate::io::folder::{Command, Manifest, ManifestSection};
use crate::model::mesh::StateQuality;
use crate::model::observables::Observables;
use crate::solve::continuation::{HopfRecord, Special};
use crate::solve::eigs::{Certainty, Eig, EigStats, Verdict};
use crate::solve::newton::Phase;
use serde::{Deserialize, Serialize};

/// `lamina steady`'s manifest.
pub type SteadyManifest = Manifest<Option<SteadyResult>>;
/// `lamina continue`'s manifest.
pub type ContinueManifest = Manifest<ContinueSection>;
/// `lamina continue --fold-curve`'s manifest.
pub type FoldCurveManifest = Manifest<FoldCurveSection>;

/// `lamina steady`'s section: none while it runs (the manifest then has the shared fields only),
/// the result at the end.
impl ManifestSection for Option<SteadyResult> {
    const COMMAND: Option<Command> = Some(Command::Steady);
}

/// What a steady solve found (`lamina steady`'s module docs).
#[derive(Clone, Debug, Serialize)]
pub struct SteadyResult {
    /// `steady` or `no_steady`.
    pub outcome: String,
    /// Why Newton stopped.
    pub message: String,
    /// Nodes and triangles of the mesh.
    pub n_nodes: usize,
    pub n_tris: usize,
    /// The smallest edge and the extent along the flow axis of the rest mesh.
    pub l_min: f64,
    pub l_rest: f64,
    /// Newton's relative residual, its tolerance and the phase condition's drift.
    pub residual: f64,
    pub tol: f64,
    pub lambda: f64,
    /// The symmetry the phase condition removes.
    pub phase: Phase,
    /// Newton's work.
    pub newton_steps: usize,
    pub gmres_iterations: usize,
    pub mobility_applications: usize,
    /// The eigenvalues (`null` without `--eigs` or when none were computed).
    pub eigenvalues: Option<SteadyEigenvalues>,
    /// The number of unstable eigenvalues (`null` without a verdict).
    pub unstable: Option<usize>,
    /// The stability verdict (`null` without one).
    pub stability: Option<Verdict>,
    /// The final state's elements.
    pub element_quality: StateQuality,
    /// Newton's and the eigenvalue solve's wall times (the latter `null` without one), and the
    /// command's.
    pub newton_wall_time_s: f64,
    pub eigenvalues_wall_time_s: Option<f64>,
    pub wall_time_s: f64,
    /// The observables of the final state.
    pub last: Observables,
}

/// A steady solve's `eigenvalues` block.
#[derive(Clone, Debug, Serialize)]
pub struct SteadyEigenvalues {
    /// The computed eigenvalues, largest real part first.
    pub values: Vec<Eig>,
    /// The eigensolver's work.
    pub stats: EigStats,
    /// Whether the count is certain.
    pub certainty: Certainty,
    /// The radius around the shift within which every eigenvalue converged (`null` when not
    /// finite).
    pub radius: Option<f64>,
    /// The shift and the threshold.
    pub sigma: f64,
    pub threshold: f64,
    /// The verdict's count, flag and material-rotation mode.
    pub unstable: usize,
    pub stable: bool,
    pub rotation_mode: Option<crate::solve::eigs::RotationMode>,
    /// The eigenvalue solve's wall time.
    pub wall_time_s: f64,
}

/// The options a resumed continuation must share with the one it goes on with (the manifest's
/// `options`, and the resume state's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BranchOptions {
    /// The parameter's scene key.
    pub param: String,
    /// The start value (resolved) and the end.
    pub from: f64,
    pub to: f64,
    /// The first and the largest arclength step.
    pub ds: f64,
    pub ds_max: f64,
    /// Points at most.
    pub max_points: usize,
    /// Branches followed (resolved).
    pub branches: usize,
    /// Eigenvalues per point, and whether in-plane only.
    pub eigs: usize,
    pub eigs_in_plane: bool,
}

impl BranchOptions {
    /// The options that differ from `o`'s, as `--name new (was old)`.
    pub fn differences(&self, o: &BranchOptions) -> Vec<String> {
        let mut d = Vec::new();
        let mut cmp = |name: &str, a: String, b: String| {
            if a != b {
                d.push(format!("--{name} {a} (was {b})"));
            }
        };
        cmp("param", self.param.clone(), o.param.clone());
        cmp("from", self.from.to_string(), o.from.to_string());
        cmp("to", self.to.to_string(), o.to.to_string());
        cmp("ds", self.ds.to_string(), o.ds.to_string());
        cmp("ds-max", self.ds_max.to_string(), o.ds_max.to_string());
        cmp("max-points", self.max_points.to_string(), o.max_points.to_string());
        cmp("branches", self.branches.to_string(), o.branches.to_string());
        cmp("eigs", self.eigs.to_string(), o.eigs.to_string());
        cmp("eigs-in-plane", self.eigs_in_plane.to_string(), o.eigs_in_plane.to_string());
        d
    }
}

/// `lamina continue`'s section (its module docs).
#[derive(Clone, Debug, Serialize)]
pub struct ContinueSection {
    /// The parameter's scene key, the start value and the end.
    pub param: String,
    pub from: f64,
    pub to: f64,
    /// The options (a resume must repeat them).
    pub options: BranchOptions,
    /// How the continuation ended (empty while it runs).
    pub message: String,
    /// The mesh's nodes.
    pub n_nodes: usize,
    /// Points computed.
    pub points: usize,
    /// The folds and the branch points (candidates and located ones).
    pub folds: Vec<Special>,
    pub branch_points: Vec<Special>,
    /// Eigenvalues per point, and whether in-plane only.
    pub eigs: usize,
    pub eigs_in_plane: bool,
    /// Mobility applications in all.
    pub mobility_applications: usize,
    /// The wall time.
    pub wall_time_s: f64,
    /// The Hopf points (with eigenvalues only, at the end).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hopf_points: Option<Vec<HopfEntry>>,
    /// The stability calls' work (with eigenvalues only, at the end).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stability: Option<crate::run::problem::StabilityStats>,
}

/// A Hopf point in `lamina continue`'s manifest: the record's fields, and `state`, the file
/// (`hopf_K.json`, a checkpoint `init.from` reads) that holds its located state (`null` when
/// it was not located, so no state was saved).
#[derive(Clone, Debug, Serialize)]
pub struct HopfEntry {
    #[serde(flatten)]
    pub record: HopfRecord,
    pub state: Option<String>,
}

impl ManifestSection for ContinueSection {
    const COMMAND: Option<Command> = Some(Command::Continue);
}

/// `lamina continue --fold-curve`'s section (its module docs).
#[derive(Clone, Debug, Serialize)]
pub struct FoldCurveSection {
    /// `fold-curve`.
    pub mode: String,
    /// How it ended.
    pub message: String,
    /// The first parameter, its start and end; the second parameter, its start and end.
    pub param: String,
    pub param2: String,
    pub from: f64,
    pub to: f64,
    pub from2: f64,
    pub to2: f64,
    /// The fold the curve starts from.
    pub start_fold: StartFold,
    /// The cusps found.
    pub cusps: Vec<CuspRecord>,
    /// Points of the curve.
    pub points: usize,
    /// Mobility applications in all (the first branch's included).
    pub mobility_applications: usize,
    /// The mesh's nodes.
    pub n_nodes: usize,
    /// The wall time.
    pub wall_time_s: f64,
}

impl FoldCurveSection {
    /// The `mode` of a fold curve's manifest.
    pub const MODE: &'static str = "fold-curve";
}

impl ManifestSection for FoldCurveSection {
    const COMMAND: Option<Command> = Some(Command::Continue);
}

/// The fold a fold curve starts from: its parameters, extent and index on the first branch.
#[derive(Clone, Debug, Serialize)]
pub struct StartFold {
    pub param: f64,
    pub param2: f64,
    pub l: f64,
    pub index: usize,
}

/// A cusp of a fold curve: its parameters, extent, the curvature there, the bracket in the
/// second parameter and the trials its location took.
#[derive(Clone, Debug, Serialize)]
pub struct CuspRecord {
    pub param: f64,
    pub param2: f64,
    pub l: f64,
    pub kappa: f64,
    pub bracket2: [f64; 2],
    pub trials: usize,
}
