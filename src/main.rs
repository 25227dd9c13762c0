//! The `motionwarp` command line: a thin layer over the library.

mod cmd;
mod plot;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = cmd::Cli::parse();
    match cmd::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("motionwarp: error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
