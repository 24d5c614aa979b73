//! Resource checks made before large work starts: the memory the system says is available, and
//! a refusal, naming the work, of what would not fit (mesh generation, runs, FMM set-up).

/// The memory the system says is available (`MemAvailable` of /proc/meminfo), if it says.
pub fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuse work whose estimated memory exceeds what is available.
pub fn check_memory(what: &str, bytes: u128, available: Option<u64>) -> Result<(), String> {
    if let Some(avail) = available {
        if bytes > avail as u128 {
            return Err(format!(
                "{what} needs about {:.1} GB of memory, but only {:.1} GB are available",
                bytes as f64 / 1e9,
                avail as f64 / 1e9
            ));
        }
    }
    Ok(())
}
