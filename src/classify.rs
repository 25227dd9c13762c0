//! Classification with generic models (§4.3 of the paper), with rejection.
//!
//! A candidate motion (raw channels in the model's order) is mapped to feature curves,
//! warped onto every cluster's prototype `T_i`, and scored by the model's
//! [`Scoring`]:
//!
//! - [`Scoring::Cost`] (the default of [`crate::train::TrainConfig`]): `score_i =
//!   −c(T_i←x)/(n_i + m)`, minus the normalised warp cost: nearest prototype. Measured
//!   on the Bandai clips with one style held out (elderly, 60 clips, all other styles
//!   trained, auto `D_max`): 53/60 right against 23/60 for the likelihood and 48/60 for
//!   1-NN over all training clips; the per-parameter Gaussians of clusters of a few
//!   clips are too sharp for a style they never saw.
//! - [`Scoring::Likelihood`], the paper's θ:
//!
//! ```text
//! log θ_i = log P(G_i) + Σ_l w_l Σ_{params p of joint l} log g_ip(s_p)
//! score_i = log θ_i / W_i,      W_i = frames_i · Σ_curves w_c
//! ```
//!
//! For the likelihood:
//!
//! - **Weights are exponents.** The paper's `θ_i = P(G_i) ∏ w_l g_il` with a weight that
//!   is the same for every class only multiplies every `θ_i` by the same constant and
//!   cancels in the argmax, so it could not express "the hands matter more". motionwarp
//!   reads `w_l` as exponents, `∏ g_il^{w_l}`: a weighted log-likelihood, where a larger
//!   weight makes a joint's fit count more.
//! - **Normalised per parameter.** `log θ_i` sums over `frames_i × curves` parameters, so
//!   raw sums of prototypes of different lengths are not comparable (a longer prototype
//!   collects more terms). The score divides by the weighted parameter count `W_i`: the
//!   average weighted log-density per parameter. Between clusters of one length the
//!   argmax is the paper's; thresholds learned on one prototype length mean the same
//!   on another.
//!
//! **Decision rule** (kept so lower bounds stay exact): cluster `i` is a candidate only
//! when the normalised warp cost of the input onto `T_i`,
//! `c(T_i←x) / (n_i + m)` (see [`crate::train::normalised_cost`]), is at most its cost gate
//! `τ_i`; the candidate with the largest score wins; the result is rejected when no
//! cluster is a candidate or (likelihood scoring) the winner scores below its threshold. A cluster whose
//! cost is certain to exceed `τ_i` (lower bound, or early abandoning of the dynamic
//! program) can therefore be skipped without ever changing a decision, and
//! [`Classifier::set_pruning`] switches that off to check it.

use crate::features::FeatureMap;
use crate::model::{Model, Scoring};
use crate::motion::Motion;
use crate::warp::bounds::{lb_keogh, lb_kim, Envelope};
use crate::warp::{Layout, Sequence, Warp, Warper};

/// `cluster` of a [`Decision`] when no cluster passed its cost gate.
pub const NO_CLUSTER: usize = usize::MAX;

/// The result of classifying one motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The winning cluster's class label; `None` when rejected.
    pub label: Option<String>,
    /// The best candidate cluster (also when its score was below threshold, so callers
    /// can see what it was nearly taken for); [`NO_CLUSTER`] when none passed its gate.
    pub cluster: usize,
    /// The winner's score (`log θ / W`, see the module docs); `-inf` without candidates.
    pub score: f32,
    /// Whether the motion was rejected as unlike every model.
    pub rejected: bool,
}

/// A [`Decision`] without the label string: what the allocation-free path returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// Best candidate cluster, or [`NO_CLUSTER`].
    pub cluster: usize,
    /// Its score, `-inf` without candidates.
    pub score: f32,
    /// Whether the motion was rejected.
    pub rejected: bool,
}

/// Why a motion could not be classified at all.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClassifyError {
    /// The motion lacks a channel the model needs.
    #[error("{motion}: has no channel `{channel}`, which the model needs (it was trained on {count} channels)")]
    MissingChannel {
        /// The motion's source.
        motion: String,
        /// The missing channel.
        channel: String,
        /// Channels the model needs.
        count: usize,
    },
    /// The motion's frame rate is not the model's.
    #[error("{motion}: frame time {found} s, but the model was trained at {expected} s per frame (resample the input)")]
    FrameTime {
        /// The motion's source.
        motion: String,
        /// Its frame time.
        found: f32,
        /// The model's.
        expected: f32,
    },
    /// A value is NaN or infinite.
    #[error("{motion}: frame {frame}, channel `{channel}` is {value}")]
    NotFinite {
        /// The motion's source.
        motion: String,
        /// The frame.
        frame: usize,
        /// The channel.
        channel: String,
        /// The value.
        value: f32,
    },
}

struct Cluster {
    proto: Sequence,
    mean: Vec<f32>,
    inv_var: Vec<f32>,
    /// `log P(G_i)/W_i + Σ w_c·(−½ ln 2πv)/W_i`: the score of a perfect fit.
    offset: f64,
    /// `1 / W_i`.
    inv_w: f64,
    gate: f32,
    threshold: f32,
}

/// Classifies motions with one model. Owns its warper and buffers: after the first
/// call with the longest input it allocates nothing (except the label of
/// [`Classifier::classify`]; [`Classifier::decide`] returns the allocation-free
/// [`Verdict`]).
pub struct Classifier {
    map: FeatureMap,
    channels: Vec<String>,
    labels: Vec<String>,
    frame_time: f32,
    weights: Vec<f32>,
    clusters: Vec<Cluster>,
    /// LB envelope of each prototype, for the last candidate length seen.
    envelopes: Vec<Envelope>,
    warper: Warper,
    feat: Vec<f32>,
    seq: Sequence,
    warp: Warp,
    raw: Vec<f32>,
    scoring: Scoring,
    open_set: bool,
    pruning: bool,
    pruned: u64,
}

impl std::fmt::Debug for Classifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Classifier")
            .field("clusters", &self.clusters.len())
            .field("channels", &self.channels.len())
            .field("open_set", &self.open_set)
            .field("pruning", &self.pruning)
            .finish()
    }
}

impl Classifier {
    /// A classifier for a validated model ([`Model::load`] validates).
    ///
    /// # Panics
    /// When the model does not pass [`Model::validate`].
    pub fn new(model: &Model) -> Self {
        Self::try_new(model).unwrap_or_else(|e| panic!("invalid model: {e}"))
    }

    /// A classifier, or what is wrong with the model.
    pub fn try_new(model: &Model) -> Result<Self, String> {
        model.validate()?;
        let map = FeatureMap::new(&model.features, &model.channels).map_err(|e| e.to_string())?;
        let curves = model.curves();
        let layout = Layout::new(&model.feature_names, model.warp.mode, Some(&model.weights));
        let w_frame: f64 = model.weights.iter().map(|&w| w as f64).sum();
        let clusters = model
            .clusters
            .iter()
            .map(|g| {
                let w_total = (g.frames as f64 * w_frame).max(f64::MIN_POSITIVE);
                let norm: f64 = g
                    .variance
                    .chunks(curves)
                    .flat_map(|f| f.iter().zip(&model.weights))
                    .map(|(&v, &w)| w as f64 * -0.5 * (2.0 * std::f64::consts::PI * v as f64).ln())
                    .sum();
                Cluster {
                    proto: Sequence::from_values(&g.prototype, curves),
                    mean: g.mean.clone(),
                    inv_var: g.variance.iter().map(|&v| 1.0 / v).collect(),
                    offset: ((g.prior as f64).ln() + norm) / w_total,
                    inv_w: 1.0 / w_total,
                    gate: g.cost_gate,
                    threshold: g.score_threshold,
                }
            })
            .collect();
        Ok(Classifier {
            map,
            channels: model.channels.clone(),
            labels: model.clusters.iter().map(|g| g.label.clone()).collect(),
            frame_time: model.frame_time,
            weights: model.weights.clone(),
            envelopes: vec![Envelope::default(); model.clusters.len()],
            clusters,
            warper: Warper::new(model.warp, layout),
            feat: Vec::new(),
            seq: Sequence::default(),
            warp: Warp::default(),
            raw: Vec::new(),
            scoring: model.scoring,
            open_set: true,
            pruning: true,
            pruned: 0,
        })
    }

    /// Rejection on (the default) or off. Off, every cluster is a candidate and the
    /// argmax is never rejected: the paper's closed-set classifier.
    pub fn set_open_set(&mut self, on: bool) {
        self.open_set = on;
    }

    /// Skipping clusters that cannot pass their gate (early abandoning; lower bounds)
    /// on (the default) or off. Never changes a decision; off is for checking that.
    pub fn set_pruning(&mut self, on: bool) {
        self.pruning = on;
    }

    /// How many cluster evaluations pruning has skipped so far.
    pub fn pruned(&self) -> u64 {
        self.pruned
    }

    /// The raw channels a frame must hold, in order.
    pub fn channels(&self) -> &[String] {
        &self.channels
    }

    /// The label of each cluster.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// Classifies `frames` time-major raw frames (channels in [`Classifier::channels`]
    /// order).
    ///
    /// # Panics
    /// When `raw.len() != frames × channels().len()`.
    pub fn classify(&mut self, raw: &[f32], frames: usize) -> Decision {
        let v = self.decide(raw, frames);
        Decision {
            label: (!v.rejected).then(|| self.labels[v.cluster].clone()),
            cluster: v.cluster,
            score: v.score,
            rejected: v.rejected,
        }
    }

    /// Like [`Classifier::classify`] without allocating: the label is
    /// `labels()[cluster]` when not rejected.
    pub fn decide(&mut self, raw: &[f32], frames: usize) -> Verdict {
        let none = Verdict {
            cluster: NO_CLUSTER,
            score: f32::NEG_INFINITY,
            rejected: true,
        };
        if frames == 0 || raw.iter().any(|v| !v.is_finite()) {
            return none;
        }
        self.map.apply_frames(raw, frames, &mut self.feat);
        self.seq.set_values(&self.feat, self.weights.len());
        let m = frames;
        let mut best = none;
        for (i, c) in self.clusters.iter().enumerate() {
            let n = c.proto.frames();
            let limit = if self.open_set {
                c.gate * (n + m) as f32
            } else {
                f32::INFINITY
            };
            let mut known = None;
            if self.pruning && limit.is_finite() {
                // Exact: cost ≥ bound, so bound > limit means cost > limit.
                let env = &mut self.envelopes[i];
                let (band, measure) = (self.warper.config().band, self.warper.config().measure);
                if env.candidate_len() != m || env.prototype_len() != n || env.radius() != band {
                    env.recompute(&c.proto, m, band);
                }
                let layout = self.warper.layout();
                if lb_kim(env, &self.seq, layout, measure) > limit
                    || lb_keogh(env, &self.seq, layout, measure) > limit
                {
                    self.pruned += 1;
                    continue;
                }
                // Exact: Some(cost) only when cost ≤ limit.
                match self.warper.cost_below(&c.proto, &self.seq, limit) {
                    Some(cost) => known = Some(cost),
                    None => {
                        self.pruned += 1;
                        continue;
                    }
                }
            }
            if self.scoring == Scoring::Cost {
                // No warped sequence needed: the (exact) cost is the score.
                let cost = known.unwrap_or_else(|| self.warper.cost(&c.proto, &self.seq));
                if cost <= limit {
                    let score = -crate::train::normalised_cost(cost, n, m);
                    if best.cluster == NO_CLUSTER || score > best.score {
                        best = Verdict {
                            cluster: i,
                            score,
                            rejected: false,
                        };
                    }
                }
                continue;
            }
            self.warper.warp_into(&c.proto, &self.seq, &mut self.warp);
            if self.warp.cost > limit {
                continue;
            }
            let mut z = 0.0f64;
            let curves = self.weights.len();
            for ((x, mu), iv) in self
                .warp
                .warped
                .chunks(curves)
                .zip(c.mean.chunks(curves))
                .zip(c.inv_var.chunks(curves))
            {
                let mut zf = 0.0f32;
                for k in 0..curves {
                    let d = x[k] - mu[k];
                    zf += self.weights[k] * d * d * iv[k];
                }
                z += zf as f64;
            }
            let score = (c.offset - 0.5 * z * c.inv_w) as f32;
            if best.cluster == NO_CLUSTER || score > best.score {
                best = Verdict {
                    cluster: i,
                    score,
                    rejected: false,
                };
            }
        }
        if best.cluster != NO_CLUSTER && self.open_set && self.scoring == Scoring::Likelihood {
            best.rejected = best.score < self.clusters[best.cluster].threshold;
        }
        best
    }

    /// Classifies a whole motion, picking the model's channels by name (the motion may
    /// hold more, in any order).
    pub fn classify_motion(&mut self, m: &Motion) -> Result<Decision, ClassifyError> {
        if (m.frame_time - self.frame_time).abs() > 0.01 * self.frame_time {
            return Err(ClassifyError::FrameTime {
                motion: m.source.clone(),
                found: m.frame_time,
                expected: self.frame_time,
            });
        }
        let mut idx = Vec::with_capacity(self.channels.len());
        for ch in &self.channels {
            match m.index_of(ch) {
                Some(k) => idx.push(k),
                None => {
                    return Err(ClassifyError::MissingChannel {
                        motion: m.source.clone(),
                        channel: ch.clone(),
                        count: self.channels.len(),
                    })
                }
            }
        }
        let mut raw = std::mem::take(&mut self.raw);
        raw.clear();
        for t in 0..m.frames() {
            let f = m.frame(t);
            for &k in &idx {
                if !f[k].is_finite() {
                    self.raw = raw;
                    return Err(ClassifyError::NotFinite {
                        motion: m.source.clone(),
                        frame: t,
                        channel: m.names[k].clone(),
                        value: f[k],
                    });
                }
                raw.push(f[k]);
            }
        }
        let d = self.classify(&raw, m.frames());
        self.raw = raw;
        Ok(d)
    }
}
