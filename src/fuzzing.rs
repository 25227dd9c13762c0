//! Entry points of the fuzz targets (`fuzz/`, cargo-fuzz on nightly) and of their bounded
//! stable runs inside `cargo test` (`tests/it/fuzz_stable.rs`). Each takes arbitrary bytes,
//! must not panic on any, and asserts an invariant of its own: a panic here is a bug found.

use crate::bvh;
use crate::daemon;
use crate::model::Model;
use crate::osc;
use crate::recognizer::{Recognizer, RecognizerConfig};
use rosc::{OscPacket, OscType};
use std::path::Path;
use std::sync::{Arc, OnceLock};

/// Deepest bundle-or-array nesting in a decoded packet (a lone message is depth 0), walked
/// without recursion.
fn depth(p: &OscPacket) -> usize {
    let mut deepest = 0;
    let mut todo: Vec<(&OscPacket, usize)> = vec![(p, 0)];
    let mut arrays: Vec<(&OscType, usize)> = Vec::new();
    while let Some((p, d)) = todo.pop() {
        match p {
            OscPacket::Bundle(b) => {
                deepest = deepest.max(d + 1);
                todo.extend(b.content.iter().map(|c| (c, d + 1)));
            }
            OscPacket::Message(m) => arrays.extend(m.args.iter().map(|a| (a, d))),
        }
    }
    while let Some((a, d)) = arrays.pop() {
        if let OscType::Array(v) = a {
            deepest = deepest.max(d + 1);
            arrays.extend(v.content.iter().map(|x| (x, d + 1)));
        }
    }
    deepest
}

/// The OSC decoder: never panics, says something about every datagram, and whatever it let
/// rosc decode is nested no deeper than [`osc::MAX_NESTING`] (the depth walk and rosc agree).
pub fn osc_decode(data: &[u8]) {
    let out = osc::decode(data);
    // Only a bundle may hold nothing (an empty bundle is valid OSC).
    assert!(
        !out.is_empty() || data.starts_with(b"#bundle\0"),
        "every datagram but an empty bundle yields a result"
    );
    // rosc ran exactly when the depth walk passed: then it is safe to run again and check.
    let rosc_ran = out.iter().any(|r| {
        r.as_ref().map_or_else(
            |e| e.reason() != "malformed" && e.reason() != "too_deep",
            |_| true,
        )
    });
    if rosc_ran {
        let (_, p) = rosc::decoder::decode_udp(data).expect("decoded once already");
        assert!(
            depth(&p) <= osc::MAX_NESTING + 1,
            "rosc decoded nesting of {} levels past the walk",
            depth(&p)
        );
    }
    for r in out.iter().flatten() {
        assert!(r.performer().len() <= osc::MAX_PERFORMER_NAME);
    }
    let _ = osc::decode_labels(data);
}

fn engine() -> &'static Arc<daemon::Engine> {
    static ENGINE: OnceLock<Arc<daemon::Engine>> = OnceLock::new();
    ENGINE.get_or_init(|| {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus/model/valid-one-cluster.json");
        Arc::new(
            (daemon::model_loader(RecognizerConfig::default()))(&path)
                .expect("the corpus's valid model loads"),
        )
    })
}

/// The daemon's datagram path: a valid skeleton, then `data`, through the receiver's decoding
/// and a worker's handling of every message (performer table, feed, spotter), in-process.
pub fn daemon_datagram(data: &[u8]) {
    let e = engine();
    let skeleton = osc::encode_skeleton("fuzz", &e.channels);
    daemon::run_datagrams(e, &[&skeleton, data, data]);
}

/// The BVH reader: never panics; a file read holds `frames × channels` values, and every
/// selection of its channels either works or is an error.
pub fn bvh_read(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let Ok(d) = bvh::read_str(&text, "fuzz.bvh") else {
        return;
    };
    assert_eq!(d.values.len(), d.frames * d.skeleton.channel_count());
    let _ = d.motion(&bvh::Selection::default());
    let _ = d.motion(&bvh::Selection::rotations().with_root_position());
}

/// The model loader: never panics; a model that loads builds a classifier and a recogniser
/// and classifies a window of rest.
pub fn model_load(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let Ok(m) = Model::from_json(&text, Path::new("fuzz.json")) else {
        return;
    };
    let mut r = Recognizer::new(&m, &RecognizerConfig::default())
        .unwrap_or_else(|e| panic!("a validated model builds a recogniser: {e}"));
    let frame = vec![0.0; m.channels.len()];
    for i in 0..64 {
        let _ = r.push_indexed(&frame, i);
    }
    while r.flush().is_some() {}
}
