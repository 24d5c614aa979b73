//! `lamina run` (in progress).

/// Arguments of `lamina run`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn main(_a: Args) -> anyhow::Result<()> {
    anyhow::bail!("lamina run: not implemented yet")
}
