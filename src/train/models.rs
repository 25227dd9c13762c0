//! Step 4: the generic models: prototype (medoid), members warped onto it, per-parameter
//! mean and floored, shrunk variance, and the leave-one-out z-scores the score
//! threshold is learned from.

use super::cut::GroupCut;
use super::{normalised_cost, TrainConfig};
use crate::cluster::medoid;
use crate::warp::{Layout, Sequence, Warp, Warper};
use rayon::prelude::*;

/// A generic model under construction.
pub(super) struct Built {
    pub(super) label: Option<String>,
    pub(super) proto: usize,
    pub(super) members: Vec<usize>,
    pub(super) frames: usize,
    pub(super) prototype: Vec<f32>,
    pub(super) mean: Vec<f32>,
    pub(super) variance: Vec<f32>,
    /// Members warped onto the prototype, one `frames × curves` block each.
    pub(super) warped: Vec<Vec<f32>>,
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
