//! `lamina mesh` (in progress).

/// Arguments of `lamina mesh`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn main(_a: Args) -> anyhow::Result<()> {
    anyhow::bail!("lamina mesh: not implemented yet")
}
