//! `motionwarp eval` (placeholder; being written).

/// Arguments of `motionwarp eval`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("eval is not implemented yet")
}
