//! An on-disk cache of FMM operator sets, so that the operators are computed once per machine
//! rather than once per process (as PVFMM keeps its precomputed-matrix files).
//!
//! What is kept, one file per set ([`OpKind`]):
//! * the upward check-to-equivalent pseudo-inverse of one box size (its two SVD factors; the
//!   downward operator is its transpose, formed on load);
//! * the M2L kernel spectra of one box size: those of the 16 representatives of the 316 V-list
//!   transfer vectors under the cube's 48 symmetries (the others are derived on load,
//!   `fftm2l::derive_tables`; since format 4).
//!
//! Homogeneous kernels (Oseen, and the regularized kernel's Oseen far field) need one set of each
//! per order (the unit box); kernels with a length scale (Brinkman) one set per box size met.
//! The parent-child translations are kernel matrices, built in milliseconds, and not kept (until
//! format 3 they were 16 composed matrices per set, the cache's largest files: 172 MB at p 9).
//!
//! **Key, by value.** Format version, operator kind, the kernel's name and parameters (bit
//! patterns), the order `p`, the box half-width (bit pattern; 1 for a homogeneous kernel), and a
//! fingerprint of everything else the numbers depend on: the surface radii, the singular-value
//! cut `rcond(p)`, the SVD task count, the CPU's vector features (the blocked products pick their
//! kernels from them, so a cache shared between different CPUs must not mix them) and the byte
//! order. The file name carries a 64-bit hash of the key; the full key is stored in the header
//! and compared on load, so a hash collision or a foreign file is a miss, never a wrong operator.
//!
//! **File layout** (little-endian): magic `LAMFMMOP`, format version (u32), key length (u32), the
//! key bytes, payload length in f64 words (u64), payload checksum (u64, [`checksum`]), payload.
//! A file whose magic, version, key, length or checksum does not match is *rejected*: removed and
//! recomputed, never trusted.
//!
//! **Atomic writes.** A set is written to a temporary file in the same folder and renamed over
//! the final name, so a reader sees either a whole file or none (the data are not fsync'ed: after
//! a power loss a truncated file fails its length or checksum test and is recomputed).
//!
//! **Bounded size.** Before a set is stored, the least recently used files (by modification time;
//! a load touches its file) are removed until the folder's `.lfo` files and the new one fit in
//! [`DiskCache::max_bytes`] (default [`DEFAULT_MAX_BYTES`]); a set larger than the bound is not
//! stored.
//!
//! **Location.** The library never picks one: the caller passes a [`DiskCache`] in
//! [`crate::FmmOptions::disk_cache`]. The `lamina` command line uses `$LAMINA_FMM_CACHE`, else
//! `$XDG_CACHE_HOME/lamina/fmm`, else `~/.cache/lamina/fmm` (see the README).
//!
//! Results are bitwise identical with a warm cache, a cold one and none (tested): a loaded set is
//! the stored bits of the same deterministic computation.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Version of the file format and of the operator definitions; bump it when either changes.
/// 2: the M2M/L2L of octants 1-7 are mirror images of octant 0's (`ops::reflect_translation`),
/// equal to the composed ones of version 1 only to round-off, so version-1 files are recomputed
/// rather than mixed with them.
/// 3: check-to-equivalent pseudo-inverses from the mirror-symmetry blocks (`ops::pinv_mirror`),
/// equal to version 2's full SVDs only to round-off; translations no longer stored.
/// 4: an M2L set holds the tables of the 16 representatives of the V list under the cube's 48
/// symmetries only; the other 300 are derived from them on load (`fftm2l::derive_table`), equal
/// to version 3's evaluated tables only to round-off.
pub const FORMAT_VERSION: u32 = 4;
const MAGIC: [u8; 8] = *b"LAMFMMOP";
/// File extension of cached sets.
pub const EXT: &str = "lfo";
const TMP_PREFIX: &str = ".tmp-";
/// Default bound of a cache folder: 8 GiB (all calibrated orders of the Oseen far field, 1e-3 to
/// 1e-10, take about 6 GiB).
pub const DEFAULT_MAX_BYTES: u64 = 8 << 30;
const MAX_KEY_LEN: usize = 4096;

/// Which operator set a file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpKind {
    /// The upward check-to-equivalent pseudo-inverse (two factors).
    C2E,
    /// The M2L kernel spectra of every V-list transfer vector.
    M2L,
}

impl OpKind {
    fn tag(self) -> (&'static str, u8) {
        match self {
            OpKind::C2E => ("c2e", 1),
            OpKind::M2L => ("m2l", 3),
        }
    }
}

/// What identifies one operator set, by value.
#[derive(Clone, Debug, PartialEq)]
pub struct OpKey {
    pub kind: OpKind,
    /// The (far-field) kernel's name.
    pub kernel: &'static str,
    /// The kernel's parameters ([`lamina_kernels::Kernel::parameters`]).
    pub params: [f64; 2],
    /// Surface order.
    pub p: usize,
    /// Box half-width the set was built for (1 for a homogeneous kernel).
    pub h: f64,
}

/// A fingerprint of the numerical set-up the operators depend on besides the key.
fn fingerprint() -> Vec<u8> {
    let mut b = Vec::new();
    for v in [crate::ops::R_INNER, crate::ops::R_OUTER] {
        b.extend(v.to_bits().to_le_bytes());
    }
    b.extend((crate::ops::SVD_TASKS as u32).to_le_bytes());
    b.push(crate::ops::simd_ok() as u8);
    b.push(crate::ops::avx512_ok() as u8);
    b.push(cfg!(target_endian = "little") as u8);
    b.extend(std::env::consts::ARCH.as_bytes());
    b
}

impl OpKey {
    /// The canonical key bytes (stored in the header, compared on load).
    pub fn bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend(FORMAT_VERSION.to_le_bytes());
        b.push(self.kind.tag().1);
        b.extend((self.kernel.len() as u32).to_le_bytes());
        b.extend(self.kernel.as_bytes());
        for v in self.params {
            b.extend(v.to_bits().to_le_bytes());
        }
        b.extend((self.p as u64).to_le_bytes());
        b.extend(self.h.to_bits().to_le_bytes());
        b.extend(crate::ops::rcond(self.p).to_bits().to_le_bytes());
        b.extend(fingerprint());
        b
    }

    /// `kernel-kind-pP-HASH.lfo`.
    pub fn file_name(&self) -> String {
        let mut h: u64 = 0xcbf29ce484222325;
        for &c in &self.bytes() {
            h = (h ^ c as u64).wrapping_mul(0x100000001b3);
        }
        format!("{}-{}-p{}-{h:016x}.{EXT}", self.kernel, self.kind.tag().0, self.p)
    }
}

/// A checksum of the payload words: four independent lanes of xor-multiply-rotate (each step a
/// bijection of the lane, so any change confined to one lane is always detected; others with
/// probability about 1 - 2^-64), then mixed with the length. Not cryptographic: it guards
/// against truncation and corruption, not against an adversary who can write the folder.
pub fn checksum(data: &[f64]) -> u64 {
    const K: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut h: [u64; 4] = [0x243F_6A88_85A3_08D3, 0x1319_8A2E_0370_7344, 0xA409_3822_299F_31D0, 0x082E_FA98_EC4E_6C89];
    let chunks = data.chunks_exact(4);
    let rem = chunks.remainder();
    for c in chunks {
        for l in 0..4 {
            h[l] = (h[l] ^ c[l].to_bits()).wrapping_mul(K).rotate_left(29);
        }
    }
    let mut x = (data.len() as u64).wrapping_mul(K);
    for (i, r) in rem.iter().enumerate() {
        x = (x ^ r.to_bits().rotate_left(7 * i as u32 + 1)).wrapping_mul(K);
    }
    for v in h {
        x = (x ^ v).wrapping_mul(K).rotate_left(31);
    }
    x ^ (x >> 33)
}

/// The outcome of a load.
pub enum Load {
    /// The set's payload.
    Hit(Vec<f64>),
    /// No file for the key.
    Miss,
    /// A file was there but failed a check (the reason); it was removed.
    Rejected(String),
}

/// An operator cache folder. Cheap to clone.
#[derive(Clone, Debug)]
pub struct DiskCache {
    dir: Arc<PathBuf>,
    max_bytes: u64,
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn f64_bytes(v: &[f64]) -> &[u8] {
    // SAFETY: f64 has no padding and every byte pattern is a valid u8; the length is exact.
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, std::mem::size_of_val(v)) }
}

fn f64_bytes_mut(v: &mut [f64]) -> &mut [u8] {
    // SAFETY: as above, and every byte pattern is a valid f64.
    unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr() as *mut u8, std::mem::size_of_val(v)) }
}

impl DiskCache {
    /// A cache in `dir` (created when the first set is stored), bounded by [`DEFAULT_MAX_BYTES`].
    pub fn new(dir: impl Into<PathBuf>) -> DiskCache {
        DiskCache { dir: Arc::new(dir.into()), max_bytes: DEFAULT_MAX_BYTES }
    }
    /// The same folder with another size bound.
    pub fn with_max_bytes(mut self, max_bytes: u64) -> DiskCache {
        self.max_bytes = max_bytes;
        self
    }
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    pub fn max_bytes(&self) -> u64 {
        self.max_bytes
    }
    fn path(&self, key: &OpKey) -> PathBuf {
        self.dir.join(key.file_name())
    }

    /// The cached sets: (path, bytes, modification time), oldest first.
    fn entries(&self) -> Vec<(PathBuf, u64, std::time::SystemTime)> {
        let Ok(rd) = std::fs::read_dir(&*self.dir) else { return Vec::new() };
        let mut v: Vec<_> = rd
            .filter_map(|e| e.ok())
            .filter(|e| e.path().extension().is_some_and(|x| x == EXT))
            .filter_map(|e| {
                let m = e.metadata().ok()?;
                m.is_file().then(|| (e.path(), m.len(), m.modified().unwrap_or(std::time::UNIX_EPOCH)))
            })
            .collect();
        v.sort_by(|a, b| a.2.cmp(&b.2).then_with(|| a.0.cmp(&b.0)));
        v
    }

    /// Number of cached sets and their total size in bytes.
    pub fn usage(&self) -> (usize, u64) {
        let e = self.entries();
        (e.len(), e.iter().map(|x| x.1).sum())
    }

    /// Remove every cached set (and stale temporary files) of this folder; other files are left
    /// alone. Returns the number of sets removed and their bytes.
    pub fn clear(&self) -> std::io::Result<(usize, u64)> {
        let rd = match std::fs::read_dir(&*self.dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((0, 0)),
            Err(e) => return Err(e),
        };
        let (mut n, mut bytes) = (0, 0);
        for e in rd {
            let e = e?;
            let name = e.file_name();
            let name = name.to_string_lossy();
            let is_set = e.path().extension().is_some_and(|x| x == EXT);
            if is_set || name.starts_with(TMP_PREFIX) {
                let len = e.metadata().map(|m| m.len()).unwrap_or(0);
                std::fs::remove_file(e.path())?;
                if is_set {
                    n += 1;
                    bytes += len;
                }
            }
        }
        Ok((n, bytes))
    }

    /// Whether a file for `key` exists whose header (magic, version, key, length) matches; the
    /// checksum is tested on load only.
    pub fn contains(&self, key: &OpKey) -> bool {
        let Ok(mut f) = std::fs::File::open(self.path(key)) else { return false };
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        read_header(&mut f, key, len).is_ok()
    }

    /// Load the set for `key`. A file that fails any check is removed and reported.
    pub fn load(&self, key: &OpKey) -> Load {
        let path = self.path(key);
        let mut f = match std::fs::File::open(&path) {
            Ok(f) => f,
            Err(_) => return Load::Miss,
        };
        let res = (|| -> Result<Vec<f64>, String> {
            let len = f.metadata().map_err(|e| e.to_string())?.len();
            let (n, sum) = read_header(&mut f, key, len)?;
            let mut data = vec![0.0f64; n];
            f.read_exact(f64_bytes_mut(&mut data)).map_err(|e| format!("reading the payload: {e}"))?;
            #[cfg(target_endian = "big")]
            data.iter_mut().for_each(|v| *v = f64::from_bits(u64::from_le(v.to_bits())));
            if checksum(&data) != sum {
                return Err("checksum mismatch".into());
            }
            Ok(data)
        })();
        match res {
            Ok(d) => {
                // least recently used first out: a load counts as a use (best effort)
                let _ = f.set_modified(std::time::SystemTime::now());
                Load::Hit(d)
            }
            Err(why) => {
                drop(f);
                let _ = std::fs::remove_file(&path);
                Load::Rejected(format!("{}: {why}; recomputed", path.display()))
            }
        }
    }

    /// Store the set for `key` atomically (temporary file, then rename), first evicting the least
    /// recently used sets as needed to stay within the bound. Returns false when the set alone
    /// exceeds the bound (not stored).
    pub fn store(&self, key: &OpKey, payload: &[f64]) -> std::io::Result<bool> {
        let kb = key.bytes();
        let total = (8 + 4 + 4 + kb.len() + 16 + 8 * payload.len()) as u64;
        if total > self.max_bytes {
            return Ok(false);
        }
        std::fs::create_dir_all(&*self.dir)?;
        let path = self.path(key);
        let mut entries = self.entries();
        entries.retain(|e| e.0 != path);
        let mut used: u64 = entries.iter().map(|e| e.1).sum();
        for (p, len, _) in &entries {
            if used + total <= self.max_bytes {
                break;
            }
            if std::fs::remove_file(p).is_ok() {
                used -= len;
            }
        }
        let tmp = self.dir.join(format!(
            "{TMP_PREFIX}{}-{}-{}",
            key.file_name(),
            std::process::id(),
            TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let write = || -> std::io::Result<()> {
            let mut w = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
            w.write_all(&MAGIC)?;
            w.write_all(&FORMAT_VERSION.to_le_bytes())?;
            w.write_all(&(kb.len() as u32).to_le_bytes())?;
            w.write_all(&kb)?;
            w.write_all(&(payload.len() as u64).to_le_bytes())?;
            w.write_all(&checksum(payload).to_le_bytes())?;
            #[cfg(target_endian = "little")]
            w.write_all(f64_bytes(payload))?;
            #[cfg(target_endian = "big")]
            for v in payload {
                w.write_all(&v.to_le_bytes())?;
            }
            w.into_inner().map_err(|e| e.into_error())?;
            std::fs::rename(&tmp, &path)
        };
        let r = write();
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r.map(|_| true)
    }
}

/// Check magic, version, key and length; returns (payload words, checksum).
fn read_header(f: &mut std::fs::File, key: &OpKey, file_len: u64) -> Result<(usize, u64), String> {
    let mut head = [0u8; 16];
    f.read_exact(&mut head).map_err(|_| "shorter than a header".to_string())?;
    if head[..8] != MAGIC {
        return Err("not an operator file (bad magic)".into());
    }
    let ver = u32::from_le_bytes(head[8..12].try_into().unwrap());
    if ver != FORMAT_VERSION {
        return Err(format!("format version {ver}, expected {FORMAT_VERSION}"));
    }
    let klen = u32::from_le_bytes(head[12..16].try_into().unwrap()) as usize;
    if klen > MAX_KEY_LEN {
        return Err(format!("key length {klen} is implausible"));
    }
    let want = key.bytes();
    let mut kb = vec![0u8; klen];
    f.read_exact(&mut kb).map_err(|_| "truncated key".to_string())?;
    if kb != want {
        return Err("holds another operator set (key mismatch)".into());
    }
    let mut nb = [0u8; 16];
    f.read_exact(&mut nb).map_err(|_| "truncated header".to_string())?;
    let n = u64::from_le_bytes(nb[..8].try_into().unwrap());
    let sum = u64::from_le_bytes(nb[8..].try_into().unwrap());
    let head_len = (16 + klen + 16) as u64;
    if n.checked_mul(8).and_then(|b| b.checked_add(head_len)) != Some(file_len) {
        return Err(format!("length {file_len} bytes does not match the header's {n} words (truncated?)"));
    }
    Ok((n as usize, sum))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(p: usize) -> OpKey {
        OpKey { kind: OpKind::C2E, kernel: "oseen", params: [0.0, 0.0], p, h: 1.0 }
    }

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("lamina-fmm-cache-unit-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn store_load_roundtrip_and_rejects() {
        let c = DiskCache::new(tmpdir("rt"));
        let data: Vec<f64> = (0..1001).map(|i| (i as f64).sin()).collect();
        assert!(matches!(c.load(&key(4)), Load::Miss));
        assert!(c.store(&key(4), &data).unwrap());
        assert!(c.contains(&key(4)));
        assert!(!c.contains(&key(5)));
        match c.load(&key(4)) {
            Load::Hit(d) => assert!(d.iter().zip(&data).all(|(a, b)| a.to_bits() == b.to_bits())),
            _ => panic!("expected a hit"),
        }
        // flip one bit of the payload: rejected and removed
        let path = c.dir().join(key(4).file_name());
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 3;
        bytes[last] ^= 4;
        std::fs::write(&path, &bytes).unwrap();
        assert!(matches!(c.load(&key(4)), Load::Rejected(_)));
        assert!(!path.exists());
        // truncated
        assert!(c.store(&key(4), &data).unwrap());
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 8]).unwrap();
        assert!(matches!(c.load(&key(4)), Load::Rejected(_)));
        // foreign file under the right name
        std::fs::write(&path, b"hello").unwrap();
        assert!(matches!(c.load(&key(4)), Load::Rejected(_)));
        // another key's file renamed to this key
        assert!(c.store(&key(5), &data).unwrap());
        std::fs::rename(c.dir().join(key(5).file_name()), &path).unwrap();
        assert!(matches!(c.load(&key(4)), Load::Rejected(_)));
        assert_eq!(c.clear().unwrap().0, 0);
        let _ = std::fs::remove_dir_all(c.dir());
    }

    #[test]
    fn bounded_size_evicts_oldest() {
        let data = vec![1.5f64; 1000];
        let one = (8 * 1000 + 16 + 16 + key(2).bytes().len()) as u64;
        let c = DiskCache::new(tmpdir("bound")).with_max_bytes(2 * one + 10);
        for p in 2..6 {
            assert!(c.store(&key(p), &data).unwrap());
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let (n, bytes) = c.usage();
        assert_eq!(n, 2);
        assert!(bytes <= c.max_bytes());
        assert!(c.contains(&key(4)) && c.contains(&key(5)) && !c.contains(&key(2)));
        // a set larger than the bound is not stored
        assert!(!c.store(&key(9), &vec![0.0; 10_000]).unwrap());
        assert_eq!(c.clear().unwrap(), (2, 2 * one));
        let _ = std::fs::remove_dir_all(c.dir());
    }

    #[test]
    fn keys_by_value() {
        let a = OpKey { kind: OpKind::M2L, kernel: "brinkman", params: [2.0, 5.0], p: 6, h: 0.25 };
        let mut b = a.clone();
        b.params[1] = 5.000000000000001;
        assert_ne!(a.bytes(), b.bytes());
        assert_ne!(a.file_name(), b.file_name());
        let mut c = a.clone();
        c.kind = OpKind::C2E;
        assert_ne!(a.bytes(), c.bytes());
    }
}
