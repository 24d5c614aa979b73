//! Carrying fields between two meshes of one flat rest shape: the linear interpolation from one
//! rest mesh to the nodes of another laid in their common plane ([`plane_transfer`]), and with
//! it a deformed state carried over ([`transfer_state`]: mesh sequencing, `init.from` a run on
//! another resolution). The coarse level of the preconditioner
//! (`crate::solve::precond::coarse`) takes its prolongation from the same interpolation.
//!
//! Validity: rest meshes that are flat and lie in one plane (the generated disc, square and
//! rectangle; any planar sheet). Interpolation is exact for affine fields; a fine node outside
//! every triangle of the other mesh (on a disc's curved rim) takes the nearest triangle's
//! weights, extrapolated.

use crate::model::mesh::Mesh;
use crate::Vec3;

/// Why two rest meshes do not transfer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransferError {
    /// No triangle of the rest mesh has a positive area (no plane).
    #[error("the rest mesh has no triangle of positive area")]
    NoArea,
    /// A node lies off the plane of the first mesh.
    #[error("the {which} rest mesh is not flat (node {node} is {off:.3e} off the plane)")]
    NotFlat {
        /// `"fine"` (the mesh interpolated to) or `"coarse"` (the one interpolated from).
        which: &'static str,
        node: usize,
        /// Its distance from the plane.
        off: f64,
    },
    /// A node of the fine mesh meets no triangle of positive area.
    #[error("fine node {node}: no coarse triangle of positive area")]
    NoTriangle { node: usize },
    /// A node of the fine mesh lies far outside the other mesh.
    #[error("fine node {node} lies far outside the coarse mesh (weight {weight:.3}): not the same outline")]
    Outside {
        node: usize,
        /// Its smallest barycentric weight in the nearest triangle (below -0.5).
        weight: f64,
    },
    /// A state whose length is not the mesh's node count.
    #[error("{got} positions for a mesh of {nodes} nodes")]
    Length { got: usize, nodes: usize },
}

/// The linear interpolation from a coarse rest mesh to the nodes of a fine one
/// ([`plane_transfer`]): fine node `i` = `sum_k w[i][k]` coarse node `idx[i][k]`.
#[derive(Clone, Debug)]
pub struct PlaneTransfer {
    /// The fine rest nodes as 2-D points in the common plane.
    pub fine: Vec<[f64; 2]>,
    /// The three coarse nodes of each fine node's triangle.
    pub idx: Vec<[usize; 3]>,
    /// Their barycentric weights (summing to one).
    pub w: Vec<[f64; 3]>,
}

pub(crate) fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot3(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn extent(x: &[Vec3]) -> f64 {
    let mut m = 0.0f64;
    for p in x {
        for v in p {
            m = m.max(v.abs());
        }
    }
    m
}

/// The signed area of the 2-D triangle `(a, b, c)` (positive counter-clockwise).
pub fn tri_area2(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
}

/// The plane of a flat mesh: a point and two orthonormal in-plane axes (from its largest
/// triangle's normal).
fn plane_of(m: &Mesh) -> Result<(Vec3, Vec3, Vec3), TransferError> {
    let mut best = (0.0, [0.0; 3]);
    for t in &m.tris {
        let (a, b, c) = (m.nodes[t[0]], m.nodes[t[1]], m.nodes[t[2]]);
        let (u, v) = (sub(b, a), sub(c, a));
        let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
        let s = dot3(n, n);
        if s > best.0 {
            best = (s, n);
        }
    }
    if best.0 == 0.0 {
        return Err(TransferError::NoArea);
    }
    let s = best.0.sqrt();
    let n = [best.1[0] / s, best.1[1] / s, best.1[2] / s];
    // e1: the axis least aligned with n, made orthogonal
    let k = (0..3).min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs())).unwrap_or(0);
    let mut e1 = [0.0; 3];
    e1[k] = 1.0;
    let d = dot3(e1, n);
    let e1 = sub(e1, [d * n[0], d * n[1], d * n[2]]);
    let s1 = dot3(e1, e1).sqrt();
    let e1 = [e1[0] / s1, e1[1] / s1, e1[2] / s1];
    let e2 = [n[1] * e1[2] - n[2] * e1[1], n[2] * e1[0] - n[0] * e1[2], n[0] * e1[1] - n[1] * e1[0]];
    Ok((m.nodes[0], e1, e2))
}

/// Barycentric weights of `p` in triangle `(a, b, c)`.
fn bary(p: [f64; 2], a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<[f64; 3]> {
    let d = tri_area2(a, b, c);
    if d == 0.0 {
        return None;
    }
    let l1 = tri_area2(p, b, c) / d;
    let l2 = tri_area2(a, p, c) / d;
    Some([l1, l2, 1.0 - l1 - l2])
}

/// Fine rest nodes in the plane of two flat rest meshes, and the linear interpolation from the
/// coarse one (fine node `i` = `sum_k w[i][k]` coarse node `idx[i][k]`; a fine node outside
/// every coarse triangle takes the nearest one's weights, extrapolated). Errors when a rest mesh
/// is not flat, the two do not lie in one plane, or a fine node lies far outside the coarse
/// outline.
pub fn plane_transfer(fine: &Mesh, coarse: &Mesh) -> Result<PlaneTransfer, TransferError> {
    let (origin, e1, e2) = plane_of(fine)?;
    let tol = 1e-9 * (1.0 + extent(&fine.nodes));
    let normal = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    for (name, m) in [("fine", fine), ("coarse", coarse)] {
        for (i, p) in m.nodes.iter().enumerate() {
            let d = sub(*p, origin);
            let off = dot3(d, normal);
            if off.abs() > tol {
                return Err(TransferError::NotFlat { which: name, node: i, off });
            }
        }
    }
    let to2 = |p: Vec3| {
        let d = sub(p, origin);
        [dot3(d, e1), dot3(d, e2)]
    };
    let fine2: Vec<[f64; 2]> = fine.nodes.iter().map(|p| to2(*p)).collect();
    let coarse2: Vec<[f64; 2]> = coarse.nodes.iter().map(|p| to2(*p)).collect();
    let (idx, w) = locate(&fine2, &coarse2, &coarse.tris)?;
    Ok(PlaneTransfer { fine: fine2, idx, w })
}

/// A deformed state of one mesh carried to another mesh of the same flat rest shape (mesh
/// sequencing: `init.from` a run on a coarser or finer mesh): each node of `to` takes the
/// linear interpolation of `x_from` in the rest triangle of `from` that holds its rest position
/// (the prolongation of the coarse preconditioner, `crate::solve::precond::coarse`; a node outside every triangle of `from`, on a curved
/// rim, takes the nearest triangle's weights, extrapolated). Exact for any affine deformation;
/// for a smooth one the error is `O(h_from^2)` in positions and `O(h_from)` in strains, so the
/// state is a starting point for a solve on `to`, not a converged state there. Errors when a rest
/// mesh is not flat or the two do not lie in one plane.
pub fn transfer_state(from: &Mesh, x_from: &[Vec3], to: &Mesh) -> Result<Vec<Vec3>, TransferError> {
    if x_from.len() != from.nodes.len() {
        return Err(TransferError::Length { got: x_from.len(), nodes: from.nodes.len() });
    }
    let PlaneTransfer { idx, w, .. } = plane_transfer(to, from)?;
    Ok(idx
        .iter()
        .zip(&w)
        .map(|(k, wk)| {
            let mut p = [0.0; 3];
            for a in 0..3 {
                for q in 0..3 {
                    p[q] += wk[a] * x_from[k[a]][q];
                }
            }
            p
        })
        .collect())
}

/// For each fine point, the coarse triangle holding it and the weights; a point outside all
/// triangles takes the one where its smallest weight is largest (nearest, extrapolated). A
/// bucket grid over the coarse triangles' bounding boxes keeps it near-linear.
#[allow(clippy::type_complexity)]
fn locate(
    fine: &[[f64; 2]],
    coarse: &[[f64; 2]],
    tris: &[[usize; 3]],
) -> Result<(Vec<[usize; 3]>, Vec<[f64; 3]>), TransferError> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in coarse.iter().chain(fine) {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let nb = ((tris.len() as f64).sqrt().ceil() as usize).max(1);
    let size = [(hi[0] - lo[0]).max(1e-300) / nb as f64, (hi[1] - lo[1]).max(1e-300) / nb as f64];
    let cell = |p: [f64; 2], k: usize| (((p[k] - lo[k]) / size[k]).floor().max(0.0) as usize).min(nb - 1);
    let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); nb * nb];
    for (t, tri) in tris.iter().enumerate() {
        let (mut a, mut b) = ([nb; 2], [0usize; 2]);
        for &v in tri {
            for k in 0..2 {
                let c = cell(coarse[v], k);
                a[k] = a[k].min(c);
                b[k] = b[k].max(c);
            }
        }
        for i in a[0]..=b[0] {
            for j in a[1]..=b[1] {
                buckets[i + nb * j].push(t);
            }
        }
    }
    let weights = |p: [f64; 2], t: usize| {
        let tri = tris[t];
        bary(p, coarse[tri[0]], coarse[tri[1]], coarse[tri[2]])
    };
    let mut idx = Vec::with_capacity(fine.len());
    let mut wts = Vec::with_capacity(fine.len());
    for (i, &p) in fine.iter().enumerate() {
        let mut best: Option<(f64, usize, [f64; 3])> = None;
        let consider = |t: usize, best: &mut Option<(f64, usize, [f64; 3])>| {
            if let Some(w) = weights(p, t) {
                let m = w[0].min(w[1]).min(w[2]);
                if best.is_none_or(|b| m > b.0) {
                    *best = Some((m, t, w));
                }
            }
        };
        for &t in &buckets[cell(p, 0) + nb * cell(p, 1)] {
            consider(t, &mut best);
        }
        if best.is_none_or(|b| b.0 < -1e-12) {
            for t in 0..tris.len() {
                consider(t, &mut best);
            }
        }
        let (m, t, w) = best.ok_or(TransferError::NoTriangle { node: i })?;
        if m < -0.5 {
            return Err(TransferError::Outside { node: i, weight: m });
        }
        idx.push(tris[t]);
        wts.push(w);
    }
    Ok((idx, wts))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A state carried between meshes is exact for an affine deformation at every interior node
    /// (and on the rim, where the disc's rim nodes are extrapolated, still affine-exact), both
    /// ways (coarse to fine and fine to coarse); meshes off one plane are refused.
    #[test]
    fn transfer_state_is_exact_for_affine_deformations() {
        let affine =
            |p: &Vec3| [1.7 * p[0] + 0.2 * p[1] + 0.1, -0.3 * p[0] + 0.6 * p[1], 0.4 * p[0] - 0.25 * p[1] + 0.05];
        for (a, b) in [(5, 13), (13, 5), (8, 8)] {
            let (from, to) = (Mesh::disc(a).unwrap(), Mesh::disc(b).unwrap());
            let x: Vec<Vec3> = from.nodes.iter().map(affine).collect();
            let y = transfer_state(&from, &x, &to).unwrap();
            assert_eq!(y.len(), to.nodes.len());
            for (i, (q, p)) in y.iter().zip(&to.nodes).enumerate() {
                let e = affine(p);
                for k in 0..3 {
                    assert!((q[k] - e[k]).abs() < 1e-12, "{a}->{b} node {i}: {q:?} vs {e:?}");
                }
            }
        }
        // a non-affine deformation is interpolated, not reproduced: the error is small, not zero
        let (from, to) = (Mesh::disc(6).unwrap(), Mesh::disc(12).unwrap());
        let bend = |p: &Vec3| [p[0], p[1], 0.3 * p[0] * p[0]];
        let x: Vec<Vec3> = from.nodes.iter().map(bend).collect();
        let y = transfer_state(&from, &x, &to).unwrap();
        let err = y.iter().zip(&to.nodes).map(|(q, p)| (q[2] - bend(p)[2]).abs()).fold(0.0f64, f64::max);
        assert!(err > 1e-4 && err < 0.3 * (1.0f64 / 6.0).powi(2), "{err}");
        // wrong length, and a tilted rest mesh
        assert!(transfer_state(&from, &x[1..], &to).is_err());
        let mut tilted = to.clone();
        for p in tilted.nodes.iter_mut() {
            p[2] = 0.5 * p[0];
        }
        assert!(transfer_state(&from, &x, &tilted).is_err());
    }
}
