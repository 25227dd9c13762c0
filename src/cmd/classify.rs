//! `motionwarp classify` (placeholder; being written).

/// Arguments of `motionwarp classify`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("classify is not implemented yet")
}
