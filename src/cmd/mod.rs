//! One file per subcommand; each owns its clap arguments and its `run`.

use clap::{Parser, Subcommand};

pub mod inspect;

/// Label human motion in real time with banded VDDTW and generic motion models.
#[derive(Parser, Debug)]
#[command(name = "motionwarp", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print what a BVH file holds: frames, frame time, joints and curve names.
    Inspect(inspect::Args),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Inspect(a) => inspect::run(a),
    }
}
