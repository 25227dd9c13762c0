//! What an `mw_recognizer *` points to: the stream `serve` runs for one performer
//! (`motionwarp::spotter::PerformerStream`: the same feed in front, with channel mapping by
//! name and duplicate/late/restart handling, the same resampling of a sender at another
//! rate, the same spotter, events in the sender's numbering), in safe Rust. `lib.rs` only
//! turns C arguments into these calls.

use crate::error::Failure;
use mw::model::Model;
use mw::recognizer::Event;
use mw::spotter::{PerformerStream, Spotter, Spotting};
use mw::stream::DropReason;
use std::collections::VecDeque;
use std::ffi::CString;
use std::path::Path;

/// Events a restart may release at once (a flush emits the last round's and the pending
/// one); they wait here and come out of the following calls, so no call returns more than one.
const QUEUE: usize = 16;

/// A recogniser for one performer (opaque to C). Open one per tracked player.
#[allow(non_camel_case_types)]
pub struct mw_recognizer {
    /// Feed, rate change, spotter and numbering, as `serve` has them per performer.
    stream: PerformerStream<Spotter>,
    /// The sender's channel order, once declared (kept to rebuild the feed after a take).
    declared: Option<Vec<String>>,
    /// The model's channel names, NUL-terminated for `mw_channel_name`.
    names: Vec<CString>,
    frame_time: f32,
    /// Events released by a restart, not yet returned.
    queue: VecDeque<Event>,
    /// Set while a call runs: still set afterwards means that call panicked midway.
    pub(crate) busy: bool,
}

impl mw_recognizer {
    /// Loads the model at `path` and builds its spotter; the model's own errors (missing
    /// file, bad JSON, failed validation) name the file.
    pub(crate) fn open(path: &Path, how: &Spotting) -> Result<Self, Failure> {
        let model = Model::load(path).map_err(|e| Failure::Message(format!("mw_open: {e}")))?;
        let rec = Spotter::new(&model, how)
            .map_err(|e| Failure::Message(format!("mw_open: {}: {e}", path.display())))?;
        let names = model
            .channels
            .iter()
            .map(|c| CString::new(c.as_str()))
            .collect::<Result<_, _>>()
            .map_err(|_| {
                Failure::Message(format!(
                    "mw_open: {}: a channel name holds a NUL byte",
                    path.display()
                ))
            })?;
        Ok(mw_recognizer {
            stream: PerformerStream::new(&model.channels, model.frame_time, rec),
            declared: None,
            names,
            frame_time: model.frame_time,
            queue: VecDeque::with_capacity(QUEUE),
            busy: false,
        })
    }

    /// The model's raw channels, in the order a frame holds them without a declaration.
    pub(crate) fn names(&self) -> &[CString] {
        &self.names
    }

    /// Seconds per frame the model was trained at.
    pub(crate) fn frame_time(&self) -> f32 {
        self.frame_time
    }

    /// Rounds skipped because a budget could not keep up (see `RecognizerConfig::budget`;
    /// 0 with segments).
    pub(crate) fn dropped_rounds(&self) -> u64 {
        self.stream.spotter().dropped_rounds()
    }

    /// Declares the sender's channel order (as `/mocap/skeleton` does for `serve`); returns
    /// how many of the model's channels it lacks (they read 0). A different order ends the
    /// current take, as in `serve`. A declaration lacking more than
    /// `motionwarp::stream::MAX_MISSING_SHARE` of the model's channels is refused (the
    /// message names the missing joints), and frames are refused until a usable one comes.
    pub(crate) fn declare(&mut self, channels: Vec<String>) -> Result<usize, Failure> {
        let queue = &mut self.queue;
        self.stream.skeleton(&channels, &mut |e| enqueue(queue, e));
        let feed = self.stream.feed();
        if let Err(u) = mw::stream::check_skeleton(&channels, feed.wanted()) {
            self.declared = Some(channels);
            return Err(Failure::Message(format!("mw_set_channels: {u}")));
        }
        self.declared = Some(channels);
        let feed = self.stream.feed();
        Ok(feed.mapping().map_or(0, |m| m.missing(feed.wanted()).len()))
    }

    /// Declares the rate the sender's frames come at (as `/mocap/rate` does for `serve`;
    /// `None`: the model's); a different rate ends the current take. Whether frames are
    /// resampled to the model's rate from now on.
    pub(crate) fn set_rate(&mut self, fps: Option<f32>) -> bool {
        let queue = &mut self.queue;
        self.stream.set_rate(fps, &mut |e| enqueue(queue, e));
        self.stream.resampled()
    }

    /// Takes one frame; at most one event comes out (others wait for the next calls).
    /// Duplicate and late frames are dropped (`Ok(None)`), as `serve` drops them.
    pub(crate) fn push(&mut self, frame: &[f32], index: i64) -> Result<Option<Event>, Failure> {
        if let Some((i, &x)) = frame.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(Failure::NotFinite(i, x));
        }
        let queue = &mut self.queue;
        match self
            .stream
            .push(Some(index), frame, &mut |e| enqueue(queue, e))
        {
            Ok(_) => {}
            Err(DropReason::NoSkeleton) => {
                return Err(Failure::Width {
                    got: frame.len(),
                    want: self.names.len(),
                    declared: false,
                })
            }
            Err(DropReason::WrongWidth) => {
                return Err(Failure::Width {
                    got: frame.len(),
                    want: self.declared.as_ref().map_or(0, Vec::len),
                    declared: true,
                })
            }
            Err(DropReason::UnusableSkeleton) => return Err(Failure::Refused),
            // Dropped, as `serve` drops them; an event already queued still comes out.
            Err(DropReason::Late | DropReason::Duplicate) => {}
        }
        Ok(self.queue.pop_front())
    }

    /// Ends the take: the next pending event, or `None` once none is left — then the
    /// recogniser starts afresh, and the next frame may carry any index.
    pub(crate) fn flush(&mut self) -> Option<Event> {
        if let Some(e) = self.queue.pop_front() {
            return Some(e);
        }
        let e = self.stream.flush();
        if e.is_none() {
            self.stream.new_take();
        }
        e
    }
}

/// Queues without growing: the queue's capacity is reserved at construction (a flush releases
/// at most two events, and every call takes one out, so it never fills in practice).
fn enqueue(q: &mut VecDeque<Event>, e: Event) {
    if q.len() < q.capacity() {
        q.push_back(e);
    }
}
