//! `motionwarp train` (placeholder; being written).

/// Arguments of `motionwarp train`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("train is not implemented yet")
}
