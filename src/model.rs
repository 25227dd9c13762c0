//! The model file: a set of generic models (§4.2 of the paper) as JSON.
//!
//! One [`Model`] holds everything a classifier needs, so a model file alone labels
//! motion: the raw channels the input must provide (by name), the feature map that
//! turns them into curves, the warp configuration, per-curve joint weights, and one
//! [`GenericModel`] per cluster (prototype curves, Gaussian means and variances per
//! parameter, prior, cost gate and score threshold, class label). Training metadata
//! says where it came from.
//!
//! [`Model::load`] validates everything a hand edit, a truncated copy or a newer
//! program could break and names what is wrong and where (`clusters[2].variance[17]
//! is NaN`). [`Model::save`] writes a temporary file next to the target and renames it,
//! so a daemon watching the file never reads half a model.

use crate::features::{FeatureConfig, FeatureMap};
use crate::warp::WarpConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The model file format this build writes. Version 2 added [`Model::accept`], the learned
/// acceptance rule of spotting; version 1 files still load, without one (they spot with
/// their gates only). Version 3 added what `motionwarp generate` needs: [`Model::skeleton`],
/// [`Model::feature_ranges`], [`GenericModel::member_frames`] and
/// [`GenericModel::deviation_time`]; older files load without them (generation then asks
/// for `--skeleton`, keeps the prototype's length and a default time scale). Version 3 also
/// added [`Model::density`], the likelihood scored along the warping path; older files
/// score the likelihood as they were trained to.
/// The same version added [`Model::rescore`], the discriminative layer, and
/// `features.relative_positions`; older files decide by the nearest prototype, with raw
/// positions. Version 4 added [`Model::learned_weights`], which joint weights were learned
/// (older files load without it: their weights were all given), and
/// [`Model::position_unit`], the training clips' position unit (older files take input
/// positions as they come), and [`GenericModel::score_variance`], the likelihood's own
/// (tied, cross-style floored) variances (older files score with `variance`). Version 5
/// added [`GenericModel::draw`], what `generate` draws from when it is not `mean` and
/// `variance` (older files draw from those, as before). Version 6 added
/// [`Model::channel_ranges`], each raw channel's range over the training clips, which
/// generated takes are kept in, and [`Draw::start`], where a cluster's members started
/// (older files generate without the channel limit, and takes of their relative-position
/// models start at the channels' training means), and [`Model::max_turns`], how far any
/// training clip turns each joint in one frame. Version 7 added
/// [`crate::accept::AcceptRule::rest_scale`], the stillness threshold the rule was learned
/// with, and its inner-fold F1 (older rules cut at the configured threshold, as before).
/// Version 8 added the step-rate cues of the discriminative layer
/// ([`crate::rescore::Rescorer::cues`], [`crate::cadence`]); older layers read the costs
/// alone and decide as before. It also added [`crate::accept::AcceptRule::lead_in`], the
/// lead-in retry the rule was learned with; older rules spot without the retry, as they
/// were learned.
pub const SCHEMA_VERSION: u32 = 8;

/// The oldest model file format this build reads.
pub const OLDEST_SCHEMA_VERSION: u32 = 1;

/// Shortest `frame_time` a model may have (10 kHz): the recogniser derives its hop, settle and
/// ring sizes from it, and a tiny one (1e-45 s) makes them overflow.
pub const MIN_FRAME_TIME: f32 = 1e-4;
/// Longest `frame_time` a model may have (one frame per 10 s).
pub const MAX_FRAME_TIME: f32 = 10.0;
/// Most raw channels a model may take (a skeleton of ~1,300 joints of three rotations).
pub const MAX_CHANNELS: usize = 4096;
/// Most frames a prototype may have (83 s at 120 fps): windows, rings and warp scratch are
/// sized from it.
pub const MAX_PROTOTYPE_FRAMES: usize = 10_000;

/// What a candidate's score is (see [`crate::classify`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Scoring {
    /// The paper's θ: log prior plus the joint-weighted Gaussian log-likelihood of the
    /// warped candidate, per weighted parameter; rejected below the learned threshold.
    #[default]
    Likelihood,
    /// Minus the normalised warp cost onto the prototype (nearest prototype); the cost
    /// gate is the only rejection.
    Cost,
}

/// The density of one parameter (a frame of one curve of a generic model) around its
/// mean, with the parameter's variance `v`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Density {
    /// The paper's Gaussian `N(μ, v)`.
    Gaussian,
    /// Laplace with the same variance (scale `b = √(v/2)`): a deviation costs in
    /// proportion to its size, not its square, so a few joints a style moves differently
    /// cannot outvote the rest.
    Laplace,
    /// Student-t with `nu` degrees of freedom and scale `√v`: Gaussian near the mean,
    /// logarithmic far from it.
    StudentT {
        /// Degrees of freedom (> 0).
        nu: f32,
    },
}

impl Density {
    /// What a deviation of `z2 = d²/v` costs: `−2 ×` the log-density up to its
    /// normaliser ([`Density::log_norm`]): `z²` (Gaussian), `2√(2z²)` (Laplace),
    /// `(ν+1)·ln(1 + z²/ν)` (Student-t). Training's thresholds and the classifier share
    /// it, so a threshold means what the score it is compared with means.
    #[inline]
    pub fn penalty(self, z2: f32) -> f32 {
        match self {
            Density::Gaussian => z2,
            Density::Laplace => 2.0 * (2.0 * z2).sqrt(),
            Density::StudentT { nu } => (nu + 1.0) * (z2 / nu).ln_1p(),
        }
    }

    /// The log of the density's normaliser for variance `v`: `−½ ln 2πv` (Gaussian, and
    /// the Student-t, whose constant in `ν` is the same for every parameter and cancels),
    /// `−½ ln 2v` (Laplace, `−ln 2b`).
    pub fn log_norm(self, v: f64) -> f64 {
        match self {
            Density::Gaussian | Density::StudentT { .. } => {
                -0.5 * (2.0 * std::f64::consts::PI * v).ln()
            }
            Density::Laplace => -0.5 * (2.0 * v).ln(),
        }
    }
}

/// A trained model: generic models plus what is needed to apply them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// File format version, [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Raw input channels (`Joint.Channel`), in the order [`crate::classify::Classifier::classify`]
    /// expects them in a frame.
    pub channels: Vec<String>,
    /// How raw channels become feature curves.
    pub features: FeatureConfig,
    /// Names of the feature curves (derived from `features` and `channels`; stored so
    /// a mismatch between the program's feature map and the file is caught on load).
    pub feature_names: Vec<String>,
    /// Seconds per frame of the training clips.
    pub frame_time: f32,
    /// Measure, band and warping mode.
    pub warp: WarpConfig,
    /// How candidates are scored (files without the field: the paper's likelihood).
    #[serde(default)]
    pub scoring: Scoring,
    /// Weight of each feature curve (its joint's weight `w_l`), used both in the warp
    /// cost and as exponents of the likelihood.
    pub weights: Vec<f32>,
    /// The density of every parameter under [`Scoring::Likelihood`], scored along the
    /// warping path and normalised like the warp cost (see [`crate::classify`]). `None`
    /// (files before version 3): the Gaussian of the warped candidate per prototype
    /// parameter, the scoring those files' thresholds were learned for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<Density>,
    /// The generic models.
    pub clusters: Vec<GenericModel>,
    /// Where the model came from.
    pub training: TrainingInfo,
    /// The learned acceptance rule of spotting ([`crate::accept`]); `None` in models
    /// trained without it and in version 1 files: spotting then uses the gates alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accept: Option<crate::accept::AcceptRule>,
    /// The training clips' BVH hierarchy, so new clips can be written
    /// ([`crate::generate`]); `None` in models from before version 3 and in models
    /// trained from motions without a file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<SkeletonSpec>,
    /// Per feature curve, `[min, max]` over the training clips: the ranges generated takes
    /// are kept in; empty in models from before version 3.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub feature_ranges: Vec<[f32; 2]>,
    /// Per raw channel (as [`Model::channels`]), `[min, max]` over the training clips as
    /// the loader reads them (rotations unwrapped along time): the joint ranges generated
    /// takes are kept in, channel by channel, as a BVH file holds them; empty in models
    /// from before version 6.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub channel_ranges: Vec<[f32; 2]>,
    /// Per quaternion joint of the features (each `Joint.qw` followed by its `qx`, `qy`,
    /// `qz`, in feature order), the largest angle, degrees, any training clip turns it by
    /// from one frame to the next: how fast a generated take may turn it. Empty in
    /// models from before version 6 and in models without quaternion features.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub max_turns: Vec<f32>,
    /// The learned discriminative layer over the classes' nearest costs
    /// ([`crate::rescore`]); `None` in models trained without it and in older files: the
    /// nearest prototype then decides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rescore: Option<crate::rescore::Rescorer>,
    /// Which joint weights `w_l` were learned from the training clips
    /// ([`crate::train::joint_weights`]) rather than given; the weights in use are
    /// [`Model::weights`]. `None` in models trained without learning them and in files
    /// before version 4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learned_weights: Option<crate::train::LearnedWeights>,
    /// What 1.0 of a position channel meant in the training clips (`train --position-unit`;
    /// BVH has no unit header). `None` in files before version 4 and in models trained
    /// from motions without one: input positions are then taken as they come, and
    /// `serve --position-unit` asks for a retrained model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_unit: Option<crate::units::PositionUnit>,
}

/// A BVH hierarchy as the model file keeps it: joints (offsets, channel layout, end
/// sites) and each channel's value at rest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkeletonSpec {
    /// The joints in file order, root first, parents before children.
    pub joints: Vec<JointSpec>,
    /// One value per channel of the hierarchy (frame order): the training clips' mean,
    /// written for the channels the model does not describe (for example the root
    /// position of a rotations-only model), so a new clip stands where the takes stood.
    pub rest: Vec<f32>,
}

/// One joint of a [`SkeletonSpec`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointSpec {
    /// The joint's name.
    pub name: String,
    /// Index of the parent joint; `None` for the root.
    pub parent: Option<usize>,
    /// Offset from the parent, file units.
    pub offset: [f32; 3],
    /// Channel names in file order (`Zrotation`, `Xposition`, …): the rotation channels'
    /// order is the joint's Euler order.
    pub channels: Vec<String>,
    /// The `End Site` offset of a leaf joint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_site: Option<[f32; 3]>,
}

impl SkeletonSpec {
    /// The spec of `skeleton`, with `rest` one value per channel.
    ///
    /// # Panics
    /// When `rest` does not have one value per channel.
    pub fn new(skeleton: &crate::bvh::Skeleton, rest: Vec<f32>) -> SkeletonSpec {
        assert_eq!(
            rest.len(),
            skeleton.channel_count(),
            "one rest value per channel"
        );
        SkeletonSpec {
            joints: skeleton
                .joints()
                .iter()
                .map(|j| JointSpec {
                    name: j.name.clone(),
                    parent: j.parent,
                    offset: j.offset,
                    channels: j.channels.iter().map(|c| c.name().to_string()).collect(),
                    end_site: j.end_site,
                })
                .collect(),
            rest,
        }
    }

    /// The hierarchy as a [`crate::bvh::Skeleton`], or what is wrong with it.
    pub fn skeleton(&self) -> Result<crate::bvh::Skeleton, String> {
        if self.joints.is_empty() {
            return Err("skeleton.joints is empty".into());
        }
        let mut joints = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            match j.parent {
                None if i > 0 => {
                    return Err(format!(
                        "skeleton.joints[{i}] has no parent (only the first joint is the root)"
                    ))
                }
                Some(p) if p >= i => {
                    return Err(format!(
                        "skeleton.joints[{i}].parent is {p} (must be an earlier joint)"
                    ))
                }
                _ => {}
            }
            let mut channels = Vec::with_capacity(j.channels.len());
            for (k, c) in j.channels.iter().enumerate() {
                channels.push(crate::bvh::ChannelKind::parse(c).ok_or_else(|| {
                    format!("skeleton.joints[{i}].channels[{k}] is `{c}` (not a BVH channel)")
                })?);
            }
            check_finite(&format!("skeleton.joints[{i}].offset"), &j.offset)?;
            if let Some(e) = &j.end_site {
                check_finite(&format!("skeleton.joints[{i}].end_site"), e)?;
            }
            joints.push(crate::bvh::Joint {
                name: j.name.clone(),
                parent: j.parent,
                offset: j.offset,
                channels,
                end_site: j.end_site,
            });
        }
        let sk = crate::bvh::Skeleton::new(joints);
        if self.rest.len() != sk.channel_count() {
            return Err(format!(
                "skeleton.rest has {} values, expected one per channel ({})",
                self.rest.len(),
                sk.channel_count()
            ));
        }
        check_finite("skeleton.rest", &self.rest)?;
        Ok(sk)
    }
}

/// One cluster's generic model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenericModel {
    /// Class label (`cluster-<k>` when trained without labels).
    pub label: String,
    /// Prior probability `P(G_i)`.
    pub prior: f32,
    /// Frames of the prototype; every parameter array is `frames × feature_names.len()`.
    pub frames: usize,
    /// The medoid's feature curves, time-major: what candidates are warped onto.
    pub prototype: Vec<f32>,
    /// Per-parameter mean of the members warped onto the prototype.
    pub mean: Vec<f32>,
    /// Per-parameter unbiased variance of the members (floored): how the cluster's takes
    /// vary, what `generate` draws from.
    pub variance: Vec<f32>,
    /// The variances the likelihood scores with, when they are not `variance`: one per
    /// feature curve (tied variances, floored by the cross-style spread) or one per
    /// parameter (cross-floored only); empty (files before version 4, or neither
    /// setting): `variance`. Kept apart because a few takes of one style vary far less
    /// than a style never seen does, while generation must vary as the takes did.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub score_variance: Vec<f32>,
    /// Cost gate `τ_i`: a candidate is considered only when its normalised warp cost
    /// onto the prototype is at most this.
    pub cost_gate: f32,
    /// Score threshold: a winning candidate with a lower score is rejected.
    pub score_threshold: f32,
    /// The prototype's motion energy, its weighted path length in feature space
    /// ([`crate::features::path_length`]); 0 in models from before the energy gate.
    #[serde(default)]
    pub energy: f32,
    /// Energy gate: a winning candidate whose energy over [`GenericModel::energy`] lies
    /// outside `[lo, hi]` is rejected (rest, or half a gesture, moves far less than a
    /// whole one). `[0, f32::MAX]` (the default for older models) is no gate.
    #[serde(default = "no_energy_gate")]
    pub energy_range: [f32; 2],
    /// Directness gate: a winning candidate whose [`crate::features::directness`] exceeds
    /// this is rejected (a transition from one posture to another, not a gesture).
    /// `f32::MAX` (the default for older models) is no gate.
    #[serde(default = "no_directness_gate")]
    pub directness_max: f32,
    /// Number of training clips in the cluster.
    pub members: usize,
    /// The prototype's source clip.
    pub prototype_source: String,
    /// The members' source clips.
    pub member_sources: Vec<String>,
    /// Frames of each member (as `member_sources`), the tempo range generation draws
    /// from; empty in models from before version 3.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub member_frames: Vec<usize>,
    /// Time scale, seconds, of the members' deviations from the mean (from their lag-1
    /// autocorrelation): how smooth generated deviations are; `None` in models from
    /// before version 3 and for clusters of one member.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deviation_time: Option<f32>,
    /// What `generate` draws this cluster's takes from where it is not `mean` and
    /// `variance` (added by `generate::describe`); `None` in models from before version
    /// 5 and where both are as trained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub draw: Option<Draw>,
}

/// A cluster's Gaussians as `generate` draws from them, where they differ from the
/// trained ones ([`GenericModel::draw_mean`], [`GenericModel::draw_variance`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Draw {
    /// The parameters (`frame × curves + curve`, increasing) whose mean and variance are
    /// those of the members with every joint's quaternion turned into the prototype's
    /// hemisphere first: q and −q are one rotation, and averaged as they come, a joint
    /// near 180° averages to no rotation at all. Only where a member was turned, so the
    /// file stays small.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub aligned: Vec<u32>,
    /// The aligned members' mean at each of `aligned`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mean: Vec<f32>,
    /// The aligned members' variance at each of `aligned`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub variance: Vec<f32>,
    /// Per feature curve, the time scale, seconds, of the members' deviations on that
    /// curve (as [`GenericModel::deviation_time`], which pools every curve): a curve
    /// whose deviations are a slow drift gets slow noise even where other curves jitter.
    /// Empty: `deviation_time` for every curve.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub times: Vec<f32>,
    /// What every variance is multiplied by, for clusters of few members: so that a
    /// take is expected as far from its nearest member as the closest two members are
    /// from each other (see `generate`'s docs); `None`: 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f32>,
    /// Per feature curve, the members' mean value of its raw channel at their first frame,
    /// for the position curves the feature map makes relative to the first frame (0 for
    /// the other curves): where a take of this cluster starts. Empty in models from
    /// before version 6 and in models without relative positions.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub start: Vec<f32>,
}

impl GenericModel {
    /// The per-parameter means `generate` draws around: `mean`, with [`Draw::mean`] at
    /// [`Draw::aligned`].
    pub fn draw_mean(&self) -> std::borrow::Cow<'_, [f32]> {
        use std::borrow::Cow;
        match &self.draw {
            Some(d) if !d.aligned.is_empty() => {
                let mut m = self.mean.clone();
                for (&q, &v) in d.aligned.iter().zip(&d.mean) {
                    m[q as usize] = v;
                }
                Cow::Owned(m)
            }
            _ => Cow::Borrowed(&self.mean),
        }
    }

    /// The per-parameter variances `generate` draws with: `variance`, with
    /// [`Draw::variance`] at [`Draw::aligned`], times [`Draw::scale`].
    pub fn draw_variance(&self) -> std::borrow::Cow<'_, [f32]> {
        use std::borrow::Cow;
        let Some(d) = &self.draw else {
            return Cow::Borrowed(&self.variance);
        };
        if d.aligned.is_empty() && d.scale.is_none() {
            return Cow::Borrowed(&self.variance);
        }
        let mut v = self.variance.clone();
        for (&q, &x) in d.aligned.iter().zip(&d.variance) {
            v[q as usize] = x;
        }
        if let Some(k) = d.scale {
            v.iter_mut().for_each(|x| *x *= k);
        }
        Cow::Owned(v)
    }

    /// The per-parameter variances the likelihood scores with ([`GenericModel::score_variance`]
    /// spread over the frames, or `variance`), for a model of `curves` feature curves.
    pub fn scoring_variance(&self, curves: usize) -> Vec<f32> {
        Self::expand_score_variance(&self.score_variance, &self.variance, curves)
    }

    /// [`GenericModel::scoring_variance`] from the two fields.
    pub(crate) fn expand_score_variance(
        score: &[f32],
        variance: &[f32],
        curves: usize,
    ) -> Vec<f32> {
        if score.is_empty() {
            variance.to_vec()
        } else if score.len() == curves && variance.len() != curves {
            (0..variance.len()).map(|q| score[q % curves]).collect()
        } else {
            score.to_vec()
        }
    }
}

fn no_energy_gate() -> [f32; 2] {
    [0.0, f32::MAX]
}

fn no_directness_gate() -> f32 {
    f32::MAX
}

/// How the model was trained.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainingInfo {
    /// motionwarp version that trained it.
    pub program: String,
    /// UTC time of training (RFC 3339), if the caller set it.
    pub created: String,
    /// Training clips.
    pub clips: usize,
    /// Training files (or other sources).
    pub files: Vec<String>,
    /// The `D_max` used in each clustered group (one per label, or one without labels).
    pub dmax: Vec<DmaxInfo>,
    /// Training settings that are not part of applying the model (margins, floors).
    pub settings: serde_json::Value,
}

/// The `D_max` of one clustered group (one label, or every clip without labels).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DmaxInfo {
    /// The label (`None` without labels).
    pub label: Option<String>,
    /// Clips in the group.
    pub clips: usize,
    /// The threshold used.
    pub dmax: f32,
    /// Whether it was chosen automatically (largest jump) or given.
    pub auto: bool,
    /// Clusters it produced.
    pub clusters: usize,
    /// Every merge distance of the group's dendrogram, in merge order.
    pub merge_distances: Vec<f32>,
    /// The average-linkage distance (between the two merged groups only) of every merge.
    #[serde(default)]
    pub merge_between: Vec<f32>,
}

/// Why a model could not be read, written or used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read or written.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (in the message, so not also a `source`).
        error: std::io::Error,
    },
    /// The file is not valid JSON or does not have the model's fields.
    #[error("{path}: not a valid model file: {message} (a truncated or hand-edited file? retrain or restore it)")]
    Parse {
        /// The file.
        path: PathBuf,
        /// serde's message, with line and column.
        message: String,
    },
    /// The file is from an incompatible format version.
    #[error("{path}: model schema_version {found} is not supported (this motionwarp reads versions {OLDEST_SCHEMA_VERSION} to {SCHEMA_VERSION}); retrain the model with this version")]
    Version {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: u32,
    },
    /// The fields parse but do not make a usable model.
    #[error("{path}: invalid model: {message}")]
    Invalid {
        /// The file (`<memory>` for a model that was never saved).
        path: PathBuf,
        /// What is wrong and where.
        message: String,
    },
}

#[derive(Deserialize)]
struct VersionProbe {
    schema_version: Option<u32>,
}

/// `ranges` is empty or one finite `[lo, hi]` with `lo ≤ hi` per `what` (`n` of them).
fn check_ranges(field: &str, ranges: &[[f32; 2]], n: usize, what: &str) -> Result<(), String> {
    if ranges.is_empty() {
        return Ok(());
    }
    if ranges.len() != n {
        return Err(format!(
            "`{field}` has {} entries, expected one per {what} ({n})",
            ranges.len()
        ));
    }
    if let Some(k) = ranges
        .iter()
        .position(|&[lo, hi]| !(lo.is_finite() && hi.is_finite() && lo <= hi))
    {
        let [lo, hi] = ranges[k];
        return Err(format!(
            "{field}[{k}] is [{lo}, {hi}] (must be finite, lo ≤ hi)"
        ));
    }
    Ok(())
}

/// Every value of `v` finite and not negative; else which one is not.
fn check_non_negative(what: &str, v: &[f32]) -> Result<(), String> {
    match v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
        Some(k) => Err(format!("{what}[{k}] is {} (must be finite, ≥ 0)", v[k])),
        None => Ok(()),
    }
}

fn check_finite(what: &str, v: &[f32]) -> Result<(), String> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(k) => Err(format!("{what}[{k}] is {} (must be finite)", v[k])),
        None => Ok(()),
    }
}

impl Model {
    /// Number of feature curves.
    pub fn curves(&self) -> usize {
        self.feature_names.len()
    }

    /// The class labels, one per cluster.
    pub fn labels(&self) -> impl Iterator<Item = &str> {
        self.clusters.iter().map(|c| c.label.as_str())
    }

    /// Reads and validates a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| ModelError::Io {
            path: path.to_owned(),
            error,
        })?;
        Self::from_json(&text, path)
    }

    /// Parses and validates a model from JSON text; `path` is only used in messages.
    pub fn from_json(text: &str, path: &Path) -> Result<Model, ModelError> {
        let parse = |e: serde_json::Error| ModelError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        };
        // The version first, so a newer file gets "unsupported version" instead of
        // whatever field it happens to lack.
        let probe: VersionProbe = serde_json::from_str(text).map_err(parse)?;
        match probe.schema_version {
            Some(v) if (OLDEST_SCHEMA_VERSION..=SCHEMA_VERSION).contains(&v) => {}
            Some(found) => {
                return Err(ModelError::Version {
                    path: path.to_owned(),
                    found,
                })
            }
            None => {
                return Err(ModelError::Parse {
                    path: path.to_owned(),
                    message: "missing field `schema_version`".into(),
                })
            }
        }
        let model: Model = serde_json::from_str(text).map_err(parse)?;
        model.validate().map_err(|message| ModelError::Invalid {
            path: path.to_owned(),
            message,
        })?;
        Ok(model)
    }

    /// Checks every invariant a classifier relies on; the message says what and where.
    pub fn validate(&self) -> Result<(), String> {
        if !(OLDEST_SCHEMA_VERSION..=SCHEMA_VERSION).contains(&self.schema_version) {
            return Err(format!(
                "schema_version is {}, expected {OLDEST_SCHEMA_VERSION} to {SCHEMA_VERSION}",
                self.schema_version
            ));
        }
        if let Some(rule) = &self.accept {
            rule.validate()?;
        }
        if let Some(r) = &self.rescore {
            let labels: Vec<String> = self.clusters.iter().map(|c| c.label.clone()).collect();
            r.validate(&labels)?;
            if !r.cues.is_empty() && crate::features::root_height(&self.feature_names).is_none() {
                return Err(crate::rescore::NEEDS_HEIGHT.into());
            }
        }
        if let Some(w) = &self.learned_weights {
            w.validate()?;
        }
        if let Some(Density::StudentT { nu }) = self.density {
            if !(nu.is_finite() && nu > 0.0) {
                return Err(format!("density: nu must be a positive number, got {nu}"));
            }
        }
        if let Some(spec) = &self.skeleton {
            let sk = spec.skeleton()?;
            let have: std::collections::HashSet<String> = sk.channel_names().into_iter().collect();
            if let Some(c) = self.channels.iter().find(|c| !have.contains(*c)) {
                return Err(format!("channel `{c}` is not in `skeleton`"));
            }
        }
        if self.channels.is_empty() {
            return Err("`channels` is empty".into());
        }
        if self.channels.len() > MAX_CHANNELS {
            return Err(format!(
                "`channels` has {} names (at most {MAX_CHANNELS})",
                self.channels.len()
            ));
        }
        let map = FeatureMap::new(&self.features, &self.channels)
            .map_err(|e| format!("`features` do not fit `channels`: {e}"))?;
        if map.names() != self.feature_names.as_slice() {
            return Err(format!(
                "`feature_names` ({} curves) differ from what `features` makes of `channels` ({} curves)",
                self.feature_names.len(),
                map.names().len()
            ));
        }
        if !(self.frame_time.is_finite()
            && (MIN_FRAME_TIME..=MAX_FRAME_TIME).contains(&self.frame_time))
        {
            return Err(format!(
                "frame_time is {} (must be between {MIN_FRAME_TIME} and {MAX_FRAME_TIME} seconds)",
                self.frame_time
            ));
        }
        let c = self.curves();
        check_ranges("feature_ranges", &self.feature_ranges, c, "feature curve")?;
        check_ranges(
            "channel_ranges",
            &self.channel_ranges,
            self.channels.len(),
            "channel",
        )?;
        check_non_negative("max_turns", &self.max_turns)?;
        if self.weights.len() != c {
            return Err(format!(
                "`weights` has {} entries, expected one per feature curve ({c})",
                self.weights.len()
            ));
        }
        check_finite("weights", &self.weights)?;
        if let Some(k) = self.weights.iter().position(|&w| w < 0.0) {
            return Err(format!("weights[{k}] is negative"));
        }
        if self.clusters.is_empty() {
            return Err("`clusters` is empty: the model has nothing to classify with".into());
        }
        for (i, g) in self.clusters.iter().enumerate() {
            let at = |f: &str| format!("clusters[{i}].{f}");
            if g.frames == 0 {
                return Err(format!("{} is 0", at("frames")));
            }
            if g.frames > MAX_PROTOTYPE_FRAMES {
                return Err(format!(
                    "{} is {} (at most {MAX_PROTOTYPE_FRAMES})",
                    at("frames"),
                    g.frames
                ));
            }
            // Cannot overflow after the two bounds above; checked anyway, so a change of
            // either bound cannot let `frames × curves` wrap to a stored length.
            let Some(want) = g.frames.checked_mul(c) else {
                return Err(format!("{} × curves overflows", at("frames")));
            };
            for (name, v) in [
                ("prototype", &g.prototype),
                ("mean", &g.mean),
                ("variance", &g.variance),
            ] {
                if v.len() != want {
                    return Err(format!(
                        "{} has {} values, expected frames × curves = {} × {c} = {want}",
                        at(name),
                        v.len(),
                        g.frames
                    ));
                }
                check_finite(&at(name), v)?;
            }
            if let Some(k) = g.variance.iter().position(|&v| v <= 0.0) {
                return Err(format!(
                    "{}[{k}] is {} (must be > 0)",
                    at("variance"),
                    g.variance[k]
                ));
            }
            let sv = &g.score_variance;
            if !sv.is_empty() {
                if sv.len() != c && sv.len() != want {
                    return Err(format!(
                        "{} has {} values, expected one per curve ({c}) or frames × curves ({want})",
                        at("score_variance"),
                        sv.len()
                    ));
                }
                check_finite(&at("score_variance"), sv)?;
                if let Some(k) = sv.iter().position(|&v| v <= 0.0) {
                    return Err(format!(
                        "{}[{k}] is {} (must be > 0)",
                        at("score_variance"),
                        sv[k]
                    ));
                }
            }
            if !(g.prior.is_finite() && g.prior > 0.0 && g.prior <= 1.0) {
                return Err(format!(
                    "{} is {} (must be in (0, 1])",
                    at("prior"),
                    g.prior
                ));
            }
            if g.cost_gate.is_nan() || g.cost_gate < 0.0 {
                return Err(format!(
                    "{} is {} (must be ≥ 0)",
                    at("cost_gate"),
                    g.cost_gate
                ));
            }
            if g.score_threshold.is_nan() {
                return Err(format!("{} is NaN", at("score_threshold")));
            }
            if !(g.energy.is_finite() && g.energy >= 0.0) {
                return Err(format!("{} is {} (must be ≥ 0)", at("energy"), g.energy));
            }
            if g.directness_max.is_nan() || g.directness_max < 0.0 {
                return Err(format!(
                    "{} is {} (must be ≥ 0)",
                    at("directness_max"),
                    g.directness_max
                ));
            }
            if !g.member_frames.is_empty() {
                if g.member_frames.len() != g.members {
                    return Err(format!(
                        "{} has {} entries, expected one per member ({})",
                        at("member_frames"),
                        g.member_frames.len(),
                        g.members
                    ));
                }
                if let Some(k) = g
                    .member_frames
                    .iter()
                    .position(|&n| n == 0 || n > MAX_PROTOTYPE_FRAMES)
                {
                    return Err(format!(
                        "{}[{k}] is {} (must be 1 to {MAX_PROTOTYPE_FRAMES})",
                        at("member_frames"),
                        g.member_frames[k]
                    ));
                }
            }
            if let Some(d) = g.deviation_time {
                if !(d.is_finite() && d >= 0.0) {
                    return Err(format!("{} is {d} (must be ≥ 0)", at("deviation_time")));
                }
            }
            if let Some(d) = &g.draw {
                for (name, v) in [("draw.mean", &d.mean), ("draw.variance", &d.variance)] {
                    if v.len() != d.aligned.len() {
                        return Err(format!(
                            "{} has {} values, expected one per entry of draw.aligned ({})",
                            at(name),
                            v.len(),
                            d.aligned.len()
                        ));
                    }
                }
                let params = g.mean.len();
                if let Some(k) = (0..d.aligned.len()).find(|&k| {
                    d.aligned[k] as usize >= params || (k > 0 && d.aligned[k] <= d.aligned[k - 1])
                }) {
                    return Err(format!(
                        "{}[{k}] is {} (must increase, below {params}: frames × curves)",
                        at("draw.aligned"),
                        d.aligned[k]
                    ));
                }
                for (name, v) in [("draw.times", &d.times), ("draw.start", &d.start)] {
                    if !v.is_empty() && v.len() != self.curves() {
                        return Err(format!(
                            "{} has {} values, expected one per feature curve ({})",
                            at(name),
                            v.len(),
                            self.curves()
                        ));
                    }
                }
                check_non_negative(&at("draw.times"), &d.times)?;
                check_finite(&at("draw.start"), &d.start)?;
                if let Some(k) = d.scale {
                    if !(k.is_finite() && k > 0.0) {
                        return Err(format!("{} is {k} (must be > 0)", at("draw.scale")));
                    }
                }
                check_finite(&at("draw.mean"), &d.mean)?;
                check_non_negative(&at("draw.variance"), &d.variance)?;
            }
            let [lo, hi] = g.energy_range;
            if !(lo >= 0.0 && lo <= hi) || hi.is_nan() {
                return Err(format!(
                    "{} is [{lo}, {hi}] (must be 0 ≤ lo ≤ hi)",
                    at("energy_range")
                ));
            }
        }
        Ok(())
    }

    /// Serialises to compact JSON (prototypes hold thousands of numbers).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a model always serialises")
    }

    /// Validates and writes the model atomically: a temporary file in the same folder,
    /// flushed to disk, then renamed over `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelError> {
        let path = path.as_ref();
        self.validate().map_err(|message| ModelError::Invalid {
            path: path.to_owned(),
            message,
        })?;
        let io = |error| ModelError::Io {
            path: path.to_owned(),
            error,
        };
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "model".into());
        let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
        let write = || -> std::io::Result<()> {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(self.to_json().as_bytes())?;
            f.write_all(b"\n")?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)
        };
        write().map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CORPUS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/corpus/model");

    fn load(name: &str) -> Result<Model, ModelError> {
        Model::load(Path::new(CORPUS).join(name))
    }

    #[test]
    fn corpus_models_that_crashed_are_refused_naming_file_and_field() {
        for (file, field) in [
            ("crash-frames-times-curves-wraps.json", "clusters[0].frames"),
            ("crash-frame-time-1e-45.json", "frame_time"),
        ] {
            let e = load(file).unwrap_err().to_string();
            assert!(e.contains(file) && e.contains(field), "{e}");
        }
        load("valid-one-cluster.json").expect("the base of the crash files is valid");
    }

    #[test]
    fn density_is_optional_round_trips_and_is_validated() {
        let base = load("valid-one-cluster.json").unwrap();
        assert_eq!(base.density, None, "files before version 3 have none");
        assert!(!serde_json::to_string(&base).unwrap().contains("density"));
        for d in [
            Density::Gaussian,
            Density::Laplace,
            Density::StudentT { nu: 4.0 },
        ] {
            let mut m = base.clone();
            m.density = Some(d);
            let text = serde_json::to_string(&m).unwrap();
            let back = Model::from_json(&text, Path::new("m.json")).unwrap();
            assert_eq!(back.density, Some(d));
        }
        let mut m = base.clone();
        m.density = Some(Density::StudentT { nu: 0.0 });
        assert!(m.validate().unwrap_err().contains("nu"));
    }

    #[test]
    fn score_variance_is_optional_round_trips_spreads_and_is_validated() {
        let base = load("valid-one-cluster.json").unwrap();
        let g = &base.clusters[0];
        assert!(
            g.score_variance.is_empty(),
            "files before version 4 have none"
        );
        assert!(!serde_json::to_string(&base)
            .unwrap()
            .contains("score_variance"));
        let c = base.curves();
        assert_eq!(g.scoring_variance(c), g.variance, "without one: `variance`");
        let mut m = base.clone();
        m.clusters[0].score_variance = (0..c).map(|k| 1.0 + k as f32).collect();
        let back =
            Model::from_json(&serde_json::to_string(&m).unwrap(), Path::new("m.json")).unwrap();
        assert_eq!(
            back.clusters[0].score_variance,
            m.clusters[0].score_variance
        );
        // One per curve is spread over every frame.
        let spread = back.clusters[0].scoring_variance(c);
        assert_eq!(spread.len(), g.variance.len());
        for (q, &v) in spread.iter().enumerate() {
            assert_eq!(v, 1.0 + (q % c) as f32);
        }
        for (bad, what) in [
            (vec![1.0; c + 1], "values"),
            (
                {
                    let mut v = vec![1.0; c];
                    v[0] = 0.0;
                    v
                },
                "score_variance[0]",
            ),
            (
                {
                    let mut v = vec![1.0; c];
                    v[0] = f32::NAN;
                    v
                },
                "score_variance",
            ),
        ] {
            let mut m = base.clone();
            m.clusters[0].score_variance = bad;
            let e = m.validate().unwrap_err();
            assert!(
                e.contains("clusters[0].score_variance") && e.contains(what),
                "{e}"
            );
        }
    }

    #[test]
    fn density_penalties() {
        // Near the mean the Student-t is the Gaussian; far from it it grows like a log.
        let t = Density::StudentT { nu: 1e4 };
        assert!((t.penalty(2.0) - 2.0).abs() < 1e-3);
        let t5 = Density::StudentT { nu: 5.0 };
        assert!(t5.penalty(100.0) < Density::Gaussian.penalty(100.0) / 5.0);
        // Laplace of the same variance: 2|d|/b with b = √(v/2), so z² = 2 costs 4.
        assert!((Density::Laplace.penalty(2.0) - 4.0).abs() < 1e-6);
        assert_eq!(Density::Laplace.penalty(0.0), 0.0);
        // Normalisers: a wider density is lower everywhere.
        for d in [Density::Gaussian, Density::Laplace, t5] {
            assert!(d.log_norm(4.0) < d.log_norm(1.0), "{d:?}");
        }
    }

    #[test]
    fn size_fields_are_bounded() {
        let base = load("valid-one-cluster.json").unwrap();
        let mut m = base.clone();
        m.clusters[0].frames = MAX_PROTOTYPE_FRAMES + 1;
        assert!(m.validate().unwrap_err().contains("clusters[0].frames"));
        for t in [MIN_FRAME_TIME / 2.0, MAX_FRAME_TIME * 2.0, 0.0, f32::NAN] {
            let mut m = base.clone();
            m.frame_time = t;
            assert!(m.validate().unwrap_err().contains("frame_time"), "{t}");
        }
        let mut m = base.clone();
        m.channels = (0..=MAX_CHANNELS)
            .map(|i| format!("J{i}.Xrotation"))
            .collect();
        assert!(m.validate().unwrap_err().contains("channels"));
    }
}
