//! Learned per-joint weights: the paper's `w_l` (§4.3), learned from the training clips.
//!
//! A joint whose curves differ between takes of one gesture as much as between gestures
//! (a joint that carries noise, or a style's mannerism) adds cost to every comparison
//! and blurs which prototype is nearest. The weights are chosen so that clips of a
//! training group *held out* from the model they are compared with ([`super::held_out`],
//! the same folds the learned layers use) lie nearer to their own class's prototypes
//! than to any other class's:
//!
//! - every held-out clip is warped onto every prototype of its fold's model once, and
//!   the cost along the path is split per joint (`c_j`, unweighted), so the cost under
//!   weights `w` is `Σ_j w_j c_j` without warping again (exact for that path; a new path
//!   can only be cheaper, so it is an upper bound);
//! - the loss is the mean of `ln(1 + e^{−s·m})` over the clips, where `m` is the log of
//!   the nearest wrong class's cost over the right class's ([`WeightConfig::sharpness`]
//!   `s`), plus [`WeightConfig::l2`] `· Σ (w_j − 1)²`, which keeps joints the data says
//!   nothing about at 1 and fixes the scale (the margin does not depend on it);
//! - coordinate descent, one joint at a time over [`WeightConfig::grid`], until a sweep
//!   changes nothing; then the paths are recomputed under the new weights and the
//!   descent repeats ([`WeightConfig::rounds`]).
//!
//! Joints given with `--joint-weight` keep their weight and are not learned.

use super::{held_out, HeldOut, TrainConfig};
use crate::features::FeatureMap;
use crate::measure::Measure;
use crate::motion::Motion;
use crate::warp::{Layout, Sequence, Warp, Warper};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Learning settings of [`learn`].
#[derive(Clone, Debug, PartialEq)]
pub struct WeightConfig {
    /// Penalty on `Σ (w_j − 1)²`, added to the mean loss per clip.
    pub l2: f32,
    /// Weights a joint may take.
    pub grid: Vec<f32>,
    /// `s` in `ln(1 + e^{−s·m})`: how far past a zero log margin a clip still counts.
    pub sharpness: f32,
    /// Times the paths are recomputed under the weights learned so far (≥ 1).
    pub rounds: usize,
    /// Most sweeps over the joints per round.
    pub sweeps: usize,
}

impl Default for WeightConfig {
    fn default() -> Self {
        WeightConfig {
            l2: 0.01,
            grid: vec![0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0],
            sharpness: 10.0,
            rounds: 2,
            sweeps: 8,
        }
    }
}

/// What [`learn`] found, stored in the model ([`crate::model::Model::learned_weights`]).
/// The weights in use are the model's per-curve `weights`; this says which of them were
/// learned, so that `motionwarp eval` learns them again inside each fold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnedWeights {
    /// The learned weight of each joint not in `fixed`.
    pub joints: BTreeMap<String, f32>,
    /// Joints whose weight was given (`--joint-weight`) and not learned.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub fixed: BTreeMap<String, f32>,
    /// The penalty it was learned with.
    pub l2: f32,
    /// Held-out clips it learned from.
    pub examples: usize,
    /// Of those, the ones whose own class was nearest with the starting weights …
    pub nearest_before: usize,
    /// … and with the learned ones (on the last round's paths).
    pub nearest_after: usize,
}

impl LearnedWeights {
    /// Every joint's weight: the learned ones and the fixed ones.
    pub fn all(&self) -> BTreeMap<String, f32> {
        let mut w = self.joints.clone();
        w.extend(self.fixed.iter().map(|(k, v)| (k.clone(), *v)));
        w
    }

    /// What is wrong with it, if anything.
    pub fn validate(&self) -> Result<(), String> {
        match self
            .joints
            .iter()
            .chain(&self.fixed)
            .find(|(_, w)| !(w.is_finite() && **w >= 0.0))
        {
            Some((j, w)) => Err(format!(
                "learned_weights: joint `{j}` has weight {w}, expected a number ≥ 0"
            )),
            None => Ok(()),
        }
    }
}

/// One held-out clip against every prototype of its fold's model.
struct Example {
    /// The clip's class (index into the sorted classes).
    class: usize,
    /// Per prototype: its class, and the clip's normalised cost split per joint.
    protos: Vec<(usize, Vec<f32>)>,
}

/// Learns the weights of the joints of `cfg`'s features that `cfg.joint_weights` does not
/// fix, from models trained with each group of `groups` held out (see [`held_out`]).
pub fn learn(
    clips: &[Motion],
    labels: &[String],
    groups: &[String],
    cfg: &TrainConfig,
    wc: &WeightConfig,
) -> Result<LearnedWeights, String> {
    let folds = held_out(clips, labels, groups, cfg).map_err(|e| e.to_string())?;
    learn_from(&folds, clips, labels, cfg, wc)
}

/// [`learn`] from folds already trained with `cfg`.
pub fn learn_from(
    folds: &[HeldOut],
    clips: &[Motion],
    labels: &[String],
    cfg: &TrainConfig,
    wc: &WeightConfig,
) -> Result<LearnedWeights, String> {
    if wc.grid.is_empty() || wc.grid.iter().any(|g| !(g.is_finite() && *g >= 0.0)) {
        return Err("joint weights: the grid needs weights ≥ 0".into());
    }
    let Some(first) = folds.first() else {
        return Err("joint weights: no held-out fold to learn from".into());
    };
    let names = &first.model.feature_names;
    let mut joints: Vec<&str> = Vec::new();
    let curve_joint: Vec<usize> = names
        .iter()
        .map(|n| {
            let j = Motion::joint_of(n);
            match joints.iter().position(|&x| x == j) {
                Some(i) => i,
                None => {
                    joints.push(j);
                    joints.len() - 1
                }
            }
        })
        .collect();
    let mut classes: Vec<&String> = labels.iter().collect();
    classes.sort();
    classes.dedup();
    let class_of = |l: &String| classes.binary_search(&l).expect("a training label");
    let free: Vec<usize> = (0..joints.len())
        .filter(|&j| !cfg.joint_weights.contains_key(joints[j]))
        .collect();
    let mut w: Vec<f32> = joints
        .iter()
        .map(|j| *cfg.joint_weights.get(*j).unwrap_or(&1.0))
        .collect();
    let mut before = None;
    let mut examples = Vec::new();
    for _ in 0..wc.rounds.max(1) {
        examples = split_costs(folds, clips, labels, &curve_joint, &w, &class_of)?;
        if examples.is_empty() {
            return Err("joint weights: no held-out clip has its class in its fold".into());
        }
        before.get_or_insert_with(|| nearest_right(&examples, &w));
        descend(&examples, &mut w, &free, wc);
    }
    Ok(LearnedWeights {
        joints: free
            .iter()
            .map(|&j| (joints[j].to_string(), w[j]))
            .collect(),
        fixed: cfg.joint_weights.clone(),
        l2: wc.l2,
        examples: examples.len(),
        nearest_before: before.unwrap_or(0),
        nearest_after: nearest_right(&examples, &w),
    })
}

/// Every held-out clip of every fold warped onto each prototype of the fold's model under
/// the joint weights `w`, its cost split per joint. Clips whose class the fold's model
/// lacks are left out (they have no right prototype).
fn split_costs(
    folds: &[HeldOut],
    clips: &[Motion],
    labels: &[String],
    curve_joint: &[usize],
    w: &[f32],
    class_of: &(dyn Fn(&String) -> usize + Sync),
) -> Result<Vec<Example>, String> {
    use rayon::prelude::*;
    let per_fold: Vec<Vec<Example>> = folds
        .par_iter()
        .map(|f| -> Result<Vec<Example>, String> {
            let m = &f.model;
            let curves = m.feature_names.len();
            if curves != curve_joint.len() {
                return Err("joint weights: the folds' models have different features".into());
            }
            let map = FeatureMap::new(&m.features, &m.channels).map_err(|e| e.to_string())?;
            let test: Vec<Motion> = f.test.iter().map(|&i| clips[i].clone()).collect();
            let seqs = super::prepare::prepare(&test, &m.channels, &map, &m.channels[0])
                .map_err(|e| e.to_string())?;
            let cw: Vec<f32> = curve_joint.iter().map(|&j| w[j]).collect();
            let mut warper = Warper::new(m.warp, Layout::new(&m.feature_names, m.warp.mode, Some(&cw)));
            let protos: Vec<(usize, Sequence)> = m
                .clusters
                .iter()
                .map(|c| (class_of(&c.label), Sequence::from_values(&c.prototype, curves)))
                .collect();
            let mut out = Vec::with_capacity(f.test.len());
            let mut path = Warp::default();
            for (&i, x) in f.test.iter().zip(&seqs) {
                let class = class_of(&labels[i]);
                if !protos.iter().any(|(c, _)| *c == class) {
                    continue;
                }
                let mut per = Vec::with_capacity(protos.len());
                for (c, p) in &protos {
                    warper.warp_into(p, x, &mut path);
                    let mut split = vec![0f32; w.len()];
                    crate::with_measure!(m.warp.measure, M => split_path::<M>(p, x, warper.layout(), &path, curve_joint, &mut split));
                    let norm = super::normalised_cost(1.0, p.frames(), x.frames());
                    split.iter_mut().for_each(|v| *v *= norm);
                    per.push((*c, split));
                }
                out.push(Example { class, protos: per });
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    Ok(per_fold.into_iter().flatten().collect())
}

/// Adds each curve's unweighted element costs along its group's path in `warp` (B = `x`
/// warped onto A = `p`) to its joint's entry of `split`.
fn split_path<M: Measure>(
    p: &Sequence,
    x: &Sequence,
    layout: &Layout,
    warp: &Warp,
    curve_joint: &[usize],
    split: &mut [f32],
) {
    let c = p.curves;
    for (path, &(g0, g1)) in warp.paths.iter().zip(&layout.ranges) {
        for &(i, j) in path {
            let (a, b) = (i as usize * c, j as usize * c);
            for k in g0 as usize..g1 as usize {
                split[curve_joint[k]] += M::elem(
                    p.values[a + k],
                    p.derivs[a + k],
                    x.values[b + k],
                    x.derivs[b + k],
                );
            }
        }
    }
}

/// Each class's nearest cost for one example under weights `w`, written into `best`.
fn class_costs(e: &Example, w: &[f32], best: &mut [f32]) {
    best.iter_mut().for_each(|b| *b = f32::INFINITY);
    for (c, split) in &e.protos {
        let cost: f32 = split.iter().zip(w).map(|(s, w)| s * w).sum();
        best[*c] = best[*c].min(cost);
    }
}

/// Log of the nearest wrong class's cost over the right class's (positive: right).
fn log_margin(e: &Example, best: &[f32]) -> f32 {
    const FLOOR: f32 = 1e-6;
    let wrong = best
        .iter()
        .enumerate()
        .filter(|&(c, _)| c != e.class)
        .map(|(_, &v)| v)
        .fold(f32::INFINITY, f32::min);
    if !wrong.is_finite() {
        return f32::INFINITY;
    }
    wrong.max(FLOOR).ln() - best[e.class].max(FLOOR).ln()
}

/// Examples whose own class is strictly nearest under `w`.
fn nearest_right(examples: &[Example], w: &[f32]) -> usize {
    let k = classes_in(examples);
    let mut best = vec![0f32; k];
    examples
        .iter()
        .filter(|e| {
            class_costs(e, w, &mut best);
            log_margin(e, &best) > 0.0
        })
        .count()
}

fn classes_in(examples: &[Example]) -> usize {
    examples
        .iter()
        .flat_map(|e| e.protos.iter().map(|p| p.0).chain([e.class]))
        .max()
        .map_or(0, |m| m + 1)
}

/// The penalised loss of weights `w` (see the module docs).
fn loss(examples: &[Example], w: &[f32], free: &[usize], wc: &WeightConfig) -> f64 {
    let k = classes_in(examples);
    let mut best = vec![0f32; k];
    let s = wc.sharpness as f64;
    let data: f64 = examples
        .iter()
        .map(|e| {
            class_costs(e, w, &mut best);
            let m = log_margin(e, &best) as f64;
            // ln(1 + e^{−s·m}), stable for large |s·m|.
            let z = -s * m;
            if z > 30.0 {
                z
            } else {
                z.exp().ln_1p()
            }
        })
        .sum::<f64>()
        / examples.len() as f64;
    let pen: f64 = free.iter().map(|&j| (w[j] as f64 - 1.0).powi(2)).sum();
    data + wc.l2 as f64 * pen
}

/// Coordinate descent over the grid, one free joint at a time, until a sweep changes
/// nothing (or [`WeightConfig::sweeps`]). A joint moves only when the loss drops, so the
/// result never scores worse than the start. All-zero weights are not allowed.
fn descend(examples: &[Example], w: &mut [f32], free: &[usize], wc: &WeightConfig) {
    let mut current = loss(examples, w, free, wc);
    for _ in 0..wc.sweeps {
        let mut moved = false;
        for &j in free {
            let keep = w[j];
            let mut best = (keep, current);
            for &g in &wc.grid {
                if g == keep {
                    continue;
                }
                w[j] = g;
                if w.iter().all(|&v| v == 0.0) {
                    continue;
                }
                let l = loss(examples, w, free, wc);
                if l < best.1 - 1e-9 {
                    best = (g, l);
                }
            }
            w[j] = best.0;
            if best.0 != keep {
                moved = true;
                current = best.1;
            }
        }
        if !moved {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example(class: usize, protos: &[(usize, [f32; 2])]) -> Example {
        Example {
            class,
            protos: protos.iter().map(|(c, s)| (*c, s.to_vec())).collect(),
        }
    }

    #[test]
    fn descent_turns_down_a_joint_that_only_adds_confusion() {
        // Joint 0 separates the classes; joint 1 is large and says the opposite.
        let ex = vec![
            example(0, &[(0, [0.1, 1.0]), (1, [1.0, 0.05])]),
            example(1, &[(0, [1.0, 0.05]), (1, [0.1, 1.2])]),
        ];
        let wc = WeightConfig::default();
        let mut w = vec![1.0, 1.0];
        assert_eq!(nearest_right(&ex, &w), 0, "uniform weights get both wrong");
        descend(&ex, &mut w, &[0, 1], &wc);
        assert!(w[1] < w[0], "{w:?}");
        assert_eq!(nearest_right(&ex, &w), 2);
        // A fixed joint keeps its weight.
        let mut w = vec![1.0, 1.0];
        descend(&ex, &mut w, &[0], &wc);
        assert_eq!(w[1], 1.0);
    }
}
