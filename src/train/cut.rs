//! Step 3: each group's δ agglomerated and cut at `D_max`.

use super::TrainConfig;
use crate::cluster::{agglomerate, Dendrogram, Discrepancies};
use crate::model::DmaxInfo;

/// One clustered group's result, before the generic models are built.
pub(super) struct GroupCut {
    pub(super) label: Option<String>,
    /// Global clip indices of each cluster's members.
    pub(super) clusters: Vec<Vec<usize>>,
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
            dendrogram: den,
        });
    }
    cuts
}
