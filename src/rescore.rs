//! The discriminative layer over the prototypes: a multinomial logistic regression that
//! reads, for a candidate, the log of each class's nearest normalised cost and says which
//! class it is.
//!
//! Why: the nearest prototype alone compares one class's cost with another's as if a cost
//! meant the same in every class. It does not. A both-hands raise of an unseen style sits
//! close to the one-hand raises (its other arm barely differs from a rest pose), and a
//! vigorous walk close to a run; a class whose clips vary more has larger costs for its
//! own members. Weights over all classes' costs learn those relations: "near both the
//! left-hand and the right-hand raise means both hands". On the Bandai clips held out by
//! style it takes clip accuracy from 0.883 to about 0.94 (docs/evaluation.md).
//!
//! The examples it learns from must look like what it will be asked about, so they are
//! costs of clips of a training group *held out* from the model they are measured against
//! ([`crate::train::held_out`]): costs of a model's own members to its prototypes are far
//! smaller than any new performer's.
//!
//! It decides between classes only. The cost gates, the motion gates and the acceptance
//! rule still judge the winning class's nearest cluster, so rejection means what it did.

use serde::{Deserialize, Serialize};

/// Costs below this are taken as this before the logarithm (an exact copy of a prototype).
pub const COST_FLOOR: f32 = 1e-4;

/// Learning settings of [`Rescorer::fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitConfig {
    /// L2 penalty on the weights (per example's mean loss). Picked by leave-one-group-out
    /// inside the training styles of each Bandai fold (four of five folds chose it).
    pub l2: f32,
    /// Gradient steps (Adam).
    pub steps: usize,
    /// Adam's step size.
    pub rate: f32,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            l2: 1e-3,
            steps: 1500,
            rate: 0.02,
        }
    }
}

/// A learned rescoring of classes from their nearest costs (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rescorer {
    /// The classes, in the order of the features and of the scores.
    pub classes: Vec<String>,
    /// `K × K` weights, row-major: `weights[k·K + j]` weighs class `j`'s log cost in
    /// class `k`'s score.
    pub weights: Vec<f32>,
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
        if self.weights.len() != k * k || self.bias.len() != k {
            return Err(format!(
                "rescore: {k} classes need {} weights and {k} intercepts, found {} and {}",
                k * k,
                self.weights.len(),
                self.bias.len()
            ));
        }
        if let Some(v) = self
            .weights
            .iter()
            .chain(&self.bias)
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
    /// [`Rescorer::feature`]).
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

    /// Class `c`'s score for the features `x`.
    pub fn score(&self, x: &[f32], c: usize) -> f32 {
        let k = self.classes.len();
        self.bias[c]
            + self.weights[c * k..(c + 1) * k]
                .iter()
                .zip(x)
                .map(|(w, x)| w * x)
                .sum::<f32>()
    }

    /// Fits the weights to examples `x` (`y.len()` rows of one feature per class) of
    /// classes `y` by gradient descent on the mean log loss plus [`FitConfig::l2`].
    /// Deterministic. Starts from "the nearest class wins" (a negative diagonal).
    pub fn fit(classes: Vec<String>, x: &[f32], y: &[usize], cfg: &FitConfig) -> Rescorer {
        let k = classes.len();
        let n = y.len();
        assert_eq!(x.len(), n * k, "one feature per class and example");
        let dims = k * k + k;
        let mut p = vec![0f64; dims];
        for c in 0..k {
            p[c * k + c] = -5.0;
        }
        let (mut m1, mut m2) = (vec![0f64; dims], vec![0f64; dims]);
        let mut g = vec![0f64; dims];
        let mut z = vec![0f64; k];
        let (b1, b2) = (0.9f64, 0.999f64);
        for t in 1..=cfg.steps {
            g.iter_mut().for_each(|v| *v = 0.0);
            for (row, &yi) in x.chunks_exact(k).zip(y) {
                for (c, zc) in z.iter_mut().enumerate() {
                    *zc = p[k * k + c] + (0..k).map(|j| p[c * k + j] * row[j] as f64).sum::<f64>();
                }
                let top = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let sum: f64 = z.iter().map(|v| (v - top).exp()).sum();
                for c in 0..k {
                    let d = (z[c] - top).exp() / sum - if c == yi { 1.0 } else { 0.0 };
                    let d = d / n as f64;
                    for j in 0..k {
                        g[c * k + j] += d * row[j] as f64;
                    }
                    g[k * k + c] += d;
                }
            }
            for i in 0..k * k {
                g[i] += 2.0 * cfg.l2 as f64 * p[i];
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
            weights: p[..k * k].iter().map(|&v| v as f32).collect(),
            bias: p[k * k..].iter().map(|&v| v as f32).collect(),
            examples: n,
            fit_accuracy: 0.0,
        };
        let right = x
            .chunks_exact(k)
            .zip(y)
            .filter(|(row, &yi)| r.best(row) == yi)
            .count();
        r.fit_accuracy = right as f32 / n.max(1) as f32;
        r
    }
}

/// Learns a rescorer from held-out folds: each fold's test clips are classified against
/// its model (every cluster warped), and each class's nearest cost is one feature.
/// `None` when there are fewer than two classes or no example.
pub fn learn(
    folds: &[crate::train::HeldOut],
    clips: &[crate::motion::Motion],
    labels: &[String],
    cfg: &FitConfig,
) -> Result<Option<Rescorer>, String> {
    use rayon::prelude::*;
    let mut classes: Vec<String> = labels.to_vec();
    classes.sort();
    classes.dedup();
    let k = classes.len();
    if k < 2 {
        return Ok(None);
    }
    let rows: Vec<Vec<(Vec<f32>, usize)>> = folds
        .par_iter()
        .map(|f| -> Result<Vec<(Vec<f32>, usize)>, String> {
            let mut c = crate::classify::Classifier::try_new(&f.model)?;
            let mut out = Vec::with_capacity(f.test.len());
            for &i in &f.test {
                let costs = c.cluster_costs(&clips[i]).map_err(|e| e.to_string())?;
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
                    .collect();
                let y = classes.binary_search(&labels[i]).expect("a training label");
                out.push((x, y));
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    let (x, y): (Vec<Vec<f32>>, Vec<usize>) = rows.into_iter().flatten().unzip();
    if y.is_empty() {
        return Ok(None);
    }
    Ok(Some(Rescorer::fit(classes, &x.concat(), &y, cfg)))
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
        let r = Rescorer::fit(names(3), &x, &y, &FitConfig::default());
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
        assert_eq!(r, Rescorer::fit(names(3), &x, &y, &FitConfig::default()));
    }

    #[test]
    fn validate_names_what_is_wrong() {
        let mut r = Rescorer::fit(
            names(2),
            &[0.0, 1.0, 1.0, 0.0],
            &[0, 1],
            &FitConfig::default(),
        );
        assert!(r.validate(&names(3)).unwrap_err().contains("c2"));
        r.bias.pop();
        assert!(r.validate(&names(2)).unwrap_err().contains("intercepts"));
    }
}
