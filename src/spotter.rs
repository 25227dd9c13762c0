//! The embeddable spotter: one performer's stream in, label events out, spotted exactly as
//! `motionwarp serve` spots by default.
//!
//! A [`Spotter`] is what a game (or any program without the daemon) owns per tracked
//! player. Its default, [`Spotting::default`], is the daemon's: whole movements cut at
//! rests ([`crate::segment::Segmenter`]) and accepted by the model's learned rule. Sliding
//! windows ([`crate::recognizer::Recognizer`]) stay selectable with [`Spotting::Windows`]:
//! they spot gestures that follow each other without rest, and only they take a per-push
//! work budget ([`crate::recognizer::RecognizerConfig::budget`]).
//!
//! Both ways push without allocating after construction, and [`Spotter::another`] makes the
//! spotter of a further player sharing the model's read-only data, as the daemon does for
//! each performer. Events have one shape ([`Event`]) whichever way cuts the stream. Frames
//! are raw channels in `model.channels` order at the model's frame time; a
//! [`crate::stream::Feed`] in front maps a skeleton's own channel order by name, as the
//! daemon and the C ABI do. Pure: no I/O, no threads.
//!
//! [`PerformerStream`] is that whole path for one sender, as `serve` runs it per performer
//! and the C ABI per handle: the feed, a [`StreamRetimer`] when the sender's rate is not the
//! model's, the spotter behind them (any [`Spot`]), and events numbered in the sender's
//! frames.

use crate::model::Model;
use crate::recognizer::{Event, ModelClassifier, Recognizer, RecognizerConfig, WindowClassifier};
use crate::retime::{self, StreamRetimer};
use crate::segment::{SegmentConfig, Segmenter};
use crate::stream::{DropReason, Feed, SkeletonChange};

/// How a stream is cut into candidates.
#[derive(Clone, Debug, PartialEq)]
pub enum Spotting {
    /// Sliding windows ([`Recognizer`]): gestures may follow each other without rest.
    Windows(RecognizerConfig),
    /// Whole movements between rests ([`Segmenter`]).
    Segments(SegmentConfig),
}

impl Default for Spotting {
    /// Whole movements, cut at rests (a quick test for sharp stops, a steady one under
    /// sensor noise) and accepted by the model's learned rule: on held-out styles of real
    /// capture it beats sliding windows with rests of 1.5 s and of 0.3 s alike
    /// (`docs/spotting.md`). What `serve`, `demo`, `eval --stream`, the C ABI and
    /// [`Spotter::new`] use unless told.
    fn default() -> Self {
        Spotting::Segments(SegmentConfig::default())
    }
}

impl Spotting {
    /// `"segments"` or `"windows"`, as `--spotting` names them.
    pub fn name(&self) -> &'static str {
        match self {
            Spotting::Windows(_) => "windows",
            Spotting::Segments(_) => "segments",
        }
    }
}

/// One performer's spotter on a model, cut as its [`Spotting`] says. See the
/// [module docs](self).
pub struct Spotter {
    how: How,
}

enum How {
    Windows(Box<Recognizer<ModelClassifier>>),
    Segments(Box<Segmenter>),
}

impl std::fmt::Debug for Spotter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.how {
            How::Windows(r) => f
                .debug_struct("Spotter")
                .field("spotting", &"windows")
                .field("timing", &r.timing())
                .finish(),
            How::Segments(s) => f
                .debug_struct("Spotter")
                .field("spotting", &"segments")
                .field("segmenter", s)
                .finish(),
        }
    }
}

impl Spotter {
    /// A spotter for one performer on `model` (frames in `model.channels` order, at the
    /// model's frame time), or what is wrong with the model. Allocates: build it before the
    /// real-time loop.
    pub fn new(model: &Model, how: &Spotting) -> Result<Self, String> {
        Ok(Spotter {
            how: match how {
                Spotting::Windows(c) => How::Windows(Box::new(Recognizer::new(model, c)?)),
                Spotting::Segments(c) => How::Segments(Box::new(Segmenter::new(model, c)?)),
            },
        })
    }

    /// A fresh spotter for another performer with this one's model and configuration,
    /// sharing the model's read-only data ([`Recognizer::another`], [`Segmenter::another`]):
    /// a join classifies nothing and only allocates the performer's own buffers.
    pub fn another(&self) -> Self {
        Spotter {
            how: match &self.how {
                How::Windows(r) => How::Windows(Box::new(r.another())),
                How::Segments(s) => How::Segments(Box::new(s.another())),
            },
        }
    }

    /// Pushes the next frame (numbered one after the previous).
    pub fn push(&mut self, frame: &[f32]) -> Option<Event> {
        match &mut self.how {
            How::Windows(r) => r.push(frame),
            How::Segments(s) => s.push(frame),
        }
    }

    /// Pushes a frame carrying the sender's frame index (model channel order) and returns
    /// the event decided at this frame, if any. Indices at or before the newest are
    /// ignored; a gap longer than 0.25 s ends what was pending and starts afresh.
    /// Allocates nothing.
    ///
    /// # Panics
    /// When `frame.len()` differs from the model's channel count.
    pub fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        match &mut self.how {
            How::Windows(r) => r.push_indexed(frame, index),
            How::Segments(s) => s.push_indexed(frame, index),
        }
    }

    /// Ends the stream (end of a take, the player left, frames stopped): decides what is
    /// pending. Call it until it returns `None`; then [`Spotter::reset`] before a new take.
    pub fn flush(&mut self) -> Option<Event> {
        match &mut self.how {
            How::Windows(r) => r.flush(),
            How::Segments(s) => s.flush(),
        }
    }

    /// Whether [`Spotter::flush`] has anything to decide: an open movement
    /// ([`Segmenter::pending`]) or a round or event still to come
    /// ([`Recognizer::pending`]). A performer standing still has nothing, so a stop that
    /// runs out of time does not count it as dropped.
    pub fn pending(&self) -> bool {
        match &self.how {
            How::Windows(r) => r.pending(),
            How::Segments(s) => s.pending(),
        }
    }

    /// Forgets the stream (a new take, a new skeleton); nothing pending is emitted.
    pub fn reset(&mut self) {
        match &mut self.how {
            How::Windows(r) => r.reset(),
            How::Segments(s) => s.reset(),
        }
    }

    /// Classifications run so far (rounds of windows, or segments) and the duration of the
    /// last one in µs.
    pub fn rounds(&self) -> (u64, u32) {
        match &self.how {
            How::Windows(r) => (r.rounds(), r.last_round_us()),
            How::Segments(s) => s.rounds(),
        }
    }

    /// Rounds a per-push budget had to drop ([`Recognizer::dropped_rounds`]); 0 for
    /// segments, which take no budget.
    pub fn dropped_rounds(&self) -> u64 {
        match &self.how {
            How::Windows(r) => r.dropped_rounds(),
            How::Segments(_) => 0,
        }
    }

    /// The sliding-window recogniser, when this spotter uses windows.
    pub fn windows(&self) -> Option<&Recognizer<ModelClassifier>> {
        match &self.how {
            How::Windows(r) => Some(r),
            How::Segments(_) => None,
        }
    }

    /// The segmenter, when this spotter cuts at rests.
    pub fn segments(&self) -> Option<&Segmenter> {
        match &self.how {
            How::Segments(s) => Some(s),
            How::Windows(_) => None,
        }
    }
}

/// A per-performer spotter as a [`PerformerStream`] (and the daemon, as
/// `daemon::Spotter`) drives it: the object-safe view of a [`Spotter`], a [`Recognizer`] or a
/// [`Segmenter`], so a stream serves any [`WindowClassifier`].
pub trait Spot: Send {
    /// See [`Recognizer::push_indexed`].
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event>;
    /// See [`Recognizer::flush`] (call until `None`).
    fn flush(&mut self) -> Option<Event>;
    /// See [`Recognizer::reset`].
    fn reset(&mut self);
    /// Classification rounds run so far and the duration of the last one in µs.
    fn rounds(&self) -> (u64, u32);
    /// Whether [`Spot::flush`] has anything to decide (a stop flushes only those, and
    /// counts the ones it had no time for). `true` unless the spotter knows better.
    fn pending(&self) -> bool {
        true
    }
}

impl<C: WindowClassifier + Send> Spot for Recognizer<C> {
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        Recognizer::push_indexed(self, frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        Recognizer::flush(self)
    }
    fn reset(&mut self) {
        Recognizer::reset(self)
    }
    fn rounds(&self) -> (u64, u32) {
        (Recognizer::rounds(self), self.last_round_us())
    }
    fn pending(&self) -> bool {
        Recognizer::pending(self)
    }
}

impl Spot for Segmenter {
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        Segmenter::push_indexed(self, frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        Segmenter::flush(self)
    }
    fn reset(&mut self) {
        Segmenter::reset(self)
    }
    fn rounds(&self) -> (u64, u32) {
        Segmenter::rounds(self)
    }
    fn pending(&self) -> bool {
        Segmenter::pending(self)
    }
}

impl Spot for Spotter {
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        Spotter::push_indexed(self, frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        Spotter::flush(self)
    }
    fn reset(&mut self) {
        Spotter::reset(self)
    }
    fn rounds(&self) -> (u64, u32) {
        Spotter::rounds(self)
    }
    fn pending(&self) -> bool {
        Spotter::pending(self)
    }
}

/// The daemon's spotters, one per performer whatever their type.
impl Spot for Box<dyn Spot> {
    fn push_indexed(&mut self, frame: &[f32], index: i64) -> Option<Event> {
        (**self).push_indexed(frame, index)
    }
    fn flush(&mut self) -> Option<Event> {
        (**self).flush()
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn rounds(&self) -> (u64, u32) {
        (**self).rounds()
    }
    fn pending(&self) -> bool {
        (**self).pending()
    }
}

/// One performer's stream as `serve` reads it, from the sender's frames to events in the
/// sender's numbering: the [`Feed`] (channels mapped by name, positions scaled; late and
/// duplicate frames dropped, a restarted sender detected), a [`StreamRetimer`] when the
/// sender's declared rate is not the model's (frames resampled to the model's rate, event
/// frames mapped back to the sender's), and the spotter `S` behind them. The daemon keeps one
/// per performer, the C ABI one per handle.
///
/// A change that breaks the stream (another skeleton, rate or position scale, a sender that
/// restarted) decides what was pending first: its events go to the `out` of the call, and
/// the spotter and retimer start afresh. [`PerformerStream::push`] allocates nothing.
pub struct PerformerStream<S = Spotter> {
    feed: Feed,
    spotter: S,
    /// Seconds per frame of the model.
    frame_time: f32,
    /// The rate the sender declared (`None`: the model's).
    fps: Option<f32>,
    /// Its frames turned to the model's rate, when it sends at another.
    retime: Option<StreamRetimer>,
}

impl<S: std::fmt::Debug> std::fmt::Debug for PerformerStream<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PerformerStream")
            .field("spotter", &self.spotter)
            .field("frame_time", &self.frame_time)
            .field("fps", &self.fps)
            .field("resampled", &self.retime.is_some())
            .finish()
    }
}

impl<S: Spot> PerformerStream<S> {
    /// The stream of a sender into `spotter`, for a model of the raw channels `channels`
    /// at `frame_time` seconds per frame; frames at the model's rate and positions in its
    /// unit until told otherwise. Allocates.
    pub fn new(channels: &[String], frame_time: f32, spotter: S) -> Self {
        PerformerStream {
            feed: Feed::new(channels),
            spotter,
            frame_time,
            fps: None,
            retime: None,
        }
    }

    /// The same, for a sender that sends `fps` frames a second (`None`: the model's rate),
    /// before its first frame (`serve --input-fps`).
    pub fn with_rate(mut self, fps: Option<f32>) -> Self {
        self.fps = fps;
        self.retime = retimer(self.feed.wanted(), self.frame_time, fps);
        self
    }

    /// The same, for a sender whose positions are multiplied by `scale`
    /// ([`Feed::set_position_scale`]), before its first frame.
    pub fn with_position_scale(mut self, scale: f32) -> Self {
        self.feed.set_position_scale(scale);
        self
    }

    /// The feed in front: the mapping of the declared channels, the position scale.
    pub fn feed(&self) -> &Feed {
        &self.feed
    }

    /// The spotter behind.
    pub fn spotter(&self) -> &S {
        &self.spotter
    }

    /// The rate the sender declared (`None`: the model's).
    pub fn rate(&self) -> Option<f32> {
        self.fps
    }

    /// Whether frames are resampled to the model's rate (the declared rate differs from it).
    pub fn resampled(&self) -> bool {
        self.retime.is_some()
    }

    /// Declares the sender's channel order ([`Feed::skeleton`]); a different mapping ends the
    /// take (its pending events go to `out`). Allocates.
    pub fn skeleton(&mut self, channels: &[String], out: &mut impl FnMut(Event)) -> SkeletonChange {
        let change = self.feed.skeleton(channels);
        if change.changed {
            self.restart(out);
        }
        change
    }

    /// Declares the rate the sender sends at, in frames per second (`None`: the model's); a
    /// different one ends the take (its pending events go to `out`) and its frames are
    /// resampled to the model's rate from then on. Whether the rate changed. Allocates when
    /// it does.
    ///
    /// # Panics
    /// When `fps` is not positive and finite.
    pub fn set_rate(&mut self, fps: Option<f32>, out: &mut impl FnMut(Event)) -> bool {
        if self.fps == fps {
            return false;
        }
        self.restart(out);
        self.fps = fps;
        self.retime = retimer(self.feed.wanted(), self.frame_time, fps);
        true
    }

    /// Multiplies the sender's positions by `scale` from the next frame on; a different scale
    /// ends the take first (positions jump at a unit change, so no candidate spans it; its
    /// pending events go to `out`). Whether the scale changed.
    pub fn set_position_scale(&mut self, scale: f32, out: &mut impl FnMut(Event)) -> bool {
        if self.feed.position_scale() == scale {
            return false;
        }
        self.restart(out);
        self.feed.set_position_scale(scale);
        true
    }

    /// Takes the sender's next frame (its index, `None` for senders that number nothing):
    /// mapped, resampled when the rate differs, spotted; the events it decides go to `out`
    /// in the sender's numbering. A frame the feed drops is its [`DropReason`]. Allocates
    /// nothing.
    pub fn push(
        &mut self,
        index: Option<i64>,
        values: &[f32],
        out: &mut impl FnMut(Event),
    ) -> Result<Taken, DropReason> {
        let a = self.feed.frame(index, values)?;
        let taken = Taken {
            index: a.index,
            missed: a.missed,
            restarted: a.restarted,
        };
        if a.restarted {
            restart(&mut self.spotter, &mut self.retime, out);
        }
        match &mut self.retime {
            None => {
                if let Some(e) = self.spotter.push_indexed(a.values, a.index) {
                    out(e);
                }
            }
            Some(r) => {
                r.push(a.values, a.index);
                while let Some((f, k)) = r.pop() {
                    if let Some(e) = self.spotter.push_indexed(f, k) {
                        out(sender_numbering(r, e));
                    }
                }
            }
        }
        Ok(taken)
    }

    /// The next event of what is pending ([`Spot::flush`]), in the sender's numbering; call
    /// until `None`. The stream goes on afterwards (a pause, not a new take).
    pub fn flush(&mut self) -> Option<Event> {
        let e = self.spotter.flush()?;
        Some(match &self.retime {
            Some(r) => sender_numbering(r, e),
            None => e,
        })
    }

    /// Decides what is pending (its events go to `out`) and starts the spotter and the
    /// retimer afresh, as a break in the stream does.
    pub fn restart(&mut self, out: &mut impl FnMut(Event)) {
        restart(&mut self.spotter, &mut self.retime, out);
    }

    /// Forgets the take without deciding anything ([`PerformerStream::flush`] it first):
    /// the spotter, the retimer and the feed's numbering start afresh, so the next frame may
    /// carry any index; the declared channels, rate and scale stay.
    pub fn new_take(&mut self) {
        self.spotter.reset();
        if let Some(r) = &mut self.retime {
            r.reset();
        }
        self.feed.new_take();
    }
}

/// What [`PerformerStream::push`] says of a frame it took.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Taken {
    /// The frame's index in the sender's numbering (the feed's own for senders that number
    /// nothing).
    pub index: i64,
    /// Frames the sender numbered since the last one taken that never came
    /// ([`crate::stream::Accepted::missed`]).
    pub missed: u64,
    /// The stream restarted before it (what was pending was decided first).
    pub restarted: bool,
}

/// [`PerformerStream::restart`] on its parts (while its feed lends out a frame).
fn restart<S: Spot>(
    spotter: &mut S,
    retime: &mut Option<StreamRetimer>,
    out: &mut impl FnMut(Event),
) {
    while let Some(e) = spotter.flush() {
        out(match retime {
            Some(r) => sender_numbering(r, e),
            None => e,
        });
    }
    spotter.reset();
    if let Some(r) = retime {
        r.reset();
    }
}

/// An event of frames at the model's rate in the numbering of the sender's frames.
fn sender_numbering(r: &StreamRetimer, mut e: Event) -> Event {
    e.start_frame = r.to_sender(e.start_frame);
    e.end_frame = r.to_sender(e.end_frame);
    e.emitted_frame = r.to_sender(e.emitted_frame);
    e
}

/// The resampler of a sender at `fps` into a model of `channels` at `frame_time`, when that
/// is not the model's rate.
fn retimer(channels: &[String], frame_time: f32, fps: Option<f32>) -> Option<StreamRetimer> {
    let input = 1.0 / fps?;
    retime::rates_differ(input, frame_time).then(|| StreamRetimer::new(channels, input, frame_time))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/default.json");
        Model::load(std::path::Path::new(path)).expect("the shipped model loads")
    }

    /// What a stop asks, through the daemon's view of a spotter.
    fn pending(s: &Spotter) -> bool {
        Spot::pending(s)
    }

    #[test]
    fn pending_is_what_flush_would_decide_not_always_true() {
        let model = model();
        let still = vec![0.0f32; model.channels.len()];
        for how in [
            Spotting::default(),
            Spotting::Windows(RecognizerConfig::default()),
        ] {
            let mut s = Spotter::new(&model, &how).unwrap();
            assert!(!pending(&s), "{}: a fresh spotter has nothing", how.name());
            for i in 0..(3.0 / model.frame_time) as i64 {
                s.push_indexed(&still, i);
            }
            while s.flush().is_some() {}
            assert!(!pending(&s), "{}: nothing left after a flush", how.name());
            s.reset();
            assert!(!pending(&s), "{}: nothing after a reset", how.name());
        }
        // Windows owe a last round on the newest frame until it is run.
        let mut w = Spotter::new(&model, &Spotting::Windows(RecognizerConfig::default())).unwrap();
        w.push_indexed(&still, 0);
        assert!(pending(&w), "one frame in: the last round is owed");
        // A performer standing still has no open movement to decide.
        let mut g = Spotter::new(&model, &Spotting::default()).unwrap();
        for i in 0..(3.0 / model.frame_time) as i64 {
            g.push_indexed(&still, i);
        }
        assert!(!pending(&g), "standing still: nothing open");
    }

    /// One spotter's events for `m` through a [`PerformerStream`] declaring `fps`, with the
    /// compute time left out (it is a clock reading).
    fn streamed(model: &Model, m: &crate::motion::Motion, fps: Option<f32>) -> (bool, Vec<Event>) {
        let spotter = Spotter::new(model, &Spotting::default()).unwrap();
        let mut s = PerformerStream::new(&model.channels, model.frame_time, spotter).with_rate(fps);
        let mut out = Vec::new();
        let mut keep = |e: Event| out.push(Event { compute_us: 0, ..e });
        s.skeleton(&m.names, &mut keep);
        for t in 0..m.frames() {
            s.push(Some(t as i64), m.frame(t), &mut keep).unwrap();
        }
        while let Some(e) = s.flush() {
            keep(e);
        }
        (s.resampled(), out)
    }

    #[test]
    fn a_stream_at_120_fps_is_spotted_as_at_the_models_rate_in_its_own_numbering() {
        let model = model();
        let (take, _) = crate::synth::stream_data(&crate::synth::StreamConfig {
            gestures: 6,
            seed: 3,
            fps: 1.0 / model.frame_time,
            ..crate::synth::StreamConfig::default()
        });
        let at30 = take.full_motion();
        let at120 = crate::retime::resample(&at30, 1.0 / 120.0);
        let (resampled, want) = streamed(&model, &at30, None);
        assert!(!resampled && want.len() >= 3, "{want:?}");
        // The model's own rate declared: nothing to resample.
        assert_eq!(streamed(&model, &at30, Some(30.0)), (false, want.clone()));
        // Every fourth 120 fps frame is a 30 fps sample, which the retimer finds again: the
        // same events, bit for bit, at four times the frame numbers.
        let in_120: Vec<Event> = want
            .iter()
            .map(|e| Event {
                start_frame: 4 * e.start_frame,
                end_frame: 4 * e.end_frame,
                emitted_frame: 4 * e.emitted_frame,
                ..e.clone()
            })
            .collect();
        assert_eq!(
            streamed(&model, &at120, Some(120.0)),
            (true, in_120.clone())
        );
        // Undeclared, the 120 fps stream is a motion four times slower.
        assert_ne!(streamed(&model, &at120, None).1, in_120);
    }
}
