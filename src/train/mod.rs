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
//!    ([`Warper::warp_into`](crate::warp::Warper::warp_into), feature space); per parameter (frame × curve) the mean
//!    and the unbiased variance (eq. 7), floored at
//!    `max(variance_floor, variance_floor_rel · pooled_c)` where `pooled_c` is curve
//!    `c`'s pooled within-cluster variance. A singleton cluster has no variance of
//!    its own and takes the pooled one (floored), which is more honest than the bare
//!    floor (it would make one clip's model absurdly sharp).
//!    The likelihood scores with variances of its own
//!    ([`GenericModel::score_variance`]): with [`TrainConfig::variance_tied`] (the default)
//!    every parameter takes one tied variance (the pooled one averaged over curves),
//!    floored per curve by [`TrainConfig::variance_cross`] (0.5) × the cross-style spread:
//!    the label's clips in other clusters warped onto the prototype, their mean squared
//!    deviation from the mean. `variance` keeps the members' own, for `generate`.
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
//!
//! # Files
//!
//! - this file: [`fit`] and [`fit_with`], the steps in order, and the model they assemble;
//! - `config.rs`: [`TrainConfig`], [`Priors`], [`FitOptions`], and what a fit reports
//!   ([`FitStats`]); `error.rs`: [`TrainError`];
//! - `prepare.rs`: clips → checked feature sequences (step 1);
//! - `delta.rs`: the δ matrix (step 2); `cut.rs`: clustering and the cut (step 3);
//! - `models.rs`: prototypes, Gaussians and leave-one-out scores (step 4);
//! - `held_out.rs`: models with one group held out, what the learned parts learn from;
//!   `layers.rs`: the layers learned from them; `joint_weights.rs`: the learned `w_l`;
//! - `gates.rs`: the rejection gates (step 6): cross-style floors, energy, directness,
//!   and the singleton fallbacks;
//! - `tests.rs`: the pruned search and the warp's symmetry.

mod config;
mod cut;
mod delta;
mod error;
mod gates;
pub mod groups;
mod held_out;
pub mod joint_weights;
mod layers;
mod models;
mod prepare;
#[cfg(test)]
mod tests;

pub use config::{FitOptions, FitSeconds, FitStats, Priors, TrainConfig};
pub use error::TrainError;
pub use held_out::{held_out, held_out_with_progress, HeldOut, FALLBACK_GROUPS};
pub use joint_weights::{LearnedWeights, WeightConfig};
pub use layers::{fit_layers, fit_layers_with_progress, LayerReport, Layers};

use crate::cluster::Dendrogram;
use crate::features::{directness_over, path_length, FeatureMap};
use crate::model::{GenericModel, Model, TrainingInfo, SCHEMA_VERSION};
use crate::motion::Motion;
use crate::warp::Layout;
use std::collections::BTreeMap;
use std::time::Instant;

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
    fit_with_trees(clips, labels, cfg, opts, progress).map(|(m, s, _)| (m, s))
}

/// One clustered group's whole merge history and where it was cut, for pictures
/// (`motionwarp train --dendrogram`). The model file keeps only the merge distances.
#[derive(Clone, Debug)]
pub struct GroupTree {
    /// The group's label (`None` without labels).
    pub label: Option<String>,
    /// The group's clips (indices into the training clips), in the dendrogram's order.
    pub members: Vec<usize>,
    /// Every merge down to one group.
    pub dendrogram: Dendrogram,
    /// The `D_max` the group was cut at.
    pub dmax: f32,
    /// Whether `dmax` was chosen automatically.
    pub auto: bool,
}

/// [`fit_with`], also returning every clustered group's [`GroupTree`].
pub fn fit_with_trees(
    clips: &[Motion],
    labels: Option<&[String]>,
    cfg: &TrainConfig,
    opts: &FitOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Model, FitStats, Vec<GroupTree>), TrainError> {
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
    if let crate::model::Density::StudentT { nu } = cfg.density {
        if !(nu.is_finite() && nu > 0.0) {
            return Err(TrainError::Config(format!(
                "density: nu must be > 0, got {nu}"
            )));
        }
    }
    if !(cfg.variance_cross.is_finite() && cfg.variance_cross >= 0.0) {
        return Err(TrainError::Config(format!(
            "variance_cross must be ≥ 0, got {}",
            cfg.variance_cross
        )));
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
    let seqs = prepare::prepare(clips, &channels, &map, &first)?;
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

    let clock = Instant::now();
    let triangles = delta::triangles(&groups, &seqs, cfg, &layout, progress, &mut stats);
    stats.seconds.delta = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let cuts = cut::cut_groups(groups, triangles, cfg);
    stats.seconds.cluster = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let mut built = models::build_generic_models(&cuts, &seqs, cfg, &layout, names.len());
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
            .map(|&m| gates::energy_ratio(motion[m].0, b.energy))
            .collect();
        b.directness = b.members.iter().map(|&m| motion[m].1).collect();
    }
    stats.seconds.models = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    (stats.cross_candidates, stats.cross_abandoned) =
        gates::cross_cluster_gates(&mut built, &cuts, &seqs, &motion, cfg, opts, &layout);
    stats.seconds.cross = clock.elapsed().as_secs_f64();
    gates::finish_thresholds(&mut built, cfg);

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
            let model_variance =
                GenericModel::expand_score_variance(&b.score_variance, &b.variance, names.len());
            let norm = model_variance
                .chunks(names.len())
                .flat_map(|f| f.iter().zip(&weights))
                .map(|(&v, &w)| w as f64 * cfg.density.log_norm(v as f64))
                .sum::<f64>()
                / w_total.max(f64::MIN_POSITIVE);
            // The score's prior term is ln P over the weighted frames of both motions
            // (see crate::classify); here for a candidate as long as the prototype.
            let score_threshold = ((prior as f64).ln() / (2.0 * w_total).max(f64::MIN_POSITIVE)
                + norm
                - 0.5 * b.allowed_z2) as f32;
            GenericModel {
                label: b.label.unwrap_or_else(|| format!("cluster-{i}")),
                prior,
                frames: b.frames,
                prototype: b.prototype,
                mean: b.mean,
                variance: b.variance,
                score_variance: b.score_variance,
                cost_gate: b.cost_gate,
                score_threshold,
                energy: b.energy,
                energy_range: b.energy_range,
                directness_max: b.directness_max,
                members: b.members.len(),
                prototype_source: clips[b.proto].source.clone(),
                member_sources: b.members.iter().map(|&m| clips[m].source.clone()).collect(),
                // Generation's facts are added by `generate::describe`.
                member_frames: Vec::new(),
                deviation_time: None,
                draw: None,
            }
        })
        .collect();

    let (infos, trees): (Vec<_>, Vec<_>) = cuts
        .into_iter()
        .map(|c| {
            let tree = GroupTree {
                label: c.label,
                members: c.members,
                dendrogram: c.dendrogram,
                dmax: c.info.dmax,
                auto: c.info.auto,
            };
            (c.info, tree)
        })
        .unzip();
    let model = Model {
        schema_version: SCHEMA_VERSION,
        channels,
        features: cfg.features.clone(),
        feature_names: names,
        frame_time: clips[0].frame_time,
        warp: cfg.warp,
        scoring: cfg.scoring,
        weights,
        density: Some(cfg.density),
        clusters,
        training: TrainingInfo {
            program: format!("motionwarp {}", env!("CARGO_PKG_VERSION")),
            created: String::new(),
            clips: clips.len(),
            files: clips.iter().map(|c| c.source.clone()).collect(),
            dmax: infos,
            settings: serde_json::json!({
                "auto_dmax_ratio": cfg.auto_dmax_ratio,
                "medoids": cfg.medoids,
                "priors": cfg.priors,
                "variance_floor": cfg.variance_floor,
                "variance_floor_rel": cfg.variance_floor_rel,
                "variance_shrink": cfg.variance_shrink,
                "variance_cross": cfg.variance_cross,
                "variance_tied": cfg.variance_tied,
                "density": cfg.density,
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
        // Learned afterwards from streams, by `accept::learn`.
        accept: None,
        // The hierarchy is the caller's to add: training sees motions, not files.
        skeleton: None,
        feature_ranges: Vec::new(),
        channel_ranges: Vec::new(),
        max_turns: Vec::new(),
        // Learned afterwards from held-out models, by `rescore::learn`.
        rescore: None,
        // Learned before, by `joint_weights::learn`; the caller records them.
        learned_weights: None,
        // The clips' unit is the caller's to say (BVH has none).
        position_unit: None,
    };
    Ok((model, stats, trees))
}
