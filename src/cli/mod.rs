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
