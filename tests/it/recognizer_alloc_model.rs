//! The recogniser over a real trained model (`Classifier` with its lower bounds, envelope
//! tables and band geometry cache) allocates nothing after construction.
//! Only this test's thread is counted (`common::counting_alloc`), so the tests running
//! beside it in the `it` binary cannot enter the count.

use motionwarp::recognizer::{Recognizer, RecognizerConfig};
use motionwarp::stream::Feed;
use motionwarp::synth::{self, StreamConfig, SynthConfig};
use motionwarp::train::{self, TrainConfig};

use crate::common::counting_alloc::{allocs, arm, live_bytes};

#[test]
fn push_with_a_trained_model_allocates_nothing_after_construction() {
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
        per_class: 4,
        seed: 2,
        ..SynthConfig::default()
    })
    .into_iter()
    .unzip();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    let (take, _) = synth::stream_data(&StreamConfig {
        gestures: 5,
        seed: 9,
        fps: 1.0 / model.frame_time,
        ..StreamConfig::default()
    });
    let w = take.skeleton.channel_count();
    let template = Recognizer::new(&model, &RecognizerConfig::default()).unwrap();
    // The template warmed up; another performer's recogniser is sized from it and has
    // classified nothing, yet must not allocate either.
    let another = template.another();
    assert!(template.classifier().windows() > 0);
    assert_eq!(
        another.classifier().windows(),
        0,
        "joining classified windows"
    );
    for (who, mut rec) in [("template", template), ("another", another)] {
        let mut feed = Feed::new(&model.channels);
        feed.skeleton(&synth::skeleton().channel_names());
        let mut events = Vec::with_capacity(64);
        let before = allocs();
        arm(true);
        for t in 0..take.frames {
            if let Ok(f) = feed.frame(Some(t as i64), &take.values[t * w..(t + 1) * w]) {
                if let Some(e) = rec.push_indexed(f.values, f.index) {
                    events.push(e);
                }
            }
        }
        arm(false);
        assert_eq!(allocs() - before, 0, "{who}: allocations on the push path");
        // The loop did real work: rounds ran and gestures were spotted.
        assert!(rec.rounds() > 10 && !events.is_empty(), "{who}: {events:?}");
    }
}

/// The segmenter (serve's default spotter) with a trained model and a learned rule
/// (permissive, so its evidence is taken for every candidate): its push allocates nothing
/// after construction, neither for the template nor for a performer made from it.
#[test]
fn segmenter_push_allocates_nothing_after_construction() {
    use motionwarp::accept::{AcceptRule, FEATURES, N_FEATURES};
    use motionwarp::segment::{SegmentConfig, Segmenter};
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
        per_class: 4,
        seed: 3,
        ..SynthConfig::default()
    })
    .into_iter()
    .unzip();
    let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    model.accept = Some(AcceptRule {
        features: FEATURES.iter().map(|f| f.to_string()).collect(),
        mean: vec![0.0; N_FEATURES],
        scale: vec![1.0; N_FEATURES],
        weights: vec![0.0; N_FEATURES],
        bias: 0.0,
        threshold: 0.5,
        positives: 1,
        negatives: 1,
    });
    let (take, _) = synth::stream_data(&StreamConfig {
        gestures: 6,
        seed: 4,
        fps: 1.0 / model.frame_time,
        ..StreamConfig::default()
    });
    let w = take.skeleton.channel_count();
    let template = Segmenter::new(&model, &SegmentConfig::default()).unwrap();
    let another = template.another();
    for (who, mut seg) in [("template", template), ("another", another)] {
        let mut feed = Feed::new(&model.channels);
        feed.skeleton(&synth::skeleton().channel_names());
        let mut events = Vec::with_capacity(64);
        let before = allocs();
        arm(true);
        for t in 0..take.frames {
            if let Ok(f) = feed.frame(Some(t as i64), &take.values[t * w..(t + 1) * w]) {
                if let Some(e) = seg.push_indexed(f.values, f.index) {
                    events.push(e);
                }
            }
        }
        if let Some(e) = seg.flush() {
            events.push(e);
        }
        arm(false);
        assert_eq!(allocs() - before, 0, "{who}: allocations on the push path");
        assert!(
            seg.rounds().0 >= 4 && !events.is_empty(),
            "{who}: {events:?}"
        );
    }
}

/// The embeddable spotter with the default spotting and with windows, on a model trained
/// with the defaults on clips with the root's position (relative positions: windows keep
/// per-frame features and make each window's positions relative in a buffer of their own):
/// no push allocates after construction, for the template nor for another performer.
#[test]
fn spotter_push_allocates_nothing_with_either_spotting() {
    use motionwarp::bvh::Selection;
    use motionwarp::recognizer::RecognizerConfig;
    use motionwarp::spotter::{Spotter, Spotting};
    let takes = synth::takes(&SynthConfig {
        per_class: 4,
        seed: 6,
        ..SynthConfig::default()
    });
    let sel = Selection::rotations().with_root_position();
    let clips: Vec<_> = takes.iter().map(|t| t.data.motion(&sel).unwrap()).collect();
    let labels: Vec<String> = takes.iter().map(|t| t.label.clone()).collect();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    assert!(model.features.relative_positions);
    let (take, _) = synth::stream_data(&StreamConfig {
        gestures: 6,
        seed: 4,
        fps: 1.0 / model.frame_time,
        ..StreamConfig::default()
    });
    let w = take.skeleton.channel_count();
    for how in [
        Spotting::default(),
        Spotting::Windows(RecognizerConfig::default()),
    ] {
        let template = Spotter::new(&model, &how).unwrap();
        let another = template.another();
        for (who, mut spot) in [("template", template), ("another", another)] {
            let mut feed = Feed::new(&model.channels);
            feed.skeleton(&synth::skeleton().channel_names());
            let mut events = Vec::with_capacity(64);
            let before = allocs();
            arm(true);
            for t in 0..take.frames {
                if let Ok(f) = feed.frame(Some(t as i64), &take.values[t * w..(t + 1) * w]) {
                    events.extend(spot.push_indexed(f.values, f.index));
                }
            }
            while let Some(e) = spot.flush() {
                events.push(e);
            }
            arm(false);
            let name = how.name();
            assert_eq!(
                allocs() - before,
                0,
                "{name}, {who}: allocations on the push path"
            );
            assert!(
                spot.rounds().0 >= 4 && !events.is_empty(),
                "{name}, {who}: {events:?}"
            );
        }
    }
}

/// Performers a thread runs share its candidate buffers (`Classifier::share_lent`): made on
/// the worker, a second performer reserves a small part of what the first (which sized the
/// thread's buffers) did; their pushes, interleaved, allocate nothing; and each decides as a
/// segmenter with buffers of its own does.
#[test]
fn performers_of_one_thread_share_its_buffers_and_decide_as_alone() {
    use motionwarp::segment::{SegmentConfig, Segmenter};
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
        per_class: 4,
        seed: 3,
        ..SynthConfig::default()
    })
    .into_iter()
    .unzip();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    let stream = |seed| {
        let (take, _) = synth::stream_data(&StreamConfig {
            gestures: 6,
            seed,
            fps: 1.0 / model.frame_time,
            ..StreamConfig::default()
        });
        let w = take.skeleton.channel_count();
        let mut feed = Feed::new(&model.channels);
        feed.skeleton(&synth::skeleton().channel_names());
        (0..take.frames)
            .filter_map(|t| {
                let f = feed
                    .frame(Some(t as i64), &take.values[t * w..(t + 1) * w])
                    .ok()?;
                Some((f.values.to_vec(), f.index))
            })
            .collect::<Vec<_>>()
    };
    let streams = [stream(4), stream(9)];
    let events = |seg: &mut Segmenter, frames: &[(Vec<f32>, i64)]| {
        let mut out: Vec<_> = frames
            .iter()
            .filter_map(|(f, i)| seg.push_indexed(f, *i))
            .collect();
        out.extend(seg.flush());
        out.into_iter()
            .map(|e| (e.label, e.start_frame, e.end_frame, e.score))
            .collect::<Vec<_>>()
    };
    let template = Segmenter::new(&model, &SegmentConfig::default()).unwrap();
    // Alone: each stream on a segmenter of its own buffers.
    let alone: Vec<_> = streams
        .iter()
        .map(|s| {
            events(
                &mut Segmenter::new(&model, &SegmentConfig::default()).unwrap(),
                s,
            )
        })
        .collect();
    let (bytes, shared) = std::thread::scope(|scope| {
        scope
            .spawn(|| {
                let made = |bytes: &mut Vec<isize>| {
                    let before = live_bytes();
                    arm(true);
                    let s = template.another();
                    arm(false);
                    bytes.push(live_bytes() - before);
                    s
                };
                let mut bytes = Vec::new();
                let mut a = made(&mut bytes);
                let mut b = made(&mut bytes);
                let mut got = [Vec::with_capacity(64), Vec::with_capacity(64)];
                let before = allocs();
                arm(true);
                let n = streams[0].len().max(streams[1].len());
                for t in 0..n {
                    for (k, seg) in [&mut a, &mut b].into_iter().enumerate() {
                        if let Some((f, i)) = streams[k].get(t) {
                            got[k].extend(seg.push_indexed(f, *i));
                        }
                    }
                }
                got[0].extend(a.flush());
                got[1].extend(b.flush());
                arm(false);
                assert_eq!(allocs() - before, 0, "allocations on the push path");
                let shared: Vec<Vec<_>> = got
                    .into_iter()
                    .map(|g| {
                        g.into_iter()
                            .map(|e| (e.label, e.start_frame, e.end_frame, e.score))
                            .collect()
                    })
                    .collect();
                (bytes, shared)
            })
            .join()
            .unwrap()
    });
    println!("bytes reserved by the first and the second performer: {bytes:?}");
    assert!(
        bytes[1] * 2 < bytes[0],
        "the second performer keeps buffers of its own: {bytes:?}"
    );
    assert!(!alone[0].is_empty() && !alone[1].is_empty(), "{alone:?}");
    assert_eq!(
        shared, alone,
        "sharing a thread's buffers changed a decision"
    );
}
