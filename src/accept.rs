//! The learned acceptance rule of spotting: which candidates the stream's cutter found are
//! whole gestures.
//!
//! The model's gates (cost, energy, directness) are learned from whole clips, one cluster
//! at a time; on a live stream they let through rests, drifts between poses, pieces of
//! longer gestures and wrong classes, and they turn away whole gestures of a style they
//! never saw. This rule is learned from what a spotter actually meets: streams composed
//! from the training clips ([`crate::compose`]: rests, short rests, each clip followed by a
//! piece of another, an idle performer with sensor noise), cut by the
//! [`crate::segment::Segmenter`] trying every candidate it may be asked about (each segment
//! alone and joined to the rejected ones before it), every candidate labelled *positive*
//! when it has a clip's label and covers that clip (most of the clip inside it, most of it
//! inside the clip) and *negative* otherwise. Where a model has a rule, the rule stands in
//! for the gates: it reads the quantities they test.
//! Inner leave-one-group-out: the candidates of each training group (a performer style)
//! come from a model trained without that group, so what the rule learns is how an *unseen*
//! style's candidates look, and styles training never saw are not rejected for being new.
//!
//! The rule is a logistic model over [`FEATURES`] (a handful of dimensionless numbers, so
//! it stays explainable: each weight says how much a feature counts), standardised, with a
//! threshold on its probability. The candidates are cut at each of
//! [`LearnConfig::rest_scales`] × the segmenter's stillness threshold, a rule is fitted to
//! each set, the segmenter's decisions are replayed with it on the inner folds' streams at
//! each of [`LearnConfig::thresholds`] (and the threshold best for the candidates alone),
//! and the scale and threshold whose events score the best F1 (events on the pieces left
//! out; at most [`LearnConfig::idle_budget`] false labels a minute of the idle performers)
//! are kept with the rule ([`AcceptRule::rest_scale`]): how slow an unseen style may move
//! and still be cut, and how sure the rule must be. It is stored in the model file
//! ([`crate::model::Model::accept`]); a model without one spots with its gates only.

// The fitting is small dense linear algebra: indices read like the formulas.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

/// Number of features a rule may read: what [`crate::classify::Classifier::evidence`]
/// measures of the decision, then how the spotter cut the candidate (from
/// [`CUT_FEATURES`] on). A rule reads any of them, by name, so a rule stays readable when
/// features are added.
pub const N_FEATURES: usize = 9;

/// The features, in order: what [`crate::classify::Classifier::evidence`] measures of a
/// decision, then (from [`CUT_FEATURES`] on) what the segmenter knows of how it cut the
/// candidate.
pub const FEATURES: [&str; N_FEATURES] = [
    // ln(c / τ): how far inside its cost gate the winner is.
    "log_cost_over_gate",
    // ln(path length / the prototype's): a piece or a rest moves less than a gesture.
    "log_energy_ratio",
    // |last − first| / path length: a drift between poses goes straight.
    "directness",
    // ln(frames / the prototype's frames).
    "log_length_ratio",
    // ln(nearest other class's cost / the winner's), capped: how sure the choice is.
    "log_margin",
    // 1 when the candidate is segments joined across pauses, 0 for one segment alone.
    "joined",
    // How many earlier segments were joined to it (0–3).
    "pieces_joined",
    // |last − first| / path length by the segmenter's steady speed (over 0.2 s, so sensor
    // noise counts little): a drift between poses goes straight even under noise.
    "steady_directness",
    // ln(the candidate's peak steady speed / the stillness threshold): noise and slow
    // drifts barely cross the threshold, gestures peak well above it.
    "log_peak_over_threshold",
];

/// Where the segmenter's own features start in [`FEATURES`]: how it cut the candidate,
/// which [`crate::classify::Classifier::evidence`] cannot know and leaves 0.
pub const CUT_FEATURES: usize = 5;

/// A learned accept/reject rule: `p = σ(bias + Σ w_k (x_k − mean_k) / scale_k)`, accepted
/// when `p ≥ threshold`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AcceptRule {
    /// The names of the features it reads, from [`FEATURES`] (checked on load).
    pub features: Vec<String>,
    /// Per-feature mean of the training candidates.
    pub mean: Vec<f32>,
    /// Per-feature standard deviation of the training candidates (floored).
    pub scale: Vec<f32>,
    /// Per-feature weight on the standardised feature.
    pub weights: Vec<f32>,
    /// Intercept.
    pub bias: f32,
    /// Accept when the probability is at least this.
    pub threshold: f32,
    /// Candidates it was learned from: positives, negatives.
    pub positives: usize,
    /// See `positives`.
    pub negatives: usize,
    /// The segmenter's stillness threshold the rule was learned with, as a multiple of the
    /// configured one ([`crate::segment::SegmentConfig::rest_fraction`] and `noise_factor`):
    /// chosen among [`LearnConfig::rest_scales`] by the F1 of the inner folds, so how slow a
    /// movement may be and still count as one is learned from styles the held-out models
    /// never saw. A segmenter using the rule cuts with it. 1 in models older than version 7.
    #[serde(default = "one")]
    pub rest_scale: f32,
    /// The lead-in ratio the segmenter retried rejected segments with while the rule was
    /// learned ([`crate::segment::SegmentConfig::lead_in`]); 0 in models older than
    /// version 8, whose rules never saw such a candidate: a segmenter using the rule
    /// retries only when the rule learned with retries.
    #[serde(default)]
    pub lead_in: f32,
    /// The event F1 the rule reaches on the inner folds' streams, its decisions replayed as
    /// a segmenter makes them (see [`learn`]); 0 in models older than version 7.
    #[serde(default)]
    pub f1: f32,
}

fn one() -> f32 {
    1.0
}

impl AcceptRule {
    /// The probability that the candidate with features `x` is a whole gesture.
    pub fn probability(&self, x: &[f32; N_FEATURES]) -> f32 {
        let mut z = self.bias;
        for (k, name) in self.features.iter().enumerate() {
            // Validated: every name is one of FEATURES.
            let i = FEATURES.iter().position(|f| f == name).unwrap_or(0);
            z += self.weights[k] * (x[i] - self.mean[k]) / self.scale[k];
        }
        1.0 / (1.0 + (-z).exp())
    }

    /// Whether the candidate is accepted.
    pub fn accepts(&self, x: &[f32; N_FEATURES]) -> bool {
        self.probability(x) >= self.threshold
    }

    /// What is wrong with a rule read from a file, if anything.
    pub fn validate(&self) -> Result<(), String> {
        for (i, f) in self.features.iter().enumerate() {
            if !FEATURES.contains(&f.as_str()) || self.features[..i].contains(f) {
                return Err(format!(
                    "accept.features holds `{f}`, which is unknown or repeated (this motionwarp reads {FEATURES:?}): retrain the model"
                ));
            }
        }
        let k = self.features.len();
        for (name, v) in [
            ("mean", &self.mean),
            ("scale", &self.scale),
            ("weights", &self.weights),
        ] {
            if v.len() != k || v.iter().any(|x| !x.is_finite()) {
                return Err(format!(
                    "accept.{name} must hold {k} finite numbers, one per feature"
                ));
            }
        }
        if self.scale.iter().any(|&s| s <= 0.0) {
            return Err("accept.scale must be positive".into());
        }
        if !self.bias.is_finite() || !(0.0..=1.0).contains(&self.threshold) {
            return Err("accept.bias must be finite and accept.threshold in [0, 1]".into());
        }
        if !(self.rest_scale.is_finite() && self.rest_scale > 0.0) {
            return Err("accept.rest_scale must be a positive number".into());
        }
        if !(self.lead_in.is_finite() && self.lead_in >= 0.0) {
            return Err("accept.lead_in must be a number ≥ 0".into());
        }
        Ok(())
    }

    /// Fits the rule to candidates `x` labelled `y` (true: a whole gesture), with `clips`
    /// the number of gestures the candidates came from (a clip no positive candidate
    /// covers is a miss whatever the rule does): L2-regularised logistic regression on
    /// standardised features, then the threshold that maximises F1. `None` without both
    /// positives and negatives.
    pub fn fit(x: &[[f32; N_FEATURES]], y: &[bool], clips: usize) -> Option<AcceptRule> {
        let n = x.len();
        let positives = y.iter().filter(|&&p| p).count();
        if n == 0 || positives == 0 || positives == n {
            return None;
        }
        let mut mean = [0f64; N_FEATURES];
        let mut scale = [0f64; N_FEATURES];
        for r in x {
            for k in 0..N_FEATURES {
                mean[k] += r[k] as f64 / n as f64;
            }
        }
        for r in x {
            for k in 0..N_FEATURES {
                scale[k] += (r[k] as f64 - mean[k]).powi(2) / n as f64;
            }
        }
        for s in &mut scale {
            *s = s.sqrt().max(1e-3);
        }
        let z: Vec<[f64; N_FEATURES]> = x
            .iter()
            .map(|r| std::array::from_fn(|k| (r[k] as f64 - mean[k]) / scale[k]))
            .collect();
        // Newton's method: a handful of well-conditioned steps on a convex problem.
        let lambda = 1e-2 * n as f64;
        let mut w = [0f64; N_FEATURES + 1];
        for _ in 0..50 {
            let mut g = [0f64; N_FEATURES + 1];
            let mut h = [[0f64; N_FEATURES + 1]; N_FEATURES + 1];
            for (zi, &yi) in z.iter().zip(y) {
                let xi: [f64; N_FEATURES + 1] =
                    std::array::from_fn(|k| if k == N_FEATURES { 1.0 } else { zi[k] });
                let p = 1.0 / (1.0 + (-dot(&w, &xi)).exp());
                let r = p - if yi { 1.0 } else { 0.0 };
                for a in 0..=N_FEATURES {
                    g[a] += r * xi[a];
                    for b in 0..=N_FEATURES {
                        h[a][b] += p * (1.0 - p) * xi[a] * xi[b];
                    }
                }
            }
            for a in 0..N_FEATURES {
                g[a] += lambda * w[a];
                h[a][a] += lambda;
            }
            h[N_FEATURES][N_FEATURES] += 1e-9;
            let step = solve(h, g)?;
            let mut moved = 0f64;
            for a in 0..=N_FEATURES {
                w[a] -= step[a];
                moved = moved.max(step[a].abs());
            }
            if moved < 1e-8 {
                break;
            }
        }
        let mut rule = AcceptRule {
            features: FEATURES.iter().map(|s| s.to_string()).collect(),
            mean: mean.map(|m| m as f32).to_vec(),
            scale: scale.map(|s| s as f32).to_vec(),
            weights: w[..N_FEATURES].iter().map(|&v| v as f32).collect(),
            bias: w[N_FEATURES] as f32,
            threshold: 0.5,
            positives,
            negatives: n - positives,
            rest_scale: 1.0,
            lead_in: 0.0,
            f1: 0.0,
        };
        // The threshold with the best F1 over the candidates: precision over what it
        // accepts, recall over every clip.
        let mut scored: Vec<(f32, bool)> = x
            .iter()
            .map(|r| rule.probability(r))
            .zip(y.iter().copied())
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut tp, mut accepted, mut best) = (0usize, 0usize, (0f64, 0.5f32));
        for (i, &(p, yi)) in scored.iter().enumerate() {
            accepted += 1;
            tp += yi as usize;
            // Only between distinct probabilities can a threshold fall.
            if scored.get(i + 1).is_some_and(|n| n.0 == p) {
                continue;
            }
            let f1 = 2.0 * tp as f64 / (accepted + clips.max(positives)) as f64;
            if f1 > best.0 {
                best = (f1, p);
            }
        }
        rule.threshold = best.1.clamp(0.0, 1.0);
        rule.f1 = best.0 as f32;
        Some(rule)
    }
}

fn dot(a: &[f64; N_FEATURES + 1], b: &[f64; N_FEATURES + 1]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solves `h · s = g` by Gaussian elimination with partial pivoting.
fn solve(
    mut h: [[f64; N_FEATURES + 1]; N_FEATURES + 1],
    mut g: [f64; N_FEATURES + 1],
) -> Option<[f64; N_FEATURES + 1]> {
    let n = N_FEATURES + 1;
    for c in 0..n {
        let p = (c..n).max_by(|&a, &b| h[a][c].abs().total_cmp(&h[b][c].abs()))?;
        if h[p][c].abs() < 1e-12 {
            return None;
        }
        h.swap(c, p);
        g.swap(c, p);
        for r in c + 1..n {
            let f = h[r][c] / h[c][c];
            for k in c..n {
                h[r][k] -= f * h[c][k];
            }
            g[r] -= f * g[c];
        }
    }
    let mut s = [0f64; N_FEATURES + 1];
    for r in (0..n).rev() {
        let t: f64 = (r + 1..n).map(|k| h[r][k] * s[k]).sum();
        s[r] = (g[r] - t) / h[r][r];
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_a_separable_rule_and_round_trips() {
        // Whole gestures are cheap and long enough; pieces are short.
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..40 {
            let t = i as f32 / 40.0;
            // How the candidate was cut, alike in both: it says nothing here.
            let (j, k) = ((i % 2) as f32, (i % 3) as f32);
            x.push([-1.0 + 0.3 * t, 0.0, 0.2, 0.0 + 0.1 * t, 0.5, j, k, j, k]);
            y.push(true);
            x.push([-0.8 + 0.3 * t, -0.5, 0.2, -0.9 + 0.1 * t, 0.3, j, k, j, k]);
            y.push(false);
        }
        let rule = AcceptRule::fit(&x, &y, 40).expect("both classes");
        assert!(rule.validate().is_ok());
        let right = x
            .iter()
            .zip(&y)
            .filter(|(r, &t)| rule.accepts(r) == t)
            .count();
        assert_eq!(right, 80, "{rule:?}");
        // The length ratio separates the two: it carries the weight.
        assert!(rule.weights[3] > rule.weights[0].abs(), "{rule:?}");
        let back: AcceptRule =
            serde_json::from_str(&serde_json::to_string(&rule).unwrap()).unwrap();
        assert_eq!(back, rule);
        // Features are read by name: the same rule written in another order, or reading
        // fewer features, decides the same.
        let mut shuffled = rule.clone();
        let order = [4, 2, 0, 6, 8, 3, 1, 7, 5];
        for v in [
            &mut shuffled.mean,
            &mut shuffled.scale,
            &mut shuffled.weights,
        ] {
            *v = order.iter().map(|&k| v[k]).collect();
        }
        shuffled.features = order.iter().map(|&k| rule.features[k].clone()).collect();
        assert!(shuffled.validate().is_ok());
        let mut fewer = rule.clone();
        for v in [&mut fewer.mean, &mut fewer.scale, &mut fewer.weights] {
            v.remove(2);
        }
        fewer.features.remove(2);
        assert!(fewer.validate().is_ok());
        for r in &x {
            assert!((shuffled.probability(r) - rule.probability(r)).abs() < 1e-5);
            // Directness (dropped) is 0.2 in every candidate: its term is constant.
            let without = rule.weights[2] * (0.2 - rule.mean[2]) / rule.scale[2];
            let z = |p: f32| (p / (1.0 - p)).ln();
            assert!((z(fewer.probability(r)) + without - z(rule.probability(r))).abs() < 1e-3);
        }
        let mut twice = rule.clone();
        twice.features[1] = twice.features[0].clone();
        assert!(twice.validate().unwrap_err().contains("repeated"));
    }

    /// The decisions replayed from collected candidates are a live segmenter's: the first
    /// accepted candidate of a closing segment is its event, a rejected segment is held
    /// for the next to join, and a joined candidate over a segment no longer held (it was
    /// part of an event) is never met.
    #[test]
    fn replayed_decisions_follow_the_segmenter() {
        // A rule that accepts when the margin (feature 4) is positive.
        let mut rule = AcceptRule::fit(
            &[[0.0; N_FEATURES], {
                let mut x = [0.0; N_FEATURES];
                x[4] = 1.0;
                x
            }],
            &[false, true],
            1,
        )
        .unwrap();
        rule.threshold = 0.5;
        let sure = |yes: bool| {
            let mut x = [0.0; N_FEATURES];
            x[4] = if yes { 1.0 } else { -1.0 };
            x
        };
        assert!(rule.accepts(&sure(true)) && !rule.accepts(&sure(false)));
        let c = |start, end, emitted| crate::score::Spotted {
            label: "g".into(),
            start,
            end,
            emitted,
        };
        // Segment A (0–9) rejected; B (12–20) rejected alone, accepted joined to A; C
        // (25–30) rejected alone, and its join to B (collected, as if B had been
        // rejected) is not met live: B went into the event; C joined to nothing held.
        let found = vec![
            c(0, 9, 10),
            c(12, 20, 21),
            c(0, 20, 21),
            c(25, 30, 31),
            c(12, 30, 31),
            c(40, 50, 51),
        ];
        let joined = vec![0, 0, 1, 0, 1, 0];
        let x = [
            sure(false),
            sure(false),
            sure(true),
            sure(false),
            sure(true),
            sure(true),
        ];
        let holds = [0, 12, 12, 25, 25, 40].map(Some).to_vec();
        let tried = Tried {
            first: 0,
            found,
            joined,
            holds,
            truth: Vec::new(),
            pieces: Vec::new(),
            idle: false,
        };
        let p: Vec<f32> = x.iter().map(|x| rule.probability(x)).collect();
        let events = tried.events(&p, rule.threshold);
        assert_eq!(events, vec![c(0, 20, 21), c(40, 50, 51)]);

        // A rejected close holds its segment's own start, whatever its candidates start
        // at: here only the try without the lead-in (115–140) was classified (the segment
        // alone was too short to be), and the next segment joined to the held 100 is the
        // event; a cut of continuous motion (300–340) holds nothing for the next to join.
        let tried = Tried {
            first: 0,
            found: vec![
                c(115, 140, 141),
                c(150, 160, 161),
                c(100, 160, 161),
                c(300, 340, 340),
                c(341, 350, 351),
                c(300, 350, 351),
            ],
            joined: vec![0, 0, 1, 0, 0, 1],
            holds: vec![Some(100), Some(150), Some(150), None, Some(341), Some(341)],
            truth: Vec::new(),
            pieces: Vec::new(),
            idle: false,
        };
        let x = [
            sure(false),
            sure(false),
            sure(true),
            sure(false),
            sure(false),
            sure(true),
        ];
        let p: Vec<f32> = x.iter().map(|x| rule.probability(x)).collect();
        assert_eq!(tried.events(&p, rule.threshold), vec![c(100, 160, 161)]);
    }

    #[test]
    fn events_on_pieces_count_neither_way_and_the_idle_budget_comes_first() {
        let t = |label: &str, start, end| crate::score::Truth {
            label: label.into(),
            start,
            end,
        };
        let c = |label: &str, start, end| crate::score::Spotted {
            label: label.into(),
            start,
            end,
            emitted: end + 1,
        };
        // A clip, a piece after it, and a rest: the rule accepts all three candidates.
        let tried = Tried {
            first: 0,
            found: vec![
                c("wave", 0, 100),
                c("raise", 130, 170),
                c("raise", 300, 320),
            ],
            joined: vec![0, 0, 0],
            holds: vec![Some(0), Some(130), Some(300)],
            truth: vec![t("wave", 0, 99)],
            pieces: vec![t(PIECE, 125, 165)],
            idle: false,
        };
        let mut rule =
            AcceptRule::fit(&[[0.0; N_FEATURES], [1.0; N_FEATURES]], &[false, true], 1).unwrap();
        rule.threshold = 0.0;
        let x = [[0.0; N_FEATURES]; 3];
        let p: Vec<f32> = x.iter().map(|x| rule.probability(x)).collect();
        let s = tried.score(&p, rule.threshold, 15);
        // The wave is right, the event in the rest wrong, the one on the piece left out.
        assert_eq!((s.events, s.truths, s.true_positives), (2, 1, 1));
        // Without its pieces the same stream counts the piece's event as wrong.
        let bare = Tried {
            pieces: Vec::new(),
            ..tried
        };
        assert_eq!(bare.score(&p, rule.threshold, 15).events, 3);

        // Within the budget the F1 decides; over it, only fewer false triggers help.
        assert!(choice_key(0.5, 0.2, 0.25) > choice_key(0.9, 0.3, 0.25));
        assert!(choice_key(0.9, 0.1, 0.25) > choice_key(0.5, 0.0, 0.25));
        assert!(choice_key(0.1, 0.5, 0.25) > choice_key(0.9, 1.0, 0.25));
    }

    #[test]
    fn needs_both_classes_and_refuses_a_broken_file() {
        assert!(AcceptRule::fit(&[[0.0; N_FEATURES]], &[true], 1).is_none());
        let mut rule =
            AcceptRule::fit(&[[0.0; N_FEATURES], [1.0; N_FEATURES]], &[true, false], 1).unwrap();
        rule.features[0] = "something else".into();
        assert!(rule.validate().is_err());
    }
}

/// How [`learn`] composes the streams it learns from.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnConfig {
    /// Rests between clips, seconds: one stream per gap.
    pub gaps: Vec<f32>,
    /// Seconds of an idle performer per group (held poses with noise, drifts).
    pub idle_seconds: f32,
    /// Sensor noise of the idle performer, degrees.
    pub idle_noise: f32,
    /// Seconds of each drift between idle poses.
    pub drift: f32,
    /// False triggers a minute the inner folds' idle performers may give: the threshold
    /// and scale are chosen for the best F1 among those that keep to it. A quarter of the
    /// one a minute a live performer may give, because a style the rule never saw
    /// triggers more often than the inner folds' styles.
    pub idle_budget: f32,
    /// Seed of the clip order and the noise.
    pub seed: u64,
    /// The cutter whose candidates are learned from (its `learned` flag is ignored).
    pub segment: crate::segment::SegmentConfig,
    /// Midpoint tolerance of a right event, frames ([`crate::score::score_stream`]).
    pub tolerance: i64,
    /// Follow every clip of the streams by a piece of another (see [`learn`]).
    pub pieces: bool,
    /// Stillness thresholds to learn among, as multiples of `segment`'s: the candidates are
    /// cut at each, a rule is fitted to each set, and the one with the best F1 over the
    /// inner folds is kept ([`AcceptRule::rest_scale`]). A slow style (an elderly
    /// performer's wave) moves below the default threshold and is never cut at all; a
    /// low one lets drifts and noise through for the rule to reject.
    pub rest_scales: Vec<f32>,
    /// Acceptance thresholds to choose among, beside the one that maximises the candidates'
    /// F1: the one whose replayed events score the best F1 over the inner folds is kept.
    pub thresholds: Vec<f32>,
}

/// Whether candidate `e` covers clip `t`: at least [`COVER_CLIP`] of the clip lies inside
/// it, and at least [`COVER_SELF`] of it inside the clip (a segment starts with the move
/// into the gesture's first pose and carries a little rest at each end).
fn covers(e: &crate::score::Spotted, t: &crate::score::Truth) -> bool {
    let overlap = (e.end.min(t.end) - e.start.max(t.start) + 1).max(0) as f32;
    overlap >= COVER_CLIP * (t.end - t.start + 1) as f32
        && overlap >= COVER_SELF * (e.end - e.start + 1) as f32
}

/// See [`covers`].
const COVER_CLIP: f32 = 0.7;
/// See [`covers`].
const COVER_SELF: f32 = 0.5;

/// The label of a piece of a clip in the streams [`learn`] composes: no class has it.
const PIECE: &str = "\u{0}piece";

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            gaps: vec![1.5, 0.3],
            idle_seconds: 60.0,
            idle_noise: 0.3,
            drift: 1.5,
            seed: 1,
            segment: crate::segment::SegmentConfig::default(),
            tolerance: 15,
            pieces: true,
            rest_scales: vec![0.55, 0.3],
            idle_budget: 0.25,
            thresholds: (1..20).map(|k| k as f32 * 0.05).collect(),
        }
    }
}

/// How a threshold ranks: the best F1 among those whose idle performers keep to the
/// budget of false triggers a minute; where none keeps to it, the fewest false triggers.
fn choice_key(f1: f32, per_minute: f32, budget: f32) -> (u8, f32) {
    if per_minute <= budget {
        (1, f1)
    } else {
        (0, -per_minute)
    }
}

/// The candidates of one inner fold's streams: features, labels, clips, and each stream's
/// candidates as the segmenter tried them with the stream's truth, to replay its decisions.
#[derive(Default)]
struct FoldCandidates {
    x: Vec<[f32; N_FEATURES]>,
    y: Vec<bool>,
    clips: usize,
    streams: Vec<Tried>,
}

/// One stream's candidates: features, labels, clips, and what replays its decisions.
type StreamCut = (Vec<[f32; N_FEATURES]>, Vec<bool>, usize, Tried);

/// One stream's candidates in the order the segmenter tried them (from `first` in the
/// fold's `x`), its clips, and the pieces of clips between them; `idle`: the stream of an
/// idle performer, whose labels are the false triggers the idle budget counts.
struct Tried {
    first: usize,
    found: Vec<crate::score::Spotted>,
    joined: Vec<usize>,
    /// Per candidate, the segment start its close holds when nothing is accepted
    /// ([`crate::segment::Collected::holds`]).
    holds: Vec<Option<i64>>,
    truth: Vec<crate::score::Truth>,
    pieces: Vec<crate::score::Truth>,
    idle: bool,
}

impl Tried {
    /// The candidates `found` on a stream of `model` whose clips and pieces are `truth`.
    fn of(
        found: &[crate::segment::Collected],
        model: &crate::model::Model,
        truth: &[crate::score::Truth],
    ) -> Tried {
        let (pieces, truth) = truth.iter().cloned().partition(|t| t.label == PIECE);
        Tried {
            first: 0,
            pieces,
            idle: false,
            joined: found
                .iter()
                .map(|c| c.features[CUT_FEATURES + 1] as usize)
                .collect(),
            holds: found.iter().map(|c| c.holds).collect(),
            found: found
                .iter()
                .map(|c| crate::score::Spotted {
                    label: model.clusters[c.cluster].label.clone(),
                    start: c.start,
                    end: c.end,
                    emitted: c.emitted,
                })
                .collect(),
            truth,
        }
    }

    /// How the events of a segmenter accepting at `threshold` (see [`Tried::events`]) score
    /// on this stream, as the streams it will meet are scored: whole gestures, rests and
    /// idle. An event on a piece is
    /// left out, neither right nor wrong: the pieces are there to teach the rule what a
    /// piece looks like (they are its negatives), and counting their events too chose
    /// thresholds that turned away whole gestures of unseen styles.
    fn score(&self, p: &[f32], threshold: f32, tolerance: i64) -> crate::score::StreamScore {
        let mut events = self.events(p, threshold);
        if !self.pieces.is_empty() {
            let all: Vec<crate::score::Truth> =
                self.truth.iter().chain(&self.pieces).cloned().collect();
            let judged = crate::score::judge_stream(&events, &all, tolerance);
            let mut on_piece = judged
                .iter()
                .map(|j| j.clip.is_some_and(|i| i >= self.truth.len()));
            events.retain(|_| !on_piece.next().unwrap_or(false));
        }
        crate::score::score_stream(&events, &self.truth, tolerance)
    }

    /// The events a segmenter emits on this stream when it accepts the candidates whose
    /// probability in `p` (the fold's, indexed as its `x`) reaches `threshold`. The
    /// candidates were collected as if every one was rejected; a live segmenter stops at the first one it
    /// accepts and forgets the segments it held, so the joined candidates it would not
    /// meet are skipped.
    fn events(&self, p: &[f32], threshold: f32) -> Vec<crate::score::Spotted> {
        let mut out = Vec::new();
        let mut held: Vec<i64> = Vec::new();
        let mut i = 0;
        while i < self.found.len() {
            let now = self.found[i].emitted;
            let mut j = i;
            while j < self.found.len() && self.found[j].emitted == now {
                j += 1;
            }
            // What the close holds when it accepts nothing: its segment's own start, not
            // that of a candidate tried without its lead-in.
            let alone = self.holds[i];
            let mut hit = false;
            for k in i..j {
                let available = self.joined[k] == 0 || held.contains(&self.found[k].start);
                if available && p[self.first + k] >= threshold {
                    out.push(self.found[k].clone());
                    hit = true;
                    break;
                }
            }
            if hit {
                held.clear();
            } else if let Some(a) = alone {
                held.push(a);
            }
            i = j;
        }
        out
    }
}

/// Learns the acceptance rule for models trained with `cfg` on `clips` (labelled, with a
/// group each, e.g. the performer style): for every group, a model trained on the others
/// cuts streams of that group's clips, and its candidates are labelled (see the module
/// docs). With a single group, clips are dealt into five groups by index. `None` when the
/// candidates hold no positive or no negative (nothing to learn).
pub fn learn(
    clips: &[crate::motion::Motion],
    labels: &[String],
    groups: &[String],
    cfg: &crate::train::TrainConfig,
    lc: &LearnConfig,
) -> Result<Option<AcceptRule>, String> {
    let folds = crate::train::held_out(clips, labels, groups, cfg).map_err(|e| e.to_string())?;
    learn_from(&folds, clips, labels, lc)
}

/// [`learn`] from held-out models already trained ([`crate::train::held_out`] on the same
/// clips), so that training can share them with [`crate::rescore::learn`].
pub fn learn_from(
    held_out: &[crate::train::HeldOut],
    clips: &[crate::motion::Motion],
    labels: &[String],
    lc: &LearnConfig,
) -> Result<Option<AcceptRule>, String> {
    use crate::compose::{self, Clip, ComposeConfig};
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    use rayon::prelude::*;

    // The candidates of every inner fold, cut at `scale` × the configured stillness.
    let cut_at = |scale: f32| -> Result<Vec<FoldCandidates>, String> {
        held_out
            .par_iter()
            .map(|f| -> Result<FoldCandidates, String> {
                let model = &f.model;
                let index: Vec<usize> = model
                    .channels
                    .iter()
                    .map(|c| clips[0].names.iter().position(|n| n == c))
                    .collect::<Option<_>>()
                    .ok_or("a training clip lacks a channel of its own model")?;
                let raw: Vec<(Vec<f32>, &str)> = f
                    .test
                    .iter()
                    .map(|&i| (&clips[i], &labels[i]))
                    .map(|(c, l)| {
                        let w = c.curves();
                        let v = c
                            .values
                            .chunks_exact(w)
                            .flat_map(|f| index.iter().map(move |&i| f[i]))
                            .collect();
                        (v, l.as_str())
                    })
                    .collect();
                let mut order: Vec<usize> = (0..raw.len()).collect();
                order.shuffle(&mut rand::rngs::StdRng::seed_from_u64(lc.seed));
                let angles = compose::channel_kinds(&model.channels);
                let fps = 1.0 / model.frame_time;
                let mut seg_cfg = lc.segment.clone();
                seg_cfg.learned = false;
                seg_cfg.rest_fraction *= scale;
                seg_cfg.noise_factor *= scale;
                let run = |v: &[f32]| -> Result<Vec<crate::segment::Collected>, String> {
                    let mut s = crate::segment::Segmenter::new(model, &seg_cfg)?;
                    s.collect(true);
                    let w = model.channels.len();
                    for (i, f) in v.chunks_exact(w).enumerate() {
                        s.push_indexed(f, i as i64);
                    }
                    while s.flush().is_some() {}
                    Ok(s.take_collected())
                };
                let (mut x, mut y, mut n_clips) = (Vec::new(), Vec::new(), 0);
                // Each clip is followed by a piece of another (its first 40 %): pieces are
                // what a spotter most often takes for a whole gesture. Their label is no class's.
                let w = model.channels.len();
                let pieces: Vec<&[f32]> = raw
                    .iter()
                    .map(|(v, _)| &v[..(v.len() / w * 2 / 5).max(1) * w])
                    .collect();
                // Each clip goes into one gap's stream, dealt in turn: every kind of rest is
                // met and every clip cut once (cutting each in every stream cost one more
                // pass over all candidates, the dearest part of training, for no better rule).
                let streams: Vec<Result<StreamCut, String>> = lc
                    .gaps
                    .par_iter()
                    .enumerate()
                    .map(|(g, &gap)| {
                        let mut mine: Vec<Clip> = Vec::with_capacity(2 * order.len());
                        for (k, &i) in order.iter().enumerate() {
                            if k % lc.gaps.len() != g {
                                continue;
                            }
                            mine.push(Clip {
                                values: &raw[i].0,
                                label: raw[i].1,
                            });
                            if lc.pieces && order.len() > 1 {
                                mine.push(Clip {
                                    values: pieces[order[(k + 1) % order.len()]],
                                    label: PIECE,
                                });
                            }
                        }
                        let s = compose::compose(
                            &mine,
                            &angles,
                            fps,
                            &ComposeConfig {
                                gap,
                                seed: lc.seed,
                                ..ComposeConfig::default()
                            },
                        );
                        let n_clips = s.truth.iter().filter(|t| t.label != PIECE).count();
                        let found = run(&s.values)?;
                        let tried = Tried::of(&found, model, &s.truth);
                        // Positive when it has a clip's label and covers that clip: a piece of
                        // it, or the clip with much of a rest or of another clip, is negative.
                        let x = found.iter().map(|c| c.features).collect();
                        let y = tried
                            .found
                            .iter()
                            .map(|e| s.truth.iter().any(|t| t.label == e.label && covers(e, t)))
                            .collect();
                        Ok((x, y, n_clips, tried))
                    })
                    .collect();
                let mut tried = Vec::new();
                for r in streams {
                    let (sx, sy, sn, mut st) = r?;
                    st.first = x.len();
                    x.extend(sx);
                    y.extend(sy);
                    n_clips += sn;
                    tried.push(st);
                }
                if lc.idle_seconds > 0.0 {
                    let w = model.channels.len();
                    let poses: Vec<&[f32]> = raw
                        .iter()
                        .flat_map(|(v, _)| [&v[..w], &v[v.len() - w..]])
                        .collect();
                    let v = compose::idle(
                        &poses,
                        &angles,
                        fps,
                        lc.idle_seconds,
                        lc.drift,
                        lc.idle_noise,
                        lc.seed,
                    );
                    let found = run(&v)?;
                    let mut idle = Tried::of(&found, model, &[]);
                    idle.first = x.len();
                    idle.idle = true;
                    tried.push(idle);
                    for c in found {
                        x.push(c.features);
                        y.push(false);
                    }
                }
                Ok(FoldCandidates {
                    x,
                    y,
                    clips: n_clips,
                    streams: tried,
                })
            })
            .collect()
    };
    let mut best: Option<((u8, f32), AcceptRule)> = None;
    let scales = if lc.rest_scales.is_empty() {
        &[1.0][..]
    } else {
        &lc.rest_scales[..]
    };
    // Every scale's cutting at once: five inner folds alone keep two cores unevenly busy.
    let cuts: Vec<Result<Vec<FoldCandidates>, String>> =
        scales.par_iter().map(|&scale| cut_at(scale)).collect();
    for (&scale, folds) in scales.iter().zip(cuts) {
        let folds = folds?;
        let (mut x, mut y, mut n) = (Vec::new(), Vec::new(), 0);
        for f in &folds {
            x.extend_from_slice(&f.x);
            y.extend_from_slice(&f.y);
            n += f.clips;
        }
        let Some(mut rule) = AcceptRule::fit(&x, &y, n) else {
            continue;
        };
        rule.rest_scale = scale;
        rule.lead_in = lc.segment.lead_in.max(0.0);
        // What the scale and the threshold are chosen by: the events a segmenter cutting at
        // the scale and applying the rule emits on the inner folds' streams, scored as
        // `eval --stream` scores (every label on the idle performer a false positive), with
        // the events on the training streams' pieces left out (see `Tried::score`).
        // Candidates alone cannot say it: a gesture a high threshold never cuts leaves no
        // candidate to miss, and a live segmenter stops at the first candidate of a pause
        // it accepts, so a candidate's own F1 counts joined candidates it never meets.
        // Each threshold's event F1 and false triggers a minute on the idle performers.
        // The probabilities do not depend on the threshold: computed once per scale.
        let probs: Vec<Vec<f32>> = folds
            .iter()
            .map(|f| f.x.iter().map(|x| rule.probability(x)).collect())
            .collect();
        let judge = |threshold: f32| {
            let mut score = crate::score::StreamScore::default();
            let (mut idle_events, mut idle_streams) = (0, 0);
            for (f, p) in folds.iter().zip(&probs) {
                for t in &f.streams {
                    let s = t.score(p, threshold, lc.tolerance);
                    if t.idle {
                        idle_events += s.events;
                        idle_streams += 1;
                    }
                    score.merge(&s);
                }
            }
            let minutes = idle_streams as f32 * lc.idle_seconds / 60.0;
            let per_minute = if minutes > 0.0 {
                idle_events as f32 / minutes
            } else {
                0.0
            };
            (score.f1() as f32, per_minute)
        };
        for t in std::iter::once(rule.threshold).chain(lc.thresholds.iter().copied()) {
            rule.threshold = t;
            let (f1, per_minute) = judge(t);
            let key = choice_key(f1, per_minute, lc.idle_budget);
            if best.as_ref().is_none_or(|b| key > b.0) {
                rule.f1 = f1;
                best = Some((key, rule.clone()));
            }
        }
    }
    Ok(best.map(|b| b.1))
}
