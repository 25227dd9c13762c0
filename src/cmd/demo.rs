//! `motionwarp demo` (placeholder; being written).

/// Arguments of `motionwarp demo`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("demo is not implemented yet")
}
