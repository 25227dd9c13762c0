//! Measures that tell a generated take from a copy, from the mean and from noise.
//!
//! - [`deviation_stats`]: how far the take departs from its cluster's mean in its own
//!   standard deviations (a generator returning the mean scores 0, the Gaussians ≈ 1) and
//!   how smooth the departure is over time (white noise has a lag-1 autocorrelation ≈ 0,
//!   a take's deviations well above it).
//! - [`Novelty`]: each take's δ to its nearest member against the members' own
//!   nearest-neighbour δ: a copy of a member lies at 0, below every member's distance
//!   to its nearest fellow.
//! - [`Ranges`]: the training clips' range per feature curve, and how much of a take
//!   falls outside it.

use crate::model::Model;
use crate::train::normalised_cost;
use crate::warp::{Layout, Sequence, Warper};

/// A take's departure from the mean it was drawn around, see [`deviation_stats`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviationStats {
    /// Mean squared z-score `((x − μ)/σ)²` over every parameter.
    pub z2: f64,
    /// Lag-1 autocorrelation over time of the z-scores, pooled over curves.
    pub lag1: f64,
}

/// [`DeviationStats`] of `aligned` (`frames × curves` on cluster `cluster`'s time axis),
/// against the Gaussians takes are drawn from
/// ([`crate::model::GenericModel::draw_mean`], `draw_variance`).
pub fn deviation_stats(model: &Model, cluster: usize, aligned: &[f32]) -> DeviationStats {
    let g = &model.clusters[cluster];
    let c = model.curves();
    assert_eq!(
        aligned.len(),
        g.frames * c,
        "not on the cluster's time axis"
    );
    let z: Vec<f64> = aligned
        .iter()
        .zip(g.draw_mean().iter())
        .zip(g.draw_variance().iter())
        .map(|((&x, &m), &v)| (x as f64 - m as f64) / (v as f64).sqrt())
        .collect();
    let z2 = z.iter().map(|v| v * v).sum::<f64>() / z.len().max(1) as f64;
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for k in 0..c {
        let curve: Vec<f64> = (0..g.frames).map(|t| z[t * c + k]).collect();
        let mu = curve.iter().sum::<f64>() / curve.len() as f64;
        for t in 0..curve.len() {
            den += (curve[t] - mu).powi(2);
            if t > 0 {
                num += (curve[t] - mu) * (curve[t - 1] - mu);
            }
        }
    }
    DeviationStats {
        z2,
        lag1: if den > 0.0 { num / den } else { 0.0 },
    }
}

/// A warper with the model's warp configuration and joint weights, for [`discrepancy`].
pub fn warper(model: &Model) -> Warper {
    let layout = Layout::new(&model.feature_names, model.warp.mode, Some(&model.weights));
    Warper::new(model.warp, layout)
}

/// Training's δ between two feature sequences: the mean of both warping directions'
/// normalised costs.
pub fn discrepancy(w: &mut Warper, a: &Sequence, b: &Sequence) -> f32 {
    let (n, m) = (a.frames(), b.frames());
    0.5 * (normalised_cost(w.cost(a, b), n, m) + normalised_cost(w.cost(b, a), m, n))
}

/// Nearest-neighbour δ of generated takes and of the members they came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Novelty {
    /// Per take, δ to its nearest member.
    pub generated: Vec<f32>,
    /// Per member, δ to its nearest other member (empty with fewer than two members).
    pub members: Vec<f32>,
}

impl Novelty {
    /// Measures `generated` against `members` (feature sequences of one cluster).
    pub fn measure(w: &mut Warper, generated: &[Sequence], members: &[Sequence]) -> Novelty {
        let nearest = |w: &mut Warper, x: &Sequence, skip: Option<usize>| {
            members
                .iter()
                .enumerate()
                .filter(|&(i, _)| Some(i) != skip)
                .map(|(_, m)| discrepancy(w, x, m))
                .fold(f32::INFINITY, f32::min)
        };
        let generated = generated.iter().map(|g| nearest(w, g, None)).collect();
        let members = if members.len() < 2 {
            Vec::new()
        } else {
            (0..members.len())
                .map(|i| nearest(w, &members[i], Some(i)))
                .collect()
        };
        Novelty { generated, members }
    }

    /// The least member nearest-neighbour δ: the low end of the members' own spread.
    pub fn member_low(&self) -> Option<f32> {
        self.members.iter().copied().reduce(f32::min)
    }

    /// Takes whose nearest member is at least as far as the closest pair of members
    /// (no copy); all of them when the cluster has fewer than two members.
    pub fn novel(&self) -> usize {
        match self.member_low() {
            Some(low) => self.generated.iter().filter(|&&d| d >= low).count(),
            None => self.generated.len(),
        }
    }
}

/// Per feature curve, the least and largest value of a set of clips.
#[derive(Clone, Debug, PartialEq)]
pub struct Ranges {
    /// Per curve, `[min, max]`.
    pub bounds: Vec<[f32; 2]>,
}

/// How much of a take lies outside [`Ranges`].
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize)]
pub struct RangeStats {
    /// Values outside their curve's range.
    pub outside: usize,
    /// Values looked at.
    pub values: usize,
    /// The largest distance outside a range, in feature units (degree-like).
    pub worst: f32,
    /// The feature curve of `worst`.
    pub worst_curve: usize,
}

impl Ranges {
    /// The ranges of `clips` (time-major feature frames of `curves` curves each).
    pub fn of<'a>(curves: usize, clips: impl IntoIterator<Item = &'a [f32]>) -> Ranges {
        let mut bounds = vec![[f32::INFINITY, f32::NEG_INFINITY]; curves];
        for clip in clips {
            for f in clip.chunks_exact(curves) {
                for (b, &v) in bounds.iter_mut().zip(f) {
                    b[0] = b[0].min(v);
                    b[1] = b[1].max(v);
                }
            }
        }
        Ranges { bounds }
    }

    /// Adds the values of `clip` outside the ranges to `stats`.
    pub fn count(&self, clip: &[f32], stats: &mut RangeStats) {
        let c = self.bounds.len();
        for f in clip.chunks_exact(c) {
            for (k, (&[lo, hi], &v)) in self.bounds.iter().zip(f).enumerate() {
                stats.values += 1;
                let out = (lo - v).max(v - hi);
                if out > 0.0 {
                    stats.outside += 1;
                    if out > stats.worst {
                        stats.worst = out;
                        stats.worst_curve = k;
                    }
                }
            }
        }
    }
}
