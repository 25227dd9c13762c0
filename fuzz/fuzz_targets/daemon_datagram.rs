#![no_main]
//! See `motionwarp::fuzzing::daemon_datagram`. Seed corpus: `../tests/corpus` (run with
//! `cargo +nightly fuzz run daemon_datagram fuzz/corpus/daemon_datagram ../tests/corpus/<kind>`).

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    motionwarp::fuzzing::daemon_datagram(data);
});
