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

use crate::model::Model;
use crate::recognizer::{Event, ModelClassifier, Recognizer, RecognizerConfig};
use crate::segment::{SegmentConfig, Segmenter};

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

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/default.json");
        Model::load(std::path::Path::new(path)).expect("the shipped model loads")
    }

    /// What a stop asks.
    fn pending(s: &Spotter) -> bool {
        s.pending()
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
}
