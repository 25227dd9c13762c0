//! Evaluation: confusion matrices, precision and recall, the adjusted Rand index,
//! leave-one-group-out splits and the 1-nearest-neighbour DTW baseline.
//!
//! Pure code: no files, no printing. `motionwarp eval` (the I/O layer) loads the
//! clips and labels, and hands a per-fold fit/predict function to
//! [`leave_one_group_out`], so the same split logic serves the model-based
//! classifier and the [`nearest_neighbour`] baseline.

use crate::motion::Motion;
use crate::warp::{Sequence, Warper};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Counts of (true class, predicted class or rejection).
///
/// Rows are the true classes, columns the predicted classes followed by one
/// "rejected" column. Classes are sorted by name; a prediction of a class that is not
/// among the true classes gets its own column.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Confusion {
    /// Class names, rows and the first columns.
    pub classes: Vec<String>,
    /// `counts[truth][predicted]`, with column `classes.len()` for rejections.
    pub counts: Vec<Vec<usize>>,
}

impl Confusion {
    /// An empty matrix over `classes` (deduplicated and sorted).
    pub fn new<S: AsRef<str>>(classes: &[S]) -> Self {
        let mut c: Vec<String> = classes.iter().map(|s| s.as_ref().to_string()).collect();
        c.sort();
        c.dedup();
        let k = c.len();
        Confusion {
            classes: c,
            counts: vec![vec![0; k + 1]; k],
        }
    }

    /// Builds the matrix from paired truths and predictions (`None` = rejected).
    pub fn from_pairs<S: AsRef<str>, P: AsRef<str>>(truth: &[S], predicted: &[Option<P>]) -> Self {
        assert_eq!(truth.len(), predicted.len(), "one prediction per truth");
        let mut classes: Vec<&str> = truth.iter().map(|s| s.as_ref()).collect();
        classes.extend(predicted.iter().flatten().map(|p| p.as_ref()));
        let mut m = Confusion::new(&classes);
        for (t, p) in truth.iter().zip(predicted) {
            m.add(t.as_ref(), p.as_ref().map(|p| p.as_ref()));
        }
        m
    }

    fn index(&mut self, class: &str) -> usize {
        match self.classes.binary_search_by(|c| c.as_str().cmp(class)) {
            Ok(i) => i,
            Err(i) => {
                self.classes.insert(i, class.to_string());
                for row in &mut self.counts {
                    row.insert(i, 0);
                }
                let k = self.classes.len();
                self.counts.insert(i, vec![0; k + 1]);
                i
            }
        }
    }

    /// Counts one decision.
    pub fn add(&mut self, truth: &str, predicted: Option<&str>) {
        let p = predicted.map(|p| self.index(p));
        let t = self.index(truth);
        let col = p.unwrap_or(self.classes.len());
        self.counts[t][col] += 1;
    }

    /// Adds every count of `other` (classes are merged).
    pub fn merge(&mut self, other: &Confusion) {
        for (t, row) in other.classes.iter().zip(&other.counts) {
            for (p, &n) in row.iter().enumerate() {
                for _ in 0..n {
                    self.add(t, other.classes.get(p).map(String::as_str));
                }
            }
        }
    }

    /// Number of decisions.
    pub fn total(&self) -> usize {
        self.counts.iter().flatten().sum()
    }

    /// Correct decisions.
    pub fn correct(&self) -> usize {
        (0..self.classes.len()).map(|i| self.counts[i][i]).sum()
    }

    /// Rejected decisions.
    pub fn rejected(&self) -> usize {
        let k = self.classes.len();
        self.counts.iter().map(|r| r[k]).sum()
    }

    /// Correct / total; a rejection counts as wrong. `NaN` when empty.
    pub fn accuracy(&self) -> f64 {
        self.correct() as f64 / self.total() as f64
    }

    /// Of the clips predicted as class `i`, the share that are `i`; `None` when
    /// nothing was predicted as `i`.
    pub fn precision(&self, i: usize) -> Option<f64> {
        let predicted: usize = self.counts.iter().map(|r| r[i]).sum();
        (predicted > 0).then(|| self.counts[i][i] as f64 / predicted as f64)
    }

    /// Of the clips of class `i`, the share predicted as `i` (rejections count as
    /// misses); `None` when there are none.
    pub fn recall(&self, i: usize) -> Option<f64> {
        let actual: usize = self.counts[i].iter().sum();
        (actual > 0).then(|| self.counts[i][i] as f64 / actual as f64)
    }

    /// The matrix as an aligned text table, with precision and recall per class.
    pub fn to_text(&self) -> String {
        let k = self.classes.len();
        let w = self
            .classes
            .iter()
            .map(String::len)
            .max()
            .unwrap_or(5)
            .saturating_add(4 + self.classes.len().to_string().len())
            .max("truth \\ predicted".len());
        let cw = 5usize;
        let mut s = String::new();
        let _ = write!(s, "{:w$}", "truth \\ predicted");
        for c in 0..k {
            let _ = write!(s, " {:>cw$}", format!("[{c}]"));
        }
        let _ = writeln!(s, " {:>8} {:>7} {:>7}", "rejected", "recall", "prec.");
        for (i, row) in self.counts.iter().enumerate() {
            let _ = write!(s, "{:w$}", format!("[{i}] {}", self.classes[i]));
            for &n in &row[..k] {
                let _ = write!(s, " {n:>cw$}");
            }
            let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
            let _ = writeln!(
                s,
                " {:>8} {:>7} {:>7}",
                row[k],
                fmt(self.recall(i)),
                fmt(self.precision(i))
            );
        }
        let _ = writeln!(
            s,
            "accuracy {:.4} ({} of {}), rejected {}",
            self.accuracy(),
            self.correct(),
            self.total(),
            self.rejected()
        );
        s
    }
}

/// Adjusted Rand index of two labellings of the same items (Hubert & Arabie):
/// 1 for identical partitions, about 0 for chance agreement. 1 when both put
/// every item in one group (or there are fewer than two items).
pub fn adjusted_rand_index<A: Ord, B: Ord>(a: &[A], b: &[B]) -> f64 {
    assert_eq!(a.len(), b.len(), "labellings of different lengths");
    let n = a.len();
    if n < 2 {
        return 1.0;
    }
    let mut table: BTreeMap<(&A, &B), u64> = BTreeMap::new();
    let mut ra: BTreeMap<&A, u64> = BTreeMap::new();
    let mut rb: BTreeMap<&B, u64> = BTreeMap::new();
    for (x, y) in a.iter().zip(b) {
        *table.entry((x, y)).or_default() += 1;
        *ra.entry(x).or_default() += 1;
        *rb.entry(y).or_default() += 1;
    }
    let c2 = |k: u64| (k * k.saturating_sub(1) / 2) as f64;
    let index: f64 = table.values().map(|&k| c2(k)).sum();
    let sa: f64 = ra.values().map(|&k| c2(k)).sum();
    let sb: f64 = rb.values().map(|&k| c2(k)).sum();
    let expected = sa * sb / c2(n as u64);
    let max = 0.5 * (sa + sb);
    if (max - expected).abs() < 1e-12 {
        return 1.0;
    }
    (index - expected) / (max - expected)
}

/// One split of leave-one-group-out: train on every item outside `group`, test on it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Fold {
    /// The held-out group value.
    pub group: String,
    /// Indices of the training items.
    pub train: Vec<usize>,
    /// Indices of the test items (those whose group is `group`).
    pub test: Vec<usize>,
}

/// The leave-one-group-out folds of `groups` (one per distinct value, sorted).
pub fn hold_out_folds<S: AsRef<str>>(groups: &[S]) -> Vec<Fold> {
    let mut values: Vec<&str> = groups.iter().map(|g| g.as_ref()).collect();
    values.sort();
    values.dedup();
    values
        .into_iter()
        .map(|g| {
            let (test, train): (Vec<usize>, Vec<usize>) =
                (0..groups.len()).partition(|&i| groups[i].as_ref() == g);
            Fold {
                group: g.to_string(),
                train,
                test,
            }
        })
        .collect()
}

/// The result of one fold.
#[derive(Clone, Debug)]
pub struct FoldResult {
    /// The held-out group.
    pub group: String,
    /// Decisions on the held-out items.
    pub confusion: Confusion,
}

/// Per-fold results and their pooled confusion.
#[derive(Clone, Debug)]
pub struct HoldOutReport {
    /// One entry per held-out group.
    pub folds: Vec<FoldResult>,
    /// All folds' decisions together.
    pub pooled: Confusion,
}

impl HoldOutReport {
    /// Mean of the per-fold accuracies (each fold weighs the same).
    pub fn mean_accuracy(&self) -> f64 {
        self.folds
            .iter()
            .map(|f| f.confusion.accuracy())
            .sum::<f64>()
            / self.folds.len() as f64
    }
}

/// Runs leave-one-group-out: for every fold, `fit_predict(train, test)` returns one
/// decision (class or `None` = rejected) per test index, scored against `labels`.
pub fn leave_one_group_out<S, G, F, E>(
    labels: &[S],
    groups: &[G],
    mut fit_predict: F,
) -> Result<HoldOutReport, E>
where
    S: AsRef<str>,
    G: AsRef<str>,
    F: FnMut(&Fold) -> Result<Vec<Option<String>>, E>,
{
    assert_eq!(labels.len(), groups.len(), "one group per label");
    let mut pooled = Confusion::new(labels);
    let mut folds = Vec::new();
    for fold in hold_out_folds(groups) {
        let pred = fit_predict(&fold)?;
        assert_eq!(pred.len(), fold.test.len(), "one decision per test item");
        let truth: Vec<&str> = fold.test.iter().map(|&i| labels[i].as_ref()).collect();
        let confusion = Confusion::from_pairs(&truth, &pred);
        pooled.merge(&confusion);
        folds.push(FoldResult {
            group: fold.group,
            confusion,
        });
    }
    Ok(HoldOutReport { folds, pooled })
}

/// How a warp cost is turned into a nearest-neighbour distance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum CostNorm {
    /// The raw cost (a sum along the path, so it grows with the lengths).
    #[default]
    None,
    /// Cost divided by `n + m`, the frames of both clips: a per-frame cost, so long
    /// clips are not penalised against short ones.
    Length,
}

impl CostNorm {
    fn factor(self, n: usize, m: usize) -> f32 {
        match self {
            CostNorm::None => 1.0,
            CostNorm::Length => 1.0 / (n + m).max(1) as f32,
        }
    }
}

/// Index of the training sequence nearest to `query` (warping `query` onto each
/// candidate, as the classifier warps a candidate onto a prototype) and its
/// distance. Early abandoning at the best distance so far keeps it exact and cheap.
/// `None` when `train` is empty.
pub fn nearest_neighbour(
    warper: &mut Warper,
    norm: CostNorm,
    train: &[&Sequence],
    query: &Sequence,
) -> Option<(usize, f32)> {
    let mut best: Option<(usize, f32)> = None;
    for (i, cand) in train.iter().enumerate() {
        let f = norm.factor(cand.frames(), query.frames());
        let limit = best.map_or(f32::INFINITY, |(_, d)| d / f);
        if let Some(c) = warper.cost_below(cand, query, limit) {
            let d = c * f;
            if best.is_none_or(|(_, b)| d < b) {
                best = Some((i, d));
            }
        }
    }
    best
}

/// Every item with the label of its nearest neighbour among the items of other
/// groups: leave-one-group-out 1-NN in one pass (each fold's training set is
/// "every other group"). `make_warper` builds one warper per worker thread.
pub fn nearest_neighbour_by_group<G, W>(
    seqs: &[Sequence],
    labels: &[String],
    groups: &[G],
    norm: CostNorm,
    make_warper: W,
) -> Vec<Option<String>>
where
    G: AsRef<str> + Sync,
    W: Fn() -> Warper + Sync,
{
    use rayon::prelude::*;
    assert_eq!(seqs.len(), labels.len());
    assert_eq!(seqs.len(), groups.len());
    (0..seqs.len())
        .into_par_iter()
        .map_init(&make_warper, |w, i| {
            let idx: Vec<usize> = (0..seqs.len())
                .filter(|&j| j != i && groups[j].as_ref() != groups[i].as_ref())
                .collect();
            let train: Vec<&Sequence> = idx.iter().map(|&j| &seqs[j]).collect();
            nearest_neighbour(w, norm, &train, &seqs[i]).map(|(k, _)| labels[idx[k]].clone())
        })
        .collect()
}

/// Per-curve weighting of the warp cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Weights {
    /// All curves weigh 1.
    None,
    /// 1 / (floored) standard deviation of each curve.
    Std,
    /// 1 / (floored) RMS standard deviation of each joint's curves.
    JointStd,
}

/// Curve weights from the spread of every curve over all frames of `seqs`, scaled to
/// mean 1 (`None` for [`Weights::None`]); `floor` is a fraction of the median deviation.
///
/// Dividing a curve by `s` scales every measure's element cost of that curve by `1/s`
/// (`1/s²` for the product form), so weights are the cheap way to z-normalise.
pub fn spread_weights(
    seqs: &[Sequence],
    names: &[String],
    kind: Weights,
    floor: f32,
) -> Option<Vec<f32>> {
    if kind == Weights::None {
        return None;
    }
    let c = names.len();
    let (mut n, mut sum, mut sq) = (0f64, vec![0f64; c], vec![0f64; c]);
    for s in seqs {
        for f in s.values.chunks_exact(c) {
            n += 1.0;
            for k in 0..c {
                sum[k] += f[k] as f64;
                sq[k] += (f[k] as f64).powi(2);
            }
        }
    }
    let mut sd: Vec<f64> = (0..c)
        .map(|k| (sq[k] / n - (sum[k] / n).powi(2)).max(0.0).sqrt())
        .collect();
    if kind == Weights::JointStd {
        let mut k = 0;
        while k < c {
            let j = Motion::joint_of(&names[k]);
            let end = (k..c)
                .find(|&e| Motion::joint_of(&names[e]) != j)
                .unwrap_or(c);
            let rms = (sd[k..end].iter().map(|v| v * v).sum::<f64>() / (end - k) as f64).sqrt();
            sd[k..end].iter_mut().for_each(|v| *v = rms);
            k = end;
        }
    }
    let mut sorted = sd.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let median = sorted[c / 2];
    let fl = (median * floor as f64).max(1e-6);
    let w: Vec<f64> = sd.iter().map(|&v| 1.0 / v.max(fl)).collect();
    let mean = w.iter().sum::<f64>() / c as f64;
    Some(w.iter().map(|v| (v / mean) as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_confusion() {
        let truth = ["a", "a", "a", "b", "b", "c"];
        let pred = [Some("a"), Some("b"), None, Some("b"), Some("a"), Some("c")];
        let m = Confusion::from_pairs(&truth, &pred);
        assert_eq!(m.classes, vec!["a", "b", "c"]);
        assert_eq!(
            m.counts,
            vec![vec![1, 1, 0, 1], vec![1, 1, 0, 0], vec![0, 0, 1, 0]]
        );
        assert_eq!(m.correct(), 3);
        assert_eq!(m.rejected(), 1);
        assert!((m.accuracy() - 0.5).abs() < 1e-12);
        assert_eq!(m.precision(0), Some(0.5));
        assert_eq!(m.recall(0), Some(1.0 / 3.0));
        assert_eq!(m.precision(1), Some(0.5));
        assert_eq!(m.recall(1), Some(0.5));
        assert_eq!(m.precision(2), Some(1.0));
        let text = m.to_text();
        assert!(
            text.contains("accuracy 0.5000 (3 of 6), rejected 1"),
            "{text}"
        );
    }

    #[test]
    fn unseen_predicted_class_gets_a_column_and_merge_adds() {
        let mut m = Confusion::from_pairs(&["a"], &[Some("z")]);
        assert_eq!(m.classes, vec!["a", "z"]);
        assert_eq!(m.recall(1), None);
        assert_eq!(m.precision(1), Some(0.0));
        let other = Confusion::from_pairs(&["a", "b"], &[Some("a"), None]);
        m.merge(&other);
        assert_eq!(m.classes, vec!["a", "b", "z"]);
        assert_eq!(m.total(), 3);
        assert_eq!(m.correct(), 1);
        assert_eq!(m.counts[1][3], 1);
    }

    #[test]
    fn ari_of_known_partitions() {
        assert_eq!(adjusted_rand_index(&[0, 0, 1, 1], &[5, 5, 7, 7]), 1.0);
        // Worked example: a = {0,0,0,1,1,1}, b = {0,0,1,1,2,2}: index 2, sa 6, sb 3,
        // expected 6·3/15 = 1.2, max 4.5 → (2 − 1.2)/(4.5 − 1.2) = 0.2424…
        let r = adjusted_rand_index(&[0, 0, 0, 1, 1, 1], &[0, 0, 1, 1, 2, 2]);
        assert!((r - 0.8 / 3.3).abs() < 1e-12, "{r}");
    }

    #[test]
    fn spread_weights_are_inverse_deviations() {
        let names: Vec<String> = ["a.X", "a.Y", "b.X"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        // Curve deviations 1, 2, 0 (constant): plain z-normalisation would give the
        // constant curve an unbounded weight; a floor of half the median (1) caps it.
        let s = Sequence::from_values(&[-1.0, -2.0, 5.0, 1.0, 2.0, 5.0], 3);
        let w = spread_weights(std::slice::from_ref(&s), &names, Weights::Std, 0.5).unwrap();
        let raw = [1.0, 0.5, 2.0];
        let mean = raw.iter().sum::<f32>() / 3.0;
        for (x, r) in w.iter().zip(raw) {
            assert!((x - r / mean).abs() < 1e-6, "{w:?}");
        }
        // Per joint: joint a has RMS deviation sqrt((1 + 4) / 2), the median; joint b
        // is floored at half of it.
        let w = spread_weights(std::slice::from_ref(&s), &names, Weights::JointStd, 0.5).unwrap();
        assert_eq!(w[0], w[1]);
        assert!((w[0] / w[2] - 0.5).abs() < 1e-5, "{w:?}");
        assert_eq!(spread_weights(&[s], &names, Weights::None, 0.5), None);
    }

    #[test]
    fn folds_partition_the_items() {
        let g = ["x", "y", "x", "z", "y"];
        let folds = hold_out_folds(&g);
        assert_eq!(folds.len(), 3);
        assert_eq!(folds[0].group, "x");
        assert_eq!(folds[0].test, vec![0, 2]);
        assert_eq!(folds[0].train, vec![1, 3, 4]);
        for f in &folds {
            assert!(f.test.iter().all(|&i| g[i] == f.group));
            assert!(f.train.iter().all(|&i| g[i] != f.group));
            assert_eq!(f.test.len() + f.train.len(), g.len());
        }
    }

    #[test]
    fn leave_one_group_out_scores_each_fold() {
        let labels = ["a", "b", "a", "b"];
        let groups = ["s1", "s1", "s2", "s2"];
        // A "classifier" that always says "a": half right in every fold.
        let r = leave_one_group_out::<_, _, _, ()>(&labels, &groups, |f| {
            Ok(f.test.iter().map(|_| Some("a".to_string())).collect())
        })
        .unwrap();
        assert_eq!(r.folds.len(), 2);
        assert!((r.mean_accuracy() - 0.5).abs() < 1e-12);
        assert_eq!(r.pooled.total(), 4);
    }
}
