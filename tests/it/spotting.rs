//! Spotting on composed streams with the learned acceptance rule: it rejects rests, idle
//! drifts and pieces of gestures that the model's gates let through, and keeps the whole
//! gestures; the model file keeps the rule.

use motionwarp::accept::{self, LearnConfig};
use motionwarp::bvh::Selection;
use motionwarp::compose::{self, Clip, ComposeConfig};
use motionwarp::model::Model;
use motionwarp::score::{score_stream, Spotted, StreamScore, Truth};
use motionwarp::segment::{Collected, SegmentConfig, Segmenter, Tried};
use motionwarp::synth::{self, SynthConfig};
use motionwarp::train::{self, TrainConfig};

/// A model of the synthetic gestures with its learned rule, performers as the groups.
fn trained() -> Model {
    let takes = synth::takes(&SynthConfig {
        per_class: 6,
        performers: 3,
        seed: 11,
        ..SynthConfig::default()
    });
    let clips: Vec<_> = takes
        .iter()
        .map(|t| t.data.motion(&Selection::default()).unwrap())
        .collect();
    let labels: Vec<String> = takes.iter().map(|t| t.label.clone()).collect();
    let groups: Vec<String> = takes.iter().map(|t| t.performer.clone()).collect();
    let cfg = TrainConfig::default();
    let mut model = train::fit(&clips, Some(&labels), &cfg, &|_, _| {}).unwrap();
    model.accept = accept::learn(&clips, &labels, &groups, &cfg, &LearnConfig::default()).unwrap();
    assert!(
        model.accept.is_some(),
        "synthetic streams give both kinds of candidates"
    );
    model
}

/// Unseen takes, each followed by a piece of another take (its first 40 %), with short
/// rests; then an idle performer. Pieces carry a label no model has, so any event on one
/// is a false positive.
fn stream(model: &Model) -> (Vec<f32>, Vec<Truth>) {
    let takes = synth::takes(&SynthConfig {
        per_class: 2,
        performers: 2,
        seed: 99,
        ..SynthConfig::default()
    });
    let raw = in_model_order(model, &takes);
    let m = model.channels.len();
    let pieces: Vec<Vec<f32>> = raw
        .iter()
        .map(|v| v[..(v.len() / m * 2 / 5).max(1) * m].to_vec())
        .collect();
    let mut clips = Vec::new();
    for (i, (v, t)) in raw.iter().zip(&takes).enumerate() {
        clips.push(Clip {
            values: v,
            label: &t.label,
        });
        clips.push(Clip {
            values: &pieces[(i + 3) % pieces.len()],
            label: "piece",
        });
    }
    let angles = compose::channel_kinds(&model.channels);
    let fps = 1.0 / model.frame_time;
    let mut s = compose::compose(
        &clips,
        &angles,
        fps,
        &ComposeConfig {
            gap: 1.0,
            ..ComposeConfig::default()
        },
    );
    let poses: Vec<&[f32]> = raw.iter().map(|v| &v[..m]).collect();
    s.values
        .extend(compose::idle(&poses, &angles, fps, 60.0, 1.5, 0.3, 5));
    (s.values, s.truth)
}

/// Each take's frames in `model`'s channel order, as a stream sends them.
fn in_model_order(model: &Model, takes: &[synth::Take]) -> Vec<Vec<f32>> {
    let names = takes[0].data.skeleton.channel_names();
    let index: Vec<usize> = model
        .channels
        .iter()
        .map(|c| names.iter().position(|n| n == c).unwrap())
        .collect();
    let w = names.len();
    takes
        .iter()
        .map(|t| {
            t.data
                .values
                .chunks_exact(w)
                .flat_map(|f| index.iter().map(move |&i| f[i]))
                .collect()
        })
        .collect()
}

fn spot(model: &Model, learned: bool, values: &[f32], truth: &[Truth]) -> StreamScore {
    let cfg = SegmentConfig {
        learned,
        ..SegmentConfig::default()
    };
    let mut s = Segmenter::new(model, &cfg).unwrap();
    let mut events = Vec::new();
    for (i, f) in values.chunks_exact(model.channels.len()).enumerate() {
        events.extend(s.push_indexed(f, i as i64));
    }
    while let Some(e) = s.flush() {
        events.push(e);
    }
    let spotted: Vec<Spotted> = events.iter().map(Spotted::from).collect();
    let gestures: Vec<Truth> = truth
        .iter()
        .filter(|t| t.label != "piece")
        .cloned()
        .collect();
    let mut score = score_stream(&spotted, truth, 15);
    // Recall over the gestures alone: a piece is nothing to find.
    score.truths = gestures.len();
    score
}

#[test]
fn the_learned_rule_adds_no_false_event_and_keeps_whole_gestures() {
    let model = trained();
    let (values, truth) = stream(&model);
    let with = spot(&model, true, &values, &truth);
    let without = spot(&model, false, &values, &truth);
    let false_with = with.events - with.true_positives;
    let false_without = without.events - without.true_positives;
    eprintln!(
        "with the rule: {} events, {} right, recall {:.2}; gates only: {} events, {} right",
        with.events,
        with.true_positives,
        with.recall(),
        without.events,
        without.true_positives
    );
    // On these synthetic streams the gates already reject most pieces and rests; the rule
    // must not add false events nor cost a whole gesture the gates found.
    assert!(
        false_with <= false_without,
        "{false_with} false events with the rule, {false_without} without"
    );
    assert!(
        with.true_positives >= without.true_positives,
        "the rule rejected whole gestures: {} right with it, {} without",
        with.true_positives,
        without.true_positives
    );
}

#[test]
fn the_rule_survives_the_model_file_and_old_files_load_without_one() {
    let model = trained();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    model.save(&path).unwrap();
    let back = Model::load(&path).unwrap();
    assert_eq!(back.accept, model.accept);
    assert_eq!(back.schema_version, motionwarp::model::SCHEMA_VERSION);
    // A version 1 file (before the rule) still loads, without one.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v["schema_version"] = 1.into();
    v.as_object_mut().unwrap().remove("accept");
    let old = Model::from_json(&v.to_string(), &path).unwrap();
    assert!(old.accept.is_none());
    // A version 6 rule (before the learned stillness threshold) cuts at the configured one.
    let mut v6 = v.clone();
    v6["schema_version"] = 6.into();
    let mut rule = serde_json::to_value(model.accept.as_ref().unwrap()).unwrap();
    rule.as_object_mut().unwrap().remove("rest_scale");
    rule.as_object_mut().unwrap().remove("f1");
    v6["accept"] = rule;
    let older = Model::from_json(&v6.to_string(), &path).unwrap();
    assert_eq!(older.accept.as_ref().unwrap().rest_scale, 1.0);
    let cfg = SegmentConfig::default();
    let (a, b) = (
        Segmenter::new(&older, &cfg).unwrap().threshold(),
        Segmenter::new(&back, &cfg).unwrap().threshold(),
    );
    let scale = back.accept.as_ref().unwrap().rest_scale;
    assert!(
        (b - scale * a).abs() <= 1e-6 * a,
        "the learned scale {scale} cuts at {b}, the configured threshold is {a}"
    );
    // A rule that reads other features is refused with a message naming it.
    v["schema_version"] = 2.into();
    let mut rule = serde_json::to_value(model.accept.as_ref().unwrap()).unwrap();
    rule["features"][0] = "something else".into();
    v["accept"] = rule;
    let err = Model::from_json(&v.to_string(), &path)
        .unwrap_err()
        .to_string();
    assert!(err.contains("accept.features"), "{err}");
}

/// `eval --stream` end to end on synthetic clips, one performer held out at a time: the JSON
/// figures, and a timeline SVG holding every clip and event of every fold.
#[test]
fn eval_stream_scores_held_out_performers_and_draws_the_timeline() {
    use crate::common::cli::succeeded;
    use crate::common::svg::Svg;
    let dir = tempfile::tempdir().unwrap();
    let clips = dir.path().join("clips");
    synth::write_dataset(
        &clips,
        &SynthConfig {
            per_class: 3,
            performers: 3,
            seed: 4,
            ..SynthConfig::default()
        },
    )
    .unwrap();
    let model = dir.path().join("m.json");
    let labels = clips.join("labels.csv");
    let mw = || assert_cmd::Command::cargo_bin("motionwarp").unwrap();
    succeeded(
        &mw()
            .args(["train", "--no-accept-rule", "--out"])
            .arg(&model)
            .arg("--labels")
            .arg(&labels)
            .arg(&clips)
            .output()
            .unwrap(),
    );
    let svg = dir.path().join("timeline.svg");
    let out = mw()
        .args([
            "eval",
            "--stream",
            "--json",
            "--idle",
            "0",
            "--hold-out-column",
            "performer",
        ])
        .arg("--model")
        .arg(&model)
        .arg("--labels")
        .arg(&labels)
        .arg("--timeline")
        .arg(&svg)
        .arg(&clips)
        .output()
        .unwrap();
    succeeded(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pooled = &v["pooled"][0];
    assert_eq!(pooled["clips"], 21, "{v}");
    assert_eq!(v["folds"].as_array().unwrap().len(), 3, "{v}");
    let events = pooled["events"].as_u64().unwrap() as usize;
    assert!(pooled["recall"].as_f64().unwrap() >= 0.9, "{v}");
    assert!(pooled["precision"].as_f64().unwrap() >= 0.9, "{v}");

    // The picture: a bar per clip (truth) and per event, a black tick where each event's
    // label came out, a lane per held-out performer and a legend swatch per class.
    let pic = Svg::read(&svg);
    // 60 pixels a lane (one per performer held out, one gap) and 60 for the axis.
    assert_eq!((pic.width, pic.height), (1400, 60 + 60 * 3));
    let bars = pic
        .of("rect")
        .filter(|m| !matches!(m.attr("fill"), "none" | "#FFFFFF") && m.num("height") > 8.0)
        .count();
    assert_eq!(bars, 21 + events, "bars for 21 clips and {events} events");
    let ticks: Vec<_> = pic
        .of("polyline")
        .filter(|m| m.attr("stroke") == "#000000" && m.attr("stroke-width") == "2")
        .collect();
    assert_eq!(ticks.len(), events);
    for t in &ticks {
        let xs: Vec<&str> = t
            .attr("points")
            .split_whitespace()
            .map(|p| p.split(',').next().unwrap())
            .collect();
        assert!(
            xs.len() == 2 && xs[0] == xs[1],
            "a tick is upright: {}",
            t.attr("points")
        );
    }
    let texts = pic.texts();
    for p in ["p1", "p2", "p3"] {
        assert_eq!(
            texts
                .iter()
                .filter(|t| t.starts_with(&format!("{p} gap 1.5 s")))
                .count(),
            1,
            "one lane for {p}: {texts:?}"
        );
    }
    let swatches = pic
        .of("rect")
        .filter(|m| m.num("width") == 12.0 && m.num("height") == 8.0)
        .count();
    assert_eq!(swatches, synth::CLASSES.len(), "{texts:?}");
    for c in synth::CLASSES {
        assert!(texts.contains(&c), "no legend entry for {c}: {texts:?}");
    }
}

/// A gesture stopped twice on its way: rest, the take of a synthetic wave with two exact
/// holds of 6 frames at 30 % and 60 % of its way, rest. The model, the take's label, the
/// stream (model order) and the gesture's first and last frames.
fn three_pieces() -> (Model, String, Vec<f32>, i64, i64) {
    let takes = synth::takes(&SynthConfig {
        per_class: 4,
        seed: 5,
        classes: vec!["wave".into(), "squat".into()],
        ..SynthConfig::default()
    });
    let clips: Vec<_> = takes
        .iter()
        .map(|t| t.data.motion(&Selection::default()).unwrap())
        .collect();
    let labels: Vec<String> = takes.iter().map(|t| t.label.clone()).collect();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    let m = model.channels.len();
    let take = in_model_order(&model, &takes[..1]).remove(0);
    let frames = take.len() / m;
    let hold = |v: &mut Vec<f32>, at: usize, n: usize| {
        for _ in 0..n {
            v.extend_from_slice(&take[at * m..(at + 1) * m]);
        }
    };
    let mut v = Vec::new();
    hold(&mut v, 0, 30);
    let start = 30i64;
    let (a, b) = (frames * 3 / 10, frames * 6 / 10);
    v.extend_from_slice(&take[..a * m]);
    hold(&mut v, a, 6);
    v.extend_from_slice(&take[a * m..b * m]);
    hold(&mut v, b, 6);
    v.extend_from_slice(&take[b * m..]);
    let end = (v.len() / m) as i64 - 1;
    hold(&mut v, frames - 1, 30);
    (model, takes[0].label.clone(), v, start, end)
}

/// Every candidate a segmenter with `cfg` classified on `values` (model order), with its
/// features ([`Segmenter::collect`]).
fn collected(model: &Model, cfg: &SegmentConfig, values: &[f32]) -> Vec<Collected> {
    let mut s = Segmenter::new(model, cfg).unwrap();
    s.collect(true);
    push_all(&mut s, model, values);
    s.take_collected()
}

/// Every candidate a segmenter with `cfg` tried on `values`, and what became of it
/// ([`Segmenter::trace`]).
fn tried(model: &Model, cfg: &SegmentConfig, values: &[f32]) -> Vec<Tried> {
    let mut s = Segmenter::new(model, cfg).unwrap();
    s.trace(true);
    push_all(&mut s, model, values);
    s.take_tried()
}

fn push_all(s: &mut Segmenter, model: &Model, values: &[f32]) {
    for (i, f) in values.chunks_exact(model.channels.len()).enumerate() {
        s.push_indexed(f, i as i64);
    }
    while s.flush().is_some() {}
}

/// A gesture that stops twice on its way (a slow wave stopping at each turn) comes to the
/// segmenter in three pieces; it is tried joined across all of them and labelled once, as
/// a whole, with the span of the whole gesture. (Joining only the last two pieces fails
/// this.)
#[test]
fn a_gesture_in_three_pieces_is_labelled_once_as_a_whole() {
    use motionwarp::segment::Outcome;
    let (model, label, v, start, end) = three_pieces();
    let m = model.channels.len();

    // Candidates under 90 % of the shortest prototype are not classified, so no partial
    // chain can be taken for the gesture (the gates alone would take 60 % of this one):
    // what is left to test is that the pieces are joined across all three.
    let cfg = SegmentConfig {
        min_len: 0.9,
        ..SegmentConfig::default()
    };
    let mut s = Segmenter::new(&model, &cfg).unwrap();
    s.trace(true);
    let mut events = Vec::new();
    for (i, f) in v.chunks_exact(m).enumerate() {
        events.extend(s.push_indexed(f, i as i64));
    }
    while let Some(e) = s.flush() {
        events.push(e);
    }
    let tried = s.take_tried();
    let pieces = tried.iter().filter(|t| t.end < end - 10).count();
    assert!(
        pieces >= 3,
        "the holds must cut the take: {tried:?} (else this test says nothing)"
    );
    assert_eq!(events.len(), 1, "{events:?}; tried {tried:?}");
    let e = &events[0];
    assert_eq!(&*e.label, label.as_str());
    let slack = 10;
    assert!(
        e.start_frame <= start + slack && e.end_frame >= end - slack,
        "the event spans {}–{}, the gesture {start}–{end}",
        e.start_frame,
        e.end_frame
    );
    assert!(tried
        .iter()
        .any(|t| t.outcome == Outcome::Accepted && t.start == e.start_frame));
}

/// What the rule learns of how a candidate was cut: a segment alone has `joined` 0, the
/// three pieces joined have `joined` 1 and `pieces_joined` 2, each candidate as many as
/// the pauses its span crosses.
#[test]
fn collected_candidates_say_how_many_pieces_were_joined() {
    let (mut model, _, v, start, end) = three_pieces();
    // No rule: the segmenter then tries every candidate alone and joined (what the rule
    // learns from).
    model.accept = None;
    // Without the lead-in retries, whose candidates are alone too but start inside a
    // segment: here every candidate alone starts a piece.
    let cfg = SegmentConfig {
        min_len: 0.0,
        lead_in: 0.0,
        ..SegmentConfig::default()
    };
    let got = collected(&model, &cfg, &v);
    let cut = accept::CUT_FEATURES;
    assert_eq!(
        (accept::FEATURES[cut], accept::FEATURES[cut + 1]),
        ("joined", "pieces_joined")
    );
    // The segments alone, in order: their starts are where the pieces begin.
    let mut alone: Vec<i64> = got
        .iter()
        .filter(|c| c.features[cut] == 0.0)
        .map(|c| c.start)
        .collect();
    alone.sort_unstable();
    alone.dedup();
    assert!(alone.len() >= 3, "three pieces, alone: {got:?}");
    for c in &got {
        let crossed = alone.iter().filter(|&&a| a > c.start && a <= c.end).count();
        assert_eq!(
            (c.features[cut], c.features[cut + 1]),
            ((crossed > 0) as u8 as f32, crossed as f32),
            "{c:?} crosses {crossed} pauses (pieces start at {alone:?})"
        );
    }
    let slack = 10;
    assert!(
        got.iter().any(|c| c.start <= start + slack
            && c.end >= end - slack
            && c.features[cut + 1] == 2.0),
        "the whole gesture, joined across both pauses: {got:?}"
    );
}

/// The cut features of how a candidate moved are filled in: every candidate peaked above
/// the stillness threshold (that is what opened it), and its steady directness is a ratio.
#[test]
fn collected_candidates_say_how_they_moved() {
    let (mut model, _, v, _, _) = three_pieces();
    model.accept = None;
    let got = collected(&model, &SegmentConfig::default(), &v);
    assert!(!got.is_empty());
    let cut = accept::CUT_FEATURES;
    assert_eq!(
        (accept::FEATURES[cut + 2], accept::FEATURES[cut + 3]),
        ("steady_directness", "log_peak_over_threshold")
    );
    for c in &got {
        let (direct, peak) = (c.features[cut + 2], c.features[cut + 3]);
        assert!(peak > 0.0, "{c:?} opened, so it peaked above the threshold");
        assert!(direct > 0.0 && direct <= 10.0, "{c:?}");
    }
}

/// A performer holding a pose under sensor noise is still, whatever the model's threshold:
/// the live noise floor measures the stream's own one-frame jitter. With the floor off and
/// a threshold under the noise, the same hold is cut into candidates; with it on, the
/// noisy stream's gesture is still found.
#[test]
fn sensor_noise_on_a_hold_opens_no_segment_but_motion_under_it_does() {
    let (mut model, _, v, start, end) = three_pieces();
    model.accept = None;
    let m = model.channels.len();
    let kinds = compose::channel_kinds(&model.channels);
    let fps = 1.0 / model.frame_time;
    let pose = &v[..m];
    // 20 s of one held pose with 0.5° of noise on every rotation channel.
    let hold = compose::idle(&[pose], &kinds, fps, 20.0, 1.5, 0.5, 3);
    // A threshold far under the noise, as a slow style's threshold is.
    let low = SegmentConfig {
        rest_fraction: 0.002,
        noise_factor: 0.0,
        min_len: 0.0,
        ..SegmentConfig::default()
    };
    let off = SegmentConfig {
        live_noise: 0.0,
        ..low.clone()
    };
    assert!(
        !tried(&model, &off, &hold).is_empty(),
        "without the floor the noise is motion"
    );
    assert_eq!(
        tried(&model, &low, &hold),
        vec![],
        "with it, a noisy hold is still"
    );
    // The gesture after 4 s of the noisy hold, the same noise on it: still cut, and
    // tried whole.
    let lead = 120;
    let mut noisy = hold[..lead * m].to_vec();
    for (t, f) in v.chunks_exact(m).enumerate() {
        let n = &hold[(lead + t) * m..(lead + t + 1) * m];
        noisy.extend(f.iter().zip(n).zip(pose).map(|((x, n), p)| x + (n - p)));
    }
    let got = tried(&model, &low, &noisy);
    let (s0, e0) = (start + lead as i64, end + lead as i64);
    assert!(
        got.iter().any(|t| t.start <= s0 + 10 && t.end >= e0 - 10),
        "the gesture {s0}–{e0} under noise: {got:?}"
    );
}
