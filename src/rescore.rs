//! The discriminative layer over the prototypes: a multinomial logistic regression that
//! reads, for a candidate, the log of each class's nearest normalised cost and says which
//! class it is.
//!
//! Why: the nearest prototype alone compares one class's cost with another's as if a cost
//! meant the same in every class. It does not. A both-hands raise of an unseen style sits
//! close to the one-hand raises (its other arm barely differs from a rest pose), and a
//! vigorous walk close to a run; a class whose clips vary more has larger costs for its
//! own members. Weights over all classes' costs learn those relations: "near both the
//! left-hand and the right-hand raise means both hands".
//!
//! Such relations hold for the performers they were learned on and may not for the next one,
//! so [`choose`] keeps a form of the layer only where it did no worse than the nearest
//! prototype on every training group held out in turn, and prefers the simplest form: the
//! step-rate cues alone on the nearest prototype's decision ([`Form::Cues`]).
//!
//! The examples it learns from must look like what it will be asked about, so they are
//! costs of clips of a training group *held out* from the model they are measured against
//! ([`crate::train::held_out`]): costs of a model's own members to its prototypes are far
//! smaller than any new performer's.
//!
//! Beside the costs it reads the candidate's step rate ([`crate::cadence`]) where the model's
//! features hold the root's height: warping takes tempo away, and tempo is what tells an
//! elderly run from a walk.
//!
//! It decides between classes only. The cost gates, the motion gates and the acceptance
//! rule still judge the winning class's nearest cluster, so rejection means what it did.

use serde::{Deserialize, Serialize};

/// Costs below this are taken as this before the logarithm (an exact copy of a prototype).
pub const COST_FLOOR: f32 = 1e-4;

/// Why a layer that reads the step rate cannot serve features without a root height.
pub(crate) const NEEDS_HEIGHT: &str =
    "rescore reads the step rate, but the features hold no root height (`…Yposition`): retrain the model";

/// A standardised cue is clamped to ± this: a cue that barely varied over the examples
/// (its scale floored) must not become a score in the hundreds on a new candidate.
const CUE_Z: f32 = 8.0;

/// Cue `v` standardised by `mean` and `scale`, clamped (see [`CUE_Z`]).
fn standard(v: f32, mean: f32, scale: f32) -> f32 {
    ((v - mean) / scale).clamp(-CUE_Z, CUE_Z)
}

/// Which weights a layer may learn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// Each class's score reads its own cost and the cues: a per-class scale and offset of
    /// the nearest-prototype decision. It cannot learn "near both one-hand classes means the
    /// two-hand class", which is the kind of relation that holds for the styles it was
    /// learned on and not for others.
    Diagonal,
    /// Each class's score reads every class's cost and the cues.
    Full,
    /// The nearest prototype's decision, moved by the cues alone: every class's score is
    /// one shared multiple of its own log cost plus its weighed cues, with no intercept. It
    /// learns what the step rate says of each class, which is a fact of the body (a runner
    /// takes more steps a second than a walker), and nothing else.
    Cues,
}

/// Learning settings of [`Rescorer::fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitConfig {
    /// Which weights are learned.
    pub form: Form,
    /// L2 penalty on the weights (per example's mean loss).
    pub l2: f32,
    /// Gradient steps (Adam).
    pub steps: usize,
    /// Adam's step size.
    pub rate: f32,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            form: Form::Full,
            l2: 1e-3,
            steps: 1500,
            rate: 0.02,
        }
    }
}

/// How [`learn`] chooses a layer: the candidates it tries, each judged with every training
/// group held out in turn against the nearest prototype on the same held-out examples.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnConfig {
    /// The layers tried, simplest first (a tie goes to the earlier one).
    pub candidates: Vec<FitConfig>,
    /// Judge the candidates on held-out groups (`false`: the first candidate is learned
    /// unjudged, what a test of the layer's mechanics wants).
    pub judge: bool,
}

impl LearnConfig {
    /// The one layer `fc`, learned without judging it against the nearest prototype.
    pub fn unjudged(fc: FitConfig) -> Self {
        LearnConfig {
            candidates: vec![fc],
            judge: false,
        }
    }
}

impl Default for LearnConfig {
    fn default() -> Self {
        let d = FitConfig::default();
        LearnConfig {
            candidates: vec![
                FitConfig {
                    form: Form::Cues,
                    ..d
                },
                FitConfig {
                    form: Form::Diagonal,
                    ..d
                },
                FitConfig {
                    form: Form::Full,
                    l2: 1e-2,
                    ..d
                },
                d,
            ],
            judge: true,
        }
    }
}

/// A learned rescoring of classes from their nearest costs (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rescorer {
    /// The classes, in the order of the features and of the scores.
    pub classes: Vec<String>,
    /// `K × (K + E)` weights, row-major: `weights[k·(K + E) + j]` weighs class `j`'s log
    /// cost in class `k`'s score for `j < K`, cue `j − K` after that.
    pub weights: Vec<f32>,
    /// The `E` cues read beside the costs, by name ([`crate::cadence::CUES`]); none in
    /// models older than version 8, and none where the features hold no root height.
    #[serde(default)]
    pub cues: Vec<String>,
    /// Each cue's mean over the examples: cues are standardised before they are weighed.
    #[serde(default)]
    pub cue_mean: Vec<f32>,
    /// Each cue's standard deviation over the examples (floored).
    #[serde(default)]
    pub cue_scale: Vec<f32>,
    /// One intercept per class.
    pub bias: Vec<f32>,
    /// Held-out examples it was learned from.
    pub examples: usize,
    /// Their accuracy under the learned weights (how well it fits; not a held-out figure).
    pub fit_accuracy: f32,
}

impl Rescorer {
    /// What is wrong with it, if anything, for a model with these cluster labels.
    pub fn validate(&self, labels: &[String]) -> Result<(), String> {
        let k = self.classes.len();
        let e = self.cues.len();
        if self.weights.len() != k * (k + e) || self.bias.len() != k {
            return Err(format!(
                "rescore: {k} classes and {e} cues need {} weights and {k} intercepts, found {} and {}",
                k * (k + e),
                self.weights.len(),
                self.bias.len()
            ));
        }
        if self.cue_mean.len() != e || self.cue_scale.len() != e {
            return Err(format!(
                "rescore: {e} cues need {e} means and {e} scales: retrain the model"
            ));
        }
        // The classifier computes every cue, in this order.
        if !self.cues.is_empty()
            && self
                .cues
                .iter()
                .map(String::as_str)
                .ne(crate::cadence::CUES)
        {
            return Err(format!(
                "rescore.cues is {:?}; this motionwarp computes {:?}: retrain the model",
                self.cues,
                crate::cadence::CUES
            ));
        }
        if self.cue_scale.iter().any(|&s| s.is_nan() || s <= 0.0) {
            return Err("rescore: a cue scale is not positive".into());
        }
        if let Some(v) = self
            .weights
            .iter()
            .chain(&self.bias)
            .chain(&self.cue_mean)
            .find(|v| !v.is_finite())
        {
            return Err(format!("rescore: a weight is {v}"));
        }
        for l in labels {
            if !self.classes.contains(l) {
                return Err(format!("rescore: no class `{l}` though a cluster has it"));
            }
        }
        Ok(())
    }

    /// The feature of a class's nearest normalised cost.
    pub fn feature(cost: f32) -> f32 {
        cost.max(COST_FLOOR).ln()
    }

    /// The index of the class of largest score for the features `x` (one per class, from
    /// [`Rescorer::feature`], then the cues [`Rescorer::cues`] names, as measured).
    ///
    /// # Panics
    /// When `x` holds fewer than one feature per class and cue.
    pub fn best(&self, x: &[f32]) -> usize {
        let k = self.classes.len();
        let mut best = (0, f32::NEG_INFINITY);
        for c in 0..k {
            let s = self.score(x, c);
            if s > best.1 {
                best = (c, s);
            }
        }
        best.0
    }

    /// Class `c`'s score for the features `x` (see [`Rescorer::best`]).
    ///
    /// # Panics
    /// When `x` holds fewer than one feature per class and cue.
    pub fn score(&self, x: &[f32], c: usize) -> f32 {
        let k = self.classes.len();
        let w = k + self.cues.len();
        let row = &self.weights[c * w..(c + 1) * w];
        let costs: f32 = row[..k].iter().zip(x).map(|(w, x)| w * x).sum();
        let cues: f32 = (0..self.cues.len())
            .map(|e| row[k + e] * standard(x[k + e], self.cue_mean[e], self.cue_scale[e]))
            .sum();
        self.bias[c] + costs + cues
    }

    /// Fits the weights to examples `x` (`y.len()` rows of one feature per class, then
    /// one per cue of `cues`) of classes `y` by gradient descent on the mean log loss plus
    /// [`FitConfig::l2`]. Deterministic. Starts from "the nearest class wins" (a negative
    /// diagonal at the scale that fits that decision best, the cues unweighed).
    pub fn fit(
        classes: Vec<String>,
        cues: Vec<String>,
        x: &[f32],
        y: &[usize],
        cfg: &FitConfig,
    ) -> Rescorer {
        let k = classes.len();
        let e = cues.len();
        let wd = k + e;
        let n = y.len();
        assert_eq!(x.len(), n * wd, "one feature per class and cue and example");
        let mut cue_mean = vec![0f32; e];
        let mut cue_scale = vec![0f32; e];
        for j in 0..e {
            let col = || x.chunks_exact(wd).map(|r| r[k + j] as f64);
            let mean = col().sum::<f64>() / n.max(1) as f64;
            let var = col().map(|v| (v - mean).powi(2)).sum::<f64>() / n.max(1) as f64;
            cue_mean[j] = mean as f32;
            cue_scale[j] = (var.sqrt() as f32).max(1e-3);
        }
        // The rows with their cues standardised, as `score` reads them.
        let z_rows: Vec<f32> = x
            .chunks_exact(wd)
            .flat_map(|r| {
                let (cost, cue) = r.split_at(k);
                let z = cue
                    .iter()
                    .enumerate()
                    .map(|(j, &v)| standard(v, cue_mean[j], cue_scale[j]));
                cost.iter().copied().chain(z).collect::<Vec<_>>()
            })
            .collect();
        let dims = k * wd + k;
        let mut p = vec![0f64; dims];
        let start = nearest_scale(&z_rows, y, k, wd);
        for c in 0..k {
            p[c * wd + c] = -start;
        }
        let (mut m1, mut m2) = (vec![0f64; dims], vec![0f64; dims]);
        let mut g = vec![0f64; dims];
        let mut z = vec![0f64; k];
        let (b1, b2) = (0.9f64, 0.999f64);
        for t in 1..=cfg.steps {
            g.iter_mut().for_each(|v| *v = 0.0);
            for (row, &yi) in z_rows.chunks_exact(wd).zip(y) {
                for (c, zc) in z.iter_mut().enumerate() {
                    *zc =
                        p[k * wd + c] + (0..wd).map(|j| p[c * wd + j] * row[j] as f64).sum::<f64>();
                }
                let top = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let sum: f64 = z.iter().map(|v| (v - top).exp()).sum();
                for c in 0..k {
                    let d = (z[c] - top).exp() / sum - if c == yi { 1.0 } else { 0.0 };
                    let d = d / n as f64;
                    for j in 0..wd {
                        g[c * wd + j] += d * row[j] as f64;
                    }
                    g[k * wd + c] += d;
                }
            }
            for i in 0..k * wd {
                // The cues' form leaves its one cost scale free: shrinking it would hand
                // the decision to the cues.
                let scale = cfg.form == Form::Cues && i % wd == i / wd;
                if !scale {
                    g[i] += 2.0 * cfg.l2 as f64 * p[i];
                }
            }
            if cfg.form != Form::Full {
                // Off-diagonal cost weights start at 0 and stay there.
                for c in 0..k {
                    for j in (0..k).filter(|&j| j != c) {
                        g[c * wd + j] = 0.0;
                    }
                }
            }
            if cfg.form == Form::Cues {
                // One scale for every class's own cost (the diagonal starts equal and moves
                // together), and no intercepts.
                let tied = (0..k).map(|c| g[c * wd + c]).sum::<f64>() / k as f64;
                for c in 0..k {
                    g[c * wd + c] = tied;
                    g[k * wd + c] = 0.0;
                }
            }
            for i in 0..dims {
                m1[i] = b1 * m1[i] + (1.0 - b1) * g[i];
                m2[i] = b2 * m2[i] + (1.0 - b2) * g[i] * g[i];
                let mh = m1[i] / (1.0 - b1.powi(t as i32));
                let vh = m2[i] / (1.0 - b2.powi(t as i32));
                p[i] -= cfg.rate as f64 * mh / (vh.sqrt() + 1e-8);
            }
        }
        let mut r = Rescorer {
            classes,
            weights: p[..k * wd].iter().map(|&v| v as f32).collect(),
            bias: p[k * wd..].iter().map(|&v| v as f32).collect(),
            cues,
            cue_mean,
            cue_scale,
            examples: n,
            fit_accuracy: 0.0,
        };
        let right = x
            .chunks_exact(wd)
            .zip(y)
            .filter(|(row, &yi)| r.best(row) == yi)
            .count();
        r.fit_accuracy = right as f32 / n.max(1) as f32;
        r
    }
}

/// The scale `s` at which "class `c` scores `−s · x_c`" (the nearest prototype's decision)
/// fits the examples best, on a grid of quarter octaves from 1 to 256: where the descent of
/// [`Rescorer::fit`] starts. The log costs of a class and its neighbours differ by tenths, so
/// that decision is sure of itself only at scales in the tens, farther than a few thousand
/// small steps reach from a fixed start.
fn nearest_scale(rows: &[f32], y: &[usize], k: usize, wd: usize) -> f64 {
    let loss = |s: f64| -> f64 {
        rows.chunks_exact(wd)
            .zip(y)
            .map(|(r, &yi)| {
                let top = r[..k]
                    .iter()
                    .map(|&v| -s * v as f64)
                    .fold(f64::NEG_INFINITY, f64::max);
                let sum: f64 = r[..k].iter().map(|&v| (-s * v as f64 - top).exp()).sum();
                top + sum.ln() + s * r[yi] as f64
            })
            .sum()
    };
    (0..=32)
        .map(|i| 2f64.powf(i as f64 / 4.0))
        .map(|s| (s, loss(s)))
        .fold(
            (1.0, f64::INFINITY),
            |best, (s, l)| if l < best.1 { (s, l) } else { best },
        )
        .0
}

/// The examples a layer learns from: one row per held-out clip, the log of each class's
/// nearest cost to the model trained without the clip's group ([`Rescorer::feature`]),
/// then the cues.
#[derive(Clone, Debug, PartialEq)]
pub struct Examples {
    /// The classes, sorted, in the order of each row's costs.
    pub classes: Vec<String>,
    /// The cues after the costs ([`crate::cadence::CUES`], or none).
    pub cues: Vec<String>,
    /// Row-major, `classes.len() + cues.len()` values a row.
    pub x: Vec<f32>,
    /// Each row's class.
    pub y: Vec<usize>,
    /// Each row's group: the index of the fold it was held out in.
    pub group: Vec<usize>,
}

impl Examples {
    /// Values per row.
    pub fn width(&self) -> usize {
        self.classes.len() + self.cues.len()
    }

    /// The rows.
    pub fn rows(&self) -> std::slice::ChunksExact<'_, f32> {
        self.x.chunks_exact(self.width())
    }

    /// The class of the nearest cost in `row`: the decision without a layer.
    pub fn nearest(&self, row: &[f32]) -> usize {
        let k = self.classes.len();
        (0..k)
            .min_by(|&a, &b| row[a].total_cmp(&row[b]))
            .unwrap_or(0)
    }

    /// The examples of the rows `keep` says yes to.
    fn subset(&self, keep: impl Fn(usize) -> bool) -> Examples {
        let w = self.width();
        let idx: Vec<usize> = (0..self.y.len()).filter(|&i| keep(i)).collect();
        Examples {
            classes: self.classes.clone(),
            cues: self.cues.clone(),
            x: idx
                .iter()
                .flat_map(|&i| self.x[i * w..(i + 1) * w].iter().copied())
                .collect(),
            y: idx.iter().map(|&i| self.y[i]).collect(),
            group: idx.iter().map(|&i| self.group[i]).collect(),
        }
    }

    /// The layer of settings `cfg` fitted to these examples.
    pub fn fit(&self, cfg: &FitConfig) -> Rescorer {
        Rescorer::fit(
            self.classes.clone(),
            self.cues.clone(),
            &self.x,
            &self.y,
            cfg,
        )
    }
}

/// Each class's nearest cost and the cues of the clips each fold holds out, against that
/// fold's model. `None` when there are fewer than two classes or no example.
pub fn examples(
    folds: &[crate::train::HeldOut],
    clips: &[crate::motion::Motion],
    labels: &[String],
) -> Result<Option<Examples>, String> {
    use rayon::prelude::*;
    let mut classes: Vec<String> = labels.to_vec();
    classes.sort();
    classes.dedup();
    let k = classes.len();
    if k < 2 {
        return Ok(None);
    }
    let rows: Vec<Vec<(Vec<f32>, usize, usize)>> = folds
        .par_iter()
        .enumerate()
        .map(|(fi, f)| -> Result<Vec<(Vec<f32>, usize, usize)>, String> {
            let mut c = crate::classify::Classifier::try_new(&f.model)?;
            let height = c.height();
            let mut out = Vec::with_capacity(f.test.len());
            for &i in &f.test {
                let costs = c.cluster_costs(&clips[i]).map_err(|e| e.to_string())?;
                let cues = height.map(|h| c.mapped_cues(h, clips[i].frames()));
                let mut best = vec![f32::INFINITY; k];
                for (cost, label) in costs.iter().zip(c.labels()) {
                    let j = classes.binary_search(label).expect("a training label");
                    best[j] = best[j].min(*cost);
                }
                // A class the fold's model lacks (all its clips in the held-out group) is
                // as far as the farthest class that is there.
                let far = best
                    .iter()
                    .cloned()
                    .filter(|v| v.is_finite())
                    .fold(COST_FLOOR, f32::max);
                let x = best
                    .iter()
                    .map(|&v| Rescorer::feature(if v.is_finite() { v } else { far }))
                    .chain(cues.into_iter().flatten())
                    .collect();
                let y = classes.binary_search(&labels[i]).expect("a training label");
                out.push((x, y, fi));
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    let rows: Vec<(Vec<f32>, usize, usize)> = rows.into_iter().flatten().collect();
    if rows.is_empty() {
        return Ok(None);
    }
    // Every fold's features are the same: either all rows carry the cues or none does.
    let cues = if rows[0].0.len() > k {
        crate::cadence::CUES.map(String::from).to_vec()
    } else {
        Vec::new()
    };
    Ok(Some(Examples {
        classes,
        cues,
        x: rows.iter().flat_map(|r| r.0.iter().copied()).collect(),
        y: rows.iter().map(|r| r.1).collect(),
        group: rows.iter().map(|r| r.2).collect(),
    }))
}

/// How one candidate layer did with each training group held out in turn.
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    /// The candidate.
    pub config: FitConfig,
    /// Per group: right decisions of the layer learned without the group.
    pub right: Vec<usize>,
}

/// What [`choose`] found: the nearest prototype's and every candidate's held-out decisions
/// per group, and the candidate chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// Examples per group.
    pub examples: Vec<usize>,
    /// Per group: right decisions of the nearest prototype.
    pub nearest: Vec<usize>,
    /// Each candidate's trial, in [`LearnConfig::candidates`] order.
    pub trials: Vec<Trial>,
    /// The index of the candidate chosen; `None`: the nearest prototype decides.
    pub chosen: Option<usize>,
}

/// Chooses the layer that can only help: each candidate is learned with every group of
/// `ex` held out in turn and judged on that group against the nearest prototype. A
/// candidate that decides worse than the nearest prototype on any held-out group is out
/// (a new performer is one more group, and no group told it apart); of the others the one
/// right most often overall wins, if it beats the nearest prototype at all. With fewer than
/// two groups nothing can be judged, and the nearest prototype decides.
pub fn choose(ex: &Examples, cfg: &LearnConfig) -> Choice {
    use rayon::prelude::*;
    let mut groups: Vec<usize> = ex.group.clone();
    groups.sort_unstable();
    groups.dedup();
    let count = |g: usize, f: &dyn Fn(usize, &[f32]) -> bool| {
        ex.rows()
            .enumerate()
            .filter(|&(i, r)| ex.group[i] == g && f(ex.y[i], r))
            .count()
    };
    let examples: Vec<usize> = groups.iter().map(|&g| count(g, &|_, _| true)).collect();
    let nearest: Vec<usize> = groups
        .iter()
        .map(|&g| count(g, &|y, r| ex.nearest(r) == y))
        .collect();
    if !cfg.judge {
        return Choice {
            examples,
            nearest,
            trials: Vec::new(),
            chosen: (!cfg.candidates.is_empty()).then_some(0),
        };
    }
    let judged = groups.len() >= 2;
    let trials: Vec<Trial> = if judged {
        cfg.candidates
            .par_iter()
            .map(|fc| Trial {
                config: *fc,
                right: groups
                    .iter()
                    .map(|&g| {
                        let layer = ex.subset(|i| ex.group[i] != g).fit(fc);
                        count(g, &|y, r| layer.best(r) == y)
                    })
                    .collect(),
            })
            .collect()
    } else {
        Vec::new()
    };
    let base: usize = nearest.iter().sum();
    let mut chosen: Option<(usize, usize)> = None;
    for (c, t) in trials.iter().enumerate() {
        let safe = t.right.iter().zip(&nearest).all(|(l, n)| l >= n);
        let total: usize = t.right.iter().sum();
        if safe && total > base && chosen.is_none_or(|(_, best)| total > best) {
            chosen = Some((c, total));
        }
    }
    Choice {
        examples,
        nearest,
        trials,
        chosen: chosen.map(|(c, _)| c),
    }
}

/// Learns the layer from held-out folds: the [`examples`], the candidate [`choose`] picks,
/// fitted to all of them. `None` for the layer when there is nothing to learn from or no
/// candidate can only help; the [`Choice`] says why.
pub fn learn(
    folds: &[crate::train::HeldOut],
    clips: &[crate::motion::Motion],
    labels: &[String],
    cfg: &LearnConfig,
) -> Result<(Option<Rescorer>, Option<Choice>), String> {
    let Some(ex) = examples(folds, clips, labels)? else {
        return Ok((None, None));
    };
    let choice = choose(&ex, cfg);
    let layer = choice.chosen.map(|c| ex.fit(&cfg.candidates[c]));
    Ok((layer, Some(choice)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(k: usize) -> Vec<String> {
        (0..k).map(|i| format!("c{i}")).collect()
    }

    #[test]
    fn starts_from_nearest_and_learns_a_relation_nearest_gets_wrong() {
        // Class 2 ("both") is always nearly as near to 0 and 1 as to itself, and often
        // nearer to one of them; 0 and 1 are each near themselves only.
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..60 {
            let e = (i % 7) as f32 * 0.01;
            let (row, c) = match i % 3 {
                0 => ([0.2 + e, 1.0, 0.8], 0),
                1 => ([1.0, 0.2 + e, 0.8], 1),
                _ => {
                    if i % 2 == 0 {
                        ([0.35 + e, 0.45, 0.4], 2)
                    } else {
                        ([0.45, 0.35 + e, 0.4], 2)
                    }
                }
            };
            x.extend(row.iter().map(|&v: &f32| v.ln()));
            y.push(c);
        }
        let nearest = x
            .chunks_exact(3)
            .zip(&y)
            .filter(|(r, &c)| {
                let m = (0..3).min_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap();
                m == c
            })
            .count();
        let r = Rescorer::fit(names(3), Vec::new(), &x, &y, &FitConfig::default());
        let learned = x
            .chunks_exact(3)
            .zip(&y)
            .filter(|(row, &c)| r.best(row) == c)
            .count();
        assert!(
            nearest < 50,
            "the example must defeat nearest ({nearest} of 60)"
        );
        assert_eq!(learned, 60, "the layer learns the relation");
        assert_eq!(r.fit_accuracy, 1.0);
        r.validate(&names(3)).unwrap();
        // Deterministic.
        assert_eq!(
            r,
            Rescorer::fit(names(3), Vec::new(), &x, &y, &FitConfig::default())
        );
    }

    #[test]
    fn a_cue_tells_apart_classes_the_costs_do_not() {
        // Walks and runs as near to both prototypes, in any order; the step rate (octaves
        // from 2 Hz: walks a little below 0, runs above, as measured) tells them apart, and
        // periodicity, the same for all, counts for nothing.
        let cues = vec!["periodicity".to_string(), "step_rate".to_string()];
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..80 {
            let e = (i % 5) as f32 * 0.02;
            let run = i % 2 == 1;
            let (a, b) = if i % 4 < 2 {
                (0.3 + e, 0.32)
            } else {
                (0.32, 0.3 + e)
            };
            let rate = if run { 0.25 } else { -0.12 } + e * 0.3;
            x.extend([a.ln(), b.ln(), 0.9, 0.9 * rate]);
            y.push(run as usize);
        }
        let with = Rescorer::fit(names(2), cues, &x, &y, &FitConfig::default());
        with.validate(&names(2)).unwrap();
        assert_eq!(with.fit_accuracy, 1.0, "the cue decides");
        // Without the cues the same costs are a coin toss.
        let costs: Vec<f32> = x.chunks_exact(4).flat_map(|r| [r[0], r[1]]).collect();
        let without = Rescorer::fit(names(2), Vec::new(), &costs, &y, &FitConfig::default());
        assert!(without.fit_accuracy <= 0.75, "{}", without.fit_accuracy);
        // The cues come back from a model file; a layer written before them (version 7)
        // reads the costs alone.
        let back: Rescorer = serde_json::from_str(&serde_json::to_string(&with).unwrap()).unwrap();
        assert_eq!(back, with);
        let mut old = serde_json::to_value(&without).unwrap();
        for f in ["cues", "cue_mean", "cue_scale"] {
            old.as_object_mut().unwrap().remove(f);
        }
        let old: Rescorer = serde_json::from_value(old).unwrap();
        assert_eq!(old, without);
        old.validate(&names(2)).unwrap();
        // A cue the program does not compute, or the cues out of order, are refused.
        let mut odd = with.clone();
        odd.cues[1] = "tempo".into();
        assert!(odd.validate(&names(2)).unwrap_err().contains("tempo"));
        odd.cues = vec!["step_rate".into(), "periodicity".into()];
        assert!(odd.validate(&names(2)).unwrap_err().contains("retrain"));
    }

    #[test]
    fn validate_names_what_is_wrong() {
        let mut r = Rescorer::fit(
            names(2),
            Vec::new(),
            &[0.0, 1.0, 1.0, 0.0],
            &[0, 1],
            &FitConfig::default(),
        );
        assert!(r.validate(&names(3)).unwrap_err().contains("c2"));
        r.bias.pop();
        assert!(r.validate(&names(2)).unwrap_err().contains("intercepts"));
    }

    /// Examples of three classes in `groups` groups of 30: 0 and 1 near themselves, 2 ("both")
    /// nearly as near to 0 and 1 as to itself and often nearer one of them; a full layer
    /// learns that. In the groups `odd` says yes to, class 0 moves its off-arm too: its
    /// examples are near 0 and 1 alike, so the learned relation calls them class 2.
    fn grouped(groups: usize, odd: impl Fn(usize) -> bool) -> Examples {
        let (mut x, mut y, mut group) = (Vec::new(), Vec::new(), Vec::new());
        for g in 0..groups {
            for i in 0..30 {
                let e = ((i * 7 + g * 3) % 11) as f32 * 0.01;
                let (row, c) = match i % 3 {
                    0 if odd(g) => ([0.30 + e, 0.36, 0.40], 0),
                    0 => ([0.2 + e, 1.0, 0.8], 0),
                    1 => ([1.0, 0.2 + e, 0.8], 1),
                    _ if i % 2 == 0 => ([0.35 + e, 0.45, 0.4], 2),
                    _ => ([0.45, 0.35 + e, 0.4], 2),
                };
                x.extend(row.iter().map(|&v: &f32| v.ln()));
                y.push(c);
                group.push(g);
            }
        }
        Examples {
            classes: names(3),
            cues: Vec::new(),
            x,
            y,
            group,
        }
    }

    fn right(ex: &Examples, decide: impl Fn(&[f32]) -> usize, g: usize) -> usize {
        ex.rows()
            .enumerate()
            .filter(|&(i, r)| ex.group[i] == g && decide(r) == ex.y[i])
            .count()
    }

    #[test]
    fn a_layer_that_helps_every_held_out_group_is_chosen() {
        let ex = grouped(4, |_| false);
        let c = choose(&ex, &LearnConfig::default());
        let chosen = c.chosen.expect("a layer");
        let t = &c.trials[chosen];
        assert!(t.right.iter().zip(&c.nearest).all(|(l, n)| l >= n));
        assert!(t.right.iter().sum::<usize>() > c.nearest.iter().sum::<usize>());
        assert_eq!(c.examples, vec![30; 4]);
    }

    #[test]
    fn a_layer_that_loses_on_one_group_is_not_chosen_and_that_group_keeps_the_nearest() {
        // Group 3 moves its off-arm unlike the others.
        let ex = grouped(4, |g| g == 3);
        let near3 = right(&ex, |r| ex.nearest(r), 3);
        // Unjudged, the full layer learned from every group loses on group 3 when that
        // group is held out: what a new performer who moves like it would get.
        let without3 = ex.subset(|i| ex.group[i] != 3).fit(&FitConfig::default());
        assert!(
            right(&ex, |r| without3.best(r), 3) < near3,
            "the example must defeat the layer"
        );
        let c = choose(&ex, &LearnConfig::default());
        for (t, chosen) in c.trials.iter().zip(0..) {
            if t.right[3] < c.nearest[3] {
                assert_ne!(
                    c.chosen,
                    Some(chosen),
                    "{t:?} lost on group 3 and was chosen"
                );
            }
        }
        let decide = |r: &[f32]| match c.chosen {
            Some(k) => ex.fit(&LearnConfig::default().candidates[k]).best(r),
            None => ex.nearest(r),
        };
        assert!(right(&ex, decide, 3) >= near3);
        // Unjudged, the one candidate is taken as it is.
        let u = choose(&ex, &LearnConfig::unjudged(FitConfig::default()));
        assert_eq!((u.chosen, u.trials.len()), (Some(0), 0));
        // One group: nothing can be judged, and the nearest prototype decides.
        let one = ex.subset(|i| ex.group[i] == 0);
        assert_eq!(choose(&one, &LearnConfig::default()).chosen, None);
    }

    #[test]
    fn a_diagonal_layer_weighs_only_each_class_own_cost() {
        let ex = grouped(3, |_| false);
        let d = ex.fit(&FitConfig {
            form: Form::Diagonal,
            ..FitConfig::default()
        });
        for c in 0..3 {
            for j in (0..3).filter(|&j| j != c) {
                assert_eq!(d.weights[c * 3 + j], 0.0);
            }
            assert!(d.weights[c * 3 + c] < 0.0, "a nearer class scores higher");
        }
        // The cues' form: one scale on every class's own cost, no intercept, and the
        // cues weighed per class.
        let mut cued = ex.clone();
        cued.cues = vec!["periodicity".into(), "step_rate".into()];
        cued.x = ex
            .rows()
            .zip(&ex.y)
            .flat_map(|(r, &y)| r.iter().copied().chain([1.0, y as f32]))
            .collect();
        let c = cued.fit(&FitConfig {
            form: Form::Cues,
            ..FitConfig::default()
        });
        let w = 5;
        for k in 0..3 {
            assert_eq!(c.weights[k * w + k], c.weights[0]);
            for j in (0..3).filter(|&j| j != k) {
                assert_eq!(c.weights[k * w + j], 0.0);
            }
            assert_eq!(c.bias[k], 0.0);
        }
        assert!(c.weights[0] < 0.0);
        assert!(
            c.weights[2 * w + 4] > c.weights[4],
            "the cue that tells class 2 is weighed"
        );
    }
}
