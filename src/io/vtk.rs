//! The one VTK writer: XML PolyData (`.vtp`) of a triangulated surface with named point and cell
//! arrays, and the ParaView collection (`.pvd`) that strings frames into a series.
//! Used for simulation frames ([`crate::run::driver`]), for the frames of `lamina steady` and of
//! continuation branches ([`crate::run::steady::Folder::frame`]) and for rest meshes (`lamina mesh`,
//! [`crate::io::mesh_files`]). Format: <https://docs.vtk.org/en/latest/design_documents/VTKFileFormats.html>
//! (XML formats); the compressed layout below is VTK's `vtkXMLWriter` / `vtkZLibDataCompressor`.
//!
//! # Two encodings ([`VtkFormat`], scene key `output.vtk_format`)
//! * `zlib` (the default): `<VTKFile ... version="1.0" header_type="UInt64"
//!   compressor="vtkZLibDataCompressor">`; every `DataArray` is `format="appended"` with an
//!   `offset` into one `<AppendedData encoding="raw">` section, which starts with `_`; offsets
//!   count bytes from the byte after the `_`. Each array there is
//!   - a header of `UInt64` little-endian words: `[nblocks, block_size, last_block_size,
//!     compressed_size_1, ..., compressed_size_nblocks]`, where the array's raw bytes (its values in
//!     little-endian order, components interleaved) are cut into `nblocks` blocks of
//!     `block_size` = [`BLOCK_SIZE`] bytes, the last one `last_block_size` bytes long, or 0 when
//!     the last block is full (VTK's convention: `last_block_size = total % block_size`);
//!     an empty array is `[0, block_size, 0]`;
//!   - then the blocks, each compressed on its own as a zlib stream (RFC 1950: a 2-byte header, the
//!     deflate data, an Adler-32 checksum), back to back.
//!
//!   ParaView / VTK read this since VTK 6 (`version="1.0"` and `header_type="UInt64"`; older
//!   files used `UInt32` header words with `version="0.1"`).
//!   Floats are stored as they are in memory (`Float64`), so a frame read back gives the positions
//!   bit for bit.
//! * `ascii`: the same document with every `DataArray` `format="ascii"`, floats in `{:e}` (the
//!   shortest round-trip form, also bit for bit), for reading with a text editor or `grep`.
//!
//! Field data (`<FieldData>`: a frame's `TimeValue`, a continuation point's parameter, the
//! eigenvalues of `lamina steady --modes`) is one `Float64` array per value, each with
//! `NumberOfTuples="1"`: VTK's XML reader (`vtkXMLDataReader`, so ParaView) reads a field array
//! without that attribute as empty (found by `validation/vtk-read/check_modes.py`).
//!
//! Frame sizes and write times of the two (`lamina bench vtk`) are in the README ("ParaView output").

use crate::Vec3;
use std::fmt::Write as _;
use std::io::Write as _;

/// Uncompressed bytes per compressed block (VTK's default block size).
pub const BLOCK_SIZE: usize = 32768;

/// How a `.vtp` stores its arrays (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VtkFormat {
    /// Appended raw binary, zlib-compressed blocks (the default).
    #[default]
    Zlib,
    /// Text.
    Ascii,
}

impl std::fmt::Display for VtkFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            VtkFormat::Zlib => "zlib",
            VtkFormat::Ascii => "ascii",
        })
    }
}

/// The values of one named data array.
pub enum Values<'a> {
    /// Three components per entry (vectors; `points`).
    Vec3(&'a [Vec3]),
    /// One `Float64` per entry.
    Scalar(&'a [f64]),
    /// One `UInt8` per entry (flags).
    Flag(&'a [u8]),
    /// One `Int64` per entry (connectivity and offsets).
    Int(&'a [i64]),
}

impl Values<'_> {
    fn len(&self) -> usize {
        match self {
            Values::Vec3(a) => a.len(),
            Values::Scalar(a) => a.len(),
            Values::Flag(a) => a.len(),
            Values::Int(a) => a.len(),
        }
    }

    /// VTK type name and number of components.
    fn kind(&self) -> (&'static str, usize) {
        match self {
            Values::Vec3(_) => ("Float64", 3),
            Values::Scalar(_) => ("Float64", 1),
            Values::Flag(_) => ("UInt8", 1),
            Values::Int(_) => ("Int64", 1),
        }
    }

    /// The values as little-endian bytes, components interleaved.
    fn le_bytes(&self) -> Vec<u8> {
        match self {
            Values::Vec3(a) => a.iter().flat_map(|p| p.iter().flat_map(|c| c.to_le_bytes())).collect(),
            Values::Scalar(a) => a.iter().flat_map(|c| c.to_le_bytes()).collect(),
            Values::Flag(a) => a.to_vec(),
            Values::Int(a) => a.iter().flat_map(|c| c.to_le_bytes()).collect(),
        }
    }

    fn write_ascii(&self, s: &mut String) {
        match self {
            Values::Vec3(v) => v.iter().for_each(|p| {
                let _ = writeln!(s, "{:e} {:e} {:e}", p[0], p[1], p[2]);
            }),
            Values::Scalar(v) => v.iter().for_each(|x| {
                let _ = writeln!(s, "{x:e}");
            }),
            Values::Flag(v) => v.iter().for_each(|x| {
                let _ = writeln!(s, "{x}");
            }),
            Values::Int(v) => v.iter().for_each(|x| {
                let _ = writeln!(s, "{x}");
            }),
        }
    }
}

/// A named array of [`PolyData`].
pub struct Array<'a> {
    pub name: &'a str,
    pub values: Values<'a>,
}

impl<'a> Array<'a> {
    /// A vector array (three `Float64` components).
    pub fn vec3(name: &'a str, v: &'a [Vec3]) -> Self {
        Array { name, values: Values::Vec3(v) }
    }
    /// A scalar `Float64` array.
    pub fn scalar(name: &'a str, v: &'a [f64]) -> Self {
        Array { name, values: Values::Scalar(v) }
    }
    /// A `UInt8` flag array.
    pub fn flag(name: &'a str, v: &'a [u8]) -> Self {
        Array { name, values: Values::Flag(v) }
    }
}

/// A triangulated surface with per-point and per-triangle arrays. The first point array that
/// holds vectors is marked as the active `Vectors`, the first scalar one as active `Scalars`.
pub struct PolyData<'a> {
    pub points: &'a [Vec3],
    pub tris: &'a [[usize; 3]],
    pub point_data: Vec<Array<'a>>,
    pub cell_data: Vec<Array<'a>>,
    /// Values of the whole dataset (`<FieldData>`, one `Float64` each): a frame's `TimeValue`
    /// (which ParaView shows as the time), a continuation point's parameter and `l`.
    pub field_data: Vec<(&'a str, f64)>,
}

/// The `Vectors=".." Scalars=".."` attributes naming a data block's active arrays.
fn active(arrays: &[Array<'_>]) -> String {
    let mut attrs = String::new();
    if let Some(a) = arrays.iter().find(|a| matches!(a.values, Values::Vec3(_))) {
        let _ = write!(attrs, " Vectors=\"{}\"", a.name);
    }
    if let Some(a) = arrays.iter().find(|a| !matches!(a.values, Values::Vec3(_))) {
        let _ = write!(attrs, " Scalars=\"{}\"", a.name);
    }
    attrs
}

/// Compress `raw` as one appended array of the `zlib` encoding: the `UInt64` block header, then
/// the zlib streams (see the module docs), at zlib's default level 6 (level 1 was 10% larger
/// and 2.3x faster on a frame's arrays, level 9 no smaller and 11x slower: Python's zlib, same
/// data).
pub fn zlib_blocks(raw: &[u8]) -> Vec<u8> {
    use rayon::prelude::*;
    // blocks are compressed independently (in parallel; the output is the same for any thread count)
    let blocks: Vec<Vec<u8>> = raw
        .par_chunks(BLOCK_SIZE)
        .map(|b| {
            let mut e =
                flate2::write::ZlibEncoder::new(Vec::with_capacity(b.len() / 2), flate2::Compression::default());
            // writing into a Vec cannot fail
            let _ = e.write_all(b);
            e.finish().unwrap_or_default()
        })
        .collect();
    let mut out = Vec::with_capacity(8 * (3 + blocks.len()) + blocks.iter().map(Vec::len).sum::<usize>());
    for w in [blocks.len(), BLOCK_SIZE, raw.len() % BLOCK_SIZE] {
        out.extend_from_slice(&(w as u64).to_le_bytes());
    }
    for b in &blocks {
        out.extend_from_slice(&(b.len() as u64).to_le_bytes());
    }
    for b in &blocks {
        out.extend_from_slice(b);
    }
    out
}

/// A [`PolyData`] array whose length is not its point or triangle count.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("VTK array '{name}' has {values} values for {n} {what}")]
pub struct ArrayLengthError {
    /// The array.
    pub name: String,
    /// Its length.
    pub values: usize,
    /// The count it should have, and of what (`points`, `triangles`).
    pub n: usize,
    pub what: &'static str,
}

impl PolyData<'_> {
    /// Array lengths that do not match the point or triangle count.
    pub fn check(&self) -> Result<(), ArrayLengthError> {
        for (arrays, n, what) in
            [(&self.point_data, self.points.len(), "points"), (&self.cell_data, self.tris.len(), "triangles")]
        {
            for a in arrays.iter() {
                if a.values.len() != n {
                    return Err(ArrayLengthError { name: a.name.to_string(), values: a.values.len(), n, what });
                }
            }
        }
        Ok(())
    }

    /// The `.vtp` file in the given encoding.
    pub fn to_bytes(&self, format: VtkFormat) -> Vec<u8> {
        let conn: Vec<i64> = self.tris.iter().flat_map(|t| t.iter().map(|&i| i as i64)).collect();
        let offs: Vec<i64> = (1..=self.tris.len() as i64).map(|i| 3 * i).collect();
        let points = [Array::vec3("points", self.points)];
        let polys = [
            Array { name: "connectivity", values: Values::Int(&conn) },
            Array { name: "offsets", values: Values::Int(&offs) },
        ];
        let zlib = format == VtkFormat::Zlib;
        let mut s = String::with_capacity(if zlib {
            4096
        } else {
            self.points.len() * 40 * (1 + self.point_data.len()) + self.tris.len() * 60
        });
        let mut appended: Vec<u8> = Vec::new();
        // `tuples`: write `NumberOfTuples`, which VTK's reader needs for field data (without
        // it `vtkXMLPolyDataReader` reads a field array as empty)
        let mut array = |s: &mut String, a: &Array<'_>, tuples: bool| {
            let (ty, nc) = a.values.kind();
            let mut comps = if nc > 1 { format!(" NumberOfComponents=\"{nc}\"") } else { String::new() };
            if tuples {
                let _ = write!(comps, " NumberOfTuples=\"{}\"", a.values.len());
            }
            if zlib {
                let _ = writeln!(
                    s,
                    "<DataArray type=\"{ty}\" Name=\"{}\"{comps} format=\"appended\" offset=\"{}\"/>",
                    a.name,
                    appended.len()
                );
                appended.extend_from_slice(&zlib_blocks(&a.values.le_bytes()));
            } else {
                let _ = writeln!(s, "<DataArray type=\"{ty}\" Name=\"{}\"{comps} format=\"ascii\">", a.name);
                a.values.write_ascii(s);
                s.push_str("</DataArray>\n");
            }
        };
        s.push_str("<?xml version=\"1.0\"?>\n");
        let _ = writeln!(s, "<!-- written by {} -->", crate::provenance::header_line());
        if zlib {
            s.push_str(
                "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" \
                 header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n<PolyData>\n",
            );
        } else {
            s.push_str("<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n");
        }
        let field: Vec<f64> = self.field_data.iter().map(|(_, v)| *v).collect();
        if !field.is_empty() {
            s.push_str("<FieldData>\n");
            for (k, (name, _)) in self.field_data.iter().enumerate() {
                array(&mut s, &Array::scalar(name, &field[k..k + 1]), true);
            }
            s.push_str("</FieldData>\n");
        }
        let _ = writeln!(
            s,
            "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">",
            self.points.len(),
            self.tris.len()
        );
        let _ = writeln!(s, "<PointData{}>", active(&self.point_data));
        self.point_data.iter().for_each(|a| array(&mut s, a, false));
        let _ = writeln!(s, "</PointData>\n<CellData{}>", active(&self.cell_data));
        self.cell_data.iter().for_each(|a| array(&mut s, a, false));
        s.push_str("</CellData>\n<Points>\n");
        array(&mut s, &points[0], false);
        s.push_str("</Points>\n<Polys>\n");
        polys.iter().for_each(|a| array(&mut s, a, false));
        s.push_str("</Polys>\n</Piece>\n</PolyData>\n");
        let mut out = s.into_bytes();
        if zlib {
            out.extend_from_slice(b"<AppendedData encoding=\"raw\">\n_");
            out.extend_from_slice(&appended);
            out.extend_from_slice(b"\n</AppendedData>\n");
        }
        out.extend_from_slice(b"</VTKFile>\n");
        out
    }

    /// The `.vtp` document in the `ascii` encoding.
    pub fn to_xml(&self) -> String {
        String::from_utf8(self.to_bytes(VtkFormat::Ascii)).unwrap_or_default()
    }
}

/// The ParaView collection (`.pvd`) of frames `(time, relative file name)`. ParaView plays the
/// frames in the order of `timestep`; for a continuation branch it is the point's index.
pub fn pvd_xml(frames: &[(f64, String)]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n",
    );
    for (t, f) in frames {
        let _ = writeln!(s, "<DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{f}\"/>");
    }
    s.push_str("</Collection>\n</VTKFile>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polydata_has_its_arrays_and_counts() {
        let pts = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let tris = [[0, 1, 2]];
        let v = [[0.1, 0.2, 0.3]; 3];
        let a = [0.5];
        let pd = PolyData {
            points: &pts,
            tris: &tris,
            point_data: vec![Array::vec3("velocity", &v), Array::flag("boundary", &[1, 1, 1])],
            cell_data: vec![Array::scalar("area", &a)],
            field_data: vec![("TimeValue", 0.5)],
        };
        pd.check().unwrap();
        let s = pd.to_xml();
        assert!(s.contains("NumberOfPoints=\"3\""));
        assert!(s.contains("<PointData Vectors=\"velocity\" Scalars=\"boundary\">"));
        assert!(s.contains("<CellData Scalars=\"area\">"));
        assert!(s.contains("1e-1 2e-1 3e-1"));
        assert_eq!(s.matches("<DataArray").count(), 7);
        assert!(s.contains(
            "<FieldData>\n<DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">\n5e-1\n"
        ));
        let z = pd.to_bytes(VtkFormat::Zlib);
        let zs = String::from_utf8_lossy(&z);
        assert_eq!(zs.matches("format=\"appended\"").count(), 7);
        assert!(zs.contains("compressor=\"vtkZLibDataCompressor\""));
        let bad = PolyData {
            points: &pts,
            tris: &tris,
            point_data: vec![Array::scalar("x", &a)],
            cell_data: vec![],
            field_data: vec![],
        };
        assert!(bad.check().is_err());
    }

    #[test]
    fn zlib_block_header_follows_vtk() {
        // 2.5 blocks: 3 blocks, the last 16384 bytes; a whole number of blocks: last size 0
        let raw: Vec<u8> = (0..BLOCK_SIZE * 5 / 2).map(|i| (i % 251) as u8).collect();
        let z = zlib_blocks(&raw);
        let w = |k: usize| u64::from_le_bytes(z[8 * k..8 * k + 8].try_into().unwrap());
        assert_eq!((w(0), w(1), w(2)), (3, BLOCK_SIZE as u64, (BLOCK_SIZE / 2) as u64));
        let total: u64 = (3..6).map(w).sum();
        assert_eq!(z.len() as u64, 48 + total);
        let mut back = Vec::new();
        let mut at = 48;
        for k in 3..6 {
            let n = w(k) as usize;
            let mut d = flate2::read::ZlibDecoder::new(&z[at..at + n]);
            std::io::Read::read_to_end(&mut d, &mut back).unwrap();
            at += n;
        }
        assert_eq!(back, raw);
        let full = zlib_blocks(&raw[..2 * BLOCK_SIZE]);
        assert_eq!(u64::from_le_bytes(full[16..24].try_into().unwrap()), 0);
        assert_eq!(zlib_blocks(&[]).len(), 24);
    }
}
