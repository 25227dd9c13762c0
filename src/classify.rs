//! Classification with generic models (§4.3 of the paper), with rejection.
//!
//! A candidate motion (raw channels in the model's order) is mapped to feature curves,
//! warped onto every cluster's prototype `T_i`, and scored by the model's
//! [`Scoring`]:
//!
//! - [`Scoring::Cost`] (the default of [`crate::train::TrainConfig`]): `score_i =
//!   −c(T_i←x)/(n_i + m)`, minus the normalised warp cost: nearest prototype. Measured
//!   on the Bandai clips with one style held out (elderly, 60 clips, all other styles
//!   trained, auto `D_max`): 53/60 right against 48/60 for 1-NN over all training clips;
//!   the likelihood as first scored (per prototype parameter, per-parameter Gaussians)
//!   23/60, scored along the path with tied Laplace densities 54/60.
//! - [`Scoring::Likelihood`], the paper's θ, scored along the warping path (model files
//!   with a [`Density`], version 3 on):
//!
//! ```text
//! score_i = Σ_path Σ_c w_c ln N(v_ic) / Σ_path Σ_c w_c
//!         + [ln P(G_i) − ½ Σ_path Σ_c w_c ρ((x_jc − μ_ic)² / v_ic)] / ((n_i + m) · Σ_c w_c)
//! ```
//!
//!   for every cell `(i, j)` of the path of candidate frame `j` onto prototype frame `i`,
//!   with the density's penalty `ρ` and normaliser `N` ([`Density::penalty`],
//!   [`Density::log_norm`]). Files before version 3 are scored per prototype parameter
//!   with Gaussians, `log θ_i / W_i` with `W_i = frames_i · Σ_c w_c` over the candidate
//!   warped onto the prototype, the scoring their thresholds were learned for.
//!
//! For the likelihood:
//!
//! - **Weights are exponents.** The paper's `θ_i = P(G_i) ∏ w_l g_il` with a weight that
//!   is the same for every class only multiplies every `θ_i` by the same constant and
//!   cancels in the argmax, so it could not express "the hands matter more". motionwarp
//!   reads `w_l` as exponents, `∏ g_il^{w_l}`: a weighted log-likelihood, where a larger
//!   weight makes a joint's fit count more.
//! - **Normalised by both lengths.** The fit is summed over the path and divided by the
//!   frames of the prototype *and* the candidate, as the warp cost is
//!   ([`crate::train::normalised_cost`]). Per prototype parameter (the first reading),
//!   the candidate frames a deletion squeezes onto one prototype frame were averaged and
//!   counted once: on the Bandai clips with one style held out that alone cost 30 points
//!   (`docs/evaluation.md`). The normaliser is averaged per matched parameter.
//!
//! **Decision rule**: the winner is the argmax over *all* clusters (for cost scoring the
//! nearest prototype); only then is it checked: the result is rejected when the
//! winner's normalised warp cost `c(T_i←x) / (n_i + m)` (see
//! [`crate::train::normalised_cost`]) exceeds its cost gate `τ_i`, or (likelihood
//! scoring) its score is below its threshold, or its motion energy (path length in
//! feature space, [`crate::features::path_length`]) over the prototype's is outside the
//! cluster's learned range (a window of rest or of half a gesture can warp cheaply
//! onto a prototype that starts and ends at rest, but it moves far less), or it goes
//! more directly from its first pose to its last ([`crate::features::directness`]) than
//! the cluster's training clips did (a transition between postures). Deciding first and gating after means a
//! tight gate can only turn a right answer into a rejection, never into a wrong class
//! (filtering by gates first let a near cluster with a tight gate hand the motion to a
//! farther one with a loose gate). For cost scoring, clusters are visited in the order
//! of their lower bounds and one that cannot beat the best so far (lower bound, or
//! early abandoning of the dynamic program) is skipped, which never changes a decision;
//! [`Classifier::set_pruning`] switches that off to check it.

use crate::features::FeatureMap;
use crate::model::{Density, Model, Scoring};
use crate::motion::Motion;
use crate::rescore::Rescorer;
use crate::warp::bounds::{
    lb_keogh_blocks_below, lb_keogh_rows_below, CandidateEnvelope, RowBlocks,
};
use crate::warp::{Layout, Rows, Sequence, Warp, Warper};
use std::sync::Arc;
use std::task::Poll;

/// `cluster` of a [`Decision`] when there was nothing to decide (no clusters, an empty
/// or non-finite input).
pub const NO_CLUSTER: usize = usize::MAX;

/// The result of classifying one motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The winning cluster's class label; `None` when rejected.
    pub label: Option<String>,
    /// The winning cluster (also when rejected, so callers can see what it was nearly
    /// taken for); [`NO_CLUSTER`] when there was nothing to decide.
    pub cluster: usize,
    /// The winner's score (see the module docs); `-inf` when there was nothing to decide.
    pub score: f32,
    /// Whether the motion was rejected as unlike every model.
    pub rejected: bool,
}

/// A [`Decision`] without the label string: what the allocation-free path returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// The winning cluster, or [`NO_CLUSTER`].
    pub cluster: usize,
    /// Its score, `-inf` when there was nothing to decide.
    pub score: f32,
    /// Whether the motion was rejected.
    pub rejected: bool,
}

impl Verdict {
    /// `Some((cluster, score))` when accepted with a score above `floor`: the answer of
    /// the bounded search a spotter asks for ([`Classifier::begin_above`]).
    pub fn accepted_above(&self, floor: f32) -> Option<(usize, f32)> {
        (!self.rejected && self.score > floor).then_some((self.cluster, self.score))
    }
}

/// Why a motion could not be classified at all.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClassifyError {
    /// The motion lacks more than [`crate::stream::MAX_MISSING_SHARE`] of the model's
    /// channels: another skeleton (fewer missing channels read 0, as in a stream).
    #[error("{motion}: {why}")]
    Skeleton {
        /// The motion's source.
        motion: String,
        /// What it lacks.
        why: crate::stream::Unusable,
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

/// [`Classifier::energy_fits`] with the candidate's path length from `path_length`
/// (called only when the cluster has an energy range), so a caller checking many
/// clusters computes it once.
/// Whether a candidate of path length `pl` and directness `dir` passes the cluster's
/// motion gates ([`Classifier::motion_fits`] with both computed once).
fn moves(c: &Cluster, pl: f32, dir: f32) -> bool {
    energy_fits_with(c, || pl) && dir <= c.directness_max
}

/// How far each row of `proto` is from its first and last frames (the poses a gesture
/// starts and ends at) plus how fast it moves.
fn farness(proto: &Sequence, weights: &[f32]) -> Vec<f32> {
    let (n, c) = (proto.frames(), proto.curves);
    if n == 0 {
        return Vec::new();
    }
    let v = &proto.values;
    let (first, last) = (&v[..c], &v[(n - 1) * c..]);
    (0..n)
        .map(|i| {
            let (x, d) = (&v[i * c..(i + 1) * c], &proto.derivs[i * c..(i + 1) * c]);
            (0..c)
                .map(|k| {
                    weights[k] * ((x[k] - first[k]).abs() + (x[k] - last[k]).abs() + d[k].abs())
                })
                .sum()
        })
        .collect()
}

/// The rows of `proto` ordered by [`farness`], farthest first; ties in row order.
fn far_rows(far: &[f32]) -> Vec<u32> {
    let n = far.len();
    let mut rows: Vec<u32> = (0..n as u32).collect();
    rows.sort_by(|&a, &b| far[b as usize].total_cmp(&far[a as usize]).then(a.cmp(&b)));
    rows
}

/// Makes cluster `i` (raw cost `cost` of `n` prototype and `m` candidate frames) the best
/// so far when it is nearer by normalised cost, ties going to the lower index as when the
/// clusters are visited in index order. Below a finite `cap` only a strictly nearer cluster
/// qualifies.
fn nearer(best: &mut (usize, f32), i: usize, cost: f32, n: usize, m: usize, cap: f32) {
    let norm = crate::train::normalised_cost(cost, n, m);
    let tie = norm == best.1 && i < best.0 && (best.0 != NO_CLUSTER || cap.is_infinite());
    if norm < best.1 || tie {
        *best = (i, norm);
    }
}

/// The nearest normalised cost in `slots` (one per class, as `class_of` maps clusters to
/// them) of a class other than cluster `winner`'s.
fn other_than(slots: &[(usize, f32)], winner: usize, class_of: &[usize]) -> f32 {
    let own = class_of.get(winner).copied();
    slots
        .iter()
        .enumerate()
        .filter(|&(k, _)| Some(k) != own)
        .map(|(_, s)| s.1)
        .fold(f32::INFINITY, f32::min)
}

/// Whether cluster `i` at raw cost `cost` is nearer than the answer `best` of a bounded
/// search's first pass (then it becomes `best`): a cluster outside its gates is nearest,
/// and the window is rejected.
fn outranks(best: &mut (usize, f32), i: usize, cost: f32, n: usize, m: usize) -> bool {
    let was = best.0;
    nearer(best, i, cost, n, m, f32::INFINITY);
    best.0 != was
}

/// The raw-cost limit for a cluster of `n` frames to be nearer than normalised cost
/// `best` against `m` candidate frames, widened by a few ulps so f32 rounding of the
/// division can never make a skipped cluster the nearer one.
pub(crate) fn raw_limit(best: f32, n: usize, m: usize) -> f32 {
    if best.is_finite() {
        best * (n + m) as f32 * (1.0 + 4.0 * f32::EPSILON)
    } else {
        f32::INFINITY
    }
}

fn energy_fits_with(c: &Cluster, path_length: impl FnOnce() -> f32) -> bool {
    let [lo, hi] = c.energy_range;
    if c.energy <= 0.0 || (lo <= 0.0 && hi >= f32::MAX) {
        return true;
    }
    let r = path_length() / c.energy;
    (lo..=hi).contains(&r)
}

struct Cluster {
    proto: Sequence,
    /// The prototype's rows, farthest from its rest poses first: the order the bounded
    /// search sums its lower bound in, so a far candidate is ruled out in fewer rows; and
    /// the prototype with its rows in that order, so that pass reads memory in order.
    far_rows: Vec<u32>,
    far_proto: Sequence,
    /// The prototype in blocks of rows, farthest first: the bounded search's first test.
    blocks: RowBlocks,
    mean: Vec<f32>,
    inv_var: Vec<f32>,
    /// The parameters' density; `None` (files before version 3): the Gaussian of the
    /// warped candidate per prototype parameter.
    density: Option<Density>,
    /// With a density: each parameter's log-normaliser, [`Density::log_norm`].
    log_norm: Vec<f32>,
    /// `ln P(G_i)`.
    ln_prior: f64,
    /// `log P(G_i)/W_i + Σ w_c·(−½ ln 2πv)/W_i`: the score of a perfect fit.
    offset: f64,
    /// `1 / W_i`.
    inv_w: f64,
    gate: f32,
    threshold: f32,
    /// Prototype energy and the accepted ratio range (see [`crate::model::GenericModel`]).
    energy: f32,
    energy_range: [f32; 2],
    directness_max: f32,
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
    /// Read-only, shared by the classifiers [`Classifier::share`] makes: one copy of the
    /// prototypes in cache however many performers a process serves.
    clusters: Arc<Vec<Cluster>>,
    /// Envelopes of the current candidate, for the lower bounds against every
    /// prototype (built once per candidate, whatever the prototypes' lengths).
    envelope: CandidateEnvelope,
    /// Per cluster, the bound of the rows after each row of its prototype
    /// ([`CandidateEnvelope::rest`]) for the current candidate: earlier abandoning.
    rest: Vec<Vec<f32>>,
    warper: Warper,
    feat: Vec<f32>,
    seq: Sequence,
    warp: Warp,
    raw: Vec<f32>,
    scoring: Scoring,
    open_set: bool,
    pruning: bool,
    pruned: u64,
    /// (lower bound, cluster) of the current candidate, visited nearest first.
    order: Vec<(f32, usize)>,
    /// (envelope radius, cluster): the order [`Classifier::bounds`] bounds them in, so the
    /// envelope builds each radius's table once and keeps one at a time.
    by_radius: Vec<(usize, usize)>,
    /// The bounded search in progress ([`Classifier::begin_above`]).
    job: Option<Job>,
    /// Per cluster, its normalised cost (or bound) in the last bounded search: the next
    /// one visits the clusters in this order, nearest first.
    hint: Vec<f32>,
    /// The visiting order of the bounded search in progress.
    visit: Vec<usize>,
    /// Per cluster, what the first pass of the search in progress found out, so the
    /// second needs no bound or dynamic program already done.
    known: Vec<Known>,
    /// The model's discriminative layer and each cluster's class in it (read-only).
    rescore: Option<Arc<Rescoring>>,
    /// Whether [`Classifier::decide`] uses it (when the model has one).
    rescoring: bool,
    /// Per class of the layer, its nearest (cluster, normalised cost) of the candidate.
    class_best: Vec<(usize, f32)>,
    /// The layer's features of the candidate.
    class_x: Vec<f32>,
    /// Each cluster's label, as an index into the model's distinct labels (read-only):
    /// the slots of [`Classifier::evidence`]'s per-label search.
    label_of: Arc<Vec<usize>>,
    /// Per distinct label, its nearest (cluster, normalised cost) of the candidate.
    label_best: Vec<(usize, f32)>,
    /// Borrows its largest buffers from the thread that runs it ([`Classifier::share_lent`]):
    /// the sizes it needs there, or `None` when it keeps buffers of its own.
    lent: Option<Arc<crate::scratch::Sizes>>,
}

/// A model's [`Rescorer`] with the class of each cluster in it.
#[derive(Debug)]
struct Rescoring {
    rescorer: Rescorer,
    class_of: Vec<usize>,
    /// The feature curve of the root's height, when the layer reads the step rate.
    height: Option<usize>,
}

/// What the first pass of a bounded search proved about one cluster's normalised cost.
#[derive(Clone, Copy, Debug)]
enum Known {
    Nothing,
    /// Greater than this (its bound or its abandoned dynamic program passed it).
    Above(f32),
    /// Exactly this raw cost (its dynamic program finished).
    Cost(f32),
}

/// A bounded search ([`Classifier::accepted_above`]) in progress: what its candidate is and
/// how far it got, so it can go on at the next call.
#[derive(Clone, Copy, Debug)]
struct Job {
    frames: usize,
    floor: f32,
    cap: f32,
    /// The candidate's path length and directness (open set only).
    motion: Option<(f32, f32)>,
    stage: Stage,
}

/// Where a bounded search stands: in which pass, at `visit[k]`, whose bound is done when
/// `bounded` and whose dynamic program has run up to `row`, with the best (cluster,
/// normalised cost) so far.
#[derive(Clone, Copy, Debug)]
struct Stage {
    verify: bool,
    k: usize,
    bounded: bool,
    row: usize,
    best: (usize, f32),
}

/// The verdict when there was nothing to decide.
const NONE: Verdict = Verdict {
    cluster: NO_CLUSTER,
    score: f32::NEG_INFINITY,
    rejected: true,
};

/// Work the budgeted search counts in: one element cost of one curve in a band cell of a
/// dynamic program; the other steps are counted in what they take in those units
/// (measured: a curve of a bound's row or block two, an envelope table five per value,
/// beginning a window five per value).
pub type Cells = u64;

/// Rows of a dynamic program run between two budget checks: a few microseconds of work.
const DP_ROWS: usize = 16;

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
                let variance = g.scoring_variance(curves);
                let norm: f64 = variance
                    .chunks(curves)
                    .flat_map(|f| f.iter().zip(&model.weights))
                    .map(|(&v, &w)| w as f64 * -0.5 * (2.0 * std::f64::consts::PI * v as f64).ln())
                    .sum();
                let proto = Sequence::from_values(&g.prototype, curves);
                let rank = farness(&proto, &model.weights);
                let far = far_rows(&rank);
                let rows = |v: &[f32]| -> Vec<f32> {
                    far.iter()
                        .flat_map(|&i| &v[i as usize * curves..(i as usize + 1) * curves])
                        .copied()
                        .collect()
                };
                Cluster {
                    blocks: RowBlocks::new(&proto, &rank),
                    far_proto: Sequence {
                        curves,
                        values: rows(&proto.values),
                        derivs: rows(&proto.derivs),
                    },
                    far_rows: far,
                    proto,
                    mean: g.mean.clone(),
                    inv_var: variance.iter().map(|&v| 1.0 / v).collect(),
                    density: model.density,
                    log_norm: match model.density {
                        Some(d) => variance
                            .iter()
                            .map(|&v| d.log_norm(v as f64) as f32)
                            .collect(),
                        None => Vec::new(),
                    },
                    ln_prior: (g.prior as f64).ln(),
                    offset: ((g.prior as f64).ln() + norm) / w_total,
                    inv_w: 1.0 / w_total,
                    gate: g.cost_gate,
                    threshold: g.score_threshold,
                    energy: g.energy,
                    energy_range: g.energy_range,
                    directness_max: g.directness_max,
                }
            })
            .collect();
        let mut c = Classifier::assemble(
            map,
            model.channels.clone(),
            model.clusters.iter().map(|g| g.label.clone()).collect(),
            model.frame_time,
            model.weights.clone(),
            Arc::new(clusters),
            Warper::new(model.warp, layout),
            model.scoring,
        );
        if let Some(r) = &model.rescore {
            let class_of = model
                .clusters
                .iter()
                .map(|g| r.classes.iter().position(|c| *c == g.label))
                .collect::<Option<Vec<usize>>>()
                .ok_or("rescore: a cluster's label is not one of its classes")?;
            // `Model::validate` checked the cues and that the features hold a height.
            let height = if r.cues.is_empty() {
                None
            } else {
                Some(c.height().ok_or(crate::rescore::NEEDS_HEIGHT)?)
            };
            c.set_rescore(Some(Arc::new(Rescoring {
                rescorer: r.clone(),
                class_of,
                height,
            })));
        }
        Ok(c)
    }

    fn set_rescore(&mut self, r: Option<Arc<Rescoring>>) {
        let k = r.as_ref().map_or(0, |r| r.rescorer.classes.len());
        let e = r.as_ref().map_or(0, |r| r.rescorer.cues.len());
        self.class_best = vec![(NO_CLUSTER, f32::INFINITY); k];
        self.class_x = vec![0.0; k + e];
        self.rescoring = r.is_some();
        self.rescore = r;
    }

    /// A classifier over the given model data with fresh buffers and default settings.
    #[allow(clippy::too_many_arguments)] // the read-only parts of a classifier
    fn assemble(
        map: FeatureMap,
        channels: Vec<String>,
        labels: Vec<String>,
        frame_time: f32,
        weights: Vec<f32>,
        clusters: Arc<Vec<Cluster>>,
        warper: Warper,
        scoring: Scoring,
    ) -> Classifier {
        let k = clusters.len();
        let mut distinct: Vec<&String> = Vec::new();
        let label_of: Vec<usize> = labels
            .iter()
            .map(|l| {
                distinct.iter().position(|d| *d == l).unwrap_or_else(|| {
                    distinct.push(l);
                    distinct.len() - 1
                })
            })
            .collect();
        let label_best = vec![(NO_CLUSTER, f32::INFINITY); distinct.len()];
        Classifier {
            map,
            channels,
            labels,
            frame_time,
            weights,
            clusters,
            envelope: CandidateEnvelope::new(),
            rest: vec![Vec::new(); k],
            warper,
            feat: Vec::new(),
            seq: Sequence::default(),
            warp: Warp::default(),
            raw: Vec::new(),
            scoring,
            open_set: true,
            pruning: true,
            pruned: 0,
            order: Vec::with_capacity(k),
            by_radius: Vec::with_capacity(k),
            job: None,
            hint: vec![0.0; k],
            visit: Vec::with_capacity(k),
            known: vec![Known::Nothing; k],
            rescore: None,
            rescoring: false,
            class_best: Vec::new(),
            class_x: Vec::new(),
            label_of: Arc::new(label_of),
            label_best,
            lent: None,
        }
    }

    /// Another classifier of the same model, sharing this one's prototypes, means and
    /// variances (read-only) and with buffers of its own: one per performer of a process,
    /// where [`Classifier::new`] for each would copy the model's data into each (50
    /// performers of a 60-prototype model: ≈ 200 MB instead of 4 MB, and a cache that
    /// holds none of it). Settings (open set, pruning) are copied; counters start at 0.
    ///
    /// Its buffers start as large as this one's (zeroed, untouched until used: see
    /// [`Warper::sized_like`]), and it looks up the band geometries this one shared
    /// ([`Classifier::share_geometries`]): a classifier warmed up on the longest candidates
    /// makes others that allocate nothing on them either, without classifying anything.
    pub fn share(&self) -> Classifier {
        use crate::warp::sized_like as like;
        let mut c = Classifier::assemble(
            self.map.clone(),
            self.channels.clone(),
            self.labels.clone(),
            self.frame_time,
            self.weights.clone(),
            Arc::clone(&self.clusters),
            self.warper.sized_like(),
            self.scoring,
        );
        c.set_rescore(self.rescore.clone());
        c.open_set = self.open_set;
        c.pruning = self.pruning;
        c.rescoring = self.rescoring;
        c.envelope = self.envelope.sized_like();
        c.rest = self.rest.iter().map(like).collect();
        c.feat = like(&self.feat);
        c.seq = self.seq.sized_like();
        c.warp = self.warp.sized_like();
        c.raw = like(&self.raw);
        c
    }

    /// Like [`Classifier::share`], but the new classifier keeps no buffers for the candidate
    /// (envelope tables, features, values, derivatives: most of a performer's memory with a
    /// real model) and borrows the running thread's for each [`Classifier::decide`] and
    /// [`Classifier::evidence`] (the thread-local set in `src/scratch.rs`): performers that
    /// one thread runs one at a time share one set. Sizes the calling thread's set like this classifier's
    /// buffers, so make it on the thread that will run it (there, classifying allocates
    /// nothing). For candidates decided in one call: the bounded search that goes on
    /// across calls ([`Classifier::begin_above`]) keeps its own.
    pub fn share_lent(&self) -> Classifier {
        let sizes = self.lent.clone().unwrap_or_else(|| {
            let [tables, g, h] = self.envelope.buffer_capacities();
            Arc::new(crate::scratch::Sizes {
                floats: [
                    tables,
                    g,
                    h,
                    self.feat.capacity(),
                    self.seq.values.capacity(),
                    self.seq.derivs.capacity(),
                ],
                kernel: self.warper.scratch_sized_like(),
            })
        });
        let mut c = self.share();
        let mut none = crate::scratch::Buffers::default();
        c.swap_lent(&mut none);
        crate::scratch::reserve(&sizes);
        c.lent = Some(sizes);
        c
    }

    /// Exchanges the buffers a lent classifier borrows with `b` (its inverse is itself).
    fn swap_lent(&mut self, b: &mut crate::scratch::Buffers) {
        self.envelope
            .swap_buffers([&mut b.tables, &mut b.g, &mut b.h]);
        std::mem::swap(&mut self.feat, &mut b.features);
        std::mem::swap(&mut self.seq.values, &mut b.values);
        std::mem::swap(&mut self.seq.derivs, &mut b.derivs);
        self.warper.swap_scratch(&mut b.kernel);
    }

    /// Runs `f` on this classifier with the thread's buffers lent to it when it borrows
    /// them ([`Classifier::share_lent`]); with its own otherwise, or when the thread's are
    /// in use.
    fn lent<R>(&mut self, f: impl FnOnce(&mut Self) -> R) -> R {
        if self.lent.is_none() {
            return f(self);
        }
        let mut f = Some(f);
        let done = crate::scratch::with(|b| {
            self.swap_lent(b);
            let r = f.take().map(|f| f(self));
            self.swap_lent(b);
            r
        });
        match (done.flatten(), f) {
            (Some(r), _) => r,
            (None, Some(f)) => f(self),
            // `f` ran and returned (the `take` above), so `done` holds its result.
            (None, None) => unreachable!("a lent classification ran without a result"),
        }
    }

    /// Makes the band geometries computed so far (one per prototype length, candidate
    /// length and radius met) read-only and shared with the classifiers
    /// [`Classifier::share`] makes from now on, so they need not compute or keep their own.
    pub fn share_geometries(&mut self) {
        self.envelope.share_geometries();
    }

    /// Keep the band geometry of every (prototype, candidate length) met (on, the default)
    /// or compute it again for each bound into reused buffers (off: for candidates of any
    /// length, whose cache would grow with each new length); see
    /// [`CandidateEnvelope::keep_geometries`].
    pub fn keep_geometries(&mut self, on: bool) {
        self.envelope.keep_geometries(on);
    }

    /// Sizes every buffer for candidates of up to `frames` raw frames, so that classifying
    /// them later allocates nothing: classifies one still candidate of that length once
    /// with pruning (envelope tables, bounds) and once without (every prototype's dynamic
    /// program), and takes its evidence. Costs a full classification of the longest
    /// candidate: call it once on a template, then [`Classifier::share`] copies the sizes.
    pub fn reserve(&mut self, frames: usize) {
        let raw = vec![0.0; frames * self.channels.len()];
        let pruning = self.pruning;
        for on in [true, false] {
            self.pruning = on;
            let _ = self.decide(&raw, frames);
            let _ = self.evidence(&raw, frames);
        }
        self.pruning = pruning;
        self.pruned = 0;
    }

    /// Deciding by the model's discriminative layer ([`crate::rescore`], the default when
    /// the model has one) or by the nearest prototype alone (off). Applies to
    /// [`Classifier::decide`] and what calls it; the bounded search of the sliding-window
    /// recogniser ([`Classifier::begin_above`]) always ranks by cost.
    pub fn set_rescoring(&mut self, on: bool) {
        self.rescoring = on && self.rescore.is_some();
    }

    /// Whether decisions go through the discriminative layer.
    pub fn rescoring(&self) -> bool {
        self.rescoring
    }

    /// Rejection on (the default) or off. Off, every cluster is a candidate and the
    /// argmax is never rejected: the paper's closed-set classifier.
    pub fn set_open_set(&mut self, on: bool) {
        self.open_set = on;
    }

    /// Skipping clusters that cannot be nearer than the best so far (early abandoning;
    /// lower bounds)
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

    /// The feature map from raw channels to the model's curves.
    pub fn feature_map(&self) -> &FeatureMap {
        &self.map
    }

    /// Feature curves per frame (what [`Classifier::begin_above_features`] takes).
    pub fn curves(&self) -> usize {
        self.weights.len()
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
        self.lent(|c| {
            if !c.map_candidate(raw, frames) {
                return NONE;
            }
            c.decide_mapped(frames).0
        })
    }

    /// Maps `frames` raw frames into `feat`; `false` (nothing mapped) when there is nothing
    /// to decide: no frames, no clusters, or a value that is not finite.
    fn map_candidate(&mut self, raw: &[f32], frames: usize) -> bool {
        if frames == 0 || self.clusters.is_empty() || raw.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.map.apply_frames(raw, frames, &mut self.feat);
        true
    }

    /// [`Classifier::decide`] and what the learned acceptance rule reads of the decision
    /// ([`crate::accept::FEATURES`]), or `None` when there was nothing to decide. Its
    /// margin needs the nearest cluster of every other label, so the search keeps one
    /// exact answer per label (per class of the discriminative layer where the decision is
    /// the layer's): dearer than [`Classifier::decide`]'s single answer, so meant for a
    /// candidate a spotter has already cut (a segment), not for every window.
    pub fn evidence(
        &mut self,
        raw: &[f32],
        frames: usize,
    ) -> Option<(Verdict, [f32; crate::accept::N_FEATURES])> {
        self.lent(|c| c.evidence_own(raw, frames))
    }

    /// [`Classifier::evidence`] in the buffers the classifier holds now.
    fn evidence_own(
        &mut self,
        raw: &[f32],
        frames: usize,
    ) -> Option<(Verdict, [f32; crate::accept::N_FEATURES])> {
        if !self.map_candidate(raw, frames) {
            return None;
        }
        let m = frames;
        // Another label farther than MARGIN × the winner's cost makes the choice as sure
        // as it gets.
        const MARGIN: f32 = 4.0;
        // The winner, its normalised cost as the decision compared it with the gate, and
        // the nearest normalised cost of any other label.
        let (v, cost, other) = if self.scoring == Scoring::Cost && !self.rescoring {
            // The nearest cluster is the nearest of the per-label answers: one search.
            self.seq.set_values(&self.feat, self.weights.len());
            self.per_label(m);
            let win = self
                .label_best
                .iter()
                .copied()
                .fold((NO_CLUSTER, f32::INFINITY), |b, s| {
                    if s.1 < b.1 || (s.1 == b.1 && s.0 < b.0) {
                        s
                    } else {
                        b
                    }
                });
            let other = other_than(&self.label_best, win.0, &self.label_of);
            let v = Verdict {
                cluster: win.0,
                score: -win.1,
                rejected: false,
            };
            let (v, cost) = self.gated(v, win.1);
            (v, cost, other)
        } else {
            let (v, cost) = self.decide_mapped(frames);
            if v.cluster == NO_CLUSTER {
                return None;
            }
            let other = if self.scoring == Scoring::Cost {
                // The layer's search already holds every class's nearest.
                let r = Arc::clone(self.rescore.as_ref().expect("rescoring needs a layer"));
                other_than(&self.class_best, v.cluster, &r.class_of)
            } else {
                self.per_label(m);
                other_than(&self.label_best, v.cluster, &self.label_of)
            };
            (v, cost, other)
        };
        if v.cluster == NO_CLUSTER {
            return None;
        }
        let c = &self.clusters[v.cluster];
        let n = c.proto.frames();
        let ln = |x: f32| x.max(1e-6).ln().clamp(-10.0, 10.0);
        let gate = if c.gate.is_finite() && c.gate > 0.0 {
            ln(cost / c.gate)
        } else {
            0.0
        };
        let pl = crate::features::path_length(&self.feat, &self.weights);
        let energy = if c.energy > 0.0 {
            ln(pl / c.energy)
        } else {
            0.0
        };
        let direct = crate::features::directness_over(&self.feat, &self.weights, pl);
        let length = ln(m as f32 / n.max(1) as f32);
        let margin = if cost > 0.0 {
            ln(other.min(MARGIN * cost) / cost)
        } else {
            ln(MARGIN)
        };
        // How the candidate was cut (joined across pauses or not, how the stream's speed
        // went) is the spotter's to fill in: a classifier sees frames, not segments.
        let mut x = [0.0; crate::accept::N_FEATURES];
        x[..crate::accept::CUT_FEATURES].copy_from_slice(&[gate, energy, direct, length, margin]);
        Some((v, x))
    }

    /// Each label's nearest (cluster, normalised cost) of the candidate `seq` of `m`
    /// frames into `label_best`.
    fn per_label(&mut self, m: usize) {
        let label_of = Arc::clone(&self.label_of);
        let mut slots = std::mem::take(&mut self.label_best);
        self.nearest_in(m, Some(&label_of), &mut slots);
        self.label_best = slots;
    }

    /// [`Classifier::decide`] on the candidate already mapped into `feat`, and the
    /// winner's normalised warp cost (what its cost gate is checked against).
    /// The caller has checked what `decide` checks first.
    fn decide_mapped(&mut self, frames: usize) -> (Verdict, f32) {
        self.seq.set_values(&self.feat, self.weights.len());
        let (best, cost) = match self.scoring {
            Scoring::Cost if self.rescoring => self.rescored(frames),
            Scoring::Cost => self.nearest(frames),
            Scoring::Likelihood => self.most_likely(frames),
        };
        self.gated(best, cost)
    }

    /// The decision `best` at normalised cost `cost` with the open set's gates applied
    /// (rejected outside them); [`NONE`] when there is no cluster.
    fn gated(&self, best: Verdict, cost: f32) -> (Verdict, f32) {
        if best.cluster == NO_CLUSTER {
            return (NONE, f32::INFINITY);
        }
        let mut best = best;
        if self.open_set {
            let c = &self.clusters[best.cluster];
            best.rejected = cost > c.gate
                || (self.scoring == Scoring::Likelihood && best.score < c.threshold)
                || !self.motion_fits(c);
        }
        (best, cost)
    }

    /// Whether the candidate (in `self.feat`) moves about as much as the cluster's
    /// prototype: its energy ratio inside the cluster's learned range.
    /// The gates on how the candidate moves (energy range, directness), which
    /// [`Classifier::decide`] and the recogniser's bounded search must apply alike.
    fn motion_fits(&self, c: &Cluster) -> bool {
        self.energy_fits(c)
            && (c.directness_max >= f32::MAX
                || crate::features::directness(&self.feat, &self.weights) <= c.directness_max)
    }

    fn energy_fits(&self, c: &Cluster) -> bool {
        energy_fits_with(c, || {
            crate::features::path_length(&self.feat, &self.weights)
        })
    }

    /// The nearest prototype by normalised cost, and that cost. Clusters are visited
    /// in the order of their lower bounds, and a cluster whose bound (or early-abandoned
    /// dynamic program) exceeds the best normalised cost so far is skipped: it cannot
    /// be nearer, so pruning never changes the result.
    fn nearest(&mut self, m: usize) -> (Verdict, f32) {
        let mut best = [(NO_CLUSTER, f32::INFINITY)];
        self.nearest_in(m, None, &mut best);
        let best = best[0];
        (
            Verdict {
                cluster: best.0,
                score: -best.1,
                rejected: false,
            },
            best.1,
        )
    }

    /// The nearest (cluster, normalised cost) of the candidate in `best`: one slot for all
    /// clusters, or with `class_of` one slot per class (cluster `i` competes in slot
    /// `class_of[i]`). Clusters are visited nearest bound first, and one is skipped when
    /// its bound or abandoned dynamic program exceeds its slot's best so far, so each
    /// slot's answer is exact.
    fn nearest_in(&mut self, m: usize, class_of: Option<&[usize]>, best: &mut [(usize, f32)]) {
        self.bounds(m);
        // Nearest-first makes the best-so-far tight early; ties keep the index order.
        self.order
            .sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        best.fill((NO_CLUSTER, f32::INFINITY));
        for k in 0..self.order.len() {
            let (lb, i) = self.order[k];
            let slot = class_of.map_or(0, |c| c[i]);
            let n = self.clusters[i].proto.frames();
            if self.pruning && lb > best[slot].1 {
                if class_of.is_none() {
                    // Sorted: no later cluster can be nearer either.
                    self.pruned += (self.order.len() - k) as u64;
                    break;
                }
                self.pruned += 1;
                continue;
            }
            let limit = if self.pruning {
                raw_limit(best[slot].1, n, m)
            } else {
                f32::INFINITY
            };
            let rest: &[f32] = if self.pruning { &self.rest[i] } else { &[] };
            match self
                .warper
                .cost_below_rest(&self.clusters[i].proto, &self.seq, limit, rest)
            {
                Some(cost) => nearer(&mut best[slot], i, cost, n, m, f32::INFINITY),
                None => self.pruned += 1,
            }
        }
    }

    /// The class the discriminative layer picks from every class's nearest normalised
    /// cost, its nearest cluster and that cost. Each class's nearest is exact: a cluster
    /// is skipped only when its bound exceeds its own class's best so far.
    fn rescored(&mut self, m: usize) -> (Verdict, f32) {
        let r = Arc::clone(self.rescore.as_ref().expect("rescoring needs a layer"));
        let mut class_best = std::mem::take(&mut self.class_best);
        self.nearest_in(m, Some(&r.class_of), &mut class_best);
        self.class_best = class_best;
        // A class without a finite cost counts as far as the farthest class that has one.
        let far = self
            .class_best
            .iter()
            .map(|b| b.1)
            .filter(|c| c.is_finite())
            .fold(crate::rescore::COST_FLOOR, f32::max);
        for (x, b) in self.class_x.iter_mut().zip(&self.class_best) {
            *x = Rescorer::feature(if b.1.is_finite() { b.1 } else { far });
        }
        if let Some(h) = r.height {
            let k = self.class_best.len();
            let cues = self.mapped_cues(h, m);
            self.class_x[k..].copy_from_slice(&cues);
        }
        let (cluster, cost) = self.class_best[r.rescorer.best(&self.class_x)];
        if cluster == NO_CLUSTER {
            return self.nearest(m);
        }
        (
            Verdict {
                cluster,
                score: -cost,
                rejected: false,
            },
            cost,
        )
    }

    /// Fills `order` with every cluster's normalised lower bound (0 without pruning)
    /// and `rest` with the bounds of the rows still to come, for the candidate `seq` of
    /// `m` frames.
    fn bounds(&mut self, m: usize) {
        let (measure, band) = (self.warper.config().measure, self.warper.config().band);
        self.order.clear();
        self.by_radius.clear();
        if self.pruning {
            self.envelope.reset(&self.seq);
            // Prototypes of many lengths need many radii: grouped by radius, each table is
            // built once and one is kept at a time (a performer's envelope memory is one
            // table, not one per radius). The order of `order` is restored by sorting.
            for (i, c) in self.clusters.iter().enumerate() {
                let r = self.envelope.row_radius(c.proto.frames(), band);
                self.by_radius.push((r, i));
            }
            self.by_radius.sort_unstable();
        } else {
            self.by_radius
                .extend((0..self.clusters.len()).map(|i| (0, i)));
        }
        for k in 0..self.by_radius.len() {
            let i = self.by_radius[k].1;
            let n = self.clusters[i].proto.frames();
            let lb = if self.pruning {
                let (proto, layout) = (&self.clusters[i].proto, self.warper.layout());
                let lb = lb_keogh_rows_below(
                    &mut self.envelope,
                    proto,
                    &self.seq,
                    layout,
                    band,
                    measure,
                    f32::INFINITY,
                    &[],
                );
                self.rest[i].clear();
                self.rest[i].extend_from_slice(self.envelope.rest());
                lb
            } else {
                0.0
            };
            self.order
                .push((crate::train::normalised_cost(lb, n, m), i));
        }
    }

    /// The next few rows of cluster `i`'s dynamic program against the candidate, from
    /// `row` on (advanced), abandoning above `limit`; the budget is charged for what ran,
    /// so a program abandoned early costs only up to there.
    fn dp_rows(&mut self, i: usize, limit: f32, row: &mut usize, budget: &mut Cells) -> Rows {
        let n = self.clusters[i].proto.frames();
        let cells = (2 * self.warper.config().band as Cells + 1) * self.weights.len() as Cells;
        let end = (*row + DP_ROWS).min(n);
        let step = self.warper.cost_below_rest_rows(
            &self.clusters[i].proto,
            &self.seq,
            limit,
            &self.rest[i],
            *row..end,
        );
        *budget = budget.saturating_sub((end - *row) as Cells * cells);
        *row = end;
        step
    }

    /// `Some((cluster, score))` exactly when [`Classifier::decide`] would accept the
    /// motion with a score above `floor`, `None` otherwise: what a spotter needs, which
    /// drops rejected windows and keeps the best-scoring one. Knowing that lets the
    /// search skip more, still exactly: an accepted winner `w` has
    /// `lb_w ≤ c_w ≤ τ_w` and passes its motion gates, so only clusters whose bound
    /// passes their own gates can be accepted (none: no dynamic program at all), and
    /// nothing at or above `max τ` of those, or at or below the floor, needs to be found.
    /// Keep the gates here in step with [`Classifier::decide`]'s.
    pub(crate) fn accepted_above(
        &mut self,
        raw: &[f32],
        frames: usize,
        floor: f32,
    ) -> Option<(usize, f32)> {
        match self.begin_above(raw, frames, floor) {
            Poll::Ready(r) => r,
            Poll::Pending => match self.resume(&mut { Cells::MAX }) {
                Poll::Ready(r) => r,
                Poll::Pending => unreachable!("an unlimited budget finishes"),
            },
        }
    }

    /// Starts the bounded search a spotter asks for on `frames` raw frames: its answer is
    /// `Some((cluster, score))` exactly when [`Classifier::decide`] would accept the motion
    /// with a score above `floor`, else `None` (a spotter keeps only the best accepted
    /// window of a round, which lets the search skip more, still exactly). It is finished by
    /// [`Classifier::resume`] a budget at a time, with the same answer bit for bit.
    /// `Ready` when it needed no search (or pruning is off, or the scoring has no bounds:
    /// then the whole classification ran here). A search still in progress is dropped.
    pub fn begin_above(
        &mut self,
        raw: &[f32],
        frames: usize,
        floor: f32,
    ) -> Poll<Option<(usize, f32)>> {
        self.job = None;
        if !self.pruning || self.scoring != Scoring::Cost {
            let v = self.decide(raw, frames);
            return Poll::Ready(v.accepted_above(floor));
        }
        if frames == 0 || self.clusters.is_empty() || raw.iter().any(|v| !v.is_finite()) {
            return Poll::Ready(None);
        }
        self.map.apply_frames(raw, frames, &mut self.feat);
        self.seq.set_values(&self.feat, self.weights.len());
        self.begin_mapped(frames, floor)
    }

    /// [`Classifier::begin_above`] on a window already mapped to features, `frames ×
    /// curves` values (what [`FeatureMap::apply_frames`] would make of it): what a caller
    /// that maps each frame once (see [`FeatureMap::is_frame_local`]) hands in.
    ///
    /// # Panics
    /// When `features.len() != frames × curves`.
    pub fn begin_above_features(
        &mut self,
        features: &[f32],
        frames: usize,
        floor: f32,
    ) -> Poll<Option<(usize, f32)>> {
        assert_eq!(
            features.len(),
            frames * self.weights.len(),
            "feature window"
        );
        self.job = None;
        // A fold without early exit vectorises; `any` did not (a window is 10⁴ values).
        let bad = features.iter().fold(false, |bad, v| bad | !v.is_finite());
        if frames == 0 || self.clusters.is_empty() || bad {
            return Poll::Ready(None);
        }
        if !self.pruning || self.scoring != Scoring::Cost {
            self.feat.clear();
            self.feat.extend_from_slice(features);
            let (v, _) = self.decide_mapped(frames);
            return Poll::Ready(v.accepted_above(floor));
        }
        // The bounded search reads the candidate from `seq` only: one copy, not two.
        self.seq.set_values(features, self.weights.len());
        self.begin_mapped(frames, floor)
    }

    /// The motion gates and the job of the candidate in `seq`.
    fn begin_mapped(&mut self, frames: usize, floor: f32) -> Poll<Option<(usize, f32)>> {
        // score = −norm > floor ⇔ norm < −floor.
        let mut cap = -floor;
        // An accepted winner passes its own motion gates (O(frames) once, where a bound is
        // O(frames) per cluster): when no cluster's pass (rest, a piece of a gesture) no
        // bound is needed, and the widest gate among those that pass caps every bound.
        let motion = self.open_set.then(|| {
            let v = &self.seq.values;
            let pl = crate::features::path_length(v, &self.weights);
            (pl, crate::features::directness_over(v, &self.weights, pl))
        });
        if let Some((pl, dir)) = motion {
            let widest = self
                .clusters
                .iter()
                .filter(|c| moves(c, pl, dir))
                .map(|c| c.gate)
                .fold(f32::NEG_INFINITY, f32::max);
            if widest == f32::NEG_INFINITY {
                self.pruned += self.clusters.len() as u64;
                return Poll::Ready(None);
            }
            cap = cap.min(widest.next_up());
        }
        self.envelope.reset(&self.seq);
        // One envelope table for every prototype, however many radii their lengths need.
        let band = self.warper.config().band;
        for c in self.clusters.iter() {
            self.envelope.cover(c.proto.frames(), band);
        }
        // Nearest first, guessed from the last search (the windows a spotter asks about
        // one after another overlap): a near best found early makes every later bound and
        // dynamic program abandon sooner. The order changes how soon, never the answer.
        self.visit.clear();
        self.visit.extend(0..self.clusters.len());
        let hint = &self.hint;
        self.visit
            .sort_unstable_by(|&a, &b| hint[a].total_cmp(&hint[b]).then(a.cmp(&b)));
        self.known.fill(Known::Nothing);
        self.job = Some(Job {
            frames,
            floor,
            cap,
            motion,
            stage: Stage {
                verify: false,
                k: 0,
                bounded: false,
                row: 0,
                best: (NO_CLUSTER, cap),
            },
        });
        Poll::Pending
    }

    /// Goes on with the search [`Classifier::begin_above`] started, for at most about
    /// `budget` cells of work (less what it used; one step — a bound, or a few rows of one
    /// dynamic program — may overrun it). `Ready` with the answer once the search is over;
    /// `Ready(None)` also when no search is in progress.
    ///
    /// Two passes, both exact. An accepted answer is the nearest of the clusters that
    /// pass their own gates, so the first pass looks for that one only: each cluster that
    /// passes its motion gates is bounded and warped with the lesser of its gate and the
    /// best so far as the limit (most windows, rest or pieces of gestures, end here with
    /// no such cluster). The second pass checks that no other cluster is nearer than the
    /// one found (which would win and reject the window), against that tight limit.
    pub fn resume(&mut self, budget: &mut Cells) -> Poll<Option<(usize, f32)>> {
        let Some(mut job) = self.job.take() else {
            return Poll::Ready(None);
        };
        let m = job.frames;
        let (measure, band) = (self.warper.config().measure, self.warper.config().band);
        let Stage {
            mut verify,
            mut k,
            mut bounded,
            mut row,
            mut best,
        } = job.stage;
        loop {
            if k == self.visit.len() {
                // Closed set: every cluster took part in the first pass.
                if verify || best.0 == NO_CLUSTER || !self.open_set {
                    break;
                }
                (verify, k) = (true, 0);
                continue;
            }
            if *budget == 0 {
                job.stage = Stage {
                    verify,
                    k,
                    bounded,
                    row,
                    best,
                };
                self.job = Some(job);
                return Poll::Pending;
            }
            let i = self.visit[k];
            let c = &self.clusters[i];
            let n = c.proto.frames();
            // First pass: nearer than the best so far and within its own gates; second:
            // nearer than the answer.
            let target = match job.motion {
                _ if verify => best.1,
                Some((pl, dir)) if !moves(c, pl, dir) => {
                    k += 1;
                    continue;
                }
                // norm ≤ gate ⇔ norm < next_up(gate).
                Some(_) => best.1.min(c.gate.next_up()),
                None => best.1,
            };
            if verify && i == best.0 {
                k += 1;
                continue;
            }
            if verify && !bounded {
                // What the first pass proved decides as its dynamic program would: a cost
                // above a target at least the answer's cannot be nearer; a known cost is
                // compared as the finished program's would be.
                match self.known[i] {
                    Known::Above(t) if t >= best.1 => {
                        k += 1;
                        continue;
                    }
                    Known::Cost(cost) => {
                        if outranks(&mut best, i, cost, n, m) {
                            return Poll::Ready(None);
                        }
                        k += 1;
                        continue;
                    }
                    _ => {}
                }
            }
            if !bounded {
                // Stop clear of the target, so the lowered partial bound still exceeds it.
                let raw = target * (n + m) as f32 * 1.001;
                // Blocks of rows first: most clusters are ruled out there, at a fraction
                // of the rows' work.
                let lb = lb_keogh_blocks_below(
                    &mut self.envelope,
                    &c.blocks,
                    &self.seq,
                    self.warper.layout(),
                    band,
                    measure,
                    raw,
                );
                *budget = budget.saturating_sub(self.envelope.work());
                let lb = crate::train::normalised_cost(lb, n, m);
                if lb > target {
                    if !verify {
                        self.hint[i] = lb;
                        self.known[i] = Known::Above(target);
                    }
                    self.pruned += 1;
                    k += 1;
                    continue;
                }
                let lb = lb_keogh_rows_below(
                    &mut self.envelope,
                    &c.far_proto,
                    &self.seq,
                    self.warper.layout(),
                    band,
                    measure,
                    raw,
                    &c.far_rows,
                );
                // Charged for the rows it summed (most bounds stop after a fraction) and
                // the table it built.
                *budget = budget.saturating_sub(self.envelope.work());
                let lb = crate::train::normalised_cost(lb, n, m);
                if !verify {
                    self.hint[i] = lb;
                }
                if lb > target {
                    if !verify {
                        self.known[i] = Known::Above(target);
                    }
                    self.pruned += 1;
                    k += 1;
                    continue;
                }
                self.rest[i].clear();
                self.rest[i].extend_from_slice(self.envelope.rest());
                bounded = true;
            }
            match self.dp_rows(i, raw_limit(target, n, m), &mut row, budget) {
                Rows::Paused => continue,
                Rows::Done(None) => {
                    // Abandoned above `raw_limit(target)`: the cost exceeds `target`.
                    if !verify {
                        self.known[i] = Known::Above(target);
                    }
                    self.pruned += 1;
                }
                Rows::Done(Some(cost)) => {
                    if !verify {
                        self.known[i] = Known::Cost(cost);
                    }
                    self.hint[i] = crate::train::normalised_cost(cost, n, m);
                    if verify {
                        if outranks(&mut best, i, cost, n, m) {
                            return Poll::Ready(None);
                        }
                    } else if job.motion.is_none() || self.hint[i] <= self.clusters[i].gate {
                        nearer(&mut best, i, cost, n, m, job.cap);
                    }
                }
            }
            (k, bounded, row) = (k + 1, false, 0);
        }
        let (cluster, cost) = best;
        if cluster == NO_CLUSTER {
            return Poll::Ready(None);
        }
        // The first pass admitted only clusters within their own gates.
        debug_assert!(job.motion.is_none_or(|(pl, dir)| {
            let c = &self.clusters[cluster];
            cost <= c.gate && moves(c, pl, dir)
        }));
        let score = -cost;
        Poll::Ready((score > job.floor).then_some((cluster, score)))
    }

    /// The cluster of largest likelihood score (every cluster is warped: a score has no
    /// lower bound to prune with), and the winner's normalised cost.
    fn most_likely(&mut self, m: usize) -> (Verdict, f32) {
        let mut best = (
            Verdict {
                cluster: NO_CLUSTER,
                score: f32::NEG_INFINITY,
                rejected: false,
            },
            f32::INFINITY,
        );
        let curves = self.weights.len();
        let w_frame: f64 = self.weights.iter().map(|&w| w as f64).sum();
        for (i, c) in self.clusters.iter().enumerate() {
            self.warper.warp_into(&c.proto, &self.seq, &mut self.warp);
            let score = match c.density {
                Some(density) => {
                    // Along the path: every candidate frame against the prototype frame
                    // it is matched to, the fit summed and normalised by both lengths
                    // as the warp cost is; the normaliser averaged per matched parameter.
                    let (mut fit, mut norm, mut count) = (0.0f64, 0.0f64, 0.0f64);
                    let ranges = &self.warper.layout().ranges;
                    for (path, &(c0, c1)) in self.warp.paths.iter().zip(ranges) {
                        let (c0, c1) = (c0 as usize, c1 as usize);
                        for &(pi, pj) in path {
                            let (pi, pj) = (pi as usize * curves, pj as usize * curves);
                            let x = &self.seq.values[pj + c0..pj + c1];
                            let mu = &c.mean[pi + c0..pi + c1];
                            let iv = &c.inv_var[pi + c0..pi + c1];
                            let ln = &c.log_norm[pi + c0..pi + c1];
                            let w = &self.weights[c0..c1];
                            let (mut ff, mut nf, mut wf) = (0.0f32, 0.0f32, 0.0f32);
                            for k in 0..c1 - c0 {
                                let d = x[k] - mu[k];
                                ff += w[k] * density.penalty(d * d * iv[k]);
                                nf += w[k] * ln[k];
                                wf += w[k];
                            }
                            fit += ff as f64;
                            norm += nf as f64;
                            count += wf as f64;
                        }
                    }
                    let both = ((c.proto.frames() + m) as f64 * w_frame).max(f64::MIN_POSITIVE);
                    (norm / count.max(f64::MIN_POSITIVE) + (c.ln_prior - 0.5 * fit) / both) as f32
                }
                None => {
                    let mut z = 0.0f64;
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
                    (c.offset - 0.5 * z * c.inv_w) as f32
                }
            };
            if best.0.cluster == NO_CLUSTER || score > best.0.score {
                let cost = crate::train::normalised_cost(self.warp.cost, c.proto.frames(), m);
                best = (
                    Verdict {
                        cluster: i,
                        score,
                        rejected: false,
                    },
                    cost,
                );
            }
        }
        best
    }

    /// The feature curve of the root's height, if the features hold one
    /// ([`crate::features::root_height`]).
    pub(crate) fn height(&self) -> Option<usize> {
        crate::features::root_height(self.map.names())
    }

    /// The step-rate cues ([`crate::cadence::CUES`]) of the `m` frames mapped last, read
    /// from feature curve `height`.
    pub(crate) fn mapped_cues(&self, height: usize, m: usize) -> [f32; 2] {
        let curves = self.weights.len();
        crate::cadence::cues(&self.feat, curves, height, m, 1.0 / self.frame_time)
    }

    /// Every cluster's normalised warp cost to a whole motion (no pruning, no gates): what
    /// a discriminative layer learns from ([`crate::rescore::learn`]).
    pub fn cluster_costs(&mut self, m: &Motion) -> Result<Vec<f32>, ClassifyError> {
        let raw = self.raw_of(m)?;
        let frames = m.frames();
        self.map.apply_frames(&raw, frames, &mut self.feat);
        self.raw = raw;
        self.seq.set_values(&self.feat, self.weights.len());
        Ok(self
            .clusters
            .iter()
            .map(|c| {
                let cost = self.warper.cost(&c.proto, &self.seq);
                crate::train::normalised_cost(cost, c.proto.frames(), frames)
            })
            .collect())
    }

    /// Classifies a whole motion, picking the model's channels by name (the motion may
    /// hold more, in any order).
    pub fn classify_motion(&mut self, m: &Motion) -> Result<Decision, ClassifyError> {
        let raw = self.raw_of(m)?;
        let d = self.classify(&raw, m.frames());
        self.raw = raw;
        Ok(d)
    }

    /// The model's channels of `m`, time-major, in the classifier's reused buffer (hand
    /// it back to `self.raw`), after checking the frame time, channels and values.
    fn raw_of(&mut self, m: &Motion) -> Result<Vec<f32>, ClassifyError> {
        if (m.frame_time - self.frame_time).abs() > 0.01 * self.frame_time {
            return Err(ClassifyError::FrameTime {
                motion: m.source.clone(),
                found: m.frame_time,
                expected: self.frame_time,
            });
        }
        let idx: Vec<Option<usize>> = self.channels.iter().map(|c| m.index_of(c)).collect();
        let missing: Vec<&str> = idx
            .iter()
            .zip(&self.channels)
            .filter(|(k, _)| k.is_none())
            .map(|(_, c)| c.as_str())
            .collect();
        crate::stream::check_missing(&missing, self.channels.len()).map_err(|why| {
            ClassifyError::Skeleton {
                motion: m.source.clone(),
                why,
            }
        })?;
        let mut raw = std::mem::take(&mut self.raw);
        raw.clear();
        for t in 0..m.frames() {
            let f = m.frame(t);
            for &k in &idx {
                // A channel missing (at most the share allowed) reads 0, as in a stream.
                let Some(k) = k else {
                    raw.push(0.0);
                    continue;
                };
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
        Ok(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{self, StreamConfig, SynthConfig};
    use crate::train::{self, TrainConfig};

    /// The synthetic clip set of `per_class` takes per class (seed `seed`) and its labels.
    fn synth_set(per_class: usize, seed: u64) -> (Vec<crate::motion::Motion>, Vec<String>) {
        synth::generate(&SynthConfig {
            per_class,
            seed,
            ..SynthConfig::default()
        })
        .into_iter()
        .unzip()
    }

    /// A synthetic stream of four gestures (seed `seed`), time-major in `model`'s channel
    /// order, with the take and its gestures' spans.
    fn stream_raw(
        model: &crate::model::Model,
        seed: u64,
    ) -> (Vec<f32>, crate::bvh::BvhData, Vec<synth::TruthSpan>) {
        let (take, spans) = synth::stream_data(&StreamConfig {
            gestures: 4,
            seed,
            fps: 1.0 / model.frame_time,
            ..StreamConfig::default()
        });
        // The model's channels in the take's order.
        let names = synth::skeleton().channel_names();
        let idx: Vec<usize> = model
            .channels
            .iter()
            .map(|c| {
                names
                    .iter()
                    .position(|n| n == c)
                    .expect("synthetic channel")
            })
            .collect();
        let w = take.skeleton.channel_count();
        let raw: Vec<f32> = (0..take.frames)
            .flat_map(|t| {
                idx.iter()
                    .map(|&k| take.values[t * w + k])
                    .collect::<Vec<_>>()
            })
            .collect();
        (raw, take, spans)
    }

    /// `accepted_above` is `decide` filtered to accepted answers above the floor, on
    /// stream windows of many lengths and on held poses (which the energy gate rejects).
    #[test]
    fn accepted_above_is_decide_filtered() {
        let (clips, labels) = synth_set(4, 4);
        let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})
            .expect("training");
        let (raw, take, spans) = stream_raw(&model, 8);
        let ch = model.channels.len();
        let mut windows: Vec<Vec<f32>> = Vec::new();
        for len in [30, 45, 60, 75, 90] {
            for end in (len..take.frames).step_by(17) {
                windows.push(raw[(end - len) * ch..end * ch].to_vec());
            }
            // A held pose: cheap to warp onto a prototype at rest, but it does not move.
            let pose = &raw[take.frames / 2 * ch..(take.frames / 2 + 1) * ch];
            windows.push(pose.repeat(len));
            // A straight shift from one pose to another: it moves, but goes nowhere and back.
            let mid = (spans[0].start_frame + spans[0].end_frame) / 2;
            let other = &raw[mid * ch..(mid + 1) * ch];
            windows.push(
                (0..len)
                    .flat_map(|t| {
                        let u = t as f32 / (len - 1) as f32;
                        pose.iter().zip(other).map(move |(a, b)| a + (b - a) * u)
                    })
                    .collect(),
            );
        }
        let (accepted, energy_rejected, motion_rejected, _, steps) =
            compare_bounded(&model, &windows, ch);
        // The comparison must be able to fail both ways, and searches must have been cut.
        assert!(steps > 10, "{steps}");
        assert!(accepted > 5 && accepted < windows.len(), "{accepted}");
        assert!(energy_rejected > 0, "no window met the energy gate");
        assert!(
            motion_rejected > energy_rejected,
            "no window met the directness gate alone"
        );
        // Gates far apart: the nearest cluster is often outside its (tight) gate while a
        // farther one is within its (wide) gate, which only the search's second pass finds.
        let mut skewed = model.clone();
        for (j, g) in skewed.clusters.iter_mut().enumerate() {
            g.cost_gate *= if j % 2 == 0 { 100.0 } else { 0.01 };
        }
        let (_, _, _, gate_rejected, _) = compare_bounded(&skewed, &windows, ch);
        assert!(gate_rejected > 5, "{gate_rejected}");
    }

    /// The acceptance rule's evidence is that of a search without pruning (each label's
    /// nearest is exact, so the margin is), and its decision is `decide`'s: with nearest,
    /// rescored and likelihood decisions, on stream windows of many lengths.
    #[test]
    fn evidence_is_exact_and_decides_as_decide() {
        let (clips, labels) = synth_set(4, 5);
        // A cluster per clip, so each label has several and its nearest can be pruned.
        let cfg = TrainConfig {
            dmax: Some(1e-6),
            ..TrainConfig::default()
        };
        let mut model = train::fit(&clips, Some(&labels), &cfg, &|_, _| {}).expect("training");
        assert_eq!(model.clusters.len(), clips.len());
        let groups: Vec<String> = (0..clips.len()).map(|i| format!("g{}", i % 3)).collect();
        train::fit_layers(
            &mut model,
            &clips,
            &labels,
            &groups,
            &cfg,
            &train::Layers {
                rescore: Some(crate::rescore::LearnConfig::unjudged(Default::default())),
                accept: None,
            },
        )
        .expect("layer");
        assert!(model.rescore.is_some(), "the test needs a layer");
        let mut likely = model.clone();
        likely.scoring = Scoring::Likelihood;
        let (raw, _, _) = stream_raw(&model, 3);
        let ch = model.channels.len();
        let frames = raw.len() / ch;
        let mut margins = Vec::new();
        for (m, rescoring) in [(&model, false), (&model, true), (&likely, false)] {
            let mut fast = Classifier::new(m);
            fast.set_rescoring(rescoring);
            let mut plain = Classifier::new(m);
            plain.set_rescoring(rescoring);
            plain.set_pruning(false);
            for len in [30, 50, 80] {
                for end in (len..frames).step_by(23) {
                    let w = &raw[(end - len) * ch..end * ch];
                    let (v, x) = fast.evidence(w, len).expect("a decision");
                    let (_, y) = plain.evidence(w, len).expect("a decision");
                    let d = fast.decide(w, len);
                    assert_eq!((v.cluster, v.rejected), (d.cluster, d.rejected));
                    let bits = |a: &[f32]| a.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&x), bits(&y), "len {len} end {end}");
                    margins.push(x[4]);
                }
            }
            assert!(
                fast.pruned() > 0,
                "nothing was pruned: the test cannot fail"
            );
        }
        // Margins that vary and are not all the cap: each label's nearest was needed.
        assert!(margins.iter().any(|&g| g < 4f32.ln() - 0.01), "{margins:?}");
    }

    /// Deciding builds one envelope table per distinct radius its prototypes need (they are
    /// bounded in the order of their radius, one table kept at a time), where the index
    /// order would build one per change of radius; the decision is that of no pruning.
    #[test]
    fn bounds_build_each_radius_once() {
        let (clips, labels) = synth_set(3, 11);
        let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})
            .expect("training");
        // Prototypes shortened by factors 1, 2, 3, 4 in turn (every f-th frame): the covering
        // radius grows with the candidate's length over the prototype's, so the radii the
        // index order meets change at almost every cluster.
        for (j, g) in model.clusters.iter_mut().enumerate() {
            let f = 1 + j % 4;
            let c = g.prototype.len() / g.frames;
            let n = g.frames / f;
            let shorten = |v: &[f32]| -> Vec<f32> {
                (0..n)
                    .flat_map(|t| v[t * f * c..(t * f + 1) * c].to_vec())
                    .collect()
            };
            g.prototype = shorten(&g.prototype);
            g.mean = shorten(&g.mean);
            g.variance = shorten(&g.variance);
            g.frames = n;
        }
        let mut c = Classifier::new(&model);
        c.set_rescoring(false);
        let mut plain = Classifier::new(&model);
        plain.set_rescoring(false);
        plain.set_pruning(false);
        let ch = model.channels.len();
        let band = model.warp.band;
        for clip in clips.iter().take(6) {
            let raw = c.raw_of(clip).expect("synthetic channels");
            let before = c.envelope.tables_built();
            let v = c.decide(&raw, clip.frames());
            let built = c.envelope.tables_built() - before;
            let radii: Vec<usize> = c
                .clusters
                .iter()
                .map(|k| c.envelope.row_radius(k.proto.frames(), band))
                .collect();
            let mut distinct = radii.clone();
            distinct.sort_unstable();
            distinct.dedup();
            let changes = 1 + radii.windows(2).filter(|w| w[0] != w[1]).count();
            assert!(changes > distinct.len(), "{radii:?}: the test cannot fail");
            assert_eq!(built as usize, distinct.len(), "{radii:?}");
            let w = plain.decide(&raw, raw.len() / ch);
            assert_eq!(
                (v.cluster, v.score.to_bits()),
                (w.cluster, w.score.to_bits())
            );
        }
    }

    /// Checks the bounded search against [`Classifier::decide`] on every window (at
    /// several floors and budgets, from raw frames and features); returns the windows
    /// accepted, rejected by the energy gate, by a motion gate, by the cost gate, and the
    /// most resumptions one search took.
    fn compare_bounded(
        model: &Model,
        windows: &[Vec<f32>],
        ch: usize,
    ) -> (usize, usize, usize, usize, usize) {
        let mut full = Classifier::new(model);
        let mut fast = Classifier::new(model);
        let (mut accepted, mut energy_rejected, mut motion_rejected) = (0, 0, 0);
        let mut gate_rejected = 0;
        let (mut feat, mut steps) = (Vec::new(), 0);
        for win in windows {
            let frames = win.len() / ch;
            let v = full.decide(win, frames);
            accepted += !v.rejected as usize;
            if v.rejected && v.cluster != NO_CLUSTER {
                energy_rejected += !full.energy_fits(&full.clusters[v.cluster]) as usize;
                motion_rejected += !full.motion_fits(&full.clusters[v.cluster]) as usize;
                let c = &full.clusters[v.cluster];
                gate_rejected += (full.motion_fits(c) && -v.score > c.gate) as usize;
            }
            for floor in [f32::NEG_INFINITY, v.score - 0.5, v.score, v.score + 0.5] {
                let want = v.accepted_above(floor);
                let got = fast.accepted_above(win, frames, floor);
                assert_eq!(
                    got.map(|(c, s)| (c, s.to_bits())),
                    want.map(|(c, s)| (c, s.to_bits())),
                    "{frames} frames, floor {floor}"
                );
                // The same search a budget at a time, from raw frames and from features.
                fast.map.apply_frames(win, frames, &mut feat);
                for budget in [1, 20_000, 300_000] {
                    let mut poll = if budget == 1 {
                        fast.begin_above(win, frames, floor)
                    } else {
                        fast.begin_above_features(&feat.clone(), frames, floor)
                    };
                    let mut calls = 0;
                    while poll.is_pending() {
                        poll = fast.resume(&mut { budget });
                        calls += 1;
                    }
                    steps = steps.max(calls);
                    assert_eq!(
                        poll.map(|r| r.map(|(c, s)| (c, s.to_bits()))),
                        Poll::Ready(want.map(|(c, s)| (c, s.to_bits()))),
                        "{frames} frames, floor {floor}, budget {budget}"
                    );
                }
            }
        }
        (
            accepted,
            energy_rejected,
            motion_rejected,
            gate_rejected,
            steps,
        )
    }
}
