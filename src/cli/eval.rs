//! `lamina eval` (in progress).

/// Arguments of `lamina eval`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn main(_a: Args) -> anyhow::Result<()> {
    anyhow::bail!("lamina eval: not implemented yet")
}
