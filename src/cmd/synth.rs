//! `motionwarp synth` (placeholder; being written).

/// Arguments of `motionwarp synth`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("synth is not implemented yet")
}
