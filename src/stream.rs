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
///
/// A joint may come in the other rotation form than the model's: quaternion channels
/// (`Joint.Qw`, `Qx`, `Qy`, `Qz`) for a model of Euler channels, or the reverse. Such a joint
/// is converted per frame ([`Convert`]), without allocating.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mapping {
    /// For each model channel, its position in the sender's frame (`None`: the sender lacks it,
    /// or it is converted from the sender's other rotation form).
    pub source: Vec<Option<usize>>,
    /// Values per sender frame.
    pub width: usize,
    /// Joints converted between rotation forms.
    pub convert: Vec<Convert>,
    /// For each model channel, whether a conversion writes it.
    converted: Vec<bool>,
}

/// One joint sent in the other rotation form than the model's (indices: `from` in the
/// sender's frame, `to` in the model's).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Convert {
    /// The model's Euler channels `to` (axes in the model's order, 0 = X) from the sender's
    /// quaternion `from` (`w, x, y, z`, any length and sign); of the equal angle triples, the
    /// one nearest the previous frame's, so the curves stay continuous.
    QuaternionToEuler {
        /// Sender indices of `w, x, y, z`.
        from: [usize; 4],
        /// Model indices of the three angles.
        to: [usize; 3],
        /// Their axes.
        axes: [u8; 3],
    },
    /// The model's quaternion channels `to` from the sender's Euler channels `from` (axes in
    /// the sender's order), in the hemisphere of the previous frame's.
    EulerToQuaternion {
        /// Sender indices of the three angles.
        from: [usize; 3],
        /// Their axes.
        axes: [u8; 3],
        /// Model indices of `w, x, y, z`.
        to: [usize; 4],
    },
}

/// Each joint's complete Euler triple (indices and axes, in order) and complete quaternion
/// (`w, x, y, z` indices) among `names`.
type Forms<'a> = std::collections::HashMap<&'a str, (Vec<(usize, u8)>, [Option<usize>; 4])>;

fn rotation_forms(names: &[String]) -> Forms<'_> {
    use crate::retime::Kind;
    let mut forms: Forms = Default::default();
    for (i, n) in names.iter().enumerate() {
        let (joint, k) = crate::retime::kind(n);
        match k {
            Kind::Rotation(a) => forms.entry(joint).or_default().0.push((i, a)),
            Kind::Quat(c) => {
                let q = &mut forms.entry(joint).or_default().1;
                q[c].get_or_insert(i);
            }
            Kind::Other => {}
        }
    }
    forms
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
        let source: Vec<Option<usize>> =
            wanted.iter().map(|w| at.get(w.as_str()).copied()).collect();
        let mut converted = vec![false; wanted.len()];
        let mut convert = Vec::new();
        // A joint whose wanted rotation channels are all absent may come in the other form.
        let have = rotation_forms(declared);
        let mut want: Vec<(&str, _)> = rotation_forms(wanted).into_iter().collect();
        want.sort_by_key(|(_, (e, q))| e.first().map(|p| p.0).or(q[0]));
        for (joint, (we, wq)) in want {
            let Some((he, hq)) = have.get(joint) else {
                continue;
            };
            let absent = we.iter().all(|&(i, _)| source[i].is_none())
                && wq.iter().flatten().all(|&i| source[i].is_none());
            if !absent {
                continue;
            }
            let full = |q: &[Option<usize>; 4]| -> Option<[usize; 4]> {
                Some([q[0]?, q[1]?, q[2]?, q[3]?])
            };
            let triple = |e: &Vec<(usize, u8)>| -> Option<([usize; 3], [u8; 3])> {
                match e[..] {
                    [(a, x), (b, y), (c, z)] => Some(([a, b, c], [x, y, z])),
                    _ => None,
                }
            };
            if let (Some((to, axes)), Some(from)) = (triple(&we), full(hq)) {
                to.iter().for_each(|&i| converted[i] = true);
                convert.push(Convert::QuaternionToEuler { from, to, axes });
            } else if let (Some(to), Some((from, axes))) = (full(&wq), triple(he)) {
                to.iter().for_each(|&i| converted[i] = true);
                convert.push(Convert::EulerToQuaternion { from, axes, to });
            }
        }
        Mapping {
            source,
            width: declared.len(),
            convert,
            converted,
        }
    }

    /// The identity mapping for frames sent in the model's own order.
    pub fn identity(channels: usize) -> Self {
        Mapping {
            source: (0..channels).map(Some).collect(),
            width: channels,
            convert: Vec::new(),
            converted: vec![false; channels],
        }
    }

    /// Model channels the sender does not declare.
    pub fn missing<'a>(&self, wanted: &'a [String]) -> Vec<&'a str> {
        self.source
            .iter()
            .zip(&self.converted)
            .zip(wanted)
            .filter(|((s, &c), _)| s.is_none() && !c)
            .map(|(_, w)| w.as_str())
            .collect()
    }

    /// Reorders one sender frame into `out` (model order), converting the joints sent in the
    /// other rotation form; `out` holds the previous frame (or zeros), which the conversions
    /// stay continuous with. A missing channel reads 0: the rest value of an Euler angle, so
    /// the remaining channels still classify.
    pub fn apply(&self, frame: &[f32], out: &mut [f32]) {
        for ((o, s), &c) in out.iter_mut().zip(&self.source).zip(&self.converted) {
            match s {
                Some(i) => *o = frame[*i],
                None if !c => *o = 0.0,
                None => {}
            }
        }
        use crate::quat::Quat;
        for c in &self.convert {
            match *c {
                Convert::QuaternionToEuler { from, to, axes } => {
                    let q = Quat {
                        w: frame[from[0]] as f64,
                        x: frame[from[1]] as f64,
                        y: frame[from[2]] as f64,
                        z: frame[from[3]] as f64,
                    }
                    .normalized();
                    let e = q.to_euler_degrees_near(axes, to.map(|i| out[i] as f64));
                    for (&i, v) in to.iter().zip(e) {
                        out[i] = v as f32;
                    }
                }
                Convert::EulerToQuaternion { from, axes, to } => {
                    let q = Quat::from_euler_degrees(&axes, from.iter().map(|&i| frame[i] as f64));
                    let prev = Quat {
                        w: out[to[0]] as f64,
                        x: out[to[1]] as f64,
                        y: out[to[2]] as f64,
                        z: out[to[3]] as f64,
                    };
                    let s = if q.dot(prev) < 0.0 { -1.0 } else { 1.0 };
                    for (&i, v) in to.iter().zip([q.w, q.x, q.y, q.z]) {
                        out[i] = (s * v) as f32;
                    }
                }
            }
        }
    }
}

/// Largest share of the model's channels a skeleton (a sender's declaration, a clip's
/// hierarchy) may lack and still be used: up to this share the missing channels read 0 (the
/// rest value of an Euler angle), so a skeleton without a finger or a toe still classifies;
/// beyond it the skeleton is another skeleton, whose zeros would be classified as the model's
/// gestures, and it is refused ([`check_skeleton`]). 0.1: more than 10 % missing is refused.
pub const MAX_MISSING_SHARE: f64 = 0.1;

/// Most missing joints an [`Unusable`] message names; the rest are counted.
const NAMED_JOINTS: usize = 8;

/// A skeleton lacking more than [`MAX_MISSING_SHARE`] of the model's channels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unusable {
    /// The model's channels the skeleton lacks.
    pub missing: usize,
    /// The model's channels.
    pub of: usize,
    /// The joints of the missing channels, in the model's order (each once).
    pub joints: Vec<String>,
}

impl fmt::Display for Unusable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the skeleton lacks {} of the model's {} channels (more than {} % is refused), \
             in the joints ",
            self.missing,
            self.of,
            MAX_MISSING_SHARE * 100.0
        )?;
        for (i, j) in self.joints.iter().take(NAMED_JOINTS).enumerate() {
            let j: String = j.chars().take(48).collect();
            write!(f, "{}{j}", if i == 0 { "" } else { ", " })?;
        }
        if self.joints.len() > NAMED_JOINTS {
            write!(f, " and {} more", self.joints.len() - NAMED_JOINTS)?;
        }
        f.write_str(
            ": it is another skeleton than the model's; retrain on that skeleton, or map its \
             joints onto the model's by name",
        )
    }
}

impl std::error::Error for Unusable {}

/// Whether a skeleton lacking `missing` (channel names) of the model's `of` channels may be
/// used: refused when more than [`MAX_MISSING_SHARE`] of them are missing.
pub fn check_missing(missing: &[&str], of: usize) -> Result<(), Unusable> {
    if (missing.len() as f64) <= MAX_MISSING_SHARE * of as f64 {
        return Ok(());
    }
    let mut joints: Vec<String> = Vec::new();
    for m in missing {
        let j = m.rsplit_once('.').map_or(*m, |(j, _)| j);
        if !joints.iter().any(|k| k == j) {
            joints.push(j.to_string());
        }
    }
    Err(Unusable {
        missing: missing.len(),
        of,
        joints,
    })
}

/// Whether the channels `declared` (a sender's or a clip's, by name; joints in the other
/// rotation form count as present, see [`Mapping`]) may feed a model of the channels `wanted`.
pub fn check_skeleton(declared: &[String], wanted: &[String]) -> Result<(), Unusable> {
    check_missing(
        &Mapping::new(declared, wanted).missing(wanted),
        wanted.len(),
    )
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
    /// The declared skeleton was refused: it lacks more than [`MAX_MISSING_SHARE`] of the
    /// model's channels. Frames are dropped until a usable skeleton is declared.
    UnusableSkeleton,
}

impl DropReason {
    /// Every reason, for counters.
    pub const ALL: [DropReason; 5] = [
        DropReason::NoSkeleton,
        DropReason::WrongWidth,
        DropReason::Late,
        DropReason::Duplicate,
        DropReason::UnusableSkeleton,
    ];

    /// Stable short name for counters and logs.
    pub fn name(self) -> &'static str {
        match self {
            DropReason::NoSkeleton => "no_skeleton",
            DropReason::WrongWidth => "wrong_width",
            DropReason::Late => "late",
            DropReason::Duplicate => "duplicate",
            DropReason::UnusableSkeleton => "unusable_skeleton",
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
    /// Only for a skeleton taken (lacking at most [`MAX_MISSING_SHARE`]).
    pub newly_missing: Option<Vec<String>>,
    /// The skeleton was refused ([`check_skeleton`]): its frames are dropped
    /// ([`DropReason::UnusableSkeleton`]) until a usable one is declared. Reported on each
    /// new declaration, not on its repeats.
    pub refused: Option<Unusable>,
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
    /// The declared skeleton was refused: frames are dropped until another is declared.
    refused: bool,
    last_index: Option<i64>,
    next_auto: i64,
    out: Vec<f32>,
    /// The model's position channels, which [`Feed::set_position_scale`] scales.
    positions: Vec<usize>,
    /// What the sender's positions are multiplied by (1: the model's unit).
    scale: f32,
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
    /// Frames the sender numbered between the last frame taken and this one that never came
    /// here (lost on the way, or dropped before the feed); 0 for senders that number nothing.
    /// The spotter bridges short gaps, so without this count they pass unnoticed.
    pub missed: u64,
}

impl Feed {
    /// A feed for a model whose raw channels are `wanted`.
    pub fn new(wanted: &[String]) -> Self {
        Feed {
            wanted: wanted.to_vec(),
            mapping: None,
            declared: Vec::new(),
            reported_missing: None,
            refused: false,
            last_index: None,
            next_auto: 0,
            out: vec![0.0; wanted.len()],
            positions: crate::units::position_channels(wanted),
            scale: 1.0,
        }
    }

    /// Multiplies the sender's position channels by `scale` from the next frame on (a bridge
    /// sending metres into a centimetre model: 100); rotations are left alone. The caller
    /// checks the scale ([`crate::units::check_scale`]).
    pub fn set_position_scale(&mut self, scale: f32) {
        self.scale = scale;
    }

    /// What the sender's positions are multiplied by.
    pub fn position_scale(&self) -> f32 {
        self.scale
    }

    /// The model channels this feed produces.
    pub fn wanted(&self) -> &[String] {
        &self.wanted
    }

    /// The current mapping, if a skeleton was declared.
    pub fn mapping(&self) -> Option<&Mapping> {
        self.mapping.as_ref()
    }

    /// Takes a skeleton declaration. Repeats of the same skeleton change nothing. A skeleton
    /// lacking more than [`MAX_MISSING_SHARE`] of the model's channels is refused
    /// ([`SkeletonChange::refused`]): the previous mapping is forgotten and every frame is
    /// dropped until a usable skeleton comes.
    pub fn skeleton(&mut self, channels: &[String]) -> SkeletonChange {
        if (self.mapping.is_some() || self.refused) && self.declared == channels {
            return SkeletonChange::default();
        }
        let m = Mapping::new(channels, &self.wanted);
        let missing = m.missing(&self.wanted);
        if let Err(u) = check_missing(&missing, self.wanted.len()) {
            let changed = self.mapping.is_some() || !self.refused;
            self.declared = channels.to_vec();
            self.mapping = None;
            self.refused = true;
            self.last_index = None;
            return SkeletonChange {
                changed,
                newly_missing: None,
                refused: Some(u),
            };
        }
        let missing: Vec<String> = missing.into_iter().map(String::from).collect();
        let newly_missing = (!missing.is_empty()
            && self.reported_missing.as_ref() != Some(&missing))
        .then(|| missing.clone());
        if !missing.is_empty() {
            self.reported_missing = Some(missing);
        }
        let changed = self.refused || self.mapping.as_ref() != Some(&m);
        self.refused = false;
        self.declared = channels.to_vec();
        self.mapping = Some(m);
        if changed {
            self.last_index = None;
        }
        SkeletonChange {
            changed,
            newly_missing,
            refused: None,
        }
    }

    /// Whether the declared skeleton was refused (its frames are dropped).
    pub fn refused(&self) -> bool {
        self.refused
    }

    /// Forgets the frame numbering (a new take): the next frame may carry any index. The
    /// declared channels and the position scale stay.
    pub fn new_take(&mut self) {
        self.last_index = None;
        self.next_auto = 0;
    }

    /// Takes one frame; `index` is `None` for senders that number nothing (`/wek/inputs`).
    pub fn frame(
        &mut self,
        index: Option<i64>,
        values: &[f32],
    ) -> Result<Accepted<'_>, DropReason> {
        if self.refused {
            return Err(DropReason::UnusableSkeleton);
        }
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
        let numbered = index.is_some();
        let index = index.unwrap_or(self.next_auto);
        let mut restarted = false;
        let mut missed = 0;
        if let Some(last) = self.last_index {
            if index == last {
                return Err(DropReason::Duplicate);
            }
            if index < last {
                if last.saturating_sub(index) <= RESTART_JUMP {
                    return Err(DropReason::Late);
                }
                restarted = true;
            } else if numbered {
                missed = index.saturating_sub(last).saturating_sub(1) as u64;
            }
        }
        if mapping.source.is_empty() {
            self.out.copy_from_slice(values);
        } else {
            mapping.apply(values, &mut self.out);
        }
        let width = self.out.len();
        crate::units::scale_positions(&mut self.out, width, &self.positions, self.scale);
        self.last_index = Some(index);
        self.next_auto = index.saturating_add(1);
        Ok(Accepted {
            index,
            values: &self.out,
            restarted,
            missed,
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
    fn a_joint_in_the_other_rotation_form_is_converted_both_ways() {
        let euler = s(&["R.Xposition", "J.Zrotation", "J.Xrotation", "J.Yrotation"]);
        let quat = s(&["J.Qw", "J.Qx", "J.Qy", "J.Qz", "R.Xposition"]);
        let to_euler = Mapping::new(&quat, &euler);
        assert!(to_euler.missing(&euler).is_empty());
        assert_eq!(to_euler.convert.len(), 1);
        let to_quat = Mapping::new(&euler, &quat);
        assert!(to_quat.missing(&quat).is_empty());
        // 90° about Z, then 10° about X (Z X Y order), sent with the other sign and length 2.
        let (h, t) = (std::f64::consts::FRAC_PI_4, 5f64.to_radians());
        let (qz, qx) = ([h.cos(), 0.0, 0.0, h.sin()], [t.cos(), t.sin(), 0.0, 0.0]);
        // The Hamilton product qz · qx (both have two zero components).
        let q = [qz[0] * qx[0], qz[0] * qx[1], qz[3] * qx[1], qz[3] * qx[0]];
        let sent: Vec<f32> = q.iter().map(|&v| (-2.0 * v) as f32).chain([7.0]).collect();
        let mut out = [0.0f32; 4];
        to_euler.apply(&sent, &mut out);
        for (o, e) in out.iter().zip([7.0, 90.0, 10.0, 0.0]) {
            assert!((o - e).abs() < 1e-3, "{out:?}");
        }
        // The next frame 360° on stays continuous with this one.
        let mut back = [0.0f32; 5];
        to_quat.apply(&out, &mut back);
        for (b, e) in back.iter().zip(q.iter().map(|&v| v as f32).chain([7.0])) {
            assert!((b - e).abs() < 1e-5, "{back:?}");
        }
        out[1] = 450.0;
        to_euler.apply(&sent, &mut out);
        assert!((out[1] - 450.0).abs() < 1e-3, "{out:?}");
        // A joint sent in both forms by nobody is missing, as before.
        let none = Mapping::new(&s(&["J.Qw", "J.Qx"]), &euler);
        assert_eq!(none.missing(&euler).len(), 4);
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
        // 11 to 14 never came (11 was dropped for its width, not taken).
        assert_eq!(gap.missed, 4);
        assert_eq!(f.frame(Some(16), &[0.0, 6.0]).unwrap().missed, 0);
        let r = f.frame(Some(16 - RESTART_JUMP - 1), &[0.0, 6.0]).unwrap();
        assert!(r.restarted && r.missed == 0);
    }

    #[test]
    fn frames_numbered_by_the_feed_never_miss_any() {
        let mut f = Feed::new(&s(&["A.X"]));
        assert_eq!(f.frame(Some(3), &[1.0]).unwrap().missed, 0);
        assert_eq!(f.frame(None, &[1.0]).unwrap().missed, 0);
        assert_eq!(f.frame(Some(9), &[1.0]).unwrap().missed, 4);
        // A new skeleton starts a new numbering.
        f.skeleton(&s(&["A.X"]));
        assert_eq!(f.frame(Some(100), &[1.0]).unwrap().missed, 0);
    }

    #[test]
    fn positions_are_scaled_and_rotations_are_not() {
        let mut f = Feed::new(&s(&["R.Xposition", "R.Zrotation", "R.Yposition"]));
        f.set_position_scale(100.0);
        f.skeleton(&s(&["R.Yposition", "R.Zrotation", "R.Xposition"]));
        let a = f.frame(Some(0), &[0.5, 30.0, -1.25]).unwrap();
        assert_eq!(a.values, &[-125.0, 30.0, 50.0]);
        // Frames of the model's width without a skeleton are scaled too.
        let mut g = Feed::new(&s(&["R.Xposition", "R.Zrotation"]));
        g.set_position_scale(0.1);
        assert_eq!(g.frame(None, &[10.0, 10.0]).unwrap().values, &[1.0, 10.0]);
    }

    /// The channels `J0.Xrotation` … of `joints` joints, three each.
    fn body(joints: usize) -> Vec<String> {
        (0..joints)
            .flat_map(|j| ["Z", "X", "Y"].map(|a| format!("J{j}.{a}rotation")))
            .collect()
    }

    #[test]
    fn missing_channels_reported_once_and_repeats_change_nothing() {
        // 30 channels, one missing (3 %): taken, the missing one reads 0.
        let wanted = body(10);
        let mut f = Feed::new(&wanted);
        let some: Vec<String> = wanted[1..].to_vec();
        let first = f.skeleton(&some);
        assert_eq!(first.newly_missing, Some(vec![wanted[0].clone()]));
        assert!(first.changed && first.refused.is_none());
        assert_eq!(f.skeleton(&some), SkeletonChange::default());
        // a different skeleton lacking the same channel re-maps but does not re-report
        let mut other = s(&["Q.Q"]);
        other.extend(some.iter().cloned());
        let ch = f.skeleton(&other);
        assert!(ch.changed && ch.newly_missing.is_none() && ch.refused.is_none());
        let frame: Vec<f32> = (0..other.len()).map(|i| i as f32).collect();
        let a = f.frame(Some(0), &frame).unwrap();
        assert_eq!(a.values[0], 0.0);
        assert_eq!(a.values[1], 1.0);
    }

    #[test]
    fn a_skeleton_missing_most_channels_is_refused_until_a_usable_one_comes() {
        let wanted = body(20);
        let mut f = Feed::new(&wanted);
        // A usable skeleton first, and a frame taken.
        assert!(f.skeleton(&wanted).refused.is_none());
        assert!(f.frame(Some(0), &[1.0; 60]).is_ok());
        // Another skeleton: only J0 and J1 of the model's joints, plus its own.
        let mut other: Vec<String> = wanted[..6].to_vec();
        other.extend(s(&["Hips.Zrotation", "Hips.Xrotation"]));
        let ch = f.skeleton(&other);
        assert!(ch.changed && ch.newly_missing.is_none());
        let u = ch.refused.expect("refused");
        assert_eq!((u.missing, u.of, u.joints.len()), (54, 60, 18));
        assert_eq!(u.joints[0], "J2");
        let text = u.to_string();
        assert!(
            text.contains("lacks 54 of the model's 60 channels"),
            "{text}"
        );
        assert!(text.contains("J2, J3, J4"), "{text}");
        assert!(text.contains("and 10 more"), "{text}");
        assert!(
            text.contains("retrain on that skeleton, or map its joints"),
            "{text}"
        );
        assert!(f.refused());
        // Its frames, and frames of the model's width, are dropped.
        assert_eq!(
            f.frame(Some(1), &[0.0; 8]).unwrap_err(),
            DropReason::UnusableSkeleton
        );
        assert_eq!(
            f.frame(Some(2), &[0.0; 60]).unwrap_err(),
            DropReason::UnusableSkeleton
        );
        // Its repeats change nothing and are not reported again.
        assert_eq!(f.skeleton(&other), SkeletonChange::default());
        // A usable skeleton is taken again.
        let ch = f.skeleton(&wanted);
        assert!(ch.changed && ch.refused.is_none());
        assert!(f.frame(Some(0), &[1.0; 60]).is_ok());
        // The share: 6 of 60 missing (10 %) is taken, 7 is not.
        assert!(check_missing(&["a.X"; 6], 60).is_ok());
        assert!(check_missing(&["a.X"; 7], 60).is_err());
        assert!(check_skeleton(&wanted[3..], &wanted).is_ok());
        assert!(check_skeleton(&wanted[7..], &wanted).is_err());
    }
}
