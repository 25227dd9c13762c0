//! The recogniser over a real trained model (`Classifier` with its lower bounds, envelope
//! tables and band geometry cache) allocates nothing after construction.
//! Only this test's thread is counted (`common::counting_alloc`), so the tests running
//! beside it in the `it` binary cannot enter the count.

use motionwarp::bvh::BvhData;
use motionwarp::model::Model;
use motionwarp::recognizer::{Event, Recognizer, RecognizerConfig, WindowClassifier};
use motionwarp::segment::Segmenter;
use motionwarp::spotter::Spotter;
use motionwarp::stream::Feed;
use motionwarp::synth::{self, StreamConfig, SynthConfig};
use motionwarp::train::{self, TrainConfig};

use crate::common::counting_alloc::{allocs, arm, live_bytes};

/// A spotter as these tests drive it: frames in, then the end of the take.
trait Push {
    fn push(&mut self, frame: &[f32], index: i64) -> Option<Event>;
    /// What is left at the end of the take, one event a call.
    fn flush(&mut self) -> Option<Event>;
}

impl<C: WindowClassifier> Push for Recognizer<C> {
    fn push(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        self.push_indexed(frame, index)
    }
    /// Not flushed: windows are found while the take plays.
    fn flush(&mut self) -> Option<Event> {
        None
    }
}

impl Push for Segmenter {
    fn push(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        self.push_indexed(frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        Segmenter::flush(self)
    }
}

impl Push for Spotter {
    fn push(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        self.push_indexed(frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        Spotter::flush(self)
    }
}

/// A model trained with the defaults on four synthetic clips per class.
fn trained(seed: u64) -> Model {
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
        per_class: 4,
        seed,
        ..SynthConfig::default()
    })
    .into_iter()
    .unzip();
    train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap()
}

/// A synthetic take of `gestures` gestures at the model's rate.
fn take(model: &Model, gestures: usize, seed: u64) -> BvhData {
    synth::stream_data(&StreamConfig {
        gestures,
        seed,
        fps: 1.0 / model.frame_time,
        ..StreamConfig::default()
    })
    .0
}

/// Feeds every frame of `take` to `spot` through a fresh feed of `model`'s channels, then
/// flushes it, counting this thread's allocations meanwhile: (allocations, events).
fn allocations_pushing(model: &Model, take: &BvhData, spot: &mut impl Push) -> (usize, Vec<Event>) {
    let w = take.skeleton.channel_count();
    let mut feed = Feed::new(&model.channels);
    feed.skeleton(&synth::skeleton().channel_names());
    let mut events = Vec::with_capacity(64);
    let before = allocs();
    arm(true);
    for t in 0..take.frames {
        if let Ok(f) = feed.frame(Some(t as i64), &take.values[t * w..(t + 1) * w]) {
            events.extend(spot.push(f.values, f.index));
        }
    }
    while let Some(e) = spot.flush() {
        events.push(e);
    }
    arm(false);
    (allocs() - before, events)
}

#[test]
fn push_with_a_trained_model_allocates_nothing_after_construction() {
    let model = trained(2);
    let take = take(&model, 5, 9);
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
        let (allocated, events) = allocations_pushing(&model, &take, &mut rec);
        assert_eq!(allocated, 0, "{who}: allocations on the push path");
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
    use motionwarp::segment::SegmentConfig;
    let mut model = trained(3);
    model.accept = Some(AcceptRule {
        features: FEATURES.iter().map(|f| f.to_string()).collect(),
        mean: vec![0.0; N_FEATURES],
        scale: vec![1.0; N_FEATURES],
        weights: vec![0.0; N_FEATURES],
        bias: 0.0,
        threshold: 0.5,
        positives: 1,
        negatives: 1,
        rest_scale: 0.5,
        lead_in: 0.5,
        f1: 0.0,
    });
    let take = take(&model, 6, 4);
    let template = Segmenter::new(&model, &SegmentConfig::default()).unwrap();
    let another = template.another();
    let mut accepting = 0;
    for (who, mut seg) in [("template", template), ("another", another)] {
        let (allocated, events) = allocations_pushing(&model, &take, &mut seg);
        assert_eq!(allocated, 0, "{who}: allocations on the push path");
        assert!(
            seg.rounds().0 >= 4 && !events.is_empty(),
            "{who}: {events:?}"
        );
        accepting = seg.rounds().0;
    }
    // A rule that accepts nothing: every segment is tried again without its lead-in and
    // joined to the ones before it, and that allocates nothing either.
    model.accept.as_mut().unwrap().threshold = 1.0;
    let mut rounds = Vec::new();
    for lead_in in [0.0, 0.5] {
        let cfg = SegmentConfig {
            lead_in,
            ..SegmentConfig::default()
        };
        let mut seg = Segmenter::new(&model, &cfg).unwrap();
        let (allocated, events) = allocations_pushing(&model, &take, &mut seg);
        assert_eq!(allocated, 0, "retries: allocations on the push path");
        assert!(events.is_empty(), "{events:?}");
        rounds.push(seg.rounds().0);
    }
    assert!(
        rounds[0] > accepting && rounds[1] > rounds[0],
        "the joins and then the lead-in retries must run: {rounds:?} classifications against {accepting}"
    );
}

/// The embeddable spotter with the default spotting and with windows, on a model trained
/// with the defaults on clips with the root's position (relative positions: windows keep
/// per-frame features and make each window's positions relative in a buffer of their own):
/// no push allocates after construction, for the template nor for another performer.
#[test]
fn spotter_push_allocates_nothing_with_either_spotting() {
    use motionwarp::bvh::Selection;
    use motionwarp::spotter::Spotting;
    let takes = synth::takes(&SynthConfig {
        per_class: 4,
        seed: 6,
        ..SynthConfig::default()
    });
    let sel = Selection::rotations().with_root_position();
    let clips: Vec<_> = takes.iter().map(|t| t.data.motion(&sel).unwrap()).collect();
    let labels: Vec<String> = takes.iter().map(|t| t.label.clone()).collect();
    let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    assert!(model.features.relative_positions);
    // The discriminative layer, which reads the root height's step rate beside the costs.
    let layers = train::Layers {
        rescore: Some(motionwarp::rescore::LearnConfig::unjudged(
            Default::default(),
        )),
        accept: None,
    };
    train::fit_layers(
        &mut model,
        &clips,
        &labels,
        &[],
        &TrainConfig::default(),
        &layers,
    )
    .unwrap();
    assert_eq!(
        model.rescore.as_ref().unwrap().cues.len(),
        2,
        "the step rate"
    );
    let take = take(&model, 6, 4);
    for how in [
        Spotting::default(),
        Spotting::Windows(RecognizerConfig::default()),
    ] {
        let template = Spotter::new(&model, &how).unwrap();
        let another = template.another();
        for (who, mut spot) in [("template", template), ("another", another)] {
            let (allocated, events) = allocations_pushing(&model, &take, &mut spot);
            let name = how.name();
            assert_eq!(allocated, 0, "{name}, {who}: allocations on the push path");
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
