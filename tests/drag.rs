//! The rigid-disc drags (`lamina::model::rigid`, `lamina bench drag`) against the exact Stokes
//! values, broadside 16 and edgewise 32/3 (eta = a = U = 1), on small meshes under the scene's
//! blob rule (kappa l_min = 2.1842). Full series: `validation/drag`.

use lamina::kernels::KernelSpec;
use lamina::model::mesh::Mesh;
use lamina::model::rigid::{sheet_drags, solve_rigid_translation, DISC_BROADSIDE, DISC_EDGEWISE};
use lamina::scene::KAPPA_LMIN;

fn rule_drags(rings: usize) -> (f64, f64) {
    let mesh = Mesh::disc(rings).unwrap();
    let d = sheet_drags(&mesh, KernelSpec::Regularized { kappa: KAPPA_LMIN / mesh.l_min() }).unwrap();
    assert!(d.residual_broadside < 1e-9 && d.residual_edgewise < 1e-9, "{d:?}");
    (d.broadside / DISC_BROADSIDE - 1.0, d.edgewise / DISC_EDGEWISE - 1.0)
}

/// Within a few percent at 10 rings, and both errors smaller on 10 rings than on 6 (the
/// discretization converges towards the exact drags; measured -3.84% and +1.96% at 10 rings,
/// validation/drag).
#[test]
fn disc_drags_converge_to_the_exact_values() {
    let (b6, e6) = rule_drags(6);
    let (b10, e10) = rule_drags(10);
    assert!(b10.abs() < 0.045, "broadside error at 10 rings {b10}");
    assert!(e10.abs() < 0.025, "edgewise error at 10 rings {e10}");
    assert!(b10.abs() < 0.85 * b6.abs(), "broadside error 6 -> 10 rings: {b6} -> {b10}");
    assert!(e10.abs() < 0.85 * e6.abs(), "edgewise error 6 -> 10 rings: {e6} -> {e10}");
}

/// The solve's symmetries: a velocity along -x gives the opposite forces, a velocity along y
/// the edgewise drag along y (the disc mesh has the square's symmetry), and the drag is parallel
/// to the velocity.
#[test]
fn rigid_translation_symmetries() {
    let mesh = Mesh::disc(5).unwrap();
    let k = KernelSpec::Regularized { kappa: KAPPA_LMIN * 5.0 };
    let x = solve_rigid_translation(k, &mesh.nodes, [1.0, 0.0, 0.0]).unwrap();
    let mx = solve_rigid_translation(k, &mesh.nodes, [-1.0, 0.0, 0.0]).unwrap();
    let y = solve_rigid_translation(k, &mesh.nodes, [0.0, 1.0, 0.0]).unwrap();
    for (a, b) in x.forces.iter().zip(&mx.forces) {
        for c in 0..3 {
            assert!((a[c] + b[c]).abs() < 1e-12 * x.drag[0], "{a:?} {b:?}");
        }
    }
    assert!((x.drag[0] - y.drag[1]).abs() < 1e-10 * x.drag[0], "{:?} {:?}", x.drag, y.drag);
    assert!(x.drag[1].abs() < 1e-10 * x.drag[0] && x.drag[2] == 0.0, "{:?}", x.drag);
}

/// `lamina bench drag` writes one row per resolution with the errors against the exact values
/// and the observed orders, and refuses a bad resolution before any solve.
#[test]
fn bench_drag_cli_writes_the_series() {
    let d = std::env::temp_dir().join(format!("lamina-drag-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let out = d.join("drag.csv");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["bench", "drag", "--resolutions", "4,6", "--threads", "1", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    let head: Vec<&str> = lines[0].split(',').collect();
    let col = |row: &str, name: &str| -> String {
        let i = head.iter().position(|h| *h == name).unwrap();
        row.split(',').nth(i).unwrap().to_string()
    };
    assert_eq!(col(lines[1], "nodes"), "41");
    let (b4, b6) = (col(lines[1], "broadside_rel_err"), col(lines[2], "broadside_rel_err"));
    let (b4, b6): (f64, f64) = (b4.parse().unwrap(), b6.parse().unwrap());
    let (lib, _) = rule_drags(6);
    assert_eq!(b6, lib, "CLI and library agree to the last digit");
    assert!(b6.abs() < b4.abs(), "{b4} {b6}");
    assert!(col(lines[1], "broadside_order").is_empty());
    let p: f64 = col(lines[2], "broadside_order").parse().unwrap();
    assert!((p - (b4 / b6).ln() / (6.0f64 / 4.0).ln()).abs() < 1e-12, "{p}");
    // a fixed kappa is written as given
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["bench", "drag", "--resolutions", "3", "--kappa", "9.5", "--threads", "1", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(std::fs::read_to_string(&out).unwrap().lines().nth(1).unwrap().contains(",9.5,"));
    // bad input
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["bench", "drag", "--resolutions", "4,0", "-o"])
        .arg(d.join("bad.csv"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--resolutions") && e.contains("disc 0"), "{e}");
    assert!(!d.join("bad.csv").exists() && !d.join("bad.csv.partial").exists());
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["bench", "drag", "--kappa=-2", "-o"])
        .arg(d.join("bad.csv"))
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--kappa"));
    std::fs::remove_dir_all(&d).ok();
}

/// One node: `F = U / m0` exactly (the self term alone).
#[test]
fn one_node_is_the_self_term() {
    let k = 20.0;
    let m0 = k / (2.0 * std::f64::consts::PI.powf(1.5));
    let r = solve_rigid_translation(KernelSpec::Regularized { kappa: k }, &[[0.3, 0.0, 0.0]], [0.0, 0.0, 2.0]).unwrap();
    assert!((r.drag[2] - 2.0 / m0).abs() < 1e-12 * (2.0 / m0), "{:?}", r.drag);
    assert_eq!(r.drag[0], 0.0);
}

/// The flat block solve equals the full 3N solve of the same nodes lifted slightly out of
/// plane in one node (which forces the full path), to the size of the lift's effect.
#[test]
fn flat_blocks_agree_with_the_full_solve() {
    let mesh = Mesh::disc(3).unwrap();
    let kernel = KernelSpec::Regularized { kappa: 2.1842 * 3.0 };
    let u = [0.6, -0.3, 0.8];
    let flat = solve_rigid_translation(kernel, &mesh.nodes, u).unwrap();
    let mut x = mesh.nodes.clone();
    x[5][2] = 1e-9;
    let full = solve_rigid_translation(kernel, &x, u).unwrap();
    for k in 0..3 {
        assert!((flat.drag[k] - full.drag[k]).abs() < 1e-6 * flat.drag[k].abs().max(1.0), "{k}: {flat:?} {full:?}");
    }
    assert!(flat.residual < 1e-10 && full.residual < 1e-10, "{} {}", flat.residual, full.residual);
}

#[test]
fn bad_input_is_refused() {
    let x = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]];
    let e = solve_rigid_translation(KernelSpec::Oseen, &x, [1.0, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("self term"), "{e}");
    let e = solve_rigid_translation(KernelSpec::Regularized { kappa: 10.0 }, &[], [1.0, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("no nodes"), "{e}");
    let e = solve_rigid_translation(KernelSpec::Regularized { kappa: 10.0 }, &[[f64::NAN, 0.0, 0.0]], [1.0, 0.0, 0.0])
        .unwrap_err();
    assert!(e.to_string().contains("node 0"), "{e}");
    let e = solve_rigid_translation(KernelSpec::Regularized { kappa: 10.0 }, &x, [0.0; 3]).unwrap_err();
    assert!(e.to_string().contains("velocity"), "{e}");
    let e = solve_rigid_translation(KernelSpec::Regularized { kappa: -1.0 }, &x, [1.0, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("kappa"), "{e}");
}
