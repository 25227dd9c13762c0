//! Step 3: each group's δ agglomerated and cut at `D_max`; with
//! [`TrainConfig::medoids`] above 1, each cluster then split around several medoids.

use super::TrainConfig;
use crate::cluster::{agglomerate, medoid, Dendrogram, Discrepancies};
use crate::model::DmaxInfo;

/// One clustered group's result, before the generic models are built.
pub(super) struct GroupCut {
    pub(super) label: Option<String>,
    /// Global clip indices of each cluster's members.
    pub(super) clusters: Vec<Vec<usize>>,
    /// Each cluster's cluster of the `D_max` cut (itself unless [`TrainConfig::medoids`]
    /// split it).
    pub(super) parents: Vec<usize>,
    /// Local δ of the group (indices into `members`).
    pub(super) delta: Discrepancies,
    /// The group's clips (global indices), in δ order.
    pub(super) members: Vec<usize>,
    pub(super) info: DmaxInfo,
    /// Every merge of the group, for pictures ([`super::GroupTree`]).
    pub(super) dendrogram: Dendrogram,
}

/// Each group's δ clustered and cut at its `D_max` (given, or chosen per group).
pub(super) fn cut_groups(
    groups: Vec<(Option<String>, Vec<usize>)>,
    triangles: Vec<Vec<f32>>,
    cfg: &TrainConfig,
) -> Vec<GroupCut> {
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
        // Each final cluster's cluster of the cut: parts of one are not other styles.
        let mut parents: Vec<usize> = (0..count).collect();
        if cfg.medoids > 1 {
            let parts: Vec<(usize, Vec<usize>)> = clusters
                .into_iter()
                .enumerate()
                .flat_map(|(k, c)| {
                    split(&delta, c, cfg.medoids)
                        .into_iter()
                        .map(move |p| (k, p))
                })
                .collect();
            (parents, clusters) = parts.into_iter().unzip();
        }
        let count = clusters.len();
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
            parents,
            delta,
            members,
            dendrogram: den,
        });
    }
    cuts
}

/// `members` (local indices into `delta`) split around up to `k` medoids, each part of at
/// least two members: k-medoids, started greedily (the cluster's medoid, then each
/// member that lowers the total distance to the nearest medoid most) and improved by
/// reassigning members and recentring the medoids until nothing changes. Parts come in
/// the order of their smallest member, as clusters do.
fn split(delta: &Discrepancies, members: Vec<usize>, k: usize) -> Vec<Vec<usize>> {
    let k = k.min(members.len() / 2);
    if k < 2 {
        return vec![members];
    }
    let near = |i: usize, meds: &[usize]| -> (usize, f32) {
        meds.iter()
            .enumerate()
            .map(|(c, &m)| (c, delta.get(i, m)))
            .fold((0, f32::INFINITY), |b, x| if x.1 < b.1 { x } else { b })
    };
    let mut meds = vec![medoid(delta, &members)];
    while meds.len() < k {
        let total = |cand: usize| -> f64 {
            let mut with = meds.clone();
            with.push(cand);
            members.iter().map(|&i| near(i, &with).1 as f64).sum()
        };
        let next = members
            .iter()
            .copied()
            .filter(|m| !meds.contains(m))
            .map(|m| (total(m), m))
            .fold(
                (f64::INFINITY, usize::MAX),
                |b, x| if x.0 < b.0 { x } else { b },
            )
            .1;
        meds.push(next);
    }
    let mut parts: Vec<Vec<usize>> = Vec::new();
    // Each round lowers the total distance or stops, so this ends; the cap is a guard.
    for _ in 0..50 {
        parts = vec![Vec::new(); meds.len()];
        for &i in &members {
            parts[near(i, &meds).0].push(i);
        }
        // A part of one clip has no spread to learn gates from: join it to its
        // nearest other medoid.
        while let Some(lone) = parts.iter().position(|p| p.len() < 2) {
            let orphans = parts.remove(lone);
            meds.remove(lone);
            for i in orphans {
                let c = near(i, &meds).0;
                parts[c].push(i);
            }
        }
        let recentred: Vec<usize> = parts.iter().map(|p| medoid(delta, p)).collect();
        if recentred == meds {
            break;
        }
        meds = recentred;
    }
    for p in &mut parts {
        p.sort_unstable();
    }
    parts.sort_by_key(|p| p[0]);
    parts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cluster_of_two_tight_pairs_splits_into_them() {
        // 0,1 close; 2,3 close; the pairs far apart; 4 between.
        let pos = [0.0f32, 0.1, 10.0, 10.2, 4.0];
        let d = Discrepancies::from_fn(5, |i, j| (pos[i] - pos[j]).abs());
        assert_eq!(
            split(&d, (0..5).collect(), 2),
            vec![vec![0, 1, 4], vec![2, 3]]
        );
        // k = 1, or too few members for two parts of two: unchanged.
        assert_eq!(split(&d, vec![0, 1, 2], 2), vec![vec![0, 1, 2]]);
        assert_eq!(
            split(&d, (0..5).collect(), 1),
            vec![(0..5).collect::<Vec<_>>()]
        );
        // Never a part of one.
        for k in 2..5 {
            assert!(split(&d, (0..5).collect(), k).iter().all(|p| p.len() >= 2));
        }
    }
}
