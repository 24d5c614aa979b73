//! `lamina scene keys`: the scene key reference (every key, its default and meaning), from
//! [`lamina::scene::KEYS`], as text or as the Markdown of `docs/scene-keys.md`.

use std::path::PathBuf;

/// Arguments of `lamina scene`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

/// What `lamina scene` shows.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Every scene key with its default and meaning.
    Keys {
        /// As the Markdown table of docs/scene-keys.md.
        #[arg(long)]
        markdown: bool,
        /// Write to this file instead of stdout.
        #[arg(short = 'o', long)]
        out: Option<PathBuf>,
    },
}

/// Run `lamina scene`.
pub fn main(a: Args) -> anyhow::Result<()> {
    match a.what {
        What::Keys { markdown, out } => {
            let text = if markdown { lamina::scene::keys_markdown() } else { lamina::scene::keys_text() };
            match out {
                Some(p) => {
                    use anyhow::Context;
                    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?
                }
                None => print!("{text}"),
            }
            Ok(())
        }
    }
}
