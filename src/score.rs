//! Scoring spotted events against the truth of a labelled stream.
//!
//! Two rules. [`score`] (overlap): an event is right when it has the label of a truth
//! occurrence it overlaps by a given fraction. [`score_stream`] (midpoint, what the
//! spotting figures in the docs use): an event is right when it has the clip's label and
//! the midpoint of its span lies inside the clip widened by a tolerance; a second event on
//! the same clip is a false positive, so a gesture spotted in pieces costs precision.
//! Delays run from the clip's last frame to the frame at which the event was emitted, in
//! stream time (what a user sees live).

/// A true gesture occurrence: label and inclusive frame span.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    /// The class label.
    pub label: String,
    /// First frame.
    pub start: i64,
    /// Last frame.
    pub end: i64,
}

/// A spotted event, reduced to what scoring needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Spotted {
    /// The class label.
    pub label: String,
    /// First frame.
    pub start: i64,
    /// Last frame.
    pub end: i64,
    /// Frame at which it was emitted.
    pub emitted: i64,
}

impl From<&crate::recognizer::Event> for Spotted {
    fn from(e: &crate::recognizer::Event) -> Self {
        Spotted {
            label: e.label.to_string(),
            start: e.start_frame,
            end: e.end_frame,
            emitted: e.emitted_frame,
        }
    }
}

/// Event precision, recall and delay.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SpotScore {
    /// Events that matched a truth occurrence.
    pub true_positives: usize,
    /// Events emitted.
    pub events: usize,
    /// Truth occurrences.
    pub truths: usize,
    /// true positives / events (1 when no events).
    pub precision: f64,
    /// true positives / truths (1 when no truths).
    pub recall: f64,
    /// Mean of (emitted frame − truth end frame) over the true positives, in frames.
    pub mean_delay_frames: f64,
    /// Largest such delay, in frames.
    pub max_delay_frames: i64,
    /// Mean |start error| + |end error| / 2 of the true positives, in frames.
    pub mean_span_error_frames: f64,
}

/// Matches events to truths greedily in time order: an event is a true positive when it has
/// the label of a not yet matched truth occurrence whose span it overlaps by at least
/// `min_overlap` of the truth's length (intersection over the truth span).
pub fn score(events: &[Spotted], truth: &[Truth], min_overlap: f64) -> SpotScore {
    let mut used = vec![false; truth.len()];
    let (mut tp, mut delay, mut max_delay, mut span_err) = (0usize, 0f64, 0i64, 0f64);
    for e in events {
        let best = truth
            .iter()
            .enumerate()
            .filter(|(i, t)| !used[*i] && t.label == e.label)
            .map(|(i, t)| {
                let inter = (t.end.min(e.end) - t.start.max(e.start) + 1).max(0) as f64;
                (i, inter / (t.end - t.start + 1).max(1) as f64)
            })
            .filter(|&(_, o)| o >= min_overlap)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, _)) = best {
            used[i] = true;
            tp += 1;
            let d = e.emitted - truth[i].end;
            delay += d as f64;
            max_delay = max_delay.max(d);
            span_err +=
                ((e.start - truth[i].start).abs() + (e.end - truth[i].end).abs()) as f64 / 2.0;
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    SpotScore {
        true_positives: tp,
        events: events.len(),
        truths: truth.len(),
        precision: ratio(tp, events.len()),
        recall: ratio(tp, truth.len()),
        mean_delay_frames: if tp == 0 { 0.0 } else { delay / tp as f64 },
        max_delay_frames: max_delay,
        mean_span_error_frames: if tp == 0 { 0.0 } else { span_err / tp as f64 },
    }
}

/// Event figures of one stream under the midpoint rule ([`score_stream`]).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StreamScore {
    /// Events emitted.
    pub events: usize,
    /// Clips in the stream.
    pub truths: usize,
    /// Events that were the first right event of their clip.
    pub true_positives: usize,
    /// Delays of the true positives (emitted frame − the clip's last frame), in frames.
    pub delays: Vec<i64>,
}

impl StreamScore {
    /// Adds another stream's figures (pooling folds or performers).
    pub fn merge(&mut self, o: &StreamScore) {
        self.events += o.events;
        self.truths += o.truths;
        self.true_positives += o.true_positives;
        self.delays.extend_from_slice(&o.delays);
    }

    /// true positives / events (1 when there are no events).
    pub fn precision(&self) -> f64 {
        ratio(self.true_positives, self.events)
    }

    /// true positives / clips (1 when there are no clips).
    pub fn recall(&self) -> f64 {
        ratio(self.true_positives, self.truths)
    }

    /// Harmonic mean of precision and recall (0 when both are 0).
    pub fn f1(&self) -> f64 {
        let (p, r) = (self.precision(), self.recall());
        if p + r == 0.0 {
            0.0
        } else {
            2.0 * p * r / (p + r)
        }
    }

    /// The `q` quantile (0..=1, nearest rank) of the delays in frames; `None` without true
    /// positives.
    pub fn delay_quantile(&self, q: f64) -> Option<i64> {
        if self.delays.is_empty() {
            return None;
        }
        let mut d = self.delays.clone();
        d.sort_unstable();
        let i = ((q.clamp(0.0, 1.0) * d.len() as f64).ceil() as usize).clamp(1, d.len()) - 1;
        Some(d[i])
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        1.0
    } else {
        a as f64 / b as f64
    }
}

/// What [`judge_stream`] says of one event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Judged {
    /// The clip the midpoint of the event's span falls in (widened by the tolerance; the
    /// nearer one where two overlap), `None` in a rest.
    pub clip: Option<usize>,
    /// Whether the event is a true positive: that clip's label, and its first such event.
    pub right: bool,
}

/// Judges each of `events` (in emission order) against the clips of a stream: an event is
/// right when the midpoint of its span lies inside a clip widened by `tolerance` frames on
/// each side, it has that clip's label, and it is the first such event of the clip. Every
/// other event (a second piece of a clip, a label in a rest, a wrong class) is wrong. When
/// widened clips overlap, the midpoint belongs to the nearer clip.
pub fn judge_stream(events: &[Spotted], truth: &[Truth], tolerance: i64) -> Vec<Judged> {
    let mut used = vec![false; truth.len()];
    events
        .iter()
        .map(|e| {
            // Twice the midpoint, so integer spans need no rounding.
            let mid2 = e.start + e.end;
            let distance = |t: &Truth| {
                let (lo, hi) = (2 * t.start, 2 * t.end);
                if mid2 < lo {
                    lo - mid2
                } else if mid2 > hi {
                    mid2 - hi
                } else {
                    0
                }
            };
            let clip = truth
                .iter()
                .enumerate()
                .filter(|(_, t)| distance(t) <= 2 * tolerance)
                .min_by_key(|(_, t)| distance(t))
                .map(|(i, _)| i);
            let right = clip.is_some_and(|i| truth[i].label == e.label && !used[i]);
            if let (true, Some(i)) = (right, clip) {
                used[i] = true;
            }
            Judged { clip, right }
        })
        .collect()
}

/// Scores `events` against the clips of a stream by [`judge_stream`]'s rule: precision
/// over the events, recall over the clips, the delays of the right events.
pub fn score_stream(events: &[Spotted], truth: &[Truth], tolerance: i64) -> StreamScore {
    let mut s = StreamScore {
        events: events.len(),
        truths: truth.len(),
        ..Default::default()
    };
    for (e, j) in events.iter().zip(judge_stream(events, truth, tolerance)) {
        if let (true, Some(i)) = (j.right, j.clip) {
            s.true_positives += 1;
            s.delays.push(e.emitted - truth[i].end);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(label: &str, start: i64, end: i64, emitted: i64) -> Spotted {
        Spotted {
            label: label.into(),
            start,
            end,
            emitted,
        }
    }

    fn truth() -> Vec<Truth> {
        vec![
            Truth {
                label: "wave".into(),
                start: 100,
                end: 299,
            },
            Truth {
                label: "raise".into(),
                start: 400,
                end: 459,
            },
        ]
    }

    #[test]
    fn pieces_and_rests_are_false_positives_and_delays_are_counted_from_the_clip_end() {
        let events = [
            ev("raise", 110, 150, 160), // a piece of the wave, taken for a raise: wrong label
            ev("wave", 120, 300, 305),  // the wave: right, 6 frames late
            ev("wave", 200, 290, 310),  // the wave again: a duplicate
            ev("raise", 330, 350, 355), // in the rest, 60 frames from the raise's start
            ev("raise", 380, 420, 470), // midpoint 400: inside the raise, 11 frames late
        ];
        let s = score_stream(&events, &truth(), 15);
        assert_eq!((s.events, s.truths, s.true_positives), (5, 2, 2));
        assert_eq!(s.delays, vec![6, 11]);
        assert!((s.precision() - 0.4).abs() < 1e-12);
        assert_eq!(s.recall(), 1.0);
        assert!((s.f1() - 2.0 * 0.4 / 1.4).abs() < 1e-12);
        assert_eq!(s.delay_quantile(0.5), Some(6));
        assert_eq!(s.delay_quantile(0.9), Some(11));
        let right: Vec<(Option<usize>, bool)> = judge_stream(&events, &truth(), 15)
            .iter()
            .map(|j| (j.clip, j.right))
            .collect();
        assert_eq!(
            right,
            [
                (Some(0), false),
                (Some(0), true),
                (Some(0), false),
                (None, false),
                (Some(1), true)
            ]
        );
    }

    #[test]
    fn the_tolerance_widens_a_clip_and_the_nearer_clip_wins() {
        let t = truth();
        // Midpoint 314: 15 frames after the wave's end (299), still inside.
        assert_eq!(
            score_stream(&[ev("wave", 300, 328, 330)], &t, 15).true_positives,
            1
        );
        // Midpoint 314.5: just outside.
        assert_eq!(
            score_stream(&[ev("wave", 301, 328, 331)], &t, 15).true_positives,
            0
        );
        // Midpoint 375, inside both widened clips (tolerance 80): the nearer one, the
        // raise, decides, and the label is wrong for it.
        let near = [ev("wave", 360, 390, 395)];
        assert_eq!(score_stream(&near, &t, 80).true_positives, 0);
        let mut pooled = score_stream(&near, &t, 80);
        pooled.merge(&score_stream(&[ev("raise", 400, 450, 470)], &t, 15));
        assert_eq!(
            (pooled.events, pooled.truths, pooled.true_positives),
            (2, 4, 1)
        );
        assert_eq!(StreamScore::default().delay_quantile(0.5), None);
    }
}
