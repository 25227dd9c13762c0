//! Training: primitive motions → clusters → generic models (§4 of the paper).
//!
//! [`fit`] is pure (no I/O): it takes loaded clips, optional class labels and a
//! [`TrainConfig`], and returns a [`Model`] ready to save. The steps:
//!
//! 1. **Features.** Every clip's raw channels (picked by name, so clips may list them
//!    in any order or carry extra ones) go through the configured
//!    [`FeatureMap`]; the curves are joint-weighted in the warp cost.
//! 2. **δ matrix.** Whole-motion warping of every pair, on all cores (rayon). With
//!    labels only pairs inside a label are warped: clustering never crosses labels.
//!    Warping B onto A is not warping A onto B (the warped sequence differs, and a
//!    kernel may break ties or bands differently), so
//!    `δ(a, b) = ½ (c(a←b) + c(b←a)) / (n_a + n_b)`: the **mean** of both
//!    directions, because it uses both alignments (max would let one poor alignment
//!    decide, min would hide it), divided by `n_a + n_b` (the longest possible
//!    warping path), so clips of different lengths compare on a per-step scale. For
//!    clips of one length the division is a constant factor that leaves the
//!    clustering exactly the paper's. Memory: `N(N−1)/2` floats, filled in place row
//!    by row (no list of pairs); clustering holds as many f32 sums between groups next
//!    to it, so `N²` floats at the peak. Clustering averages every exact δ, so no lower bound
//!    can skip a pair; each one costs two full warps (one when both clips have the same
//!    length: then both directions cost the same bit for bit). Without labels 2,000 clips of
//!    ~72 frames × 68 curves (`motionwarp bench train`) are 2 million pairs, 147 CPU
//!    seconds: about two minutes on a shared 2-core machine.
//! 3. **Clustering** ([`crate::cluster`]): average-of-union agglomeration, stopping at
//!    `D_max`; without `dmax` it is chosen per clustered group, before the first merge
//!    of two groups that are clearly apart ([`crate::cluster::Dendrogram::auto_dmax`]).
//! 4. **Generic models.** Prototype = medoid; every member warped onto it
//!    ([`Warper::warp_into`], feature space); per parameter (frame × curve) the mean
//!    and the unbiased variance (eq. 7), floored at
//!    `max(variance_floor, variance_floor_rel · pooled_c)` where `pooled_c` is curve
//!    `c`'s pooled within-cluster variance. A singleton cluster has no variance of
//!    its own and takes the pooled one (floored), which is more honest than the bare
//!    floor (it would make one clip's model absurdly sharp).
//! 5. **Priors**: `1/K` ([`Priors::Uniform`], the paper's choice) or `N_i/N`.
//! 6. **Rejection**, learned from the training clips:
//!    - cost gate `τ_i = cost_margin · base_i`. `base_i = max_x ĉ(x)`, with `ĉ(x) =
//!      c(T_i←x)/(n_T + n_x)` the normalised cost of each member onto the prototype (for
//!      the prototype itself: its least δ to another member). With labels, a label's
//!      clusters are mostly its styles, so every clip of the label is also warped onto
//!      the prototypes of the label's *other* clusters, and `cross_margin` × the largest
//!      of those nearest costs floors the gate of all the label's clusters: that is how
//!      far a clip in a style no cluster saw lies from the label's models. Measured on
//!      bandai (leave one style out): gates from members alone rejected 234 of 300
//!      unseen-style clips; with the floor, `cross_margin` 1.5 rejects 5 and 1.75 none.
//!      Finding each clip's nearest other-cluster prototype is a minimum, so its warps
//!      are abandoned once they cannot beat the best so far (visited nearest δ first),
//!      with the same result bit for bit ([`FitOptions::prune`]);
//!    - energy gate: the candidate's path length in feature space
//!      ([`crate::features::path_length`]) over the prototype's must be at least the least
//!      such ratio seen in training (members, and the label's clips nearest to it from
//!      other clusters) divided by `energy_margin`. A window of rest, or of the start or
//!      the end of a gesture, can warp cheaply onto a prototype that starts and ends at
//!      rest, yet it moves far less. Only a lower bound: livelier performances move more;
//!    - directness gate: a candidate going more directly from its first pose to its last
//!      ([`crate::features::directness`]) than `directness_margin` × the most direct of
//!      those clips (but at least `directness_floor`, 0.6) is rejected: a shift between
//!      two postures goes nearly straight and is no gesture (clusters with fewer than two
//!      such clips have no directness gate). Measured on bandai, leave one style out:
//!      without the floor the gate rejected 36 unseen-style clips, with it 1;
//!    - score threshold: the weighted mean squared z-score of each member under the
//!      Gaussians of the *other* members (leave one out) gives `Z_i = score_margin ·
//!      max_x z̄²(x) + score_slack`, and the threshold is the score a candidate with
//!      mean squared z-score `Z_i` would get (see [`crate::classify`]).
//!
//!    A singleton cluster has no members to learn from and takes the median `τ` base
//!    and `Z` of the clusters that do (or, when every cluster is a singleton, half its
//!    δ to the nearest other clip).

use crate::cluster::{agglomerate, medoid, Discrepancies};
use crate::features::{directness_over, path_length, FeatureConfig, FeatureError, FeatureMap};
use crate::model::{DmaxInfo, GenericModel, Model, Scoring, TrainingInfo, SCHEMA_VERSION};
use crate::motion::Motion;
use crate::warp::{Layout, Sequence, Warp, WarpConfig, Warper};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// How priors `P(G_i)` are set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Priors {
    /// `1/K` for each of the `K` clusters (the paper's choice: the training set is a
    /// small sample of all motions, so its frequencies say little).
    #[default]
    Uniform,
    /// `N_i / N`: the share of training clips in the cluster.
    Frequency,
}

/// Everything [`fit`] needs besides the clips. Start from [`TrainConfig::default`].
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
            priors: Priors::Uniform,
            scoring: Scoring::Cost,
            variance_floor: 1e-3,
            variance_floor_rel: 0.05,
            variance_shrink: 0.0,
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

/// Why training failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// No clips.
    #[error("no training clips")]
    NoClips,
    /// `labels` does not have one entry per clip.
    #[error("{labels} labels for {clips} clips")]
    LabelCount {
        /// Labels given.
        labels: usize,
        /// Clips given.
        clips: usize,
    },
    /// A clip lacks a channel the model needs.
    #[error("{clip}: has no channel `{channel}` (the model trains on the channels of {first}; restrict them with --channels)")]
    MissingChannel {
        /// The clip's source.
        clip: String,
        /// The channel.
        channel: String,
        /// Where the channel list came from.
        first: String,
    },
    /// A clip has another frame rate.
    #[error("{clip}: frame time {found} s differs from {expected} s of the other clips (resample the clips to one rate)")]
    FrameTime {
        /// The clip's source.
        clip: String,
        /// Its frame time.
        found: f32,
        /// The first clip's.
        expected: f32,
    },
    /// A clip has no frames.
    #[error("{0}: has no frames")]
    Empty(String),
    /// A clip holds NaN or infinite values.
    #[error("{clip}: frame {frame}, channel `{channel}` is {value}")]
    NotFinite {
        /// The clip's source.
        clip: String,
        /// The frame.
        frame: usize,
        /// The channel.
        channel: String,
        /// The value.
        value: f32,
    },
    /// The feature map does not fit the channels.
    #[error("features: {0}")]
    Features(#[from] FeatureError),
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
}

/// Raw cost → the normalised cost that δ, `D_max` and the cost gates are in: divided by
/// `n + m`, the length of the longest warping path between `n` and `m` frames.
pub fn normalised_cost(cost: f32, n: usize, m: usize) -> f32 {
    cost / (n + m).max(1) as f32
}

/// Per-curve weights: each feature curve gets its joint's weight (default 1).
pub fn curve_weights(feature_names: &[String], joint_weights: &BTreeMap<String, f32>) -> Vec<f32> {
    feature_names
        .iter()
        .map(|n| *joint_weights.get(Motion::joint_of(n)).unwrap_or(&1.0))
        .collect()
}

/// The clips' raw channels in model order, mapped to features and prepared for warping.
fn prepare(
    clips: &[Motion],
    channels: &[String],
    map: &FeatureMap,
    first: &str,
) -> Result<Vec<Sequence>, TrainError> {
    let expected = clips[0].frame_time;
    clips
        .par_iter()
        .map(|clip| {
            if (clip.frame_time - expected).abs() > 1e-4 * expected.abs().max(1e-6) {
                return Err(TrainError::FrameTime {
                    clip: clip.source.clone(),
                    found: clip.frame_time,
                    expected,
                });
            }
            if clip.frames() == 0 {
                return Err(TrainError::Empty(clip.source.clone()));
            }
            let idx: Vec<usize> = channels
                .iter()
                .map(|ch| {
                    clip.index_of(ch).ok_or_else(|| TrainError::MissingChannel {
                        clip: clip.source.clone(),
                        channel: ch.clone(),
                        first: first.to_string(),
                    })
                })
                .collect::<Result<_, _>>()?;
            let mut raw = Vec::with_capacity(clip.frames() * idx.len());
            for t in 0..clip.frames() {
                let f = clip.frame(t);
                for &k in &idx {
                    if !f[k].is_finite() {
                        return Err(TrainError::NotFinite {
                            clip: clip.source.clone(),
                            frame: t,
                            channel: clip.names[k].clone(),
                            value: f[k],
                        });
                    }
                    raw.push(f[k]);
                }
            }
            let mut feat = Vec::new();
            map.apply_frames(&raw, clip.frames(), &mut feat);
            Ok(Sequence::from_values(&feat, map.names().len()))
        })
        .collect()
}

/// One clustered group's result, before the generic models are built.
struct GroupCut {
    label: Option<String>,
    /// Global clip indices of each cluster's members.
    clusters: Vec<Vec<usize>>,
    /// Local δ of the group (indices into `members`).
    delta: Discrepancies,
    /// The group's clips (global indices), in δ order.
    members: Vec<usize>,
    info: DmaxInfo,
}

/// How [`fit_with`] does its work, without changing what it computes.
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

/// Wall-clock seconds of each step of [`fit_with`].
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

/// What [`fit_with`] did: the work, its memory and where the time went.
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

/// Trains a model.
///
/// `labels`, when given, has one class label per clip and clustering stays inside
/// each label; without labels clusters are named `cluster-0`, `cluster-1`, ….
/// `progress(done, total)` is called (from worker threads) as δ pairs complete.
pub fn fit(
    clips: &[Motion],
    labels: Option<&[String]>,
    cfg: &TrainConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Model, TrainError> {
    fit_with(clips, labels, cfg, &FitOptions::default(), progress).map(|(m, _)| m)
}

/// [`fit`] with [`FitOptions`], also returning what the training did ([`FitStats`]).
pub fn fit_with(
    clips: &[Motion],
    labels: Option<&[String]>,
    cfg: &TrainConfig,
    opts: &FitOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Model, FitStats), TrainError> {
    if clips.is_empty() {
        return Err(TrainError::NoClips);
    }
    if let Some(l) = labels {
        if l.len() != clips.len() {
            return Err(TrainError::LabelCount {
                labels: l.len(),
                clips: clips.len(),
            });
        }
    }
    for (name, v) in [
        ("variance_floor", cfg.variance_floor),
        ("cost_margin", cfg.cost_margin),
        ("cross_margin", cfg.cross_margin),
        ("score_margin", cfg.score_margin),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(TrainError::Config(format!("{name} must be > 0, got {v}")));
        }
    }
    if !(0.0..=1.0).contains(&cfg.directness_floor) {
        return Err(TrainError::Config(format!(
            "directness_floor must be in [0, 1], got {}",
            cfg.directness_floor
        )));
    }
    if !(cfg.directness_margin.is_finite() && cfg.directness_margin >= 1.0) {
        return Err(TrainError::Config(format!(
            "directness_margin must be ≥ 1, got {}",
            cfg.directness_margin
        )));
    }
    if !(cfg.energy_margin.is_finite() && cfg.energy_margin >= 1.0) {
        return Err(TrainError::Config(format!(
            "energy_margin must be ≥ 1, got {}",
            cfg.energy_margin
        )));
    }
    if let Some(d) = cfg.dmax {
        if d.is_nan() {
            return Err(TrainError::Config("dmax is NaN".into()));
        }
    }
    let (channels, first) = match &cfg.channels {
        Some(c) => (c.clone(), "--channels".to_string()),
        None => (clips[0].names.clone(), clips[0].source.clone()),
    };
    let map = FeatureMap::new(&cfg.features, &channels)?;
    let names = map.names().to_vec();
    let weights = curve_weights(&names, &cfg.joint_weights);
    let layout = Layout::new(&names, cfg.warp.mode, Some(&weights));
    let mut stats = FitStats::default();
    let clock = Instant::now();
    let seqs = prepare(clips, &channels, &map, &first)?;
    stats.seconds.prepare = clock.elapsed().as_secs_f64();

    // Groups to cluster: one per label (sorted), or everything.
    let groups: Vec<(Option<String>, Vec<usize>)> = match labels {
        Some(l) => {
            let mut by: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
            for (i, lab) in l.iter().enumerate() {
                by.entry(lab.as_str()).or_default().push(i);
            }
            by.into_iter()
                .map(|(k, v)| (Some(k.to_string()), v))
                .collect()
        }
        None => vec![(None, (0..clips.len()).collect())],
    };

    // Every within-group pair, warped both ways, on all cores. Each group's triangle is
    // allocated once and its rows are filled in place, one row per task (the row's A is
    // reused across its pairs): no list of pairs, so the δ floats are all the memory
    // that grows with the pairs. Every exact cost is needed (clustering averages them),
    // so no lower bound can skip a pair here.
    let clock = Instant::now();
    let mut triangles: Vec<Vec<f32>> = groups
        .iter()
        .map(|(_, m)| vec![0.0f32; m.len() * m.len().saturating_sub(1) / 2])
        .collect();
    let total: usize = triangles.iter().map(Vec::len).sum();
    let mut rows: Vec<(&[usize], usize, &mut [f32])> = Vec::with_capacity(clips.len());
    for ((_, m), t) in groups.iter().zip(&mut triangles) {
        let mut left = &mut t[..];
        for i in 0..m.len() {
            let (row, tail) = std::mem::take(&mut left).split_at_mut(m.len() - 1 - i);
            rows.push((m, i, row));
            left = tail;
        }
    }
    let done = AtomicUsize::new(0);
    // Pairs of unequal lengths, which need the warp back too.
    let back = AtomicUsize::new(0);
    progress(0, total);
    rows.into_par_iter().for_each_init(
        || Warper::new(cfg.warp, layout.clone()),
        |w, (m, i, row)| {
            let sa = &seqs[m[i]];
            for (v, &j) in row.iter_mut().zip(&m[i + 1..]) {
                let sb = &seqs[j];
                let ab = w.cost(sa, sb);
                // For equal lengths the band is symmetric and every element cost and step
                // of the dynamic program is symmetric in A and B, so the warp back costs
                // the same bit for bit (`tests::equal_lengths_warp_symmetrically` checks
                // this on the kernel in use): one warp instead of two.
                let ba = if sa.frames() == sb.frames() {
                    ab
                } else {
                    back.fetch_add(1, Ordering::Relaxed);
                    w.cost(sb, sa)
                };
                *v = normalised_cost(0.5 * (ab + ba), sa.frames(), sb.frames());
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            }
        },
    );
    stats.pairs = total;
    stats.warps = total + back.into_inner();
    stats.delta_bytes = total * std::mem::size_of::<f32>();
    stats.cluster_bytes = triangles
        .iter()
        .map(|t| t.len() * std::mem::size_of::<f32>())
        .max()
        .unwrap_or(0);
    stats.seconds.delta = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let mut cuts = Vec::with_capacity(groups.len());
    for ((label, members), upper) in groups.into_iter().zip(triangles) {
        let n = members.len();
        let delta = Discrepancies::from_upper(n, upper);
        let den = agglomerate(&delta);
        let (dmax, auto) = match cfg.dmax {
            Some(d) => (d, false),
            None => (den.auto_dmax(cfg.auto_dmax_ratio).dmax, true),
        };
        let assign = den.cut(dmax);
        let count = assign.iter().max().map_or(0, |m| m + 1);
        let mut clusters = vec![Vec::new(); count];
        for (local, &c) in assign.iter().enumerate() {
            clusters[c].push(local);
        }
        cuts.push(GroupCut {
            info: DmaxInfo {
                label: label.clone(),
                clips: n,
                dmax,
                auto,
                clusters: count,
                merge_distances: den.merges.iter().map(|m| m.distance).collect(),
                merge_between: den.merges.iter().map(|m| m.between).collect(),
            },
            label,
            clusters,
            delta,
            members,
        });
    }

    stats.seconds.cluster = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let mut built = build_generic_models(&cuts, &seqs, cfg, &layout, names.len());
    // Each clip's path length and directness, once: a clip is a member and may also be
    // another cluster's cross-style neighbour.
    let motion: Vec<(f32, f32)> = seqs
        .iter()
        .map(|s| {
            let pl = path_length(&s.values, &layout.weights);
            (pl, directness_over(&s.values, &layout.weights, pl))
        })
        .collect();
    for b in &mut built {
        b.energy = motion[b.proto].0;
        b.ratios = b
            .members
            .iter()
            .map(|&m| energy_ratio(motion[m].0, b.energy))
            .collect();
        b.directness = b.members.iter().map(|&m| motion[m].1).collect();
    }
    stats.seconds.models = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    (stats.cross_candidates, stats.cross_abandoned) =
        cross_cluster_gates(&mut built, &cuts, &seqs, &motion, cfg, opts, &layout);
    stats.seconds.cross = clock.elapsed().as_secs_f64();
    finish_thresholds(&mut built, cfg);

    let k = built.len();
    let clusters: Vec<GenericModel> = built
        .into_iter()
        .enumerate()
        .map(|(i, b)| {
            let prior = match cfg.priors {
                Priors::Uniform => 1.0 / k as f32,
                Priors::Frequency => b.members.len() as f32 / clips.len() as f32,
            };
            let w_total = b.frames as f64 * weights.iter().map(|&w| w as f64).sum::<f64>();
            let norm = b
                .variance
                .chunks(names.len())
                .flat_map(|f| f.iter().zip(&weights))
                .map(|(&v, &w)| w as f64 * -0.5 * (2.0 * std::f64::consts::PI * v as f64).ln())
                .sum::<f64>()
                / w_total.max(f64::MIN_POSITIVE);
            let score_threshold = ((prior as f64).ln() / w_total.max(f64::MIN_POSITIVE) + norm
                - 0.5 * b.allowed_z2) as f32;
            GenericModel {
                label: b.label.unwrap_or_else(|| format!("cluster-{i}")),
                prior,
                frames: b.frames,
                prototype: b.prototype,
                mean: b.mean,
                variance: b.variance,
                cost_gate: b.cost_gate,
                score_threshold,
                energy: b.energy,
                energy_range: b.energy_range,
                directness_max: b.directness_max,
                members: b.members.len(),
                prototype_source: clips[b.proto].source.clone(),
                member_sources: b.members.iter().map(|&m| clips[m].source.clone()).collect(),
            }
        })
        .collect();

    let model = Model {
        schema_version: SCHEMA_VERSION,
        channels,
        features: cfg.features.clone(),
        feature_names: names,
        frame_time: clips[0].frame_time,
        warp: cfg.warp,
        scoring: cfg.scoring,
        weights,
        clusters,
        training: TrainingInfo {
            program: format!("motionwarp {}", env!("CARGO_PKG_VERSION")),
            created: String::new(),
            clips: clips.len(),
            files: clips.iter().map(|c| c.source.clone()).collect(),
            dmax: cuts.into_iter().map(|c| c.info).collect(),
            settings: serde_json::json!({
                "auto_dmax_ratio": cfg.auto_dmax_ratio,
                "priors": cfg.priors,
                "variance_floor": cfg.variance_floor,
                "variance_floor_rel": cfg.variance_floor_rel,
                "variance_shrink": cfg.variance_shrink,
                "cost_margin": cfg.cost_margin,
                "cross_margin": cfg.cross_margin,
                "energy_margin": cfg.energy_margin,
                "directness_margin": cfg.directness_margin,
                "directness_floor": cfg.directness_floor,
                "score_margin": cfg.score_margin,
                "score_slack": cfg.score_slack,
                "joint_weights": cfg.joint_weights,
            }),
        },
    };
    Ok((model, stats))
}

/// A generic model under construction.
struct Built {
    label: Option<String>,
    proto: usize,
    members: Vec<usize>,
    frames: usize,
    prototype: Vec<f32>,
    mean: Vec<f32>,
    variance: Vec<f32>,
    /// Members warped onto the prototype, one `frames × curves` block each.
    warped: Vec<Vec<f32>>,
    /// Largest normalised member cost (None for singletons).
    cost_base: Option<f32>,
    /// Least δ of the prototype to any other clip of its group, for the fallback gate.
    nearest_other: Option<f32>,
    cost_gate: f32,
    allowed_z2: f64,
    /// The prototype's path length.
    energy: f32,
    /// Energy ratios seen in training: members onto this prototype, and (with several
    /// clusters per label) the label's other clips that have it as their nearest
    /// other-cluster prototype.
    ratios: Vec<f32>,
    energy_range: [f32; 2],
    /// Directness of the same clips.
    directness: Vec<f32>,
    directness_max: f32,
}

fn build_generic_models(
    cuts: &[GroupCut],
    seqs: &[Sequence],
    cfg: &TrainConfig,
    layout: &Layout,
    curves: usize,
) -> Vec<Built> {
    // (group, cluster) in order: labels sorted, clusters by smallest member.
    let work: Vec<(usize, usize)> = cuts
        .iter()
        .enumerate()
        .flat_map(|(g, c)| (0..c.clusters.len()).map(move |k| (g, k)))
        .collect();
    let mut built: Vec<Built> = work
        .par_iter()
        .map_init(
            || (Warper::new(cfg.warp, layout.clone()), Warp::default()),
            |(w, out), &(g, k)| {
                let cut = &cuts[g];
                let local = &cut.clusters[k];
                let p_local = medoid(&cut.delta, local);
                let proto = cut.members[p_local];
                let members: Vec<usize> = local.iter().map(|&l| cut.members[l]).collect();
                let ps = &seqs[proto];
                let n = ps.frames();
                let mut warped = Vec::with_capacity(members.len());
                let mut base: Option<f32> = None;
                for (&l, &m) in local.iter().zip(&members) {
                    w.warp_into(ps, &seqs[m], out);
                    warped.push(out.warped.clone());
                    let c = if m == proto {
                        // The prototype costs nothing onto itself; what it would cost as
                        // a new motion is better told by its nearest fellow member.
                        local
                            .iter()
                            .filter(|&&o| o != l)
                            .map(|&o| cut.delta.get(l, o))
                            .fold(None, |a: Option<f32>, d| Some(a.map_or(d, |a| a.min(d))))
                    } else {
                        Some(normalised_cost(out.cost, n, seqs[m].frames()))
                    };
                    if let Some(c) = c {
                        base = Some(base.map_or(c, |b| b.max(c)));
                    }
                }
                let nearest_other = (0..cut.members.len())
                    .filter(|&o| o != p_local)
                    .map(|o| cut.delta.get(p_local, o))
                    .reduce(f32::min);
                let p = n * curves;
                let cnt = members.len() as f64;
                let mut mean = vec![0.0f32; p];
                let mut variance = vec![0.0f32; p];
                for q in 0..p {
                    let s: f64 = warped.iter().map(|x| x[q] as f64).sum();
                    let mu = s / cnt;
                    mean[q] = mu as f32;
                    if members.len() > 1 {
                        let ss: f64 = warped.iter().map(|x| (x[q] as f64 - mu).powi(2)).sum();
                        variance[q] = (ss / (cnt - 1.0)) as f32;
                    }
                }
                Built {
                    label: cut.label.clone(),
                    proto,
                    members,
                    frames: n,
                    prototype: ps.values.clone(),
                    mean,
                    variance,
                    warped,
                    cost_base: base,
                    nearest_other,
                    cost_gate: 0.0,
                    allowed_z2: 0.0,
                    energy: 0.0,
                    ratios: Vec::new(),
                    energy_range: [0.0, f32::MAX],
                    directness: Vec::new(),
                    directness_max: f32::MAX,
                }
            },
        )
        .collect();

    // Floors from the pooled within-cluster variance of each curve.
    let mut pooled = vec![0.0f64; curves];
    let mut dof = 0.0f64;
    for b in built.iter().filter(|b| b.members.len() > 1) {
        let df = (b.members.len() - 1) as f64;
        for f in b.variance.chunks(curves) {
            for (acc, &v) in pooled.iter_mut().zip(f) {
                *acc += df * v as f64;
            }
        }
        dof += df * b.frames as f64;
    }
    let floor: Vec<f32> = pooled
        .iter()
        .map(|&s| {
            let pooled = if dof > 0.0 { (s / dof) as f32 } else { 0.0 };
            cfg.variance_floor.max(cfg.variance_floor_rel * pooled)
        })
        .collect();
    let pooled: Vec<f32> = pooled
        .iter()
        .zip(&floor)
        .map(|(&s, &fl)| {
            if dof > 0.0 {
                ((s / dof) as f32).max(fl)
            } else {
                fl
            }
        })
        .collect();
    let lambda = cfg.variance_shrink.clamp(0.0, 1.0);
    for b in &mut built {
        let singleton = b.members.len() < 2;
        for f in b.variance.chunks_mut(curves) {
            for ((v, &fl), &pv) in f.iter_mut().zip(&floor).zip(&pooled) {
                *v = if singleton {
                    pv
                } else {
                    ((1.0 - lambda) * *v + lambda * pv).max(fl)
                };
            }
        }
    }
    // Leave-one-out mean squared z-scores, needing the floors and pooled variances.
    for b in &mut built {
        b.allowed_z2 = f64::NAN;
        let n = b.members.len();
        if n < 2 {
            continue;
        }
        let p = b.frames * curves;
        let cnt = n as f64;
        let mut s1 = vec![0.0f64; p];
        let mut s2 = vec![0.0f64; p];
        for x in &b.warped {
            for q in 0..p {
                let v = x[q] as f64;
                s1[q] += v;
                s2[q] += v * v;
            }
        }
        let w_total: f64 = b.frames as f64 * layout.weights.iter().map(|&w| w as f64).sum::<f64>();
        let mut worst = 0.0f64;
        for x in &b.warped {
            let mut z = 0.0f64;
            for q in 0..p {
                let c = q % curves;
                let v = x[q] as f64;
                let m = (s1[q] - v) / (cnt - 1.0);
                let var = if n >= 3 {
                    ((s2[q] - v * v - (cnt - 1.0) * m * m) / (cnt - 2.0)).max(0.0)
                } else {
                    pooled[c] as f64
                };
                let lam = lambda as f64;
                let var = ((1.0 - lam) * var + lam * pooled[c] as f64).max(floor[c] as f64);
                z += layout.weights[c] as f64 * (v - m) * (v - m) / var;
            }
            worst = worst.max(z / w_total.max(f64::MIN_POSITIVE));
        }
        b.allowed_z2 = cfg.score_margin as f64 * worst + cfg.score_slack as f64;
    }
    for b in &mut built {
        b.warped = Vec::new();
    }
    built
}

/// Widens the gates of the clusters of every label that owns several: a label's
/// clusters are mostly its styles, and a motion in a style none of them saw is only as
/// near to the label's models as a clip of one style is to the *other* styles'
/// prototypes. So for each clip of the label, the nearest prototype (least normalised
/// cost) among the label's clusters that do not hold it: the largest of these costs is
/// a floor under every cost-gate base of that label, and the clip's energy ratio onto
/// that prototype joins the prototype's energy ratios. Without labels the clusters are
/// the classes themselves and nothing is widened (the costs between them are what must
/// be rejected).
///
/// Finding the nearest is a minimum, searched exactly with early abandoning (see
/// [`nearest_prototype`]). Returns (prototypes compared, of which abandoned).
fn cross_cluster_gates(
    built: &mut [Built],
    cuts: &[GroupCut],
    seqs: &[Sequence],
    motion: &[(f32, f32)],
    cfg: &TrainConfig,
    opts: &FitOptions,
    layout: &Layout,
) -> (u64, u64) {
    let mut by_label: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, b) in built.iter().enumerate() {
        if let Some(l) = &b.label {
            by_label.entry(l.clone()).or_default().push(i);
        }
    }
    let groups: Vec<Vec<usize>> = by_label.into_values().filter(|g| g.len() > 1).collect();
    // (group, clip, cluster holding it)
    let mut jobs: Vec<(usize, usize, usize)> = Vec::new();
    for (g, cl) in groups.iter().enumerate() {
        for &k in cl {
            jobs.extend(built[k].members.iter().map(|&x| (g, x, k)));
        }
    }
    // Each clip's clustered group and index in that group's δ: a label's clusters come
    // from one group, so δ of a clip and another cluster's prototype is at hand.
    let mut local = vec![(usize::MAX, usize::MAX); seqs.len()];
    for (c, cut) in cuts.iter().enumerate() {
        for (l, &x) in cut.members.iter().enumerate() {
            local[x] = (c, l);
        }
    }
    let shared: &[Built] = built;
    let nearest: Vec<((f32, usize), u64)> = jobs
        .par_iter()
        .map_init(
            || (Warper::new(cfg.warp, layout.clone()), Vec::new()),
            |(w, protos), &(g, x, own)| {
                let (c, lx) = local[x];
                protos.clear();
                protos.extend(groups[g].iter().filter(|&&k| k != own).map(|&k| {
                    let p = shared[k].proto;
                    debug_assert_eq!(local[p].0, c, "a label's clusters share one δ");
                    Candidate {
                        key: k,
                        seq: &seqs[p],
                        hint: cuts[c].delta.get(lx, local[p].1),
                    }
                }));
                nearest_prototype(w, protos, &seqs[x], opts.prune)
            },
        )
        .collect();
    let mut floor = vec![0.0f32; groups.len()];
    let (mut candidates, mut abandoned) = (0u64, 0u64);
    for (&(g, x, _), &((c, k), a)) in jobs.iter().zip(&nearest) {
        candidates += groups[g].len() as u64 - 1;
        abandoned += a;
        floor[g] = floor[g].max(c);
        let (e, d) = motion[x];
        let r = energy_ratio(e, built[k].energy);
        built[k].ratios.push(r);
        built[k].directness.push(d);
    }
    for (cl, &f) in groups.iter().zip(&floor) {
        // In cost_margin units, so the gate comes out as cross_margin × f.
        let f = f * cfg.cross_margin / cfg.cost_margin;
        for &k in cl {
            let b = &mut built[k];
            b.cost_base = Some(b.cost_base.map_or(f, |c| c.max(f)));
        }
    }
    (candidates, abandoned)
}

/// A prototype [`nearest_prototype`] compares a clip with.
struct Candidate<'a> {
    /// What the search returns for it (a cluster index; ties go to the smallest).
    key: usize,
    seq: &'a Sequence,
    /// The clip's δ to it: the mean of both warping directions, a good guess of the cost
    /// searched for, so visiting the least first makes the best so far tight early.
    hint: f32,
}

/// The least normalised cost of warping `x` onto one of `protos` ([`Warper::cost`] with
/// the prototype as A), and that prototype's key; ties go to the smallest key;
/// `(∞, usize::MAX)` when nothing is finite. Also returns how many warps were abandoned.
///
/// With `prune` the prototypes are visited in the order of their hints, and each warp is
/// abandoned once its cost is certain to exceed the raw cost that would tie the best
/// normalised cost so far ([`crate::classify::raw_limit`], which allows for the
/// division's rounding). Such a prototype can be neither nearer nor tied, and a warp
/// that completes returns the exact cost, so the answer is that of warping every one in
/// full, bit for bit (`tests/it/train_pruning.rs`). The LB_Keogh bounds the classifier also
/// uses were measured here and dropped: a label's prototypes lie so close to each other
/// that the bound ruled out about one in forty and cost more time than it saved.
fn nearest_prototype(
    w: &mut Warper,
    protos: &mut [Candidate],
    x: &Sequence,
    prune: bool,
) -> ((f32, usize), u64) {
    let m = x.frames();
    let mut best = (f32::INFINITY, usize::MAX);
    let mut abandoned = 0u64;
    if prune {
        protos.sort_by(|a, b| a.hint.total_cmp(&b.hint));
    }
    for p in protos.iter() {
        let n = p.seq.frames();
        let limit = if prune {
            crate::classify::raw_limit(best.0, n, m)
        } else {
            f32::INFINITY
        };
        let Some(c) = w.cost_below(p.seq, x, limit) else {
            abandoned += 1;
            continue;
        };
        let norm = normalised_cost(c, n, m);
        // A tie goes to the smallest key in whatever order the prototypes are visited
        // (nothing finite leaves the key unset, as a search in key order would).
        if norm < best.0 || (norm == best.0 && best.1 != usize::MAX && p.key < best.1) {
            best = (norm, p.key);
        }
    }
    (best, abandoned)
}

/// A candidate's energy over a prototype's (1 when the prototype does not move: the
/// gate cannot say anything then).
fn energy_ratio(candidate: f32, prototype: f32) -> f32 {
    if prototype > 0.0 {
        candidate / prototype
    } else {
        1.0
    }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

/// Cost gates, and the fallbacks of singleton clusters.
fn finish_thresholds(built: &mut [Built], cfg: &TrainConfig) {
    let bases: Vec<f64> = built
        .iter()
        .filter_map(|b| b.cost_base.map(f64::from))
        .collect();
    let zs: Vec<f64> = built
        .iter()
        .filter(|b| b.allowed_z2.is_finite())
        .map(|b| b.allowed_z2)
        .collect();
    let base_med = median(bases);
    // With no cluster to learn from, a singleton's expected mean squared z-score under
    // the pooled variance is about 2 (one deviation from a one-sample mean).
    let z_med = median(zs).unwrap_or(cfg.score_margin as f64 * 2.0 + cfg.score_slack as f64);
    for b in built.iter_mut() {
        let base = match (b.cost_base, base_med, b.nearest_other) {
            (Some(c), _, _) => Some(c as f64),
            (None, Some(m), _) => Some(m),
            (None, None, Some(near)) => Some(0.5 * near as f64 / cfg.cost_margin as f64),
            (None, None, None) => None,
        };
        b.cost_gate = match base {
            Some(base) => (cfg.cost_margin as f64 * base) as f32,
            // Nothing at all to learn from (one clip): no gate.
            None => f32::MAX,
        };
        if !b.allowed_z2.is_finite() {
            b.allowed_z2 = z_med;
        }
        // The range seen in training, widened by the margin on both sides: rest and
        // half gestures move less; a window of walking taken for a short raise of the
        // hand moves ten times more. The prototype itself (ratio 1) is always inside.
        let (lo, hi) = b
            .ratios
            .iter()
            .fold((1.0f32, 1.0f32), |(lo, hi), &r| (lo.min(r), hi.max(r)));
        b.energy_range = [lo / cfg.energy_margin, hi * cfg.energy_margin];
        let d = b.directness.iter().fold(0.0f32, |m, &d| m.max(d));
        b.directness_max = if b.directness.len() < 2 {
            // One clip says too little about how straight its gesture may go.
            f32::MAX
        } else {
            (d * cfg.directness_margin).max(cfg.directness_floor)
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::StdRng, Rng, SeedableRng};

    fn walk(rng: &mut StdRng, curves: usize) -> Sequence {
        let frames = rng.gen_range(15..25);
        walk_of(rng, frames, curves)
    }

    fn walk_of(rng: &mut StdRng, frames: usize, curves: usize) -> Sequence {
        let mut v = vec![0.0f32; frames * curves];
        for c in 0..curves {
            let mut x: f32 = rng.gen_range(-5.0..5.0);
            for t in 0..frames {
                x += rng.gen_range(-1.0..1.0);
                v[t * curves + c] = x;
            }
        }
        Sequence::from_values(&v, curves)
    }

    /// Whatever the hints say (here: random, so often farthest first), the pruned search
    /// finds the full search's minimum and key bit for bit, and does abandon warps.
    #[test]
    fn nearest_prototype_is_exact_under_any_hint_order() {
        let mut rng = StdRng::seed_from_u64(5);
        let curves = 4;
        let names: Vec<String> = (0..curves).map(|k| format!("J{}.C{k}", k / 2)).collect();
        let mut abandoned = 0;
        for mode in crate::warp::Mode::ALL {
            let cfg = WarpConfig {
                band: 4,
                mode,
                ..WarpConfig::default()
            };
            let mut w = Warper::new(cfg, Layout::new(&names, mode, None));
            for _ in 0..40 {
                let x = walk(&mut rng, curves);
                let seqs: Vec<Sequence> = (0..rng.gen_range(2..7))
                    .map(|_| walk(&mut rng, curves))
                    .collect();
                // A duplicate prototype makes a tie, which must go to the smaller key.
                let dup = seqs[0].clone();
                let mut protos: Vec<Candidate> = seqs
                    .iter()
                    .chain(std::iter::once(&dup))
                    .enumerate()
                    .map(|(k, seq)| Candidate {
                        key: k,
                        seq,
                        hint: rng.gen(),
                    })
                    .collect();
                let (full, none) = nearest_prototype(&mut w, &mut protos, &x, false);
                let (pruned, a) = nearest_prototype(&mut w, &mut protos, &x, true);
                assert_eq!(none, 0);
                assert_eq!(full.0.to_bits(), pruned.0.to_bits(), "{mode}");
                assert_eq!(full.1, pruned.1, "{mode}");
                abandoned += a;
            }
        }
        assert!(abandoned > 0, "no warp was abandoned");
    }

    /// What the δ matrix's one-warp shortcut rests on: for equal lengths, warping B onto A
    /// costs what warping A onto B costs, bit for bit, in every mode and measure, on the
    /// kernel this build runs.
    #[test]
    fn equal_lengths_warp_symmetrically() {
        let mut rng = StdRng::seed_from_u64(9);
        for curves in [1usize, 3, 4, 17, 68] {
            let names: Vec<String> = (0..curves).map(|k| format!("J{}.C{k}", k / 3)).collect();
            for mode in crate::warp::Mode::ALL {
                for measure in crate::measure::MeasureKind::ALL {
                    for band in [1usize, 4, 12] {
                        let cfg = WarpConfig {
                            band,
                            mode,
                            measure,
                        };
                        let weights: Vec<f32> =
                            (0..curves).map(|_| rng.gen_range(0.5..2.0)).collect();
                        let mut w = Warper::new(cfg, Layout::new(&names, mode, Some(&weights)));
                        for _ in 0..20 {
                            let n = rng.gen_range(2..90);
                            let a = walk_of(&mut rng, n, curves);
                            let b = walk_of(&mut rng, n, curves);
                            let (ab, ba) = (w.cost(&a, &b), w.cost(&b, &a));
                            assert_eq!(
                                ab.to_bits(),
                                ba.to_bits(),
                                "{curves} curves, {mode}, {measure:?}, band {band}, {n} frames"
                            );
                        }
                    }
                }
            }
        }
    }
}
