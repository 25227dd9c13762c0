//! New motions from the generic models (§2 of the paper: "from these distributions new
//! PM's can be generated").
//!
//! A generic model holds, per parameter (frame × feature curve on the prototype's time
//! axis), the mean and the variance of its members warped onto the prototype. Drawing
//! every parameter on its own from its Gaussian gives white noise over time: a jittering
//! pose, not a take. [`Generator::sample`] keeps the Gaussians and draws *correlated*
//! deviations instead: per curve, white noise smoothed over time by a Gaussian kernel
//! ([`GenerateConfig::smoothness`] seconds) and rescaled to unit variance, times each
//! parameter's standard deviation. Each parameter is still marginally `N(mean, σ²)`
//! (times [`GenerateConfig::spread`]), but neighbouring frames move together, as the
//! members' deviations do: the kernel's width is fitted per cluster to its members'
//! warped deviations ([`describe`]: the same lag-1 autocorrelation, so the same derivative
//! energy, which the VDDTW cost weighs). The Gaussians are the trained ones except where
//! [`describe`] found otherwise ([`crate::model::Draw`]): quaternions averaged in one
//! hemisphere, and clusters of two or three members spread so their takes are no near
//! copies. Values are then kept inside each feature curve's training range
//! ([`Model::feature_ranges`], the joint limits seen in training).
//!
//! The tempo is drawn uniformly within the members' lengths
//! ([`crate::model::GenericModel::member_frames`]) and the curves are resampled onto it
//! (or onto a fixed length). Then `invert` maps the feature curves back to the
//! model's raw channels: quaternions (normalised) to Euler angles in each joint's
//! channel order, expmaps through their quaternion, Euler features as they are,
//! positions as they are; rotations are unwrapped along time as the BVH loader does.
//! [`Generator::bvh_motion`] fills the remaining channels of a hierarchy with their rest
//! values, ready for [`crate::bvh::write()`].
//!
//! Deterministic: a clip is a function of the model, the config, the seed, the cluster
//! and the take number only (each take has its own random stream), so asking for more
//! takes or other clusters leaves the others unchanged. `check.rs` holds the measures
//! that tell generated clips from copies and from noise.

pub mod check;
mod describe;
mod invert;

pub use describe::describe;

use crate::features::Heading;
use crate::model::Model;
use crate::motion::Motion;
use describe::negate4;
use invert::Inverse;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// The deviations' time scale, seconds, for clusters that do not have their own.
pub const DEFAULT_SMOOTHNESS: f32 = 0.25;

/// The length of a quaternion feature (the map scales unit quaternions by `360/π`).
const QUATERNION_LENGTH: f32 = 360.0 / std::f32::consts::PI;

/// Rounds of normalising and clamping a drawn quaternion into its joint's ranges.
const QUATERNION_PASSES: usize = 4;

/// How clips are drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateConfig {
    /// Seed of the random streams.
    pub seed: u64,
    /// Frames of every clip; `None`: drawn per take within the members' lengths (the
    /// prototype's length for models without them).
    pub frames: Option<usize>,
    /// Time scale of the deviations, seconds: the standard deviation of the Gaussian
    /// kernel that smooths the noise. Near 0 gives white noise; larger gives slower,
    /// broader departures from the mean. `None`: each cluster's own, fitted to its
    /// members per feature curve ([`crate::model::Draw::times`]) or pooled over curves
    /// ([`crate::model::GenericModel::deviation_time`], older models), else
    /// [`DEFAULT_SMOOTHNESS`].
    pub smoothness: Option<f32>,
    /// Scale of the deviations in standard deviations (1: the members' own spread).
    pub spread: f32,
}

impl Default for GenerateConfig {
    fn default() -> Self {
        GenerateConfig {
            seed: 1,
            frames: None,
            smoothness: None,
            spread: 1.0,
        }
    }
}

/// Why clips cannot be generated from a model.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GenerateError {
    /// The model's features are centred per clip: the posture they moved from is gone.
    #[error("the model was trained with centred features (--center): they keep how a clip moves but not the posture, so no clip can be rebuilt from them; retrain without --center to generate")]
    Centred,
    /// A first-frame heading makes the heading joint's features relative to each clip.
    #[error("the model was trained with --heading first-frame: the heading joint's features are relative to each clip's first frame; retrain with --heading absolute or remove to generate")]
    FirstFrameHeading,
    /// The cluster index is out of range.
    #[error("cluster {0} does not exist (the model has {1})")]
    NoCluster(usize, usize),
    /// A setting is out of range.
    #[error("{0}")]
    Config(String),
}

/// One generated take.
#[derive(Clone, Debug, PartialEq)]
pub struct Generated {
    /// The cluster it was drawn from.
    pub cluster: usize,
    /// Feature curves on the prototype's time axis (`frames × curves`, time-major),
    /// before the tempo is applied: what is compared with the cluster's Gaussians.
    pub aligned: Vec<f32>,
    /// The take in the model's raw channels ([`Model::channels`]), at its drawn tempo.
    pub raw: Motion,
}

/// Draws new takes from a model's generic models.
#[derive(Clone, Debug)]
pub struct Generator<'a> {
    model: &'a Model,
    config: GenerateConfig,
    inverse: Inverse,
    /// The quaternion blocks of the model's features ([`describe`]).
    blocks: Vec<usize>,
    /// The position curves, when the features make positions relative to the first frame.
    relative: Vec<usize>,
}

/// The position curves the feature map makes relative to each clip's first frame.
pub(super) fn relative_curves(model: &Model) -> Vec<usize> {
    if !model.features.relative_positions {
        return Vec::new();
    }
    (0..model.curves())
        .filter(|&k| {
            model.feature_names[k]
                .to_ascii_lowercase()
                .ends_with("position")
        })
        .collect()
}

/// The share of a range, at each end, over which [`soft_limit`] bends values in.
pub const KNEE: f32 = 0.05;

/// `v` kept inside `[lo, hi]` without a corner: as it is in the middle of the range, and
/// within [`KNEE`] × the range's width of either end bent in along a `tanh`, which meets
/// the line with its slope (so a curve through the knee stays smooth) and reaches the end
/// only at infinity (so every value stays strictly inside). A hard clip would hold a
/// joint still at its limit and turn it there with a corner.
pub fn soft_limit(v: f32, lo: f32, hi: f32) -> f32 {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return lo;
    }
    let (v, lo, hi) = (v as f64, lo as f64, hi as f64);
    let m = KNEE as f64 * (hi - lo);
    let (a, b) = (lo + m, hi - m);
    let bent = if v > b {
        b + m * ((v - b) / m).tanh()
    } else if v < a {
        a - m * ((a - v) / m).tanh()
    } else {
        v
    };
    // Far out, tanh is 1 and the sum can round a hair past the end.
    (bent as f32).clamp(lo as f32, hi as f32)
}

/// The share of a joint's largest turn per frame over which a take's turns are bent in.
pub const TURN_KNEE: f32 = 0.2;

/// A turn of `angle` degrees bent in below `most` (the training clips' largest): as it is
/// up to `(1 − TURN_KNEE) × most`, then along a `tanh` that meets it with its slope and
/// reaches `most` only at infinity.
fn turn_limit(angle: f32, most: f32) -> f32 {
    let m = TURN_KNEE * most;
    let knee = most - m;
    if angle <= knee || m <= 0.0 {
        angle.min(most)
    } else {
        knee + m * ((angle - knee) / m).tanh()
    }
}

/// Sets `b` to the rotation `share` of the way from `a` to `b` along the shortest arc (`b`
/// in `a`'s hemisphere first), of [`QUATERNION_LENGTH`].
fn slerp_into(a: &[f32; 4], b: &mut [f32], share: f32) {
    let unit = |q: &[f32]| {
        let n = q.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt();
        let mut u = [0.0f64; 4];
        for (u, v) in u.iter_mut().zip(q) {
            *u = *v as f64 / n.max(1e-12);
        }
        u
    };
    let p = unit(a);
    let mut q = unit(b);
    let mut d: f64 = p.iter().zip(&q).map(|(x, y)| x * y).sum();
    if d < 0.0 {
        q.iter_mut().for_each(|v| *v = -*v);
        d = -d;
    }
    let theta = d.min(1.0).acos();
    let s = share as f64;
    let (wa, wb) = if theta < 1e-9 {
        (1.0 - s, s)
    } else {
        (
            ((1.0 - s) * theta).sin() / theta.sin(),
            (s * theta).sin() / theta.sin(),
        )
    };
    for (k, v) in b.iter_mut().take(4).enumerate() {
        *v = ((wa * p[k] + wb * q[k]) * QUATERNION_LENGTH as f64) as f32;
    }
}

/// A 64-bit mix (splitmix64's finaliser): one independent seed per (seed, cluster, take).
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl<'a> Generator<'a> {
    /// A generator for `model`; fails on feature maps that cannot be inverted.
    pub fn new(model: &'a Model, config: GenerateConfig) -> Result<Self, GenerateError> {
        if model.features.center {
            return Err(GenerateError::Centred);
        }
        if model.features.heading == Heading::FirstFrame {
            return Err(GenerateError::FirstFrameHeading);
        }
        if let Some(s) = config.smoothness {
            if !(s.is_finite() && s >= 0.0) {
                return Err(GenerateError::Config(format!(
                    "smoothness must be ≥ 0 seconds, got {s}"
                )));
            }
        }
        if !(config.spread.is_finite() && config.spread >= 0.0) {
            return Err(GenerateError::Config(format!(
                "spread must be ≥ 0, got {}",
                config.spread
            )));
        }
        if let Some(f) = config.frames {
            if !(2..=crate::model::MAX_PROTOTYPE_FRAMES).contains(&f) {
                return Err(GenerateError::Config(format!(
                    "frames must be 2 to {}, got {f}",
                    crate::model::MAX_PROTOTYPE_FRAMES
                )));
            }
        }
        let inverse = Inverse::new(model);
        Ok(Generator {
            model,
            config,
            inverse,
            blocks: describe::quaternion_blocks(&model.feature_names),
            relative: relative_curves(model),
        })
    }

    /// The model.
    pub fn model(&self) -> &Model {
        self.model
    }

    /// Take number `take` of cluster `cluster`.
    pub fn sample(&self, cluster: usize, take: u64) -> Result<Generated, GenerateError> {
        let m = self.model;
        let g = m
            .clusters
            .get(cluster)
            .ok_or(GenerateError::NoCluster(cluster, m.clusters.len()))?;
        let mut rng = StdRng::seed_from_u64(mix(
            mix(self.config.seed) ^ mix((cluster as u64) << 32 | (take & 0xffff_ffff))
        ));
        let (n, c) = (g.frames, m.curves());
        let pooled = self
            .config
            .smoothness
            .or(g.deviation_time)
            .unwrap_or(DEFAULT_SMOOTHNESS);
        let times = match (&self.config.smoothness, &g.draw) {
            (None, Some(d)) if d.times.len() == c => d.times.as_slice(),
            _ => &[],
        };
        let (mean, variance) = (g.draw_mean(), g.draw_variance());
        let mut aligned = mean.to_vec();
        let mut z = vec![0.0f32; n];
        for k in 0..c {
            let seconds = times.get(k).copied().unwrap_or(pooled);
            smooth_noise(&mut rng, seconds / m.frame_time, &mut z);
            for (t, &zt) in z.iter().enumerate() {
                let q = t * c + k;
                aligned[q] += self.config.spread * variance[q].sqrt() * zt;
            }
        }
        // Relative positions are 0 at a clip's first frame by definition: a deviation
        // there would read back as a shift of the whole curve.
        for &k in &self.relative {
            let start = aligned[k];
            for f in aligned.chunks_exact_mut(c) {
                f[k] -= start;
            }
        }
        self.limit(&mut aligned, &mean);
        // q and −q are one rotation, and the means drawn around are in the trained
        // hemisphere at some frames and the aligned one at others: made continuous, the
        // tempo's resampling interpolates between neighbouring poses, not through the
        // origin to a rotation neither frame has.
        let mut continuous = aligned.clone();
        describe::make_continuous(&mut continuous, c, &self.blocks);
        let frames = match (
            self.config.frames,
            g.member_frames.iter().min(),
            g.member_frames.iter().max(),
        ) {
            (Some(f), _, _) => f,
            (None, Some(&lo), Some(&hi)) => rng.gen_range(lo..=hi).max(2),
            _ => n.max(2),
        };
        let mut timed = resample(&continuous, n, c, frames);
        self.limit_turns(&mut timed);
        self.place(&mut timed, cluster);
        let mut values = self.inverse.raw(&timed, frames);
        self.limit_channels(&mut values);
        let raw = Motion::new(
            m.channels.clone(),
            m.frame_time,
            format!("generated:{}:{cluster}:{take}", g.label),
            values,
        );
        Ok(Generated {
            cluster,
            aligned,
            raw,
        })
    }

    /// Keeps every value inside its feature curve's training range (quaternion
    /// components clamped, other curves [`soft_limit`]): no value beyond what the
    /// training clips reached. The ranges hold features in the
    /// map's hemisphere (`w ≥ 0`) while a take's quaternions follow `mean`'s (the
    /// Gaussians' means), so each quaternion is compared in the map's hemisphere and then
    /// turned into the hemisphere of the mean's at its frame. Not back to the one it was
    /// drawn in: a deviation that carried `w` across 0 would come back as the far side of
    /// the sphere from its neighbours, and resampling between the two spins the joint the
    /// long way round (a knee bent backwards for a frame or two on Bandai's `run`).
    fn limit(&self, aligned: &mut [f32], mean: &[f32]) {
        let ranges = &self.model.feature_ranges;
        if ranges.is_empty() {
            return;
        }
        let c = ranges.len();
        // Quaternion components are clamped: their box is a crude stand-in for a joint's
        // range, and bent in softly, a near-still joint's narrow box moved its component
        // into the knee at every frame, where normalising moved the others by many
        // standard deviations. The channels then bend them in softly
        // ([`Generator::limit_channels`]).
        let mut quaternion = vec![false; c];
        for &b in &self.blocks {
            quaternion[b..b + 4].iter_mut().for_each(|q| *q = true);
        }
        let limit = |f: &mut [f32]| {
            for ((v, &[lo, hi]), &q) in f.iter_mut().zip(ranges).zip(&quaternion) {
                *v = if q {
                    v.clamp(lo, hi)
                } else {
                    soft_limit(*v, lo, hi)
                };
            }
        };
        for (f, mu) in aligned.chunks_exact_mut(c).zip(mean.chunks_exact(c)) {
            for &b in &self.blocks {
                if f[b] < 0.0 {
                    negate4(&mut f[b..]);
                }
            }
            limit(f);
            // A limited quaternion is no longer of the map's length, and the inverse
            // normalises it, which can push a component back out: alternating the two
            // settles near the unit sphere inside the box.
            for _ in 0..QUATERNION_PASSES {
                for &b in &self.blocks {
                    let q = &mut f[b..b + 4];
                    let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
                    if n > 0.0 {
                        q.iter_mut().for_each(|v| *v *= QUATERNION_LENGTH / n);
                    }
                }
                limit(f);
            }
            for &b in &self.blocks {
                if describe::dot4(&f[b..], &mu[b..]) < 0.0 {
                    negate4(&mut f[b..]);
                }
            }
        }
    }

    /// Keeps every joint's turn from one frame of `timed` to the next below the most any
    /// training clip turns it ([`Model::max_turns`]), bending larger turns in as
    /// [`soft_limit`] bends values (from [`1 − TURN_KNEE`](TURN_KNEE) of the most on). A
    /// take's Gaussians widen over its last frames where the members end in different
    /// phases (Bandai's `run`: a knee's spread grows ninefold over three frames, and the
    /// small clusters' variance scale doubles that), and a deviation drawn there moved the
    /// knee by over 100° in a frame. Limited outward from the middle frame, so a take keeps
    /// its drawn middle and lags behind its draw only where it would have turned too fast.
    fn limit_turns(&self, timed: &mut [f32]) {
        let limits = &self.model.max_turns;
        let c = self.model.curves();
        if limits.len() != self.blocks.len() || timed.len() < 2 * c {
            return;
        }
        let frames = timed.len() / c;
        let mid = frames / 2;
        for (&b, &most) in self.blocks.iter().zip(limits) {
            if most.is_nan() || most <= 0.0 {
                continue;
            }
            let order = (mid + 1..frames)
                .map(|t| (t - 1, t))
                .chain((0..mid).rev().map(|t| (t + 1, t)));
            for (from, to) in order {
                let prev: [f32; 4] = timed[from * c + b..from * c + b + 4].try_into().unwrap();
                let cur = &mut timed[to * c + b..to * c + b + 4];
                let angle = describe::turn_degrees(&prev, cur);
                let bent = turn_limit(angle, most);
                if bent < angle {
                    slerp_into(&prev, cur, bent / angle);
                }
            }
        }
    }

    /// Moves the relative position curves of `timed` (which start at 0) to where the
    /// cluster's members started ([`crate::model::Draw::start`]; in older models, the
    /// channel's mean over the training clips, the skeleton's rest value), so a take's
    /// root stands at the members' height and place rather than on the floor at the origin.
    fn place(&self, timed: &mut [f32], cluster: usize) {
        if self.relative.is_empty() {
            return;
        }
        let c = self.model.curves();
        let start = self.model.clusters[cluster]
            .draw
            .as_ref()
            .map(|d| d.start.as_slice())
            .filter(|s| s.len() == c);
        for &k in &self.relative {
            let at = match start {
                Some(s) => s[k],
                None => {
                    let name = &self.model.feature_names[k];
                    let i = self.model.channels.iter().position(|ch| ch == name);
                    i.map_or(0.0, |i| self.inverse.rest_of(i))
                }
            };
            for f in timed.chunks_exact_mut(c) {
                f[k] += at;
            }
        }
    }

    /// Keeps every raw channel of `values` (time-major, the model's channels) inside its
    /// range over the training clips ([`Model::channel_ranges`], [`soft_limit`]): the
    /// joint ranges a BVH file of the take shows, channel by channel. A rotation channel
    /// is first moved by the whole turns that put most of it inside its range (the
    /// loader unwraps each clip along time from where it starts, so 190° in one clip is
    /// −170° in another). Models from before version 6 have no channel ranges.
    fn limit_channels(&self, values: &mut [f32]) {
        let ranges = &self.model.channel_ranges;
        let r = self.model.channels.len();
        if ranges.len() != r || values.is_empty() {
            return;
        }
        for (i, &[lo, hi]) in ranges.iter().enumerate() {
            if self.model.channels[i]
                .to_ascii_lowercase()
                .ends_with("rotation")
            {
                let outside = |shift: f32| -> f32 {
                    values
                        .iter()
                        .skip(i)
                        .step_by(r)
                        .map(|&v| (lo - (v + shift)).max(v + shift - hi).max(0.0))
                        .sum()
                };
                let shift = (-2..=2)
                    .map(|k| 360.0 * k as f32)
                    .min_by(|&a, &b| {
                        outside(a)
                            .total_cmp(&outside(b))
                            .then(a.abs().total_cmp(&b.abs()))
                    })
                    .unwrap_or(0.0);
                values
                    .iter_mut()
                    .skip(i)
                    .step_by(r)
                    .for_each(|v| *v += shift);
            }
            for v in values.iter_mut().skip(i).step_by(r) {
                *v = soft_limit(*v, lo, hi);
            }
        }
    }

    /// `raw` (a take in the model's channels) as every channel of `skeleton`, in its
    /// frame order: the model's channels where it has them, else `rest` (one value per
    /// skeleton channel). What [`crate::bvh::write()`] writes unchanged.
    ///
    /// # Panics
    /// When `rest` has not one value per channel of `skeleton`.
    pub fn bvh_motion(raw: &Motion, skeleton: &crate::bvh::Skeleton, rest: &[f32]) -> Motion {
        let names = skeleton.channel_names();
        assert_eq!(rest.len(), names.len(), "one rest value per channel");
        let cols: Vec<Option<usize>> = names.iter().map(|n| raw.index_of(n)).collect();
        let mut values = Vec::with_capacity(raw.frames() * names.len());
        for t in 0..raw.frames() {
            let f = raw.frame(t);
            values.extend(
                cols.iter()
                    .zip(rest)
                    .map(|(col, &r)| col.map_or(r, |k| f[k])),
            );
        }
        Motion::new(names, raw.frame_time, raw.source.clone(), values)
    }
}

/// Fills `out` with Gaussian-smoothed white noise of unit variance: white noise convolved
/// with a kernel of standard deviation `width` frames, divided by the kernel's L2 norm,
/// so every value is N(0, 1) and values `d` frames apart correlate by `exp(−d²/4w²)`.
/// `width` below half a frame is white noise.
fn smooth_noise(rng: &mut StdRng, width: f32, out: &mut [f32]) {
    if width < 0.5 {
        for v in out.iter_mut() {
            *v = rng.sample(StandardNormal);
        }
        return;
    }
    let half = (3.0 * width).ceil() as usize;
    let kernel: Vec<f64> = (0..=2 * half)
        .map(|i| {
            let d = i as f64 - half as f64;
            (-0.5 * d * d / (width as f64 * width as f64)).exp()
        })
        .collect();
    let norm = kernel.iter().map(|k| k * k).sum::<f64>().sqrt();
    let white: Vec<f64> = (0..out.len() + 2 * half)
        .map(|_| rng.sample::<f64, _>(StandardNormal))
        .collect();
    for (t, v) in out.iter_mut().enumerate() {
        let s: f64 = kernel.iter().zip(&white[t..]).map(|(k, w)| k * w).sum();
        *v = (s / norm) as f32;
    }
}

/// Linear resampling of `n` time-major frames of `c` curves onto `m` frames, first and
/// last frames kept: a uniform change of tempo.
fn resample(values: &[f32], n: usize, c: usize, m: usize) -> Vec<f32> {
    if m == n {
        return values.to_vec();
    }
    let mut out = Vec::with_capacity(m * c);
    for t in 0..m {
        let u = if m > 1 {
            t as f64 * (n - 1) as f64 / (m - 1) as f64
        } else {
            0.0
        };
        let i = (u.floor() as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        let a = (u - i as f64) as f32;
        for k in 0..c {
            out.push(values[i * c + k] * (1.0 - a) + values[j * c + k] * a);
        }
    }
    out
}

#[cfg(test)]
mod tests;
