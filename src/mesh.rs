//! Triangulated sheets: generated discs, squares and rectangles; Gmsh / OBJ input; quality.
//! (skeleton: being filled in)

use crate::Vec3;
use std::path::{Path, PathBuf};

/// The paper's three rest shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    Disc,
    Square,
    Rectangle,
}

impl Shape {
    /// disc: 20 rings; square: 32 cells per edge; rectangle: 16 cells on the short edge.
    pub fn default_resolution(self) -> usize {
        match self {
            Shape::Disc => 20,
            Shape::Square => 32,
            Shape::Rectangle => 16,
        }
    }
}

/// A triangulated sheet at rest.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub nodes: Vec<Vec3>,
    pub tris: Vec<[usize; 3]>,
}

/// Errors from building, reading or checking a mesh.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("invalid mesh resolution {resolution} for {shape:?}: {reason}")]
    Resolution { shape: Shape, resolution: usize, reason: String },
    #[error("{path}: cannot read: {source}")]
    Io { path: PathBuf, #[source] source: std::io::Error },
    #[error("{path}:{line}: {msg}")]
    Parse { path: PathBuf, line: usize, msg: String },
    #[error("{path}: {msg}")]
    File { path: PathBuf, msg: String },
    #[error("invalid mesh: {0}")]
    Invalid(String),
}

/// Mesh quality report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MeshQuality {
    pub n_nodes: usize,
    pub n_tris: usize,
    pub n_boundary: usize,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub l_min: f64,
    pub l_max: f64,
    pub area: f64,
    pub min_tri_area: f64,
}

impl Mesh {
    pub fn generate(shape: Shape, resolution: usize) -> Result<Mesh, MeshError> {
        match shape {
            Shape::Disc => Mesh::disc(resolution),
            Shape::Square => Mesh::square(resolution),
            Shape::Rectangle => Mesh::rectangle(resolution),
        }
    }
    pub fn disc(_rings: usize) -> Result<Mesh, MeshError> {
        todo!()
    }
    pub fn square(_cells: usize) -> Result<Mesh, MeshError> {
        todo!()
    }
    pub fn rectangle(_cells_short: usize) -> Result<Mesh, MeshError> {
        todo!()
    }
    pub fn from_file(_path: &Path) -> Result<Mesh, MeshError> {
        todo!()
    }
    pub fn validate(&self) -> Result<(), MeshError> {
        todo!()
    }
    pub fn edges(&self) -> Vec<[usize; 2]> {
        todo!()
    }
    pub fn hinges(&self) -> Vec<[usize; 4]> {
        todo!()
    }
    pub fn boundary_nodes(&self) -> Vec<usize> {
        todo!()
    }
    pub fn l_min(&self) -> f64 {
        todo!()
    }
    pub fn quality(&self) -> MeshQuality {
        todo!()
    }
    pub fn write_obj(&self, _path: &Path) -> Result<(), MeshError> {
        todo!()
    }
    pub fn write_vtp(&self, _path: &Path) -> Result<(), MeshError> {
        todo!()
    }
}

/// Rotate points about the origin by `angle` radians about `axis` (right-handed).
pub fn rotated(_nodes: &[Vec3], _axis: Vec3, _angle: f64) -> Vec<Vec3> {
    todo!()
}
