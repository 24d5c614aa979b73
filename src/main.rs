//! The `lamina` command line: `run`, `steady`, `continue`, `sweep`, `collect`, `eval`, `mesh`, `bench`, `fmm`, `scene`.

mod cli;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "lamina",
    version,
    about = "Elastic sheets in Stokes flow: FEM membrane + regularized Stokeslets + FMM"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Folder of the FMM's on-disk operator cache, or `off` (default: $LAMINA_FMM_CACHE, else
    /// $XDG_CACHE_HOME/lamina/fmm, else ~/.cache/lamina/fmm). Refused by `mesh`, `collect` and `scene`,
    /// which use no FMM.
    #[arg(long, global = true, value_name = "DIR|off")]
    fmm_cache: Option<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a simulation (the built-in default scene when no SCENE.toml is given).
    Run(cli::run::Args),
    /// Run a grid of scene overrides, one run folder per case (resumable, shardable).
    Sweep(cli::sweep::Args),
    /// Gather run folders (sweeps, runs, continuation branches) into one CSV and SVG plots.
    Collect(cli::collect::Args),
    /// Evaluate velocities from points and forces given as .npy files.
    Eval(cli::eval::Args),
    /// Write a mesh for inspection and print its quality.
    Mesh(cli::mesh::Args),
    /// Benchmarks that write CSV (e.g. `lamina bench fmm`).
    Bench(cli::bench::Args),
    /// A steady state by Newton-Krylov (and its stability with --eigs N).
    Steady(cli::steady::Args),
    /// Follow a branch of steady states in a parameter (pseudo-arclength, folds, stability).
    Continue(cli::cont::Args),
    /// The FMM's on-disk operator cache: `lamina fmm precompute --tols ...`, `lamina fmm cache --clear`.
    Fmm(cli::fmm::Args),
    /// Scene reference: `lamina scene keys` lists every key with its default and meaning.
    Scene(cli::scene::Args),
}

fn main() {
    // A closed stdout (`lamina ... | head`) ends the process quietly, as it does any Unix
    // filter, instead of a panic at the next print: Rust ignores SIGPIPE by default. A run
    // stopped this way keeps what it wrote (manifest `running`, resumable from its checkpoint).
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE at start, before any thread exists
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    lamina::provenance::mark_start();
    // the direct sums' code paths (SIMD dispatch, exact 1/sqrt, unfused AVX2), for comparisons;
    // first, so that `--version` and every provenance name the level in use
    lamina_kernels::set_code_paths(lamina_kernels::CodePaths::from_lookup(|k| std::env::var_os(k)));
    // `lamina --version`: the version, the commit it was built from and this machine's SIMD level
    let version: &'static str = Box::leak(lamina::provenance::version_text().into_boxed_str());
    let cli = Cli::from_arg_matches(&Cli::command().version(version).get_matches()).unwrap_or_else(|e| e.exit());
    // an option that would do nothing is refused rather than ignored
    let no_fmm = match cli.command {
        Command::Mesh(_) => Some("mesh"),
        Command::Collect(_) => Some("collect"),
        Command::Scene(_) => Some("scene"),
        _ => None,
    };
    if let (Some(c), Some(_)) = (no_fmm, &cli.fmm_cache) {
        eprintln!("error: --fmm-cache: `lamina {c}` uses no FMM, so it has no operator cache; drop the option");
        std::process::exit(2);
    }
    let cache = cli::fmm::resolve_cache(cli.fmm_cache.as_deref()).unwrap_or_else(|e| {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    });
    lamina::model::mobility::set_fmm_disk_cache(cache.clone());
    // the preconditioner's local part and coarse level, for comparisons (the library reads no
    // environment)
    if let Some(v) = std::env::var_os("LAMINA_PRECOND") {
        match lamina::solve::precond::LocalPart::parse(&v.to_string_lossy()) {
            Ok(p) => lamina::solve::precond::set_local_override(Some(p)),
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        }
    }
    // the FMM's dense translations instead of the axis blocks, for comparisons
    if std::env::var_os("LAMINA_FMM_DENSE_TRANSLATIONS").is_some_and(|v| v == "1") {
        lamina_fmm::ops::set_dense_translations(true);
    }
    // one line per shift-invert solve of the eigenvalue computation, to watch a long one
    if std::env::var_os("LAMINA_EIG_PROGRESS").is_some_and(|v| v == "1") {
        lamina::solve::eigs::set_progress(|s| eprintln!("  {s}"));
    }
    if let Some(v) = std::env::var_os("LAMINA_COARSE") {
        match lamina::run::steady::CoarseChoice::parse(&v.to_string_lossy()) {
            Ok(c) => lamina::run::steady::set_coarse_choice(c),
            Err(e) => {
                eprintln!("error: LAMINA_COARSE = {e}");
                std::process::exit(2);
            }
        }
    }
    let result = match cli.command {
        Command::Run(a) => cli::run::main(a),
        Command::Sweep(a) => cli::sweep::main(a),
        Command::Collect(a) => cli::collect::main(a),
        Command::Eval(a) => cli::eval::main(a),
        Command::Mesh(a) => cli::mesh::main(a),
        Command::Bench(a) => cli::bench::main(a),
        Command::Steady(a) => cli::steady::main(a),
        Command::Continue(a) if a.fold_curve => cli::fold_curve::run(a),
        Command::Continue(a) => cli::cont::main(a),
        Command::Fmm(a) => cli::fmm::main(a, cache),
        Command::Scene(a) => cli::scene::main(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every subcommand and every option has a help text, and every option named `out` (an
    /// output is written) takes `-o` too.
    #[test]
    fn help_is_complete_and_out_is_o_everywhere() {
        fn walk(cmd: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for a in cmd.get_arguments() {
                let id = a.get_id().as_str();
                if ["help", "version"].contains(&id) {
                    continue;
                }
                if a.get_help().is_none() && a.get_long_help().is_none() {
                    missing.push(format!("{path} --{id}: no help text"));
                }
                if id == "out" && a.get_short() != Some('o') {
                    missing.push(format!("{path} --out: no -o"));
                }
            }
            for s in cmd.get_subcommands() {
                if s.get_name() == "help" {
                    continue;
                }
                if s.get_about().is_none() {
                    missing.push(format!("{path} {}: no about text", s.get_name()));
                }
                walk(s, &format!("{path} {}", s.get_name()), missing);
            }
        }
        let mut missing = Vec::new();
        let cmd = Cli::command();
        cmd.clone().debug_assert();
        walk(&cmd, "lamina", &mut missing);
        assert!(missing.is_empty(), "{}", missing.join("\n"));
    }

    /// Every default value shown in `--help` is accepted by its own parser (`bench fmm --sizes`
    /// showed `1000 3000 ...`, which its comma-delimited parser refused).
    #[test]
    fn defaults_parse() {
        fn walk(cmd: &clap::Command, path: Vec<String>) {
            for a in cmd.get_arguments() {
                let d = a.get_default_values();
                if d.is_empty() || !a.get_action().takes_values() || a.is_positional() {
                    continue;
                }
                let v: Vec<String> = d.iter().map(|s| s.to_string_lossy().into_owned()).collect();
                // several defaults are shown space separated, which a delimited list does not parse
                assert!(v.len() == 1, "{path:?} --{}: defaults {v:?} shown as `{}`", a.get_id(), v.join(" "));
                let mut argv: Vec<String> = vec!["lamina".into()];
                argv.extend(path.iter().cloned());
                // the value as shown in --help, one argument
                argv.push(format!("--{}", a.get_long().unwrap()));
                argv.push(v.join(","));
                let required: Vec<_> =
                    cmd.get_arguments().filter(|r| r.is_required_set() && !r.is_positional()).collect();
                for r in required {
                    argv.push(format!("--{}", r.get_long().unwrap()));
                    argv.push(r.get_possible_values().first().map(|p| p.get_name().to_string()).unwrap_or("1".into()));
                }
                if let Err(e) = Cli::try_parse_from(&argv) {
                    assert!(
                        !matches!(
                            e.kind(),
                            clap::error::ErrorKind::ValueValidation | clap::error::ErrorKind::InvalidValue
                        ),
                        "{argv:?}: {e}"
                    );
                }
            }
            for s in cmd.get_subcommands() {
                let mut p = path.clone();
                p.push(s.get_name().to_string());
                walk(s, p);
            }
        }
        walk(&Cli::command(), vec![]);
    }
}
