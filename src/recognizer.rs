//! Gesture spotting on a live stream, one frame at a time: the embeddable recogniser.
//!
//! A [`Recognizer`] serves one performer. It keeps the recent frames in a [`FrameRing`]; every
//! `hop` frames it classifies candidate windows ending at the newest frame, with lengths
//! spanning the prototypes' lengths (`0.7×`–`1.3×` each by default), and keeps the best accepted
//! candidate as *pending*. Windows ending later that overlap it and score better replace it
//! (non-maximum suppression over overlapping candidates); once the pending score has not
//! improved for `settle` frames — the gesture is over — it is emitted, and candidates that
//! overlap an emitted span are not even classified (the refractory period), so each occurrence
//! is emitted once. Windows the classifier rejects (rest, unknown motion) emit nothing.
//!
//! Spotting latency is therefore about `settle + hop` frames after a gesture's last frame,
//! bounded by `max_delay`.
//!
//! It keeps the frames as its classifier maps them ([`WindowClassifier::map_frame`]: for the
//! model's classifier, features, mapped once per frame rather than once per window).
//!
//! After construction nothing allocates (the labels are shared [`Arc<str>`]s; the classifier
//! keeps its own scratch), and the work per frame is bounded: by default ⌈windows / hop⌉
//! whole classifications (a round spread over the pushes of one hop); with
//! [`RecognizerConfig::budget`], about that many cells of work, the searches going on at the
//! next push (rounds the budget cannot reach are dropped, see
//! [`Recognizer::dropped_rounds`]). [`Recognizer::another`] makes one for another performer
//! that shares the model's read-only data.

use crate::classify::{Cells, Classifier};
use crate::features::FeatureMap;
use crate::model::Model;
use crate::stream::FrameRing;
use std::sync::Arc;
use std::task::Poll;
use std::time::Instant;

/// What the recogniser needs from a window classifier: the real one is
/// [`crate::classify::Classifier`]; tests and games may plug in their own.
pub trait WindowClassifier {
    /// Raw channels per frame the classifier takes.
    fn channels(&self) -> usize;
    /// Number of clusters (prototypes).
    fn clusters(&self) -> usize;
    /// The class label of a cluster.
    fn label(&self, cluster: usize) -> &str;
    /// Length in frames of a cluster's prototype.
    fn prototype_frames(&self, cluster: usize) -> usize;
    /// Classifies a time-major window of `frames` frames: the winning cluster and its log
    /// score, or `None` when it is rejected. Must not allocate once warmed up on the longest
    /// window the recogniser hands it ([`Recognizer::lengths`]).
    fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)>;
    /// [`WindowClassifier::classify_window`] when its answer scores above `floor`, else
    /// `None`: the recogniser keeps only the best window of a round, so a classifier
    /// that can bound scores may skip work for windows that cannot beat it. Must return
    /// exactly what the default does.
    fn classify_window_above(
        &mut self,
        raw: &[f32],
        frames: usize,
        floor: f32,
    ) -> Option<(usize, f32)> {
        self.classify_window(raw, frames)
            .filter(|&(_, s)| s > floor)
    }
    /// Values per frame of what the recogniser keeps and hands to
    /// [`WindowClassifier::begin_window`]: the raw frame by default.
    fn frame_width(&self) -> usize {
        self.channels()
    }
    /// Maps one raw frame into the `frame_width()` values the recogniser keeps of it (a
    /// classifier whose features depend on each frame alone maps every frame once here,
    /// not once per window holding it). The identity by default.
    fn map_frame(&mut self, raw: &[f32], out: &mut [f32]) {
        out.copy_from_slice(raw);
    }
    /// Starts [`WindowClassifier::classify_window_above`] on a window of kept frames
    /// (see [`WindowClassifier::map_frame`]); `Pending` when it goes on in
    /// [`WindowClassifier::resume_window`]. By default the whole classification runs here.
    fn begin_window(
        &mut self,
        window: &[f32],
        frames: usize,
        floor: f32,
    ) -> Poll<Option<(usize, f32)>> {
        Poll::Ready(self.classify_window_above(window, frames, floor))
    }
    /// Goes on with the window begun last for about `budget` cells of work (see
    /// [`Cells`]), taking what it used from `budget`; `Ready` with
    /// `classify_window_above`'s answer once done.
    fn resume_window(&mut self, budget: &mut Cells) -> Poll<Option<(usize, f32)>> {
        let _ = budget;
        Poll::Ready(None)
    }
}

/// The model's [`Classifier`] as a [`WindowClassifier`]: the allocation-free
/// [`Classifier::decide`] path, plus the prototype lengths the candidate windows follow.
pub struct ModelClassifier {
    classifier: Classifier,
    frames: Vec<usize>,
    windows: u64,
    /// What the recogniser keeps of each frame.
    keep: Keep,
    mapped: Vec<f32>,
    /// A window of kept features with its positions made relative to its first frame.
    window: Vec<f32>,
}

/// What a [`ModelClassifier`] has the recogniser keep of each frame.
enum Keep {
    /// The raw channels: every window is mapped whole.
    Raw,
    /// Features, mapped once per frame by the model's map ([`FeatureMap::is_frame_local`]).
    Features,
    /// Features mapped once per frame by the model's map with absolute positions; a
    /// window's position columns (`columns`) are then made relative to its first frame,
    /// which is what the model's map with `relative_positions` gives the whole window.
    RelativeAt {
        map: FeatureMap,
        columns: Vec<usize>,
    },
}

impl ModelClassifier {
    /// Wraps a classifier for `model`, or says what is wrong with the model. Frames are
    /// mapped to features once each when the model's features allow it: always, except
    /// with `center` or a first-frame heading (relative positions are made relative per
    /// window, from per-frame features).
    pub fn new(model: &Model) -> Result<Self, String> {
        let mut c = ModelClassifier::whole_windows(model)?;
        let map = c.classifier.feature_map();
        if map.is_frame_local() {
            c.keep = Keep::Features;
        } else if map.config().relative_positions {
            let mut fc = map.config().clone();
            fc.relative_positions = false;
            let absolute = FeatureMap::new(&fc, &model.channels).map_err(|e| e.to_string())?;
            if absolute.is_frame_local() && absolute.names() == map.names() {
                let columns = absolute
                    .names()
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| n.ends_with("position"))
                    .map(|(k, _)| k)
                    .collect();
                c.keep = Keep::RelativeAt {
                    map: absolute,
                    columns,
                };
            }
        }
        Ok(c)
    }

    /// Wraps a classifier for `model` that maps every window whole from raw frames, whatever
    /// its features: the reference the per-frame mapping of [`ModelClassifier::new`] is
    /// checked against (same events, same score bits), and the baseline of its cost.
    pub fn whole_windows(model: &Model) -> Result<Self, String> {
        let classifier = Classifier::try_new(model)?;
        Ok(ModelClassifier {
            classifier,
            frames: model.clusters.iter().map(|g| g.frames).collect(),
            windows: 0,
            keep: Keep::Raw,
            mapped: Vec::with_capacity(model.curves()),
            window: Vec::new(),
        })
    }

    /// Another one for another performer, sharing this one's read-only model data (see
    /// [`Classifier::share`]).
    pub fn share(&self) -> Self {
        ModelClassifier {
            classifier: self.classifier.share(),
            frames: self.frames.clone(),
            windows: 0,
            keep: match &self.keep {
                Keep::Raw => Keep::Raw,
                Keep::Features => Keep::Features,
                Keep::RelativeAt { map, columns } => Keep::RelativeAt {
                    map: map.clone(),
                    columns: columns.clone(),
                },
            },
            mapped: Vec::with_capacity(self.mapped.capacity()),
            window: Vec::with_capacity(self.window.capacity()),
        }
    }

    /// The wrapped classifier.
    pub fn classifier(&mut self) -> &mut Classifier {
        &mut self.classifier
    }

    /// The wrapped classifier, read-only (e.g. for [`Classifier::pruned`]).
    pub fn inner(&self) -> &Classifier {
        &self.classifier
    }

    /// Windows classified so far (the recogniser's warm-up included).
    pub fn windows(&self) -> u64 {
        self.windows
    }

    /// Whether the recogniser keeps features mapped once per frame (else raw frames, each
    /// window mapped whole).
    pub fn maps_frames(&self) -> bool {
        !matches!(self.keep, Keep::Raw)
    }

    /// The features the classifier compares for a window of `frames` kept frames (see
    /// [`WindowClassifier::map_frame`]): the window itself, or with relative positions a
    /// copy whose position columns are relative to its first frame. Equal, bit for bit, to
    /// the model's map of the raw window (f32 subtraction rounds the exact difference once,
    /// as the map's f64 difference rounded to f32 does). Allocates nothing once a window
    /// of this length was made (the recogniser's warm-up makes the longest).
    pub fn window_features<'a>(&'a mut self, kept: &'a [f32], frames: usize) -> &'a [f32] {
        let Keep::RelativeAt { columns, .. } = &self.keep else {
            return kept;
        };
        let c = self.classifier.curves();
        self.window.clear();
        self.window.extend_from_slice(&kept[..frames * c]);
        for (t, row) in self.window.chunks_exact_mut(c).enumerate().take(frames) {
            for &k in columns {
                row[k] = kept[t * c + k] - kept[k];
            }
        }
        &self.window
    }
}

impl WindowClassifier for ModelClassifier {
    fn channels(&self) -> usize {
        self.classifier.channels().len()
    }
    fn clusters(&self) -> usize {
        self.frames.len()
    }
    fn label(&self, cluster: usize) -> &str {
        &self.classifier.labels()[cluster]
    }
    fn prototype_frames(&self, cluster: usize) -> usize {
        self.frames[cluster]
    }
    fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)> {
        self.windows += 1;
        let v = self.classifier.decide(raw, frames);
        (!v.rejected).then_some((v.cluster, v.score))
    }
    fn classify_window_above(
        &mut self,
        raw: &[f32],
        frames: usize,
        floor: f32,
    ) -> Option<(usize, f32)> {
        self.windows += 1;
        self.classifier.accepted_above(raw, frames, floor)
    }
    fn frame_width(&self) -> usize {
        match self.keep {
            Keep::Raw => self.channels(),
            _ => self.classifier.curves(),
        }
    }
    fn map_frame(&mut self, raw: &[f32], out: &mut [f32]) {
        let map = match &self.keep {
            Keep::Raw => return out.copy_from_slice(raw),
            Keep::Features => self.classifier.feature_map(),
            Keep::RelativeAt { map, .. } => map,
        };
        map.apply_frames(raw, 1, &mut self.mapped);
        out.copy_from_slice(&self.mapped);
    }
    fn begin_window(
        &mut self,
        window: &[f32],
        frames: usize,
        floor: f32,
    ) -> Poll<Option<(usize, f32)>> {
        self.windows += 1;
        match self.keep {
            Keep::Raw => self.classifier.begin_above(window, frames, floor),
            Keep::Features => self.classifier.begin_above_features(window, frames, floor),
            Keep::RelativeAt { .. } => {
                // The relative copy lives in `self.window`; taken out for the call so the
                // classifier can be borrowed beside it (no allocation: a move).
                self.window_features(window, frames);
                let w = std::mem::take(&mut self.window);
                let r = self.classifier.begin_above_features(&w, frames, floor);
                self.window = w;
                r
            }
        }
    }
    fn resume_window(&mut self, budget: &mut Cells) -> Poll<Option<(usize, f32)>> {
        self.classifier.resume(budget)
    }
}

impl Recognizer<ModelClassifier> {
    /// A recogniser for one performer on `model` (frames in `model.channels` order, at the
    /// model's frame time), or what is wrong with the model.
    pub fn new(model: &Model, config: &RecognizerConfig) -> Result<Self, String> {
        let mut r =
            Recognizer::with_classifier(ModelClassifier::new(model)?, model.frame_time, config);
        // What the warm-up computed of the band geometry serves every `another` too.
        r.classifier.classifier.share_geometries();
        Ok(r)
    }

    /// A fresh recogniser for another performer with this one's model and configuration,
    /// sharing the model's read-only data and band geometries ([`Classifier::share`]): what
    /// a process serving many performers (the daemon, a game with several players) makes
    /// each one with. Its buffers start as large as this one's warm-up made them, so it
    /// runs no warm-up of its own and allocates nothing on the push path either: joining
    /// costs allocations, not classifications.
    pub fn another(&self) -> Self {
        Recognizer::build(self.classifier.share(), self.frame_time, &self.config)
    }
}

/// Tuning of a [`Recognizer`]. Frame counts left `None` are derived from the frame time, so one
/// configuration suits streams of 30 to 120 fps.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RecognizerConfig {
    /// Frames between classification rounds (default: 0.1 s worth, at least 1).
    pub hop: Option<usize>,
    /// Candidate window lengths, as multiples of each prototype length.
    pub scales: Vec<f32>,
    /// Frames without improvement after which the pending candidate is emitted (default 0.2 s).
    pub settle: Option<usize>,
    /// Longest wait, in frames, between first finding a candidate and emitting it (default 0.6 s).
    pub max_delay: Option<usize>,
    /// Two spans overlapping by more than this fraction of the shorter one are the same
    /// occurrence.
    pub overlap: f32,
    /// Candidate lengths closer than this relative step are merged (0.06: lengths at least 6 %
    /// apart), which bounds the windows per round whatever the number of prototypes.
    pub length_step: f32,
    /// Spread each round's windows over the pushes of one hop (a round ending at frame `r`
    /// completes by frame `r + hop − 1`), so the cost of a push is bounded by
    /// `⌈windows / hop⌉` classifications instead of a whole round every `hop` pushes. Costs up
    /// to `hop − 1` frames of latency; what a game's frame budget wants.
    pub spread: bool,
    /// Gaps in the frame index up to this many frames (UDP loss) are bridged by linear
    /// interpolation; longer gaps restart the stream (default 0.25 s).
    pub max_gap: Option<usize>,
    /// At most about this much classification work per push, in [`Cells`] (one element
    /// cost of one curve; a 1 s window at 120 fps against one prototype is ≈ 120 × 25 × 68
    /// ≈ 200 000 cells of dynamic program in the default model, ≈ 0.33 ns each on one AVX2
    /// core; bounds, envelope tables and window set-up are counted in the same units, as
    /// measured), instead of whole windows:
    /// a search that does not fit goes on at the next push, so a push never costs much
    /// more than the budget (one step: a bound, or a few rows of one dynamic program).
    /// Answers are the same as without a budget, found later; only when the work of the
    /// rounds outgrows the budget are rounds dropped (a round waits for the one before
    /// to finish; a newer round replaces a waiting one; see
    /// [`Recognizer::dropped_rounds`]). `None` (the default): `spread` decides.
    pub budget: Option<Cells>,
}

impl Default for RecognizerConfig {
    fn default() -> Self {
        RecognizerConfig {
            hop: None,
            scales: vec![0.7, 0.85, 1.0, 1.15, 1.3],
            settle: None,
            max_delay: None,
            overlap: 0.3,
            length_step: 0.06,
            spread: true,
            max_gap: None,
            budget: None,
        }
    }
}

/// One spotted gesture.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// The class label.
    pub label: Arc<str>,
    /// The winning cluster (prototype) of the model.
    pub cluster: usize,
    /// Frame index of the gesture's first frame.
    pub start_frame: i64,
    /// Frame index of its last frame.
    pub end_frame: i64,
    /// The classifier's log score of the best window.
    pub score: f32,
    /// Frame index of the newest frame when the event was emitted.
    pub emitted_frame: i64,
    /// Microseconds spent classifying the round that found the winning window.
    pub compute_us: u32,
}

#[derive(Clone, Copy, Debug)]
struct Candidate {
    cluster: usize,
    score: f32,
    start: i64,
    end: i64,
    found_at: i64,
    first_found_at: i64,
    compute_us: u32,
}

/// The resolved frame counts of a [`RecognizerConfig`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Timing {
    /// Frames between rounds.
    pub hop: usize,
    /// Frames without improvement before emitting.
    pub settle: usize,
    /// Most frames between finding and emitting.
    pub max_delay: usize,
    /// Longest bridged gap.
    pub max_gap: usize,
}

impl RecognizerConfig {
    /// The frame counts for a stream of `frame_time` seconds per frame.
    pub fn timing(&self, frame_time: f32) -> Timing {
        let fps = if frame_time > 0.0 && frame_time.is_finite() {
            1.0 / frame_time
        } else {
            30.0
        };
        let frames = |s: f32| ((s * fps).round() as usize).max(1);
        Timing {
            hop: self.hop.unwrap_or_else(|| frames(0.1)).max(1),
            settle: self.settle.unwrap_or_else(|| frames(0.2)),
            max_delay: self.max_delay.unwrap_or_else(|| frames(0.6)),
            max_gap: self.max_gap.unwrap_or_else(|| frames(0.25)),
        }
    }
}

/// Per-performer gesture spotter. See the [module docs](self).
pub struct Recognizer<C: WindowClassifier> {
    classifier: C,
    labels: Vec<Arc<str>>,
    lengths: Vec<usize>,
    timing: Timing,
    overlap: f32,
    ring: FrameRing,
    /// Last frame pushed (for gap bridging), and the gap scratch frame.
    prev: Vec<f32>,
    interp: Vec<f32>,
    newest: Option<i64>,
    since_hop: usize,
    pending: Option<Candidate>,
    /// Span of the last emitted event, for the refractory check.
    emitted: Option<(i64, i64)>,
    last_round_us: u32,
    last_round_windows: u32,
    rounds: u64,
    /// The round in progress, spread over the pushes of one hop.
    job: Option<Job>,
    /// Windows classified per push while a round is in progress.
    per_push: usize,
    /// Frame the last completed round ended at.
    last_round_end: Option<i64>,
    /// Smallest and largest of the configured scales.
    scale_range: (f32, f32),
    /// Raw channels per frame (the ring keeps `frame_width()` mapped values).
    channels: usize,
    /// The newest frame mapped for the ring.
    mapped: Vec<f32>,
    /// Cells of work per push, when budgeted.
    budget: Option<Cells>,
    /// End frame of the round waiting for the running one (budgeted only).
    queued: Option<i64>,
    dropped_rounds: u64,
    /// What it was built with, for [`Recognizer::another`].
    frame_time: f32,
    config: RecognizerConfig,
}

/// A classification round in progress: candidate windows ending at `end`, lengths from
/// `next` on still to do.
#[derive(Clone, Copy, Debug)]
struct Job {
    end: i64,
    next: usize,
    best: Option<Candidate>,
    us: u32,
    windows: u32,
    /// Length and first frame of the window whose classification is in progress.
    current: Option<(usize, i64)>,
}

impl Job {
    fn new(end: i64) -> Self {
        Job {
            end,
            next: 0,
            best: None,
            us: 0,
            windows: 0,
            current: None,
        }
    }
}

impl<C: WindowClassifier> Recognizer<C> {
    /// A recogniser over `classifier` for a stream of `frame_time` seconds per frame.
    ///
    /// # Panics
    /// When the classifier has no clusters or no channels.
    pub fn with_classifier(classifier: C, frame_time: f32, config: &RecognizerConfig) -> Self {
        let mut r = Recognizer::build(classifier, frame_time, config);
        r.warm_up();
        r
    }

    /// [`Recognizer::with_classifier`] without the warm-up, for a classifier whose buffers
    /// are already sized.
    fn build(classifier: C, frame_time: f32, config: &RecognizerConfig) -> Self {
        let k = classifier.clusters();
        let ch = classifier.channels();
        let width = classifier.frame_width();
        assert!(
            k > 0 && ch > 0,
            "a recogniser needs a model with clusters and channels"
        );
        let labels = (0..k).map(|c| Arc::from(classifier.label(c))).collect();
        let mut lengths: Vec<usize> = (0..k)
            .flat_map(|c| {
                let p = classifier.prototype_frames(c) as f32;
                config
                    .scales
                    .iter()
                    .map(move |s| ((p * s).round() as usize).max(2))
            })
            .collect();
        lengths.sort_unstable();
        // Lengths closer than `length_step` carry the same information for a DTW that warps
        // anyway, and each costs a full classification per round: keep one of each cluster.
        let step = 1.0 + config.length_step.max(0.0);
        let mut kept: Vec<usize> = Vec::with_capacity(lengths.len());
        for l in lengths {
            if kept
                .last()
                .is_none_or(|&k| l as f32 >= k as f32 * step && l > k)
            {
                kept.push(l);
            }
        }
        let lengths = kept;
        let timing = config.timing(frame_time);
        let longest = *lengths.last().expect("at least one cluster");
        let per_push = if config.spread && config.budget.is_none() {
            lengths.len().div_ceil(timing.hop)
        } else {
            usize::MAX
        };
        Recognizer {
            classifier,
            labels,
            lengths,
            timing,
            overlap: config.overlap.clamp(0.0, 1.0),
            // A spread round reads windows ending up to a hop back; a budgeted round may
            // wait a hop for the one before it, then run for another.
            ring: FrameRing::new(
                width,
                longest + if config.budget.is_some() { 3 } else { 1 } * timing.hop,
            ),
            prev: vec![0.0; ch],
            interp: vec![0.0; ch],
            newest: None,
            since_hop: 0,
            pending: None,
            emitted: None,
            last_round_us: 0,
            last_round_windows: 0,
            rounds: 0,
            job: None,
            per_push,
            last_round_end: None,
            scale_range: config
                .scales
                .iter()
                .fold((f32::INFINITY, 0.0f32), |(lo, hi), &x| {
                    (lo.min(x), hi.max(x))
                }),
            channels: ch,
            mapped: vec![0.0; width],
            budget: config.budget.map(|b| b.max(1)),
            queued: None,
            dropped_rounds: 0,
            frame_time,
            config: config.clone(),
        }
    }

    /// Classifies one window of every length once, so classifier scratch buffers reach their
    /// final size here rather than on the real-time path.
    fn warm_up(&mut self) {
        let mut kept = vec![0.0; self.ring.channels()];
        self.classifier
            .map_frame(&vec![0.0; self.channels], &mut kept);
        for _ in 0..self.ring.capacity() {
            self.ring.push(&kept, 0);
        }
        // Rest is rejected before most of the work: the full classification of raw windows
        // sizes every buffer, the bounded path then reuses them.
        let raw = vec![0.0; self.channels * self.lengths.last().copied().unwrap_or(0)];
        for i in 0..self.lengths.len() {
            let n = self.lengths[i];
            let _ = self
                .classifier
                .classify_window(&raw[..n * self.channels], n);
            if self
                .classifier
                .begin_window(self.ring.last(n), n, f32::NEG_INFINITY)
                .is_pending()
            {
                let _ = self.classifier.resume_window(&mut { Cells::MAX });
            }
        }
        self.ring.clear();
    }

    /// Rounds dropped unfinished because the per-push budget could not keep up
    /// ([`RecognizerConfig::budget`]); 0 without a budget.
    pub fn dropped_rounds(&self) -> u64 {
        self.dropped_rounds
    }

    /// The candidate window lengths, ascending.
    pub fn lengths(&self) -> &[usize] {
        &self.lengths
    }

    /// The resolved frame counts.
    pub fn timing(&self) -> Timing {
        self.timing
    }

    /// The classifier.
    pub fn classifier(&self) -> &C {
        &self.classifier
    }

    /// Microseconds the last classification round took (0 before the first).
    pub fn last_round_us(&self) -> u32 {
        self.last_round_us
    }

    /// Windows the last round classified (candidates skipped as overlapping an emitted event
    /// are not counted).
    pub fn last_round_windows(&self) -> u32 {
        self.last_round_windows
    }

    /// Classification rounds run so far.
    pub fn rounds(&self) -> u64 {
        self.rounds
    }

    /// Forgets the stream (a new take, a new skeleton); the pending candidate is dropped.
    pub fn reset(&mut self) {
        self.ring.clear();
        self.newest = None;
        self.since_hop = 0;
        self.pending = None;
        self.emitted = None;
        self.job = None;
        self.queued = None;
        self.last_round_end = None;
    }

    /// Pushes the next frame (numbered one after the previous). See [`Recognizer::push_indexed`].
    pub fn push(&mut self, frame: &[f32]) -> Option<Event> {
        let index = self.newest.map_or(0, |n| n + 1);
        self.push_indexed(frame, index)
    }

    /// Pushes a frame carrying the sender's frame index (model channel order). Returns the event
    /// emitted at this frame, if any.
    ///
    /// Indices at or before the newest are ignored (the daemon drops those before). Small gaps
    /// are bridged by interpolating the missing frames; a gap beyond `max_gap` restarts the
    /// stream after emitting what was pending.
    ///
    /// # Panics
    /// When `frame.len()` differs from the classifier's channel count.
    pub fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        assert_eq!(frame.len(), self.channels, "frame width");
        let mut out = None;
        if let Some(n) = self.newest {
            if index <= n {
                return None;
            }
            let gap = (index - n - 1) as usize;
            if gap > self.timing.max_gap {
                // The stream broke: what was pending is complete; no window spans the gap.
                out = self.pending.take().map(|p| self.emit(p, n));
                self.reset();
            } else {
                for g in 1..=gap {
                    let t = g as f32 / (gap + 1) as f32;
                    for ((o, &a), &b) in self.interp.iter_mut().zip(&self.prev).zip(frame) {
                        *o = a + (b - a) * t;
                    }
                    self.classifier.map_frame(&self.interp, &mut self.mapped);
                    self.ring.push(&self.mapped, n + g as i64);
                    self.newest = Some(n + g as i64);
                    // A bridged frame may complete a hop: rounds stay on schedule.
                    if let Some(e) = self.after_push() {
                        out.get_or_insert(e);
                    }
                }
            }
        }
        self.classifier.map_frame(frame, &mut self.mapped);
        self.ring.push(&self.mapped, index);
        self.prev.copy_from_slice(frame);
        self.newest = Some(index);
        if let Some(e) = self.after_push() {
            out.get_or_insert(e);
        }
        out
    }

    /// Whether [`Recognizer::flush`] has work: a search in progress or queued, a last round
    /// to run on the newest frame, or an event held back.
    pub fn pending(&self) -> bool {
        self.newest.is_some_and(|now| {
            self.job.is_some()
                || self.queued.is_some()
                || self.last_round_end != Some(now)
                || self.pending.is_some()
        })
    }

    /// Ends the stream (shutdown, end of a take): runs a last round on the windows ending at
    /// the newest frame if it was not a round's, and emits what is pending. Call it until it
    /// returns `None` — the last round can emit one event and leave another pending.
    pub fn flush(&mut self) -> Option<Event> {
        let now = self.newest?;
        while self.job.is_some() || self.queued.is_some() {
            if self.job.is_none() {
                self.job = self.queued.take().map(Job::new);
            }
            if let Some(c) = self.work(usize::MAX, &mut { Cells::MAX }) {
                if let Some(e) = self.consider(c, now) {
                    return Some(e);
                }
            }
        }
        if self.last_round_end != Some(now) {
            self.since_hop = 0;
            self.job = Some(Job::new(now));
            if let Some(c) = self.work(usize::MAX, &mut { Cells::MAX }) {
                if let Some(e) = self.consider(c, now) {
                    return Some(e);
                }
            }
        }
        let p = self.pending.take()?;
        Some(self.emit(p, now))
    }

    /// Merges a round's best window into the pending one (non-maximum suppression); emits the
    /// pending one when the new window is a different occurrence.
    fn consider(&mut self, c: Candidate, now: i64) -> Option<Event> {
        // A spread round may have found this window before an event it overlaps was emitted.
        if let Some((s, e)) = self.emitted {
            if overlap(s, e, c.start, c.end) > self.overlap {
                return None;
            }
        }
        match self.pending {
            None => self.pending = Some(c),
            Some(p) if overlap(p.start, p.end, c.start, c.end) > self.overlap => {
                if c.score > p.score {
                    self.pending = Some(Candidate {
                        first_found_at: p.first_found_at,
                        ..c
                    });
                }
            }
            Some(p) => {
                self.pending = Some(c);
                return Some(self.emit(p, now));
            }
        }
        None
    }

    fn emit(&mut self, p: Candidate, now: i64) -> Event {
        self.emitted = Some((p.start, p.end));
        Event {
            label: self.labels[p.cluster].clone(),
            cluster: p.cluster,
            start_frame: p.start,
            end_frame: p.end,
            score: p.score,
            emitted_frame: now,
            compute_us: p.compute_us,
        }
    }

    fn after_push(&mut self) -> Option<Event> {
        let now = self.newest.expect("a frame was pushed");
        self.since_hop += 1;
        let mut out = None;
        if self.since_hop >= self.timing.hop {
            self.since_hop = 0;
            if self.budget.is_some() && self.job.is_some() {
                // The running round goes on within the budget; this one waits, and replaces
                // one already waiting (which the budget could not reach).
                if self.queued.replace(now).is_some() {
                    self.dropped_rounds += 1;
                }
            } else {
                // A round still running (only when spreading is off-schedule) is finished
                // first.
                if let Some(c) = self.work(usize::MAX, &mut { Cells::MAX }) {
                    out = self.consider(c, now);
                }
                self.job = Some(Job::new(now));
            }
        }
        let mut cells = self.budget.unwrap_or(Cells::MAX);
        while self.job.is_some() && cells > 0 {
            if let Some(c) = self.work(self.per_push, &mut cells) {
                if let Some(e) = self.consider(c, now) {
                    out.get_or_insert(e);
                }
            }
            if self.job.is_some() || self.budget.is_none() {
                break;
            }
            // The round finished within the budget: the waiting one starts on what is left.
            self.job = self.queued.take().map(Job::new);
        }
        if out.is_none() {
            if let Some(p) = self.pending {
                // A budgeted recogniser may run rounds late: it measures quiet on the
                // rounds it has done, so a late round still merges into the candidate it
                // would have merged into on time, and the events are the same, only later.
                let clock = match self.budget {
                    Some(_) => self.last_round_end.unwrap_or(now),
                    None => now,
                };
                let quiet = clock - p.found_at >= self.timing.settle as i64;
                let overdue = clock - p.first_found_at >= self.timing.max_delay as i64;
                if quiet || overdue {
                    self.pending = None;
                    out = Some(self.emit(p, now));
                }
            }
        }
        out
    }

    /// Goes on with the running round: up to `windows` more candidate windows begun, for
    /// about `cells` of work (taking what it used; windows are classified a budget at a
    /// time by [`WindowClassifier::resume_window`]). All windows end at the round's frame,
    /// which may by now be a few frames back in the ring. Returns the round's best
    /// accepted window once the round is complete.
    fn work(&mut self, windows: usize, cells: &mut Cells) -> Option<Candidate> {
        let mut job = self.job.take()?;
        let newest = self.newest.expect("a round runs on pushed frames");
        let back = (newest - job.end) as usize;
        let t0 = Instant::now();
        let mut begun = 0;
        let mut finished = false;
        loop {
            if let Some((n, start)) = job.current {
                match self.classifier.resume_window(cells) {
                    Poll::Pending => break,
                    Poll::Ready(r) => {
                        job.current = None;
                        self.keep(&mut job, n, start, r);
                    }
                }
            }
            if begun >= windows || *cells == 0 {
                break;
            }
            let Some(&n) = self.lengths.get(job.next) else {
                finished = true;
                break;
            };
            if n + back > self.ring.len() {
                finished = true;
                break;
            }
            let start = self.ring.index_back(back + n - 1).expect("n + back <= len");
            if let Some((s, e)) = self.emitted {
                if overlap(s, e, start, job.end) > self.overlap {
                    // Longer windows start earlier and overlap at least as much.
                    finished = true;
                    break;
                }
            }
            job.next += 1;
            job.windows += 1;
            begun += 1;
            // Beginning a window (its derivatives, motion gates and the bounds' set-up)
            // takes ≈ 1.5 ns per value (measured over a 30 s bench stream; mostly the path
            // length, a sum in frame order): about five cells of a dynamic program.
            *cells = cells.saturating_sub(5 * (n * self.ring.channels()) as Cells);
            let w = self.ring.window(n, back);
            // Only a window beating the round's best so far can matter.
            let floor = job.best.map_or(f32::NEG_INFINITY, |b| b.score);
            match self.classifier.begin_window(w, n, floor) {
                Poll::Ready(r) => self.keep(&mut job, n, start, r),
                Poll::Pending => job.current = Some((n, start)),
            }
        }
        let us = t0.elapsed().as_micros().min(u32::MAX as u128) as u32;
        job.us = job.us.saturating_add(us);
        if job.current.is_some() || (!finished && job.next < self.lengths.len()) {
            self.job = Some(job);
            return None;
        }
        self.last_round_us = job.us;
        self.last_round_windows = job.windows;
        self.rounds += 1;
        self.last_round_end = Some(job.end);
        job.best.map(|b| Candidate {
            compute_us: job.us,
            ..b
        })
    }

    /// Keeps a window's answer as the round's best when it is one.
    fn keep(&self, job: &mut Job, n: usize, start: i64, answer: Option<(usize, f32)>) {
        let Some((cluster, score)) = answer else {
            return;
        };
        // A window far shorter or longer than the prototype it matched is a part of a
        // gesture, or a gesture plus rest, that the warp absorbed: not an occurrence.
        let p = self.classifier.prototype_frames(cluster) as f32;
        let fits = (n as f32) >= p * self.scale_range.0 - 0.5
            && (n as f32) <= p * self.scale_range.1 + 0.5;
        if fits && job.best.is_none_or(|b| score > b.score) {
            job.best = Some(Candidate {
                cluster,
                score,
                start,
                end: job.end,
                found_at: job.end,
                first_found_at: job.end,
                compute_us: 0,
            });
        }
    }
}

/// Overlap of two inclusive frame spans as a fraction of the shorter one.
fn overlap(a0: i64, a1: i64, b0: i64, b1: i64) -> f32 {
    let inter = (a1.min(b1) - a0.max(b0) + 1).max(0) as f32;
    let shorter = (a1 - a0 + 1).min(b1 - b0 + 1).max(1) as f32;
    inter / shorter
}

/// Scoring spotted events (moved to [`crate::score`]; kept here for existing callers).
pub use crate::score;

#[cfg(test)]
mod tests {
    use super::score::*;
    use super::*;

    /// Accepts a window when its mean of channel 0 is near a cluster's level and the window
    /// length is near the prototype length; the score peaks at the exact length.
    struct Levels {
        levels: Vec<f32>,
        len: usize,
    }

    impl WindowClassifier for Levels {
        fn channels(&self) -> usize {
            1
        }
        fn clusters(&self) -> usize {
            self.levels.len()
        }
        fn label(&self, c: usize) -> &str {
            ["low", "high", "mid"][c]
        }
        fn prototype_frames(&self, _c: usize) -> usize {
            self.len
        }
        fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)> {
            let mean = raw.iter().sum::<f32>() / frames as f32;
            let (c, d) = self
                .levels
                .iter()
                .map(|l| (l - mean).abs())
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(&b.1))?;
            (d < 0.15).then_some((c, -d - 0.01 * (frames as f32 - self.len as f32).abs()))
        }
    }

    fn stream(plan: &[(f32, usize)]) -> (Vec<f32>, Vec<Truth>) {
        let mut v = Vec::new();
        let mut truth = Vec::new();
        for &(level, n) in plan {
            let start = v.len() as i64;
            v.extend(std::iter::repeat_n(level, n));
            if level != 0.0 {
                let label = if level == 1.0 { "low" } else { "high" };
                truth.push(Truth {
                    label: label.into(),
                    start,
                    end: v.len() as i64 - 1,
                });
            }
        }
        (v, truth)
    }

    fn run(rec: &mut Recognizer<Levels>, v: &[f32]) -> Vec<Event> {
        let mut ev: Vec<Event> = v.iter().filter_map(|x| rec.push(&[*x])).collect();
        while let Some(e) = rec.flush() {
            ev.push(e);
        }
        ev
    }

    fn spotted(ev: &[Event]) -> Vec<Spotted> {
        ev.iter().map(Spotted::from).collect()
    }

    fn levels() -> Levels {
        Levels {
            levels: vec![1.0, 2.0],
            len: 20,
        }
    }

    #[test]
    fn each_occurrence_once_with_span_and_bounded_delay() {
        let (v, truth) = stream(&[(0.0, 40), (1.0, 20), (0.0, 30), (2.0, 20), (0.0, 30)]);
        let mut rec = Recognizer::with_classifier(levels(), 1.0 / 30.0, &Default::default());
        let t = rec.timing();
        assert_eq!((t.hop, t.settle), (3, 6));
        let ev = run(&mut rec, &v);
        let s = score(&spotted(&ev), &truth, 0.5);
        assert_eq!((s.precision, s.recall), (1.0, 1.0), "{ev:?}");
        assert!(s.max_delay_frames <= (t.settle + 2 * t.hop) as i64, "{s:?}");
        assert!(s.mean_span_error_frames <= t.hop as f64, "{s:?}");
    }

    #[test]
    fn rest_emits_nothing_and_back_to_back_gestures_split() {
        let mut rec = Recognizer::with_classifier(levels(), 1.0 / 30.0, &Default::default());
        assert!(run(&mut rec, &[0.0; 300]).is_empty());
        rec.reset();
        let (v, truth) = stream(&[(0.0, 10), (1.0, 20), (2.0, 20), (0.0, 20)]);
        let ev = run(&mut rec, &v);
        let s = score(&spotted(&ev), &truth, 0.5);
        assert_eq!((s.precision, s.recall), (1.0, 1.0), "{ev:?}");
    }

    #[test]
    fn small_gaps_are_bridged_and_large_gaps_restart() {
        let (v, truth) = stream(&[(0.0, 40), (1.0, 20), (0.0, 40)]);
        let mut rec = Recognizer::with_classifier(levels(), 1.0 / 30.0, &Default::default());
        // drop every 5th frame (UDP loss): still one event with the right span
        let mut ev: Vec<Event> = v
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 5 != 3)
            .filter_map(|(i, x)| rec.push_indexed(&[*x], i as i64))
            .collect();
        while let Some(e) = rec.flush() {
            ev.push(e);
        }
        let s = score(&spotted(&ev), &truth, 0.5);
        assert_eq!((s.precision, s.recall), (1.0, 1.0), "{ev:?}");

        // a gesture cut by a long gap is not glued across it
        rec.reset();
        let mut ev = Vec::new();
        for i in 0..10 {
            ev.extend(rec.push_indexed(&[1.0], i));
        }
        for i in 1000..1010 {
            ev.extend(rec.push_indexed(&[1.0], i));
        }
        while let Some(e) = rec.flush() {
            ev.push(e);
        }
        assert!(ev.is_empty(), "{ev:?}");
    }

    #[test]
    fn lengths_span_the_prototype() {
        let rec = Recognizer::with_classifier(levels(), 1.0 / 120.0, &Default::default());
        assert_eq!(rec.lengths(), &[14, 17, 20, 23, 26]);
        assert_eq!(rec.timing().hop, 12);
    }

    /// Counts classifications, to check the per-push bound.
    struct Counting(Levels, std::rc::Rc<std::cell::Cell<usize>>);

    impl WindowClassifier for Counting {
        fn channels(&self) -> usize {
            1
        }
        fn clusters(&self) -> usize {
            self.0.clusters()
        }
        fn label(&self, c: usize) -> &str {
            self.0.label(c)
        }
        fn prototype_frames(&self, c: usize) -> usize {
            self.0.prototype_frames(c)
        }
        fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)> {
            self.1.set(self.1.get() + 1);
            self.0.classify_window(raw, frames)
        }
    }

    #[test]
    fn spread_rounds_bound_the_work_per_push_and_find_the_same_gestures() {
        let (v, truth) = stream(&[(0.0, 40), (1.0, 20), (0.0, 30), (2.0, 20), (0.0, 30)]);
        let mut results = Vec::new();
        for spread in [false, true] {
            let calls = std::rc::Rc::new(std::cell::Cell::new(0));
            let cfg = RecognizerConfig {
                spread,
                ..Default::default()
            };
            let mut rec =
                Recognizer::with_classifier(Counting(levels(), calls.clone()), 1.0 / 30.0, &cfg);
            let (windows, hop) = (rec.lengths().len(), rec.timing().hop);
            let mut most = 0;
            let mut ev = Vec::new();
            for x in &v {
                calls.set(0);
                ev.extend(rec.push(&[*x]));
                most = most.max(calls.get());
            }
            let bound = if spread {
                windows.div_ceil(hop)
            } else {
                windows
            };
            assert_eq!(most, bound, "spread {spread}");
            while let Some(e) = rec.flush() {
                ev.push(e);
            }
            let s = score(&spotted(&ev), &truth, 0.5);
            assert_eq!(
                (s.precision, s.recall),
                (1.0, 1.0),
                "spread {spread}: {ev:?}"
            );
            results.push(
                ev.iter()
                    .map(|e| (e.label.clone(), e.start_frame, e.end_frame))
                    .collect::<Vec<_>>(),
            );
        }
        assert_eq!(results[0], results[1], "spreading changes when, not what");
    }

    #[test]
    fn overlap_is_relative_to_the_shorter_span() {
        assert_eq!(overlap(0, 9, 5, 24), 0.5);
        assert_eq!(overlap(0, 9, 10, 20), 0.0);
        assert_eq!(overlap(0, 99, 10, 19), 1.0);
    }
}
