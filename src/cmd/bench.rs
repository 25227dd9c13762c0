//! `motionwarp bench` (placeholder; being written).

/// Arguments of `motionwarp bench`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("bench is not implemented yet")
}
