//! Triangulated sheets: generated discs, squares and rectangles, Gmsh / OBJ input, quality
//! reports, and writers for inspection (`lamina mesh`).
//!
//! # Generated meshes
//! All generated sheets lie in the plane `z = 0`, centred on the origin, with every triangle
//! oriented counter-clockwise seen from `+z` (normal `+z`). Lengths are in units of the disc
//! radius `a`, as in the paper.
//!
//! * **Disc** (radius 1), `rings = n`: the centre node plus rings `i = 1..n` at radius `i/n`
//!   with `4 i` equally spaced nodes each, the first on the `+x` axis. That gives
//!   `1 + 2 n (n + 1)` nodes, `4 n^2` triangles and `4 n` rim nodes: at the default `n = 20`
//!   the paper's 841 nodes / 1600 triangles / 80 rim nodes, and `l_min = 1/n = 0.05` (the radial
//!   spacing on the axes). Rings `i-1` and `i` are joined quadrant by quadrant by merging the two
//!   rings' segments in the order of their mid-angles (`(2k+1)/(2i)` against
//!   `(2j+1)/(2(i-1))` of the quadrant; the two never tie). Since the merge order reverses
//!   under `t -> 1 - t` within a quadrant, the mesh has the full symmetry of the square:
//!   mirrors in the `x` and `y` axes and in both diagonals (exactly, bitwise, for the node
//!   positions). Quality: minimum angle 33.1 degrees at n = 20 (tends to 32.5 for large n),
//!   maximum 90, no slivers. The minimum sits at the axes, where the nodes of neighbouring
//!   rings are radially aligned (a right triangle with legs `1/n` and the arc spacing
//!   `~ pi/(2n)`). That is forced by the counts plus the symmetry: with `4 i` equally spaced
//!   nodes, every ring has on each mirror line either a node or a segment midpoint, two
//!   facing midpoints would need an asymmetric split, and no choice of ring offsets gives
//!   "node facing midpoint" on both the axes and the diagonals for rings of both parities.
//!   (On the diagonals they alternate, giving isosceles triangles.) The radial alignment is
//!   also what makes `l_min = 1/n` exactly, as the paper states.
//! * **Square** (edge 2, `[-1, 1]^2`), `cells = m` per edge (even): `(m+1)^2` nodes, `2 m^2`
//!   triangles. Each grid cell is split along the diagonal through its corner whose two
//!   grid indices are both even: a "union jack" over 2x2 blocks of cells. The pattern is
//!   mirror-symmetric about both axes and both diagonals (so the square is free to turn either
//!   diagonal to the flow). Default `m = 32`: 1089 nodes, 2048 triangles, `l_min = 1/16`.
//! * **Rectangle** (`2 x 1`: long edge along `x`, `[-1, 1] x [-1/2, 1/2]`), `cells_short = m`
//!   (even) on the short edge and `2 m` on the long one: `(2m+1)(m+1)` nodes, `4 m^2` triangles,
//!   the same union-jack split, mirror-symmetric about both axes. Default `m = 16`: 561 nodes,
//!   1024 triangles, `l_min = 1/16`. Any symmetry breaking (the paper's tilted steady state)
//!   therefore comes from the physics, not the mesh. Rotate it with [`rotated`] for another
//!   initial orientation.
//!
//! `resolution` 0 (or 1 for the union-jack meshes, or odd), or one that would give more than
//! [`MAX_NODES`] nodes, is an error.
//!
//! # Files
//! [`Mesh::from_file`] reads Gmsh `.msh` version 4.1 ASCII (only 3-node triangles, element
//! type 2, are used; points and lines are skipped; quadrangles, higher-order or volume
//! elements are an error) and Wavefront `.obj` (`v` and `f` lines; faces must be triangles;
//! `a/b/c` vertex references and negative indices accepted). Nodes used by no triangle are
//! dropped (with renumbering), triangles are re-oriented consistently (an error if the surface
//! is not orientable) so that the total vector area points to `+z` (or, for a sheet with no
//! `z` area, to the positive direction of its largest component), and the result is
//! [`Mesh::validate`]d.
//!
//! # Conventions checked by [`Mesh::validate`]
//! Indices in range; three distinct nodes per triangle; no zero-area triangle (area at most
//! `1e-12` times its longest edge squared); every edge in at most two triangles; neighbouring
//! triangles oriented consistently (a shared edge is traversed in opposite directions); no
//! unused node (every node belongs to a triangle: a free node would carry no force and would
//! also distort `l_min`, which sets the regularization); no two nodes at the same position.

use crate::vec3::{cross, dot, norm, sub};
use crate::{Mat3, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The largest mesh the generators will build (`2^26`, about 6.7e7 nodes).
pub const MAX_NODES: usize = 1 << 26;

/// The paper's three rest shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// Disc of radius 1.
    Disc,
    /// Square of edge 2.
    Square,
    /// Rectangle 2 x 1 (long edge along x).
    Rectangle,
}

impl Shape {
    /// The paper's resolution: disc 20 rings; square 32 cells per edge; rectangle 16 cells on
    /// the short edge.
    pub fn default_resolution(self) -> usize {
        match self {
            Shape::Disc => 20,
            Shape::Square => 32,
            Shape::Rectangle => 16,
        }
    }

    /// The node count of the generated mesh at `resolution` (as the generators count; no
    /// check of the resolution's validity).
    pub fn node_count(self, resolution: usize) -> u128 {
        let r = resolution as u128;
        match self {
            Shape::Disc => 1 + 2 * r * (r + 1),
            Shape::Square => (r + 1) * (r + 1),
            Shape::Rectangle => (2 * r + 1) * (r + 1),
        }
    }

    /// Lower-case name (`disc`, `square`, `rectangle`).
    pub fn name(self) -> &'static str {
        match self {
            Shape::Disc => "disc",
            Shape::Square => "square",
            Shape::Rectangle => "rectangle",
        }
    }
}

impl std::fmt::Display for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A triangulated sheet at rest: node positions and consistently oriented triangles.
#[derive(Clone, Debug)]
pub struct Mesh {
    /// Rest positions.
    pub nodes: Vec<Vec3>,
    /// Triangles as node indices, consistently oriented.
    pub tris: Vec<[usize; 3]>,
}

/// Errors from building, reading or checking a mesh.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// A generator was asked for a resolution it cannot build.
    #[error("{shape} mesh: resolution {resolution} is not allowed: {reason}")]
    Resolution { shape: Shape, resolution: usize, reason: String },
    /// The file could not be opened, read or written (the cause is in the message, not a
    /// `source`, so that `{:#}` does not print it twice).
    #[error("{}: {err}", path.display())]
    Io { path: PathBuf, err: std::io::Error },
    /// A syntax or content error at a given line (1-based) of a mesh file.
    #[error("{}:{line}: {msg}", path.display())]
    Parse { path: PathBuf, line: usize, msg: String },
    /// A problem with a whole file (unknown extension, no triangles, ...).
    #[error("{}: {msg}", path.display())]
    File { path: PathBuf, msg: String },
    /// The mesh breaks one of the conventions of [`Mesh::validate`].
    #[error("invalid mesh: {0}")]
    Invalid(String),
}

/// Mesh quality report (printed by `lamina mesh`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct MeshQuality {
    pub n_nodes: usize,
    pub n_tris: usize,
    /// Nodes on the free edge.
    pub n_boundary: usize,
    pub n_edges: usize,
    /// Smallest interior angle of any triangle, degrees.
    pub min_angle_deg: f64,
    /// Largest interior angle of any triangle, degrees.
    pub max_angle_deg: f64,
    /// Minimum node-to-node distance over all pairs (what sets the regularization `kappa`).
    pub l_min: f64,
    /// Shortest edge.
    pub e_min: f64,
    /// Longest edge.
    pub l_max: f64,
    /// Total area.
    pub area: f64,
    /// Smallest triangle area.
    pub min_tri_area: f64,
}

/// Twice the vector area of a triangle (`(x2 - x1) x (x3 - x1)`).
#[inline]
pub fn tri_normal(x: &[Vec3], t: [usize; 3]) -> Vec3 {
    cross(sub(x[t[1]], x[t[0]]), sub(x[t[2]], x[t[0]]))
}

fn check_count(shape: Shape, resolution: usize, n_nodes: u128) -> Result<(), MeshError> {
    if n_nodes > MAX_NODES as u128 {
        return Err(MeshError::Resolution {
            shape,
            resolution,
            reason: format!("it would need {n_nodes} nodes, more than the limit {MAX_NODES}"),
        });
    }
    crate::output::check_memory(
        &format!("building it ({n_nodes} nodes)"),
        n_nodes * MESH_BYTES_PER_NODE as u128,
        crate::output::available_memory(),
    )
    .map_err(|reason| MeshError::Resolution { shape, resolution, reason })
}

/// About how many bytes building a generated mesh (with its quality report) takes per node at
/// its peak: `/usr/bin/time -v lamina mesh --resolution 400` (320801 nodes) peaks at 87 MB,
/// 271 bytes per node with the program itself; rounded up.
pub const MESH_BYTES_PER_NODE: u64 = 300;

/// Largest coordinate magnitude a mesh may have: squared distances must not overflow.
pub const MAX_COORD: f64 = 1e100;

impl Mesh {
    /// One of the paper's shapes at a given resolution (see the module docs; `resolution` is
    /// rings for the disc, cells per edge for the square, cells on the short edge for the
    /// rectangle).
    pub fn generate(shape: Shape, resolution: usize) -> Result<Mesh, MeshError> {
        match shape {
            Shape::Disc => Mesh::disc(resolution),
            Shape::Square => Mesh::square(resolution),
            Shape::Rectangle => Mesh::rectangle(resolution),
        }
    }

    /// Disc of radius 1 with `rings` concentric rings (module docs).
    pub fn disc(rings: usize) -> Result<Mesh, MeshError> {
        let n = rings;
        if n == 0 {
            return Err(MeshError::Resolution {
                shape: Shape::Disc,
                resolution: 0,
                reason: "at least 1 ring is needed".into(),
            });
        }
        check_count(Shape::Disc, n, 1 + 2 * (n as u128) * (n as u128 + 1))?;
        let n_nodes = 1 + 2 * n * (n + 1);
        let mut nodes = Vec::with_capacity(n_nodes);
        nodes.push([0.0, 0.0, 0.0]);
        for i in 1..=n {
            let r = i as f64 / n as f64;
            let m = 4 * i;
            for k in 0..m {
                // Angles from exact quarter turns plus the offset within the quadrant, so the
                // nodes on the axes are exactly on them.
                let (q, kk) = (k / i, k % i);
                // Within the quadrant, mirror the first octant so the node set is exactly
                // (bitwise) symmetric about the diagonal too.
                let (s, c) = if 2 * kk <= i {
                    (std::f64::consts::FRAC_PI_2 * kk as f64 / i as f64).sin_cos()
                } else {
                    let (s, c) = (std::f64::consts::FRAC_PI_2 * (i - kk) as f64 / i as f64).sin_cos();
                    (c, s)
                };
                let (px, py) = (r * c, r * s);
                let p = match q {
                    0 => [px, py, 0.0],
                    1 => [-py, px, 0.0],
                    2 => [-px, -py, 0.0],
                    _ => [py, -px, 0.0],
                };
                nodes.push(p);
            }
        }
        // Index of node k (mod 4i) on ring i; ring 0 is the centre.
        let ring_start = |i: usize| if i == 0 { 0 } else { 1 + 2 * i * (i - 1) };
        let idx = |i: usize, k: usize| {
            if i == 0 {
                0
            } else {
                ring_start(i) + k % (4 * i)
            }
        };
        let mut tris = Vec::with_capacity(4 * n * n);
        for i in 1..=n {
            let ni = i - 1; // segments of the inner ring per quadrant
            for q in 0..4 {
                let outer = |k: usize| idx(i, q * i + k);
                let inner = |j: usize| idx(i - 1, q * ni + j);
                let (mut k, mut j) = (0usize, 0usize);
                while k < i || j < ni {
                    // Advance the ring whose next segment has the smaller mid-angle:
                    // (2k+1)/(2i) < (2j+1)/(2 ni).
                    let outer_first = j == ni || (k < i && (2 * k + 1) * ni < (2 * j + 1) * i);
                    if outer_first {
                        tris.push([outer(k), outer(k + 1), inner(j)]);
                        k += 1;
                    } else {
                        tris.push([inner(j + 1), inner(j), outer(k)]);
                        j += 1;
                    }
                }
            }
        }
        let mut mesh = Mesh { nodes, tris };
        mesh.orient_up();
        Ok(mesh)
    }

    /// Square `[-1, 1]^2` with `cells` (even) cells per edge (module docs).
    pub fn square(cells: usize) -> Result<Mesh, MeshError> {
        Self::check_union_jack(Shape::Square, cells)?;
        check_count(Shape::Square, cells, (cells as u128 + 1) * (cells as u128 + 1))?;
        Ok(Self::grid(cells, cells, 1.0, 1.0))
    }

    /// Rectangle `[-1, 1] x [-1/2, 1/2]` with `cells_short` (even) cells on the short edge and
    /// twice that on the long one (module docs).
    pub fn rectangle(cells_short: usize) -> Result<Mesh, MeshError> {
        Self::check_union_jack(Shape::Rectangle, cells_short)?;
        let m = cells_short as u128;
        check_count(Shape::Rectangle, cells_short, (2 * m + 1) * (m + 1))?;
        Ok(Self::grid(2 * cells_short, cells_short, 1.0, 0.5))
    }

    fn check_union_jack(shape: Shape, cells: usize) -> Result<(), MeshError> {
        if cells < 2 || cells % 2 == 1 {
            return Err(MeshError::Resolution {
                shape,
                resolution: cells,
                reason: "the mirror-symmetric (union-jack) pattern needs an even number of cells, at least 2".into(),
            });
        }
        Ok(())
    }

    /// `mx x my` cells on `[-hx, hx] x [-hy, hy]`, union-jack split.
    fn grid(mx: usize, my: usize, hx: f64, hy: f64) -> Mesh {
        let mut nodes = Vec::with_capacity((mx + 1) * (my + 1));
        // Coordinates symmetric by construction: x_i = -x_{m-i} exactly.
        let coord = |i: usize, m: usize, h: f64| {
            let d = 2 * i as i64 - m as i64;
            h * d as f64 / m as f64
        };
        for j in 0..=my {
            for i in 0..=mx {
                nodes.push([coord(i, mx, hx), coord(j, my, hy), 0.0]);
            }
        }
        let id = |i: usize, j: usize| j * (mx + 1) + i;
        let mut tris = Vec::with_capacity(2 * mx * my);
        for j in 0..my {
            for i in 0..mx {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                // The diagonal passes through the cell corner with both indices even: the
                // lower-left/upper-right diagonal iff i and j have the same parity.
                if (i + j) % 2 == 0 {
                    tris.push([a, b, c]);
                    tris.push([a, c, d]);
                } else {
                    tris.push([a, b, d]);
                    tris.push([b, c, d]);
                }
            }
        }
        Mesh { nodes, tris }
    }

    /// Flip triangles whose normal points to -z (used by the generators as a safeguard).
    fn orient_up(&mut self) {
        for t in self.tris.iter_mut() {
            if tri_normal(&self.nodes, *t)[2] < 0.0 {
                t.swap(1, 2);
            }
        }
    }

    /// Read a triangulated sheet from a Gmsh `.msh` (4.1 ASCII) or `.obj` file, chosen by the
    /// extension (module docs for what is accepted and the clean-up applied).
    pub fn from_file(path: &Path) -> Result<Mesh, MeshError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
        let text =
            std::fs::read_to_string(path).map_err(|source| MeshError::Io { path: path.to_path_buf(), err: source })?;
        let (nodes, tris) = match ext.as_str() {
            "msh" => parse_msh(path, &text)?,
            "obj" => parse_obj(path, &text)?,
            _ => {
                return Err(MeshError::File {
                    path: path.to_path_buf(),
                    msg: format!("unknown mesh file extension '{ext}': expected .msh (Gmsh 4.1 ASCII) or .obj"),
                })
            }
        };
        if tris.is_empty() {
            return Err(MeshError::File { path: path.to_path_buf(), msg: "no triangles in the file".into() });
        }
        let mut mesh = Mesh { nodes, tris };
        mesh.drop_unused_nodes();
        mesh.orient_consistently().map_err(|e| MeshError::File { path: path.to_path_buf(), msg: e.to_string() })?;
        mesh.validate().map_err(|e| MeshError::File { path: path.to_path_buf(), msg: e.to_string() })?;
        Ok(mesh)
    }

    /// Remove nodes that no triangle uses, renumbering the rest (order kept). Returns how
    /// many were removed.
    pub fn drop_unused_nodes(&mut self) -> usize {
        let n = self.nodes.len();
        let mut used = vec![false; n];
        for t in &self.tris {
            for &v in t {
                if v < n {
                    used[v] = true;
                }
            }
        }
        let removed = used.iter().filter(|u| !**u).count();
        if removed == 0 {
            return 0;
        }
        let mut map = vec![usize::MAX; n];
        let mut nodes = Vec::with_capacity(n - removed);
        for (i, p) in self.nodes.iter().enumerate() {
            if used[i] {
                map[i] = nodes.len();
                nodes.push(*p);
            }
        }
        for t in self.tris.iter_mut() {
            for v in t.iter_mut() {
                if *v < n {
                    *v = map[*v];
                }
            }
        }
        self.nodes = nodes;
        removed
    }

    /// Half-edges `(min, max, tri, forward)` sorted by undirected edge, then triangle;
    /// `forward` when the triangle traverses the edge from `min` to `max`.
    fn half_edges(&self) -> Vec<(usize, usize, usize, bool)> {
        let mut h = Vec::with_capacity(3 * self.tris.len());
        for (ti, t) in self.tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a < b {
                    h.push((a, b, ti, true));
                } else {
                    h.push((b, a, ti, false));
                }
            }
        }
        h.par_sort_unstable();
        h
    }

    /// Orient all triangles consistently (breadth-first over shared edges), then so that the
    /// total vector area points to +z (or to + of its largest component when it has no z).
    /// Returns the number of triangles flipped. Errors when the surface is not orientable or
    /// has an edge in more than two triangles.
    pub fn orient_consistently(&mut self) -> Result<usize, MeshError> {
        let nt = self.tris.len();
        let h = self.half_edges();
        // Adjacency: per triangle the neighbours across each edge.
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); nt];
        let mut s = 0;
        while s < h.len() {
            let mut e = s + 1;
            while e < h.len() && h[e].0 == h[s].0 && h[e].1 == h[s].1 {
                e += 1;
            }
            if e - s > 2 {
                return Err(MeshError::Invalid(format!(
                    "edge ({}, {}) is shared by {} triangles (non-manifold)",
                    h[s].0,
                    h[s].1,
                    e - s
                )));
            }
            if e - s == 2 {
                adj[h[s].2].push(h[s + 1].2);
                adj[h[s + 1].2].push(h[s].2);
            }
            s = e;
        }
        let shares_same_direction = |t: [usize; 3], u: [usize; 3]| {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                for l in 0..3 {
                    if u[l] == a && u[(l + 1) % 3] == b {
                        return true;
                    }
                }
            }
            false
        };
        let mut seen = vec![false; nt];
        let mut flipped = vec![false; nt];
        let mut queue = std::collections::VecDeque::new();
        for start in 0..nt {
            if seen[start] {
                continue;
            }
            seen[start] = true;
            queue.push_back(start);
            while let Some(t) = queue.pop_front() {
                for &u in &adj[t] {
                    let same = shares_same_direction(self.tris[t], self.tris[u]);
                    if !seen[u] {
                        seen[u] = true;
                        if same {
                            self.tris[u].swap(1, 2);
                            flipped[u] = !flipped[u];
                        }
                        queue.push_back(u);
                    } else if same {
                        return Err(MeshError::Invalid(format!(
                            "the surface is not orientable (triangles {t} and {u} cannot be oriented consistently)"
                        )));
                    }
                }
            }
        }
        let mut area = [0.0; 3];
        for t in &self.tris {
            let n = tri_normal(&self.nodes, *t);
            for d in 0..3 {
                area[d] += n[d];
            }
        }
        let scale = norm(area);
        let comp = if area[2].abs() > 1e-9 * scale {
            2
        } else if area[0].abs() >= area[1].abs() {
            0
        } else {
            1
        };
        if area[comp] < 0.0 {
            for (t, f) in self.tris.iter_mut().zip(flipped.iter_mut()) {
                t.swap(1, 2);
                *f = !*f;
            }
        }
        Ok(flipped.iter().filter(|f| **f).count())
    }

    /// Check the conventions listed in the module docs; the error names the triangle, edge or
    /// node at fault.
    pub fn validate(&self) -> Result<(), MeshError> {
        let n = self.nodes.len();
        if self.tris.is_empty() {
            return Err(MeshError::Invalid("no triangles".into()));
        }
        for (i, p) in self.nodes.iter().enumerate() {
            if !p.iter().all(|c| c.is_finite()) {
                return Err(MeshError::Invalid(format!("node {i} has a non-finite coordinate {p:?}")));
            }
            if !p.iter().all(|c| c.abs() <= MAX_COORD) {
                return Err(MeshError::Invalid(format!(
                    "node {i} at {p:?} is too far out: coordinates must be at most {MAX_COORD:e} in magnitude (lengths are computed from their squares)"
                )));
            }
        }
        for (ti, t) in self.tris.iter().enumerate() {
            for &v in t {
                if v >= n {
                    return Err(MeshError::Invalid(format!(
                        "triangle {ti} {t:?}: node index {v} out of range (there are {n} nodes)"
                    )));
                }
            }
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return Err(MeshError::Invalid(format!("triangle {ti} {t:?} repeats a node")));
            }
            let a2 = norm(tri_normal(&self.nodes, *t));
            let p = [self.nodes[t[0]], self.nodes[t[1]], self.nodes[t[2]]];
            let emax = (0..3).map(|k| norm(sub(p[(k + 1) % 3], p[k]))).fold(0.0, f64::max);
            if a2 <= 2e-12 * emax * emax {
                return Err(MeshError::Invalid(format!(
                    "triangle {ti} {t:?} is degenerate (area {:e}, longest edge {emax:e})",
                    a2 / 2.0
                )));
            }
        }
        let h = self.half_edges();
        let mut s = 0;
        while s < h.len() {
            let mut e = s + 1;
            while e < h.len() && h[e].0 == h[s].0 && h[e].1 == h[s].1 {
                e += 1;
            }
            if e - s > 2 {
                let ts: Vec<usize> = h[s..e].iter().map(|x| x.2).collect();
                return Err(MeshError::Invalid(format!(
                    "edge ({}, {}) is shared by {} triangles {ts:?} (non-manifold)",
                    h[s].0,
                    h[s].1,
                    e - s
                )));
            }
            if e - s == 2 && h[s].3 == h[s + 1].3 {
                return Err(MeshError::Invalid(format!(
                    "triangles {} and {} traverse their shared edge ({}, {}) in the same direction (inconsistent orientation)",
                    h[s].2,
                    h[s + 1].2,
                    h[s].0,
                    h[s].1
                )));
            }
            s = e;
        }
        let mut used = vec![false; n];
        for t in &self.tris {
            for &v in t {
                used[v] = true;
            }
        }
        if let Some(i) = used.iter().position(|u| !*u) {
            return Err(MeshError::Invalid(format!(
                "node {i} belongs to no triangle (unused nodes are not allowed; Mesh::drop_unused_nodes removes them)"
            )));
        }
        if let Some((i, j, d)) = closest_pair_hint(&self.nodes, self.shortest_edge()) {
            if d == 0.0 {
                return Err(MeshError::Invalid(format!(
                    "nodes {i} and {j} are at the same position {:?}",
                    self.nodes[i]
                )));
            }
        }
        Ok(())
    }

    /// Unique undirected edges `[a, b]` with `a < b`, sorted.
    pub fn edges(&self) -> Vec<[usize; 2]> {
        let mut e: Vec<[usize; 2]> = Vec::with_capacity(3 * self.tris.len());
        for t in &self.tris {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                e.push([a.min(b), a.max(b)]);
            }
        }
        e.par_sort_unstable();
        e.dedup();
        e
    }

    /// One hinge per interior edge, `[w1, a, b, w2]`: triangle `(w1, a, b)` and triangle
    /// `(w2, b, a)` of the mesh (up to cyclic order), i.e. the bending formula's triangles
    /// (1,2,3) and (4,3,2) with both orientations those of the mesh. Sorted by edge `(a, b)`
    /// with `a < b`. Edges whose two triangles are inconsistently oriented are skipped
    /// (validate first).
    pub fn hinges(&self) -> Vec<[usize; 4]> {
        let h = self.half_edges();
        let mut out = Vec::new();
        let mut s = 0;
        while s < h.len() {
            let mut e = s + 1;
            while e < h.len() && h[e].0 == h[s].0 && h[e].1 == h[s].1 {
                e += 1;
            }
            if e - s == 2 && h[s].3 != h[s + 1].3 {
                let (fw, bw) = if h[s].3 { (h[s], h[s + 1]) } else { (h[s + 1], h[s]) };
                let (a, b) = (fw.0, fw.1);
                let third = |t: [usize; 3]| t.iter().copied().find(|&v| v != a && v != b).unwrap_or(a);
                out.push([third(self.tris[fw.2]), a, b, third(self.tris[bw.2])]);
            }
            s = e;
        }
        out
    }

    /// Nodes on the free edge (edges used by one triangle), sorted.
    pub fn boundary_nodes(&self) -> Vec<usize> {
        let h = self.half_edges();
        let mut b = Vec::new();
        let mut s = 0;
        while s < h.len() {
            let mut e = s + 1;
            while e < h.len() && h[e].0 == h[s].0 && h[e].1 == h[s].1 {
                e += 1;
            }
            if e - s == 1 {
                b.push(h[s].0);
                b.push(h[s].1);
            }
            s = e;
        }
        b.sort_unstable();
        b.dedup();
        b
    }

    /// Minimum node-to-node distance of the rest mesh over all pairs (not just edges), as the
    /// paper's `l_min`. Grid-based, about linear in the number of nodes.
    pub fn l_min(&self) -> f64 {
        closest_pair_hint(&self.nodes, self.shortest_edge()).map(|p| p.2).unwrap_or(f64::INFINITY)
    }

    /// The median edge length (0 without triangles).
    pub fn median_edge(&self) -> f64 {
        let mut l: Vec<f64> = self.edges().iter().map(|e| norm(sub(self.nodes[e[1]], self.nodes[e[0]]))).collect();
        if l.is_empty() {
            return 0.0;
        }
        let mid = l.len() / 2;
        let (_, m, _) = l.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        *m
    }

    /// Length of the shortest edge (an upper bound of `l_min`); `None` without triangles.
    fn shortest_edge(&self) -> Option<f64> {
        let n = self.nodes.len();
        self.tris
            .par_iter()
            .flat_map_iter(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
            .filter(|&(a, b)| a < n && b < n)
            .map(|(a, b)| norm(sub(self.nodes[a], self.nodes[b])))
            .min_by(|a, b| a.total_cmp(b))
    }

    /// Total area of the rest mesh.
    pub fn area(&self) -> f64 {
        self.tris.iter().map(|t| 0.5 * norm(tri_normal(&self.nodes, *t))).sum()
    }

    /// Quality report of the rest mesh.
    pub fn quality(&self) -> MeshQuality {
        let mut q = MeshQuality {
            n_nodes: self.nodes.len(),
            n_tris: self.tris.len(),
            n_boundary: self.boundary_nodes().len(),
            n_edges: 0,
            min_angle_deg: f64::INFINITY,
            max_angle_deg: 0.0,
            l_min: self.l_min(),
            e_min: f64::INFINITY,
            l_max: 0.0,
            area: 0.0,
            min_tri_area: f64::INFINITY,
        };
        let edges = self.edges();
        q.n_edges = edges.len();
        for e in &edges {
            let l = norm(sub(self.nodes[e[1]], self.nodes[e[0]]));
            q.e_min = q.e_min.min(l);
            q.l_max = q.l_max.max(l);
        }
        for t in &self.tris {
            let a = 0.5 * norm(tri_normal(&self.nodes, *t));
            q.area += a;
            q.min_tri_area = q.min_tri_area.min(a);
            for ang in tri_angles(&self.nodes, *t) {
                q.min_angle_deg = q.min_angle_deg.min(ang.to_degrees());
                q.max_angle_deg = q.max_angle_deg.max(ang.to_degrees());
            }
        }
        q
    }

    /// A copy with the nodes rotated (see [`rotated`]).
    pub fn rotated(&self, axis: Vec3, angle: f64) -> Mesh {
        Mesh { nodes: rotated(&self.nodes, axis, angle), tris: self.tris.clone() }
    }

    /// Write Wavefront OBJ (rest positions).
    pub fn write_obj(&self, path: &Path) -> Result<(), MeshError> {
        let mut s = String::with_capacity(40 * (self.nodes.len() + self.tris.len()));
        let _ = writeln!(s, "# lamina mesh: {} nodes, {} triangles", self.nodes.len(), self.tris.len());
        for p in &self.nodes {
            let _ = writeln!(s, "v {:e} {:e} {:e}", p[0], p[1], p[2]);
        }
        for t in &self.tris {
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        write_file(path, s.as_bytes())
    }

    /// Write Gmsh `.msh` 4.1 ASCII (one surface entity; node tags are indices + 1).
    pub fn write_msh(&self, path: &Path) -> Result<(), MeshError> {
        let (n, m) = (self.nodes.len(), self.tris.len());
        let mut s = String::with_capacity(40 * (2 * n + m));
        s.push_str("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
        let _ = writeln!(s, "$Nodes\n1 {n} 1 {n}\n2 1 0 {n}");
        for i in 0..n {
            let _ = writeln!(s, "{}", i + 1);
        }
        for p in &self.nodes {
            let _ = writeln!(s, "{:e} {:e} {:e}", p[0], p[1], p[2]);
        }
        let _ = writeln!(s, "$EndNodes\n$Elements\n1 {m} 1 {m}\n2 1 2 {m}");
        for (i, t) in self.tris.iter().enumerate() {
            let _ = writeln!(s, "{} {} {} {}", i + 1, t[0] + 1, t[1] + 1, t[2] + 1);
        }
        s.push_str("$EndElements\n");
        write_file(path, s.as_bytes())
    }

    /// Write VTK XML PolyData (ASCII) of the rest mesh, with per-triangle `area` and
    /// `min_angle_deg` and per-node `boundary` (1 on the free edge).
    pub fn write_vtp(&self, path: &Path) -> Result<(), MeshError> {
        let mut boundary = vec![0u8; self.nodes.len()];
        for i in self.boundary_nodes() {
            boundary[i] = 1;
        }
        let mut s = String::with_capacity(60 * (self.nodes.len() + self.tris.len()));
        s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n");
        let _ = writeln!(
            s,
            "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">",
            self.nodes.len(),
            self.tris.len()
        );
        s.push_str("<PointData Scalars=\"boundary\">\n<DataArray type=\"UInt8\" Name=\"boundary\" format=\"ascii\">\n");
        for b in &boundary {
            let _ = write!(s, "{b} ");
        }
        s.push_str("\n</DataArray>\n</PointData>\n<CellData Scalars=\"area\">\n<DataArray type=\"Float64\" Name=\"area\" format=\"ascii\">\n");
        for t in &self.tris {
            let _ = writeln!(s, "{:e}", 0.5 * norm(tri_normal(&self.nodes, *t)));
        }
        s.push_str("</DataArray>\n<DataArray type=\"Float64\" Name=\"min_angle_deg\" format=\"ascii\">\n");
        for t in &self.tris {
            let a = tri_angles(&self.nodes, *t);
            let _ = writeln!(s, "{:.6}", a[0].min(a[1]).min(a[2]).to_degrees());
        }
        s.push_str("</DataArray>\n</CellData>\n<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
        for p in &self.nodes {
            let _ = writeln!(s, "{:e} {:e} {:e}", p[0], p[1], p[2]);
        }
        s.push_str(
            "</DataArray>\n</Points>\n<Polys>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n",
        );
        for t in &self.tris {
            let _ = writeln!(s, "{} {} {}", t[0], t[1], t[2]);
        }
        s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
        for i in 0..self.tris.len() {
            let _ = writeln!(s, "{}", 3 * (i + 1));
        }
        s.push_str("</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n");
        write_file(path, s.as_bytes())
    }

    /// Write by extension: `.vtp`, `.obj` or `.msh`.
    pub fn write(&self, path: &Path) -> Result<(), MeshError> {
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("vtp") => self.write_vtp(path),
            Some("obj") => self.write_obj(path),
            Some("msh") => self.write_msh(path),
            _ => Err(MeshError::File {
                path: path.to_path_buf(),
                msg: "unknown output extension: expected .vtp, .obj or .msh".into(),
            }),
        }
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    let io = |source| MeshError::Io { path: path.to_path_buf(), err: source };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    Ok(())
}

/// The three interior angles (radians) of triangle `t`, at its nodes in order.
pub fn tri_angles(x: &[Vec3], t: [usize; 3]) -> [f64; 3] {
    let mut a = [0.0; 3];
    for k in 0..3 {
        let p = x[t[k]];
        let u = sub(x[t[(k + 1) % 3]], p);
        let v = sub(x[t[(k + 2) % 3]], p);
        a[k] = norm(cross(u, v)).atan2(dot(u, v));
    }
    a
}

/// The closest pair of points `(i, j, distance)` with `i < j` (ties: the smallest `(i, j)`),
/// or `None` for fewer than two points or non-finite coordinates. Uses a uniform grid
/// (hashed cells), about linear in the number of points for mesh-like point sets.
pub fn closest_pair(x: &[Vec3]) -> Option<(usize, usize, f64)> {
    closest_pair_hint(x, None)
}

/// [`closest_pair`] with a known upper bound on the answer (e.g. the shortest mesh edge),
/// which makes one grid pass enough.
pub fn closest_pair_hint(x: &[Vec3], upper: Option<f64>) -> Option<(usize, usize, f64)> {
    let n = x.len();
    if n < 2 {
        return None;
    }
    let mut lo = x[0];
    let mut hi = x[0];
    for p in x {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let ext = norm(sub(hi, lo));
    if !ext.is_finite() {
        return None;
    }
    if ext == 0.0 {
        return Some((0, 1, 0.0));
    }
    let mut h = match upper {
        Some(u) if u > 0.0 && u.is_finite() => u.max(1e-9 * ext),
        _ => {
            // The spacing of n points spread over the occupied dimensions of the box.
            let dims: Vec<f64> = (0..3).map(|d| hi[d] - lo[d]).filter(|&l| l > 1e-12 * ext).collect();
            let vol: f64 = dims.iter().product();
            let h = (vol / n as f64).powf(1.0 / dims.len() as f64);
            if h > 0.0 && h.is_finite() {
                h
            } else {
                ext / n as f64
            }
        }
    };
    loop {
        let best = grid_pass(x, lo, h);
        // Any pair closer than h lies in neighbouring cells, so a best distance <= h is exact;
        // with h >= ext every pair is a neighbour.
        if best.0 <= h || h >= ext {
            return Some((best.1, best.2, best.0));
        }
        // Nothing within one cell: grow the cells (terminates: the box is finite).
        h = (4.0 * h).min(ext);
    }
}

/// Every pair of points closer than `radius` (`(i, j, distance)`, `i < j`, sorted by distance,
/// then index), found with an R*-tree (`rstar`): near-coincident nodes such as the two sides of
/// an unmerged crack. About `n log n` for mesh-like point sets and a radius below the spacing.
pub fn close_node_pairs(x: &[Vec3], radius: f64) -> Vec<(usize, usize, f64)> {
    use rstar::primitives::GeomWithData;
    if radius.is_nan() || radius <= 0.0 || x.len() < 2 {
        return Vec::new();
    }
    let tree = rstar::RTree::bulk_load(x.iter().enumerate().map(|(i, p)| GeomWithData::new(*p, i)).collect::<Vec<_>>());
    let mut out: Vec<(usize, usize, f64)> = x
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, p)| {
            tree.locate_within_distance(*p, radius * radius)
                .filter(move |g| g.data > i)
                .map(move |g| (i, g.data, norm(sub(*p, *g.geom()))))
                .filter(move |(_, _, d)| *d < radius)
                .collect::<Vec<_>>()
        })
        .collect();
    out.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)).then(a.1.cmp(&b.1)));
    out
}

/// A small multiplicative hasher for the integer cell keys (the default SipHash is several
/// times slower here, and no untrusted keys are involved).
#[derive(Default, Clone, Copy)]
struct CellHasher(u64);
impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64)
    }
}

/// Closest pair among points in the same or neighbouring cells of size `h`: `(d, i, j)`.
fn grid_pass(x: &[Vec3], lo: Vec3, h: f64) -> (f64, usize, usize) {
    let n = x.len();
    let key = |p: &Vec3| -> [i64; 3] {
        [((p[0] - lo[0]) / h).floor() as i64, ((p[1] - lo[1]) / h).floor() as i64, ((p[2] - lo[2]) / h).floor() as i64]
    };
    let mut by_key: Vec<([i64; 3], usize)> = x.par_iter().enumerate().map(|(i, p)| (key(p), i)).collect();
    by_key.par_sort_unstable();
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut s = 0;
    while s < n {
        let mut e = s + 1;
        while e < n && by_key[e].0 == by_key[s].0 {
            e += 1;
        }
        runs.push((s, e));
        s = e;
    }
    let mut cells: HashMap<[i64; 3], (usize, usize), std::hash::BuildHasherDefault<CellHasher>> =
        HashMap::with_capacity_and_hasher(runs.len(), Default::default());
    for &(s, e) in &runs {
        cells.insert(by_key[s].0, (s, e));
    }
    // The 13 neighbour offsets that are lexicographically positive: each pair of cells once.
    let mut offs = Vec::with_capacity(13);
    for dx in -1i64..=1 {
        for dy in -1i64..=1 {
            for dz in -1i64..=1 {
                if (dx, dy, dz) > (0, 0, 0) {
                    offs.push([dx, dy, dz]);
                }
            }
        }
    }
    let none = (f64::INFINITY, usize::MAX, usize::MAX);
    let better = |b: &mut (f64, usize, usize), ia: usize, ib: usize| {
        let d = norm(sub(x[ia], x[ib]));
        let c = (d, ia.min(ib), ia.max(ib));
        if c < *b {
            *b = c;
        }
    };
    runs.par_iter()
        .map(|&(s, e)| {
            let mut b = none;
            let k = by_key[s].0;
            for a in s..e {
                for c in a + 1..e {
                    better(&mut b, by_key[a].1, by_key[c].1);
                }
            }
            for o in &offs {
                if let Some(&(s2, e2)) = cells.get(&[k[0] + o[0], k[1] + o[1], k[2] + o[2]]) {
                    for a in s..e {
                        for c in s2..e2 {
                            better(&mut b, by_key[a].1, by_key[c].1);
                        }
                    }
                }
            }
            b
        })
        .reduce(|| none, |p, q| if q < p { q } else { p })
}

/// The rotation matrix of `angle` radians about `axis` (right-handed, Rodrigues' formula);
/// the axis need not be normalized. A zero axis gives the identity.
pub fn rotation_matrix(axis: Vec3, angle: f64) -> Mat3 {
    let l = norm(axis);
    if l == 0.0 || angle == 0.0 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let [ux, uy, uz] = [axis[0] / l, axis[1] / l, axis[2] / l];
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [c + ux * ux * t, ux * uy * t - uz * s, ux * uz * t + uy * s],
        [uy * ux * t + uz * s, c + uy * uy * t, uy * uz * t - ux * s],
        [uz * ux * t - uy * s, uz * uy * t + ux * s, c + uz * uz * t],
    ]
}

/// Apply a rotation matrix to points (about the origin).
pub fn apply_rotation(nodes: &[Vec3], r: &Mat3) -> Vec<Vec3> {
    nodes
        .iter()
        .map(|p| {
            [
                r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2],
                r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2],
                r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2],
            ]
        })
        .collect()
}

/// Rotate points about the origin by `angle` radians about `axis` (right-handed: a positive
/// angle turns counter-clockwise looking down the axis towards the origin). Generated meshes
/// are centred on the origin, so this turns the sheet in place; e.g. the paper's disc in the
/// x-z plane is `rotated(&mesh.nodes, [1.0, 0.0, 0.0], PI / 2)` (normal `+z -> -y`). Compose
/// rotations (Euler angles) by applying them in turn, or with [`rotation_matrix`] and
/// [`apply_rotation`].
pub fn rotated(nodes: &[Vec3], axis: Vec3, angle: f64) -> Vec<Vec3> {
    apply_rotation(nodes, &rotation_matrix(axis, angle))
}

// ---------------------------------------------------------------------------------------------
// Readers

struct Tokens<'a> {
    path: &'a Path,
    lines: std::iter::Peekable<std::iter::Enumerate<std::str::Lines<'a>>>,
    /// Tokens of the current line and its number (1-based).
    cur: Vec<&'a str>,
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        Tokens { path, lines: text.lines().enumerate().peekable(), cur: Vec::new(), pos: 0, line: 0 }
    }
    fn err(&self, msg: impl Into<String>) -> MeshError {
        MeshError::Parse { path: self.path.to_path_buf(), line: self.line.max(1), msg: msg.into() }
    }
    /// Next whole line (trimmed), skipping blank ones; discards the rest of the current line.
    fn next_line(&mut self) -> Option<&'a str> {
        for (i, l) in self.lines.by_ref() {
            let t = l.trim();
            if !t.is_empty() {
                self.line = i + 1;
                self.cur.clear();
                self.pos = 0;
                return Some(t);
            }
        }
        self.line += 1;
        None
    }
    /// Next token, crossing line ends.
    fn next(&mut self, what: &str) -> Result<&'a str, MeshError> {
        while self.pos >= self.cur.len() {
            match self.lines.next() {
                Some((i, l)) => {
                    self.line = i + 1;
                    self.cur = l.split_whitespace().collect();
                    self.pos = 0;
                }
                None => return Err(self.err(format!("unexpected end of file, expected {what}"))),
            }
        }
        self.pos += 1;
        Ok(self.cur[self.pos - 1])
    }
    fn usize(&mut self, what: &str) -> Result<usize, MeshError> {
        let t = self.next(what)?;
        t.parse::<usize>().map_err(|_| self.err(format!("expected {what} (a non-negative integer), found '{t}'")))
    }
    fn f64(&mut self, what: &str) -> Result<f64, MeshError> {
        let t = self.next(what)?;
        let v = t.parse::<f64>().map_err(|_| self.err(format!("expected {what} (a number), found '{t}'")))?;
        if !v.is_finite() {
            return Err(self.err(format!("{what} is not finite: '{t}'")));
        }
        Ok(v)
    }
    /// Skip tokens to the end of the current line.
    fn end_line(&mut self) {
        self.pos = self.cur.len();
    }
    fn expect_end(&mut self, tag: &str) -> Result<(), MeshError> {
        let t = self.next(tag)?;
        if t != tag {
            return Err(self.err(format!("expected {tag}, found '{t}'")));
        }
        Ok(())
    }
}

/// Gmsh 4.1 ASCII: `$MeshFormat`, `$Nodes`, `$Elements` (other sections skipped).
fn parse_msh(path: &Path, text: &str) -> Result<(Vec<Vec3>, Vec<[usize; 3]>), MeshError> {
    let mut tk = Tokens::new(path, text);
    let mut nodes: Vec<Vec3> = Vec::new();
    let mut tag_to_index: HashMap<usize, usize> = HashMap::new();
    let mut tri_tags: Vec<([usize; 3], usize)> = Vec::new(); // node tags, line
    let mut seen_format = false;
    let mut seen_nodes = false;
    let mut seen_elements = false;
    while let Some(line) = tk.next_line() {
        let section = line.split_whitespace().next().unwrap_or("");
        match section {
            "$MeshFormat" => {
                let v = tk.next("format version")?;
                let version: f64 = v.parse().map_err(|_| tk.err(format!("cannot read the format version '{v}'")))?;
                if !(4.1..4.2).contains(&version) {
                    return Err(tk.err(format!(
                        "Gmsh format version {v} is not supported: only 4.1 ASCII (save with Mesh.MshFileVersion = 4.1, or `gmsh -format msh41`)"
                    )));
                }
                let ft = tk.usize("file type")?;
                if ft != 0 {
                    return Err(tk.err("binary .msh files are not supported: save as ASCII (Mesh.Binary = 0)"));
                }
                tk.end_line();
                tk.expect_end("$EndMeshFormat")?;
                seen_format = true;
            }
            "$Nodes" => {
                if !seen_format {
                    return Err(tk.err("$Nodes before $MeshFormat"));
                }
                let blocks = tk.usize("number of node entity blocks")?;
                let total = tk.usize("number of nodes")?;
                tk.usize("minimum node tag")?;
                tk.usize("maximum node tag")?;
                // a header's counts are not trusted for allocation: the text bounds what it holds
                nodes.reserve(total.min(text.len() / 6));
                for _ in 0..blocks {
                    let dim = tk.usize("entity dimension")?;
                    tk.usize("entity tag")?;
                    let parametric = tk.usize("parametric flag")?;
                    let count = tk.usize("number of nodes in the block")?;
                    let mut tags = Vec::with_capacity(count.min(text.len() / 2));
                    for _ in 0..count {
                        tags.push(tk.usize("node tag")?);
                    }
                    let extra = if parametric == 1 { dim } else { 0 };
                    for tag in tags {
                        let p = [tk.f64("x")?, tk.f64("y")?, tk.f64("z")?];
                        for _ in 0..extra {
                            tk.f64("parametric coordinate")?;
                        }
                        if tag_to_index.insert(tag, nodes.len()).is_some() {
                            return Err(tk.err(format!("node tag {tag} defined twice")));
                        }
                        nodes.push(p);
                    }
                }
                if nodes.len() != total {
                    return Err(
                        tk.err(format!("the header announces {total} nodes but the blocks hold {}", nodes.len()))
                    );
                }
                tk.expect_end("$EndNodes")?;
                seen_nodes = true;
            }
            "$Elements" => {
                if !seen_nodes {
                    return Err(tk.err("$Elements before $Nodes"));
                }
                let blocks = tk.usize("number of element entity blocks")?;
                tk.usize("number of elements")?;
                tk.usize("minimum element tag")?;
                tk.usize("maximum element tag")?;
                for _ in 0..blocks {
                    let dim = tk.usize("entity dimension")?;
                    tk.usize("entity tag")?;
                    let etype = tk.usize("element type")?;
                    let count = tk.usize("number of elements in the block")?;
                    let nn = match etype {
                        15 => 1, // point
                        1 => 2,  // line
                        8 => 3,  // 3-node line
                        2 => 3,  // triangle
                        _ => {
                            let what = match etype {
                                3 => "4-node quadrangles",
                                9 | 21 | 23 | 25 => "higher-order triangles",
                                10 | 16 => "higher-order quadrangles",
                                4 | 5 | 6 | 7 | 11 | 17 | 18 | 19 => "volume elements",
                                _ => "elements",
                            };
                            return Err(tk.err(format!(
                                "element type {etype} ({what}, dimension {dim}) is not supported: a sheet must be meshed with 3-node triangles (type 2) only"
                            )));
                        }
                    };
                    for _ in 0..count {
                        tk.usize("element tag")?;
                        let mut t = [0usize; 3];
                        for v in t.iter_mut().take(nn) {
                            *v = tk.usize("node tag")?;
                        }
                        if etype == 2 {
                            tri_tags.push((t, tk.line));
                        }
                    }
                }
                tk.expect_end("$EndElements")?;
                seen_elements = true;
            }
            s if s.starts_with("$End") => return Err(tk.err(format!("unexpected {s}"))),
            s if s.starts_with('$') => {
                // Skip an unknown section.
                let end = format!("$End{}", &s[1..]);
                loop {
                    match tk.next_line() {
                        Some(l) if l.split_whitespace().next() == Some(end.as_str()) => break,
                        Some(_) => {}
                        None => return Err(tk.err(format!("section {s} has no {end}"))),
                    }
                }
            }
            s => return Err(tk.err(format!("expected a section such as $MeshFormat, found '{s}'"))),
        }
    }
    if !seen_format {
        return Err(MeshError::File {
            path: path.to_path_buf(),
            msg: "not a Gmsh file: no $MeshFormat section".into(),
        });
    }
    if !seen_elements {
        return Err(MeshError::File { path: path.to_path_buf(), msg: "no $Elements section".into() });
    }
    let mut tris = Vec::with_capacity(tri_tags.len());
    for (t, line) in tri_tags {
        let mut tri = [0usize; 3];
        for k in 0..3 {
            tri[k] = *tag_to_index.get(&t[k]).ok_or_else(|| MeshError::Parse {
                path: path.to_path_buf(),
                line,
                msg: format!("triangle refers to node tag {} which is not in $Nodes", t[k]),
            })?;
        }
        tris.push(tri);
    }
    Ok((nodes, tris))
}

/// Wavefront OBJ: `v x y z [w]` and `f a b c` (other statements ignored).
fn parse_obj(path: &Path, text: &str) -> Result<(Vec<Vec3>, Vec<[usize; 3]>), MeshError> {
    let mut nodes = Vec::new();
    let mut faces: Vec<([i64; 3], usize, i64)> = Vec::new(); // refs, line, vertices so far
    let perr = |line: usize, msg: String| MeshError::Parse { path: path.to_path_buf(), line, msg };
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        let mut it = l.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut p = [0.0; 3];
                for (d, name) in ["x", "y", "z"].iter().enumerate() {
                    let t = it.next().ok_or_else(|| perr(line, format!("vertex has no {name} coordinate")))?;
                    p[d] =
                        t.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                            perr(line, format!("vertex {name} coordinate '{t}' is not a finite number"))
                        })?;
                }
                nodes.push(p);
            }
            Some("f") => {
                let refs: Vec<&str> = it.collect();
                if refs.len() != 3 {
                    return Err(perr(
                        line,
                        format!(
                            "face with {} vertices: only triangles are supported (triangulate before export)",
                            refs.len()
                        ),
                    ));
                }
                let mut f = [0i64; 3];
                for k in 0..3 {
                    let v = refs[k].split('/').next().unwrap_or("");
                    f[k] = v
                        .parse::<i64>()
                        .map_err(|_| perr(line, format!("face vertex reference '{}' is not an integer", refs[k])))?;
                }
                faces.push((f, line, nodes.len() as i64));
            }
            _ => {}
        }
    }
    let n = nodes.len() as i64;
    let mut tris = Vec::with_capacity(faces.len());
    for (f, line, so_far) in faces {
        let mut t = [0usize; 3];
        for k in 0..3 {
            // 1-based; a negative reference counts back from the last vertex read before the face.
            let idx = if f[k] > 0 { f[k] - 1 } else { so_far + f[k] };
            if f[k] == 0 || idx < 0 || idx >= n {
                return Err(perr(line, format!("face vertex {} out of range (there are {n} vertices)", f[k])));
            }
            t[k] = idx as usize;
        }
        tris.push(t);
    }
    Ok((nodes, tris))
}
