//! Reading and writing `.npy` arrays (NumPy format versions 1.0-3.0) of float64, C order, 2-D
//! `N x 3`: what `lamina eval` exchanges with other codes. Only little-endian `<f8` data is
//! accepted; anything else is an error that says what was found.

use std::io::{Read, Write};
use std::path::Path;

/// Errors reading or writing `.npy` files; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The cause is in the message (not a `source`), so that `{:#}` does not print it twice.
    #[error("{path}: {err}")]
    Io { path: String, err: std::io::Error },
    #[error("{path}: not a .npy file ({what})")]
    Format { path: String, what: String },
    #[error("{path}: unsupported array: {what}")]
    Unsupported { path: String, what: String },
}

/// Read an `N x 3` float64 array as points / vectors.
pub fn read_vec3(path: &Path) -> Result<Vec<[f64; 3]>, NpyError> {
    let (shape, data) = read_f64(path)?;
    let p = path.display().to_string();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(NpyError::Unsupported { path: p, what: format!("shape {shape:?}, expected (N, 3)") });
    }
    Ok(data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// Read a float64 array of any shape: (shape, data in C order).
pub fn read_f64(path: &Path) -> Result<(Vec<usize>, Vec<f64>), NpyError> {
    let p = path.display().to_string();
    let io = |err| NpyError::Io { path: p.clone(), err };
    let mut bytes = Vec::new();
    std::fs::File::open(path).map_err(io)?.read_to_end(&mut bytes).map_err(io)?;
    let fmt = |what: &str| NpyError::Format { path: p.clone(), what: what.to_string() };
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(fmt("missing the \\x93NUMPY magic"));
    }
    let major = bytes[6];
    let (hlen, hstart) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(fmt("truncated header"));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(fmt(&format!("unknown format version {v}"))),
    };
    if bytes.len() < hstart + hlen {
        return Err(fmt("truncated header"));
    }
    let header = std::str::from_utf8(&bytes[hstart..hstart + hlen]).map_err(|_| fmt("header is not text"))?;
    let field = |key: &str| -> Option<&str> {
        let i = header.find(&format!("'{key}'"))?;
        let rest = &header[i + key.len() + 2..];
        let rest = rest.trim_start().strip_prefix(':')?.trim_start();
        Some(rest)
    };
    let descr = field("descr").ok_or_else(|| fmt("header has no 'descr'"))?;
    let descr = descr.split(['\'', '"']).nth(1).unwrap_or("");
    if descr != "<f8" && descr != "f8" && descr != "=f8" {
        return Err(NpyError::Unsupported { path: p, what: format!("dtype '{descr}', expected float64 '<f8'") });
    }
    let fortran = field("fortran_order").ok_or_else(|| fmt("header has no 'fortran_order'"))?;
    if fortran.starts_with("True") {
        return Err(NpyError::Unsupported { path: p, what: "Fortran order; save with np.ascontiguousarray".into() });
    }
    let shape_s = field("shape").ok_or_else(|| fmt("header has no 'shape'"))?;
    let inner = shape_s.strip_prefix('(').and_then(|s| s.split(')').next()).ok_or_else(|| fmt("malformed shape"))?;
    let shape: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| fmt("malformed shape"))?;
    // checked: a header may claim a shape whose byte count does not fit in usize (it would
    // wrap, e.g. (2^61 + 1, 3) * 8 bytes = 24)
    let body = &bytes[hstart + hlen..];
    let need = shape.iter().try_fold(8usize, |acc, &d| acc.checked_mul(d));
    match need {
        Some(need) if need == body.len() => {}
        Some(need) => {
            return Err(fmt(&format!("shape {shape:?} needs {need} data bytes, file has {}", body.len())));
        }
        None => {
            return Err(fmt(&format!(
                "shape {shape:?} is too large (its byte count overflows), file has {} data bytes",
                body.len()
            )));
        }
    }
    let data = body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    Ok((shape, data))
}

/// Write an `N x 3` float64 array (format 1.0, C order).
pub fn write_vec3(path: &Path, v: &[[f64; 3]]) -> Result<(), NpyError> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    write_f64(path, &[v.len(), 3], &flat)
}

/// Write a float64 array of the given shape (format 1.0, C order).
pub fn write_f64(path: &Path, shape: &[usize], data: &[f64]) -> Result<(), NpyError> {
    let p = path.display().to_string();
    assert_eq!(shape.iter().product::<usize>(), data.len(), "shape and data length disagree");
    let shape_s = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!("({})", shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape_s}, }}");
    // pad so that magic(6) + version(2) + len(2) + header + '\n' is a multiple of 64
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + 8 * data.len());
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for x in data {
        bytes.extend_from_slice(&x.to_le_bytes());
    }
    let tmp = path.with_extension("npy.tmp");
    let io = |err| NpyError::Io { path: p.clone(), err };
    std::fs::File::create(&tmp).and_then(|mut f| f.write_all(&bytes)).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(())
}
