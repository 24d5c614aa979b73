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
use std::path::PathBuf;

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
    /// The membrane law's Yeoh coefficient is negative or not finite ([`crate::model::material::Membrane::new`]).
    #[error("Yeoh coefficient c = {c} must be finite and >= 0")]
    YeohCoefficient { c: f64 },
    /// Building the mesh would need more memory than is available ([`crate::limits::check_memory`];
    /// the cause is in the message, not a `source`, so that `{:#}` does not print it twice).
    #[error("{shape} mesh: resolution {resolution} is not allowed: {err}")]
    Memory { shape: Shape, resolution: usize, err: crate::limits::MemoryError },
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
    crate::limits::check_memory(
        &format!("building it ({n_nodes} nodes)"),
        n_nodes * MESH_BYTES_PER_NODE as u128,
        crate::limits::available_memory(),
    )
    .map_err(|err| MeshError::Memory { shape, resolution, err })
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
}

/// The element quality of a deformed state `x` of a mesh with triangles `tris`: what makes a
/// mesh-artefact steady state recognisable (issue 25: Newton from rest can land on a state with
/// a node folded into an edge).
///
/// * `min_angle_deg`, `max_angle_deg`: the extreme interior angles of the deformed triangles;
/// * `folded_edges`: interior edges whose two triangles' normals (oriented by the node order,
///   consistent on the meshes) have a negative dot product: a dihedral fold beyond 90 degrees;
/// * `inverted_tris`: triangles whose normal points against the normals of all their
///   neighbours (the test of the membrane's element check): flipped over in place;
/// * `degenerate_tris`: triangles of zero area.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct StateQuality {
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub folded_edges: usize,
    pub inverted_tris: usize,
    pub degenerate_tris: usize,
}

impl StateQuality {
    /// Whether no element is folded, inverted or degenerate.
    pub fn is_clean(&self) -> bool {
        self.folded_edges == 0 && self.inverted_tris == 0 && self.degenerate_tris == 0
    }

    /// One line for people.
    pub fn describe(&self) -> String {
        let mut s =
            format!("elements: min angle {:.1} deg, max angle {:.1} deg", self.min_angle_deg, self.max_angle_deg);
        if self.is_clean() {
            s.push_str(", none folded or inverted");
        } else {
            s.push_str(&format!(
                ", {} folded edge(s), {} inverted and {} degenerate triangle(s): possibly a mesh artefact",
                self.folded_edges, self.inverted_tris, self.degenerate_tris
            ));
        }
        s
    }

    /// The quality of the state `x` (see the type's docs).
    pub fn of(tris: &[[usize; 3]], x: &[Vec3]) -> StateQuality {
        let mut q = StateQuality {
            min_angle_deg: f64::INFINITY,
            max_angle_deg: 0.0,
            folded_edges: 0,
            inverted_tris: 0,
            degenerate_tris: 0,
        };
        let normals: Vec<Vec3> = tris.iter().map(|t| tri_normal(x, *t)).collect();
        for (t, nrm) in tris.iter().zip(&normals) {
            if norm(*nrm) == 0.0 {
                q.degenerate_tris += 1;
                continue;
            }
            for a in tri_angles(x, *t) {
                q.min_angle_deg = q.min_angle_deg.min(a.to_degrees());
                q.max_angle_deg = q.max_angle_deg.max(a.to_degrees());
            }
        }
        // triangle neighbours across edges (sorted edge keys: deterministic)
        let mut by_edge: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
        for (ti, t) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                by_edge.entry((a.min(b), a.max(b))).or_default().push(ti);
            }
        }
        let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); tris.len()];
        for ts in by_edge.values() {
            if let [a, b] = ts[..] {
                nbr[a].push(b);
                nbr[b].push(a);
                if dot(normals[a], normals[b]) < 0.0 {
                    q.folded_edges += 1;
                }
            }
        }
        for (ti, ns) in nbr.iter().enumerate() {
            if !ns.is_empty() && ns.iter().all(|&u| dot(normals[ti], normals[u]) < 0.0) {
                q.inverted_tris += 1;
            }
        }
        if q.min_angle_deg == f64::INFINITY {
            q.min_angle_deg = 0.0;
        }
        q
    }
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
