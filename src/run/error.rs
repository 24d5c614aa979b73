//! The error of setting up and running a scene ([`RunError`]): a leaf of `run/`, so that the
//! driver, its recorder and the set-up path all return it without importing each other.

use crate::io::folder::FolderError;
use crate::model::system::SimError;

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
    /// The flow has no steady states of the kind `steady` and `continue` look for.
    #[error(transparent)]
    Phase(#[from] crate::solve::newton::PhaseError),
    /// The run folder's files (manifest, checkpoint, observables, frames).
    #[error(transparent)]
    Folder(#[from] FolderError),
    /// The run would need more memory than is available (`sheet.resolution` too large; the
    /// cause in the message, not a `source`, so that `{:#}` does not print it twice).
    #[error("sheet.resolution: {err}")]
    Memory { err: crate::limits::MemoryError },
    /// The initial state (init.*) cannot be run.
    #[error("{0}")]
    Init(String),
}
