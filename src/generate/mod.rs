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
            relative: if model.features.relative_positions {
                (0..model.curves())
                    .filter(|&k| {
                        model.feature_names[k]
                            .to_ascii_lowercase()
                            .ends_with("position")
                    })
                    .collect()
            } else {
                Vec::new()
            },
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
        self.clamp(&mut aligned, &mean);
        let frames = match (
            self.config.frames,
            g.member_frames.iter().min(),
            g.member_frames.iter().max(),
        ) {
            (Some(f), _, _) => f,
            (None, Some(&lo), Some(&hi)) => rng.gen_range(lo..=hi).max(2),
            _ => n.max(2),
        };
        let timed = resample(&aligned, n, c, frames);
        let values = self.inverse.raw(&timed, frames);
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

    /// Keeps every value inside its feature curve's training range: no value beyond what
    /// the training clips reached. The ranges hold features in the map's hemisphere
    /// (`w ≥ 0`) while a take's quaternions follow `mean`'s (the Gaussians' means,
    /// continuous along time), so each quaternion is compared in the map's hemisphere and
    /// then turned into the hemisphere of the mean's at its frame. Not back to the one it
    /// was drawn in: a deviation that carried `w` across 0 would come back as the far side
    /// of the sphere from its neighbours, and resampling between the two spins the joint
    /// the long way round (a knee bent backwards for a frame or two on Bandai's `run`).
    fn clamp(&self, aligned: &mut [f32], mean: &[f32]) {
        let ranges = &self.model.feature_ranges;
        if ranges.is_empty() {
            return;
        }
        let c = ranges.len();
        for (f, mu) in aligned.chunks_exact_mut(c).zip(mean.chunks_exact(c)) {
            for &b in &self.blocks {
                if f[b] < 0.0 {
                    negate4(&mut f[b..]);
                }
            }
            let clamp = |f: &mut [f32]| {
                for (v, &[lo, hi]) in f.iter_mut().zip(ranges) {
                    *v = v.clamp(lo, hi);
                }
            };
            clamp(f);
            // A clamped quaternion is no longer of the map's length, and the inverse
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
                clamp(f);
            }
            for &b in &self.blocks {
                if describe::dot4(&f[b..], &mu[b..]) < 0.0 {
                    negate4(&mut f[b..]);
                }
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
