//! What generation needs from the training clips beyond the trained Gaussians, added to a
//! trained model by [`describe`]: each member's length (the tempo range), how smooth the
//! members' deviations from the mean are (the time scale of the drawn deviations), each
//! feature curve's range over the training clips (the joint ranges a take stays in), and
//! the Gaussians takes are drawn from where they differ from the trained ones
//! ([`crate::model::Draw`]):
//!
//! - **Quaternion hemispheres.** q and −q are one rotation; the feature map keeps the
//!   hemisphere `w ≥ 0`, so a joint that rests near 180° (Bandai's upper legs) flips sign
//!   between frames and between members. Averaged as they come, q and −q give a short
//!   vector near no rotation, with a variance as wide as the joint's whole range. Every
//!   member's quaternions are first turned into the hemisphere of the prototype's (made
//!   continuous along time), per joint and frame; where any member was turned the mean
//!   and variance are those of the aligned members.
//! - **Small clusters.** A draw around the mean of two or three takes with their own
//!   spread lies between them, nearer to one than they are to each other: a near copy.
//!   Clusters of 2 to [`POOL_BELOW`]` − 1` members get a variance scale ([`calibrate`]):
//!   the least at which trial takes lie as far from their nearest member as the closest
//!   two members are from each other, [`SPACING`] × over.

use crate::features::FeatureMap;
use crate::model::{Draw, Model};
use crate::motion::Motion;
use crate::warp::{Layout, Sequence, Warp, Warper};
use rayon::prelude::*;
use std::collections::HashMap;

/// Clusters with fewer members (and at least two) get their variances scaled by
/// [`calibrate`]. Measured on Bandai before this rule: every near copy was in a cluster of
/// two or three members, none in the 370 takes of clusters of four to eighteen.
pub const POOL_BELOW: usize = 4;

/// What a small cluster's trial takes must reach: the least δ to a nearest member over
/// the members' least nearest-neighbour δ ([`calibrate`]).
pub const SPACING: f32 = 1.1;

/// Trial takes per scale tried by [`calibrate`].
const TRIALS: u64 = 8;

/// The seed of the trial takes: not one a user is likely to ask for, so the takes a
/// check measures are not the ones the scale was fitted on.
const TRIAL_SEED: u64 = 0x5eed_ca1b_0000_0001;

/// Feature index of each joint's `qw` that its `qx`, `qy`, `qz` follow: the quaternion
/// blocks of a feature map.
pub(super) fn quaternion_blocks(names: &[String]) -> Vec<usize> {
    names
        .iter()
        .enumerate()
        .filter_map(|(i, n)| {
            let joint = n.strip_suffix(".qw")?;
            let rest = ["qx", "qy", "qz"].iter().enumerate().all(|(d, q)| {
                names
                    .get(i + 1 + d)
                    .is_some_and(|m| *m == format!("{joint}.{q}"))
            });
            rest.then_some(i)
        })
        .collect()
}

/// The angle, degrees, of the rotation from quaternion `a` to `b` (any lengths, either
/// hemisphere).
pub(super) fn turn_degrees(a: &[f32], b: &[f32]) -> f32 {
    let n = |q: &[f32]| {
        q[..4]
            .iter()
            .map(|v| (*v as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let d: f64 = a[..4]
        .iter()
        .zip(&b[..4])
        .map(|(x, y)| *x as f64 * *y as f64)
        .sum();
    let (na, nb) = (n(a), n(b));
    if na == 0.0 || nb == 0.0 {
        return 0.0;
    }
    (2.0 * (d.abs() / (na * nb)).min(1.0).acos().to_degrees()) as f32
}

pub(super) fn dot4(a: &[f32], b: &[f32]) -> f32 {
    a[..4].iter().zip(&b[..4]).map(|(x, y)| x * y).sum()
}

pub(super) fn negate4(a: &mut [f32]) {
    a[..4].iter_mut().for_each(|v| *v = -*v);
}

/// Turns every quaternion block of `values` (time-major, `c` curves) that points away
/// from the previous frame's, so each joint's curve is continuous along time.
pub(super) fn make_continuous(values: &mut [f32], c: usize, blocks: &[usize]) {
    let frames = values.len() / c;
    for &b in blocks {
        for t in 1..frames {
            let (before, after) = values.split_at_mut(t * c);
            if dot4(&before[(t - 1) * c + b..], &after[b..]) < 0.0 {
                negate4(&mut after[b..]);
            }
        }
    }
}

/// Turns every quaternion block of `values` into the hemisphere of the same block of the
/// same frame of `reference` (both `frames × c`); sets `turned[t × blocks + j]` where
/// block `j` of frame `t` was turned.
fn align_to(
    values: &mut [f32],
    reference: &[f32],
    c: usize,
    blocks: &[usize],
    turned: &mut [bool],
) {
    let frames = values.len() / c;
    for t in 0..frames {
        for (j, &b) in blocks.iter().enumerate() {
            let q = t * c + b;
            if dot4(&values[q..], &reference[q..]) < 0.0 {
                negate4(&mut values[q..]);
                turned[t * blocks.len() + j] = true;
            }
        }
    }
}

/// Fills [`crate::model::GenericModel::member_frames`],
/// [`crate::model::GenericModel::deviation_time`], [`crate::model::GenericModel::draw`]
/// and [`Model::feature_ranges`] from `clips`, the clips `model` was trained on (matched
/// to members by source; a member whose clip is missing is left out). Channels are picked
/// by name.
pub fn describe(model: &mut Model, clips: &[Motion]) -> Result<(), String> {
    let map = FeatureMap::new(&model.features, &model.channels).map_err(|e| e.to_string())?;
    let c = model.curves();
    let mut features: HashMap<&str, Vec<f32>> = HashMap::with_capacity(clips.len());
    let mut firsts: HashMap<&str, Vec<f32>> = HashMap::with_capacity(clips.len());
    let mut channel_ranges = vec![[f32::INFINITY, f32::NEG_INFINITY]; model.channels.len()];
    for m in clips {
        let idx: Vec<usize> = model
            .channels
            .iter()
            .map(|ch| {
                m.index_of(ch)
                    .ok_or_else(|| format!("{}: no channel `{ch}`", m.source))
            })
            .collect::<Result<_, _>>()?;
        let raw: Vec<f32> = (0..m.frames())
            .flat_map(|t| idx.iter().map(move |&k| m.frame(t)[k]))
            .collect();
        for f in raw.chunks_exact(idx.len()) {
            for (b, &v) in channel_ranges.iter_mut().zip(f) {
                b[0] = b[0].min(v);
                b[1] = b[1].max(v);
            }
        }
        let mut out = Vec::new();
        map.apply_frames(&raw, m.frames(), &mut out);
        features.insert(m.source.as_str(), out);
        firsts.insert(m.source.as_str(), raw[..idx.len().min(raw.len())].to_vec());
    }
    let ranges = super::check::Ranges::of(c, features.values().map(Vec::as_slice));
    model.feature_ranges = ranges.bounds;
    model.channel_ranges = if clips.is_empty() {
        Vec::new()
    } else {
        channel_ranges
    };
    let blocks = quaternion_blocks(&model.feature_names);
    model.max_turns = blocks
        .iter()
        .map(|&b| {
            features
                .values()
                .flat_map(|v| {
                    v.chunks_exact(c)
                        .zip(v.chunks_exact(c).skip(1))
                        .map(move |(f, g)| turn_degrees(&f[b..b + 4], &g[b..b + 4]))
                })
                .fold(0.0f32, f32::max)
        })
        .collect();
    let shared: &Model = model;
    // The raw channel of each relative position curve, where a take's start is kept.
    let starts: Vec<(usize, usize)> = super::relative_curves(shared)
        .into_iter()
        .filter_map(|k| {
            let name = &shared.feature_names[k];
            Some((k, shared.channels.iter().position(|ch| ch == name)?))
        })
        .collect();
    let facts: Vec<Facts> = (0..shared.clusters.len())
        .into_par_iter()
        .map_init(
            || (super::check::warper(shared), Warp::default()),
            |(w, warp), gi| {
                let mut f = cluster_facts(shared, gi, &features, &blocks, w, warp);
                f.start(shared, gi, &firsts, &starts);
                f
            },
        )
        .collect();
    for (g, f) in model.clusters.iter_mut().zip(facts) {
        g.member_frames = f.member_frames;
        g.deviation_time = f.deviation_time;
        g.draw = f.draw;
    }
    for gi in 0..model.clusters.len() {
        let g = &model.clusters[gi];
        if !(2..POOL_BELOW).contains(&g.members) || g.member_frames.is_empty() {
            continue;
        }
        let members: Vec<Sequence> = g
            .member_sources
            .iter()
            .map(|s| Sequence::from_values(&features[s.as_str()], c))
            .collect();
        calibrate(model, gi, &map, &members);
    }
    Ok(())
}

/// Sets [`Draw::scale`] of cluster `gi` (of 2 to [`POOL_BELOW`] `members`): the least
/// variance factor, from 1 up, at which every one of [`TRIALS`] trial takes lies at
/// least [`SPACING`] × the members' least nearest-neighbour δ from its nearest member.
/// Drawn around the mean of two or three takes with their own spread, a take falls
/// between them, nearer to one than they are to each other; a new take of the gesture
/// would not.
fn calibrate(model: &mut Model, gi: usize, map: &FeatureMap, members: &[Sequence]) {
    let mut w = super::check::warper(model);
    let low = super::check::Novelty::measure(&mut w, &[], members)
        .member_low()
        .unwrap_or(0.0);
    if low.is_nan() || low <= 0.0 {
        return;
    }
    let least = |model: &Model, w: &mut Warper| -> f32 {
        let config = super::GenerateConfig {
            seed: TRIAL_SEED,
            ..super::GenerateConfig::default()
        };
        let Ok(gen) = super::Generator::new(model, config) else {
            return f32::INFINITY;
        };
        let takes: Vec<Sequence> = (0..TRIALS)
            .filter_map(|t| gen.sample(gi, t).ok())
            .map(|s| Sequence::from_motion(&map.apply(&s.raw)))
            .collect();
        let nov = super::check::Novelty::measure(w, &takes, members);
        nov.generated.iter().fold(f32::INFINITY, |a, &d| a.min(d)) / low
    };
    let set = |model: &mut Model, k: Option<f32>| {
        model.clusters[gi]
            .draw
            .get_or_insert_with(Draw::default)
            .scale = k;
    };
    set(model, None);
    if least(model, &mut w) >= SPACING {
        if model.clusters[gi].draw == Some(Draw::default()) {
            model.clusters[gi].draw = None;
        }
        return;
    }
    // Doubling to a scale that reaches it, then halving the gap (in log scale).
    let (mut lo, mut hi) = (1.0f32, 2.0f32);
    loop {
        set(model, Some(hi));
        if least(model, &mut w) >= SPACING || hi >= MAX_SCALE {
            break;
        }
        (lo, hi) = (hi, hi * 2.0);
    }
    for _ in 0..4 {
        let mid = (lo * hi).sqrt();
        set(model, Some(mid));
        if least(model, &mut w) >= SPACING {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    set(model, Some(hi));
}

/// How far, in feature units (a unit quaternion is 360/π long), a joint's trained mean
/// may lie from the aligned members' mean before [`describe`] replaces it: numerical
/// noise aside, they differ only where the warps differ.
const MEAN_APART: f64 = 0.5;

/// The largest variance factor [`calibrate`] tries.
const MAX_SCALE: f32 = 64.0;

/// What [`describe`] finds for one cluster.
struct Facts {
    member_frames: Vec<usize>,
    deviation_time: Option<f32>,
    draw: Option<Draw>,
}

impl Facts {
    /// Sets [`Draw::start`]: per relative position curve `(feature, raw channel)` of
    /// `starts`, the mean of the members' first raw frames (`firsts`, by source).
    fn start(
        &mut self,
        model: &Model,
        gi: usize,
        firsts: &HashMap<&str, Vec<f32>>,
        starts: &[(usize, usize)],
    ) {
        let members: Vec<&Vec<f32>> = model.clusters[gi]
            .member_sources
            .iter()
            .filter_map(|s| firsts.get(s.as_str()))
            .collect();
        if starts.is_empty() || members.is_empty() {
            return;
        }
        let mut start = vec![0.0f32; model.curves()];
        for &(k, ch) in starts {
            let sum: f64 = members.iter().map(|f| f[ch] as f64).sum();
            start[k] = (sum / members.len() as f64) as f32;
        }
        self.draw.get_or_insert_with(Draw::default).start = start;
    }
}

/// `clips` made continuous and warped onto `proto` (its quaternions continuous), each
/// turned into the prototype's hemispheres; `turned` marks the (frame, block) entries any
/// clip was turned at.
fn warped_aligned(
    w: &mut Warper,
    warp: &mut Warp,
    proto: &[f32],
    clips: &[&Vec<f32>],
    c: usize,
    blocks: &[usize],
    turned: &mut [bool],
) -> Vec<Vec<f32>> {
    let p = Sequence::from_values(proto, c);
    clips
        .iter()
        .map(|v| {
            // Continuous first: the warp averages neighbouring frames (deletions) and
            // splines through them (insertions), and q next to −q averages to nothing.
            let mut v = v.to_vec();
            make_continuous(&mut v, c, blocks);
            w.warp_into(&p, &Sequence::from_values(&v, c), warp);
            let mut x = warp.warped.clone();
            pick_ends(&mut x, &v, c, w.layout(), warp);
            align_to(&mut x, proto, c, blocks, turned);
            x
        })
        .collect()
}

/// Replaces the prototype's first and last frames of `warped` (member `member` warped
/// along `warp`'s paths) by the member's frames next to the rest of the path: the last
/// member frame its path pairs with the prototype's first frame, the first it pairs with
/// the last. The warp averages every member frame a path's run of deletions meets, and a
/// path starts with a long run wherever a member starts earlier than the prototype: that
/// frame is then the mean pose of the member's opening, a pose the member never held,
/// and the Gaussians there (Bandai's `run`: an upper arm's mean 32° from the next
/// frame's, its spread nine times as wide) turned generated takes by more than any
/// training clip turns in one frame.
fn pick_ends(warped: &mut [f32], member: &[f32], c: usize, layout: &Layout, warp: &Warp) {
    let n = warped.len() / c;
    if n == 0 || member.is_empty() {
        return;
    }
    for (path, &(s, e)) in warp.paths.iter().zip(&layout.ranges) {
        let (s, e) = (s as usize, e as usize);
        let first = path.iter().filter(|p| p.0 == 0).map(|p| p.1).max();
        let last = path
            .iter()
            .filter(|p| p.0 as usize == n - 1)
            .map(|p| p.1)
            .min();
        for (t, j) in [(0, first), (n - 1, last)] {
            if let Some(j) = j {
                let j = j as usize;
                warped[t * c + s..t * c + e].copy_from_slice(&member[j * c + s..j * c + e]);
            }
        }
    }
}

fn cluster_facts(
    model: &Model,
    gi: usize,
    features: &HashMap<&str, Vec<f32>>,
    blocks: &[usize],
    w: &mut Warper,
    warp: &mut Warp,
) -> Facts {
    let g = &model.clusters[gi];
    let c = model.curves();
    let members: Vec<&Vec<f32>> = g
        .member_sources
        .iter()
        .filter_map(|s| features.get(s.as_str()))
        .collect();
    if members.len() != g.members {
        return Facts {
            member_frames: Vec::new(),
            deviation_time: None,
            draw: None,
        };
    }
    let member_frames = members.iter().map(|v| v.len() / c).collect();
    let mut proto = g.prototype.clone();
    make_continuous(&mut proto, c, blocks);
    let nb = blocks.len();
    let mut turned = vec![false; g.frames * nb];
    let warped = warped_aligned(w, warp, &proto, &members, c, blocks, &mut turned);

    // The aligned members' mean and unbiased variance where any was turned, or where the
    // trained mean is not theirs: the warps here are onto the continuous prototype, and
    // where a path differs from training's, the trained mean can still average q and −q
    // of members this warp finds in one hemisphere (a walk's hips, turned half round, get
    // a mean of half their length there and flip in the takes). The trained ones
    // elsewhere.
    let mut mean = g.mean.clone();
    let mut variance = g.variance.clone();
    let n = warped.len();
    // Training floors each curve's variance; its least value over time is that floor.
    let floor: Vec<f32> = (0..c)
        .map(|k| {
            (0..g.frames)
                .map(|t| g.variance[t * c + k])
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    // The first and last frames are the members' own there (`pick_ends`), not the
    // trained averages.
    let end = |t: usize| t == 0 || t + 1 == g.frames;
    let params = |q: usize, mean: &mut [f32], variance: &mut [f32], m: f64| {
        mean[q] = m as f32;
        if n >= 2 {
            let ss: f64 = warped.iter().map(|x| (x[q] as f64 - m).powi(2)).sum();
            variance[q] = ((ss / (n - 1) as f64) as f32).max(floor[q % c]);
        }
    };
    for t in [0, g.frames - 1] {
        for k in (0..c).filter(|k| !blocks.iter().any(|&b| (b..b + 4).contains(k))) {
            let q = t * c + k;
            let m = warped.iter().map(|x| x[q] as f64).sum::<f64>() / n as f64;
            params(q, &mut mean, &mut variance, m);
        }
    }
    for t in 0..g.frames {
        for (j, &b) in blocks.iter().enumerate() {
            let at = t * c + b..t * c + b + 4;
            let mu: Vec<f64> = at
                .clone()
                .map(|q| warped.iter().map(|x| x[q] as f64).sum::<f64>() / n as f64)
                .collect();
            let apart = at
                .clone()
                .zip(&mu)
                .map(|(q, &m)| (g.mean[q] as f64 - m).powi(2))
                .sum::<f64>()
                .sqrt();
            if !turned[t * nb + j] && apart <= MEAN_APART && !end(t) {
                continue;
            }
            for (q, &m) in at.zip(&mu) {
                params(q, &mut mean, &mut variance, m);
            }
        }
    }
    let (deviation_time, times) =
        deviation_times(&warped, &mean, &variance, g.frames, c, model.frame_time);

    let mut draw = Draw::default();
    for (q, (&m, &v)) in mean.iter().zip(&variance).enumerate() {
        if m != g.mean[q] || v != g.variance[q] {
            draw.aligned.push(q as u32);
            draw.mean.push(m);
            draw.variance.push(v);
        }
    }
    draw.times = times;
    Facts {
        member_frames,
        deviation_time,
        draw: (draw != Draw::default()).then_some(draw),
    }
}

/// The time scale, seconds, of the members' standardised deviations from the mean.
/// A Gaussian kernel of width w frames correlates values `d` frames apart by
/// exp(−d²/4w²). Warped members are not that smooth at lag 1: the warp holds a member
/// frame over two prototype frames and skips one elsewhere, a step of white "nugget" on
/// top of the member's smooth departure, which lowers every lag's correlation by the same
/// factor. The ratio of the lag-2 to the lag-1 correlation, exp(−3/4w²), is free of that
/// factor: w = √(−3 / 4 ln(ρ₂/ρ₁)). Fitted from lag 1 alone, Bandai's `run` and `walk`
/// curves got 1–2 frames and their takes turned a joint by more than any training clip
/// does in one frame. Where ρ₁ is too small for the ratio to mean anything
/// ([`MIN_LAG1`]), or the ratio gives less, w = √(−1 / 4 ln ρ₁). Pooled over members and
/// curves (`deviation_time`), and per curve pooled over members ([`Draw::times`]):
/// pooled over curves, the many curves whose deviations jitter set the scale of the few
/// that carry the motion. `None` and empty below two members.
fn deviation_times(
    warped: &[Vec<f32>],
    mean: &[f32],
    variance: &[f32],
    frames: usize,
    c: usize,
    frame_time: f32,
) -> (Option<f32>, Vec<f32>) {
    // Per curve: Σ z², Σ z_t z_{t−1}, Σ z_t z_{t−2}.
    let mut sums = vec![[0.0f64; 3]; c];
    for x in warped {
        let z: Vec<f64> = x
            .iter()
            .zip(mean)
            .zip(variance)
            .map(|((&x, &m), &s)| (x as f64 - m as f64) / (s as f64).sqrt())
            .collect();
        for (k, s) in sums.iter_mut().enumerate() {
            for t in 0..frames {
                let a = z[t * c + k];
                s[0] += a * a;
                if t > 0 {
                    s[1] += a * z[(t - 1) * c + k];
                }
                if t > 1 {
                    s[2] += a * z[(t - 2) * c + k];
                }
            }
        }
    }
    let time = |s: [f64; 3]| {
        let rho1 = (s[1] / s[0]).clamp(1e-6, 0.999_999);
        let lag1 = (-1.0 / (4.0 * rho1.ln())).sqrt();
        let ratio = s[2] / s[1];
        let frames = if rho1 >= MIN_LAG1 && ratio > 0.0 && ratio < 1.0 {
            (-3.0 / (4.0 * ratio.ln())).sqrt().max(lag1)
        } else {
            lag1
        };
        (frames * frame_time as f64) as f32
    };
    if warped.len() < 2 {
        return (None, Vec::new());
    }
    let total = sums
        .iter()
        .fold([0.0f64; 3], |a, s| [a[0] + s[0], a[1] + s[1], a[2] + s[2]]);
    let pooled = (total[0] > 0.0).then(|| time(total));
    let Some(p) = pooled else {
        return (None, Vec::new());
    };
    let times = sums
        .iter()
        .map(|&s| if s[0] > 0.0 { time(s) } else { p })
        .collect();
    (pooled, times)
}

/// The least lag-1 correlation at which [`deviation_times`] reads the time scale from the
/// ratio of lags 2 and 1: below it the deviations are near white, and the ratio of two
/// small sums is mostly noise.
const MIN_LAG1: f64 = 0.3;
