//! The integration tests, one module per subject, in one test binary: the library is
//! linked once instead of once per file, which is most of a cold `cargo test`'s time.
//! Run one subject with `cargo test --test it MODULE::`. A new subject is a new file here
//! and a `mod` line below; helpers shared between modules live in `common`.

mod common;

mod bench_train;
mod bvh;
mod cargo_features;
mod classify_default_model;
mod classify_real;
mod daemon_e2e;
mod daemon_udp;
mod docs_check;
mod engine;
mod eval;
mod features;
mod fuzz_stable;
mod generate;
mod inspect;
mod joint_weights;
mod performer_cost;
mod plot;
mod recognizer_alloc;
mod recognizer_alloc_model;
mod recognizer_exact;
mod retime;
mod spotting;
mod synth;
mod synth_distinct;
mod train;
mod train_cli;
mod train_model_file;
mod train_pruning;
