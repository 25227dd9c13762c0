//! Whole-motion warping with banded DTW-family measures (§3 of the paper).
//!
//! [`Warper`] warps a motion B onto a motion A: it returns the warping cost and, on
//! request, the warping paths and B's warped sequence with A's length. How curves
//! share paths is the [`Mode`]:
//!
//! - [`Mode::Independent`]: the paper's §3.2, every curve warped on its own, the cost
//!   is `Σ w_curve · cost_curve`;
//! - [`Mode::PerJoint`]: the channels of one joint share one path;
//! - [`Mode::Dependent`]: one path for the whole motion, the element cost summed over
//!   curves (multi-dimensional DTW).
//!
//! The engine is pure and synchronous: no I/O, no threads, no allocation once a
//! [`Warper`] and its output buffers have warmed up.

// Public but hidden for the engine's tests, which live in the `motionwarp` package's
// `tests/it/engine/` so that `cargo test` compiles the engine once; not part of the API.
#[doc(hidden)]
pub mod band;
pub mod bounds;
#[doc(hidden)]
pub mod candidate;
#[doc(hidden)]
pub mod kernel;
#[doc(hidden)] // for the rest of the library, not API
pub use kernel::Rows;
#[doc(hidden)] // for the rest of the library, not API
pub use kernel::Scratch as KernelScratch;
pub mod naive;
#[doc(hidden)]
pub mod pairwise;
#[doc(hidden)]
pub mod resample;
#[doc(hidden)]
pub mod transpose;

pub use band::Band;
pub use kernel::isa_name;
pub use pairwise::{pairwise, pairwise_mirrored, pairwise_with_progress};

use crate::measure::MeasureKind;
use crate::motion::{derivatives_into, Motion};
use serde::{Deserialize, Serialize};

/// How curves share warping paths.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// One path per curve (the paper's §3.2).
    Independent,
    /// One path per joint, shared by its channels.
    PerJoint,
    /// One path for all curves.
    Dependent,
}

impl Mode {
    /// Every mode.
    pub const ALL: [Mode; 3] = [Mode::Independent, Mode::PerJoint, Mode::Dependent];

    /// The name used on the command line and in model files.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Independent => "independent",
            Mode::PerJoint => "per-joint",
            Mode::Dependent => "dependent",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Measure, band and mode of a warp.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WarpConfig {
    /// Element measure.
    pub measure: MeasureKind,
    /// Sakoe-Chiba radius `K` in frames (the paper asks for `K ≤ m/2`).
    pub band: usize,
    /// How curves share paths.
    pub mode: Mode,
}

impl Default for WarpConfig {
    fn default() -> Self {
        WarpConfig {
            measure: MeasureKind::VddtwSum,
            band: 12,
            mode: Mode::Dependent,
        }
    }
}

/// A series prepared for warping: time-major values and their eq. (3) derivatives.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sequence {
    /// Number of curves (the width of one frame).
    pub curves: usize,
    /// Time-major values, `frames × curves`.
    pub values: Vec<f32>,
    /// Time-major derivative estimates, same shape.
    pub derivs: Vec<f32>,
}

impl Sequence {
    /// Prepares a motion.
    pub fn from_motion(m: &Motion) -> Self {
        Self::from_values(&m.values, m.curves())
    }

    /// Prepares time-major values of `curves` curves.
    pub fn from_values(values: &[f32], curves: usize) -> Self {
        let mut s = Sequence::default();
        s.set_values(values, curves);
        s
    }

    /// Replaces the contents, reusing the buffers (no allocation once they are large enough).
    pub fn set_values(&mut self, values: &[f32], curves: usize) {
        assert!(
            curves > 0 && values.len().is_multiple_of(curves),
            "values are not whole frames"
        );
        self.curves = curves;
        self.values.clear();
        self.values.extend_from_slice(values);
        derivatives_into(&self.values, curves, &mut self.derivs);
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.values.len().checked_div(self.curves).unwrap_or(0)
    }
}

/// A buffer for another owner of the same scratch: `v`'s length and capacity, zeroed.
/// Zeroed memory from the allocator is not touched until written, so a copy of a warmed-up
/// buffer costs neither the time to fill it nor resident memory it does not use, and it
/// never needs to grow where `v` did not. Only for buffers whose cells are written before
/// they are read (scratch), never for ones whose contents mean something.
#[doc(hidden)] // for the rest of the library, not API
pub fn sized_like<T: Clone + Default>(v: &Vec<T>) -> Vec<T> {
    let mut x = vec![T::default(); v.capacity()];
    x.truncate(v.len());
    x
}

impl Sequence {
    /// An empty sequence with room for what `self` holds (see [`sized_like`]).
    #[doc(hidden)] // for the rest of the library, not API
    pub fn sized_like(&self) -> Sequence {
        Sequence {
            curves: self.curves,
            values: sized_like(&self.values),
            derivs: sized_like(&self.derivs),
        }
    }
}

impl Warp {
    /// An empty result with room for what `self` holds (see [`sized_like`]).
    #[doc(hidden)] // for the rest of the library, not API
    pub fn sized_like(&self) -> Warp {
        Warp {
            cost: 0.0,
            group_costs: sized_like(&self.group_costs),
            paths: self.paths.iter().map(sized_like).collect(),
            warped: sized_like(&self.warped),
            frames: 0,
        }
    }
}

/// Which curves share a path and how much each curve weighs.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Weight per curve (the joint weight `w_l` repeated over the joint's channels).
    pub weights: Vec<f32>,
    /// Curve ranges `[start, end)` of each group; each group has one warping path.
    pub ranges: Vec<(u32, u32)>,
    identity: bool,
}

impl Layout {
    /// Groups the curves `names` for `mode`; `weights` has one entry per curve (`None`: all 1).
    ///
    /// For [`Mode::PerJoint`] a group is a run of consecutive curves of the same joint
    /// (the part of the name before the last `.`); loaders keep a joint's channels together.
    pub fn new(names: &[String], mode: Mode, weights: Option<&[f32]>) -> Self {
        let c = names.len();
        let weights = match weights {
            Some(w) => {
                assert_eq!(w.len(), c, "one weight per curve");
                w.to_vec()
            }
            None => vec![1.0; c],
        };
        let ranges: Vec<(u32, u32)> = match mode {
            Mode::Independent => (0..c as u32).map(|k| (k, k + 1)).collect(),
            Mode::Dependent => vec![(0, c as u32)],
            Mode::PerJoint => {
                let mut r = Vec::new();
                let mut start = 0;
                for k in 1..=c {
                    if k == c || Motion::joint_of(&names[k]) != Motion::joint_of(&names[start]) {
                        r.push((start as u32, k as u32));
                        start = k;
                    }
                }
                r
            }
        };
        let identity = ranges.len() == c;
        Layout {
            weights,
            ranges,
            identity,
        }
    }

    /// Number of curves.
    pub fn curves(&self) -> usize {
        self.weights.len()
    }

    /// Number of groups (warping paths).
    pub fn groups(&self) -> usize {
        self.ranges.len()
    }

    /// Whether every group is a single curve (independent warping).
    #[doc(hidden)] // for the rest of the library, not API
    pub fn identity_groups(&self) -> bool {
        self.identity
    }
}

/// The full result of warping B onto A. Reuse one across calls of [`Warper::warp_into`].
#[derive(Clone, Debug, Default)]
pub struct Warp {
    /// Total cost, `Σ` over groups.
    pub cost: f32,
    /// Cost of each group's path (weighted).
    pub group_costs: Vec<f32>,
    /// Each group's warping path, (A index, B index) pairs from (0,0) to (n−1, m−1).
    pub paths: Vec<Vec<(u32, u32)>>,
    /// B warped onto A's length, time-major `frames × curves`.
    pub warped: Vec<f32>,
    /// Frames of `warped` (A's length).
    pub frames: usize,
}

/// A reusable warping engine for one [`WarpConfig`] and [`Layout`].
///
/// ```
/// use motionwarp_engine::motion::Motion;
/// use motionwarp_engine::warp::{Layout, Mode, Sequence, WarpConfig, Warper};
/// use motionwarp_engine::measure::MeasureKind;
/// let names = vec!["Hips.Xrotation".to_string()];
/// let a = Motion::from_curves(names.clone(), 1.0 / 30.0, "a".into(), &[vec![0., 1., 2., 1., 0.]]);
/// let b = Motion::from_curves(names.clone(), 1.0 / 30.0, "b".into(), &[vec![0., 0., 1., 2., 1., 0.]]);
/// let cfg = WarpConfig { measure: MeasureKind::Dtw, band: 3, mode: Mode::Independent };
/// let mut w = Warper::new(cfg, Layout::new(&names, cfg.mode, None));
/// let (sa, sb) = (Sequence::from_motion(&a), Sequence::from_motion(&b));
/// assert_eq!(w.cost(&sa, &sb), 0.0);
/// assert_eq!(w.warp(&sa, &sb).frames, 5);
/// ```
#[derive(Debug)]
pub struct Warper {
    config: WarpConfig,
    layout: Layout,
    scratch: kernel::Scratch,
    runs: resample::Runs,
}

impl Warper {
    /// A warper for `config`; `layout` must have been built for `config.mode`.
    pub fn new(config: WarpConfig, layout: Layout) -> Self {
        Warper {
            config,
            layout,
            scratch: kernel::Scratch::default(),
            runs: resample::Runs::default(),
        }
    }

    /// A warper for motions with curve `names`, unit weights.
    pub fn for_names(config: WarpConfig, names: &[String]) -> Self {
        Self::new(config, Layout::new(names, config.mode, None))
    }

    /// A warper of the same configuration and layout whose buffers are already as large as
    /// this one's: warmed up on the longest inputs, it makes one for another performer that
    /// does not allocate on them either, without running anything.
    pub fn sized_like(&self) -> Warper {
        Warper {
            config: self.config,
            layout: self.layout.clone(),
            scratch: self.scratch.sized_like(),
            runs: self.runs.sized_like(),
        }
    }

    /// Exchanges the dynamic program's buffers with `scratch` (a thread's, lent for one
    /// classification: `motionwarp`'s `scratch` module). Every run lays them out again for its inputs
    /// (what it reuses, the band and a transposed B, it checks first), so any warper's
    /// buffers serve; only a run in rows ([`Warper::cost_below_rest_rows`]) must not be
    /// split by a swap.
    #[doc(hidden)] // for the rest of the library, not API
    pub fn swap_scratch(&mut self, scratch: &mut KernelScratch) {
        std::mem::swap(&mut self.scratch, scratch);
    }

    /// Dynamic-program buffers as large as this warper's, holding nothing (zeroed,
    /// untouched): the size a thread's lent buffers must reach.
    #[doc(hidden)] // for the rest of the library, not API
    pub fn scratch_sized_like(&self) -> KernelScratch {
        self.scratch.sized_like()
    }

    /// The configuration.
    pub fn config(&self) -> &WarpConfig {
        &self.config
    }

    /// The curve layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    fn check(&self, a: &Sequence, b: &Sequence) {
        assert_eq!(
            a.curves,
            self.layout.curves(),
            "A has the wrong number of curves"
        );
        assert_eq!(
            b.curves,
            self.layout.curves(),
            "B has the wrong number of curves"
        );
    }

    /// Cost of warping B onto A; O(band) memory.
    pub fn cost(&mut self, a: &Sequence, b: &Sequence) -> f32 {
        self.cost_below(a, b, f32::INFINITY)
            .unwrap_or(f32::INFINITY)
    }

    /// Cost of warping B onto A, or `None` once it is certain to exceed `limit`
    /// (early abandoning). A result `Some(c)` is exact.
    pub fn cost_below(&mut self, a: &Sequence, b: &Sequence, limit: f32) -> Option<f32> {
        self.check(a, b);
        let (layout, scratch, band) = (&self.layout, &mut self.scratch, self.config.band);
        let c = crate::with_measure!(self.config.measure, M => kernel::run::<M>(a, b, layout, band, scratch, false, limit, &[]));
        c.filter(|&c| c <= limit)
    }

    /// Like [`Warper::cost_below`], abandoning earlier with `rest[i]`, a lower bound of
    /// what rows `i+1..n` of A add to any path's cost (from
    /// [`bounds::lb_keogh_rows`], which fills one). A result `Some(c)` is exact, and the
    /// result is the same as `cost_below`'s whenever `rest` is a valid bound; a `rest`
    /// of the wrong length is ignored.
    pub fn cost_below_rest(
        &mut self,
        a: &Sequence,
        b: &Sequence,
        limit: f32,
        rest: &[f32],
    ) -> Option<f32> {
        self.check(a, b);
        let (layout, scratch, band) = (&self.layout, &mut self.scratch, self.config.band);
        let c = crate::with_measure!(self.config.measure, M => kernel::run::<M>(a, b, layout, band, scratch, false, limit, rest));
        c.filter(|&c| c <= limit)
    }

    /// [`Warper::cost_below_rest`] a few rows of A at a time, for a caller with a time
    /// budget: call it with `rows` `0..r1`, then `r1..r2`, … with the same inputs and no other
    /// use of this warper in between, until it is [`kernel::Rows::Done`] (whose result is
    /// `cost_below_rest`'s, bit for bit).
    #[doc(hidden)] // for the rest of the library, not API
    pub fn cost_below_rest_rows(
        &mut self,
        a: &Sequence,
        b: &Sequence,
        limit: f32,
        rest: &[f32],
        rows: std::ops::Range<usize>,
    ) -> kernel::Rows {
        if rows.start == 0 {
            self.check(a, b);
        }
        let (layout, scratch, band) = (&self.layout, &mut self.scratch, self.config.band);
        match crate::with_measure!(self.config.measure, M => kernel::run_rows::<M>(a, b, layout, band, scratch, false, limit, rest, rows.clone()))
        {
            kernel::Rows::Done(c) => kernel::Rows::Done(c.filter(|&c| c <= limit)),
            paused => paused,
        }
    }

    /// Warps B onto A: cost, paths and B's warped sequence with A's length, into `out`.
    pub fn warp_into(&mut self, a: &Sequence, b: &Sequence, out: &mut Warp) {
        self.check(a, b);
        let (layout, scratch, band) = (&self.layout, &mut self.scratch, self.config.band);
        let cost = crate::with_measure!(self.config.measure, M => kernel::run::<M>(a, b, layout, band, scratch, true, f32::INFINITY, &[]));
        let (n, m, g, c) = (a.frames(), b.frames(), layout.groups(), a.curves);
        out.cost = cost.unwrap_or(f32::INFINITY);
        out.frames = n;
        kernel::group_costs(scratch, n, m, g, &mut out.group_costs);
        out.paths.resize_with(g, Vec::new);
        out.warped.clear();
        out.warped.resize(n * c, 0.0);
        if n == 0 || m == 0 {
            out.paths.iter_mut().for_each(Vec::clear);
            return;
        }
        for (k, path) in out.paths.iter_mut().enumerate() {
            kernel::backtrack(scratch, g, k, path);
            resample::resample_group(
                path,
                &b.values,
                c,
                n,
                m,
                layout.ranges[k],
                &mut self.runs,
                &mut out.warped,
            );
        }
    }

    /// Like [`Warper::warp_into`], allocating the result.
    pub fn warp(&mut self, a: &Sequence, b: &Sequence) -> Warp {
        let mut w = Warp::default();
        self.warp_into(a, b, &mut w);
        w
    }
}

/// Warps motion `b` onto motion `a` (same curve names) with unit weights: the cost
/// and `b`'s warped motion with `a`'s length. A convenience over [`Warper`].
pub fn warp_motion(a: &Motion, b: &Motion, config: WarpConfig) -> (f32, Motion) {
    assert_eq!(a.names, b.names, "motions must have the same curves");
    let mut w = Warper::for_names(config, &a.names);
    let r = w.warp(&Sequence::from_motion(a), &Sequence::from_motion(b));
    let m = Motion::new(
        a.names.clone(),
        a.frame_time,
        format!("{} warped onto {}", b.source, a.source),
        r.warped,
    );
    (r.cost, m)
}
