//! Mesh files: reading Gmsh `.msh` (4.1 ASCII) and Wavefront `.obj` sheets, writing `.obj`,
//! `.msh` and `.vtp` (through the one VTK writer, [`crate::io::vtk`]). What is accepted and the
//! clean-up applied on reading are documented with the mesh ([`crate::model::mesh`]).

use crate::io::vtk::{Array, PolyData};
use crate::model::mesh::{tri_angles, tri_normal, Mesh, MeshError};
use crate::vec3::norm;
use crate::Vec3;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

impl Mesh {
    /// Read a triangulated sheet from a Gmsh `.msh` (4.1 ASCII) or `.obj` file, chosen by the
    /// extension (see [`crate::model::mesh`] for what is accepted and the clean-up applied).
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

    /// Write VTK XML PolyData (zlib-compressed binary, [`crate::io::vtk`]) of the rest mesh, with per-triangle `area` and
    /// `min_angle_deg` and per-node `boundary` (1 on the free edge).
    pub fn write_vtp(&self, path: &Path) -> Result<(), MeshError> {
        let mut boundary = vec![0u8; self.nodes.len()];
        for i in self.boundary_nodes() {
            boundary[i] = 1;
        }
        let area: Vec<f64> = self.tris.iter().map(|t| 0.5 * norm(tri_normal(&self.nodes, *t))).collect();
        let min_angle: Vec<f64> = self
            .tris
            .iter()
            .map(|t| {
                let a = tri_angles(&self.nodes, *t);
                a[0].min(a[1]).min(a[2]).to_degrees()
            })
            .collect();
        let pd = PolyData {
            points: &self.nodes,
            tris: &self.tris,
            point_data: vec![Array::flag("boundary", &boundary)],
            cell_data: vec![Array::scalar("area", &area), Array::scalar("min_angle_deg", &min_angle)],
            field_data: vec![],
        };
        write_file(path, &pd.to_bytes(crate::io::vtk::VtkFormat::Zlib))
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
