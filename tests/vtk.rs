//! The compressed VTK frames decode to exactly the ASCII frames' values: by a decoder written
//! here from VTK's file-format description (not the writer's code), and by VTK itself
//! (`validation/vtk-read/check_vtk.py`, with the `vtk` wheel from PyPI; skipped with a message
//! when python3 has no `vtk` module).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamina-vtk-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A short run from a rough start (out of plane: non-zero curvature and bending) in `format`.
fn run(dir: &Path, format: &str) -> PathBuf {
    let out = dir.join(format);
    let o = Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["run", "-q", "--out", out.to_str().unwrap()])
        .args(["--set", "sheet.resolution=5", "--set", "stop.t_max=0.5", "--set", "init.noise=0.2"])
        .args(["--set", "output.frames_every=0.25", "--set", &format!("output.vtk_format={format}")])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let k = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    Some(&tag[k..k + tag[k..].find('"')?])
}

/// Every `DataArray` of a `.vtp`, keyed by (section, name), as f64 values (integers converted).
fn decode(path: &Path) -> BTreeMap<(String, String), Vec<f64>> {
    let bytes = std::fs::read(path).unwrap();
    // the XML part ends at the appended section's `_`
    let (head, data): (String, &[u8]) = match bytes.windows(13).position(|w| w == b"<AppendedData") {
        Some(a) => {
            let us = a + bytes[a..].iter().position(|&b| b == b'_').unwrap();
            (String::from_utf8(bytes[..us].to_vec()).unwrap(), &bytes[us + 1..])
        }
        None => (String::from_utf8(bytes.clone()).unwrap(), &[][..]),
    };
    let header_u64 = head.contains("header_type=\"UInt64\"");
    let mut out = BTreeMap::new();
    let mut section = String::new();
    let mut rest = head.as_str();
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let j = rest.find('>').unwrap();
        let tag = &rest[..j];
        let name = tag.split_whitespace().next().unwrap();
        if ["FieldData", "PointData", "CellData", "Points", "Polys"].contains(&name) {
            section = name.to_string();
        }
        if name != "DataArray" {
            continue;
        }
        let ty = attr(tag, "type").unwrap();
        let key = (section.clone(), attr(tag, "Name").unwrap().to_string());
        let values: Vec<f64> = match attr(tag, "format").unwrap() {
            "ascii" => {
                let body = &rest[j + 1..rest.find("</DataArray>").unwrap()];
                body.split_whitespace().map(|t| t.parse::<f64>().unwrap()).collect()
            }
            "appended" => {
                let mut at: usize = attr(tag, "offset").unwrap().parse().unwrap();
                let w = if header_u64 { 8 } else { 4 };
                let word = |at: usize| -> usize {
                    let mut b = [0u8; 8];
                    b[..w].copy_from_slice(&data[at..at + w]);
                    u64::from_le_bytes(b) as usize
                };
                let (nb, bs, last) = (word(at), word(at + w), word(at + 2 * w));
                let sizes: Vec<usize> = (0..nb).map(|k| word(at + (3 + k) * w)).collect();
                at += (3 + nb) * w;
                let mut raw = Vec::new();
                for (k, s) in sizes.iter().enumerate() {
                    let mut block = Vec::new();
                    flate2::read::ZlibDecoder::new(&data[at..at + s]).read_to_end(&mut block).unwrap();
                    let expect = if k + 1 == nb && last != 0 { last } else { bs };
                    assert_eq!(block.len(), expect, "{}: block {k} of {:?}", path.display(), key);
                    raw.extend_from_slice(&block);
                    at += s;
                }
                match ty {
                    "Float64" => raw.chunks(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect(),
                    "Int64" => raw.chunks(8).map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64).collect(),
                    "UInt8" => raw.iter().map(|&b| b as f64).collect(),
                    t => panic!("type {t}"),
                }
            }
            f => panic!("format {f}"),
        };
        out.insert(key, values);
    }
    out
}

#[test]
fn zlib_frames_decode_to_the_ascii_values() {
    let d = tmpdir("decode");
    let (z, a) = (run(&d, "zlib"), run(&d, "ascii"));
    let mut frames = 0;
    for k in 0..3 {
        let f = format!("frames/frame_{k:05}.vtp");
        let zb = std::fs::read(z.join(&f)).unwrap();
        assert!(String::from_utf8_lossy(&zb[..300]).contains("compressor=\"vtkZLibDataCompressor\""));
        let (dz, da) = (decode(&z.join(&f)), decode(&a.join(&f)));
        assert_eq!(dz.keys().collect::<Vec<_>>(), da.keys().collect::<Vec<_>>());
        for (key, v) in &dz {
            let w = &da[key];
            assert_eq!(v.len(), w.len(), "{f} {key:?}");
            assert!(v.iter().zip(w).all(|(p, q)| p.to_bits() == q.to_bits()), "{f} {key:?}: values differ");
        }
        let n = dz[&("Points".to_string(), "points".to_string())].len() / 3;
        assert_eq!(dz[&("PointData".to_string(), "normal".to_string())].len(), 3 * n);
        // a rough sheet: curvature and bending energy somewhere
        assert!(dz[&("PointData".to_string(), "mean_curvature".to_string())].iter().any(|h| h.abs() > 1e-3));
        assert!(dz[&("PointData".to_string(), "bending_energy_density".to_string())].iter().any(|h| *h > 0.0));
        assert!(zb.len() * 2 < std::fs::metadata(a.join(&f)).unwrap().len() as usize, "{f}: zlib not smaller");
        frames += 1;
    }
    assert_eq!(frames, 3);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn vtk_itself_reads_the_frames() {
    let has_vtk = Command::new("python3").args(["-c", "import vtk, numpy"]).output().is_ok_and(|o| o.status.success());
    if !has_vtk {
        eprintln!("skipped: python3 with the `vtk` module not found (pip install -r validation/requirements.txt)");
        return;
    }
    let d = tmpdir("python");
    let (z, a) = (run(&d, "zlib"), run(&d, "ascii"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("validation/vtk-read/check_vtk.py");
    let o = Command::new("python3").arg(script).arg(&z).arg(&a).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success() && text.contains("all checks passed"), "{text}");
    std::fs::remove_dir_all(&d).ok();
}

/// `lamina steady --eigs 4 --modes 3` on a 5-ring disc (61 nodes).
fn steady_with_modes(dir: &Path) -> PathBuf {
    let out = dir.join("steady");
    let o = Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["steady", "-q", "--threads", "1", "--eigs", "4", "--modes", "3", "--out", out.to_str().unwrap()])
        .args(["--set", "sheet.resolution=5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// `lamina continue` over 3 points on a 4-ring disc, with eigenvalues.
fn short_branch(dir: &Path) -> PathBuf {
    let out = dir.join("branch");
    let o = Command::new(env!("CARGO_BIN_EXE_lamina"))
        .args(["continue", "-q", "--threads", "1", "--param", "ca", "--from", "0.1", "--to", "0.2"])
        .args(["--max-points", "3", "--eigs", "2", "--set", "sheet.resolution=4", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(str::to_string).collect();
    (head, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

fn col(head: &[String], name: &str) -> usize {
    head.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"))
}

fn key(section: &str, name: &str) -> (String, String) {
    (section.to_string(), name.to_string())
}

#[test]
fn modes_and_branch_frames_hold_what_the_csv_files_say() {
    let d = tmpdir("modes");
    let st = steady_with_modes(&d);
    let f = decode(&st.join("frames/frame_00001.vtp"));
    let n = f[&key("Points", "points")].len() / 3;
    let (head, rows) = csv_rows(&st.join("eigenvalues.csv"));
    assert_eq!(f[&key("FieldData", "modes")], vec![3.0]);
    for (k, row) in rows.iter().take(3).enumerate() {
        let (re, im): (f64, f64) = (row[col(&head, "re")].parse().unwrap(), row[col(&head, "im")].parse().unwrap());
        let v = &f[&key("PointData", &format!("mode_{k}"))];
        assert_eq!(v.len(), 3 * n, "mode_{k}");
        let norm = v.iter().map(|q| q * q).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "mode_{k}: 2-norm {norm}");
        assert_eq!(f[&key("FieldData", &format!("mode_{k}_growth_rate"))], vec![re]);
        assert_eq!(f[&key("FieldData", &format!("mode_{k}_frequency"))], vec![im]);
        assert!(f[&key("PointData", &format!("mode_{k}_growth_rate"))].iter().all(|r| *r == re));
        assert_eq!(f.contains_key(&key("PointData", &format!("mode_{k}_imag"))), im != 0.0);
    }
    assert!(!f.contains_key(&key("PointData", "mode_3")), "--modes 3 wrote a fourth mode");
    let br = short_branch(&d);
    let (head, rows) = csv_rows(&br.join("branch.csv"));
    let pvd = std::fs::read_to_string(br.join("sheet.pvd")).unwrap();
    let files: Vec<&str> = pvd.lines().filter_map(|l| attr(l, "file")).collect();
    assert_eq!(files.len(), rows.len(), "one frame per branch.csv row");
    for (i, (file, row)) in files.iter().zip(&rows).enumerate() {
        let g = decode(&br.join(file));
        assert_eq!(g[&key("FieldData", "TimeValue")], vec![i as f64]);
        assert_eq!(g[&key("FieldData", "ca")], vec![row[col(&head, "param")].parse::<f64>().unwrap()], "{file}");
        assert_eq!(g[&key("FieldData", "l")], vec![row[col(&head, "l")].parse::<f64>().unwrap()], "{file}");
        assert_eq!(g[&key("FieldData", "branch")], vec![row[col(&head, "branch")].parse::<f64>().unwrap()]);
        // with eigenvalues every point's count is known here (certain on this stable branch)
        assert_eq!(g[&key("FieldData", "unstable")], vec![row[col(&head, "unstable")].parse::<f64>().unwrap()]);
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn vtk_itself_reads_the_modes_and_the_branch_series() {
    let has_vtk = Command::new("python3").args(["-c", "import vtk, numpy"]).output().is_ok_and(|o| o.status.success());
    if !has_vtk {
        eprintln!("skipped: python3 with the `vtk` module not found (pip install -r validation/requirements.txt)");
        return;
    }
    let d = tmpdir("python-modes");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("validation/vtk-read/check_modes.py");
    for (what, dir, extra) in [("steady", steady_with_modes(&d), Some("3")), ("branch", short_branch(&d), None)] {
        let o = Command::new("python3").arg(&script).arg(what).arg(&dir).args(extra).output().unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success() && text.contains("all checks passed"), "{what}: {text}");
    }
    std::fs::remove_dir_all(&d).ok();
}
