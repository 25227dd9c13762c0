//! Entry points of the fuzz targets (`fuzz/`, cargo-fuzz on nightly) and of their bounded
//! stable runs inside `cargo test` (`tests/it/fuzz_stable.rs`). Each takes arbitrary bytes,
//! must not panic on any, and asserts an invariant of its own: a panic here is a bug found.
//! The spotting ones go through the default spotting, whole movements cut at rests
//! ([`Spotting::default`], what `serve`, the C ABI and a game's [`Spotter`] run unless told).

use crate::bvh;
use crate::daemon;
use crate::model::Model;
use crate::osc;
use crate::recognizer::RecognizerConfig;
use crate::spotter::{Spotter, Spotting};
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

/// The daemon's engine as `serve` loads it by default: the shipped model (the corpus model's
/// channels; its prototypes are long enough to tell motion from rest, and it carries a
/// learned acceptance rule), spotted by segments.
fn engine() -> &'static Arc<daemon::Engine> {
    static ENGINE: OnceLock<Arc<daemon::Engine>> = OnceLock::new();
    ENGINE.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.json");
        Arc::new(
            (daemon::spotting_loader(Spotting::default()))(&path).expect("the shipped model loads"),
        )
    })
}

/// The daemon's datagram path: a valid skeleton, then `data`, through the receiver's decoding
/// and a worker's handling of every message (performer table, feed, rate change, the default
/// spotter), in-process; what is pending is decided at the end.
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

/// The model loader: never panics; a model that loads builds the default spotter (segments)
/// unless its prototypes are too short to tell motion from rest (the daemon refuses such a
/// model with that message; sliding windows must then build), and the spotter decides a
/// movement between two rests.
pub fn model_load(data: &[u8]) {
    let _ = model_load_spotted(data);
}

/// [`model_load`], saying how the model was spotted (`"segments"` or `"windows"`) and how
/// many classifications ran, when it loads.
pub fn model_load_spotted(data: &[u8]) -> Option<(&'static str, u64)> {
    let text = String::from_utf8_lossy(data);
    let m = Model::from_json(&text, Path::new("fuzz.json")).ok()?;
    let (how, mut s) = match Spotter::new(&m, &Spotting::default()) {
        Ok(s) => ("segments", s),
        Err(e) => {
            assert!(
                e.contains("too short to tell motion from rest"),
                "a validated model builds the default spotter: {e}"
            );
            let w = Spotter::new(&m, &Spotting::Windows(RecognizerConfig::default()))
                .unwrap_or_else(|e| panic!("a validated model builds a recogniser: {e}"));
            ("windows", w)
        }
    };
    // Rest, a movement of every channel, rest again: the movement is cut and classified.
    let rest = vec![0.0; m.channels.len()];
    let mut frame = rest.clone();
    let mut i = 0;
    let mut push = |s: &mut Spotter, f: &[f32]| {
        let _ = s.push_indexed(f, i);
        i += 1;
    };
    for _ in 0..32 {
        push(&mut s, &rest);
    }
    for t in 0..32 {
        frame.iter_mut().for_each(|x| *x = 2.0 * t as f32);
        push(&mut s, &frame);
    }
    for _ in 0..32 {
        push(&mut s, &frame);
    }
    while s.flush().is_some() {}
    Some((how, s.rounds().0))
}
