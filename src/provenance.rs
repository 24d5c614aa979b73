//! Provenance: what made a result, recorded in every manifest (`manifest.json` of `lamina run`,
//! `steady`, `continue`; `sweep.json`) as `provenance`, and in the header of written scenes and
//! VTK frames ([`header_line`]).
//!
//! * `lamina_version`: the crate version; `git_commit`: the commit of the source tree at build
//!   time (40 hex digits, `-dirty` when tracked files differed from it; `unknown` when built
//!   outside a git checkout, e.g. from a tarball; see `build.rs`);
//! * `command_line`: the program's arguments, as given;
//! * `host`: the CPU model (`/proc/cpuinfo` `model name`, `unknown` elsewhere), the logical
//!   cores the process may use, the SIMD level of the direct sums
//!   ([`lamina_kernels::direct_simd_level`]: `avx512`, `avx2` or `baseline`), the host name and OS;
//! * `threads`: the rayon pool's size;
//! * `started_utc`: when the process started ([`mark_start`], else the first use of this
//!   module), `ended_utc`: when the command ended (`null` while it runs), both ISO 8601 UTC with
//!   seconds (`2026-12-25T06:50:12Z`).
//!
//! A resumed run records the invocation that wrote the manifest last (its `started_utc` is the
//! resume's; `wall_time_total_s` in the run manifest adds all invocations up).

use serde::{Deserialize, Serialize};
use std::sync::OnceLock;
use std::time::SystemTime;

/// The git commit lamina was built from (see the module docs).
pub const GIT_COMMIT: &str = env!("LAMINA_GIT_COMMIT");
/// The crate version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

static START: OnceLock<SystemTime> = OnceLock::new();

/// Record now as the process's start (call first thing in `main`); later calls change nothing.
pub fn mark_start() {
    START.get_or_init(SystemTime::now);
}

/// The machine a command ran on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Host {
    pub cpu: String,
    pub cores: usize,
    pub simd: String,
    pub hostname: String,
    pub os: String,
}

/// The provenance block of a manifest (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub lamina_version: String,
    pub git_commit: String,
    pub command_line: Vec<String>,
    pub host: Host,
    pub threads: usize,
    pub started_utc: String,
    pub ended_utc: Option<String>,
}

/// The CPU model name (Linux: `/proc/cpuinfo`), else `unknown`.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// gethostname(2), where /proc does not say (the library reads no environment).
fn gethostname() -> Option<String> {
    #[cfg(unix)]
    {
        let mut buf = [0u8; 256];
        // SAFETY: the buffer is valid for its length; gethostname writes at most that many bytes
        let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
        if rc == 0 {
            let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
            return Some(String::from_utf8_lossy(&buf[..end]).into_owned()).filter(|h| !h.is_empty());
        }
        None
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// The host of this process.
pub fn host() -> Host {
    let hostname = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .or_else(gethostname)
        .unwrap_or_else(|| "unknown".into());
    Host {
        cpu: cpu_model(),
        cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        simd: lamina_kernels::direct_simd_level().to_string(),
        hostname,
        os: format!("{} {}", std::env::consts::OS, std::env::consts::ARCH),
    }
}

/// ISO 8601 UTC with seconds of a time (`1970-01-01T00:00:00Z` before the epoch).
pub fn utc_iso(t: SystemTime) -> String {
    let (y, m, d, hh, mm, ss) = civil(t);
    format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}Z")
}

/// `YYYYmmdd-HHMMSS` in UTC (folder names).
pub fn utc_stamp(t: SystemTime) -> String {
    let (y, m, d, hh, mm, ss) = civil(t);
    format!("{y:04}{m:02}{d:02}-{hh:02}{mm:02}{ss:02}")
}

/// UTC calendar date and time of `t`: the civil-from-days algorithm of H. Hinnant
/// (<https://howardhinnant.github.io/date_algorithms.html>, `civil_from_days`), exact for every
/// date after 1970 (kept by hand: a date crate for one formatting function is not worth its build).
fn civil(t: SystemTime) -> (i64, i64, i64, u64, u64, u64) {
    let secs = t.duration_since(SystemTime::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let days = (secs / 86400) as i64;
    let rem = secs % 86400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    (y, m, d, rem / 3600, (rem % 3600) / 60, rem % 60)
}

impl Provenance {
    /// The provenance of this process now: `ended` says whether the command has ended (then
    /// `ended_utc` is now). `threads` is the rayon pool's size.
    pub fn capture(ended: bool) -> Provenance {
        let start = *START.get_or_init(SystemTime::now);
        Provenance {
            lamina_version: VERSION.into(),
            git_commit: GIT_COMMIT.into(),
            command_line: std::env::args_os().map(|a| a.to_string_lossy().into_owned()).collect(),
            host: host(),
            threads: rayon::current_num_threads(),
            started_utc: utc_iso(start),
            ended_utc: ended.then(|| utc_iso(SystemTime::now())),
        }
    }
}

/// `lamina VERSION (commit COMMIT)`, for the headers of written files.
pub fn header_line() -> String {
    format!("lamina {VERSION} (commit {GIT_COMMIT})")
}

/// The text of `lamina --version`: version, commit and SIMD level of this machine.
pub fn version_text() -> String {
    format!("{VERSION} (commit {GIT_COMMIT}, direct-sum SIMD {})", lamina_kernels::direct_simd_level())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_civil_utc() {
        let at = |s: u64| SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(s);
        assert_eq!(utc_iso(at(0)), "1970-01-01T00:00:00Z");
        // 2000-02-29 12:34:56 (a leap day of a century leap year)
        assert_eq!(utc_iso(at(951_827_696)), "2000-02-29T12:34:56Z");
        assert_eq!(utc_stamp(at(1798181412)), "20261225-065012");
        let p = Provenance::capture(true);
        assert_eq!(p.lamina_version, VERSION);
        assert!(p.ended_utc.is_some() && p.host.cores >= 1 && !p.command_line.is_empty());
    }
}
