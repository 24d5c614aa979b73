//! The one VTK writer: ASCII XML PolyData (`.vtp`) of a triangulated surface with named point and
//! cell arrays, and the ParaView collection (`.pvd`) that strings frames into a time series.
//! Used for simulation frames ([`crate::run::driver`]) and for rest meshes (`lamina mesh`,
//! [`crate::io::mesh_files`]). Floats are written with `{:e}` (shortest round-trip form), so a
//! frame read back gives the positions bit for bit.
//! Format: <https://docs.vtk.org/en/latest/design_documents/VTKFileFormats.html> (XML formats).

use crate::Vec3;
use std::fmt::Write as _;

/// The values of one named data array.
pub enum Values<'a> {
    /// Three components per entry (vectors; `points`).
    Vec3(&'a [Vec3]),
    /// One `Float64` per entry.
    Scalar(&'a [f64]),
    /// One `UInt8` per entry (flags).
    Flag(&'a [u8]),
}

impl Values<'_> {
    fn len(&self) -> usize {
        match self {
            Values::Vec3(a) => a.len(),
            Values::Scalar(a) => a.len(),
            Values::Flag(a) => a.len(),
        }
    }
}

/// A named array of [`PolyData`].
pub struct Array<'a> {
    pub name: &'a str,
    pub values: Values<'a>,
}

impl<'a> Array<'a> {
    pub fn vec3(name: &'a str, v: &'a [Vec3]) -> Self {
        Array { name, values: Values::Vec3(v) }
    }
    pub fn scalar(name: &'a str, v: &'a [f64]) -> Self {
        Array { name, values: Values::Scalar(v) }
    }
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
}

fn write_array(s: &mut String, a: &Array<'_>) {
    match &a.values {
        Values::Vec3(v) => {
            let _ = writeln!(
                s,
                "<DataArray type=\"Float64\" Name=\"{}\" NumberOfComponents=\"3\" format=\"ascii\">",
                a.name
            );
            for p in v.iter() {
                let _ = writeln!(s, "{:e} {:e} {:e}", p[0], p[1], p[2]);
            }
        }
        Values::Scalar(v) => {
            let _ = writeln!(s, "<DataArray type=\"Float64\" Name=\"{}\" format=\"ascii\">", a.name);
            for x in v.iter() {
                let _ = writeln!(s, "{x:e}");
            }
        }
        Values::Flag(v) => {
            let _ = writeln!(s, "<DataArray type=\"UInt8\" Name=\"{}\" format=\"ascii\">", a.name);
            for x in v.iter() {
                let _ = writeln!(s, "{x}");
            }
        }
    }
    s.push_str("</DataArray>\n");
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

impl PolyData<'_> {
    /// Array lengths that do not match the point or triangle count, as a message.
    pub fn check(&self) -> Result<(), String> {
        for (arrays, n, what) in
            [(&self.point_data, self.points.len(), "points"), (&self.cell_data, self.tris.len(), "triangles")]
        {
            for a in arrays.iter() {
                if a.values.len() != n {
                    return Err(format!("VTK array '{}' has {} values for {} {what}", a.name, a.values.len(), n));
                }
            }
        }
        Ok(())
    }

    /// The `.vtp` document.
    pub fn to_xml(&self) -> String {
        let mut s = String::with_capacity(self.points.len() * 40 * (1 + self.point_data.len()) + self.tris.len() * 60);
        s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n<PolyData>\n");
        let _ = writeln!(
            s,
            "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{}\">",
            self.points.len(),
            self.tris.len()
        );
        let _ = writeln!(s, "<PointData{}>", active(&self.point_data));
        for a in &self.point_data {
            write_array(&mut s, a);
        }
        let _ = writeln!(s, "</PointData>\n<CellData{}>", active(&self.cell_data));
        for a in &self.cell_data {
            write_array(&mut s, a);
        }
        s.push_str("</CellData>\n<Points>\n");
        write_array(&mut s, &Array::vec3("points", self.points));
        s.push_str("</Points>\n<Polys>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
        for t in self.tris {
            let _ = writeln!(s, "{} {} {}", t[0], t[1], t[2]);
        }
        s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
        for i in 0..self.tris.len() {
            let _ = writeln!(s, "{}", 3 * (i + 1));
        }
        s.push_str("</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n");
        s
    }
}

/// The ParaView collection (`.pvd`) of frames `(time, relative file name)`.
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
        };
        pd.check().unwrap();
        let s = pd.to_xml();
        assert!(s.contains("NumberOfPoints=\"3\""));
        assert!(s.contains("<PointData Vectors=\"velocity\" Scalars=\"boundary\">"));
        assert!(s.contains("<CellData Scalars=\"area\">"));
        assert!(s.contains("1e-1 2e-1 3e-1"));
        assert_eq!(s.matches("<DataArray").count(), 6);
        let bad = PolyData { points: &pts, tris: &tris, point_data: vec![Array::scalar("x", &a)], cell_data: vec![] };
        assert!(bad.check().is_err());
    }
}
