//! Changing the frame rate of raw motion: clips ([`resample`]) and live streams
//! ([`StreamRetimer`]), so a model trained at one rate reads capture sent at another.
//!
//! This works on raw channels (`Joint.Channel`, frames → motion), before the feature map;
//! `warp::resample` is something else (a warped sequence along a warping path).
//!
//! A frame between two samples is interpolated per joint: a joint's three Euler rotation
//! channels become a quaternion, the two quaternions are joined by slerp (the rotation turns
//! at constant speed about one axis, as the performer's limb did, where interpolating the
//! three angles one by one would wobble), and the result goes back to Euler angles in the
//! joint's own order, choosing of the equivalent triples (360° apart, and the
//! gimbal-equivalent one) the one nearest the two neighbours, so unwrapped curves stay
//! continuous. Quaternion channels (`Joint.Qw … Joint.Qz`) are slerped directly; positions,
//! a joint's lone rotation channel (exactly a slerp) and anything else are interpolated
//! linearly. A frame that falls on an input sample copies it bit for bit.

use crate::motion::Motion;
use crate::quat::Quat;

/// Output times closer than this (in input frames) to an input sample take that sample.
const ON_SAMPLE: f64 = 1e-4;

/// Gaps in a stream's numbering longer than this many output frames are jumped, not
/// interpolated.
const MAX_BRIDGE: f64 = 8.0;

/// How one frame's channels are interpolated: the groups that move together.
#[derive(Clone, Debug, PartialEq)]
pub struct FramePlan {
    width: usize,
    groups: Vec<Group>,
}

#[derive(Clone, Debug, PartialEq)]
enum Group {
    /// One channel, interpolated linearly.
    Linear(usize),
    /// A joint's three Euler channels: indices and axes (0 = X) in the joint's order.
    Euler([usize; 3], [u8; 3]),
    /// A joint's quaternion channels `w, x, y, z`.
    Quaternion([usize; 4]),
}

/// What a channel name says about its interpolation (and `stream` about its rotation form).
pub(crate) enum Kind {
    Rotation(u8),
    Quat(usize),
    Other,
}

/// The joint of a channel name and what the channel is: an Euler rotation about an axis
/// (0 = X), a quaternion component (0 = w, then x, y, z), or anything else.
pub(crate) fn kind(name: &str) -> (&str, Kind) {
    let Some((joint, ch)) = name.rsplit_once('.') else {
        return (name, Kind::Other);
    };
    let k = match ch.to_ascii_lowercase().as_str() {
        "xrotation" => Kind::Rotation(0),
        "yrotation" => Kind::Rotation(1),
        "zrotation" => Kind::Rotation(2),
        "qw" => Kind::Quat(0),
        "qx" => Kind::Quat(1),
        "qy" => Kind::Quat(2),
        "qz" => Kind::Quat(3),
        _ => Kind::Other,
    };
    (joint, k)
}

impl FramePlan {
    /// The plan for frames of the channels `names` (`Joint.Channel`, a joint's rotation
    /// channels in its rotation order). A joint's incomplete set (one or two Euler channels,
    /// some of the four quaternion channels) is interpolated channel by channel.
    pub fn new(names: &[String]) -> FramePlan {
        let mut joints: Vec<&str> = Vec::new();
        let mut index: std::collections::HashMap<&str, usize> = Default::default();
        let mut euler: Vec<Vec<(usize, u8)>> = Vec::new();
        let mut quat: Vec<[Option<usize>; 4]> = Vec::new();
        let mut linear = Vec::new();
        for (i, n) in names.iter().enumerate() {
            let (joint, k) = kind(n);
            if matches!(k, Kind::Other) {
                linear.push(i);
                continue;
            }
            let j = *index.entry(joint).or_insert_with(|| {
                joints.push(joint);
                euler.push(Vec::new());
                quat.push([None; 4]);
                joints.len() - 1
            });
            match k {
                Kind::Rotation(a) if !euler[j].iter().any(|&(_, b)| b == a) => {
                    euler[j].push((i, a))
                }
                Kind::Quat(c) if quat[j][c].is_none() => quat[j][c] = Some(i),
                _ => linear.push(i),
            }
        }
        let mut groups: Vec<Group> = linear.into_iter().map(Group::Linear).collect();
        for (e, q) in euler.into_iter().zip(quat) {
            if let [(i0, a0), (i1, a1), (i2, a2)] = e[..] {
                groups.push(Group::Euler([i0, i1, i2], [a0, a1, a2]));
            } else {
                groups.extend(e.into_iter().map(|(i, _)| Group::Linear(i)));
            }
            if let [Some(w), Some(x), Some(y), Some(z)] = q {
                groups.push(Group::Quaternion([w, x, y, z]));
            } else {
                groups.extend(q.into_iter().flatten().map(Group::Linear));
            }
        }
        FramePlan {
            width: names.len(),
            groups,
        }
    }

    /// Channels per frame.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Writes into `out` the frame a fraction `u` of the way from frame `a` to frame `b`
    /// (`u = 0` gives `a`, `u = 1` gives `b`, bit for bit). Allocates nothing.
    ///
    /// # Panics
    /// When a slice is not [`FramePlan::width`] long.
    pub fn interpolate(&self, a: &[f32], b: &[f32], u: f64, out: &mut [f32]) {
        assert!(a.len() == self.width && b.len() == self.width && out.len() == self.width);
        if u <= 0.0 {
            out.copy_from_slice(a);
            return;
        }
        if u >= 1.0 {
            out.copy_from_slice(b);
            return;
        }
        let lerp = |x: f32, y: f32| (x as f64 + u * (y as f64 - x as f64)) as f32;
        for g in &self.groups {
            match *g {
                Group::Linear(i) => out[i] = lerp(a[i], b[i]),
                Group::Euler(idx, axes) => {
                    let qa = Quat::from_euler_degrees(&axes, idx.iter().map(|&i| a[i] as f64));
                    let qb = Quat::from_euler_degrees(&axes, idx.iter().map(|&i| b[i] as f64));
                    let reference = idx.map(|i| a[i] as f64 + u * (b[i] as f64 - a[i] as f64));
                    let v = qa.slerp(qb, u).to_euler_degrees_near(axes, reference);
                    for (&i, v) in idx.iter().zip(v) {
                        out[i] = v as f32;
                    }
                }
                Group::Quaternion(idx) => {
                    let q = |f: &[f32]| {
                        Quat {
                            w: f[idx[0]] as f64,
                            x: f[idx[1]] as f64,
                            y: f[idx[2]] as f64,
                            z: f[idx[3]] as f64,
                        }
                        .normalized()
                    };
                    let (qa, qb) = (q(a), q(b));
                    let mut r = qa.slerp(qb, u);
                    // Stay in the hemisphere of `a`, as the sender's sign convention was.
                    if r.dot(qa) < 0.0 {
                        r = Quat {
                            w: -r.w,
                            x: -r.x,
                            y: -r.y,
                            z: -r.z,
                        };
                    }
                    for (&i, v) in idx.iter().zip([r.w, r.x, r.y, r.z]) {
                        out[i] = v as f32;
                    }
                }
            }
        }
    }
}

/// Output frames per input frame for these frame times, snapped to a whole number (or its
/// inverse) within 0.01 %: BVH files print frame times rounded (`0.0333333` for 30 fps,
/// `0.008333334` for 120), and 120 → 30 must find every fourth sample again, not drift off it.
fn step_between(output_frame_time: f32, input_frame_time: f32) -> f64 {
    let s = output_frame_time as f64 / input_frame_time as f64;
    for c in [s.round(), 1.0 / (1.0 / s).round()] {
        if c > 0.0 && (s - c).abs() <= 1e-4 * s {
            return c;
        }
    }
    s
}

/// Whether two frame times differ enough that a motion must be resampled (more than 0.1 %:
/// BVH files print the frame time rounded, `0.0333333` for 30 fps).
pub fn rates_differ(a: f32, b: f32) -> bool {
    (a - b).abs() > 1e-3 * a.abs().max(b.abs())
}

/// `m` resampled to `frame_time` seconds per frame over the same span: output frame `k`
/// is the motion at time `k × frame_time`, so the first frame is kept and the last output
/// frame is the last one at or before the end. Interpolated as the [module](self) says.
///
/// # Panics
/// When `frame_time` is not positive and finite.
pub fn resample(m: &Motion, frame_time: f32) -> Motion {
    assert!(
        frame_time > 0.0 && frame_time.is_finite(),
        "frame time must be positive"
    );
    let n = m.frames();
    let c = m.curves();
    if n == 0 || !rates_differ(m.frame_time, frame_time) {
        let mut out = m.clone();
        out.frame_time = frame_time;
        return out;
    }
    let plan = FramePlan::new(&m.names);
    // Output frame k lies at input position k × step.
    let step = step_between(frame_time, m.frame_time);
    let last = ((n - 1) as f64 / step + ON_SAMPLE).floor() as usize;
    let mut values = vec![0.0f32; (last + 1) * c];
    for (k, out) in values.chunks_exact_mut(c.max(1)).enumerate() {
        let s = k as f64 * step;
        let mut i = s.floor() as usize;
        let mut u = s - i as f64;
        if u > 1.0 - ON_SAMPLE {
            i += 1;
            u = 0.0;
        } else if u < ON_SAMPLE {
            u = 0.0;
        }
        let i = i.min(n - 1);
        let j = (i + 1).min(n - 1);
        plan.interpolate(m.frame(i), m.frame(j), u, out);
    }
    Motion::new(m.names.clone(), frame_time, m.source.clone(), values)
}

/// A live stream's frames at the sender's rate turned into frames at a model's rate, one
/// input frame at a time, without allocating after construction.
///
/// Output frame `k` is the stream at sender frame `origin + k × step` (the first frame
/// received is `origin`; `step` is the model's frame time over the sender's): each
/// [`StreamRetimer::push`] makes due the output frames up to the new input frame, which
/// [`StreamRetimer::pop`] hands out in order, interpolated between the last two input
/// frames (across a gap in the sender's numbering too). [`StreamRetimer::to_sender`] turns
/// an output frame number back into the sender's numbering, for events.
#[derive(Clone, Debug)]
pub struct StreamRetimer {
    plan: FramePlan,
    step: f64,
    origin: Option<i64>,
    prev: Vec<f32>,
    prev_index: i64,
    cur: Vec<f32>,
    cur_index: i64,
    next: i64,
    out: Vec<f32>,
}

impl StreamRetimer {
    /// A retimer for frames of the channels `names` sent every `input_frame_time` seconds,
    /// into frames every `output_frame_time` seconds.
    ///
    /// # Panics
    /// When a frame time is not positive and finite.
    pub fn new(names: &[String], input_frame_time: f32, output_frame_time: f32) -> Self {
        assert!(
            input_frame_time > 0.0
                && input_frame_time.is_finite()
                && output_frame_time > 0.0
                && output_frame_time.is_finite(),
            "frame times must be positive"
        );
        let plan = FramePlan::new(names);
        let w = plan.width();
        StreamRetimer {
            plan,
            step: step_between(output_frame_time, input_frame_time),
            origin: None,
            prev: vec![0.0; w],
            prev_index: 0,
            cur: vec![0.0; w],
            cur_index: 0,
            next: 0,
            out: vec![0.0; w],
        }
    }

    /// Output frames per input frame (the sender's rate over the model's is its inverse).
    pub fn step(&self) -> f64 {
        self.step
    }

    /// Forgets the stream: the next frame starts a new numbering.
    pub fn reset(&mut self) {
        self.origin = None;
        self.next = 0;
    }

    /// Takes the sender's frame `index` (indices must increase; an older one is ignored).
    ///
    /// # Panics
    /// When `frame` is not as wide as the channels the retimer was built for.
    pub fn push(&mut self, frame: &[f32], index: i64) {
        assert_eq!(frame.len(), self.plan.width(), "frame width");
        match self.origin {
            None => {
                self.origin = Some(index);
                self.next = 0;
                self.prev.copy_from_slice(frame);
                self.prev_index = index;
                self.cur.copy_from_slice(frame);
                self.cur_index = index;
            }
            Some(_) if index <= self.cur_index => {}
            Some(origin) if (index - self.cur_index) as f64 > MAX_BRIDGE * self.step.max(1.0) => {
                // A long gap is not interpolated (a sender's counter jump must not make
                // millions of frames): the stream resumes at the first output frame at or
                // after the new one, and the spotter sees the gap in the output numbering.
                let k = ((index - origin) as f64 / self.step - ON_SAMPLE).ceil();
                self.next = self.next.max(k as i64);
                self.prev.copy_from_slice(frame);
                self.cur.copy_from_slice(frame);
                self.prev_index = index;
                self.cur_index = index;
            }
            Some(_) => {
                std::mem::swap(&mut self.prev, &mut self.cur);
                self.prev_index = self.cur_index;
                self.cur.copy_from_slice(frame);
                self.cur_index = index;
            }
        }
    }

    /// The next output frame made due by the frames pushed so far and its number (0, 1, …),
    /// or `None` until the next push.
    pub fn pop(&mut self) -> Option<(&[f32], i64)> {
        let origin = self.origin?;
        let at = (origin as f64) + self.next as f64 * self.step;
        let cur = self.cur_index as f64;
        if at > cur + ON_SAMPLE {
            return None;
        }
        let prev = self.prev_index as f64;
        let u = if cur > prev {
            ((at - prev) / (cur - prev)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let u = if u > 1.0 - ON_SAMPLE {
            1.0
        } else if u < ON_SAMPLE {
            0.0
        } else {
            u
        };
        self.plan
            .interpolate(&self.prev, &self.cur, u, &mut self.out);
        let k = self.next;
        self.next += 1;
        Some((&self.out, k))
    }

    /// Output frame `k` in the sender's numbering (the nearest sender frame).
    pub fn to_sender(&self, k: i64) -> i64 {
        self.origin.unwrap_or(0) + (k as f64 * self.step).round() as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn euler_midpoint_is_the_slerp_in_the_joints_order() {
        let plan = FramePlan::new(&names(&["J.Zrotation", "J.Xrotation", "J.Yrotation"]));
        let a = [10.0f32, 20.0, 30.0];
        let b = [50.0f32, -40.0, 100.0];
        let mut out = [0.0f32; 3];
        plan.interpolate(&a, &b, 0.5, &mut out);
        let axes = [2u8, 0, 1];
        let q = |f: &[f32]| Quat::from_euler_degrees(&axes, f.iter().map(|&v| v as f64));
        let want = q(&a).slerp(q(&b), 0.5);
        assert!((q(&out).dot(want).abs() - 1.0).abs() < 1e-9, "{out:?}");
        // Not the per-angle average (which is another rotation here).
        let avg = [30.0f32, -10.0, 65.0];
        assert!((q(&avg).dot(want).abs() - 1.0).abs() > 1e-4);
    }

    #[test]
    fn unwrapped_angles_stay_near_their_neighbours() {
        let plan = FramePlan::new(&names(&["J.Zrotation", "J.Xrotation", "J.Yrotation"]));
        let a = [350.0f32, 5.0, 720.0];
        let b = [370.0f32, 7.0, 722.0];
        let mut out = [0.0f32; 3];
        plan.interpolate(&a, &b, 0.5, &mut out);
        for (o, e) in out.iter().zip([360.0, 6.0, 721.0]) {
            assert!((o - e).abs() < 0.1, "{out:?}");
        }
    }

    #[test]
    fn upsampling_keeps_every_sample_and_fills_between() {
        // A position ramp: a resampler that drops or repeats a frame breaks the even steps.
        let n = 9;
        let m = Motion::new(
            names(&["R.Xposition"]),
            1.0 / 30.0,
            "t".into(),
            (0..n).map(|t| t as f32 * 3.0).collect(),
        );
        let up = resample(&m, 1.0 / 120.0);
        assert_eq!(up.frames(), 4 * (n - 1) + 1);
        for t in 0..up.frames() {
            assert!((up.values[t] - t as f32 * 0.75).abs() < 1e-4, "{t}");
        }
        let back = resample(&up, 1.0 / 30.0);
        assert_eq!(back.values, m.values);
        assert_eq!(back.frame_time, 1.0 / 30.0);
        // Frame times as BVH files print them find the same samples again.
        let mut printed = up.clone();
        printed.frame_time = 0.008333334;
        assert_eq!(resample(&printed, 0.0333333).values, m.values);
    }

    #[test]
    fn stream_retimer_equals_the_clip_resampler_and_maps_frames_back() {
        let n = 41;
        let ch = names(&["R.Xposition", "J.Zrotation", "J.Xrotation", "J.Yrotation"]);
        let vals: Vec<f32> = (0..n)
            .flat_map(|t| {
                let t = t as f32;
                [t, 3.0 * t, (t * 0.3).sin() * 40.0, 200.0 - t]
            })
            .collect();
        let m = Motion::new(ch.clone(), 1.0 / 120.0, "t".into(), vals);
        let clip = resample(&m, 1.0 / 30.0);
        let mut r = StreamRetimer::new(&ch, 1.0 / 120.0, 1.0 / 30.0);
        let mut got = Vec::new();
        let mut numbers = Vec::new();
        for t in 0..n {
            r.push(m.frame(t), 100 + t as i64);
            while let Some((f, k)) = r.pop() {
                got.extend_from_slice(f);
                numbers.push(k);
            }
        }
        assert_eq!(got, clip.values);
        assert_eq!(numbers, (0..clip.frames() as i64).collect::<Vec<_>>());
        assert_eq!(r.to_sender(3), 112);
    }
}
