//! One file per subcommand; each owns its clap arguments and its `run`.

use clap::{Parser, Subcommand};

mod args;
pub mod bench;
pub mod bench_stream;
pub mod bench_train;
pub mod classify;
mod cpu;
pub mod demo;
pub mod eval;
pub mod eval_stream;
pub mod generate;
pub mod inspect;
mod labels;
pub mod plot;
mod progress;
mod rate;
pub mod replay;
pub mod serve;
pub mod spot_args;
pub mod synth;
mod timeline;
pub mod train;

/// Label human motion in real time with banded VDDTW and generic motion models.
#[derive(Parser, Debug)]
#[command(name = "motionwarp", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

// Parsed once at start-up: the size of the largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print what a BVH file holds: frames, frame time, joints and curve names.
    Inspect(inspect::Args),
    /// Generate labelled synthetic BVH gestures (fixtures, the demo model).
    Synth(synth::Args),
    /// Cluster primitive motions into generic models and write a model file.
    Train(train::Args),
    /// Label BVH clips with a model file.
    Classify(classify::Args),
    /// Measure a model's accuracy on labelled clips (optionally leave-one-group-out).
    Eval(eval::Args),
    /// The daemon: label live OSC motion frames.
    Serve(serve::Args),
    /// Stream BVH files over OSC exactly as a capture bridge would.
    Replay(replay::Args),
    /// Run the daemon on the shipped model against a generated stream and score it.
    Demo(demo::Args),
    /// Benchmarks of the warping kernel, the spotting path and training.
    Bench(bench::Args),
    /// Pictures as SVG: how one motion warps onto another.
    Plot(plot::Args),
    /// Write new BVH takes drawn from a model's generic models.
    Generate(generate::Args),
}

/// Records which flags the command line gave that a defaulted field cannot tell apart from
/// its default: `eval`'s `--knn` settings, refused without `--knn`.
pub fn note_given(cli: &mut Cli, matches: &clap::ArgMatches) {
    if let (Command::Eval(a), Some(m)) = (&mut cli.command, matches.subcommand_matches("eval")) {
        a.given_knn_only = eval::KNN_ONLY
            .iter()
            .filter(|(id, _)| m.value_source(id) == Some(clap::parser::ValueSource::CommandLine))
            .map(|&(_, flag)| flag)
            .collect();
    }
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Train(a) => train::run(a),
        Command::Classify(a) => classify::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Generate(a) => generate::run(a),
    }
}
