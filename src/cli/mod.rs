//! One file per subcommand.
pub mod bench;
pub mod collect;
pub mod cont;
pub mod eval;
pub mod fmm;
pub mod fold_curve;
pub mod mesh;
pub mod progress;
pub mod run;
pub mod scene;
pub mod steady;
pub mod sweep;

/// A second SIGINT / SIGTERM this soon after the first (milliseconds) is the same stop request,
/// not an "exit now": a batch system that signals every process of a job (SLURM's `scancel`,
/// a time limit) reaches a sweep's case directly and through the sweep, which forwards the
/// signal it got; the two arrive within milliseconds of each other.
pub const DUPLICATE_SIGNAL_MS: u64 = 1000;

/// Install the SIGINT / SIGTERM handlers of a long command: the first signal stores its number
/// in the returned flag (the command stops cleanly at its next check, keeping what it computed);
/// a second one, more than [`DUPLICATE_SIGNAL_MS`] after the first, exits at once (128 + signal).
pub fn install_interrupt() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicUsize>> {
    use anyhow::Context;
    use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering::SeqCst};
    use std::sync::Arc;
    let interrupt = Arc::new(AtomicUsize::new(0));
    // when the first signal came, in ms since `start`, plus 1 (0: none yet)
    let first = Arc::new(AtomicU64::new(0));
    let start = std::time::Instant::now();
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let (flag, first) = (Arc::clone(&interrupt), Arc::clone(&first));
        let handler = move || {
            // async-signal-safe: atomics and clock_gettime(CLOCK_MONOTONIC) only, no allocation
            let now = start.elapsed().as_millis() as u64 + 1;
            if flag.compare_exchange(0, sig as usize, SeqCst, SeqCst).is_ok() {
                first.store(now, SeqCst);
            } else if now.saturating_sub(first.load(SeqCst)) > DUPLICATE_SIGNAL_MS {
                signal_hook::low_level::exit(128 + sig);
            }
        };
        // SAFETY: the handler only touches atomics and reads the monotonic clock, both
        // async-signal-safe, and it never panics
        unsafe { signal_hook::low_level::register(sig, handler) }
            .with_context(|| format!("installing the handler of signal {sig}"))?;
    }
    Ok(interrupt)
}

/// Print `line` to stderr on a line of its own while a progress bar may be drawn there: the
/// bar is cleared, the line printed, the bar drawn again below it (a plain `eprintln!` would
/// land on the bar's line). Every message printed while a bar is active goes through here.
pub fn eprint_line(bar: Option<&indicatif::ProgressBar>, line: &str) {
    match bar {
        Some(b) => b.suspend(|| eprintln!("{line}")),
        None => eprintln!("{line}"),
    }
}

/// Set the rayon pool size once (0 or None: rayon's default, all cores).
pub fn init_threads(threads: Option<usize>) -> anyhow::Result<usize> {
    if let Some(n) = threads {
        if n == 0 {
            anyhow::bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| anyhow::anyhow!("could not set up {n} threads: {e}"))?;
    }
    Ok(rayon::current_num_threads())
}
