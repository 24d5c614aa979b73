//! One file per subcommand.
pub mod bench;
pub mod collect;
pub mod cont;
pub mod eval;
pub mod fmm;
pub mod mesh;
pub mod run;
pub mod steady;
pub mod sweep;

/// Install the SIGINT / SIGTERM handlers of a long command: the first signal stores its number
/// in the returned flag (the command stops cleanly at its next check, keeping what it computed);
/// a second one finds the flag set and exits at once.
pub fn install_interrupt() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicUsize>> {
    use anyhow::Context;
    use std::sync::atomic::{AtomicBool, AtomicUsize};
    use std::sync::Arc;
    let interrupt = Arc::new(AtomicUsize::new(0));
    let signalled = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let install = || -> std::io::Result<()> {
            signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&signalled))?;
            signal_hook::flag::register(sig, Arc::clone(&signalled))?;
            signal_hook::flag::register_usize(sig, Arc::clone(&interrupt), sig as usize)?;
            Ok(())
        };
        install().with_context(|| format!("installing the handler of signal {sig}"))?;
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
