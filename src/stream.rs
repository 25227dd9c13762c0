//! Live frame streams: per-performer channel mapping, frame-index bookkeeping and the frame
//! ring the recogniser windows over. Pure and synchronous; the daemon feeds it from OSC.
//!
//! A sender declares its channels (`/mocap/skeleton`) in its own order; the model wants its own
//! channels in its own order. [`Feed`] maps one onto the other by name, follows skeleton changes,
//! and sorts out frames that cannot be used (no skeleton and the wrong value count, late,
//! duplicate) so the daemon can count them.

use std::fmt;

/// The last `capacity` frames of a stream, any suffix of which is one contiguous time-major
/// slice (what the classifier takes), with the sender's frame index of each.
///
/// Every frame is stored twice, at slot `w` and `w + capacity` of a doubled buffer, so the
/// newest `n` frames always sit side by side: the write costs two copies of one frame and a
/// window costs none. Allocates only in [`FrameRing::new`].
#[derive(Clone, Debug)]
pub struct FrameRing {
    channels: usize,
    capacity: usize,
    data: Vec<f32>,
    index: Vec<i64>,
    /// Slot of the newest frame.
    head: usize,
    len: usize,
}

impl FrameRing {
    /// A ring of `capacity` frames of `channels` values.
    ///
    /// # Panics
    /// When `channels` or `capacity` is zero.
    pub fn new(channels: usize, capacity: usize) -> Self {
        assert!(
            channels > 0 && capacity > 0,
            "an empty frame ring is useless"
        );
        FrameRing {
            channels,
            capacity,
            data: vec![0.0; 2 * capacity * channels],
            index: vec![0; capacity],
            head: capacity - 1,
            len: 0,
        }
    }

    /// Values per frame.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Most frames held.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Frames held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True before the first frame.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every frame (the buffers are kept).
    pub fn clear(&mut self) {
        self.len = 0;
        self.head = self.capacity - 1;
    }

    /// Appends one frame with its frame index, dropping the oldest when full.
    ///
    /// # Panics
    /// When `frame.len() != self.channels()`.
    pub fn push(&mut self, frame: &[f32], index: i64) {
        assert_eq!(frame.len(), self.channels, "frame width");
        self.head = (self.head + 1) % self.capacity;
        let c = self.channels;
        let a = self.head * c;
        let b = (self.head + self.capacity) * c;
        self.data[a..a + c].copy_from_slice(frame);
        self.data[b..b + c].copy_from_slice(frame);
        self.index[self.head] = index;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// The newest `n` frames, oldest first, time-major.
    ///
    /// # Panics
    /// When `n > self.len()`.
    pub fn last(&self, n: usize) -> &[f32] {
        assert!(n <= self.len, "asked for {n} frames of {}", self.len);
        let end = self.head + self.capacity + 1;
        &self.data[(end - n) * self.channels..end * self.channels]
    }

    /// The `n` frames ending `back` frames before the newest (`back = 0`: [`FrameRing::last`]).
    ///
    /// # Panics
    /// When `n + back > self.len()`.
    pub fn window(&self, n: usize, back: usize) -> &[f32] {
        assert!(
            n + back <= self.len,
            "asked for {n}+{back} frames of {}",
            self.len
        );
        let end = self.head + self.capacity + 1 - back;
        &self.data[(end - n) * self.channels..end * self.channels]
    }

    /// The newest frame.
    pub fn newest(&self) -> Option<&[f32]> {
        (self.len > 0).then(|| self.last(1))
    }

    /// The frame index of the frame `back` frames before the newest (0 = newest).
    pub fn index_back(&self, back: usize) -> Option<i64> {
        (back < self.len).then(|| self.index[(self.head + self.capacity - back) % self.capacity])
    }
}

/// Where each of the model's channels sits in a sender's frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mapping {
    /// For each model channel, its position in the sender's frame (`None`: the sender lacks it).
    pub source: Vec<Option<usize>>,
    /// Values per sender frame.
    pub width: usize,
}

impl Mapping {
    /// Maps `declared` (the sender's channel names) onto `wanted` (the model's) by name.
    pub fn new(declared: &[String], wanted: &[String]) -> Self {
        // Hashed: a skeleton message may name thousands of channels. The first of duplicate
        // names wins, as a linear search would pick it.
        let mut at: std::collections::HashMap<&str, usize> =
            std::collections::HashMap::with_capacity(declared.len());
        for (i, d) in declared.iter().enumerate() {
            at.entry(d.as_str()).or_insert(i);
        }
        let source = wanted.iter().map(|w| at.get(w.as_str()).copied()).collect();
        Mapping {
            source,
            width: declared.len(),
        }
    }

    /// The identity mapping for frames sent in the model's own order.
    pub fn identity(channels: usize) -> Self {
        Mapping {
            source: (0..channels).map(Some).collect(),
            width: channels,
        }
    }

    /// Model channels the sender does not declare.
    pub fn missing<'a>(&self, wanted: &'a [String]) -> Vec<&'a str> {
        self.source
            .iter()
            .zip(wanted)
            .filter(|(s, _)| s.is_none())
            .map(|(_, w)| w.as_str())
            .collect()
    }

    /// Reorders one sender frame into `out` (model order). A missing channel reads 0: the rest
    /// value of an Euler angle, so the remaining channels still classify.
    pub fn apply(&self, frame: &[f32], out: &mut [f32]) {
        for (o, s) in out.iter_mut().zip(&self.source) {
            *o = s.map_or(0.0, |i| frame[i]);
        }
    }
}

/// Why a frame was not taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// No skeleton declared yet and the value count differs from the model's channel count.
    NoSkeleton,
    /// The value count differs from the declared skeleton's channel count.
    WrongWidth,
    /// The frame index is older than one already taken.
    Late,
    /// The frame index equals the last one taken.
    Duplicate,
}

impl DropReason {
    /// Every reason, for counters.
    pub const ALL: [DropReason; 4] = [
        DropReason::NoSkeleton,
        DropReason::WrongWidth,
        DropReason::Late,
        DropReason::Duplicate,
    ];

    /// Stable short name for counters and logs.
    pub fn name(self) -> &'static str {
        match self {
            DropReason::NoSkeleton => "no_skeleton",
            DropReason::WrongWidth => "wrong_width",
            DropReason::Late => "late",
            DropReason::Duplicate => "duplicate",
        }
    }
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a skeleton declaration changed.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct SkeletonChange {
    /// The mapping differs from the previous one (the stream restarts).
    pub changed: bool,
    /// Model channels this sender lacks, reported on the first declaration that lacks them (and
    /// again only if the set changes), so a bridge repeating its skeleton does not flood the log.
    pub newly_missing: Option<Vec<String>>,
}

/// A frame index jump backwards larger than this many frames is a restarted sender (a bridge
/// restarted, a replay looped without continuing its counter), not a late packet: the stream
/// restarts instead of dropping everything until the old index is reached again.
pub const RESTART_JUMP: i64 = 256;

/// One performer's incoming stream: the mapping onto the model's channels and the index of the
/// last frame taken.
#[derive(Clone, Debug)]
pub struct Feed {
    wanted: Vec<String>,
    mapping: Option<Mapping>,
    declared: Vec<String>,
    reported_missing: Option<Vec<String>>,
    last_index: Option<i64>,
    next_auto: i64,
    out: Vec<f32>,
}

/// A frame accepted by [`Feed::frame`].
#[derive(Debug, PartialEq)]
pub struct Accepted<'a> {
    /// The frame's index (the sender's, or counted here for senders without one).
    pub index: i64,
    /// The values in the model's channel order.
    pub values: &'a [f32],
    /// The stream restarted before this frame (new skeleton or a sender restart): windows must
    /// not span the break.
    pub restarted: bool,
}

impl Feed {
    /// A feed for a model whose raw channels are `wanted`.
    pub fn new(wanted: &[String]) -> Self {
        Feed {
            wanted: wanted.to_vec(),
            mapping: None,
            declared: Vec::new(),
            reported_missing: None,
            last_index: None,
            next_auto: 0,
            out: vec![0.0; wanted.len()],
        }
    }

    /// The model channels this feed produces.
    pub fn wanted(&self) -> &[String] {
        &self.wanted
    }

    /// The current mapping, if a skeleton was declared.
    pub fn mapping(&self) -> Option<&Mapping> {
        self.mapping.as_ref()
    }

    /// Takes a skeleton declaration. Repeats of the same skeleton change nothing.
    pub fn skeleton(&mut self, channels: &[String]) -> SkeletonChange {
        if self.mapping.is_some() && self.declared == channels {
            return SkeletonChange::default();
        }
        let m = Mapping::new(channels, &self.wanted);
        let missing: Vec<String> = m
            .missing(&self.wanted)
            .into_iter()
            .map(String::from)
            .collect();
        let newly_missing = (!missing.is_empty()
            && self.reported_missing.as_ref() != Some(&missing))
        .then(|| missing.clone());
        if !missing.is_empty() {
            self.reported_missing = Some(missing);
        }
        let changed = self.mapping.as_ref() != Some(&m);
        self.declared = channels.to_vec();
        self.mapping = Some(m);
        if changed {
            self.last_index = None;
        }
        SkeletonChange {
            changed,
            newly_missing,
        }
    }

    /// Takes one frame; `index` is `None` for senders that number nothing (`/wek/inputs`).
    pub fn frame(
        &mut self,
        index: Option<i64>,
        values: &[f32],
    ) -> Result<Accepted<'_>, DropReason> {
        let identity;
        let mapping = match &self.mapping {
            Some(m) if m.width == values.len() => m,
            Some(_) => return Err(DropReason::WrongWidth),
            None if values.len() == self.wanted.len() => {
                identity = Mapping::identity(0);
                &identity
            }
            None => return Err(DropReason::NoSkeleton),
        };
        let index = index.unwrap_or(self.next_auto);
        let mut restarted = false;
        if let Some(last) = self.last_index {
            if index == last {
                return Err(DropReason::Duplicate);
            }
            if index < last {
                if last.saturating_sub(index) <= RESTART_JUMP {
                    return Err(DropReason::Late);
                }
                restarted = true;
            }
        }
        if mapping.source.is_empty() {
            self.out.copy_from_slice(values);
        } else {
            mapping.apply(values, &mut self.out);
        }
        self.last_index = Some(index);
        self.next_auto = index.saturating_add(1);
        Ok(Accepted {
            index,
            values: &self.out,
            restarted,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn ring_suffixes_are_contiguous_and_ordered() {
        let mut r = FrameRing::new(2, 3);
        assert!(r.is_empty());
        for t in 0..5 {
            r.push(&[t as f32, -(t as f32)], 100 + t);
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.last(3), &[2.0, -2.0, 3.0, -3.0, 4.0, -4.0]);
        assert_eq!(r.last(1), &[4.0, -4.0]);
        assert_eq!(r.window(2, 1), &[2.0, -2.0, 3.0, -3.0]);
        assert_eq!(r.index_back(0), Some(104));
        assert_eq!(r.index_back(2), Some(102));
        assert_eq!(r.index_back(3), None);
        r.clear();
        assert_eq!(r.len(), 0);
        r.push(&[9.0, 9.0], 7);
        assert_eq!(r.last(1), &[9.0, 9.0]);
    }

    #[test]
    fn mapping_by_name_with_missing_channels() {
        let wanted = s(&["A.X", "B.Y", "C.Z"]);
        let m = Mapping::new(&s(&["B.Y", "Q.Q", "A.X"]), &wanted);
        assert_eq!(m.missing(&wanted), vec!["C.Z"]);
        let mut out = [0.0; 3];
        m.apply(&[2.0, 99.0, 1.0], &mut out);
        assert_eq!(out, [1.0, 2.0, 0.0]);
    }

    #[test]
    fn feed_without_skeleton_takes_model_width_only() {
        let mut f = Feed::new(&s(&["A.X", "B.Y"]));
        assert_eq!(
            f.frame(Some(0), &[1.0]).unwrap_err(),
            DropReason::NoSkeleton
        );
        let a = f.frame(Some(0), &[1.0, 2.0]).unwrap();
        assert_eq!((a.index, a.values), (0, &[1.0, 2.0][..]));
        // wek-style frames are numbered by the feed
        assert_eq!(f.frame(None, &[1.0, 2.0]).unwrap().index, 1);
    }

    #[test]
    fn feed_drops_late_and_duplicate_and_follows_restarts() {
        let mut f = Feed::new(&s(&["A.X"]));
        let ch = f.skeleton(&s(&["Z.Z", "A.X"]));
        assert!(ch.changed && ch.newly_missing.is_none());
        assert_eq!(f.frame(Some(10), &[0.0, 5.0]).unwrap().values, &[5.0]);
        assert_eq!(
            f.frame(Some(10), &[0.0, 5.0]).unwrap_err(),
            DropReason::Duplicate
        );
        assert_eq!(f.frame(Some(9), &[0.0, 5.0]).unwrap_err(), DropReason::Late);
        assert_eq!(
            f.frame(Some(11), &[5.0]).unwrap_err(),
            DropReason::WrongWidth
        );
        let gap = f.frame(Some(15), &[0.0, 6.0]).unwrap();
        assert!(!gap.restarted && gap.index == 15);
        let r = f.frame(Some(15 - RESTART_JUMP - 1), &[0.0, 6.0]).unwrap();
        assert!(r.restarted);
    }

    #[test]
    fn missing_channels_reported_once_and_repeats_change_nothing() {
        let mut f = Feed::new(&s(&["A.X", "B.Y"]));
        let first = f.skeleton(&s(&["A.X"]));
        assert_eq!(first.newly_missing, Some(s(&["B.Y"])));
        assert!(first.changed);
        assert_eq!(f.skeleton(&s(&["A.X"])), SkeletonChange::default());
        // a different skeleton lacking the same channel re-maps but does not re-report
        let other = f.skeleton(&s(&["Q.Q", "A.X"]));
        assert!(other.changed && other.newly_missing.is_none());
        assert_eq!(f.frame(Some(0), &[7.0, 1.0]).unwrap().values, &[1.0, 0.0]);
    }
}
