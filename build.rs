//! Build-time provenance: the git commit of the source tree, as `LAMINA_GIT_COMMIT` for
//! `lamina::provenance`.
//!
//! * In a git checkout whose top level is this crate's folder: `git rev-parse HEAD` (40 hex
//!   digits), with `-dirty` when tracked files differ from it at build time.
//! * Anywhere else (a tarball, `cargo install` from crates.io, a checkout inside another
//!   repository's tree, no `git` program): `unknown`. `LAMINA_GIT_COMMIT` set in the build's
//!   environment (a packager's) wins over both.
//!
//! Incremental builds stay cheap: the script (two `git` calls, milliseconds) reruns when `HEAD`,
//! the branch it points to, `packed-refs` or the index changes (a commit, a checkout, `git add`)
//! or a source that goes into the binary does (`src/`, `kernels/src/`, `fmm/src/`, the manifests
//! and the lock file), so `-dirty` follows the edits; the crate is recompiled only when the
//! commit string changes or a source did anyway. Only paths that exist are named: cargo reruns a
//! script on every build when a named path is missing.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let o = Command::new("git").arg("-C").arg(dir).args(args).output().ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=LAMINA_GIT_COMMIT");
    let dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    if let Some(c) = std::env::var("LAMINA_GIT_COMMIT").ok().filter(|c| !c.is_empty()) {
        println!("cargo:rustc-env=LAMINA_GIT_COMMIT={c}");
        return;
    }
    let commit = (|| {
        let top = PathBuf::from(git(&dir, &["rev-parse", "--show-toplevel"])?);
        if top.canonicalize().ok()? != dir.canonicalize().ok()? {
            return None; // another repository around this tree (a vendored copy)
        }
        let head = git(&dir, &["rev-parse", "HEAD"])?;
        // what to watch: HEAD (in a worktree, its own), the branch's ref, packed-refs, the index
        let git_dir = PathBuf::from(git(&dir, &["rev-parse", "--absolute-git-dir"])?);
        let common = git(&dir, &["rev-parse", "--git-common-dir"]).map(|c| {
            let c = PathBuf::from(c);
            if c.is_absolute() {
                c
            } else {
                dir.join(c)
            }
        });
        let mut watch = vec![git_dir.join("HEAD"), git_dir.join("index")];
        for p in ["src", "kernels/src", "fmm/src", "Cargo.toml", "kernels/Cargo.toml", "fmm/Cargo.toml", "Cargo.lock"] {
            watch.push(dir.join(p));
        }
        if let (Some(common), Some(r)) = (common, git(&dir, &["symbolic-ref", "-q", "HEAD"])) {
            watch.push(common.join(&r));
            watch.push(common.join("packed-refs"));
        }
        for p in watch.iter().filter(|p| p.exists()) {
            println!("cargo:rerun-if-changed={}", p.display());
        }
        let dirty = git(&dir, &["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
        Some(if dirty { format!("{head}-dirty") } else { head })
    })();
    println!("cargo:rustc-env=LAMINA_GIT_COMMIT={}", commit.unwrap_or_else(|| "unknown".into()));
}
