#![no_main]
//! See `motionwarp::fuzzing::bvh_read`. Seed corpus: `../tests/corpus` (run with
//! `cargo +nightly fuzz run bvh_read fuzz/corpus/bvh_read ../tests/corpus/<kind>`).

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    motionwarp::fuzzing::bvh_read(data);
});
