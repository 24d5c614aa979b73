//! `lamina mesh`: build (or read) a mesh, print its quality report, optionally write it.
//!
//! ```text
//! lamina mesh --shape disc --resolution 20 --out disc.vtp
//! lamina mesh --input sheet.msh --json
//! lamina mesh --shape square --rotate-axis 1,0,0 --rotate-deg 90 --out square.obj
//! ```

use anyhow::Context;
use lamina::model::mesh::{Mesh, MeshQuality, Shape};
use std::path::PathBuf;

/// Arguments of `lamina mesh`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Generated shape (not with --input).
    #[arg(long, value_enum, default_value_t = Shape::Disc, conflicts_with = "input")]
    pub shape: Shape,
    /// Resolution: rings (disc), cells per edge (square, even), cells on the short edge
    /// (rectangle, even). Default: the paper's (20, 32, 16). Not with --input.
    #[arg(long, conflicts_with = "input")]
    pub resolution: Option<usize>,
    /// Read a triangulated sheet instead (.msh Gmsh 4.1 ASCII, or .obj).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Write the mesh (.vtp, .obj or .msh by extension); may be repeated.
    #[arg(short = 'o', long)]
    pub out: Vec<PathBuf>,
    /// Rotate the written mesh about this axis through the origin, e.g. `1,0,0`.
    #[arg(long, value_parser = parse_axis, requires = "rotate_deg")]
    pub rotate_axis: Option<[f64; 3]>,
    /// Rotation angle in degrees (right-handed about --rotate-axis).
    #[arg(long, requires = "rotate_axis")]
    pub rotate_deg: Option<f64>,
    /// Print the quality report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_axis(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<&str> = s.split(',').map(|t| t.trim()).collect();
    let named = match s.trim() {
        "x" => Some([1.0, 0.0, 0.0]),
        "y" => Some([0.0, 1.0, 0.0]),
        "z" => Some([0.0, 0.0, 1.0]),
        _ => None,
    };
    if let Some(a) = named {
        return Ok(a);
    }
    if v.len() != 3 {
        return Err(format!("expected x, y, z or three comma-separated numbers, got '{s}'"));
    }
    let mut a = [0.0; 3];
    for k in 0..3 {
        a[k] = v[k].parse::<f64>().map_err(|_| format!("'{}' is not a number", v[k]))?;
    }
    if !a.iter().all(|c| c.is_finite()) || a.iter().all(|c| *c == 0.0) {
        return Err(format!("axis '{s}' must be finite and non-zero"));
    }
    Ok(a)
}

/// Human-readable quality report.
pub fn report(source: &str, q: &MeshQuality) -> String {
    format!(
        "mesh: {source}\n  nodes          {}\n  triangles      {}\n  edges          {}\n  boundary nodes {}\n  \
         min angle      {:.3} deg\n  max angle      {:.3} deg\n  l_min          {:.6} (all node pairs)\n  \
         shortest edge  {:.6}\n  longest edge   {:.6}\n  area           {:.6}\n  min tri area   {:.6e}",
        q.n_nodes,
        q.n_tris,
        q.n_edges,
        q.n_boundary,
        q.min_angle_deg,
        q.max_angle_deg,
        q.l_min,
        q.e_min,
        q.l_max,
        q.area,
        q.min_tri_area
    )
}

pub fn main(a: Args) -> anyhow::Result<()> {
    let (mesh, source) = match &a.input {
        Some(p) => (Mesh::from_file(p)?, p.display().to_string()),
        None => {
            let res = a.resolution.unwrap_or_else(|| a.shape.default_resolution());
            (Mesh::generate(a.shape, res)?, format!("{} (resolution {res})", a.shape))
        }
    };
    let q = mesh.quality();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&q)?);
    } else {
        println!("{}", report(&source, &q));
    }
    let mesh = match (a.rotate_axis, a.rotate_deg) {
        (Some(axis), Some(deg)) => {
            anyhow::ensure!(deg.is_finite(), "--rotate-deg must be finite");
            mesh.rotated(axis, deg.to_radians())
        }
        _ => mesh,
    };
    for p in &a.out {
        mesh.write(p).with_context(|| format!("writing {}", p.display()))?;
        if !a.json {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}
