//! Property-based tests of every parser (issue 11): scene TOML and `--set`, Gmsh, OBJ, npy and
//! checkpoints. No input may panic, and every error names the file (or the `--set` key) and
//! the problem. The case count is bounded (64 per property; `PROPTEST_CASES` overrides) so
//! that CI stays fast.

use lamina::io::folder::{read_checkpoint, validate_checkpoint};
use lamina::model::mesh::{Mesh, Shape};
use lamina::scene::Scene;
use proptest::prelude::*;
use std::path::PathBuf;

fn cases() -> ProptestConfig {
    let n = std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(64);
    ProptestConfig { cases: n, failure_persistence: None, ..ProptestConfig::default() }
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-prop-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A file whose name is unique per call.
fn file(ext: &str, bytes: &[u8]) -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    let p = dir().join(format!("case{}.{ext}", N.fetch_add(1, Ordering::SeqCst)));
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Mutate a valid text: replace, delete or insert a few bytes / tokens.
fn mutated(base: String) -> impl Strategy<Value = String> {
    let len = base.len().max(1);
    prop::collection::vec((0..len, 0u8..5, any::<u8>(), "[ -~]{0,8}", any::<u64>()), 1..6).prop_map(move |edits| {
        let mut b = base.clone().into_bytes();
        for (pos, kind, byte, s, big) in edits {
            let pos = pos.min(b.len());
            match kind {
                // a number (a count, an index) replaced by an arbitrary one, up to 2^64 - 1
                4 => {
                    let start = b[..pos].iter().rposition(|c| c.is_ascii_whitespace()).map(|i| i + 1).unwrap_or(0);
                    let end = b[pos..].iter().position(|c| c.is_ascii_whitespace()).map(|i| pos + i).unwrap_or(b.len());
                    b.splice(start..end, big.to_string().into_bytes());
                }
                0 if pos < b.len() => b[pos] = byte,
                1 if pos < b.len() => {
                    b.remove(pos);
                }
                2 => {
                    for (k, c) in s.bytes().enumerate() {
                        b.insert((pos + k).min(b.len()), c);
                    }
                }
                _ => b.truncate(pos),
            }
        }
        String::from_utf8_lossy(&b).into_owned()
    })
}

const SCENE: &str = "name = \"x\"\nca = 0.3\nkb = 1e-3\n[sheet]\nshape = \"disc\"\nresolution = 5\n[init]\nstretch = [1.0, 1.0, 1.0]\nnoise = 0.0\n[flow]\nkind = \"planar\"\n[hydro]\nkernel = \"regularized\"\ntol = 1e-6\n[time]\nmethod = \"bs32\"\nrtol = 1e-6\n[stop]\nt_max = 3.0\n[output]\nevery = 0.05\n";

fn scene_keys() -> impl Strategy<Value = String> {
    prop::sample::select(vec![
        "ca",
        "c",
        "kb",
        "name",
        "sheet.shape",
        "sheet.resolution",
        "sheet.mesh",
        "sheet.min_edge_ratio",
        "init.stretch",
        "init.rotate",
        "init.noise",
        "init.seed",
        "init.from",
        "flow.kind",
        "flow.rate",
        "hydro.kernel",
        "hydro.kappa",
        "hydro.tol",
        "hydro.backend",
        "time.method",
        "time.dt",
        "time.h_init",
        "stop.t_max",
        "stop.max_stretch",
        "output.every",
        "output.checkpoint_every",
        "ca.x",
        "sheet",
        "bogus.key",
        "time",
    ])
    .prop_map(String::from)
}

fn values() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
        "[ -~]{0,12}",
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("[1, 2]".to_string()),
        Just("[1e400, 1, 1]".to_string()),
        Just("{a = 1}".to_string()),
        Just("\"fmm\"".to_string()),
        Just("true".to_string()),
    ]
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn scene_text_never_panics_and_errors_name_the_file(text in mutated(SCENE.to_string())) {
        if let Err(e) = Scene::from_toml_str(&text, "mutant.toml", &[]) {
            let m = e.to_string();
            prop_assert!(m.contains("mutant.toml"), "{m}");
        }
    }

    #[test]
    fn scene_files_never_panic(text in mutated(SCENE.to_string())) {
        let p = file("toml", text.as_bytes());
        if let Err(e) = Scene::from_file(&p, &[]) {
            let m = format!("{e:#}");
            prop_assert!(m.contains(&*p.to_string_lossy()), "{m}");
        }
    }

    #[test]
    fn overrides_never_panic_and_errors_name_the_override(key in scene_keys(), value in values(), raw in "[ -~]{0,20}") {
        for o in [format!("{key}={value}"), raw.clone()] {
            if let Err(e) = Scene::from_toml_str(SCENE, "base.toml", std::slice::from_ref(&o)) {
                let m = e.to_string();
                prop_assert!(m.contains("--set") || m.contains("base.toml"), "{o}: {m}");
            }
        }
    }

    #[test]
    fn gmsh_never_panics_and_errors_name_the_file(text in mutated(gmsh_text())) {
        let p = file("msh", text.as_bytes());
        if let Err(e) = Mesh::from_file(&p) {
            let m = e.to_string();
            prop_assert!(m.contains(&*p.to_string_lossy()), "{m}");
        }
    }

    #[test]
    fn obj_never_panics_and_errors_name_the_file(text in mutated(obj_text())) {
        let p = file("obj", text.as_bytes());
        if let Err(e) = Mesh::from_file(&p) {
            let m = e.to_string();
            prop_assert!(m.contains(&*p.to_string_lossy()), "{m}");
        }
    }

    #[test]
    fn npy_never_panics_and_errors_name_the_file(
        edits in prop::collection::vec((0usize..200, any::<u8>()), 0..8),
        cut in 0usize..300,
        shape in prop_oneof![Just("(4, 3)".to_string()), any::<u64>().prop_map(|n| format!("({n}, 3)")),
                             (any::<u32>(), any::<u32>()).prop_map(|(a, b)| format!("({a}, {b}, 3)")), "[ -~]{0,10}"],
    ) {
        let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) & 63 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(header.len() as u16).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        for i in 0..12 {
            b.extend_from_slice(&(i as f64).to_le_bytes());
        }
        for (pos, byte) in edits {
            let n = b.len();
            b[pos % n] = byte;
        }
        if cut < b.len() && cut % 3 == 0 {
            b.truncate(cut);
        }
        let p = file("npy", &b);
        match lamina::io::npy::read_vec3(&p) {
            Ok(v) => prop_assert!(v.len() * 24 <= b.len()),
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.contains(&*p.to_string_lossy()), "{m}");
            }
        }
    }

    #[test]
    fn checkpoints_never_panic_and_errors_name_the_file(text in mutated(checkpoint_text())) {
        let p = file("json", text.as_bytes());
        match read_checkpoint(&p) {
            Ok(ck) => {
                if let Err(e) = validate_checkpoint(&ck, &p, 3) {
                    let m = e.to_string();
                    prop_assert!(m.contains(&*p.to_string_lossy()), "{m}");
                }
            }
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.contains(&*p.to_string_lossy()), "{m}");
            }
        }
    }
}

fn gmsh_text() -> String {
    let d = dir().join("base.msh");
    Mesh::generate(Shape::Disc, 1).unwrap().write_msh(&d).unwrap();
    std::fs::read_to_string(d).unwrap()
}

fn obj_text() -> String {
    let d = dir().join("base.obj");
    Mesh::generate(Shape::Disc, 1).unwrap().write_obj(&d).unwrap();
    std::fs::read_to_string(d).unwrap()
}

fn checkpoint_text() -> String {
    r#"{"format":"lamina-checkpoint","version":1,"scene_hash":"0","mesh_hash":"0","t":0.5,"steps":10,"rejected_steps":0,"h":0.01,"err_prev":0.001,"next_row":11,"next_frame":2,"next_checkpoint":1,"frames":[[0.0,"frames/frame_00000.vtp"],[0.5,"frames/frame_00001.vtp"]],"l_history":[[0.5,2.0]],"finished":true,"x":[[0.0,0.0,0.0],[1.0,0.0,0.0],[0.0,1.0,0.0]],"t_out":0.5,"prev":[0.49,[[0.0,0.0,0.0],[1.0,0.0,0.0],[0.0,1.0,0.0]]]}"#.to_string()
}
