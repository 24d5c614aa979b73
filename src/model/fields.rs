//! Per-node surface fields written into every frame (point data of the `.vtp`; see
//! [`crate::io::folder::write_frame`]): what a user colours a sheet by. All are computed from the
//! current positions `x` alone, on the mesh's triangles and hinges, in the model's units
//! (lengths in the sheet's radius `a`, stresses in the shear modulus `G`).
//!
//! * `normal`: the area-weighted vertex normal, `n_i = N_i / |N_i|` with `N_i = sum over the
//!   triangles t at i of (x_b - x_a) x (x_c - x_a)` (twice the vector area, the mesh's
//!   orientation; Max 1999, "Weights for computing vertex normals from facet normals", the
//!   area weighting). `+z` on the flat rest mesh.
//! * `mean_curvature`: `H = (k1 + k2)/2`, the edge-based discrete mean curvature (Meyer, Desbrun,
//!   Schroeder & Barr 2003, "Discrete differential-geometry operators", Sec. 3.5 / Polthier 2005):
//!   the integral of `H` over a polyhedral surface is `(1/2) sum over edges of |e| theta_e`,
//!   `theta_e` the signed dihedral (turning) angle between the normals of the edge's two
//!   triangles. Each interior edge gives half of its `|e| theta_e / 2` to each end node, divided
//!   by the node's barycentric area `A_i` (a third of its triangles' areas):
//!   `H_i = (1 / (4 A_i)) sum over interior edges e at i of |e| theta_e`.
//!   Sign: `theta_e > 0` where the sheet bends towards its normal (the wing node of one triangle
//!   lies on the normal side of the other: `(x_w2 - x_a) . n1 > 0`), so `H > 0` where the centre
//!   of curvature lies on the `normal` side. On a cylinder of radius `R` meshed by rectangles
//!   of angle `dphi` cut into triangles it gives `dphi / (4 R sin(dphi/2)) = (1/(2R))(1 +
//!   dphi^2/24 + ...)` (tested); on irregular meshes it converges at first order in `h` at best. Edges on
//!   the free boundary have no dihedral angle, so boundary nodes see only their interior edges
//!   (the curvature there is underestimated). 0 on a flat sheet.
//! * `bending_energy_density`: energy per current area, `w_i = (1 / A_i) sum over hinges h on
//!   an edge at i of E_h / 2`, `E_h = k_b (1 - cos theta_h)` the dihedral energy of
//!   [`crate::model::bending`] (`k_b` in units of `G a^2`, so `w` is in units of `G`):
//!   `sum_i w_i A_i` is the bending energy (a hinge's energy is split between its edge's two
//!   nodes). For small angles `E_h ~ k_b theta^2 / 2`.
//! * `tension1 >= tension2`: the principal Cauchy tensions (force per current length, units of
//!   `G`; divide by `Ca` for the flow's units `mu epsdot a`) of the membrane law,
//!   `T1 = 2 W'(I1) / (l1 l2) (l1^2 - 1/(l1 l2)^2)` and the same with `l1, l2` swapped
//!   ([`crate::model::material::tension`]; Charrier, Shrivastava & Wu 1989 for the
//!   incompressible sheet), per triangle from its principal stretches (cell data), and at the
//!   nodes the average over the node's triangles weighted by their current areas (point data:
//!   a smoothing; the principal directions of the triangles differ).
//!
//! Non-finite positions give NaN fields, never a panic; a node with no area (a collapsed
//! neighbourhood) gets NaN curvature and energy density.

use crate::model::material::{tension, Law};
use crate::vec3::{cross, dot, sub};
use crate::Vec3;

/// The per-node (and per-triangle tension) fields of one state (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct SurfaceFields {
    pub normal: Vec<Vec3>,
    pub mean_curvature: Vec<f64>,
    pub bending_energy_density: Vec<f64>,
    /// Per node (area-weighted average of the triangles').
    pub tension1: Vec<f64>,
    pub tension2: Vec<f64>,
    /// Per triangle.
    pub tri_tension1: Vec<f64>,
    pub tri_tension2: Vec<f64>,
}

fn norm(v: Vec3) -> f64 {
    dot(v, v).sqrt()
}

/// The fields at positions `x` of a mesh with triangles `tris`, hinges `hinges` (`[w1, a, b,
/// w2]`, [`crate::model::mesh::Mesh::hinges`]), bending constant `k_b`, law `law` and principal
/// stretches `stretch` per triangle ([`crate::model::material::Membrane::stretches`]).
pub fn surface_fields(
    x: &[Vec3],
    tris: &[[usize; 3]],
    hinges: &[[usize; 4]],
    k_b: f64,
    law: Law,
    stretch: &[[f64; 2]],
) -> SurfaceFields {
    let n = x.len();
    let mut nsum = vec![[0.0; 3]; n];
    let mut area = vec![0.0; n];
    let mut t_w = vec![0.0; n];
    let mut t1s = vec![0.0; n];
    let mut t2s = vec![0.0; n];
    let mut tri_t1 = Vec::with_capacity(tris.len());
    let mut tri_t2 = Vec::with_capacity(tris.len());
    for (ti, t) in tris.iter().enumerate() {
        let nv = cross(sub(x[t[1]], x[t[0]]), sub(x[t[2]], x[t[0]]));
        let a = 0.5 * norm(nv);
        let [l1, l2] = stretch.get(ti).copied().unwrap_or([f64::NAN; 2]);
        let (t1, t2) = (tension(law, l1, l2), tension(law, l2, l1));
        tri_t1.push(t1);
        tri_t2.push(t2);
        for &v in t {
            for k in 0..3 {
                nsum[v][k] += nv[k];
            }
            area[v] += a / 3.0;
            t_w[v] += a;
            t1s[v] += a * t1;
            t2s[v] += a * t2;
        }
    }
    let normal: Vec<Vec3> = nsum
        .iter()
        .map(|v| {
            let l = norm(*v);
            if l > 0.0 {
                [v[0] / l, v[1] / l, v[2] / l]
            } else {
                [f64::NAN; 3]
            }
        })
        .collect();
    let mut hsum = vec![0.0; n];
    let mut esum = vec![0.0; n];
    for h in hinges {
        let [w1, a, b, w2] = *h;
        let n1 = cross(sub(x[a], x[w1]), sub(x[b], x[w1]));
        let n2 = cross(sub(x[b], x[w2]), sub(x[a], x[w2]));
        let (l1, l2) = (norm(n1), norm(n2));
        if !(l1 > 0.0 && l2 > 0.0) {
            continue;
        }
        let (u1, u2) = ([n1[0] / l1, n1[1] / l1, n1[2] / l1], [n2[0] / l2, n2[1] / l2, n2[2] / l2]);
        let c = cross(u1, u2);
        let mut theta = norm(c).atan2(dot(u1, u2));
        if dot(sub(x[w2], x[a]), u1) < 0.0 {
            theta = -theta;
        }
        let e = norm(sub(x[b], x[a]));
        let d = sub(u1, u2);
        let energy = 0.5 * k_b * dot(d, d);
        for v in [a, b] {
            hsum[v] += e * theta;
            esum[v] += 0.5 * energy;
        }
    }
    let per_area = |s: &[f64], f: f64| -> Vec<f64> {
        s.iter().zip(&area).map(|(s, a)| if *a > 0.0 { f * s / a } else { f64::NAN }).collect()
    };
    let avg =
        |s: &[f64]| -> Vec<f64> { s.iter().zip(&t_w).map(|(s, w)| if *w > 0.0 { s / w } else { f64::NAN }).collect() };
    SurfaceFields {
        normal,
        mean_curvature: per_area(&hsum, 0.25),
        bending_energy_density: per_area(&esum, 1.0),
        tension1: avg(&t1s),
        tension2: avg(&t2s),
        tri_tension1: tri_t1,
        tri_tension2: tri_t2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mesh::Mesh;

    /// A mesh of the cylinder `y^2 + z^2 = R^2`, `x` in [0, L], its triangles' normals outwards
    /// or inwards as the grid's orientation gives.
    fn cylinder(r: f64, m: usize, k: usize) -> Mesh {
        let mut nodes = Vec::new();
        for i in 0..=k {
            for j in 0..m {
                let phi = std::f64::consts::PI * 0.5 * j as f64 / (m - 1) as f64; // a quarter
                nodes.push([i as f64 * 0.05, r * phi.cos(), r * phi.sin()]);
            }
        }
        let mut tris = Vec::new();
        for i in 0..k {
            for j in 0..m - 1 {
                let (p, q) = (i * m + j, (i + 1) * m + j);
                tris.push([p, q, q + 1]);
                tris.push([p, q + 1, p + 1]);
            }
        }
        Mesh { nodes, tris }
    }

    #[test]
    fn cylinder_mean_curvature_and_energy() {
        let r = 2.0;
        let mesh = cylinder(r, 13, 6);
        let hinges = mesh.hinges();
        let stretch = vec![[1.0, 1.0]; mesh.tris.len()];
        let f = surface_fields(&mesh.nodes, &mesh.tris, &hinges, 1.0, Law::NeoHookean, &stretch);
        // interior nodes: |H| = 1/(2R) to the discretization error (chord vs arc), sign by normal
        let mut checked = 0;
        for (i, p) in mesh.nodes.iter().enumerate() {
            let (ii, jj) = (i / 13, i % 13);
            if ii == 0 || ii == 6 || jj == 0 || jj == 12 {
                continue;
            }
            let radial = [0.0, p[1] / r, p[2] / r];
            let outward = dot(f.normal[i], radial);
            assert!(outward.abs() > 1.0 - 1e-9, "normal radial at {i}");
            // the centre lies inwards: H > 0 when the normal points inwards
            let h = f.mean_curvature[i];
            assert!((h.abs() - 0.5 / r).abs() < 1e-3 / r, "H = {h} at {i}");
            assert_eq!(h > 0.0, outward < 0.0, "sign at {i}: H = {h}, n.r = {outward}");
            checked += 1;
        }
        assert!(checked > 20);
        // sum w_i A_i is the bending energy
        let b = crate::model::bending::Bending::new(&mesh, 1.0);
        let total = b.energy(&mesh.nodes);
        let mut area = vec![0.0; mesh.nodes.len()];
        for t in &mesh.tris {
            let a = 0.5 * norm(cross(sub(mesh.nodes[t[1]], mesh.nodes[t[0]]), sub(mesh.nodes[t[2]], mesh.nodes[t[0]])));
            t.iter().for_each(|&v| area[v] += a / 3.0);
        }
        let s: f64 = f.bending_energy_density.iter().zip(&area).map(|(w, a)| w * a).sum();
        assert!((s - total).abs() < 1e-12 * total.max(1e-300) + 1e-15, "{s} vs {total}");
        assert!(total > 0.0);
        // rest stretches: no tension
        assert!(f.tension1.iter().chain(&f.tri_tension2).all(|t| t.abs() < 1e-14));
    }

    #[test]
    fn flat_disc_is_flat_and_tensions_follow_the_law() {
        let mesh = Mesh::generate(crate::model::mesh::Shape::Disc, 4).unwrap();
        let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [1.5 * p[0], p[1] / 1.5f64.sqrt(), 0.0]).collect();
        let m = crate::model::material::Membrane::new(&mesh, Law::NeoHookean).unwrap();
        let st = m.stretches(&x);
        let f = surface_fields(&x, &mesh.tris, &mesh.hinges(), 1e-3, Law::NeoHookean, &st);
        assert!(f.mean_curvature.iter().chain(&f.bending_energy_density).all(|v| *v == 0.0));
        assert!(f.normal.iter().all(|v| (v[2] - 1.0).abs() < 1e-15));
        // homogeneous uniaxial stretch 1.5 with l2 = 1.5^-1/2: T1 from the law, T2 = 0
        let t1 = crate::model::material::uniaxial_tension(Law::NeoHookean, 1.5);
        for (a, b) in f.tension1.iter().zip(&f.tension2) {
            assert!((a - t1).abs() < 1e-12 && b.abs() < 1e-12, "{a} {b} vs {t1}");
        }
    }
}
