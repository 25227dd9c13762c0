//! Spotting by segmentation at rest: the default way to cut a live stream.
//!
//! The sliding-window [`crate::recognizer::Recognizer`] tries windows of every prototype's
//! length ending at every hop; on real motion capture a short prototype then matches a piece
//! of a longer gesture (the raise of the hand inside a wave, a stride inside a turn), and one
//! performance yields a string of events. When performers come to rest between gestures — a
//! stage, a rehearsal, a game's "strike a pose" — the stream already says where a gesture
//! begins and ends: a [`Segmenter`] watches the speed of the pose in feature space, opens a
//! segment when the performer moves, closes it once they have been still for `min_rest`, and
//! classifies the whole segment once, exactly as `motionwarp classify` does a clip (the
//! model's gates reject what matches nothing, and its learned acceptance rule,
//! [`crate::accept`], what passes the gates but is no whole gesture). One event per
//! segment, no non-maximum suppression needed.
//!
//! Two tests of stillness. The quick one: the speed over `quick_lag` frames below
//! `quick_fraction` × the prototypes' 90th percentile over that lag, for `quick_rest` frames —
//! a sharp stop (a held pose) ends the movement within a few frames. The steady one, which
//! decides under sensor noise (where the quick test never holds): the weighted feature-space
//! distance to the pose `lag` (0.2 s) before, per frame (over a lag, so noise, which does not
//! add up, counts less than motion), still for `min_rest`; "still" is below
//! `rest_fraction` × the 90th percentile of the speeds along the model's prototypes and
//! below `noise_factor` × their 5th percentile (their slowest frames; on clean capture that
//! is slow motion rather than noise, as slow over one frame as over the lag), so the
//! threshold follows the model's features and frame rate; a model's
//! learned rule scales it by the factor it was learned at ([`crate::accept::AcceptRule::rest_scale`]).
//! A third floor is the stream's own: below `live_noise` × the smallest one-frame step of
//! the last `noise_window` seconds, over the lag, a pose is still (white noise moves a pose
//! as far in one frame as over the lag, motion farther). A segment longer than
//! `max_len` × the longest prototype is classified and restarted (continuous motion without
//! rest still yields labels, and memory is bounded). Pushing a frame allocates nothing, the
//! classification at a segment's end included (the classifier is sized for the longest
//! segment when the segmenter is made; only the diagnostics [`Segmenter::collect`] and
//! [`Segmenter::trace`] allocate); the push that ends a movement pays one whole
//! classification ([`crate::spotter`] is how a game embeds it).
//! A rejected segment is tried again without its lead-in, when its speed dips in its first
//! half ([`SegmentConfig::lead_in`]: a transition into the gesture's first pose the
//! performer did not rest after), then joined to the rejected segments before it
//! ([`SegmentConfig::join`]); the first candidate accepted is the event.
//! Latency: `quick_rest` frames after a sharp stop (100 ms at 30 fps), `min_rest` + `lag`
//! under noise, plus one classification.

use crate::accept::AcceptRule;
use crate::classify::Classifier;
use crate::features::{FeatureMap, Heading};
use crate::model::Model;
use crate::recognizer::Event;
use crate::stream::FrameRing;
use std::sync::Arc;
use std::time::Instant;

/// Tuning of a [`Segmenter`]; durations in seconds, converted with the model's frame time.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SegmentConfig {
    /// A pose slower than this × the 90th percentile of the speeds along the prototypes is
    /// "still" …
    pub rest_fraction: f32,
    /// … and so is one slower than this × their 5th percentile (the prototypes' rest,
    /// that is the noise of the capture).
    pub noise_factor: f32,
    /// Stillness that ends a segment (s), counted once the speed (measured over the last
    /// 0.2 s) has dropped: the performer has then been still for `min_rest` + 0.2 s.
    pub min_rest: f32,
    /// Still frames kept before and after the movement (s): training clips start and end
    /// at rest, so a segment should too.
    pub pad: f32,
    /// Segments shorter than this × the shortest prototype are ignored (a twitch).
    pub min_len: f32,
    /// Segments reaching this × the longest prototype are classified and restarted.
    pub max_len: f32,
    /// A rejected segment is tried again joined to the next ones while each starts within
    /// this many seconds of the one before: a gesture that pauses in the middle (raise
    /// both hands, hold, lower them; a slow wave stopping at each turn) comes in pieces.
    pub join: f32,
    /// Seconds over which the pose's speed is measured: longer is steadier under sensor
    /// noise (which does not add up over frames while motion does), shorter sees a stop
    /// sooner.
    pub lag: f32,
    /// A second, quick test of stillness: the speed over `quick_lag` frames below
    /// `quick_fraction` × the 90th percentile of the prototypes' speeds over that lag. An
    /// exact hold (or a stop sharper than the sensor's noise) ends a movement within a few
    /// frames instead of `lag`; under noise this test fails and the steady one decides.
    /// 0 frames: off.
    pub quick_lag: usize,
    /// See `quick_lag`.
    pub quick_fraction: f32,
    /// Frames the quick test must hold to end a movement.
    pub quick_rest: usize,
    /// Apply the model's learned acceptance rule ([`crate::accept`]) when it has one.
    pub learned: bool,
    /// The stream's own sensor noise, measured live: a pose is also still while its
    /// steady speed is below this × the smallest one-frame step of the last
    /// `noise_window` seconds, over `lag`. White noise moves a pose as far in one frame
    /// as over `lag` frames, motion `lag` times farther, so a performer holding still
    /// under any sensor's noise is still, while slow motion still moves. 0: off.
    pub live_noise: f32,
    /// Seconds over which the smallest one-frame step is taken (see `live_noise`).
    pub noise_window: f32,
    /// A performer who moves into a gesture's first pose and starts the gesture without
    /// resting there (from the last pose of the one before, or from wherever they stood)
    /// makes one segment of both, and the transition in front of a short gesture (a
    /// raise of the hand) is enough to have it rejected. A rejected segment is tried again
    /// from the deepest dip of its steady speed in its first half, when that speed is
    /// below this × the highest speed before the dip and × the highest after it: the
    /// moment the transition reached the pose. 0: off; off too with a learned rule that
    /// was learned without it ([`crate::accept::AcceptRule::lead_in`], version 7 models).
    pub lead_in: f32,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            rest_fraction: 0.1,
            noise_factor: 2.0,
            min_rest: 0.4,
            pad: 0.2,
            min_len: 0.5,
            max_len: 1.5,
            join: 2.0,
            lag: 0.2,
            quick_lag: 1,
            quick_fraction: 0.02,
            quick_rest: 3,
            learned: true,
            live_noise: 2.0,
            noise_window: 2.0,
            lead_in: 0.5,
        }
    }
}

/// Per-performer spotter that classifies whole movements between rests. See the
/// [module docs](self).
pub struct Segmenter {
    classifier: Classifier,
    labels: Vec<Arc<str>>,
    /// Per-frame features (no centring, absolute heading) for the speed.
    speed_map: FeatureMap,
    weights: Vec<f32>,
    threshold: f32,
    /// The quick test's threshold and lag (0: off).
    quick: f32,
    quick_lag: usize,
    /// Frames of quick stillness that end a movement, and the last frame that moved by the
    /// quick test.
    quick_rest: usize,
    quick_last: i64,
    min_rest: usize,
    pad: usize,
    min_len: usize,
    max_len: usize,
    max_gap: usize,
    ring: FrameRing,
    /// The steady speed of every frame in `ring` (one value a frame), for what the learned
    /// rule reads of how a candidate moved.
    speeds: FrameRing,
    /// [`SegmentConfig::lead_in`], and room for the running peaks of the steady speed
    /// over a segment (sized once, as `speeds`).
    lead_in: f32,
    peaks: Vec<f32>,
    /// A candidate's first and last raw frames, and their features (sized once).
    ends_raw: Vec<f32>,
    ends: Vec<f32>,
    /// The one-frame steps of the last `noise_window` seconds (circular, by `seen`), and
    /// the factor over their smallest that is still ([`SegmentConfig::live_noise`]).
    steps: Vec<f32>,
    live_noise: f32,
    /// Features of the current frame, and of the last `lag + 1` frames (circular).
    feat: Vec<f32>,
    hist: Vec<f32>,
    lag: usize,
    seen: usize,
    newest: Option<i64>,
    /// First frame of the open segment (padding included), and its last moving frame.
    open: Option<(i64, i64)>,
    /// Rejected segments a following one may complete: where they start (the earliest
    /// first, then the most recent) and where the last of them ended.
    held: Held,
    join: usize,
    segments: u64,
    last_us: u32,
    /// The model's learned acceptance rule, when it has one and the configuration uses it.
    rule: Option<AcceptRule>,
    /// Every candidate classified, when collecting ([`Segmenter::collect`]).
    collected: Option<Vec<Collected>>,
    /// Every candidate tried and what became of it, when tracing ([`Segmenter::trace`]).
    tried: Option<Vec<Tried>>,
}

/// What became of a candidate segment ([`Segmenter::trace`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Shorter than the segmenter's minimum: not classified.
    Short,
    /// Nothing to decide (no cluster, or a value that is not finite).
    Nothing,
    /// The winning cluster's gates rejected it (a model without a learned rule, or one
    /// spotting with `learned` off).
    Gates,
    /// The learned acceptance rule rejected it, with this probability of being a whole
    /// gesture (where a model has a rule, it decides instead of the gates).
    Rule(f32),
    /// Emitted as an event.
    Accepted,
}

/// One candidate a [`Segmenter`] classified (or found too short), for reading why a
/// gesture was not labeled.
#[derive(Clone, Debug, PartialEq)]
pub struct Tried {
    /// First and last frame of the candidate.
    pub start: i64,
    /// See `start`.
    pub end: i64,
    /// Frame at which it was decided.
    pub emitted: i64,
    /// The winning cluster, when there was one.
    pub cluster: Option<usize>,
    /// What became of it.
    pub outcome: Outcome,
}

/// A candidate classified while collecting, with what the learned rule reads of it: what
/// [`crate::accept`] learns from.
#[derive(Clone, Debug, PartialEq)]
pub struct Collected {
    /// The winning cluster.
    pub cluster: usize,
    /// First frame of the segment.
    pub start: i64,
    /// Last frame of the segment.
    pub end: i64,
    /// Frame at which it was classified.
    pub emitted: i64,
    /// Where the segment that closed starts, which the segmenter holds for later joins
    /// when none of its candidates is accepted (every candidate of one close has the same;
    /// a trimmed or joined candidate starts elsewhere); `None` for the cut of continuous
    /// motion at `max_len`, which holds nothing.
    pub holds: Option<i64>,
    /// [`crate::accept::FEATURES`].
    pub features: [f32; crate::accept::N_FEATURES],
}

impl std::fmt::Debug for Segmenter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Segmenter")
            .field("threshold", &self.threshold)
            .field("min_rest", &self.min_rest)
            .field("max_len", &self.max_len)
            .finish()
    }
}

impl Segmenter {
    /// A segmenter for one performer on `model` (frames in `model.channels` order), or what
    /// is wrong with the model.
    pub fn new(model: &Model, config: &SegmentConfig) -> Result<Self, String> {
        let mut classifier = Classifier::try_new(model)?;
        // Speed is read frame by frame, so nothing relative to a block may stay in the map:
        // relative positions would be zero in every one-frame block, and the root's travel,
        // which the prototypes' speeds include, would be missing from the live speed.
        let mut fc = model.features.clone();
        fc.center = false;
        fc.relative_positions = false;
        if fc.heading == Heading::FirstFrame {
            fc.heading = Heading::Absolute;
        }
        let speed_map = FeatureMap::new(&fc, &model.channels).map_err(|e| e.to_string())?;
        let curves = model.curves();
        let fps = 1.0 / model.frame_time.max(1e-6);
        let frames = |s: f32| (s * fps).round().max(1.0) as usize;
        let lag = frames(config.lag);
        let quick_lag = config.quick_lag.min(lag);
        let quick = if quick_lag > 0 {
            let q = speed_quantiles(model, quick_lag);
            q.map_or(0.0, |(_, q90)| config.quick_fraction * q90)
        } else {
            0.0
        };
        let (q5, q90) = speed_quantiles(model, lag).ok_or_else(|| {
            format!(
                "the model's prototypes are all shorter than {lag} frames: too short to tell motion from rest"
            )
        })?;
        // The prototypes are recorded clips: their fast frames are what a gesture looks like,
        // their slowest the slowest a known gesture moves (clean capture holds little noise;
        // the stream's own noise is measured live, `noise_floor`).
        let rule = model.accept.clone().filter(|_| config.learned);
        // A learned rule was learned from candidates cut at its own stillness threshold
        // (how slow a movement of an unseen style may be): cut as it was learned.
        let scale = rule.as_ref().map_or(1.0, |r| r.rest_scale);
        // Nor retry without a lead-in where the rule never saw such a candidate (a rule
        // of a version 7 model).
        let lead_in = match &rule {
            Some(r) if r.lead_in <= 0.0 => 0.0,
            _ => config.lead_in,
        };
        let threshold = scale * (config.rest_fraction * q90).max(config.noise_factor * q5);
        let shortest = model.clusters.iter().map(|g| g.frames).min().unwrap_or(1);
        let longest = model.clusters.iter().map(|g| g.frames).max().unwrap_or(1);
        let min_rest = frames(config.min_rest);
        let pad = frames(config.pad).min(min_rest);
        let max_len = ((longest as f32 * config.max_len).ceil() as usize).max(2);
        let ch = model.channels.len();
        // Segments come in every length up to `max_len`: a geometry cache would grow with
        // each new one. Sized here for the longest, once; `another` copies the sizes.
        classifier.keep_geometries(false);
        classifier.reserve(max_len);
        Ok(Segmenter {
            labels: model
                .clusters
                .iter()
                .map(|g| Arc::from(g.label.as_str()))
                .collect(),
            classifier,
            speed_map,
            weights: model.weights.clone(),
            threshold,
            quick,
            quick_lag,
            quick_rest: config.quick_rest.max(1),
            quick_last: 0,
            min_rest,
            pad,
            min_len: ((shortest as f32 * config.min_len).round() as usize).max(2),
            max_len,
            max_gap: frames(0.25),
            // The open segment, the rest that closes it, the padding before it; a joined
            // pair spans at most max_len frames, so it fits too.
            ring: FrameRing::new(ch, max_len + min_rest + pad + 1),
            speeds: FrameRing::new(1, max_len + min_rest + pad + 1),
            lead_in,
            peaks: vec![0.0; max_len + min_rest + pad + 1],
            ends_raw: vec![0.0; 2 * ch],
            ends: Vec::with_capacity(2 * curves),
            feat: Vec::with_capacity(2 * curves),
            hist: vec![0.0; (lag + 1) * curves],
            steps: vec![0.0; frames(config.noise_window)],
            live_noise: config.live_noise,
            lag,
            seen: 0,
            newest: None,
            open: None,
            held: Held::default(),
            join: frames(config.join),
            segments: 0,
            last_us: 0,
            rule,
            collected: None,
            tried: None,
        })
    }

    /// A fresh segmenter for another performer with this one's model and configuration,
    /// sharing the model's read-only data ([`Classifier::share`]): what the daemon makes
    /// each new performer with. It copies the thresholds this one derived from the
    /// prototypes instead of deriving them again, and starts with an empty stream and no
    /// collection.
    pub fn another(&self) -> Self {
        Segmenter {
            // Performers a thread runs one at a time share its candidate buffers.
            classifier: self.classifier.share_lent(),
            labels: self.labels.clone(),
            speed_map: self.speed_map.clone(),
            weights: self.weights.clone(),
            ring: FrameRing::new(self.ring.channels(), self.ring.capacity()),
            speeds: FrameRing::new(1, self.speeds.capacity()),
            peaks: vec![0.0; self.peaks.len()],
            ends_raw: self.ends_raw.clone(),
            ends: Vec::with_capacity(self.ends.capacity()),
            feat: Vec::with_capacity(self.feat.capacity()),
            hist: vec![0.0; self.hist.len()],
            steps: vec![0.0; self.steps.len()],
            seen: 0,
            newest: None,
            open: None,
            held: Held::default(),
            quick_last: 0,
            segments: 0,
            last_us: 0,
            rule: self.rule.clone(),
            collected: None,
            tried: None,
            ..*self
        }
    }

    /// Starts (or stops) keeping every candidate classified, with its features, for
    /// [`Segmenter::take_collected`]; the learned rule (or the gates) still decides what
    /// is emitted.
    pub fn collect(&mut self, on: bool) {
        self.collected = on.then(Vec::new);
    }

    /// The candidates kept since the last call (see [`Segmenter::collect`]).
    pub fn take_collected(&mut self) -> Vec<Collected> {
        self.collected
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// Starts (or stops) keeping every candidate tried, with what became of it, for
    /// [`Segmenter::take_tried`]: a diagnostic (`eval --stream --list`), which allocates.
    pub fn trace(&mut self, on: bool) {
        self.tried = on.then(Vec::new);
    }

    /// The candidates tried since the last call (see [`Segmenter::trace`]).
    pub fn take_tried(&mut self) -> Vec<Tried> {
        self.tried.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// The speed below which a step counts as still (feature units per frame).
    pub fn threshold(&self) -> f32 {
        self.threshold
    }

    /// Segments classified so far and the time of the last classification in µs.
    pub fn rounds(&self) -> (u64, u32) {
        (self.segments, self.last_us)
    }

    /// Forgets the stream (a new take, a broken connection).
    pub fn reset(&mut self) {
        self.ring.clear();
        self.speeds.clear();
        self.newest = None;
        self.open = None;
        self.held = Held::default();
        self.seen = 0;
        self.steps.iter_mut().for_each(|s| *s = 0.0);
    }

    /// Pushes the next frame (numbered one after the previous).
    pub fn push(&mut self, frame: &[f32]) -> Option<Event> {
        let index = self.newest.map_or(0, |n| n + 1);
        self.push_indexed(frame, index)
    }

    /// Pushes a frame carrying the sender's frame index (model channel order); returns the
    /// event of a segment that ended at this frame. Indices at or before the newest are
    /// ignored; a gap longer than 0.25 s ends the open segment there.
    ///
    /// # Panics
    /// When `frame.len()` differs from the model's channel count.
    pub fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        assert_eq!(frame.len(), self.ring.channels(), "frame width");
        let mut out = None;
        if let Some(n) = self.newest {
            if index <= n {
                return None;
            }
            if (index - n - 1) as usize > self.max_gap {
                out = self.close(n);
                self.reset();
            }
        }
        let (steady, quick) = self.step_speed(frame);
        // The noise floor scans its window: only asked when the threshold is passed.
        let steady_moving = steady > self.threshold && steady > self.noise_floor();
        let quick_moving = self.quick_lag == 0 || quick > self.quick;
        if quick_moving {
            self.quick_last = index;
        }
        self.ring.push(frame, index);
        self.speeds.push(&[steady], index);
        self.newest = Some(index);
        match self.open {
            None if steady_moving && quick_moving => {
                let back = self.pad.min(self.ring.len() - 1) as i64;
                self.open = Some((index - back, index));
            }
            None => {}
            Some((start, last)) => {
                let last = if steady_moving && quick_moving {
                    index
                } else {
                    last
                };
                self.open = Some((start, last));
                if self.quick_lag > 0 && (index - self.quick_last) as usize >= self.quick_rest {
                    // An exact hold: the movement ended at the last frame that moved.
                    self.open = Some((start, self.quick_last.min(last)));
                    out = out.or(self.close(index));
                } else if (index - last) as usize >= self.min_rest {
                    out = out.or(self.close(index));
                } else if last == index && (index - start + 1) as usize >= self.max_len {
                    // Continuous motion: label what there is and go on from here.
                    let e = self.classify(start, index, index, 0, None);
                    self.open = Some((index, index));
                    out = out.or(e);
                }
            }
        }
        out
    }

    /// Whether a movement is open: what [`Segmenter::flush`] would classify.
    pub fn pending(&self) -> bool {
        self.newest.is_some() && self.open.is_some()
    }

    /// Ends the stream: classifies the open segment, if any.
    pub fn flush(&mut self) -> Option<Event> {
        let now = self.newest?;
        self.close(now)
    }

    /// Closes the open segment at frame `now` and classifies it: alone, and when rejected,
    /// without its lead-in ([`SegmentConfig::lead_in`]), then joined to the rejected
    /// segments before it that ended at most `join` frames before
    /// one another (a gesture that pauses: raise both hands, hold, lower them; a slow wave
    /// that stops at every turn) — first to the most recent, last to the earliest, so the
    /// shortest whole candidate wins. Joins are bounded by `max_len`.
    ///
    /// While collecting without a rule (what [`crate::accept`] learns from), every
    /// candidate is tried and the segments are held as if all were rejected: the rule
    /// that will decide must see every candidate it may be asked about.
    fn close(&mut self, now: i64) -> Option<Event> {
        let (start, last) = self.open.take()?;
        let end = (last + self.pad as i64).min(now);
        let explore = self.collected.is_some() && self.rule.is_none();
        if self
            .held
            .end
            .is_some_and(|he| start - he > self.join as i64)
        {
            self.held = Held::default();
        }
        let max_len = self.max_len;
        self.held.keep(|hs| ((end - hs + 1) as usize) <= max_len);
        let mut out = None;
        // Alone, then without its lead-in, then joined to the segments held before it.
        let trimmed = self.lead_in(start, end, now);
        for (joined, from) in std::iter::once(start)
            .chain(trimmed)
            .map(|from| (0, from))
            .chain(
                self.held
                    .newest_first()
                    .enumerate()
                    .map(|(j, f)| (j + 1, f)),
            )
        {
            if let Some(e) = self.classify(from, end, now, joined, Some(start)) {
                out = out.or(Some(e));
                if !explore {
                    self.held = Held::default();
                    return out;
                }
            }
        }
        self.held.add(start, end);
        out
    }

    /// Where the lead-in of the segment `start..=end` (closed at `now`) ends, when it has
    /// one: the frame to try the segment again from (see [`SegmentConfig::lead_in`]).
    fn lead_in(&mut self, start: i64, end: i64, now: i64) -> Option<i64> {
        if self.lead_in <= 0.0 {
            return None;
        }
        let len = (end - start + 1) as usize;
        let back = (now - end) as usize;
        if back + len > self.speeds.len() {
            return None;
        }
        let speeds = self.speeds.window(len, back);
        // The dip must come after the padding and the first speed measured over a whole
        // lag, and leave a segment long enough to classify.
        let from = self.pad + self.lag;
        let to = (len / 2).min(len.saturating_sub(self.min_len));
        deepest_dip(speeds, from, to, self.lead_in, &mut self.peaks).map(|t| start + t as i64)
    }

    /// Classifies frames `start..=end` (the segment closed at `now`), `joined` earlier
    /// segments joined to the one that just closed, which starts at `holds` (see
    /// [`Collected::holds`]).
    fn classify(
        &mut self,
        start: i64,
        end: i64,
        now: i64,
        joined: usize,
        holds: Option<i64>,
    ) -> Option<Event> {
        let len = (end - start + 1) as usize;
        let back = (now - end) as usize;
        if back + len > self.ring.len() {
            return None;
        }
        let note = |tried: &mut Option<Vec<Tried>>, cluster, outcome| {
            if let Some(t) = tried.as_mut() {
                t.push(Tried {
                    start,
                    end,
                    emitted: now,
                    cluster,
                    outcome,
                });
            }
        };
        if len < self.min_len {
            note(&mut self.tried, None, Outcome::Short);
            return None;
        }
        let t0 = Instant::now();
        let window = self.ring.window(len, back);
        let mut outcome = Outcome::Gates;
        let v = if self.rule.is_some() || self.collected.is_some() {
            let Some((mut v, mut x)) = self.classifier.evidence(window, len) else {
                note(&mut self.tried, None, Outcome::Nothing);
                return None;
            };
            let cut = crate::accept::CUT_FEATURES;
            x[cut] = (joined > 0) as u8 as f32;
            x[cut + 1] = joined as f32;
            // How it moved, by the steady speed (over `lag`, so the sensor's noise, which
            // makes a slow drift's frame-to-frame path long and crooked, counts little):
            // a drift between poses goes straight at an even pace, a gesture turns back
            // and peaks well above the stillness threshold.
            let speeds = self.speeds.window(len, back);
            let path: f32 = speeds.iter().sum();
            let peak = speeds.iter().fold(0f32, |a, &b| a.max(b));
            let ch = self.ring.channels();
            self.ends_raw[..ch].copy_from_slice(&window[..ch]);
            self.ends_raw[ch..].copy_from_slice(&window[window.len() - ch..]);
            self.speed_map
                .apply_frames(&self.ends_raw, 2, &mut self.ends);
            let c = self.weights.len();
            let moved = speed(&self.ends[c..], &self.ends[..c], &self.weights, 1);
            x[cut + 2] = (moved / path.max(1e-6)).min(10.0);
            x[cut + 3] = (peak.max(1e-6) / self.threshold.max(1e-6)).ln();
            // The learned rule stands in for the gates: it reads the quantities they
            // test (cost against the gate, energy, directness) and learned from
            // streams how far a whole gesture of an unseen style strays.
            if let Some(c) = self.collected.as_mut() {
                c.push(Collected {
                    cluster: v.cluster,
                    start,
                    end,
                    emitted: now,
                    holds,
                    features: x,
                });
            }
            if let Some(rule) = &self.rule {
                v.rejected = !rule.accepts(&x);
                outcome = Outcome::Rule(rule.probability(&x));
            }
            v
        } else {
            self.classifier.decide(window, len)
        };
        self.segments += 1;
        self.last_us = t0.elapsed().as_micros().min(u32::MAX as u128) as u32;
        let cluster = (v.cluster != crate::classify::NO_CLUSTER).then_some(v.cluster);
        note(
            &mut self.tried,
            cluster,
            if v.rejected {
                outcome
            } else {
                Outcome::Accepted
            },
        );
        (!v.rejected).then(|| Event {
            label: self.labels[v.cluster].clone(),
            cluster: v.cluster,
            start_frame: start,
            end_frame: end,
            score: v.score,
            emitted_frame: now,
            compute_us: self.last_us,
        })
    }

    /// The pose's speed at `frame`: the weighted feature-space distance to the frame `lag`
    /// before, over `lag` (0 until there is one). Over a lag rather than one step, so that
    /// sensor noise, which does not add up over frames, counts `lag` times less than motion.
    fn step_speed(&mut self, frame: &[f32]) -> (f32, f32) {
        let c = self.weights.len();
        self.speed_map.apply_frames(frame, 1, &mut self.feat);
        let slots = self.lag + 1;
        let at = self.seen % slots;
        self.hist[at * c..(at + 1) * c].copy_from_slice(&self.feat);
        self.seen += 1;
        if self.seen <= self.lag {
            return (0.0, 0.0);
        }
        let over = |lag: usize| {
            let old = (self.seen - 1 - lag) % slots;
            speed(
                &self.feat,
                &self.hist[old * c..(old + 1) * c],
                &self.weights,
                lag,
            )
        };
        let quick = if self.quick_lag > 0 {
            over(self.quick_lag)
        } else {
            0.0
        };
        let step = over(1);
        let n = self.steps.len();
        if n > 0 {
            self.steps[(self.seen - self.lag - 1) % n] = step;
        }
        (over(self.lag), quick)
    }

    /// The live noise floor of the steady speed: `live_noise` × the smallest one-frame
    /// step of the last `noise_window` seconds, over `lag` (0 until there is a step).
    fn noise_floor(&self) -> f32 {
        if self.live_noise <= 0.0 || self.seen <= self.lag {
            return 0.0;
        }
        let filled = (self.seen - self.lag).min(self.steps.len());
        let smallest = self.steps[..filled]
            .iter()
            .fold(f32::INFINITY, |a, &b| a.min(b));
        if smallest.is_finite() {
            self.live_noise * smallest / self.lag as f32
        } else {
            0.0
        }
    }
}

/// Starts of the rejected segments a [`Segmenter`] may still join: at most [`Held::SLOTS`],
/// the earliest kept (a long gesture in many pieces) and the most recent ones.
#[derive(Clone, Copy, Debug, Default)]
struct Held {
    starts: [i64; Held::SLOTS],
    len: usize,
    /// Last frame of the most recent rejected segment.
    end: Option<i64>,
}

impl Held {
    const SLOTS: usize = 3;

    /// Drops the starts that fail `ok`.
    fn keep(&mut self, ok: impl Fn(i64) -> bool) {
        let mut n = 0;
        for i in 0..self.len {
            if ok(self.starts[i]) {
                self.starts[n] = self.starts[i];
                n += 1;
            }
        }
        self.len = n;
        if n == 0 {
            self.end = None;
        }
    }

    /// The starts, the most recent first.
    fn newest_first(&self) -> impl Iterator<Item = i64> {
        let s = *self;
        (0..s.len).rev().map(move |i| s.starts[i])
    }

    /// Holds a rejected segment; when full, the middle one makes room.
    fn add(&mut self, start: i64, end: i64) {
        if self.len == Self::SLOTS {
            self.starts.copy_within(2.., 1);
            self.len -= 1;
        }
        self.starts[self.len] = start;
        self.len += 1;
        self.end = Some(end);
    }
}

/// The frame in `from..to` of `speeds` where the speed is lowest against the highest
/// speeds before and after it, when that is below `ratio` × both (a movement that slowed
/// down to a near stop and set off again); `peaks` holds at least `speeds.len()` values
/// of scratch.
fn deepest_dip(
    speeds: &[f32],
    from: usize,
    to: usize,
    ratio: f32,
    peaks: &mut [f32],
) -> Option<usize> {
    let to = to.min(speeds.len());
    if from >= to {
        return None;
    }
    // The highest speed from each frame on, so every frame's "after" costs nothing.
    let mut high = 0f32;
    for t in (from..speeds.len()).rev() {
        high = high.max(speeds[t]);
        peaks[t] = high;
    }
    let mut before = speeds[..from].iter().fold(0f32, |a, &b| a.max(b));
    let mut best: Option<(f32, usize)> = None;
    for t in from..to {
        let slower = before.min(peaks[t]);
        // Written as a product, so a frame with nothing faster around it is no dip.
        if speeds[t] < ratio * slower {
            let q = speeds[t] / slower;
            if best.is_none_or(|(b, _)| q < b) {
                best = Some((q, t));
            }
        }
        before = before.max(speeds[t]);
    }
    best.map(|(_, t)| t)
}

/// The 5th and 90th percentiles of the speeds over `lag` frames along `model`'s prototypes.
fn speed_quantiles(model: &Model, lag: usize) -> Option<(f32, f32)> {
    let curves = model.curves();
    let mut steps: Vec<f32> = model
        .clusters
        .iter()
        .flat_map(|g| {
            let p = &g.prototype;
            (lag..g.frames).map(move |t| {
                speed(
                    &p[t * curves..(t + 1) * curves],
                    &p[(t - lag) * curves..(t - lag + 1) * curves],
                    &model.weights,
                    lag,
                )
            })
        })
        .collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f32::total_cmp);
    let q = |q: usize| steps[(steps.len() - 1) * q / 100];
    Some((q(5), q(90)))
}

fn speed(now: &[f32], before: &[f32], weights: &[f32], lag: usize) -> f32 {
    let d: f32 = (0..weights.len())
        .map(|k| weights[k] * (now[k] - before[k]).abs())
        .sum();
    d / lag as f32
}

#[cfg(test)]
mod tests {
    use super::deepest_dip;

    #[test]
    fn a_lead_in_ends_where_the_speed_dips_between_two_movements() {
        // An even transition (speed 1), a near stop at frames 10–11, the gesture (speed 3).
        let mut s = vec![0.0; 4];
        s.extend([1.0; 6]);
        s.extend([0.2, 0.1]);
        s.extend([3.0; 20]);
        let mut scratch = vec![0.0; s.len()];
        assert_eq!(deepest_dip(&s, 2, s.len() / 2, 0.5, &mut scratch), Some(11));
        // Not deep enough against the slower side, or outside the frames looked at.
        assert_eq!(deepest_dip(&s, 2, s.len() / 2, 0.05, &mut scratch), None);
        assert_eq!(deepest_dip(&s, 2, 10, 0.5, &mut scratch), None);
        // Still frames before the movement are no dip either.
        assert_eq!(deepest_dip(&s, 1, 4, 0.5, &mut scratch), None);
        // One movement that only slows a little: no lead-in.
        let even: Vec<f32> = (0..30)
            .map(|t| 2.0 + 0.5 * (t as f32 * 0.5).sin())
            .collect();
        assert_eq!(deepest_dip(&even, 2, 15, 0.5, &mut scratch), None);
    }
}
