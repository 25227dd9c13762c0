//! The engine's tests (`engine/src/`: measures, motions, warping and its kernels). They live
//! here, not beside the code, so that `cargo test` compiles the engine, the costliest crate to
//! optimise, once (docs/performance.md#building-a-cold-cargo-test).

mod band;
mod bounds;
mod candidate;
mod kernel;
mod measure;
mod motion;
mod pairwise;
mod resample;
mod transpose;
mod warp;
