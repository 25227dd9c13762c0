//! The C view of a spotted gesture.

use mw::recognizer::Event;
use std::ffi::c_char;

/// Bytes of [`mw_event::label`], NUL included.
const LABEL: usize = 64;

/// One spotted gesture, filled by `mw_push` and `mw_flush`.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct mw_event {
    /// The class label, NUL-terminated (a longer label is cut at a UTF-8 character boundary).
    pub label: [c_char; 64],
    /// Frame index (the sender's numbering) of the gesture's first frame.
    pub start_frame: i64,
    /// Frame index of its last frame (inclusive).
    pub end_frame: i64,
    /// The classifier's log score of the best window (higher is better).
    pub score: f32,
    /// Frame index of the newest frame when the event was decided (latency: this minus
    /// `end_frame`).
    pub emitted_frame: i64,
}

impl mw_event {
    /// Copies `e` in; allocates nothing.
    pub(crate) fn write(out: &mut mw_event, e: &Event) {
        let bytes = e.label.as_bytes();
        let mut n = bytes.len().min(LABEL - 1);
        while !e.label.is_char_boundary(n) {
            n -= 1;
        }
        for (o, &b) in out.label.iter_mut().zip(&bytes[..n]) {
            *o = b as c_char;
        }
        out.label[n..].fill(0);
        out.start_frame = e.start_frame;
        out.end_frame = e.end_frame;
        out.score = e.score;
        out.emitted_frame = e.emitted_frame;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn event(label: &str) -> Event {
        Event {
            label: label.into(),
            cluster: 3,
            start_frame: -5,
            end_frame: 40,
            score: -1.25,
            emitted_frame: 52,
            compute_us: 9,
        }
    }

    #[test]
    fn labels_are_nul_terminated_and_cut_at_a_character_boundary() {
        let mut out = mw_event {
            label: [b'x' as c_char; 64],
            start_frame: 0,
            end_frame: 0,
            score: 0.0,
            emitted_frame: 0,
        };
        mw_event::write(&mut out, &event("wave"));
        let s = unsafe { CStr::from_ptr(out.label.as_ptr()) };
        assert_eq!(s.to_str().unwrap(), "wave");
        assert_eq!(
            (out.start_frame, out.end_frame, out.score, out.emitted_frame),
            (-5, 40, -1.25, 52)
        );
        // 62 ASCII bytes then a 2-byte character: it does not fit in 63 bytes.
        let long = format!("{}é", "a".repeat(62));
        mw_event::write(&mut out, &event(&long));
        let s = unsafe { CStr::from_ptr(out.label.as_ptr()) };
        assert_eq!(s.to_str().unwrap(), "a".repeat(62));
    }
}
