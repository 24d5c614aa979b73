//! `lamina bench` (in progress).

/// Arguments of `lamina bench`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn main(_a: Args) -> anyhow::Result<()> {
    anyhow::bail!("lamina bench: not implemented yet")
}
