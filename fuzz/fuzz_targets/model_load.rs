#![no_main]
//! See `motionwarp::fuzzing::model_load`. Seed corpus: `../tests/corpus` (run with
//! `cargo +nightly fuzz run model_load fuzz/corpus/model_load ../tests/corpus/<kind>`).

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    motionwarp::fuzzing::model_load(data);
});
