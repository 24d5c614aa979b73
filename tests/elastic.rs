//! Membrane and bending forces: gradients, invariances, analytic stretches, errors,
//! determinism.

use lamina::model::bending::{hinge_energy, hinge_forces, kb_from_bending_modulus, Bending};
use lamina::model::material::{tension, uniaxial_tension, ElementError, Law, Membrane};
use lamina::model::mesh::{rotated, Mesh};
use lamina::Vec3;
use rand::{RngExt, SeedableRng};

const LAWS: [Law; 4] = [Law::NeoHookean, Law::Yeoh { c: 1e-4 }, Law::Yeoh { c: 0.1 }, Law::Yeoh { c: 0.0 }];

fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

/// A smooth large deformation plus noise: stretch, shear, out-of-plane bulge.
fn deform(nodes: &[Vec3], seed: u64, noise: f64) -> Vec<Vec3> {
    let mut r = rng(seed);
    nodes
        .iter()
        .map(|p| {
            let (x, y) = (p[0], p[1]);
            [
                1.6 * x + 0.3 * y + noise * r.random_range(-1.0..1.0),
                0.8 * y - 0.1 * x * x + noise * r.random_range(-1.0..1.0),
                0.3 * (x * x - y * y) + 0.2 * x + noise * r.random_range(-1.0..1.0),
            ]
        })
        .collect()
}

fn fd_check(energy: &dyn Fn(&[Vec3]) -> f64, force: &[Vec3], x: &[Vec3], nodes: &[usize], tol: f64) {
    let h = 1e-6;
    let fmax = force.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut y = x.to_vec();
    for &i in nodes {
        for d in 0..3 {
            let x0 = y[i][d];
            y[i][d] = x0 + h;
            let ep = energy(&y);
            y[i][d] = x0 - h;
            let em = energy(&y);
            y[i][d] = x0;
            let g = -(ep - em) / (2.0 * h);
            let err = (g - force[i][d]).abs();
            assert!(
                err <= tol * fmax,
                "node {i} dim {d}: FD {g:.12e} vs force {:.12e} (err {err:e}, fmax {fmax:e})",
                force[i][d]
            );
        }
    }
}

#[test]
fn membrane_force_is_minus_the_energy_gradient() {
    let mesh = Mesh::disc(4).unwrap();
    for (k, law) in LAWS.iter().enumerate() {
        let m = Membrane::new(&mesh, *law).unwrap();
        let x = deform(&mesh.nodes, 10 + k as u64, 0.03);
        let (f, e) = m.forces(&x).unwrap();
        assert!(e > 0.0);
        assert_eq!(e, m.energy(&x).unwrap());
        let all: Vec<usize> = (0..mesh.nodes.len()).collect();
        fd_check(&|y| m.energy(y).unwrap(), &f, &x, &all, 1e-7);
    }
    // Strong Yeoh stiffening regime (large stretches) for c = 0.1.
    let m = Membrane::new(&mesh, Law::Yeoh { c: 0.1 }).unwrap();
    let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [3.0 * p[0], 0.7 * p[1], 0.2 * p[0] * p[1]]).collect();
    let (f, _) = m.forces(&x).unwrap();
    fd_check(&|y| m.energy(y).unwrap(), &f, &x, &(0..mesh.nodes.len()).collect::<Vec<_>>(), 1e-7);
}

#[test]
fn membrane_net_force_and_torque_vanish() {
    let mesh = Mesh::square(6).unwrap();
    for law in LAWS {
        let m = Membrane::new(&mesh, law).unwrap();
        let x = deform(&mesh.nodes, 3, 0.05);
        let (f, _) = m.forces(&x).unwrap();
        let scale: f64 = f.iter().map(|v| v[0].abs() + v[1].abs() + v[2].abs()).sum();
        let (mut sf, mut st) = ([0.0; 3], [0.0; 3]);
        for (p, v) in x.iter().zip(&f) {
            for d in 0..3 {
                sf[d] += v[d];
            }
            st[0] += p[1] * v[2] - p[2] * v[1];
            st[1] += p[2] * v[0] - p[0] * v[2];
            st[2] += p[0] * v[1] - p[1] * v[0];
        }
        for d in 0..3 {
            assert!(sf[d].abs() < 1e-13 * scale, "{law:?}: net force {sf:?}");
            assert!(st[d].abs() < 1e-13 * scale, "{law:?}: net torque {st:?}");
        }
    }
}

#[test]
fn rigid_motions_give_zero_force() {
    let mesh = Mesh::disc(6).unwrap();
    let x = rotated(&mesh.nodes, [0.3, -1.0, 0.7], 2.1);
    let x: Vec<Vec3> = x.iter().map(|p| [p[0] + 5.0, p[1] - 3.0, p[2] + 0.25]).collect();
    for law in LAWS {
        let m = Membrane::new(&mesh, law).unwrap();
        let (f, e) = m.forces(&x).unwrap();
        assert!(e.abs() < 1e-12, "{law:?}: energy {e}");
        assert!(f.iter().flatten().all(|v| v.abs() < 1e-12), "{law:?}");
        let (f0, e0) = m.forces(&mesh.nodes).unwrap();
        assert!(e0.abs() < 1e-13 && f0.iter().flatten().all(|v| v.abs() < 1e-13));
        for s in m.stretches(&x) {
            assert!((s[0] - 1.0).abs() < 1e-12 && (s[1] - 1.0).abs() < 1e-12);
        }
    }
    let b = Bending::new(&mesh, 0.7);
    let mut f = vec![[0.0; 3]; x.len()];
    let e = b.add_forces(&x, &mut f);
    assert!(e.abs() < 1e-14);
    assert!(f.iter().flatten().all(|v| v.abs() < 1e-12));
    // Exactly flat: zero energy, forces zero to rounding, no 0/0.
    let mut f = vec![[0.0; 3]; x.len()];
    assert_eq!(b.add_forces(&mesh.nodes, &mut f), 0.0);
    assert!(
        f.iter().flatten().all(|v| v.is_finite() && v.abs() < 1e-14),
        "{:?}",
        f.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()))
    );
}

/// Homogeneous stretch `(x, y) -> (l1 x, l2 y)` of the square `[-1, 1]^2`: interior nodes
/// carry no force, the edge `x = +1` carries the total force `T1 * 2 l2` along x (its current
/// length times the Cauchy tension), the edge `y = +1` carries `T2 * 2 l1` along y, and the
/// energy is `4 W`.
fn check_stretch(law: Law, l1: f64, l2: f64) {
    let mesh = Mesh::square(8).unwrap();
    let m = Membrane::new(&mesh, law).unwrap();
    let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [l1 * p[0], l2 * p[1], 0.0]).collect();
    let (f, e) = m.forces(&x).unwrap();
    let t1 = tension(law, l1, l2);
    let t2 = tension(law, l2, l1);
    let scale = t1.abs().max(t2.abs()).max(1.0);
    let (mut fx_right, mut fy_top) = (0.0, 0.0);
    for (p, v) in mesh.nodes.iter().zip(&f) {
        let on_x = (p[0] - 1.0).abs() < 1e-12 || (p[0] + 1.0).abs() < 1e-12;
        let on_y = (p[1] - 1.0).abs() < 1e-12 || (p[1] + 1.0).abs() < 1e-12;
        if !on_x && !on_y {
            assert!(v.iter().all(|c| c.abs() < 1e-12 * scale), "interior force {v:?}");
        }
        if (p[0] - 1.0).abs() < 1e-12 {
            fx_right += v[0];
        }
        if (p[1] - 1.0).abs() < 1e-12 {
            fy_top += v[1];
        }
        assert!(v[2].abs() < 1e-14);
    }
    // The forces on the nodes pull the edge inward (restoring): -T * length.
    assert!((fx_right + t1 * 2.0 * l2).abs() < 1e-11 * scale, "{law:?} {l1} {l2}: {fx_right} vs {}", -t1 * 2.0 * l2);
    assert!((fy_top + t2 * 2.0 * l1).abs() < 1e-11 * scale, "{law:?} {l1} {l2}: {fy_top} vs {}", -t2 * 2.0 * l1);
    let i1 = l1 * l1 + l2 * l2 + 1.0 / (l1 * l1 * l2 * l2);
    assert!((e - 4.0 * law.w(i1)).abs() < 1e-12 * e.max(1.0));
    for s in m.stretches(&x) {
        assert!((s[0] - l1.max(l2)).abs() < 1e-12 && (s[1] - l1.min(l2)).abs() < 1e-12, "{s:?}");
    }
}

#[test]
fn analytic_stretches_match_the_tension_formula() {
    for law in LAWS {
        for (l1, l2) in [(1.5, 1.0 / 1.5f64.sqrt()), (2.0, 1.0), (1.3, 1.3), (3.0, 0.9), (0.8, 1.1)] {
            check_stretch(law, l1, l2);
        }
    }
    // Free uniaxial stretch: T2 = 0 exactly when l2 = l1^-1/2.
    for law in LAWS {
        for l in [1.1f64, 2.0, 5.0] {
            assert!(tension(law, 1.0 / l.sqrt(), l).abs() < 1e-14);
            assert!(uniaxial_tension(law, l) > 0.0);
        }
    }
    // Neo-Hookean closed form: T1 = l1^2 - 1/l1 for the free uniaxial stretch... in units
    // of G: T1 = 1/(l1 l2) (l1^2 - 1/(l1 l2)^2) with l2 = l1^-1/2 gives l1^1.5 - l1^-1.5.
    for l in [1.2f64, 2.0, 4.0] {
        let t = uniaxial_tension(Law::NeoHookean, l);
        assert!((t - (l.powf(1.5) - l.powf(-1.5))).abs() < 1e-12);
    }
    // Yeoh stiffening: at l = 7 the c = 1e-4 sheet is several times stiffer than neo-Hookean.
    let r = uniaxial_tension(Law::Yeoh { c: 1e-4 }, 7.0) / uniaxial_tension(Law::NeoHookean, 7.0);
    assert!(r > 2.0 && r < 20.0, "{r}");
}

#[test]
fn small_strain_moduli() {
    // Shear modulus G = 1: simple shear gamma gives W = gamma^2 / 2; area modulus 3 G:
    // equibiaxial l = 1 + eps gives W = K alpha^2 / 2 with alpha = 2 eps, K = 3.
    let mesh = Mesh::square(4).unwrap();
    for law in LAWS {
        let m = Membrane::new(&mesh, law).unwrap();
        let g = 1e-4;
        let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [p[0] + g * p[1], p[1], 0.0]).collect();
        let w = m.energy(&x).unwrap() / 4.0;
        assert!((w / (0.5 * g * g) - 1.0).abs() < 1e-3, "{law:?}: shear {w}");
        let eps = 1e-4;
        let x: Vec<Vec3> = mesh.nodes.iter().map(|p| [(1.0 + eps) * p[0], (1.0 + eps) * p[1], 0.0]).collect();
        let w = m.energy(&x).unwrap() / 4.0;
        assert!((w / (0.5 * 3.0 * (2.0 * eps) * (2.0 * eps)) - 1.0).abs() < 1e-3, "{law:?}: area {w}");
    }
}

#[test]
fn bending_force_is_minus_the_energy_gradient() {
    let mesh = Mesh::disc(4).unwrap();
    let k_b = 0.37;
    let b = Bending::new(&mesh, k_b);
    for (seed, noise) in [(1u64, 0.02), (2, 0.1), (3, 0.3)] {
        let x = deform(&mesh.nodes, seed, noise);
        let mut f = vec![[0.0; 3]; x.len()];
        let e = b.add_forces(&x, &mut f);
        assert!(e > 0.0);
        assert!((e - b.energy(&x)).abs() < 1e-14 * e);
        fd_check(&|y| b.energy(y), &f, &x, &(0..x.len()).collect::<Vec<_>>(), 1e-7);
        // Net force and torque.
        let scale: f64 = f.iter().map(|v| v[0].abs() + v[1].abs() + v[2].abs()).sum();
        let (mut sf, mut st) = ([0.0; 3], [0.0; 3]);
        for (p, v) in x.iter().zip(&f) {
            for d in 0..3 {
                sf[d] += v[d];
            }
            st[0] += p[1] * v[2] - p[2] * v[1];
            st[1] += p[2] * v[0] - p[0] * v[2];
            st[2] += p[0] * v[1] - p[1] * v[0];
        }
        assert!(sf.iter().chain(&st).all(|v| v.abs() < 1e-13 * scale), "{sf:?} {st:?}");
    }
    // Near-flat: the force is smooth through t = 0 (linear in the small out-of-plane bump).
    let bump = |a: f64| -> Vec<Vec3> {
        mesh.nodes.iter().map(|p| [p[0], p[1], a * (1.0 - p[0] * p[0] - p[1] * p[1])]).collect()
    };
    let f_of = |a: f64| {
        let mut f = vec![[0.0; 3]; mesh.nodes.len()];
        b.add_forces(&bump(a), &mut f);
        f
    };
    let (f1, f2) = (f_of(1e-6), f_of(2e-6));
    for (u, v) in f1.iter().zip(&f2) {
        assert!((2.0 * u[2] - v[2]).abs() < 1e-6 * v[2].abs().max(1e-12), "{u:?} {v:?}");
        assert!(u.iter().all(|c| c.is_finite()));
    }
}

#[test]
fn single_hinge_energy_and_kb() {
    // Two unit right triangles folded by angle theta about the shared edge along y.
    let k_b = 2.0;
    for theta in [0.0f64, 0.1, 1.0, 2.5, 3.0] {
        let (s, c) = theta.sin_cos();
        let x2 = [0.0, 0.0, 0.0];
        let x3 = [0.0, 1.0, 0.0];
        // Triangle (1,2,3) with x1 at -x: normal (x21 x x31) = +z... fold the wing 4.
        let x1 = [-1.0, 0.0, 0.0];
        let x4 = [c, 0.5, s];
        let e = hinge_energy(k_b, x1, x2, x3, x4);
        assert!((e - k_b * (1.0 - theta.cos())).abs() < 1e-14, "theta {theta}: {e}");
        let (f, e2) = hinge_forces(k_b, x1, x2, x3, x4);
        assert!((e - e2).abs() < 1e-15);
        assert!(f.iter().flatten().all(|v| v.is_finite()));
    }
    let kb = kb_from_bending_modulus(1e-3);
    assert!((kb - 1.5 * 3f64.sqrt() * 1e-3).abs() < 1e-18);
    assert!((kb - 2.598e-3).abs() < 1e-6);
}

#[test]
fn element_errors_name_the_triangle() {
    let mesh = Mesh::square(4).unwrap();
    let m = Membrane::new(&mesh, Law::NeoHookean).unwrap();
    // Collapse triangle 5 onto a line: degenerate.
    let t = mesh.tris[5];
    let mut x = mesh.nodes.clone();
    x[t[2]] = [(x[t[0]][0] + x[t[1]][0]) / 2.0, (x[t[0]][1] + x[t[1]][1]) / 2.0, 0.0];
    let mut out = vec![[1.0; 3]; x.len()];
    let err = m.add_forces(&x, &mut out).unwrap_err();
    let first = mesh.tris.iter().position(|u| u.contains(&t[2])).unwrap();
    match &err {
        ElementError::Degenerate { tri, .. } => assert!(*tri <= 5 && *tri >= first, "{err}"),
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("triangle") && err.to_string().contains("degenerate"));
    assert!(out.iter().flatten().all(|v| *v == 1.0), "out must be untouched on error");
    assert!(m.energy(&x).is_err());
    // NaN.
    let mut x = mesh.nodes.clone();
    x[12][1] = f64::NAN;
    let err = m.add_forces(&x, &mut out).unwrap_err();
    assert!(matches!(err, ElementError::NonFinite { .. }), "{err}");
    assert!(err.to_string().contains("non-finite"));
    // Wrong length.
    assert!(matches!(m.energy(&x[..5]), Err(ElementError::Length { .. })));
    // A sharp fold along x = 0 (dihedral 150 degrees) is allowed.
    let fold = 150f64.to_radians();
    let x: Vec<Vec3> = mesh
        .nodes
        .iter()
        .map(|p| if p[0] <= 0.0 { *p } else { [p[0] * fold.cos(), p[1], p[0] * fold.sin()] })
        .collect();
    m.add_forces(&x, &mut vec![[0.0; 3]; x.len()]).unwrap();
    // Inverted: a triangle folded over all its neighbours. Fold the three flaps of a
    // 4-triangle patch onto the central triangle.
    let patch = Mesh {
        nodes: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.5, -0.5, 0.0],
            [0.8, 0.8, 0.0],
            [-0.5, 0.5, 0.0],
        ],
        tris: vec![[0, 1, 2], [0, 3, 1], [1, 4, 2], [2, 5, 0]],
    };
    patch.validate().unwrap();
    let m = Membrane::new(&patch, Law::NeoHookean).unwrap();
    let mut x = patch.nodes.clone();
    x[3] = [0.5, 0.3, 0.0]; // reflected into the central triangle
    x[4] = [0.2, 0.2, 0.0];
    x[5] = [0.3, 0.5, 0.0];
    let err = m.energy(&x).unwrap_err();
    assert!(matches!(err, ElementError::Inverted { tri: 0, .. }), "{err}");
    assert!(m.add_forces(&x, &mut [[0.0; 3]; 6]).is_err());
    let mut m2 = m.clone();
    m2.set_inversion_check(false);
    m2.energy(&x).unwrap();
    // Only one flap folded: the flap is against its only neighbour, so it is reported.
    let mut x = patch.nodes.clone();
    x[3] = [0.5, 0.3, 0.0];
    let err = m.energy(&x).unwrap_err();
    assert!(matches!(err, ElementError::Inverted { tri: 1, .. }), "{err}");
    // Bad Yeoh coefficient.
    assert!(Membrane::new(&patch, Law::Yeoh { c: -1.0 }).is_err());
    assert!(Membrane::new(&patch, Law::Yeoh { c: f64::NAN }).is_err());
}

#[test]
fn results_are_bitwise_identical_for_any_thread_count() {
    let mesh = Mesh::disc(40).unwrap(); // 6400 triangles: several chunks
    let x = deform(&mesh.nodes, 99, 0.01);
    let m = Membrane::new(&mesh, Law::Yeoh { c: 1e-4 }).unwrap();
    let b = Bending::new(&mesh, 1e-3);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut f = vec![[0.0; 3]; x.len()];
            let e = m.add_forces(&x, &mut f).unwrap();
            let eb = b.add_forces(&x, &mut f);
            (f, e, eb, m.energy(&x).unwrap(), b.energy(&x), m.stretches(&x))
        })
    };
    let r1 = run(1);
    for t in [2, 3, 5, 8] {
        let r = run(t);
        assert!(
            r.0.iter().zip(&r1.0).all(|(a, b)| a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits())),
            "{t} threads"
        );
        assert_eq!(r.1.to_bits(), r1.1.to_bits());
        assert_eq!(r.2.to_bits(), r1.2.to_bits());
        assert_eq!(r.3.to_bits(), r1.3.to_bits());
        assert_eq!(r.4.to_bits(), r1.4.to_bits());
        assert_eq!(r.5, r1.5);
    }
    // Concurrent use of one Membrane from several threads (scratch buffer busy) still works.
    let results: Vec<f64> = (0..4usize)
        .map(|_| x.clone())
        .collect::<Vec<_>>()
        .iter()
        .map(|y| {
            let mut f = vec![[0.0; 3]; y.len()];
            m.add_forces(y, &mut f).unwrap()
        })
        .collect();
    assert!(results.iter().all(|e| e.to_bits() == r1.1.to_bits()));
    std::thread::scope(|s| {
        let hs: Vec<_> = (0..3)
            .map(|_| {
                s.spawn(|| {
                    let mut f = vec![[0.0; 3]; x.len()];
                    let e = m.add_forces(&x, &mut f).unwrap();
                    (e, f)
                })
            })
            .collect();
        for h in hs {
            let (e, _) = h.join().unwrap();
            assert_eq!(e.to_bits(), r1.1.to_bits());
        }
    });
}

/// Timing on a 1e6-node disc: `cargo test --release --test elastic -- --ignored --nocapture`.
#[test]
#[ignore]
fn perf_large_mesh() {
    let t = std::time::Instant::now();
    let mesh = Mesh::disc(700).unwrap();
    println!("mesh {} nodes {} tris: {:.3} s", mesh.nodes.len(), mesh.tris.len(), t.elapsed().as_secs_f64());
    let t = std::time::Instant::now();
    mesh.validate().unwrap();
    println!("validate {:.3} s", t.elapsed().as_secs_f64());
    let t = std::time::Instant::now();
    println!("l_min {} in {:.3} s", mesh.l_min(), t.elapsed().as_secs_f64());
    let t = std::time::Instant::now();
    let m = Membrane::new(&mesh, Law::Yeoh { c: 1e-4 }).unwrap();
    let b = Bending::new(&mesh, 1e-3);
    println!("setup {:.3} s", t.elapsed().as_secs_f64());
    let x = deform(&mesh.nodes, 1, 1e-5);
    let mut f = vec![[0.0; 3]; x.len()];
    for _ in 0..2 {
        let t = std::time::Instant::now();
        m.add_forces(&x, &mut f).unwrap();
        let tm = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        b.add_forces(&x, &mut f);
        println!(
            "membrane {:.4} s, bending {:.4} s ({} threads)",
            tm,
            t.elapsed().as_secs_f64(),
            rayon::current_num_threads()
        );
    }
}
