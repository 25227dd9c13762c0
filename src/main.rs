//! The `motionwarp` command line: a thin layer over the library.

mod cmd;
mod plot;

use clap::{CommandFactory, FromArgMatches};

fn main() -> std::process::ExitCode {
    let matches = cmd::Cli::command().get_matches();
    let mut cli = cmd::Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    cmd::note_given(&mut cli, &matches);
    match cmd::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("motionwarp: error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
