#![no_main]
//! See `motionwarp::fuzzing::osc_decode`. Seed corpus: `../tests/corpus` (run with
//! `cargo +nightly fuzz run osc_decode fuzz/corpus/osc_decode ../tests/corpus/<kind>`).

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    motionwarp::fuzzing::osc_decode(data);
});
