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
//! **Bounded size.** Before a set is stored, stale temporaries are removed (below), then the least
//! recently used sets (by modification time; a load touches its file) until the folder's sets,
//! the unfinished writes of other processes and the new set fit in [`DiskCache::max_bytes`]
//! (default [`DEFAULT_MAX_BYTES`]); a set larger than the bound is not stored.
//!
//! **Only its own files.** The folder may hold other files (it may be a folder the user named):
//! removal ([`DiskCache::clear`], eviction, stale-temporary cleaning) touches only files that are
//! the cache's own by *both* name and content: a set is named `KERNEL-KIND-pP-HASH.lfo` (16 hex
//! digits) and begins with the magic `LAMFMMOP` (any format version, so that older formats are
//! cleared too); a temporary is named `.tmp-SETNAME-PID-N` and holds a prefix of a set's bytes
//! (possibly none: a writer killed before its first flush). Anything else (`notes.txt`,
//! `.tmp-mynotes`, a `thesis.lfo` of another program) is left alone and not counted.
//! (A load still removes a file under its key's exact name that fails its checks: that name is
//! the cache's slot, and the file would be replaced by the next store anyway.)
//!
//! **Stale temporaries.** A writer killed mid-write (`kill -9`, power loss) leaves its temporary.
//! Temporaries count toward the bound, and one is *stale*, and removed by the next store or
//! [`DiskCache::clear`], when it was last modified [`STALE_TMP_AGE`] ago, or (Linux) when the
//! process named by its PID no longer exists and it was last modified [`DEAD_WRITER_AGE`] ago (a
//! live writer modifies its file at every 1 MiB flushed, so a temporary of another machine
//! sharing the folder, whose PID means nothing here, is not taken while it is being written).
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
/// A temporary not modified for this long is stale (its writer died, or hung).
pub const STALE_TMP_AGE: std::time::Duration = std::time::Duration::from_secs(3600);
/// A temporary whose writer process is gone (Linux: no `/proc/PID`) and that was not modified
/// for this long is stale.
pub const DEAD_WRITER_AGE: std::time::Duration = std::time::Duration::from_secs(60);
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
    for v in [crate::setup::R_INNER, crate::setup::R_OUTER] {
        b.extend(v.to_bits().to_le_bytes());
    }
    b.extend((crate::setup::SVD_TASKS as u32).to_le_bytes());
    b.push(crate::setup::simd_ok() as u8);
    b.push(crate::setup::avx512_ok() as u8);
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
        b.extend(crate::setup::rcond(self.p).to_bits().to_le_bytes());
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

/// What a cache folder holds of the cache's own files ([`DiskCache::usage_detail`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Usage {
    /// Operator sets and their bytes.
    pub sets: usize,
    pub set_bytes: u64,
    /// Temporaries (writes in progress, or left by interrupted writers) and their bytes.
    pub temps: usize,
    pub temp_bytes: u64,
    /// Of those, the stale ones (removed by the next store or [`DiskCache::clear`]).
    pub stale_temps: usize,
    pub stale_bytes: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum EntryKind {
    Set,
    Temp { stale: bool },
}

/// One of the cache's own files.
struct Entry {
    path: PathBuf,
    len: u64,
    modified: std::time::SystemTime,
    kind: EntryKind,
}

/// The operator-kind tags of set names, this format's and older ones' (format 1-3 kept the
/// translations as `m2m-l2l` sets).
const KIND_TAGS: [&str; 3] = ["c2e", "m2l", "m2m-l2l"];

/// Whether `name` has the form of a set's file name, `KERNEL-KIND-pP-HASH.lfo`
/// ([`OpKey::file_name`]).
fn is_set_name(name: &str) -> bool {
    let Some(stem) = name.strip_suffix(&format!(".{EXT}")) else { return false };
    let Some((rest, hash)) = stem.rsplit_once('-') else { return false };
    let Some((rest, p)) = rest.rsplit_once('-') else { return false };
    let hex = hash.len() == 16 && hash.bytes().all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(&c));
    let order = p.strip_prefix('p').is_some_and(|d| !d.is_empty() && d.bytes().all(|c| c.is_ascii_digit()));
    let kernel_kind = KIND_TAGS.iter().any(|tag| {
        rest.strip_suffix(tag).and_then(|k| k.strip_suffix('-')).is_some_and(|k| {
            !k.is_empty() && k.bytes().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'_')
        })
    });
    hex && order && kernel_kind
}

/// `Some(writer PID)` when `name` has the form of a temporary's name, `.tmp-SETNAME-PID-N`
/// ([`DiskCache::store`]); the PID is `None` when it does not fit in a u32.
fn parse_tmp_name(name: &str) -> Option<Option<u32>> {
    let rest = name.strip_prefix(TMP_PREFIX)?;
    let (rest, counter) = rest.rsplit_once('-')?;
    let (set, pid) = rest.rsplit_once('-')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|c| c.is_ascii_digit());
    (digits(counter) && digits(pid) && is_set_name(set)).then(|| pid.parse().ok())
}

/// Whether the file begins as the cache's files do: the magic (a set), or a prefix of it, possibly
/// empty (a temporary, whose writer may have been killed before its first flush).
fn has_own_header(path: &Path, len: u64, temporary: bool) -> bool {
    let Ok(mut f) = std::fs::File::open(path) else { return false };
    let mut head = [0u8; 8];
    let n = (len.min(8)) as usize;
    if f.read_exact(&mut head[..n]).is_err() {
        return false;
    }
    head[..n] == MAGIC[..n] && (temporary || n == 8)
}

/// Whether the process `pid` is known to be gone (Linux: no `/proc/PID`; elsewhere never known).
fn writer_is_gone(pid: u32) -> bool {
    if pid == std::process::id() {
        return false;
    }
    cfg!(target_os = "linux") && Path::new("/proc/self").exists() && !Path::new(&format!("/proc/{pid}")).exists()
}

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

    /// The cache's own files of the folder (see the module docs: by name and content): sets and
    /// temporaries, sets oldest first.
    fn scan(&self) -> Vec<Entry> {
        let Ok(rd) = std::fs::read_dir(&*self.dir) else { return Vec::new() };
        let now = std::time::SystemTime::now();
        let mut v: Vec<Entry> = rd
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let name = e.file_name();
                let name = name.to_str()?;
                let tmp = if is_set_name(name) { None } else { Some(parse_tmp_name(name)?) };
                let m = e.metadata().ok()?;
                if !m.is_file() || !has_own_header(&e.path(), m.len(), tmp.is_some()) {
                    return None;
                }
                let modified = m.modified().unwrap_or(std::time::UNIX_EPOCH);
                let kind = match tmp {
                    None => EntryKind::Set,
                    Some(pid) => {
                        let age = now.duration_since(modified).unwrap_or_default();
                        let dead = pid.is_some_and(writer_is_gone) && age >= DEAD_WRITER_AGE;
                        EntryKind::Temp { stale: dead || age >= STALE_TMP_AGE }
                    }
                };
                Some(Entry { path: e.path(), len: m.len(), modified, kind })
            })
            .collect();
        v.sort_by(|a, b| a.modified.cmp(&b.modified).then_with(|| a.path.cmp(&b.path)));
        v
    }

    /// What the folder holds of the cache's own files.
    pub fn usage_detail(&self) -> Usage {
        let mut u = Usage::default();
        for e in self.scan() {
            match e.kind {
                EntryKind::Set => {
                    u.sets += 1;
                    u.set_bytes += e.len;
                }
                EntryKind::Temp { stale } => {
                    u.temps += 1;
                    u.temp_bytes += e.len;
                    if stale {
                        u.stale_temps += 1;
                        u.stale_bytes += e.len;
                    }
                }
            }
        }
        u
    }

    /// Number of cached sets, and the bytes the cache's files take (the sets and the temporaries
    /// of unfinished or interrupted writes: what counts toward the bound).
    pub fn usage(&self) -> (usize, u64) {
        let u = self.usage_detail();
        (u.sets, u.set_bytes + u.temp_bytes)
    }

    /// Remove the stale temporaries (module docs) of this folder. Returns their number and bytes.
    pub fn clean_stale(&self) -> (usize, u64) {
        let (mut n, mut bytes) = (0, 0);
        for e in self.scan() {
            if matches!(e.kind, EntryKind::Temp { stale: true }) && std::fs::remove_file(&e.path).is_ok() {
                n += 1;
                bytes += e.len;
            }
        }
        (n, bytes)
    }

    /// Remove every cached set and every stale temporary of this folder (the temporary of a
    /// write in progress is left to its writer); files that are not the cache's own (module
    /// docs) are left alone. Returns the number of sets removed and the bytes removed (sets and
    /// temporaries).
    pub fn clear(&self) -> std::io::Result<(usize, u64)> {
        match std::fs::read_dir(&*self.dir) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((0, 0)),
            Err(e) => return Err(e),
        }
        let (mut n, mut bytes) = (0, 0);
        for e in self.scan() {
            match e.kind {
                EntryKind::Set => {
                    match std::fs::remove_file(&e.path) {
                        Ok(()) => {}
                        // removed meanwhile (evicted or rejected by another process)
                        Err(err) if err.kind() == std::io::ErrorKind::NotFound => continue,
                        Err(err) => return Err(err),
                    }
                    n += 1;
                    bytes += e.len;
                }
                EntryKind::Temp { stale: true } => {
                    if std::fs::remove_file(&e.path).is_ok() {
                        bytes += e.len;
                    }
                }
                EntryKind::Temp { stale: false } => {}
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
        self.clean_stale();
        // the sets (oldest first) and the live temporaries of other writers count; only sets are
        // evicted
        let mut entries = self.scan();
        entries.retain(|e| e.path != path && !matches!(e.kind, EntryKind::Temp { stale: true }));
        let mut used: u64 = entries.iter().map(|e| e.len).sum();
        for e in entries.iter().filter(|e| e.kind == EntryKind::Set) {
            if used + total <= self.max_bytes {
                break;
            }
            if std::fs::remove_file(&e.path).is_ok() {
                used -= e.len;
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

    /// Files of other programs in the folder: never removed, evicted or counted (issue 24 item 2).
    #[test]
    fn foreign_files_are_left_alone() {
        let data = vec![0.25f64; 1000];
        let one = (8 * 1000 + 16 + 16 + key(2).bytes().len()) as u64;
        let dir = tmpdir("foreign");
        std::fs::create_dir_all(&dir).unwrap();
        let foreign: Vec<(&str, &[u8])> = vec![
            ("notes.txt", b"my notes"),
            (".tmp-mynotes", b"draft"),
            ("thesis.lfo", b"LaTeX output, not an operator set"),
            // a set's name, another program's content
            ("oseen-c2e-p7-0123456789abcdef.lfo", b"something else entirely"),
            // lamina's magic under a name that is not the cache's
            ("backup-of-a-set.lfo", b"LAMFMMOP\x04\x00\x00\x00"),
            // a temporary's name around a name that is not a set's
            (".tmp-thesis.lfo-123-0", b""),
        ];
        for (name, bytes) in &foreign {
            std::fs::write(dir.join(name), bytes).unwrap();
        }
        let c = DiskCache::new(&dir).with_max_bytes(2 * one + 10);
        assert_eq!(c.usage(), (0, 0), "foreign files are not counted");
        for p in 2..6 {
            assert!(c.store(&key(p), &data).unwrap());
        }
        assert_eq!(c.usage(), (2, 2 * one), "eviction kept two sets");
        assert_eq!(c.clear().unwrap(), (2, 2 * one));
        for (name, bytes) in &foreign {
            assert_eq!(std::fs::read(dir.join(name)).unwrap(), *bytes, "{name} was touched");
        }
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), foreign.len(), "{left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn set_and_temporary_names() {
        let k = key(6);
        assert!(is_set_name(&k.file_name()));
        let m = OpKey { kind: OpKind::M2L, kernel: "brinkman", params: [2.0, 5.0], p: 12, h: 0.25 };
        assert!(is_set_name(&m.file_name()));
        assert!(is_set_name("oseen-m2m-l2l-p9-00000000deadbeef.lfo"), "format 1-3 translation sets");
        for bad in [
            "thesis.lfo",
            "oseen-c2e-p6-0123.lfo",
            "oseen-c2e-p6-0123456789ABCDEF.lfo",
            "oseen-xyz-p6-0123456789abcdef.lfo",
            "-c2e-p6-0123456789abcdef.lfo",
            "oseen-c2e-6-0123456789abcdef.lfo",
            "oseen-c2e-p6-0123456789abcdef.lfo.bak",
        ] {
            assert!(!is_set_name(bad), "{bad}");
        }
        assert_eq!(parse_tmp_name(&format!(".tmp-{}-4242-7", k.file_name())), Some(Some(4242)));
        assert_eq!(parse_tmp_name(&format!(".tmp-{}-99999999999-7", k.file_name())), Some(None));
        assert_eq!(parse_tmp_name(".tmp-mynotes"), None);
        assert_eq!(parse_tmp_name(&format!(".tmp-{}-12", k.file_name())), None);
    }

    /// A writer killed mid-write leaves a temporary: counted toward the bound, removed when
    /// stale; a live writer's is kept (issue 24 item 3).
    #[test]
    fn stale_temporaries_are_counted_and_cleaned() {
        use std::time::{Duration, SystemTime};
        let dir = tmpdir("stale");
        std::fs::create_dir_all(&dir).unwrap();
        let c = DiskCache::new(&dir);
        let mut partial = MAGIC.to_vec();
        partial.extend([7u8; 4000]);
        let make = |name: String, age: Duration| {
            let p = dir.join(name);
            std::fs::write(&p, &partial).unwrap();
            let f = std::fs::File::options().write(true).open(&p).unwrap();
            f.set_modified(SystemTime::now() - age).unwrap();
            p
        };
        let me = std::process::id();
        // old, whatever its PID
        let old = make(format!(".tmp-{}-{me}-0", key(3).file_name()), Duration::from_secs(2 * 3600));
        // a PID that cannot exist, not modified for 5 minutes
        let dead = make(format!(".tmp-{}-4294967295-0", key(4).file_name()), Duration::from_secs(300));
        // a live writer (this process), just written
        let live = make(format!(".tmp-{}-{me}-1", key(5).file_name()), Duration::ZERO);
        // an empty one (killed before its first flush), old
        let empty = dir.join(format!(".tmp-{}-{me}-2", key(6).file_name()));
        std::fs::write(&empty, b"").unwrap();
        std::fs::File::options()
            .write(true)
            .open(&empty)
            .unwrap()
            .set_modified(SystemTime::now() - Duration::from_secs(7200))
            .unwrap();
        let n = partial.len() as u64;
        let u = c.usage_detail();
        assert_eq!((u.sets, u.temps, u.temp_bytes), (0, 4, 3 * n), "{u:?}");
        assert_eq!((u.stale_temps, u.stale_bytes), (3, 2 * n), "{u:?}");
        assert_eq!(c.usage(), (0, 3 * n), "temporaries count toward the bound");
        // a store cleans the stale ones and counts the live one
        let data = vec![1.0f64; 1000];
        let one = (8 * 1000 + 16 + 16 + key(2).bytes().len()) as u64;
        assert!(c.store(&key(2), &data).unwrap());
        assert!(!old.exists() && !dead.exists() && !empty.exists() && live.exists());
        assert_eq!(c.usage(), (1, one + n));
        // the live temporary takes room: a bound of one set plus it leaves no room for a second set
        let tight = DiskCache::new(&dir).with_max_bytes(one + n + one / 2);
        assert!(tight.store(&key(7), &data).unwrap());
        assert!(!tight.contains(&key(2)) && tight.contains(&key(7)), "the older set was evicted");
        assert!(live.exists(), "a live writer's temporary is never evicted");
        // --clear keeps a live write, removes the sets
        assert_eq!(c.clear().unwrap(), (1, one));
        assert!(live.exists());
        std::fs::File::options()
            .write(true)
            .open(&live)
            .unwrap()
            .set_modified(SystemTime::now() - Duration::from_secs(3601))
            .unwrap();
        assert_eq!(c.clear().unwrap(), (0, n), "now stale");
        assert!(!live.exists());
        let _ = std::fs::remove_dir_all(&dir);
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
