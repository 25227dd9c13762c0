use super::check::{deviation_stats, warper, Novelty};
use super::invert::Inverse;
use super::*;
use crate::classify::Classifier;
use crate::features::{FeatureConfig, FeatureMap, Rotation};
use crate::synth::{self, SynthConfig};
use crate::train::{self, TrainConfig};
use crate::warp::Sequence;
use std::sync::OnceLock;

/// Synthetic clips and the model trained on them, once for every test.
fn trained() -> &'static (Vec<(Motion, String)>, Model) {
    static CELL: OnceLock<(Vec<(Motion, String)>, Model)> = OnceLock::new();
    CELL.get_or_init(|| {
        let data = synth::generate(&SynthConfig {
            per_class: 8,
            noise_deg: 0.0,
            ..SynthConfig::default()
        });
        let (clips, labels): (Vec<Motion>, Vec<String>) = data.iter().cloned().unzip();
        let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})
            .expect("the synthetic set trains");
        describe(&mut model, &clips).unwrap();
        (data, model)
    })
}

#[test]
fn inverse_rebuilds_raw_channels_that_give_the_same_features() {
    // Every Euler order, a root position, angles well past ±90 and 180.
    let channels: Vec<String> = [
        "Hips.Xposition",
        "Hips.Yposition",
        "Hips.Zposition",
        "Hips.Zrotation",
        "Hips.Xrotation",
        "Hips.Yrotation",
        "A.Xrotation",
        "A.Yrotation",
        "A.Zrotation",
        "B.Yrotation",
        "B.Zrotation",
        "B.Xrotation",
        "C.Xrotation",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut rng = StdRng::seed_from_u64(3);
    let frames = 40;
    let raw: Vec<f32> = (0..frames * channels.len())
        .map(|_| rng.gen_range(-170.0..170.0))
        .collect();
    for rotation in Rotation::ALL {
        let cfg = FeatureConfig {
            rotation,
            positions: true,
            ..FeatureConfig::default()
        };
        let map = FeatureMap::new(&cfg, &channels).unwrap();
        let mut feats = Vec::new();
        map.apply_frames(&raw, frames, &mut feats);
        let inv = Inverse::build(rotation, &channels, map.names(), vec![0.0; channels.len()]);
        let back = inv.raw(&feats, frames);
        let mut again = Vec::new();
        map.apply_frames(&back, frames, &mut again);
        // Euler features are equal up to 360° (the input jumps, the output is unwrapped).
        let tol = |d: f32| {
            if matches!(rotation, Rotation::Wrapped | Rotation::Euler) {
                let r = d.rem_euclid(360.0);
                r.min(360.0 - r)
            } else {
                d.abs()
            }
        };
        for (k, (a, b)) in feats.iter().zip(&again).enumerate() {
            assert!(
                tol(a - b) < 2e-3,
                "{rotation}: feature {} frame {}: {a} vs {b}",
                map.names()[k % map.names().len()],
                k / map.names().len()
            );
        }
        // Rotations come out unwrapped: no jump of more than 180° between frames.
        let r = channels.len();
        for t in 1..frames {
            for i in 3..r {
                assert!((back[t * r + i] - back[(t - 1) * r + i]).abs() <= 180.0 + 1e-3);
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_take_and_another_seed_another() {
    let (_, model) = trained();
    let g = Generator::new(model, GenerateConfig::default()).unwrap();
    let a = g.sample(0, 0).unwrap();
    assert_eq!(a, g.sample(0, 0).unwrap());
    assert_ne!(a.aligned, g.sample(0, 1).unwrap().aligned);
    let other = Generator::new(
        model,
        GenerateConfig {
            seed: 2,
            ..GenerateConfig::default()
        },
    )
    .unwrap();
    assert_ne!(a.aligned, other.sample(0, 0).unwrap().aligned);
}

#[test]
fn takes_depart_from_the_mean_by_sigma_and_smoothly() {
    let (_, model) = trained();
    let g = Generator::new(model, GenerateConfig::default()).unwrap();
    let white = Generator::new(
        model,
        GenerateConfig {
            smoothness: Some(0.0),
            ..GenerateConfig::default()
        },
    )
    .unwrap();
    for cluster in 0..model.clusters.len() {
        for take in 0..3 {
            let s = deviation_stats(model, cluster, &g.sample(cluster, take).unwrap().aligned);
            // Each parameter is N(μ, σ²): the mean squared z-score is near 1 (a generator
            // returning the mean scores 0).
            assert!((0.5..1.6).contains(&s.z2), "cluster {cluster}: {s:?}");
            // Neighbouring frames move together (white noise: ≈ 0).
            assert!(s.lag1 > 0.7, "cluster {cluster}: {s:?}");
            let w = deviation_stats(
                model,
                cluster,
                &white.sample(cluster, take).unwrap().aligned,
            );
            assert!(w.lag1 < 0.3, "white noise is not smooth: {w:?}");
        }
        let mean = deviation_stats(model, cluster, &model.clusters[cluster].draw_mean());
        assert!(mean.z2 < 1e-9, "the mean has no deviation: {mean:?}");
    }
}

#[test]
fn takes_are_classified_as_their_cluster_and_are_no_copies() {
    let (data, model) = trained();
    let g = Generator::new(model, GenerateConfig::default()).unwrap();
    let mut clf = Classifier::new(model);
    let map = FeatureMap::new(&model.features, &model.channels).unwrap();
    let mut w = warper(model);
    let (mut right, mut total) = (0, 0);
    for (cluster, gm) in model.clusters.iter().enumerate() {
        let members: Vec<Sequence> = data
            .iter()
            .filter(|(m, _)| gm.member_sources.contains(&m.source))
            .map(|(m, _)| Sequence::from_motion(&map.apply(m)))
            .collect();
        assert_eq!(members.len(), gm.members);
        let mut takes = Vec::new();
        for take in 0..4 {
            let s = g.sample(cluster, take).unwrap();
            let d = clf.classify_motion(&s.raw).unwrap();
            total += 1;
            right += usize::from(d.label.as_deref() == Some(gm.label.as_str()));
            // The tempo is drawn within the members' lengths.
            let (lo, hi) = (
                *gm.member_frames.iter().min().unwrap(),
                *gm.member_frames.iter().max().unwrap(),
            );
            assert!(
                (lo..=hi).contains(&s.raw.frames()),
                "{} frames",
                s.raw.frames()
            );
            takes.push(Sequence::from_motion(&map.apply(&s.raw)));
        }
        // No take is a near copy: each lies about as far from its nearest member as the
        // members lie from each other. A draw from the Gaussians is expected a little
        // nearer (√((2n−1)/2n) of the members' spacing for squared costs, 0.91 for n = 3),
        // a copy at 0. (The mean is caught by the z-scores, not here: in the warp's
        // metric it lies nearly as far.)
        let nov = Novelty::measure(&mut w, &takes, &members);
        if let (Some(low), true) = (nov.member_low(), members.len() >= 3) {
            let least = nov.generated.iter().copied().fold(f32::INFINITY, f32::min);
            assert!(least >= 0.75 * low, "cluster {cluster}: {nov:?}");
        }
        // A copy of a member is caught.
        let copy = Novelty::measure(&mut w, &members[..1], &members);
        if members.len() > 1 {
            assert_eq!(copy.novel(), 0, "{copy:?}");
        }
    }
    assert!(
        right * 100 >= 95 * total,
        "{right} of {total} takes labelled as their cluster"
    );
}

#[test]
fn centred_models_are_refused_with_the_reason() {
    let (_, model) = trained();
    let mut m = model.clone();
    m.features.center = true;
    let e = Generator::new(&m, GenerateConfig::default()).unwrap_err();
    assert!(e.to_string().contains("--center"), "{e}");
}

#[test]
fn smooth_noise_has_unit_variance() {
    let mut rng = StdRng::seed_from_u64(9);
    let mut z = vec![0.0f32; 20_000];
    smooth_noise(&mut rng, 6.0, &mut z);
    let var = z.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / z.len() as f64;
    assert!((0.85..1.15).contains(&var), "{var}");
}

/// Six takes of a bend whose `Leg` rests at half a turn about an axis between X and Y
/// (X at 180° ± 3°, so its quaternion's `w` changes sign within and between takes and
/// the feature map's `w ≥ 0` flips the other three), and the model trained on them,
/// described.
fn leg_at_half_turn() -> (Vec<Motion>, Model) {
    let names: Vec<String> = [
        "Hips.Zrotation",
        "Hips.Xrotation",
        "Hips.Yrotation",
        "Leg.Zrotation",
        "Leg.Xrotation",
        "Leg.Yrotation",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let frames = 40;
    let clips: Vec<Motion> = (0..6)
        .map(|i| {
            let phase = i as f32 * 0.9;
            let curves: Vec<Vec<f32>> = (0..names.len())
                .map(|ch| {
                    (0..frames)
                        .map(|t| {
                            let u = t as f32 / (frames - 1) as f32;
                            match ch {
                                1 => 50.0 * (std::f32::consts::PI * u).sin() + i as f32,
                                4 => 180.0 + 3.0 * (6.0 * u + phase).sin(),
                                3 => 60.0 + 2.0 * (4.0 * u + phase).cos(),
                                5 => 2.0 * (4.0 * u + phase).cos(),
                                _ => 0.0,
                            }
                        })
                        .collect()
                })
                .collect();
            Motion::from_curves(names.clone(), 1.0 / 30.0, format!("bend-{i}"), &curves)
        })
        .collect();
    let labels = vec!["bend".to_string(); clips.len()];
    let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})
        .expect("the bends train");
    describe(&mut model, &clips).unwrap();
    (clips, model)
}

/// `Leg`'s rotation in every frame of `take`.
fn leg_rotations(take: &Motion) -> Vec<crate::quat::Quat> {
    use crate::quat::Quat;
    let col = |n: &str| take.index_of(n).unwrap();
    let (z, x, y) = (
        col("Leg.Zrotation"),
        col("Leg.Xrotation"),
        col("Leg.Yrotation"),
    );
    (0..take.frames())
        .map(|t| {
            let f = take.frame(t);
            Quat::axis_angle(2, (f[z] as f64).to_radians())
                .mul(Quat::axis_angle(0, (f[x] as f64).to_radians()))
                .mul(Quat::axis_angle(1, (f[y] as f64).to_radians()))
        })
        .collect()
}

/// The angle, degrees, between two rotations.
fn angle(a: crate::quat::Quat, b: crate::quat::Quat) -> f64 {
    2.0 * a.dot(b).abs().min(1.0).acos().to_degrees()
}

/// The largest angle, degrees, between `Leg`'s rotation in any frame of `take` and its
/// rest in the takes (60° about Z, then 180° about X).
fn leg_off_half_turn(take: &Motion) -> f64 {
    use crate::quat::Quat;
    let half =
        Quat::axis_angle(2, 60f64.to_radians()).mul(Quat::axis_angle(0, std::f64::consts::PI));
    leg_rotations(take)
        .into_iter()
        .map(|q| angle(q, half))
        .fold(0.0, f64::max)
}

/// The largest turn, degrees, of `Leg` from one frame of `take` to the next.
fn leg_largest_step(take: &Motion) -> f64 {
    leg_rotations(take)
        .windows(2)
        .map(|w| angle(w[0], w[1]))
        .fold(0.0, f64::max)
}

#[test]
fn quaternions_of_a_joint_near_half_a_turn_are_aligned_before_they_are_averaged() {
    let (_, mut model) = leg_at_half_turn();
    // The bends train as clusters of three; their spread for novelty is another rule,
    // tested on its own: here the takes vary as the members do.
    for d in model.clusters.iter_mut().filter_map(|g| g.draw.as_mut()) {
        d.scale = None;
    }
    // The members' leg stays within about 4° of its rest.
    assert!(
        model
            .clusters
            .iter()
            .any(|g| g.draw.as_ref().is_some_and(|d| !d.aligned.is_empty())),
        "some member was turned"
    );
    let worst = |m: &Model| {
        let g = Generator::new(m, GenerateConfig::default()).unwrap();
        (0..m.clusters.len())
            .flat_map(|c| (0..4).map(move |t| (c, t)))
            .map(|(c, t)| leg_off_half_turn(&g.sample(c, t).unwrap().raw))
            .fold(0.0, f64::max)
    };
    let aligned = worst(&model);
    assert!(
        aligned < 15.0,
        "a take's leg is {aligned:.1}° off half a turn"
    );
    // Nor does it flip between frames: the members' leg turns by under 1° a frame, a
    // take's by its noise, a flip by about 180°.
    let (clips, _) = leg_at_half_turn();
    let members = clips.iter().map(leg_largest_step).fold(0.0, f64::max);
    let g = Generator::new(&model, GenerateConfig::default()).unwrap();
    let step = (0..model.clusters.len())
        .flat_map(|c| (0..4).map(move |t| (c, t)))
        .map(|(c, t)| leg_largest_step(&g.sample(c, t).unwrap().raw))
        .fold(0.0, f64::max);
    assert!(
        members < 1.0 && step < 20.0,
        "the leg turns by {step:.1}° in a frame (members {members:.2}°)"
    );
    // Averaged as the feature map gives them (q and −q), the leg's quaternion is noise.
    let mut unaligned = model.clone();
    for d in unaligned
        .clusters
        .iter_mut()
        .filter_map(|g| g.draw.as_mut())
    {
        (d.aligned, d.mean, d.variance) = (Vec::new(), Vec::new(), Vec::new());
    }
    // The channels' ranges and the turn limit would hide it: they are other rules.
    unaligned.channel_ranges.clear();
    unaligned.max_turns.clear();
    let off = worst(&unaligned);
    assert!(off > 30.0, "without alignment the leg stays at {off:.1}°");
}

#[test]
fn takes_of_clusters_of_few_members_are_no_copies_and_keep_their_label() {
    // Two performers, three takes each per class: `squat` trains as two clusters of three
    // members, one per performer, that share their label.
    let data = synth::generate(&SynthConfig {
        per_class: 6,
        performers: 2,
        seed: 4,
        classes: vec!["wave".into(), "squat".into(), "bow".into()],
        ..SynthConfig::default()
    });
    let (clips, labels): (Vec<Motion>, Vec<String>) = data.iter().cloned().unzip();
    let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})
        .expect("the synthetic set trains");
    describe(&mut model, &clips).unwrap();
    let map = FeatureMap::new(&model.features, &model.channels).unwrap();
    let mut w = warper(&model);
    // Per small cluster, the least ratio of a take's nearest-member δ to the members'
    // least nearest-neighbour δ, and how many takes the model labels right.
    let measure = |m: &Model, w: &mut crate::warp::Warper| {
        let g = Generator::new(m, GenerateConfig::default()).unwrap();
        let mut clf = Classifier::new(m);
        let (mut least, mut right, mut total) = (f32::INFINITY, 0, 0);
        for (cluster, gm) in m.clusters.iter().enumerate() {
            if !(2..super::describe::POOL_BELOW).contains(&gm.members) {
                continue;
            }
            let members: Vec<Sequence> = data
                .iter()
                .filter(|(c, _)| gm.member_sources.contains(&c.source))
                .map(|(c, _)| Sequence::from_motion(&map.apply(c)))
                .collect();
            let takes: Vec<Sequence> = (0..6)
                .map(|t| {
                    let s = g.sample(cluster, t).unwrap();
                    let d = clf.classify_motion(&s.raw).unwrap();
                    right += usize::from(d.label.as_deref() == Some(gm.label.as_str()));
                    total += 1;
                    Sequence::from_motion(&map.apply(&s.raw))
                })
                .collect();
            let nov = Novelty::measure(w, &takes, &members);
            let low = nov.member_low().unwrap();
            least = nov.generated.iter().fold(least, |a, &d| a.min(d / low));
        }
        (least, right, total)
    };
    let (least, right, total) = measure(&model, &mut w);
    assert!(total >= 12, "only {total} takes of small clusters");
    assert!(least >= 1.0, "a take is {least:.2} of the members' spacing");
    assert!(right * 100 >= 95 * total, "{right} of {total} labelled");
    // Drawn from their own few members' spread, takes fall between them.
    let mut own = model.clone();
    for g in &mut own.clusters {
        if let Some(d) = &mut g.draw {
            d.scale = None;
        }
    }
    let (least_own, _, _) = measure(&own, &mut w);
    assert!(least_own < 1.0, "without the rule: {least_own:.2}");
}

/// The largest turn, degrees, from one frame of `take` (raw channels) to the next of
/// every joint of `model` with quaternion features, in the order of `max_turns`.
fn largest_turns(model: &Model, take: &Motion) -> Vec<f64> {
    use crate::quat::Quat;
    describe::quaternion_blocks(&model.feature_names)
        .iter()
        .map(|&b| {
            let joint = model.feature_names[b].strip_suffix(".qw").unwrap();
            let cols: Vec<(usize, u8)> = model
                .channels
                .iter()
                .enumerate()
                .filter_map(|(i, ch)| {
                    let rest = ch.strip_prefix(joint)?.strip_prefix('.')?;
                    let axis = "XYZ".find(rest.strip_suffix("rotation")?)? as u8;
                    Some((take.index_of(ch).unwrap_or(i), axis))
                })
                .collect();
            let rotations: Vec<Quat> = (0..take.frames())
                .map(|t| {
                    cols.iter().fold(Quat::IDENTITY, |q, &(k, axis)| {
                        q.mul(Quat::axis_angle(
                            axis,
                            (take.frame(t)[k] as f64).to_radians(),
                        ))
                    })
                })
                .collect();
            rotations
                .windows(2)
                .map(|w| angle(w[0], w[1]))
                .fold(0.0, f64::max)
        })
        .collect()
}

#[test]
fn no_take_turns_a_joint_faster_than_any_training_clip_does() {
    // Three times the members' spread: deviations that, left alone, turn joints by more
    // in a frame than the training clips ever do (checked below, so the test cannot pass
    // with a model whose takes never come near the limits).
    // The channels' ranges are another rule (bending one Euler angle of three turns the
    // joint too): left out here.
    let (_, trained) = trained();
    let mut model = trained.clone();
    model.channel_ranges.clear();
    let model = &model;
    let config = GenerateConfig {
        spread: 3.0,
        ..GenerateConfig::default()
    };
    let mut unlimited = model.clone();
    unlimited.max_turns.clear();
    let free = Generator::new(&unlimited, config.clone()).unwrap();
    let g = Generator::new(model, config).unwrap();
    assert_eq!(
        model.max_turns.len(),
        describe::quaternion_blocks(&model.feature_names).len()
    );
    let mut over = 0;
    for cluster in 0..model.clusters.len() {
        for take in 0..3 {
            let free_turns = largest_turns(model, &free.sample(cluster, take).unwrap().raw);
            over += free_turns
                .iter()
                .zip(&model.max_turns)
                .filter(|(t, &most)| **t > 1.2 * most as f64)
                .count();
            let turns = largest_turns(model, &g.sample(cluster, take).unwrap().raw);
            for (j, (t, &most)) in turns.iter().zip(&model.max_turns).enumerate() {
                // Euler angles round the turn a little; the limit itself is below `most`.
                assert!(
                    *t <= most as f64 * 1.02 + 0.05,
                    "cluster {cluster} take {take} joint {j}: {t:.2}° in a frame, training at most {most:.2}°"
                );
            }
        }
    }
    assert!(
        over > 0,
        "no unlimited take turns faster than training: the test proves nothing"
    );
}

#[test]
fn takes_stay_inside_every_channel_range() {
    // The channels' ranges narrowed to their middle half: most takes reach past them.
    let (_, model) = trained();
    let mut narrow = model.clone();
    assert_eq!(narrow.channel_ranges.len(), narrow.channels.len());
    for r in &mut narrow.channel_ranges {
        let w = r[1] - r[0];
        *r = [r[0] + 0.25 * w, r[1] - 0.25 * w];
    }
    let mut free = narrow.clone();
    free.channel_ranges.clear();
    let (g, f) = (
        Generator::new(&narrow, GenerateConfig::default()).unwrap(),
        Generator::new(&free, GenerateConfig::default()).unwrap(),
    );
    let r = narrow.channels.len();
    let mut beyond = 0;
    for cluster in 0..narrow.clusters.len() {
        let take = g.sample(cluster, 0).unwrap().raw;
        let loose = f.sample(cluster, 0).unwrap().raw;
        for (i, &[lo, hi]) in narrow.channel_ranges.iter().enumerate() {
            let col =
                |m: &Motion| -> Vec<f32> { m.values.iter().skip(i).step_by(r).copied().collect() };
            let (v, u) = (col(&take), col(&loose));
            beyond += u.iter().filter(|&&x| x < lo || x > hi).count();
            if hi > lo {
                assert!(
                    v.iter().all(|&x| x >= lo && x <= hi),
                    "cluster {cluster}, {}: outside ({lo}, {hi}): {v:?}",
                    narrow.channels[i]
                );
            }
        }
    }
    assert!(
        beyond > 0,
        "no unlimited take leaves the narrowed ranges: the test proves nothing"
    );
}

#[test]
fn the_soft_limit_bends_values_in_without_a_corner() {
    let (lo, hi) = (-2.0f32, 8.0f32);
    let f = |v: f32| super::soft_limit(v, lo, hi);
    // The middle of the range is left as it is.
    for v in [-1.4, 0.0, 3.0, 7.4] {
        assert_eq!(f(v), v);
    }
    // Monotone, inside, and its slope continuous: no step in it anywhere, so a curve
    // through a bound keeps no corner (a clip's slope drops from 1 to 0 at the bound).
    let h = 1e-3f32;
    let slope = |v: f32| (f(v + h) - f(v - h)) / (2.0 * h);
    let mut prev = slope(-20.0);
    let mut v = -20.0f32;
    while v < 30.0 {
        assert!(f(v) >= lo && f(v) <= hi && f(v + 0.01) >= f(v), "at {v}");
        let s = slope(v);
        assert!(
            (s - prev).abs() < 0.05,
            "the slope jumps at {v}: {prev} to {s}"
        );
        prev = s;
        v += 0.01;
    }
    assert!(f(1e6) <= hi && f(-1e6) >= lo);
    assert_eq!(super::soft_limit(5.0, 1.0, 1.0), 1.0);
}
