//! `motionwarp inspect` (placeholder; being written).

/// Arguments of `motionwarp inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// BVH files to inspect.
    #[arg(required = true)]
    pub files: Vec<std::path::PathBuf>,
    /// One JSON object per line and file.
    #[arg(long)]
    pub json: bool,
}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("inspect is not implemented yet")
}
