//! Scenes: defaults, documentation, unknown keys, bad values, overrides, resolution, hashing.

use lamina::model::flow::FlowKind;
use lamina::model::mesh::Shape;
use lamina::scene::{KernelKind, Method, Scene, SceneError, KAPPA_LMIN};

fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::from_toml_str(text, "test.toml", &[])
}

fn parse_set(text: &str, sets: &[&str]) -> Result<Scene, SceneError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::from_toml_str(text, "test.toml", &sets)
}

#[test]
fn empty_scene_is_the_default() {
    assert_eq!(parse("").unwrap(), Scene::default());
    let d = Scene::default();
    assert_eq!(d.ca, 0.2);
    assert_eq!(d.c, 0.0);
    assert_eq!(d.kb, 1e-3);
    assert_eq!(d.sheet.shape, Shape::Disc);
    assert_eq!(d.flow.kind, FlowKind::Planar);
    assert_eq!(d.hydro.kernel, KernelKind::Regularized);
    assert_eq!(d.hydro.kappa_lmin, KAPPA_LMIN);
    assert_eq!(d.time.method, Method::Bs32);
}

/// The key reference (`lamina::scene::KEYS`, `lamina scene keys`) names every key of a scene,
/// once, in file order, with the code's default; every key it names is a real key; and
/// `docs/scene-keys.md` is exactly its Markdown (regenerate with `lamina scene keys --markdown -o
/// docs/scene-keys.md`).
#[test]
fn key_reference_matches_the_code_and_the_docs() {
    use lamina::scene::{key_default, keys_markdown, KEYS};
    use std::collections::BTreeSet;
    fn leaves(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match v {
                toml::Value::Table(t) => leaves(t, &key, out),
                _ => out.push(key),
            }
        }
    }
    let mut default_keys = Vec::new();
    leaves(&toml::Table::try_from(Scene::default()).unwrap(), "", &mut default_keys);
    let documented: Vec<&str> = KEYS.iter().map(|d| d.key).collect();
    assert_eq!(documented.iter().collect::<BTreeSet<_>>().len(), documented.len(), "a key listed twice");
    for k in &default_keys {
        let d = KEYS.iter().find(|d| d.key == k).unwrap_or_else(|| panic!("scene key {k} is not in KEYS"));
        assert!(d.absent.is_none(), "{k} is in Scene::default(): its default must come from the code");
        // the documented default, set explicitly, gives the default scene
        let s = parse_set("", &[&format!("{k}={}", key_default(d))]).unwrap();
        assert_eq!(s, Scene::default(), "{k} = {}", key_default(d));
    }
    // the optional keys (absent from the default) are keys too: a scene setting each parses as TOML
    for d in KEYS.iter().filter(|d| d.absent.is_some()) {
        let (sec, key) = d.key.split_once('.').unwrap();
        let value = match d.key {
            "sheet.mesh" | "init.from" => "\"x\"",
            "init.allow_unfinished" => "true",
            "sheet.resolution" => "10",
            _ => "0.5",
        };
        let text = format!("[{sec}]\n{key} = {value}\n");
        let r: Result<Scene, _> = toml::from_str(&text);
        r.unwrap_or_else(|e| panic!("{}: not a scene key: {e}", d.key));
        assert!(!d.meaning.is_empty() && !d.absent.unwrap().is_empty());
    }
    // in file order: the sections as the struct has them
    let order: Vec<&str> = KEYS.iter().map(|d| d.key.split_once('.').map(|(s, _)| s).unwrap_or("")).collect();
    let mut sections: Vec<&str> = order.clone();
    sections.dedup();
    assert_eq!(sections, ["", "sheet", "init", "flow", "hydro", "time", "stop", "output"]);
    let docs = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/scene-keys.md")).unwrap();
    assert_eq!(
        docs,
        keys_markdown(),
        "docs/scene-keys.md is stale: lamina scene keys --markdown -o docs/scene-keys.md"
    );
}

#[test]
fn unknown_keys_are_errors() {
    for (text, key) in [
        ("cax = 0.3", "cax"),
        ("[flow]\nkind = \"planar\"\nstrain = 1.0", "strain"),
        ("[sheet]\nshap = \"disc\"", "shap"),
        ("[nonsense]\na = 1", "nonsense"),
        ("[time]\nmethod = \"rk4\"\nstep = 0.1", "step"),
    ] {
        let e = parse(text).unwrap_err().to_string();
        assert!(e.contains("unknown field") && e.contains(key), "{text:?}: {e}");
        assert!(e.starts_with("test.toml"), "message names the file: {e}");
    }
}

#[test]
fn unknown_enum_values_are_errors() {
    let e = parse("[flow]\nkind = \"elongational\"").unwrap_err().to_string();
    assert!(e.contains("elongational") && e.contains("planar"), "{e}");
    let e = parse("[hydro]\nkernel = \"stokeslet\"").unwrap_err().to_string();
    assert!(e.contains("stokeslet"), "{e}");
    let e = parse("[time]\nmethod = \"euler\"").unwrap_err().to_string();
    assert!(e.contains("euler"), "{e}");
}

#[test]
fn oseen_kernel_is_refused_by_a_scene_with_the_reason() {
    // the one kernel enum names oseen (for `lamina eval`), but a sheet needs a self mobility
    let e = parse("[hydro]\nkernel = \"oseen\"").unwrap_err().to_string();
    assert!(e.contains("hydro.kernel") && e.contains("self mobility"), "{e}");
    assert!(parse("[hydro]\nkernel = \"brinkman\"").is_ok());
}

#[test]
fn malformed_toml_is_an_error_with_a_position() {
    let e = parse("ca = 0.2\n[flow\nkind = 1").unwrap_err();
    assert!(matches!(e, SceneError::Parse { .. }));
    let msg = e.to_string();
    assert!(msg.contains("line 2") || msg.contains("2:"), "{msg}");
    let e = parse("ca = \"fast\"").unwrap_err().to_string();
    assert!(e.contains("ca") || e.contains("invalid type"), "{e}");
}

#[test]
fn out_of_range_values_are_errors_naming_the_key() {
    for (text, key) in [
        ("ca = -0.1", "ca"),
        ("ca = 0.0", "ca"),
        ("ca = nan", "ca"),
        ("c = -1e-5", "c"),
        ("kb = -1", "kb"),
        ("[sheet]\nresolution = 0", "sheet.resolution"),
        ("[flow]\nrate = 0", "flow.rate"),
        ("[hydro]\nkappa = -3", "hydro.kappa"),
        ("[hydro]\nalpha = 0", "hydro.alpha"),
        ("[hydro]\ntol = 0.5", "hydro.tol"),
        ("[hydro]\ntol = 0", "hydro.tol"),
        ("[time]\ndt = 0", "time.dt"),
        ("[time]\nrtol = -1", "time.rtol"),
        ("[stop]\nt_max = -1", "stop.t_max"),
        ("[stop]\nmax_stretch = 1.0", "stop.max_stretch"),
        ("[output]\nevery = 0", "output.every"),
        ("[init]\nstretch = [1.0, 0.0, 1.0]", "init.stretch"),
    ] {
        let e = parse(text).unwrap_err();
        assert!(matches!(e, SceneError::Invalid(_)), "{text}: {e}");
        assert!(e.to_string().contains(key), "{text}: {e}");
    }
    let e = parse("[sheet]\nresolution = -3").unwrap_err().to_string();
    assert!(e.contains("resolution") || e.contains("invalid value"), "{e}");
}

#[test]
fn overrides_apply_and_are_checked() {
    let s = parse_set(
        "ca = 0.1",
        &[
            "ca=0.3",
            "flow.kind=biaxial",
            "hydro.kernel = brinkman",
            "hydro.alpha=10",
            "sheet.resolution=6",
            "init.rotate=[90, 0, 0]",
            "time.method=\"dp54\"",
            "name=sweep point 3",
        ],
    )
    .unwrap();
    assert_eq!(s.ca, 0.3);
    assert_eq!(s.flow.kind, FlowKind::Biaxial);
    assert_eq!(s.hydro.kernel, KernelKind::Brinkman);
    assert_eq!(s.hydro.alpha, 10.0);
    assert_eq!(s.sheet.resolution, Some(6));
    assert_eq!(s.init.rotate, [90.0, 0.0, 0.0]);
    assert_eq!(s.time.method, Method::Dp54);
    assert_eq!(s.name, "sweep point 3");

    let e = parse_set("", &["cq=0.3"]).unwrap_err().to_string();
    assert!(e.contains("unknown field") && e.contains("cq"), "{e}");
    let e = parse_set("", &["ca"]).unwrap_err().to_string();
    assert!(e.contains("KEY=VALUE"), "{e}");
    let e = parse_set("ca = 0.1", &["ca.x=1"]).unwrap_err().to_string();
    assert!(e.contains("not a section"), "{e}");
    let e = parse_set("", &["ca.x=1"]).unwrap_err().to_string();
    assert!(e.contains("invalid type") && e.contains("ca"), "{e}");
    let e = parse_set("", &["ca=-2"]).unwrap_err().to_string();
    assert!(e.contains("ca must be"), "{e}");
    let e = parse_set("", &["flow.kind=sideways"]).unwrap_err().to_string();
    assert!(e.contains("sideways"), "{e}");
}

/// One default scene (issue 24 item 7): no scene file and an empty one give the same scene,
/// resolved on the same mesh, written as the same text.
#[test]
fn builtin_scene_is_the_empty_scene() {
    let b = Scene::builtin(&[]).unwrap();
    let e = parse("").unwrap();
    assert_eq!(b, e);
    assert_eq!(b.name, e.name);
    let l = |s: &Scene| s.build_mesh().unwrap().l_min();
    let (mut rb, mut re) = (b.clone(), e.clone());
    rb.resolve(l(&b));
    re.resolve(l(&e));
    assert_eq!(rb, re);
    assert_eq!(rb.sheet.resolution, Some(20));
    assert_eq!(rb.hydro.kappa, re.hydro.kappa);
    assert_eq!(rb.trajectory_hash(), re.trajectory_hash());
    assert_eq!(rb.to_toml(), re.to_toml());
    let s = Scene::builtin(&["ca=0.3".to_string()]).unwrap();
    assert_eq!(s.ca, 0.3);
}

#[test]
fn resolve_fills_kappa_dt_and_resolution() {
    let mut s = parse("ca = 0.2").unwrap();
    s.resolve(0.05);
    assert_eq!(s.sheet.resolution, Some(20));
    assert!((s.hydro.kappa.unwrap() - KAPPA_LMIN / 0.05).abs() < 1e-12);
    // 0.1 * 0.2 * 0.05 = 1e-3, capped at 5e-4
    assert_eq!(s.time.dt, Some(5e-4));
    let mut s = parse("ca = 0.01").unwrap();
    s.resolve(0.05);
    assert!((s.time.dt.unwrap() - 0.1 * 0.01 * 0.05).abs() < 1e-15);
    // explicit values win
    let mut s = parse("[hydro]\nkappa = 7.0\n[time]\ndt = 1e-3").unwrap();
    s.resolve(0.05);
    assert_eq!(s.hydro.kappa, Some(7.0));
    assert_eq!(s.time.dt, Some(1e-3));
    // Brinkman: the self term takes the scene's kappa
    let mut s = parse("[hydro]\nkernel = \"brinkman\"\nalpha = 5.0").unwrap();
    s.resolve(0.1);
    match s.kernel() {
        lamina::kernels::KernelSpec::Brinkman { alpha, self_kappa } => {
            assert_eq!(alpha, 5.0);
            assert!((self_kappa - KAPPA_LMIN / 0.1).abs() < 1e-12);
        }
        k => panic!("{k:?}"),
    }
}

#[test]
fn resolved_scene_round_trips_through_toml() {
    let mut s = parse_set("", &["c=2e-5", "init.from=/some/run", "time.method=bs32", "time.atol=1e-9"]).unwrap();
    s.resolve(0.05);
    let text = s.to_toml();
    let mut back = parse(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    // read back, the derived values are derived again: the same resolved scene
    assert_eq!(back.hydro.kappa, None, "{text}");
    back.resolve(0.05);
    assert_eq!(back, s);
    assert_eq!(back.hydro.kappa, s.hydro.kappa);
    assert_eq!(back.trajectory_hash(), s.trajectory_hash());
    assert!(text.contains("\nc = 2e-5\n") && text.contains("\natol = 1e-9   # default\n"), "{text}");
    // every input value is pinned, defaults included, so a later default does not change the
    // scene a file means; the derived ones are not
    let table: toml::Table = text.parse().unwrap();
    for (sec, key) in
        [("stop", "t_max"), ("hydro", "kappa_lmin"), ("time", "dt_factor"), ("flow", "kind"), ("sheet", "resolution")]
    {
        assert!(table[sec].get(key).is_some(), "{sec}.{key} not pinned:\n{text}");
    }
    for (sec, key) in [("hydro", "kappa"), ("time", "dt"), ("time", "h_init")] {
        assert!(table[sec].get(key).is_none(), "{sec}.{key} written as a value:\n{text}");
    }
    // a given kappa leaves its rule out (commented), so the file reads back without a conflict
    let mut fixed = parse("[hydro]\nkappa = 30.0\n").unwrap();
    fixed.resolve(0.05);
    let t = fixed.to_toml();
    assert!(t.contains("# kappa_lmin = 2.1842   # unused: hydro.kappa is given"), "{t}");
    let again = parse(&t).unwrap();
    again.check_rules(0.1).unwrap();
}

/// Issue 24 item 6: a written scene holds what the scene set and the rules, not the derived
/// values, so reused with another mesh the blob follows the rule; an earlier version's scene.toml
/// (the resolved values beside their rules) is accepted on its own mesh and refused on another.
#[test]
fn written_scene_holds_the_rules_not_the_derived_values() {
    let mesh_l = |r: usize| lamina::model::mesh::Mesh::generate(Shape::Disc, r).unwrap().l_min();
    let mut s = parse("[sheet]\nresolution = 4\n").unwrap();
    s.check_rules(mesh_l(4)).unwrap();
    s.resolve(mesh_l(4));
    let text = s.to_toml();
    for key in ["kappa", "dt", "h_init"] {
        assert!(!text.lines().any(|l| l.starts_with(&format!("{key} = "))), "{key} written as a value:\n{text}");
        assert!(text.lines().any(|l| l.starts_with(&format!("# {key} = ")) && l.contains("derived")), "{text}");
    }
    assert!(text.contains("\nresolution = 4\n") && text.contains("kappa_lmin = 2.1842"), "{text}");
    // rerun unchanged: bitwise the same resolved scene
    let mut again = parse(&text).unwrap();
    again.check_rules(mesh_l(4)).unwrap();
    again.resolve(mesh_l(4));
    assert_eq!(again.hydro.kappa.unwrap().to_bits(), s.hydro.kappa.unwrap().to_bits());
    assert_eq!(again.time.dt.unwrap().to_bits(), s.time.dt.unwrap().to_bits());
    assert_eq!(again.trajectory_hash(), s.trajectory_hash());
    // with another resolution, kappa follows the rule
    let mut finer = parse_set(&text, &["sheet.resolution=8"]).unwrap();
    finer.check_rules(mesh_l(8)).unwrap();
    finer.resolve(mesh_l(8));
    assert_eq!(finer.hydro.kappa, Some(KAPPA_LMIN / mesh_l(8)));
    assert!((finer.hydro.kappa.unwrap() - 2.0 * s.hydro.kappa.unwrap()).abs() < 1e-9);
    // an earlier version's scene.toml: the resolved scene as plain TOML
    let old = toml::to_string(&s).unwrap();
    assert!(old.contains("kappa = "), "{old}");
    let o = parse(&old).unwrap();
    o.check_rules(mesh_l(4)).unwrap();
    let o = parse_set(&old, &["sheet.resolution=8"]).unwrap();
    let e = o.check_rules(mesh_l(8)).unwrap_err().to_string();
    assert!(e.contains("hydro.kappa") && e.contains("kappa_lmin") && e.contains("disagree"), "{e}");
    // kappa given alone is a fixed kappa, on any mesh
    let f = parse("[hydro]\nkappa = 30.0\n").unwrap();
    f.check_rules(mesh_l(8)).unwrap();
    let mut fr = f.clone();
    fr.resolve(mesh_l(8));
    assert_eq!(fr.hydro.kappa, Some(30.0));
    assert!(fr.to_toml().contains("\nkappa = 30.0\n"), "{}", fr.to_toml());
    // a scene built in code writes what differs from the defaults
    let mut code = Scene { ca: 0.3, ..Default::default() };
    code.resolve(mesh_l(20));
    assert_eq!(parse(&code.to_toml()).unwrap().ca, 0.3);
}

#[test]
fn trajectory_hash_ignores_stop_output_and_name_only() {
    let a = parse("").unwrap();
    let b = parse_set("", &["stop.t_max=7", "output.every=0.2", "name=x", "stop.steady_tol=0"]).unwrap();
    assert_eq!(a.trajectory_hash(), b.trajectory_hash());
    for set in ["ca=0.21", "flow.kind=biaxial", "time.dt=1e-4", "init.noise=0.1", "hydro.kappa_lmin=2"] {
        let c = parse_set("", &[set]).unwrap();
        assert_ne!(a.trajectory_hash(), c.trajectory_hash(), "{set}");
    }
}

#[test]
fn paths_in_a_scene_file_are_relative_to_it() {
    let dir = std::env::temp_dir().join(format!("lamina-scene-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("s.toml");
    std::fs::write(&p, "[init]\nfrom = \"runs/a\"\n").unwrap();
    let s = Scene::from_file(&p, &[]).unwrap();
    assert_eq!(s.init.from.as_deref(), Some(dir.join("runs/a").as_path()));
    // an override is taken as given (relative to the working directory)
    let s = Scene::from_file(&p, &["init.from=elsewhere".to_string()]).unwrap();
    assert_eq!(s.init.from.as_deref(), Some(std::path::Path::new("elsewhere")));
    let e = Scene::from_file(&dir.join("missing.toml"), &[]).unwrap_err().to_string();
    assert!(e.contains("missing.toml") && e.contains("cannot read"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The example scenes in `examples/` (the README's `scene.toml` among them) are valid scenes.
#[test]
fn example_scenes_parse() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let s = Scene::from_file(&p, &[]).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            s.build_mesh().unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 4 && dir.join("scene.toml").exists(), "{n} example scenes");
}
