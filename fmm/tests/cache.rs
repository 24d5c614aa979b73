//! The on-disk operator cache: results bitwise identical with no cache, a cold one and a warm
//! one; corrupt, truncated and foreign files recomputed, never trusted.

use lamina_fmm::{ops::clear_process_caches, DiskCache, Fmm, FmmOptions, Stats};
use lamina_kernels::{KernelSpec, Vec3};
use std::path::PathBuf;

fn disc(n: usize) -> (Vec<Vec3>, Vec<Vec3>) {
    let x: Vec<Vec3> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.618_033_988_75;
            let r = ((i as f64 + 0.5) / n as f64).sqrt();
            [r * (std::f64::consts::TAU * t).cos(), r * (std::f64::consts::TAU * t).sin(), 0.03 * (5.0 * t).sin()]
        })
        .collect();
    let f: Vec<Vec3> = (0..n).map(|i| [(i as f64).sin(), (0.3 * i as f64).cos(), 0.2]).collect();
    (x, f)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-fmm-cache-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(k: KernelSpec, p: usize, disk: Option<&DiskCache>, x: &[Vec3], f: &[Vec3]) -> (Vec<Vec3>, Stats) {
    let opts =
        FmmOptions { tol: 1e-3, order: Some(p), leaf_size: Some(16), disk_cache: disk.cloned(), ..Default::default() };
    let mut fmm = Fmm::new(k, opts).unwrap();
    let mut u = vec![[0.0; 3]; x.len()];
    let st = fmm.evaluate(x, f, &mut u).unwrap();
    (u, st)
}

fn bits(u: &[Vec3]) -> Vec<u64> {
    u.iter().flat_map(|v| v.iter().map(|c| c.to_bits())).collect()
}

#[test]
fn no_cache_cold_cache_and_warm_cache_are_bitwise_identical() {
    let (x, f) = disc(1500);
    for (k, p) in [(KernelSpec::Oseen, 4), (KernelSpec::Brinkman { alpha: 3.0, self_kappa: 5.0 }, 4)] {
        let dir = tmp(&format!("equal-{}", if matches!(k, KernelSpec::Oseen) { "oseen" } else { "brinkman" }));
        let disk = DiskCache::new(&dir);
        clear_process_caches();
        let (u_none, _) = run(k, p, None, &x, &f);
        clear_process_caches();
        // Oseen: the unit box's check-to-equivalent and M2L sets; Brinkman: those of each box size
        let sets = if matches!(k, KernelSpec::Oseen) { 2 } else { 3 };
        let (u_cold, st_cold) = run(k, p, Some(&disk), &x, &f);
        assert!(st_cold.ops.stored >= sets, "{k:?}: a cold run stores its sets: {:?}", st_cold.ops);
        // (a set it stored may be loaded back when a test running beside it drops the process
        // caches in between, so `loaded` is not checked here)
        assert!(st_cold.ops.computed >= sets, "{k:?}: {:?}", st_cold.ops);
        let (n, bytes) = disk.usage();
        assert!(n >= sets && bytes > 0, "{k:?}: {n} files");
        clear_process_caches();
        let (u_warm, st_warm) = run(k, p, Some(&disk), &x, &f);
        assert_eq!(st_warm.ops.computed, 0, "{k:?}: a warm run computes nothing: {:?}", st_warm.ops);
        assert!(st_warm.ops.loaded >= sets, "{k:?}: {:?}", st_warm.ops);
        assert!(st_warm.ops.notes.is_empty(), "{:?}", st_warm.ops.notes);
        // warm again within the process (process-wide sets, per-engine M2L spectra from disk)
        let (u_warm2, _) = run(k, p, Some(&disk), &x, &f);
        assert_eq!(bits(&u_none), bits(&u_cold), "{k:?}: cold cache differs from no cache");
        assert_eq!(bits(&u_none), bits(&u_warm), "{k:?}: warm cache differs from no cache");
        assert_eq!(bits(&u_none), bits(&u_warm2), "{k:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn corrupt_truncated_and_foreign_files_are_recomputed() {
    let (x, f) = disc(1200);
    let k = KernelSpec::Oseen;
    let p = 5;
    let dir = tmp("corrupt");
    let disk = DiskCache::new(&dir);
    clear_process_caches();
    let (u_ref, st) = run(k, p, Some(&disk), &x, &f);
    assert!(st.ops.stored >= 2);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    // one flipped bit in the payload, one truncated file
    let mut b = std::fs::read(&files[0]).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x10;
    std::fs::write(&files[0], &b).unwrap();
    let b = std::fs::read(&files[1]).unwrap();
    std::fs::write(&files[1], &b[..b.len() - 100]).unwrap();
    clear_process_caches();
    let (u, st) = run(k, p, Some(&disk), &x, &f);
    assert!(st.ops.computed >= 2, "{:?}", st.ops);
    assert_eq!(st.ops.notes.len(), 2, "every bad file is reported: {:?}", st.ops.notes);
    assert!(st.ops.notes.iter().any(|n| n.contains("checksum")), "{:?}", st.ops.notes);
    assert_eq!(bits(&u), bits(&u_ref), "recomputed operators give the same result");
    // a foreign file under the name
    std::fs::write(&files[1], b"not an operator file at all").unwrap();
    clear_process_caches();
    let (u, st) = run(k, p, Some(&disk), &x, &f);
    assert_eq!(st.ops.notes.len(), 1, "the foreign file is reported: {:?}", st.ops.notes);
    assert!(st.ops.computed >= 1, "{:?}", st.ops);
    assert_eq!(bits(&u), bits(&u_ref));
    // and the files were rewritten whole
    clear_process_caches();
    let (u2, st2) = run(k, p, Some(&disk), &x, &f);
    assert_eq!(st2.ops.computed, 0, "{:?}", st2.ops);
    assert_eq!(bits(&u2), bits(&u_ref));
    assert_eq!(disk.clear().unwrap().0, 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn operators_on_disk_reports_the_cache_state() {
    let dir = tmp("state");
    let disk = DiskCache::new(&dir);
    assert!(!lamina_fmm::operators_on_disk(KernelSpec::Oseen, 3, &disk));
    let st = lamina_fmm::precompute(KernelSpec::Regularized { kappa: 20.0 }, 3, &disk, 2.0).unwrap();
    assert!(st.stored >= 2 || st.loaded >= 1, "{st:?}");
    assert!(lamina_fmm::operators_on_disk(KernelSpec::Oseen, 3, &disk));
    assert!(lamina_fmm::operators_on_disk(KernelSpec::Regularized { kappa: 3.0 }, 3, &disk));
    assert!(!lamina_fmm::operators_on_disk(KernelSpec::Oseen, 4, &disk));
    disk.clear().unwrap();
    assert!(!lamina_fmm::operators_on_disk(KernelSpec::Oseen, 3, &disk));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `precompute` that cannot store its sets is an error naming the folder, not an `Ok` with notes
/// (issue 24 item 23), each reason noted once; an extent that gives no operators is refused (item
/// 12), and a homogeneous kernel's sets do not depend on the extent.
#[test]
fn precompute_fails_when_nothing_can_be_stored() {
    let dir = tmp("unstorable");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let under = DiskCache::new(file.join("cache"));
    clear_process_caches();
    let e = lamina_fmm::precompute(KernelSpec::Oseen, 3, &under, 2.0).unwrap_err();
    assert!(matches!(e, lamina_fmm::FmmError::Cache(_)), "{e}");
    assert!(e.to_string().contains(&*file.join("cache").to_string_lossy()), "{e}");
    // the same failure seen through an evaluation: noted once per set, not once per level
    let (x, f) = disc(1500);
    let (_, st) = run(KernelSpec::Oseen, 3, Some(&under), &x, &f);
    assert!(st.ops.store_failures >= 1, "{:?}", st.ops);
    let mut notes = st.ops.notes.clone();
    notes.dedup();
    assert_eq!(notes.len(), st.ops.notes.len(), "{:?}", st.ops.notes);
    // extents
    let ok = DiskCache::new(dir.join("cache"));
    let e = lamina_fmm::precompute(KernelSpec::Brinkman { alpha: 2.0, self_kappa: 5.0 }, 3, &ok, 1e-300).unwrap_err();
    assert!(e.to_string().contains("coincident"), "{e}");
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(lamina_fmm::precompute(KernelSpec::Oseen, 3, &ok, bad).is_err(), "{bad}");
    }
    clear_process_caches();
    let st = lamina_fmm::precompute(KernelSpec::Oseen, 3, &ok, 1e-300).unwrap();
    assert!(st.stored >= 2, "the unit box's sets whatever the extent: {st:?}");
    assert!(lamina_fmm::operators_on_disk(KernelSpec::Oseen, 3, &ok));
    let _ = std::fs::remove_dir_all(&dir);
}
