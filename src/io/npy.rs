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
    let dict = match parse_literal(header) {
        Ok(Lit::Dict(d)) => d,
        Ok(_) => return Err(fmt("the header is not a dict")),
        Err(e) => return Err(fmt(&format!("malformed header ({e})"))),
    };
    let mut descr = None;
    let mut fortran = None;
    let mut shape_lit = None;
    for (k, v) in dict {
        let Lit::Str(k) = k else { return Err(fmt("the header has a key that is not a string")) };
        let slot = match k.as_str() {
            "descr" => &mut descr,
            "fortran_order" => &mut fortran,
            "shape" => &mut shape_lit,
            other => return Err(fmt(&format!("the header has an unexpected key '{other}'"))),
        };
        if slot.replace(v).is_some() {
            return Err(fmt(&format!("the header has the key '{k}' twice")));
        }
    }
    let unsupported = |what: String| NpyError::Unsupported { path: p.clone(), what };
    match descr.ok_or_else(|| fmt("header has no 'descr'"))? {
        Lit::Str(d) if d == "<f8" || d == "f8" || d == "=f8" => {}
        Lit::Str(d) => return Err(unsupported(format!("dtype '{d}', expected float64 '<f8'"))),
        Lit::List(fields) => {
            let names: Vec<String> = fields
                .iter()
                .map(|f| match f {
                    Lit::Tuple(t) => match t.first() {
                        Some(Lit::Str(n)) => format!("'{n}'"),
                        _ => "?".into(),
                    },
                    _ => "?".into(),
                })
                .collect();
            return Err(unsupported(format!(
                "structured dtype (record fields {}), expected a plain float64 '<f8' array; save \
                 np.ascontiguousarray(a, dtype='<f8') of an (N, 3) float array",
                names.join(", ")
            )));
        }
        _ => return Err(fmt("'descr' is neither a dtype string nor a field list")),
    }
    match fortran.ok_or_else(|| fmt("header has no 'fortran_order'"))? {
        Lit::Bool(false) => {}
        Lit::Bool(true) => {
            return Err(unsupported("Fortran order; save with np.ascontiguousarray".into()));
        }
        _ => return Err(fmt("'fortran_order' is not True or False")),
    }
    let shape: Vec<usize> = match shape_lit.ok_or_else(|| fmt("header has no 'shape'"))? {
        Lit::Tuple(dims) => dims
            .into_iter()
            .map(|d| match d {
                Lit::Int(v) => usize::try_from(v).map_err(|_| fmt("malformed shape")),
                _ => Err(fmt("malformed shape")),
            })
            .collect::<Result<_, _>>()?,
        _ => return Err(fmt("malformed shape")),
    };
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

/// A value of the Python literal subset a `.npy` header is written in (`repr` of a dict of
/// strings, booleans, integers, tuples and lists).
#[derive(Debug, Clone, PartialEq)]
enum Lit {
    Str(String),
    Bool(bool),
    None,
    Int(i128),
    Tuple(Vec<Lit>),
    List(Vec<Lit>),
    Dict(Vec<(Lit, Lit)>),
}

/// Parse the header text (a Python dict literal, followed by padding spaces and a newline).
fn parse_literal(s: &str) -> Result<Lit, String> {
    let mut p = LitParser { b: s.as_bytes(), i: 0 };
    let v = p.value(0)?;
    p.ws();
    if p.i != p.b.len() {
        return Err(format!("unexpected text after the dict at byte {}", p.i));
    }
    Ok(v)
}

struct LitParser<'a> {
    b: &'a [u8],
    i: usize,
}

impl LitParser<'_> {
    fn ws(&mut self) {
        while self.i < self.b.len() && self.b[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.b.get(self.i).copied()
    }
    fn value(&mut self, depth: usize) -> Result<Lit, String> {
        if depth > 32 {
            return Err("nested too deeply".into());
        }
        let at = self.i;
        match self.peek().ok_or("unexpected end")? {
            q @ (b'\'' | b'"') => {
                self.i += 1;
                let start = self.i;
                while self.i < self.b.len() && self.b[self.i] != q {
                    if self.b[self.i] == b'\\' {
                        return Err(format!("escape sequence in a string at byte {}", self.i));
                    }
                    self.i += 1;
                }
                if self.i == self.b.len() {
                    return Err(format!("unterminated string at byte {at}"));
                }
                let v = String::from_utf8_lossy(&self.b[start..self.i]).into_owned();
                self.i += 1;
                Ok(Lit::Str(v))
            }
            b'{' => {
                self.i += 1;
                let mut items = Vec::new();
                loop {
                    if self.peek() == Some(b'}') {
                        self.i += 1;
                        return Ok(Lit::Dict(items));
                    }
                    let k = self.value(depth + 1)?;
                    if self.peek() != Some(b':') {
                        return Err(format!("expected ':' at byte {}", self.i));
                    }
                    self.i += 1;
                    let v = self.value(depth + 1)?;
                    items.push((k, v));
                    match self.peek() {
                        Some(b',') => self.i += 1,
                        Some(b'}') => {}
                        _ => return Err(format!("expected ',' or '}}' at byte {}", self.i)),
                    }
                }
            }
            open @ (b'(' | b'[') => {
                let close = if open == b'(' { b')' } else { b']' };
                self.i += 1;
                let mut items = Vec::new();
                let mut comma = false;
                loop {
                    if self.peek() == Some(close) {
                        self.i += 1;
                        // `(3)` is the integer 3 in Python; a tuple needs its comma
                        return Ok(match (open, items.len(), comma) {
                            (b'(', 1, false) => items.pop().unwrap(),
                            (b'(', _, _) => Lit::Tuple(items),
                            _ => Lit::List(items),
                        });
                    }
                    items.push(self.value(depth + 1)?);
                    comma = false;
                    match self.peek() {
                        Some(b',') => {
                            self.i += 1;
                            comma = true;
                        }
                        Some(c) if c == close => {}
                        _ => return Err(format!("expected ',' or '{}' at byte {}", close as char, self.i)),
                    }
                }
            }
            c if c.is_ascii_digit() || c == b'-' || c == b'+' => {
                let start = self.i;
                self.i += 1;
                while self.i < self.b.len() && (self.b[self.i].is_ascii_digit() || self.b[self.i] == b'_') {
                    self.i += 1;
                }
                let t: String = String::from_utf8_lossy(&self.b[start..self.i]).replace('_', "");
                // a shape dimension may be written `3L` by Python 2
                if self.b.get(self.i) == Some(&b'L') {
                    self.i += 1;
                }
                t.parse::<i128>().map(Lit::Int).map_err(|_| format!("malformed integer at byte {start}"))
            }
            c if c.is_ascii_alphabetic() => {
                let start = self.i;
                while self.i < self.b.len() && (self.b[self.i].is_ascii_alphanumeric() || self.b[self.i] == b'_') {
                    self.i += 1;
                }
                match &self.b[start..self.i] {
                    b"True" => Ok(Lit::Bool(true)),
                    b"False" => Ok(Lit::Bool(false)),
                    b"None" => Ok(Lit::None),
                    w => Err(format!("unexpected word '{}' at byte {start}", String::from_utf8_lossy(w))),
                }
            }
            c => Err(format!("unexpected '{}' at byte {}", c as char, self.i)),
        }
    }
}
