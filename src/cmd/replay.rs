//! `motionwarp replay` (placeholder; being written).

/// Arguments of `motionwarp replay`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("replay is not implemented yet")
}
