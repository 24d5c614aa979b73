//! Meshes: counts, quality, symmetry, topology helpers, readers and writers, errors.

use lamina::model::mesh::{closest_pair, rotated, tri_normal, Mesh, MeshError, Shape};
use lamina::Vec3;
use rand::{RngExt, SeedableRng};
use std::collections::{HashMap, HashSet};
use std::path::PathBuf;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-mesh-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &std::path::Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn default_counts_match_the_paper() {
    let cases = [
        (Shape::Disc, 841, 1600, 80, 0.05),
        (Shape::Square, 1089, 2048, 128, 1.0 / 16.0),
        (Shape::Rectangle, 561, 1024, 96, 1.0 / 16.0),
    ];
    for (shape, nn, nt, nb, lmin) in cases {
        let m = Mesh::generate(shape, shape.default_resolution()).unwrap();
        m.validate().unwrap();
        let q = m.quality();
        assert_eq!((q.n_nodes, q.n_tris, q.n_boundary), (nn, nt, nb), "{shape}");
        assert!((q.l_min - lmin).abs() < 1e-12, "{shape}: l_min {}", q.l_min);
        assert!((m.l_min() - lmin).abs() < 1e-12);
    }
    assert_eq!(Shape::Disc.default_resolution(), 20);
    assert_eq!(Shape::Square.default_resolution(), 32);
    assert_eq!(Shape::Rectangle.default_resolution(), 16);
}

#[test]
fn counts_and_areas_at_other_resolutions() {
    for n in [1usize, 2, 3, 5, 8, 13, 40] {
        let m = Mesh::disc(n).unwrap();
        m.validate().unwrap();
        assert_eq!(m.nodes.len(), 1 + 2 * n * (n + 1));
        assert_eq!(m.tris.len(), 4 * n * n);
        assert_eq!(m.boundary_nodes().len(), 4 * n);
        // Inscribed polygon of 4n sides: area (4n/2) sin(2 pi/(4n)).
        let poly = 2.0 * n as f64 * (std::f64::consts::PI / (2.0 * n as f64)).sin();
        assert!((m.area() - poly).abs() < 1e-12, "disc {n}: area {}", m.area());
        assert!((m.l_min() - 1.0 / n as f64).abs() < 1e-12 || n == 1);
    }
    for c in [2usize, 4, 6, 10, 64] {
        let s = Mesh::square(c).unwrap();
        s.validate().unwrap();
        assert_eq!((s.nodes.len(), s.tris.len()), ((c + 1) * (c + 1), 2 * c * c));
        assert!((s.area() - 4.0).abs() < 1e-12);
        let r = Mesh::rectangle(c).unwrap();
        r.validate().unwrap();
        assert_eq!((r.nodes.len(), r.tris.len()), ((2 * c + 1) * (c + 1), 4 * c * c));
        assert!((r.area() - 2.0).abs() < 1e-12);
        assert!((r.l_min() - 1.0 / c as f64).abs() < 1e-12);
    }
    // Rectangle: long edge along x.
    let r = Mesh::rectangle(4).unwrap();
    let xmax = r.nodes.iter().map(|p| p[0]).fold(f64::MIN, f64::max);
    let ymax = r.nodes.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
    assert_eq!((xmax, ymax), (1.0, 0.5));
}

#[test]
fn disc_is_well_shaped_at_every_resolution() {
    for n in 1..=60 {
        let q = Mesh::disc(n).unwrap().quality();
        assert!(q.min_angle_deg > 32.4, "disc {n}: min angle {}", q.min_angle_deg);
        assert!(q.max_angle_deg < 90.0 + 1e-9, "disc {n}: max angle {}", q.max_angle_deg);
        // Edge lengths within a factor 2 of each other (no slivers, no long edges).
        assert!(q.l_max / q.e_min < 2.0, "disc {n}: {} / {}", q.l_max, q.e_min);
    }
    let q = Mesh::disc(20).unwrap().quality();
    assert!((q.min_angle_deg - 33.13).abs() < 0.01, "{}", q.min_angle_deg);
    for s in [Mesh::square(32).unwrap(), Mesh::rectangle(16).unwrap()] {
        let q = s.quality();
        assert!((q.min_angle_deg - 45.0).abs() < 1e-9 && (q.max_angle_deg - 90.0).abs() < 1e-9);
    }
}

#[test]
fn generated_meshes_point_up_and_have_disc_topology() {
    for shape in [Shape::Disc, Shape::Square, Shape::Rectangle] {
        for res in [2, 4, shape.default_resolution()] {
            let m = Mesh::generate(shape, res).unwrap();
            for (i, t) in m.tris.iter().enumerate() {
                assert!(tri_normal(&m.nodes, *t)[2] > 0.0, "{shape} {res}: triangle {i} points down");
            }
            assert!(m.nodes.iter().all(|p| p[2] == 0.0));
            // Euler characteristic of a disc: V - E + F = 1.
            let e = m.edges().len();
            assert_eq!(m.nodes.len() as i64 - e as i64 + m.tris.len() as i64, 1, "{shape} {res}");
            // Interior edges = hinges; boundary edges = boundary nodes (one loop).
            assert_eq!(m.hinges().len(), e - m.boundary_nodes().len());
        }
    }
}

/// The image of every node under `map` must be a node, and the set of triangles must map onto
/// itself.
fn symmetric_under(m: &Mesh, map: impl Fn(Vec3) -> Vec3) -> Result<(), String> {
    let key = |p: Vec3| ((p[0] * 1e9).round() as i64, (p[1] * 1e9).round() as i64, (p[2] * 1e9).round() as i64);
    let index: HashMap<_, usize> = m.nodes.iter().enumerate().map(|(i, p)| (key(*p), i)).collect();
    assert_eq!(index.len(), m.nodes.len());
    let mut image = vec![0; m.nodes.len()];
    for (i, p) in m.nodes.iter().enumerate() {
        image[i] = *index.get(&key(map(*p))).ok_or(format!("node {i} {p:?} has no mirror image"))?;
    }
    let sorted = |t: [usize; 3]| {
        let mut s = t;
        s.sort_unstable();
        s
    };
    let set: HashSet<[usize; 3]> = m.tris.iter().map(|t| sorted(*t)).collect();
    for (i, t) in m.tris.iter().enumerate() {
        let u = sorted([image[t[0]], image[t[1]], image[t[2]]]);
        if !set.contains(&u) {
            return Err(format!("triangle {i} {t:?} maps to {u:?}, not a triangle"));
        }
    }
    Ok(())
}

#[test]
fn meshes_keep_the_mirror_symmetries() {
    let mx = |p: Vec3| [-p[0], p[1], p[2]];
    let my = |p: Vec3| [p[0], -p[1], p[2]];
    let md = |p: Vec3| [p[1], p[0], p[2]];
    let ma = |p: Vec3| [-p[1], -p[0], p[2]];
    for n in [1, 2, 3, 7, 20] {
        let d = Mesh::disc(n).unwrap();
        for (name, m) in [("x", &mx as &dyn Fn(Vec3) -> Vec3), ("y", &my), ("diag", &md), ("antidiag", &ma)] {
            symmetric_under(&d, m).unwrap_or_else(|e| panic!("disc {n}, mirror {name}: {e}"));
        }
    }
    for c in [2, 4, 8, 32] {
        let s = Mesh::square(c).unwrap();
        for (name, m) in [("x", &mx as &dyn Fn(Vec3) -> Vec3), ("y", &my), ("diag", &md), ("antidiag", &ma)] {
            symmetric_under(&s, m).unwrap_or_else(|e| panic!("square {c}, mirror {name}: {e}"));
        }
    }
    for c in [2, 4, 16] {
        let r = Mesh::rectangle(c).unwrap();
        symmetric_under(&r, mx).unwrap();
        symmetric_under(&r, my).unwrap();
        // Point symmetry too (composition).
        symmetric_under(&r, |p| [-p[0], -p[1], p[2]]).unwrap();
    }
    // The test can fail: a grid with every cell split the same way is not mirror symmetric.
    let mut skew = Mesh::square(4).unwrap();
    let n = 5;
    skew.tris.clear();
    for j in 0..4 {
        for i in 0..4 {
            let (a, b, c, d) = (j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i);
            skew.tris.push([a, b, c]);
            skew.tris.push([a, c, d]);
        }
    }
    skew.validate().unwrap();
    assert!(symmetric_under(&skew, mx).is_err());
    assert!(symmetric_under(&skew, my).is_err());
    // (this split does keep both diagonal mirrors)
    assert!(symmetric_under(&skew, md).is_ok() && symmetric_under(&skew, ma).is_ok());
}

#[test]
fn hinges_follow_the_bending_convention() {
    let m = Mesh::disc(5).unwrap();
    let cyc = |t: [usize; 3]| {
        let k = (0..3).min_by_key(|&k| t[k]).unwrap();
        [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
    };
    let tris: HashSet<[usize; 3]> = m.tris.iter().map(|t| cyc(*t)).collect();
    let hinges = m.hinges();
    for h in &hinges {
        assert!(tris.contains(&cyc([h[0], h[1], h[2]])), "{h:?}: (1,2,3) is not a mesh triangle");
        assert!(tris.contains(&cyc([h[3], h[2], h[1]])), "{h:?}: (4,3,2) is not a mesh triangle");
    }
    let edges = m.edges();
    assert!(edges.windows(2).all(|w| w[0] < w[1]));
    assert!(edges.iter().all(|e| e[0] < e[1]));
    let b = m.boundary_nodes();
    assert!(b.iter().all(|&i| (m.nodes[i][0].hypot(m.nodes[i][1]) - 1.0).abs() < 1e-12));
}

#[test]
fn l_min_agrees_with_brute_force() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for trial in 0..20 {
        let n = rng.random_range(2..400);
        let flat = trial % 2 == 0;
        let pts: Vec<Vec3> = (0..n)
            .map(|_| {
                [rng.random::<f64>() * 3.0, rng.random::<f64>(), if flat { 0.0 } else { rng.random::<f64>() * 0.1 }]
            })
            .collect();
        let mut best = f64::INFINITY;
        for i in 0..n {
            for j in i + 1..n {
                let d = ((pts[i][0] - pts[j][0]).powi(2)
                    + (pts[i][1] - pts[j][1]).powi(2)
                    + (pts[i][2] - pts[j][2]).powi(2))
                .sqrt();
                best = best.min(d);
            }
        }
        let (i, j, d) = closest_pair(&pts).unwrap();
        assert_eq!(d, best, "trial {trial}");
        assert!(i < j);
    }
    // Clustered points (one tight pair far from a sparse cloud).
    let mut pts: Vec<Vec3> = (0..50).map(|k| [k as f64, (k * k % 7) as f64, 0.0]).collect();
    pts.push([1000.0, 1000.0, 0.0]);
    pts.push([1000.0 + 1e-6, 1000.0, 0.0]);
    let (i, j, d) = closest_pair(&pts).unwrap();
    assert_eq!((i, j), (50, 51));
    assert!((d - 1e-6).abs() < 1e-12);
    assert!(closest_pair(&[[0.0; 3]]).is_none());
    // l_min of a big mesh is quick (grid, not O(N^2)): 1.3e5 nodes.
    let t = std::time::Instant::now();
    let m = Mesh::disc(256).unwrap();
    assert!((m.l_min() - 1.0 / 256.0).abs() < 1e-12);
    assert!(t.elapsed().as_secs_f64() < 5.0);
}

#[test]
fn bad_resolutions_are_errors() {
    for (shape, r) in [
        (Shape::Disc, 0),
        (Shape::Square, 0),
        (Shape::Square, 1),
        (Shape::Square, 33),
        (Shape::Rectangle, 0),
        (Shape::Rectangle, 15),
        (Shape::Disc, 1 << 20),
        (Shape::Square, 1 << 20),
        (Shape::Rectangle, 1 << 20),
        (Shape::Disc, usize::MAX),
        (Shape::Square, usize::MAX - 1),
    ] {
        let e = Mesh::generate(shape, r).unwrap_err();
        assert!(matches!(e, MeshError::Resolution { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains(shape.name()), "{msg}");
    }
    let msg = Mesh::square(7).unwrap_err().to_string();
    assert!(msg.contains("even"), "{msg}");
}

#[test]
fn rotation_turns_the_disc_into_the_xz_plane() {
    let m = Mesh::disc(6).unwrap();
    let r = rotated(&m.nodes, [1.0, 0.0, 0.0], std::f64::consts::FRAC_PI_2);
    assert!(r.iter().all(|p| p[1].abs() < 1e-15));
    for (p, q) in m.nodes.iter().zip(&r) {
        assert!((p[0] - q[0]).abs() < 1e-15 && (p[1] - q[2]).abs() < 1e-15);
    }
    // Normal +z -> -y; distances preserved for a general axis.
    let n = tri_normal(&r, m.tris[0]);
    assert!(n[1] < 0.0 && n[2].abs() < 1e-15);
    let r2 = m.rotated([1.0, 2.0, -0.5], 0.7);
    let q1 = m.quality();
    let q2 = r2.quality();
    assert!((q1.l_min - q2.l_min).abs() < 1e-12 && (q1.area - q2.area).abs() < 1e-12);
    assert!((q1.min_angle_deg - q2.min_angle_deg).abs() < 1e-9);
    // Zero axis: identity.
    assert_eq!(rotated(&m.nodes, [0.0; 3], 1.0), m.nodes);
}

const MSH_SQUARE: &str = "$MeshFormat
4.1 0 8
$EndMeshFormat
$Comments
anything here is skipped
$EndComments
$Nodes
3 6 1 10
0 1 0 1
10
9 9 0
1 2 0 3
1
2
3
0 0 0
1 0 0
1 1 0
2 1 1 2
4
7
0 1 0 0.5 0.5
0.5 0.5 0 0.25 0.25
$EndNodes
$Elements
3 7 1 7
0 1 15 1
1 10
1 1 1 2
2 1 2
3 2 3
2 1 2 4
4 1 2 7
5 2 3 7
6 3 4 7
7 4 1 7
$EndElements
";

#[test]
fn reads_gmsh_41() {
    let dir = tmpdir("msh");
    let p = write(&dir, "square.msh", MSH_SQUARE);
    let m = Mesh::from_file(&p).unwrap();
    // The point-element node (tag 10) is used by no triangle: dropped.
    assert_eq!(m.nodes.len(), 5);
    assert_eq!(m.tris.len(), 4);
    assert!((m.area() - 1.0).abs() < 1e-15);
    assert_eq!(m.boundary_nodes().len(), 4);
    assert!(m.tris.iter().all(|t| tri_normal(&m.nodes, *t)[2] > 0.0));
    // Round trip through the writer.
    let d = Mesh::disc(4).unwrap();
    let p2 = dir.join("disc.msh");
    d.write_msh(&p2).unwrap();
    let back = Mesh::from_file(&p2).unwrap();
    assert_eq!(back.tris, d.tris);
    assert_eq!(back.nodes, d.nodes);
}

#[test]
fn reads_obj_and_fixes_orientation() {
    let dir = tmpdir("obj");
    // Unit square as 2 triangles given clockwise seen from +z, the second with the opposite
    // orientation of the first, slash references, negative indices, comments.
    let text = "# a square\no sheet\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvn 0 0 1\n\
                f 1/1/1 3/3/1 2/2/1\nf -4 -2 -1  # ccw: 1 4 ... \ns off\n";
    let p = write(&dir, "sq.obj", text);
    let m = Mesh::from_file(&p).unwrap();
    assert_eq!((m.nodes.len(), m.tris.len()), (4, 2));
    assert!(m.tris.iter().all(|t| tri_normal(&m.nodes, *t)[2] > 0.0));
    m.validate().unwrap();
    // Round trip of a generated mesh.
    let s = Mesh::rectangle(4).unwrap();
    let p2 = dir.join("r.obj");
    s.write_obj(&p2).unwrap();
    let back = Mesh::from_file(&p2).unwrap();
    assert_eq!(back.tris, s.tris);
    assert_eq!(back.nodes, s.nodes);
    // A sheet in the x-z plane is accepted and oriented to +y... or -y: consistently.
    let xz = s.rotated([1.0, 0.0, 0.0], std::f64::consts::FRAC_PI_2);
    let p3 = dir.join("xz.obj");
    xz.write_obj(&p3).unwrap();
    let m3 = Mesh::from_file(&p3).unwrap();
    let n0 = tri_normal(&m3.nodes, m3.tris[0]);
    assert!(m3.tris.iter().all(|t| {
        let n = tri_normal(&m3.nodes, *t);
        n[0] * n0[0] + n[1] * n0[1] + n[2] * n0[2] > 0.0
    }));
}

#[test]
fn writes_vtp() {
    let dir = tmpdir("vtp");
    let m = Mesh::disc(3).unwrap();
    let p = dir.join("d.vtp");
    m.write_vtp(&p).unwrap();
    let s = String::from_utf8_lossy(&std::fs::read(&p).unwrap()).into_owned();
    assert!(s.contains(&format!("NumberOfPoints=\"{}\"", m.nodes.len())));
    assert!(s.contains(&format!("NumberOfPolys=\"{}\"", m.tris.len())));
    assert!(s.contains("Name=\"connectivity\"") && s.contains("Name=\"offsets\""));
    assert!(s.contains("compressor=\"vtkZLibDataCompressor\""));
    assert!(s.trim_end().ends_with("</VTKFile>"));
    // Generic writer by extension; unknown extension is an error.
    m.write(&dir.join("d.obj")).unwrap();
    assert!(m.write(&dir.join("d.stl")).is_err());
}

fn expect_err(dir: &std::path::Path, name: &str, text: &str, needles: &[&str]) {
    let p = write(dir, name, text);
    let e = Mesh::from_file(&p).expect_err(name);
    let msg = e.to_string();
    assert!(msg.contains(name), "{name}: message does not name the file: {msg}");
    for n in needles {
        assert!(msg.contains(n), "{name}: '{msg}' does not contain '{n}'");
    }
}

#[test]
fn bad_files_give_clear_errors() {
    let dir = tmpdir("bad");
    expect_err(&dir, "v2.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n", &[":2:", "2.2", "4.1"]);
    expect_err(&dir, "bin.msh", "$MeshFormat\n4.1 1 8\n$EndMeshFormat\n", &["binary"]);
    expect_err(&dir, "nonum.msh", &MSH_SQUARE.replace("0.5 0.5 0 0.25 0.25", "0.5 abc 0 0.25 0.25"), &[":23:", "abc"]);
    expect_err(&dir, "trunc.msh", &MSH_SQUARE[..MSH_SQUARE.find("$EndNodes").unwrap()], &["end of file"]);
    expect_err(&dir, "quad.msh", &MSH_SQUARE.replace("2 1 2 4\n", "2 1 3 4\n"), &["quadrangle", "type 3"]);
    expect_err(&dir, "tag.msh", &MSH_SQUARE.replace("7 4 1 7", "7 4 1 99"), &[":36:", "99"]);
    expect_err(
        &dir,
        "notris.msh",
        &MSH_SQUARE.replace("2 1 2 4\n4 1 2 7\n5 2 3 7\n6 3 4 7\n7 4 1 7\n", "2 1 2 0\n"),
        &["no triangles"],
    );
    expect_err(&dir, "garbage.msh", "hello\n", &[":1:"]);
    expect_err(&dir, "quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", &[":5:", "4 vertices"]);
    expect_err(&dir, "range.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 4\n", &[":4:", "out of range"]);
    expect_err(&dir, "badv.obj", "v 0 0 0\nv 1 zero 0\n", &[":2:", "zero"]);
    expect_err(&dir, "shortv.obj", "v 0 0\n", &[":1:", "z coordinate"]);
    expect_err(&dir, "empty.obj", "# nothing\n", &["no triangles"]);
    // Three triangles on one edge.
    expect_err(
        &dir,
        "fin.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
        &["non-manifold"],
    );
    // Moebius strip: not orientable.
    let mut mob = String::new();
    let k = 12;
    for i in 0..k {
        let t = 2.0 * std::f64::consts::PI * i as f64 / k as f64;
        for s in [-0.3f64, 0.3] {
            let (r, z) = (1.0 + s * (t / 2.0).cos(), s * (t / 2.0).sin());
            mob.push_str(&format!("v {} {} {}\n", r * t.cos(), r * t.sin(), z));
        }
    }
    for i in 0..k {
        let (a, b) = (2 * i + 1, 2 * i + 2);
        let (c, d) = if i + 1 < k { (2 * i + 3, 2 * i + 4) } else { (2, 1) };
        mob.push_str(&format!("f {a} {b} {d}\nf {a} {d} {c}\n"));
    }
    expect_err(&dir, "moebius.obj", &mob, &["not orientable"]);
    expect_err(&dir, "degenerate.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", &["degenerate"]);
    expect_err(&dir, "sheet.stl", "solid\n", &["extension"]);
    let missing = dir.join("missing.msh");
    let e = Mesh::from_file(&missing).unwrap_err();
    assert!(matches!(e, MeshError::Io { .. }) && e.to_string().contains("missing.msh"));
}

#[test]
fn validate_names_the_problem() {
    let good = Mesh::square(2).unwrap();
    good.validate().unwrap();
    let check = |m: Mesh, needle: &str| {
        let msg = m.validate().unwrap_err().to_string();
        assert!(msg.contains(needle), "'{msg}' lacks '{needle}'");
    };
    let mut m = good.clone();
    m.tris[3][1] = 99;
    check(m, "triangle 3");
    let mut m = good.clone();
    m.tris[2] = [m.tris[2][0], m.tris[2][0], m.tris[2][2]];
    check(m, "repeats a node");
    let mut m = good.clone();
    m.tris[5].swap(0, 1);
    check(m, "inconsistent orientation");
    let mut m = good.clone();
    m.nodes.push([5.0, 5.0, 0.0]);
    check(m, "node 9 belongs to no triangle");
    let mut m = good.clone();
    let t = m.tris[0];
    m.nodes[t[2]] = [(m.nodes[t[0]][0] + m.nodes[t[1]][0]) / 2.0, (m.nodes[t[0]][1] + m.nodes[t[1]][1]) / 2.0, 0.0];
    check(m, "degenerate");
    let mut m = good.clone();
    m.tris.push(m.tris[0]);
    m.tris.push([m.tris[0][1], m.tris[0][0], m.tris[0][2]]);
    check(m, "non-manifold");
    let mut m = good.clone();
    m.nodes[8] = m.nodes[7];
    // (also makes triangles degenerate; either message names the problem)
    let msg = m.validate().unwrap_err().to_string();
    assert!(msg.contains("degenerate") || msg.contains("same position"), "{msg}");
    // Coincident but topologically separate nodes: two triangles touching at a copied vertex.
    let m = Mesh {
        nodes: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
        ],
        tris: vec![[0, 1, 2], [3, 4, 5]],
    };
    check(m, "same position");
    let m = Mesh { nodes: vec![[f64::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], tris: vec![[0, 1, 2]] };
    check(m, "non-finite");
}

#[test]
fn lamina_mesh_command() {
    let exe = env!("CARGO_BIN_EXE_lamina");
    let dir = tmpdir("cli");
    let out = std::process::Command::new(exe)
        .args(["mesh", "--shape", "square", "--json", "--out"])
        .arg(dir.join("sq.vtp"))
        .arg("--out")
        .arg(dir.join("sq.obj"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let q: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(q["n_nodes"], 1089);
    assert_eq!(q["n_tris"], 2048);
    assert_eq!(q["min_angle_deg"], 45.0);
    assert!(dir.join("sq.vtp").exists());
    let back = Mesh::from_file(&dir.join("sq.obj")).unwrap();
    assert_eq!(back.tris.len(), 2048);
    // Read it back with --input; human-readable report.
    let out = std::process::Command::new(exe).args(["mesh", "--input"]).arg(dir.join("sq.obj")).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("min angle") && text.contains("1089"), "{text}");
    // Errors: odd resolution, missing file.
    let out =
        std::process::Command::new(exe).args(["mesh", "--shape", "rectangle", "--resolution", "7"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("even"));
    let out = std::process::Command::new(exe).args(["mesh", "--input", "/nonexistent/x.msh"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("x.msh"));
}

/// The element quality of a deformed state (`lamina steady` prints it beside the state): a clean
/// stretched state has no folded or inverted element; a node pushed across the opposite edge of
/// its triangles folds them over (the mesh artefact of issue 25: a node folded into an edge).
#[test]
fn state_quality_finds_a_node_folded_across_an_edge() {
    use lamina::model::mesh::StateQuality;
    let m = Mesh::generate(Shape::Square, 4).unwrap();
    let x: Vec<Vec3> = m.nodes.iter().map(|q| [1.5 * q[0], 0.8 * q[1], 0.0]).collect();
    let q = StateQuality::of(&m.tris, &x);
    assert!(q.is_clean(), "{q:?}");
    assert!(q.min_angle_deg > 10.0 && q.max_angle_deg < 170.0, "{q:?}");
    assert!(q.describe().contains("none folded or inverted"), "{}", q.describe());
    // an interior node (of the most triangles) moved across to the far side of its neighbours
    let mut count = vec![0usize; m.nodes.len()];
    m.tris.iter().flatten().for_each(|&i| count[i] += 1);
    let i = (0..m.nodes.len()).max_by_key(|&i| (count[i], std::cmp::Reverse(i))).unwrap();
    let nb: Vec<usize> = m.tris.iter().filter(|t| t.contains(&i)).flatten().copied().filter(|&j| j != i).collect();
    let far = nb.iter().copied().max_by(|&a, &b| (x[a][0] - x[i][0]).total_cmp(&(x[b][0] - x[i][0]))).unwrap();
    let mut y = x.clone();
    y[i][0] = x[far][0] + 0.5 * (x[far][0] - x[i][0]);
    let q = StateQuality::of(&m.tris, &y);
    assert!(!q.is_clean() && q.folded_edges > 0, "{q:?}");
    assert!(q.describe().contains("possibly a mesh artefact"), "{}", q.describe());
}
