//! The motionwarp engine: motions ([`motion`]), the DTW-family measures ([`measure`]) and
//! whole-motion banded warping with its SIMD kernels ([`warp`]).
//!
//! The `motionwarp` crate re-exports these three modules under the same names
//! (`motionwarp::warp`, …); use them from there. The engine is its own package so that the
//! kernels, which the tests want optimised, are compiled apart from the rest of the program
//! (docs/performance.md, "Building: a cold `cargo test`"). It is pure and synchronous: no
//! I/O, no threads but [`warp::pairwise`]'s pool, no allocation once a [`warp::Warper`] and
//! its output buffers have warmed up.
#![warn(missing_docs)]

pub mod measure;
pub mod motion;
pub mod warp;
