//! Step 4: the generic models: prototype (medoid), members warped onto it, per-parameter
//! mean and floored, shrunk variance, the likelihood's scoring variance (tied and
//! floored by the cross-style spread), and the leave-one-out z-scores the score
//! threshold is learned from.

use super::cut::GroupCut;
use super::{normalised_cost, TrainConfig};
use crate::cluster::medoid;
use crate::warp::{Layout, Sequence, Warp, Warper};
use rayon::prelude::*;

/// A generic model under construction.
pub(super) struct Built {
    pub(super) label: Option<String>,
    /// (clustered group, cluster of its `D_max` cut): clusters split from one cluster of
    /// the cut share it.
    pub(super) family: (usize, usize),
    pub(super) proto: usize,
    pub(super) members: Vec<usize>,
    pub(super) frames: usize,
    pub(super) prototype: Vec<f32>,
    pub(super) mean: Vec<f32>,
    /// Per parameter, the members' own variance (shrunk and floored): how the cluster's
    /// takes vary, what `generate` draws from.
    pub(super) variance: Vec<f32>,
    /// The variance the likelihood scores with (see [`crate::model::GenericModel::score_variance`]):
    /// one per curve when tied, one per parameter when only cross-floored, empty when it
    /// is `variance`.
    pub(super) score_variance: Vec<f32>,
    /// Members warped onto the prototype, one `frames × curves` block each.
    pub(super) warped: Vec<Vec<f32>>,
    /// Per curve, the cross-style variance: mean squared deviation from `mean` of the
    /// label's clips outside the cluster, warped onto the prototype (empty when not
    /// asked for or the label has no other clips).
    pub(super) cross: Vec<f32>,
    /// Each member's warping paths onto the prototype (one per warp group).
    pub(super) paths: Vec<Vec<Vec<(u32, u32)>>>,
    /// Largest normalised member cost (None for singletons).
    pub(super) cost_base: Option<f32>,
    /// Least δ of the prototype to any other clip of its group, for the fallback gate.
    pub(super) nearest_other: Option<f32>,
    pub(super) cost_gate: f32,
    pub(super) allowed_z2: f64,
    /// The prototype's path length.
    pub(super) energy: f32,
    /// Energy ratios seen in training: members onto this prototype, and (with several
    /// clusters per label) the label's other clips that have it as their nearest
    /// other-cluster prototype.
    pub(super) ratios: Vec<f32>,
    pub(super) energy_range: [f32; 2],
    /// Directness of the same clips.
    pub(super) directness: Vec<f32>,
    pub(super) directness_max: f32,
}

pub(super) fn build_generic_models(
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
                let mut paths = Vec::with_capacity(members.len());
                let mut base: Option<f32> = None;
                for (&l, &m) in local.iter().zip(&members) {
                    w.warp_into(ps, &seqs[m], out);
                    warped.push(out.warped.clone());
                    paths.push(out.paths.clone());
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
                let cross = if cfg.variance_cross > 0.0 {
                    cross_variance(w, out, ps, &mean, curves, cut, &members, seqs)
                } else {
                    Vec::new()
                };
                Built {
                    label: cut.label.clone(),
                    family: (g, cut.parents[k]),
                    proto,
                    members,
                    frames: n,
                    prototype: ps.values.clone(),
                    mean,
                    variance,
                    score_variance: Vec::new(),
                    warped,
                    cross,
                    paths,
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
    let kappa = cfg.variance_cross.max(0.0);
    // The tied variance: the pooled within-cluster variance averaged over the curves.
    let tied = (!pooled.is_empty() && cfg.variance_tied).then(|| {
        let mean = pooled.iter().map(|&v| v as f64).sum::<f64>() / pooled.len() as f64;
        (mean as f32).max(cfg.variance_floor)
    });
    // A parameter's own variance from its estimate `own` (None: a singleton, or a
    // leave-one-out of two members): shrunk and floored.
    let own_variance = |own: Option<f64>, c: usize| -> f64 {
        match own {
            None => pooled[c] as f64,
            Some(v) => {
                let lam = lambda as f64;
                ((1.0 - lam) * v + lam * pooled[c] as f64).max(floor[c] as f64)
            }
        }
    };
    // The scoring variance of a parameter of curve `c` with own variance `v`: tied, then
    // the cross floor.
    let scoring = |v: f64, c: usize, cross: &[f32]| -> f64 {
        let v = tied.map_or(v, |t| t as f64);
        cross.get(c).map_or(v, |&x| v.max(kappa as f64 * x as f64))
    };
    let finish = |own: Option<f64>, c: usize, cross: &[f32]| -> f64 {
        scoring(own_variance(own, c), c, cross)
    };
    for b in &mut built {
        let singleton = b.members.len() < 2;
        for f in b.variance.chunks_mut(curves) {
            for (c, v) in f.iter_mut().enumerate() {
                *v = own_variance((!singleton).then_some(*v as f64), c) as f32;
            }
        }
        let cross = &b.cross;
        b.score_variance = match tied {
            // Tied: the same for every frame, so one per curve.
            Some(_) => (0..curves).map(|c| scoring(0.0, c, cross) as f32).collect(),
            None if cross.is_empty() => Vec::new(),
            None => b
                .variance
                .chunks(curves)
                .flat_map(|f| {
                    f.iter()
                        .enumerate()
                        .map(|(c, &v)| scoring(v as f64, c, cross) as f32)
                })
                .collect(),
        };
    }
    // Leave-one-out scores of the members, scored as the classifier scores a candidate
    // (along its warping path, normalised by both lengths), needing the floors and
    // pooled variances: each member against the mean and variance of the others.
    let density = cfg.density;
    let w_frame: f64 = layout.weights.iter().map(|&w| w as f64).sum();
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
        let mut worst = 0.0f64;
        for ((x, paths), &mi) in b.warped.iter().zip(&b.paths).zip(&b.members) {
            let raw = &seqs[mi].values;
            let mut z = 0.0f64;
            for (path, &(c0, c1)) in paths.iter().zip(&layout.ranges) {
                for &(i, j) in path {
                    for c in c0 as usize..c1 as usize {
                        let q = i as usize * curves + c;
                        let xq = x[q] as f64;
                        let m = (s1[q] - xq) / (cnt - 1.0);
                        let own = (n >= 3).then(|| {
                            ((s2[q] - xq * xq - (cnt - 1.0) * m * m) / (cnt - 2.0)).max(0.0)
                        });
                        let var = finish(own, c, &b.cross);
                        let d = raw[j as usize * curves + c] as f64 - m;
                        let pen = density.penalty((d * d / var) as f32);
                        z += layout.weights[c] as f64 * pen as f64;
                    }
                }
            }
            let both = (b.frames + seqs[mi].frames()) as f64 * w_frame;
            worst = worst.max(z / both.max(f64::MIN_POSITIVE));
        }
        b.allowed_z2 = cfg.score_margin as f64 * worst + cfg.score_slack as f64;
    }
    for b in &mut built {
        b.warped = Vec::new();
        b.paths = Vec::new();
    }
    built
}

/// Per curve, the mean squared deviation from the cluster's `mean` of the clips of its
/// group (label) that are not its `members`, each warped onto the prototype `ps` with
/// the training warp: how far the label's other styles lie from this cluster. Empty
/// when the group has no other clips.
#[allow(clippy::too_many_arguments)] // the closure's state, passed as it is
fn cross_variance(
    w: &mut Warper,
    out: &mut Warp,
    ps: &Sequence,
    mean: &[f32],
    curves: usize,
    cut: &GroupCut,
    members: &[usize],
    seqs: &[Sequence],
) -> Vec<f32> {
    let mut sum = vec![0.0f64; curves];
    let mut count = 0usize;
    for &o in cut.members.iter().filter(|o| !members.contains(o)) {
        w.warp_into(ps, &seqs[o], out);
        for (x, mu) in out.warped.chunks(curves).zip(mean.chunks(curves)) {
            for ((s, &x), &mu) in sum.iter_mut().zip(x).zip(mu) {
                *s += (x as f64 - mu as f64).powi(2);
            }
        }
        count += ps.frames();
    }
    if count == 0 {
        return Vec::new();
    }
    sum.iter().map(|&s| (s / count as f64) as f32).collect()
}
