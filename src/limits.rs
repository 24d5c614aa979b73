//! Resource checks made before large work starts: the memory the system says is available, and
//! a refusal, naming the work, of what would not fit (mesh generation, runs, FMM set-up).

/// The memory the system says is available: `MemAvailable` of /proc/meminfo, lowered to what the
/// process's cgroup still allows when it sets a limit (a container, a SLURM job with `--mem`),
/// since there the cgroup, not the host, decides when the kernel kills the process. `None` where
/// neither says (not Linux).
///
/// Hand-written rather than the sysinfo crate: sysinfo 0.40 needs Rust 1.95 (lamina's MSRV is
/// 1.90) and adds about 7 CPU-seconds of build time (measured in a bare crate, AMD EPYC host,
/// 2026-12-25), for the few files read here.
pub fn available_memory() -> Option<u64> {
    let host = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
        let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb * 1024)
    });
    let cgroup = cgroup_headroom();
    match (host, cgroup) {
        (Some(h), Some(c)) => Some(h.min(c)),
        (h, c) => h.or(c),
    }
}

/// What this process's cgroup still allows, or `None` without a limit. cgroup v2 (the `0::`
/// line of /proc/self/cgroup): `memory.max - memory.current` ("max", no limit, does not parse).
/// cgroup v1 (the `memory` controller's line): `memory.limit_in_bytes` alone, since v1's usage
/// counts the page cache (the unlimited value, about 9.2e18, is harmless under the `min`). The
/// cgroup's own folder is tried first, then the controller's root (inside a container's cgroup
/// namespace the process's cgroup is the root).
fn cgroup_headroom() -> Option<u64> {
    let own = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let read = |p: std::path::PathBuf| std::fs::read_to_string(p).ok().and_then(|s| s.trim().parse::<u64>().ok());
    let dirs = |root: &str, rel: &str| {
        let root = std::path::Path::new(root);
        [root.join(rel.trim().trim_start_matches('/')), root.to_path_buf()]
    };
    if let Some(rel) = own.lines().find_map(|l| l.strip_prefix("0::")) {
        for d in dirs("/sys/fs/cgroup", rel) {
            if let Some(max) = read(d.join("memory.max")) {
                return Some(max.saturating_sub(read(d.join("memory.current")).unwrap_or(0)));
            }
        }
    }
    let rel = own.lines().find_map(|l| {
        let mut f = l.splitn(3, ':');
        let (_, ctl, path) = (f.next()?, f.next()?, f.next()?);
        ctl.split(',').any(|c| c == "memory").then_some(path)
    })?;
    dirs("/sys/fs/cgroup/memory", rel).into_iter().find_map(|d| read(d.join("memory.limit_in_bytes")))
}

/// Work refused by [`check_memory`]: its estimate is above what is available.
#[derive(Clone, Debug, thiserror::Error)]
#[error("{what} needs about {:.1} GB of memory, but only {:.1} GB are available", *.needed as f64 / 1e9, *.available as f64 / 1e9)]
pub struct MemoryError {
    /// What was refused, in words.
    pub what: String,
    /// The estimate, bytes.
    pub needed: u128,
    /// What is available, bytes.
    pub available: u64,
}

/// Refuse work whose estimated memory exceeds what is available.
pub fn check_memory(what: &str, bytes: u128, available: Option<u64>) -> Result<(), MemoryError> {
    if let Some(avail) = available {
        if bytes > avail as u128 {
            return Err(MemoryError { what: what.to_string(), needed: bytes, available: avail });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn available_memory_is_positive_and_below_the_host_total_on_linux() {
        if !cfg!(target_os = "linux") {
            return;
        }
        let a = super::available_memory().expect("Linux reports available memory");
        let total: u64 = std::fs::read_to_string("/proc/meminfo")
            .unwrap()
            .lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|v| v.split_whitespace().next()?.parse().ok())
            .unwrap();
        assert!(a > 0 && a <= total * 1024, "available {a} against MemTotal {total} kB");
    }
}
