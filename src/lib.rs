//! motionwarp: real-time labelling of human motion with banded VDDTW and the
//! probabilistic generic models of Kulbacki, Segen and Bak, "Unsupervised Learning
//! Motion Models Using Dynamic Time Warping".
//!
//! Data flows one way: frames → [`motion::Motion`] → [`warp`] → models → labels.
//! Everything in this crate except the modules marked *I/O* is pure and synchronous
//! (no files, sockets, threads or async), so the same engine serves the daemon, the
//! offline tools and a game that embeds the library.
//!
//! Cargo features, both on by default: `daemon` (`motionwarp::daemon`: tokio,
//! crossbeam-channel, tracing) and `cli` (the `motionwarp` binary: clap, indicatif,
//! plotters, the log subscriber; it turns on `daemon` and the `clap::ValueEnum` derives of
//! the option types). A game links the library with `default-features = false`:
//! [`spotter::Spotter`], [`classify`], [`model`], [`train`], [`bvh`] and the rest need
//! neither.
#![warn(missing_docs)]

// The engine: motions and warping (the `motionwarp-engine` package in `engine/`).
pub use motionwarp_engine::{measure, motion, warp, with_measure};

// Motions in and out.
pub mod bvh;
pub mod synth;

// Learning and labelling.
pub mod accept;
pub mod cadence;
pub mod classify;
pub mod cluster;
pub mod compose;
pub mod eval;
pub mod features;
pub mod generate;
pub mod model;
mod quat;
pub mod rescore;
mod scratch;
pub mod train;

// Live input.
#[cfg(feature = "daemon")]
pub mod daemon;
pub mod osc;
pub mod recognizer;
pub mod retime;
pub mod score;
pub mod segment;
pub mod spotter;
pub mod stream;
pub mod units;

// The fuzz targets' entry points (fuzz/, and their bounded runs in `cargo test`).
#[cfg(feature = "daemon")]
#[doc(hidden)]
pub mod fuzzing;
