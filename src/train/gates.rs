//! Step 6: the rejection gates learned from the training clips: the cross-style floor of
//! the cost gates (nearest other-cluster prototype of every clip, searched exactly with
//! early abandoning), the energy and directness ranges, and the fallbacks of singleton
//! clusters.

use super::cut::GroupCut;
use super::models::Built;
use super::{normalised_cost, FitOptions, TrainConfig};
use crate::warp::{Layout, Sequence, Warper};
use rayon::prelude::*;
use std::collections::BTreeMap;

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
pub(super) fn cross_cluster_gates(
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
    // Labels with clusters of more than one family (cluster of the cut).
    let groups: Vec<Vec<usize>> = by_label
        .into_values()
        .filter(|g| g.iter().any(|&k| built[k].family != built[g[0]].family))
        .collect();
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
                // Parts of the clip's own cluster of the cut are its style, not others.
                let family = shared[own].family;
                protos.extend(
                    groups[g]
                        .iter()
                        .filter(|&&k| shared[k].family != family)
                        .map(|&k| {
                            let p = shared[k].proto;
                            debug_assert_eq!(local[p].0, c, "a label's clusters share one δ");
                            Candidate {
                                key: k,
                                seq: &seqs[p],
                                hint: cuts[c].delta.get(lx, local[p].1),
                            }
                        }),
                );
                nearest_prototype(w, protos, &seqs[x], opts.prune)
            },
        )
        .collect();
    let mut floor = vec![0.0f32; groups.len()];
    let (mut candidates, mut abandoned) = (0u64, 0u64);
    for (&(g, x, own), &((c, k), a)) in jobs.iter().zip(&nearest) {
        candidates += groups[g]
            .iter()
            .filter(|&&k| built[k].family != built[own].family)
            .count() as u64;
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
pub(super) struct Candidate<'a> {
    /// What the search returns for it (a cluster index; ties go to the smallest).
    pub(super) key: usize,
    pub(super) seq: &'a Sequence,
    /// The clip's δ to it: the mean of both warping directions, a good guess of the cost
    /// searched for, so visiting the least first makes the best so far tight early.
    pub(super) hint: f32,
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
pub(super) fn nearest_prototype(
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
pub(super) fn energy_ratio(candidate: f32, prototype: f32) -> f32 {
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
pub(super) fn finish_thresholds(built: &mut [Built], cfg: &TrainConfig) {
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
