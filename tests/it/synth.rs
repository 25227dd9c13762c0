//! The synthetic gesture generator: determinism, files, separability, time warping.

use motionwarp::bvh::{self, Selection};
use motionwarp::measure::MeasureKind;
use motionwarp::motion::Motion;
use motionwarp::synth::{self, StreamConfig, SynthConfig, CLASSES};
use motionwarp::warp::{Mode, Sequence, WarpConfig, Warper};

#[test]
fn skeleton_has_the_documented_shape() {
    let sk = synth::skeleton();
    let j = sk.joints();
    assert!((13..=17).contains(&j.len()));
    assert_eq!(j[0].name, "Hips");
    assert_eq!(j[0].channels.len(), 6);
    assert!(j[1..]
        .iter()
        .all(|j| j.rotation_order() == "ZXY" && j.channels.len() == 3));
    assert!(j.iter().filter(|j| j.end_site.is_some()).count() >= 5);
}

#[test]
fn same_seed_same_takes_other_seed_other_takes() {
    let cfg = SynthConfig {
        per_class: 2,
        ..SynthConfig::default()
    };
    let a = synth::takes(&cfg);
    let b = synth::takes(&cfg);
    assert_eq!(a, b);
    assert_eq!(a.len(), 2 * CLASSES.len());
    let c = synth::takes(&SynthConfig { seed: 2, ..cfg });
    assert_ne!(a[0].data.values, c[0].data.values);
    // Performers take turns within each class.
    let who: Vec<&str> = a.iter().map(|t| t.performer.as_str()).collect();
    assert_eq!(&who[..4], ["p1", "p2", "p1", "p2"]);
    // Takes of one class differ in length (speed) and content.
    assert_ne!(a[0].data.values, a[1].data.values);
}

#[test]
fn dataset_files_round_trip_through_the_loader() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = SynthConfig {
        per_class: 2,
        fps: 60.0,
        ..SynthConfig::default()
    };
    let paths = synth::write_dataset(dir.path(), &cfg).unwrap();
    assert_eq!(paths.len(), 2 * CLASSES.len());
    let csv = std::fs::read_to_string(dir.path().join("labels.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("file,label,performer"));
    let rows: Vec<(String, String)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 3, "{l}");
            (f[0].to_string(), f[1].to_string())
        })
        .collect();
    assert_eq!(rows.len(), paths.len());
    let generated = synth::generate(&cfg);
    let takes = synth::takes(&cfg);
    for (((file, label), (m, gl)), take) in rows.iter().zip(&generated).zip(&takes) {
        assert_eq!(label, gl);
        assert!(CLASSES.contains(&label.as_str()));
        let path = dir.path().join(file);
        let back = bvh::read(&path).unwrap();
        assert_eq!(back.skeleton, synth::skeleton());
        assert_eq!(
            back.values, take.data.values,
            "{file}: raw values round-trip exactly"
        );
        assert!((back.frame_time - 1.0 / 60.0).abs() < 1e-6);
        let loaded = bvh::load(&path, &Selection::default()).unwrap();
        assert_eq!(loaded.names, m.names);
        assert_eq!(loaded.values, m.values);
    }
}

/// Frame-by-frame Euclidean distance after resampling both clips to `len` frames.
fn euclid(a: &Motion, b: &Motion, len: usize) -> f32 {
    let (ra, rb) = (resample(a, len), resample(b, len));
    ra.iter()
        .zip(&rb)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

fn resample(m: &Motion, len: usize) -> Vec<f32> {
    let (n, c) = (m.frames(), m.curves());
    let mut out = Vec::with_capacity(len * c);
    for i in 0..len {
        let x = i as f32 * (n - 1) as f32 / (len - 1) as f32;
        let (k, f) = (x.floor() as usize, x.fract());
        let k1 = (k + 1).min(n - 1);
        for j in 0..c {
            out.push(m.frame(k)[j] * (1.0 - f) + m.frame(k1)[j] * f);
        }
    }
    out
}

/// Leave-one-out 1-NN errors of a distance over labelled motions.
fn nn_errors(data: &[(Motion, String)], mut dist: impl FnMut(usize, usize) -> f32) -> usize {
    (0..data.len())
        .filter(|&i| {
            let nearest = (0..data.len())
                .filter(|&j| j != i)
                .min_by(|&a, &b| dist(i, a).total_cmp(&dist(i, b)))
                .unwrap();
            if data[nearest].1 != data[i].1 {
                eprintln!(
                    "  take {i} ({}) nearest {nearest} ({})",
                    data[i].1, data[nearest].1
                );
            }
            data[nearest].1 != data[i].1
        })
        .count()
}

/// Leave-one-out 1-NN errors under dependent full-band DTW and under Euclidean
/// distance, and the DTW distance matrix.
fn errors(data: &[(Motion, String)]) -> (usize, usize, Vec<f32>) {
    let longest = data.iter().map(|(m, _)| m.frames()).max().unwrap();
    let seqs: Vec<Sequence> = data.iter().map(|(m, _)| Sequence::from_motion(m)).collect();
    let config = WarpConfig {
        measure: MeasureKind::Dtw,
        band: longest,
        mode: Mode::Dependent,
    };
    let mut w = Warper::for_names(config, &data[0].0.names);
    let n = data.len();
    let mut d = vec![0.0f32; n * n];
    for i in 0..n {
        for j in 0..n {
            if i != j {
                d[i * n + j] = w.cost(&seqs[i], &seqs[j]);
            }
        }
    }
    let dtw_errors = nn_errors(data, |i, j| d[i * n + j]);
    let euclid_errors = nn_errors(data, |i, j| euclid(&data[i].0, &data[j].0, 64));
    eprintln!("1-NN errors of {n}: DTW {dtw_errors}, Euclidean {euclid_errors}");
    (dtw_errors, euclid_errors, d)
}

#[test]
fn classes_are_nearest_under_dtw_but_not_always_under_euclidean() {
    let (mut dtw_total, mut euclid_total) = (0, 0);
    for seed in 1..=3 {
        let cfg = SynthConfig {
            per_class: 6,
            seed,
            ..SynthConfig::default()
        };
        let data = synth::generate(&cfg);
        let (dtw_errors, euclid_errors, d) = errors(&data);
        dtw_total += dtw_errors;
        euclid_total += euclid_errors;
        // The classes are separable: every take is nearer (DTW), on average, to the
        // other takes of its class than to the takes of any other class.
        let n = data.len();
        for i in 0..n {
            let mean_to = |label: &str| {
                let v: Vec<f32> = (0..n)
                    .filter(|&j| j != i && data[j].1 == label)
                    .map(|j| d[i * n + j])
                    .collect();
                v.iter().sum::<f32>() / v.len() as f32
            };
            let own = mean_to(&data[i].1);
            for c in CLASSES.iter().filter(|c| **c != data[i].1) {
                assert!(
                    own < mean_to(c),
                    "seed {seed}: take {i} ({}) is closer on average to {c}",
                    data[i].1
                );
            }
        }
    }
    assert_eq!(dtw_total, 0, "DTW 1-NN must find every take's class");
    assert!(
        euclid_total > 0,
        "time warping must fool the Euclidean distance at least once"
    );
}

#[test]
fn stream_has_gestures_between_rests_and_truthful_spans() {
    let cfg = StreamConfig {
        gestures: 2 * CLASSES.len(),
        ..StreamConfig::default()
    };
    let (m, spans) = synth::stream(&cfg);
    assert_eq!(spans.len(), cfg.gestures);
    for c in CLASSES {
        assert_eq!(spans.iter().filter(|s| s.label == c).count(), 2, "{c}");
    }
    let min_rest = (cfg.rest_seconds.0 * cfg.fps).round() as usize;
    assert!(spans[0].start_frame >= min_rest);
    for w in spans.windows(2) {
        assert!(w[0].end_frame + min_rest <= w[1].start_frame);
    }
    assert!(spans.last().unwrap().end_frame + min_rest <= m.frames());
    // Gestures move, rests do not: compare each frame's distance from the first frame.
    let rest = m.frame(0).to_vec();
    let away = |t: usize| {
        m.frame(t)
            .iter()
            .zip(&rest)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max)
    };
    for s in &spans {
        let mid = (s.start_frame + s.end_frame) / 2;
        let peak = (s.start_frame..s.end_frame).map(away).fold(0.0, f32::max);
        assert!(peak > 20.0, "{} at {mid} barely moves ({peak})", s.label);
        assert!(
            away(s.start_frame.saturating_sub(3)) < 10.0,
            "rest before {} is not at rest",
            s.label
        );
    }
    // No jumps: gestures start and end at the rest pose, so the step into and out of
    // a gesture is noise-sized, and no step anywhere is a discontinuity.
    let step = |t: usize| {
        m.frame(t)
            .iter()
            .zip(m.frame(t - 1))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max)
    };
    for s in &spans {
        for t in [s.start_frame, s.end_frame] {
            assert!(
                step(t) < 6.0,
                "step of {} at {} boundary {t}",
                step(t),
                s.label
            );
        }
    }
    for t in 1..m.frames() {
        assert!(step(t) < 45.0, "jump of {} at frame {t}", step(t));
    }
}

#[test]
fn stream_writes_bvh_and_truth_that_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demo.bvh");
    let cfg = StreamConfig {
        gestures: 3,
        ..StreamConfig::default()
    };
    let spans = synth::write_stream(&path, &cfg).unwrap();
    assert_eq!(synth::read_truth(&synth::truth_path(&path)).unwrap(), spans);
    let (m, _) = synth::stream(&cfg);
    let loaded = bvh::load(&path, &Selection::default()).unwrap();
    assert_eq!(loaded.names, m.names);
    assert_eq!(loaded.values, m.values);
}
