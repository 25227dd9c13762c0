//! What training is told ([`TrainConfig`], [`FitOptions`]) and what it reports
//! ([`FitStats`]).

use crate::features::FeatureConfig;
use crate::model::{Density, Scoring};
use crate::warp::WarpConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How priors `P(G_i)` are set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Priors {
    /// `1/K` for each of the `K` clusters (the paper's choice: the training set is a
    /// small sample of all motions, so its frequencies say little).
    #[default]
    Uniform,
    /// `N_i / N`: the share of training clips in the cluster.
    Frequency,
}

/// Everything [`fit`](super::fit) needs besides the clips. Start from [`TrainConfig::default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Measure, band and warping mode.
    pub warp: WarpConfig,
    /// Raw channels → feature curves.
    pub features: FeatureConfig,
    /// Raw channels to train on (`Joint.Channel`); `None`: every channel of the first
    /// clip. Every clip must have them all.
    pub channels: Option<Vec<String>>,
    /// Weight `w_l` per joint name (default 1): scales the joint's curves in the warp
    /// cost and is its exponent in the likelihood.
    pub joint_weights: BTreeMap<String, f32>,
    /// `D_max`; `None`: automatic (largest jump of the merge curve).
    pub dmax: Option<f32>,
    /// For the automatic `D_max`: the separation (mutual over inner average δ) at
    /// which two groups count as distinct (see [`crate::cluster::Dendrogram::auto_dmax`]).
    pub auto_dmax_ratio: f32,
    /// Prototypes per cluster: above 1, each cluster is split around this many medoids
    /// (k-medoids on δ, parts of at least two clips), and each part is a cluster of its
    /// own, so a class is covered by more prototypes (1: the paper's one medoid).
    pub medoids: usize,
    /// Priors.
    pub priors: Priors,
    /// How the classifier scores candidates.
    pub scoring: Scoring,
    /// Absolute variance floor (feature units squared).
    pub variance_floor: f32,
    /// Variance floor relative to the curve's pooled within-cluster variance.
    pub variance_floor_rel: f32,
    /// Shrinkage of each parameter's variance toward its curve's pooled within-cluster
    /// variance, `v ← (1−λ)·v + λ·pooled_c` (0: the paper's plain estimate). Small
    /// clusters estimate thousands of variances from a handful of clips; shrinking
    /// keeps the ones that came out small by chance from dominating the score.
    pub variance_shrink: f32,
    /// Cross-style variance floor: each parameter's variance is at least this × the
    /// cluster's cross-style variance of its curve, the mean squared deviation from the
    /// cluster's mean of the label's clips in *other* clusters (mostly other styles),
    /// warped onto the prototype with the same band (0: off). A cluster of a few takes
    /// of one style says how that style repeats itself, not how far another style lies;
    /// the other clusters of the label, all inside the training set, say that.
    pub variance_cross: f32,
    /// One variance for every parameter of every cluster: the pooled within-cluster
    /// variance over all curves (floored by `variance_floor`), instead of one per
    /// parameter. Per-parameter variances of clusters of a few takes of one style are
    /// far too sharp for a style never seen (see `docs/evaluation.md`).
    ///
    /// This and `variance_cross` shape only the variances the likelihood scores with
    /// ([`crate::model::GenericModel::score_variance`]); the members' own per-parameter
    /// variances, which `generate` draws from, are kept as they are.
    pub variance_tied: bool,
    /// The density of each parameter under likelihood scoring.
    pub density: Density,
    /// Cost gate = this × the largest member cost (with labels, floored by
    /// `cross_margin` × the label's cross-style costs, see the module docs).
    pub cost_margin: f32,
    /// Cost gate floor = this × the label's largest cross-style cost (see the module
    /// docs): estimated from only the training styles, so it needs more slack than the
    /// members' costs.
    pub cross_margin: f32,
    /// Energy gate: the accepted range of a candidate's energy over the prototype's is
    /// the range seen in training, divided and multiplied by this (≥ 1).
    pub energy_margin: f32,
    /// Directness gate = this × the most direct training clip of the cluster (≥ 1) …
    pub directness_margin: f32,
    /// … but never below this: a shift from one posture to another goes nearly straight
    /// (directness near 1), while a few training clips cannot say how directly a style
    /// never seen may perform a gesture.
    pub directness_floor: f32,
    /// Allowed mean squared z-score = this × the worst leave-one-out member …
    pub score_margin: f32,
    /// … plus this.
    pub score_slack: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            warp: WarpConfig::default(),
            features: FeatureConfig::default(),
            channels: None,
            joint_weights: BTreeMap::new(),
            dmax: None,
            auto_dmax_ratio: 1.6,
            medoids: 1,
            priors: Priors::Uniform,
            scoring: Scoring::Cost,
            variance_floor: 1e-3,
            variance_floor_rel: 0.05,
            variance_shrink: 0.0,
            variance_cross: 0.5,
            variance_tied: true,
            density: Density::Laplace,
            cost_margin: 1.5,
            cross_margin: 1.75,
            energy_margin: 4.0,
            directness_margin: 1.5,
            directness_floor: 0.6,
            score_margin: 2.0,
            score_slack: 2.0,
        }
    }
}

/// How [`fit_with`](super::fit_with) does its work, without changing what it computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FitOptions {
    /// Abandon warps of the cross-style nearest-prototype search that cannot beat the
    /// best so far (the model is the same bit for bit either way; off only to measure or
    /// test that).
    pub prune: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { prune: true }
    }
}

/// Wall-clock seconds of each step of [`fit_with`](super::fit_with).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct FitSeconds {
    /// Features of every clip.
    pub prepare: f64,
    /// The δ matrix.
    pub delta: f64,
    /// Agglomeration and the cut.
    pub cluster: f64,
    /// Prototypes, members warped onto them, Gaussians and leave-one-out scores.
    pub models: f64,
    /// The cross-style gate floors (nearest other-cluster prototype of every clip).
    pub cross: f64,
}

/// What [`fit_with`](super::fit_with) did: the work, its memory and where the time went.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct FitStats {
    /// Pairs of the δ matrix.
    pub pairs: usize,
    /// Warps the δ matrix took: two per pair, one for a pair of equal lengths.
    pub warps: usize,
    /// Bytes of the δ matrices (`4 · N(N−1)/2` without labels).
    pub delta_bytes: usize,
    /// Bytes of the largest group's agglomeration sums between groups (f32,
    /// `4 · n(n−1)/2`), held next to the δ matrices while that group clusters.
    pub cluster_bytes: usize,
    /// Prototypes the cross-style search had to compare clips with.
    pub cross_candidates: u64,
    /// Of those, the ones whose warp was abandoned (they could not be the nearest).
    pub cross_abandoned: u64,
    /// Seconds per step.
    pub seconds: FitSeconds,
}
