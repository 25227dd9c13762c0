//! The recogniser's bounded search (`classify_window_above`: skip what cannot beat the
//! round's best or pass a gate) spots exactly what a recogniser classifying every window
//! in full does: same events, spans, clusters and score bits.

use motionwarp::classify::{Cells, Classifier};
use motionwarp::model::Model;
use motionwarp::recognizer::{Event, Recognizer, RecognizerConfig, WindowClassifier};
use motionwarp::stream::Feed;
use motionwarp::synth::{self, StreamConfig, SynthConfig};
use motionwarp::train::{self, TrainConfig};
use std::task::Poll;

/// Every window through `Classifier::decide`, no floor, pruning as configured.
struct Plain {
    clf: Classifier,
    frames: Vec<usize>,
}

impl WindowClassifier for Plain {
    fn channels(&self) -> usize {
        self.clf.channels().len()
    }
    fn clusters(&self) -> usize {
        self.frames.len()
    }
    fn label(&self, c: usize) -> &str {
        &self.clf.labels()[c]
    }
    fn prototype_frames(&self, c: usize) -> usize {
        self.frames[c]
    }
    fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)> {
        let v = self.clf.decide(raw, frames);
        (!v.rejected).then_some((v.cluster, v.score))
    }
}

fn model() -> Model {
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
        per_class: 4,
        seed: 11,
        ..SynthConfig::default()
    })
    .into_iter()
    .unzip();
    train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).expect("training")
}

fn run<C: WindowClassifier>(mut rec: Recognizer<C>, model: &Model, seed: u64) -> Vec<Event> {
    run_on(&mut rec, model, seed)
}

fn run_on<C: WindowClassifier>(rec: &mut Recognizer<C>, model: &Model, seed: u64) -> Vec<Event> {
    let (take, _) = synth::stream_data(&StreamConfig {
        gestures: 6,
        seed,
        fps: 1.0 / model.frame_time,
        ..StreamConfig::default()
    });
    let mut feed = Feed::new(&model.channels);
    feed.skeleton(&synth::skeleton().channel_names());
    let w = take.skeleton.channel_count();
    let mut ev = Vec::new();
    for t in 0..take.frames {
        if let Ok(f) = feed.frame(Some(t as i64), &take.values[t * w..(t + 1) * w]) {
            ev.extend(rec.push_indexed(f.values, f.index));
        }
    }
    while let Some(e) = rec.flush() {
        ev.push(e);
    }
    ev
}

fn key(ev: &[Event]) -> Vec<(String, usize, i64, i64, u32, i64)> {
    ev.iter()
        .map(|e| {
            (
                e.label.to_string(),
                e.cluster,
                e.start_frame,
                e.end_frame,
                e.score.to_bits(),
                e.emitted_frame,
            )
        })
        .collect()
}

#[test]
fn bounded_search_spots_exactly_what_full_classification_does() {
    let model = model();
    let frames: Vec<usize> = model.clusters.iter().map(|g| g.frames).collect();
    for (seed, spread) in [(5, true), (6, false)] {
        let cfg = RecognizerConfig {
            spread,
            ..RecognizerConfig::default()
        };
        let fast = run(Recognizer::new(&model, &cfg).unwrap(), &model, seed);
        for pruning in [true, false] {
            let mut clf = Classifier::new(&model);
            clf.set_pruning(pruning);
            let plain = Plain {
                clf,
                frames: frames.clone(),
            };
            let full = run(
                Recognizer::with_classifier(plain, model.frame_time, &cfg),
                &model,
                seed,
            );
            assert_eq!(key(&fast), key(&full), "seed {seed}, pruning {pruning}");
        }
        // The comparison must be able to fail: the take holds gestures that are spotted.
        assert!(fast.len() >= 3, "seed {seed}: {fast:?}");
    }
}

/// The model's classifier, counting the pushes a window's search was left unfinished.
struct Counted {
    inner: motionwarp::recognizer::ModelClassifier,
    unfinished: usize,
}

impl WindowClassifier for Counted {
    fn channels(&self) -> usize {
        self.inner.channels()
    }
    fn clusters(&self) -> usize {
        self.inner.clusters()
    }
    fn label(&self, c: usize) -> &str {
        self.inner.label(c)
    }
    fn prototype_frames(&self, c: usize) -> usize {
        self.inner.prototype_frames(c)
    }
    fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)> {
        self.inner.classify_window(raw, frames)
    }
    fn frame_width(&self) -> usize {
        self.inner.frame_width()
    }
    fn map_frame(&mut self, raw: &[f32], out: &mut [f32]) {
        self.inner.map_frame(raw, out)
    }
    fn begin_window(&mut self, w: &[f32], frames: usize, floor: f32) -> Poll<Option<(usize, f32)>> {
        self.inner.begin_window(w, frames, floor)
    }
    fn resume_window(&mut self, budget: &mut Cells) -> Poll<Option<(usize, f32)>> {
        let p = self.inner.resume_window(budget);
        self.unfinished += p.is_pending() as usize;
        p
    }
}

/// A per-push budget spreads each window's search over several pushes and finds the same
/// events (label, cluster, span, score bits), later; a budget too small for the rounds
/// drops rounds instead of falling ever further behind.
#[test]
fn a_budget_delays_the_same_events() {
    let model = model();
    let seed = 5;
    // The reference runs every round whole at its own frame.
    let on_time = RecognizerConfig {
        spread: false,
        ..RecognizerConfig::default()
    };
    let free = run(Recognizer::new(&model, &on_time).unwrap(), &model, seed);
    assert!(free.len() >= 3, "{free:?}");
    let what = |ev: &[Event]| -> Vec<_> {
        key(ev)
            .into_iter()
            .map(|k| (k.0, k.1, k.2, k.3, k.4))
            .collect()
    };
    for (budget, exact) in [(2_500_000, true), (20_000, false)] {
        let cfg = RecognizerConfig {
            budget: Some(budget),
            ..RecognizerConfig::default()
        };
        let counted = Counted {
            inner: motionwarp::recognizer::ModelClassifier::new(&model).unwrap(),
            unfinished: 0,
        };
        let mut rec = Recognizer::with_classifier(counted, model.frame_time, &cfg);
        let ev = run_on(&mut rec, &model, seed);
        let (unfinished, dropped) = (rec.classifier().unfinished, rec.dropped_rounds());
        assert!(
            unfinished > 10,
            "budget {budget}: searches were not split ({unfinished})"
        );
        if exact {
            assert_eq!(dropped, 0, "budget {budget}");
            assert_eq!(what(&ev), what(&free), "budget {budget}");
            for (b, f) in ev.iter().zip(&free) {
                assert!(b.emitted_frame >= f.emitted_frame, "{b:?} before {f:?}");
            }
        } else {
            assert!(dropped > 0, "budget {budget}: nothing dropped");
        }
    }
}

/// A recogniser made by `another` (sharing the model's data with a template that has
/// already spotted a take) spots exactly what a fresh one does.
#[test]
fn another_performer_spots_like_a_fresh_recogniser() {
    let model = model();
    let cfg = RecognizerConfig::default();
    let mut template = Recognizer::new(&model, &cfg).unwrap();
    let first = run_on(&mut template, &model, 5);
    assert!(first.len() >= 3, "{first:?}");
    let fresh = run(Recognizer::new(&model, &cfg).unwrap(), &model, 6);
    let shared = run(template.another(), &model, 6);
    assert!(fresh.len() >= 3, "{fresh:?}");
    assert_eq!(key(&shared), key(&fresh));
}

/// A model trained with the defaults on clips with root positions has positions relative to
/// a block's first frame, which no per-frame map gives. The recogniser still maps each frame
/// once and makes each window's positions relative to its first frame: the window's features
/// equal the model's map of the raw window bit for bit, and the events equal those of
/// mapping every window whole.
#[test]
fn windows_of_relative_positions_are_mapped_per_frame_and_exactly() {
    use motionwarp::bvh::Selection;
    use motionwarp::recognizer::ModelClassifier;
    // The clips with the root's position, as `train --root-position auto` reads files.
    let takes = synth::takes(&SynthConfig {
        per_class: 4,
        seed: 11,
        ..SynthConfig::default()
    });
    let sel = Selection::rotations().with_root_position();
    let clips: Vec<_> = takes.iter().map(|t| t.data.motion(&sel).unwrap()).collect();
    let labels: Vec<String> = takes.iter().map(|t| t.label.clone()).collect();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    let map = Classifier::new(&model).feature_map().clone();
    assert!(
        model.features.relative_positions && !map.is_frame_local(),
        "the default model must have relative positions"
    );
    let positions = map
        .names()
        .iter()
        .filter(|n| n.ends_with("position"))
        .count();
    assert!(positions >= 3, "{:?}", map.names());

    let mut clf = ModelClassifier::new(&model).unwrap();
    assert!(clf.maps_frames(), "windows fall back to mapping whole");
    let (take, _) = synth::stream_data(&StreamConfig {
        gestures: 3,
        seed: 8,
        fps: 1.0 / model.frame_time,
        ..StreamConfig::default()
    });
    let mut feed = Feed::new(&model.channels);
    feed.skeleton(&synth::skeleton().channel_names());
    let w = take.skeleton.channel_count();
    let curves = map.names().len();
    let (mut raw, mut kept) = (Vec::new(), Vec::new());
    let mut one = vec![0.0; curves];
    for t in 0..take.frames {
        let f = feed.frame(Some(t as i64), &take.values[t * w..(t + 1) * w]);
        let f = f.expect("a frame of the declared width");
        raw.extend_from_slice(f.values);
        clf.map_frame(f.values, &mut one);
        kept.extend_from_slice(&one);
    }
    let ch = model.channels.len();
    let frames = raw.len() / ch;
    let mut whole = Vec::new();
    let mut checked = 0;
    for len in [20, 37, 64] {
        for start in (0..frames.saturating_sub(len)).step_by(29) {
            map.apply_frames(&raw[start * ch..(start + len) * ch], len, &mut whole);
            let got = clf.window_features(&kept[start * curves..(start + len) * curves], len);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(got), bits(&whole), "window {start}+{len}");
            checked += 1;
        }
    }
    assert!(checked > 20, "{checked} windows");
    // The root travelled in this take: the windows' positions were really shifted.
    let first_x = |start: usize| {
        kept[start * curves
            + map
                .names()
                .iter()
                .position(|n| n.ends_with("position"))
                .unwrap()]
    };
    assert!(
        (0..frames).any(|t| first_x(t) != first_x(0)),
        "the root never moved"
    );

    let cfg = RecognizerConfig::default();
    for seed in [5, 6] {
        let per_frame = run(
            Recognizer::with_classifier(
                ModelClassifier::new(&model).unwrap(),
                model.frame_time,
                &cfg,
            ),
            &model,
            seed,
        );
        let reference = run(
            Recognizer::with_classifier(
                ModelClassifier::whole_windows(&model).unwrap(),
                model.frame_time,
                &cfg,
            ),
            &model,
            seed,
        );
        assert!(per_frame.len() >= 3, "seed {seed}: {per_frame:?}");
        assert_eq!(key(&per_frame), key(&reference), "seed {seed}");
    }
}
