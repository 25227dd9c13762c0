//! `motionwarp serve` (placeholder; being written).

/// Arguments of `motionwarp serve`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("serve is not implemented yet")
}
