//! Feature maps: raw Euler channels (as BVH files and OSC bridges give them) → the
//! curves that get warped and modelled.
//!
//! Raw Euler angles are a poor thing to compare: one pose has many Euler triples
//! (angles 360° apart, and the gimbal-equivalent triple `(a+180, 180−b, c+180)`), BVH
//! exporters jump across ±180°, and unwrapping along time leaves one pose 360° apart
//! in two clips. A [`Rotation`] representation other than [`Rotation::Euler`] maps every
//! joint's rotation to features that depend on the pose only.
//!
//! Conventions: a joint's rotation channels, in the order they appear in the raw
//! names, are its rotation order, intrinsic as BVH defines it: `R = R_first · R_second
//! · R_third`. Angles are degrees. Every representation is scaled to be roughly
//! "degrees-like" near the rest pose (a small rotation by θ degrees about an axis
//! moves the features by about θ), so thresholds, bands of values and variance
//! floors mean the same thing whichever representation a model uses.
//!
//! [`FeatureMap::apply_frames`] works frame by frame (with the one exception of
//! [`Heading::FirstFrame`], which is relative to the first frame of the block it is
//! given), so a live recogniser can map a sliding window without allocating.

use crate::motion::Motion;
use crate::quat::Quat;
use serde::{Deserialize, Serialize};

/// How a joint's rotation becomes features.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Rotation {
    /// The raw Euler channels, unchanged (unwrapped degrees as the loader gives them).
    Euler,
    /// Each Euler angle wrapped into (−180, 180]: equal angles give equal features,
    /// but curves jump where an angle crosses ±180 and the gimbal-equivalent triple
    /// still differs.
    Wrapped,
    /// Unit quaternion `(w, x, y, z)` per joint, sign fixed to the hemisphere `w ≥ 0`
    /// (the one nearer the identity), scaled by `360/π` so that a small rotation of θ
    /// degrees moves the vector part by about θ. Four curves per joint.
    Quaternion,
    /// Rotation vector (axis · angle, the log of the canonical quaternion) in degrees.
    /// Three curves per joint; continuous for rotations below 180°.
    Expmap,
}

impl Rotation {
    /// Every representation.
    pub const ALL: [Rotation; 4] = [
        Rotation::Euler,
        Rotation::Wrapped,
        Rotation::Quaternion,
        Rotation::Expmap,
    ];

    /// The name used on the command line and in model files.
    pub fn name(self) -> &'static str {
        match self {
            Rotation::Euler => "euler",
            Rotation::Wrapped => "wrapped",
            Rotation::Quaternion => "quaternion",
            Rotation::Expmap => "expmap",
        }
    }
}

impl std::fmt::Display for Rotation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What to do with the facing direction (yaw about the vertical `Y` axis, BVH's up
/// axis) carried by the heading joint (the root of the body).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Heading {
    /// Keep the absolute facing direction: a walk north and a walk east differ.
    Absolute,
    /// Rotate the heading joint so the first frame of every block faces one way;
    /// turning (the *change* of heading) is kept. Relative to the block, so a live
    /// recogniser must map its window as a whole.
    FirstFrame,
    /// Remove the heading of every frame: facing and turning are both gone, only
    /// the tilt of the root is kept. Per frame.
    Remove,
}

/// A serde-stored description of a feature map (it lives in model files).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureConfig {
    /// Rotation representation.
    pub rotation: Rotation,
    /// Treatment of the facing direction of the heading joint.
    pub heading: Heading,
    /// The joint whose rotation carries the body's facing; `None`: the first joint
    /// with rotation channels that is not excluded.
    pub heading_joint: Option<String>,
    /// Keep position channels (`*position`) as features, in raw units (with
    /// [`Heading::FirstFrame`] the heading joint's position is made relative to
    /// the first frame, rotated with the heading). Dropped when false.
    pub positions: bool,
    /// Make every kept position relative to the block's first frame (the clip, window
    /// or segment being compared), so that where on the floor a motion happens does not
    /// count, only how the body travels: how far a walk goes and how the hips bob.
    /// Absent in older model files, which meant raw positions (hence `false` there).
    #[serde(default)]
    pub relative_positions: bool,
    /// Joints left out (for example joints whose channels never move, see
    /// [`constant_joints`]).
    pub exclude_joints: Vec<String>,
    /// Subtract each feature curve's mean over the block (clip or window), so a motion
    /// is compared by how it moves, not by the posture it moves from: a performer's
    /// stance (stooped, upright) no longer dominates the cost, and a window of rest
    /// becomes flat zeros, far from any gesture. Relative to the block, like
    /// [`Heading::FirstFrame`].
    pub center: bool,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        FeatureConfig {
            rotation: Rotation::Quaternion,
            heading: Heading::Absolute,
            heading_joint: None,
            // The root's travel tells a run from a walk and a turn on the spot from one
            // on the move (clip accuracy 0.863 → 0.88 held out by style on the Bandai
            // clips, docs/evaluation.md); relative, so the stage position does not count.
            positions: true,
            relative_positions: true,
            exclude_joints: Vec::new(),
            center: false,
        }
    }
}

/// Why a feature map could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FeatureError {
    /// A raw channel name is not `Joint.Channel` with a known channel.
    #[error(
        "channel `{0}` is not `Joint.Xrotation|Yrotation|Zrotation|Xposition|Yposition|Zposition|Qw|Qx|Qy|Qz`"
    )]
    UnknownChannel(String),
    /// A joint has the same channel twice.
    #[error("channel `{0}` appears twice")]
    Duplicate(String),
    /// A joint has more than three rotation channels.
    #[error("joint `{0}` has more than three rotation channels")]
    TooManyRotations(String),
    /// A joint's quaternion channels are not all four, or come with Euler channels.
    #[error("joint `{0}`: quaternion channels must be all four (`Qw`, `Qx`, `Qy`, `Qz`) and replace its Euler rotation channels")]
    BadQuaternion(String),
    /// A joint sends a quaternion but the representation keeps Euler angles.
    #[error("joint `{0}` sends a quaternion, which the `{1}` representation cannot use (it keeps Euler angles): use `quaternion` or `expmap`")]
    QuaternionAsEuler(String, Rotation),
    /// The named heading joint has no rotation channels.
    #[error("heading joint `{0}` has no rotation channels in the input (or is excluded)")]
    NoHeadingJoint(String),
    /// Nothing is left to compare.
    #[error("the feature map selects no channel: check `exclude_joints` and `positions`")]
    Empty,
}

#[derive(Clone, Debug, PartialEq)]
struct JointMap {
    /// Raw index and axis (0 = X, 1 = Y, 2 = Z) of each rotation channel, in order.
    rot: Vec<(usize, u8)>,
    /// Raw indices of the X, Y, Z positions present (usize::MAX when absent).
    pos: [usize; 3],
    /// Raw indices of the quaternion channels `w, x, y, z` (usize::MAX when absent): a joint
    /// sends these or Euler channels, not both.
    quat: [usize; 4],
    /// First output index of this joint's rotation features.
    out_rot: usize,
    /// First output index of this joint's position features (in `pos` order, present ones).
    out_pos: usize,
}

/// A feature map built for one set of raw channel names. Cheap to clone.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMap {
    config: FeatureConfig,
    raw: usize,
    joints: Vec<JointMap>,
    heading: Option<usize>,
    names: Vec<String>,
}

/// Joint names, in order of first appearance, whose every channel stays within
/// `tol` (in raw units) of its first value in every motion: they carry no
/// information, and only cost time (bandai's `joint_Root` is all zeros).
pub fn constant_joints(motions: &[Motion], tol: f32) -> Vec<String> {
    let Some(first) = motions.first() else {
        return Vec::new();
    };
    let names = &first.names;
    let mut moving = vec![false; names.len()];
    for m in motions {
        assert_eq!(&m.names, names, "motions must share channels");
        let c = m.curves();
        if m.frames() == 0 {
            continue;
        }
        let f0 = m.frame(0);
        for t in 1..m.frames() {
            let f = &m.values[t * c..(t + 1) * c];
            for k in 0..c {
                if (f[k] - f0[k]).abs() > tol {
                    moving[k] = true;
                }
            }
        }
    }
    // One pass, hashed by joint: a file of many joints stays linear.
    let mut order: Vec<&str> = Vec::new();
    let mut still: std::collections::HashMap<&str, bool> = std::collections::HashMap::new();
    for (n, &mv) in names.iter().zip(&moving) {
        let j = Motion::joint_of(n);
        let s = still.entry(j).or_insert_with(|| {
            order.push(j);
            true
        });
        *s &= !mv;
    }
    order
        .into_iter()
        .filter(|j| still[j])
        .map(str::to_string)
        .collect()
}

/// What one raw channel is: an Euler rotation or a position about an axis (0 = X), or a
/// quaternion component (0 = w, then x, y, z).
enum RawChannel {
    Rotation(u8),
    Position(u8),
    Quaternion(usize),
}

fn parse_channel(name: &str) -> Option<(&str, RawChannel)> {
    let (joint, ch) = name.rsplit_once('.')?;
    let lower = ch.to_ascii_lowercase();
    if let Some(c) = ["qw", "qx", "qy", "qz"].iter().position(|q| *q == lower) {
        return Some((joint, RawChannel::Quaternion(c)));
    }
    let (is_rot, rest) = if let Some(a) = lower.strip_suffix("rotation") {
        (true, a.to_string())
    } else if let Some(a) = lower.strip_suffix("position") {
        (false, a.to_string())
    } else {
        return None;
    };
    let axis = match rest.as_str() {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        _ => return None,
    };
    Some((
        joint,
        if is_rot {
            RawChannel::Rotation(axis)
        } else {
            RawChannel::Position(axis)
        },
    ))
}

impl JointMap {
    /// Whether the joint has a rotation, as Euler or quaternion channels.
    fn has_rotation(&self) -> bool {
        !self.rot.is_empty() || self.quat[0] != usize::MAX
    }
}

impl FeatureMap {
    /// Builds the map for raw channels `raw_names` (`Joint.Channel`, any order; a
    /// joint's rotation channels in the order of its rotation).
    pub fn new(config: &FeatureConfig, raw_names: &[String]) -> Result<FeatureMap, FeatureError> {
        let mut order: Vec<String> = Vec::new();
        let mut joints: Vec<JointMap> = Vec::new();
        // Joint name -> index in `order`, so a skeleton of many joints maps in linear time.
        let mut index: std::collections::HashMap<&str, usize> = std::collections::HashMap::new();
        for (i, n) in raw_names.iter().enumerate() {
            let (joint, channel) =
                parse_channel(n).ok_or_else(|| FeatureError::UnknownChannel(n.clone()))?;
            let k = match index.get(joint) {
                Some(&k) => k,
                None => {
                    index.insert(joint, order.len());
                    order.push(joint.to_string());
                    joints.push(JointMap {
                        rot: Vec::new(),
                        pos: [usize::MAX; 3],
                        quat: [usize::MAX; 4],
                        out_rot: 0,
                        out_pos: 0,
                    });
                    order.len() - 1
                }
            };
            let jm = &mut joints[k];
            match channel {
                RawChannel::Rotation(axis) => {
                    if jm.rot.iter().any(|&(_, a)| a == axis) {
                        return Err(FeatureError::Duplicate(n.clone()));
                    }
                    if jm.rot.len() == 3 {
                        return Err(FeatureError::TooManyRotations(joint.to_string()));
                    }
                    jm.rot.push((i, axis));
                }
                RawChannel::Position(axis) => {
                    if jm.pos[axis as usize] != usize::MAX {
                        return Err(FeatureError::Duplicate(n.clone()));
                    }
                    jm.pos[axis as usize] = i;
                }
                RawChannel::Quaternion(c) => {
                    if jm.quat[c] != usize::MAX {
                        return Err(FeatureError::Duplicate(n.clone()));
                    }
                    jm.quat[c] = i;
                }
            }
        }
        for (j, jm) in order.iter().zip(&joints) {
            let q = jm.quat.iter().filter(|&&i| i != usize::MAX).count();
            if q > 0 && (q < 4 || !jm.rot.is_empty()) {
                return Err(FeatureError::BadQuaternion(j.clone()));
            }
            if q == 4 && matches!(config.rotation, Rotation::Euler | Rotation::Wrapped) {
                return Err(FeatureError::QuaternionAsEuler(j.clone(), config.rotation));
            }
        }
        // Keep the included joints; assign output slots.
        let mut kept_names = Vec::new();
        let mut kept = Vec::new();
        let mut names = Vec::new();
        const AX: [&str; 3] = ["X", "Y", "Z"];
        let excluded: std::collections::HashSet<&str> =
            config.exclude_joints.iter().map(String::as_str).collect();
        for (j, mut jm) in order.into_iter().zip(joints) {
            if excluded.contains(j.as_str()) {
                continue;
            }
            if !config.positions {
                jm.pos = [usize::MAX; 3];
            }
            if !jm.has_rotation() && jm.pos.iter().all(|&p| p == usize::MAX) {
                continue;
            }
            jm.out_pos = names.len();
            for (a, &p) in jm.pos.iter().enumerate() {
                if p != usize::MAX {
                    names.push(format!("{j}.{}position", AX[a]));
                }
            }
            jm.out_rot = names.len();
            if jm.has_rotation() {
                match config.rotation {
                    Rotation::Euler | Rotation::Wrapped => {
                        for &(_, a) in &jm.rot {
                            names.push(format!("{j}.{}rotation", AX[a as usize]));
                        }
                    }
                    Rotation::Quaternion => {
                        for c in ["qw", "qx", "qy", "qz"] {
                            names.push(format!("{j}.{c}"));
                        }
                    }
                    Rotation::Expmap => {
                        for c in ["ex", "ey", "ez"] {
                            names.push(format!("{j}.{c}"));
                        }
                    }
                }
            }
            kept_names.push(j);
            kept.push(jm);
        }
        if names.is_empty() {
            return Err(FeatureError::Empty);
        }
        let heading = match config.heading {
            Heading::Absolute => None,
            _ => match &config.heading_joint {
                Some(h) => Some(
                    kept_names
                        .iter()
                        .position(|j| j == h)
                        .filter(|&k| kept[k].has_rotation())
                        .ok_or_else(|| FeatureError::NoHeadingJoint(h.clone()))?,
                ),
                None => Some(
                    kept.iter()
                        .position(JointMap::has_rotation)
                        .ok_or_else(|| FeatureError::NoHeadingJoint("(first joint)".into()))?,
                ),
            },
        };
        Ok(FeatureMap {
            config: config.clone(),
            raw: raw_names.len(),
            joints: kept,
            heading,
            names,
        })
    }

    /// The configuration this map was built from.
    pub fn config(&self) -> &FeatureConfig {
        &self.config
    }

    /// Names of the feature curves (`Joint.qw`, `Joint.Xrotation`, …); a joint's
    /// features are consecutive, so per-joint warping groups them.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of raw channels expected per frame.
    pub fn raw_channels(&self) -> usize {
        self.raw
    }

    /// Maps a whole motion (whose names must be the raw names the map was built for).
    pub fn apply(&self, m: &Motion) -> Motion {
        assert_eq!(
            m.curves(),
            self.raw,
            "motion has the wrong number of channels"
        );
        let mut out = Vec::new();
        self.apply_frames(&m.values, m.frames(), &mut out);
        Motion::new(self.names.clone(), m.frame_time, m.source.clone(), out)
    }

    /// Maps `frames` time-major raw frames into `out` (cleared first; no allocation
    /// once its capacity is `frames × names().len()`).
    ///
    /// # Panics
    /// When `raw.len() != frames × raw_channels()`.
    pub fn apply_frames(&self, raw: &[f32], frames: usize, out: &mut Vec<f32>) {
        assert_eq!(
            raw.len(),
            frames * self.raw,
            "raw block is not {frames} frames of {} channels",
            self.raw
        );
        let f = self.names.len();
        out.clear();
        out.resize(frames * f, 0.0);
        // Inverse heading and origin of the first frame, for Heading::FirstFrame.
        let mut first: Option<(Quat, [f64; 3])> = None;
        // Each joint's first-frame position, for `relative_positions`.
        let relative = self.config.relative_positions && self.has_positions();
        let origin_of = |k: usize, axis: usize| -> f64 {
            let i = self.joints[k].pos[axis];
            if relative && i != usize::MAX && frames > 0 {
                raw[i] as f64
            } else {
                0.0
            }
        };
        for t in 0..frames {
            let src = &raw[t * self.raw..(t + 1) * self.raw];
            let dst = &mut out[t * f..(t + 1) * f];
            for (k, jm) in self.joints.iter().enumerate() {
                let is_heading = self.heading == Some(k);
                let mut pos = [0.0f64; 3];
                // The heading joint's first-frame heading already makes it relative.
                let shift = !(is_heading && self.config.heading == Heading::FirstFrame);
                for (a, (p, &i)) in pos.iter_mut().zip(&jm.pos).enumerate() {
                    if i != usize::MAX {
                        *p = src[i] as f64 - if shift { origin_of(k, a) } else { 0.0 };
                    }
                }
                let mut q = if jm.quat[0] != usize::MAX {
                    // Sent as a quaternion: any length and either sign (canonical below).
                    Quat {
                        w: src[jm.quat[0]] as f64,
                        x: src[jm.quat[1]] as f64,
                        y: src[jm.quat[2]] as f64,
                        z: src[jm.quat[3]] as f64,
                    }
                    .normalized()
                } else if jm.rot.is_empty() {
                    Quat::IDENTITY
                } else {
                    jm.rot.iter().fold(Quat::IDENTITY, |q, &(i, a)| {
                        q.mul(Quat::axis_angle(a, (src[i] as f64).to_radians()))
                    })
                };
                if is_heading {
                    match self.config.heading {
                        Heading::Absolute => {}
                        Heading::Remove => q = q.yaw().conj().mul(q),
                        Heading::FirstFrame => {
                            let (inv, origin) = *first.get_or_insert_with(|| (q.yaw().conj(), pos));
                            q = inv.mul(q);
                            let d = [pos[0] - origin[0], pos[1] - origin[1], pos[2] - origin[2]];
                            pos = inv.rotate(d);
                        }
                    }
                }
                let mut o = jm.out_pos;
                for (&p, &i) in pos.iter().zip(&jm.pos) {
                    if i != usize::MAX {
                        dst[o] = p as f32;
                        o += 1;
                    }
                }
                if !jm.has_rotation() {
                    continue;
                }
                let o = jm.out_rot;
                match self.config.rotation {
                    Rotation::Euler | Rotation::Wrapped
                        if !is_heading || self.heading_is_noop() =>
                    {
                        for (r, &(i, _)) in jm.rot.iter().enumerate() {
                            let v = src[i];
                            dst[o + r] = if self.config.rotation == Rotation::Wrapped {
                                wrap180(v)
                            } else {
                                v
                            };
                        }
                    }
                    Rotation::Euler | Rotation::Wrapped => {
                        // The heading changed the rotation: back to Euler in the joint's order.
                        let e = q.to_euler(&jm.rot);
                        for r in 0..jm.rot.len() {
                            dst[o + r] = e[r].to_degrees() as f32;
                        }
                    }
                    Rotation::Quaternion => {
                        let q = q.canonical();
                        let s = 360.0 / std::f64::consts::PI;
                        dst[o] = (q.w * s) as f32;
                        dst[o + 1] = (q.x * s) as f32;
                        dst[o + 2] = (q.y * s) as f32;
                        dst[o + 3] = (q.z * s) as f32;
                    }
                    Rotation::Expmap => {
                        let v = q.canonical().log();
                        for a in 0..3 {
                            dst[o + a] = v[a].to_degrees() as f32;
                        }
                    }
                }
            }
        }
        if self.config.center && frames > 0 {
            for c in 0..f {
                let mean = (0..frames).map(|t| out[t * f + c] as f64).sum::<f64>() / frames as f64;
                for t in 0..frames {
                    out[t * f + c] -= mean as f32;
                }
            }
        }
    }

    /// Whether each frame's features depend on that frame alone, so a window's features
    /// are the windowed per-frame features ([`FeatureMap::apply_frames`] frame by frame): a
    /// spotter can then map each frame once instead of once per window holding it. Not so
    /// with `center` (the window's mean) a first-frame heading, or relative positions.
    pub fn is_frame_local(&self) -> bool {
        !self.config.center
            && self.config.heading != Heading::FirstFrame
            && !(self.config.relative_positions && self.has_positions())
    }

    /// Whether any position channel is kept.
    fn has_positions(&self) -> bool {
        self.joints
            .iter()
            .any(|jm| jm.pos.iter().any(|&p| p != usize::MAX))
    }

    fn heading_is_noop(&self) -> bool {
        self.config.heading == Heading::Absolute
    }
}

/// The feature curve of the root's height among feature `names`: the first `…Yposition`
/// (BVH's Y is up), if the features hold one. What the step rate is read from
/// ([`crate::cadence`]).
pub fn root_height(names: &[String]) -> Option<usize> {
    names.iter().position(|n| n.ends_with(".Yposition"))
}

/// The weighted path length of time-major feature frames (`weights.len()` curves):
/// `Σ_{t≥1} Σ_c w_c·|x[t,c] − x[t−1,c]|`, how much a motion moves in feature space.
/// It does not depend on tempo (a gesture performed slower covers the same path over
/// more frames), and a window of rest, or of half a gesture, covers much less of it
/// than a whole gesture: what the classifier's energy gate compares.
pub fn path_length(values: &[f32], weights: &[f32]) -> f32 {
    let c = weights.len();
    if c == 0 || values.len() < 2 * c {
        return 0.0;
    }
    let mut total = 0.0f64;
    for (prev, cur) in values.chunks_exact(c).zip(values.chunks_exact(c).skip(1)) {
        let mut f = 0.0f32;
        for k in 0..c {
            f += weights[k] * (cur[k] - prev[k]).abs();
        }
        total += f as f64;
    }
    total as f32
}

/// How straight a motion goes: the weighted distance from its first to its last frame
/// over its [`path_length`], in `[0, 1]` (0 for a motion that does not move). A gesture
/// that returns to where it started (raise a hand and lower it, a stride) is near 0; a
/// shift from one posture to another, the transition between two gestures, is near 1.
pub fn directness(values: &[f32], weights: &[f32]) -> f32 {
    directness_over(values, weights, path_length(values, weights))
}

/// [`directness`] given the motion's [`path_length`] `path`, for a caller that has it
/// already (one pass over the frames instead of two).
pub fn directness_over(values: &[f32], weights: &[f32], path: f32) -> f32 {
    let c = weights.len();
    if c == 0 || path <= 0.0 {
        return 0.0;
    }
    let (first, last) = (&values[..c], &values[values.len() - c..]);
    let net: f32 = (0..c)
        .map(|k| weights[k] * (last[k] - first[k]).abs())
        .sum();
    (net / path).min(1.0)
}

/// Wraps degrees into (−180, 180].
pub fn wrap180(v: f32) -> f32 {
    let r = v - 360.0 * (v / 360.0).round();
    if r <= -180.0 {
        r + 360.0
    } else if r > 180.0 {
        r - 360.0
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn wrap_hand_values() {
        assert_eq!(wrap180(190.0), -170.0);
        assert_eq!(wrap180(-180.0), 180.0);
        assert_eq!(wrap180(180.0), 180.0);
        assert_eq!(wrap180(540.0), 180.0);
        assert_eq!(wrap180(-10.0), -10.0);
    }

    #[test]
    fn quaternion_of_single_axis_rotation() {
        let raw = names(&["J.Zrotation", "J.Xrotation", "J.Yrotation"]);
        let cfg = FeatureConfig::default();
        let fm = FeatureMap::new(&cfg, &raw).unwrap();
        assert_eq!(fm.names(), &names(&["J.qw", "J.qx", "J.qy", "J.qz"])[..]);
        let mut out = Vec::new();
        fm.apply_frames(&[90.0, 0.0, 0.0], 1, &mut out);
        let s = 360.0 / std::f32::consts::PI;
        let h = std::f32::consts::FRAC_1_SQRT_2 * s;
        for (o, e) in out.iter().zip([h, 0.0, 0.0, h]) {
            assert!((o - e).abs() < 1e-3, "{out:?}");
        }
    }

    #[test]
    fn quaternion_channels_give_the_features_of_their_euler_form() {
        let euler = names(&["J.Zrotation", "J.Xrotation", "J.Yrotation", "K.Xrotation"]);
        let quat = names(&["J.Qw", "J.Qx", "J.Qy", "J.Qz", "K.Xrotation"]);
        let frames = [[30.0f32, -50.0, 120.0, 10.0], [-170.0, 80.0, 5.0, -20.0]];
        for rotation in [Rotation::Quaternion, Rotation::Expmap] {
            let cfg = FeatureConfig {
                rotation,
                heading: Heading::Remove,
                ..FeatureConfig::default()
            };
            let fe = FeatureMap::new(&cfg, &euler).unwrap();
            let fq = FeatureMap::new(&cfg, &quat).unwrap();
            assert_eq!(fe.names(), fq.names());
            for f in frames {
                let q = Quat::from_euler_degrees(&[2, 0, 1], f[..3].iter().map(|&v| v as f64));
                // Either sign and any length: the sender's quaternion need not be canonical.
                let s = -2.5;
                let qf = [
                    (q.w * s) as f32,
                    (q.x * s) as f32,
                    (q.y * s) as f32,
                    (q.z * s) as f32,
                    f[3],
                ];
                let (mut a, mut b) = (Vec::new(), Vec::new());
                fe.apply_frames(&f, 1, &mut a);
                fq.apply_frames(&qf, 1, &mut b);
                for (x, y) in a.iter().zip(&b) {
                    assert!((x - y).abs() < 1e-3, "{rotation}: {a:?} vs {b:?}");
                }
            }
        }
        let cfg = FeatureConfig::default();
        assert_eq!(
            FeatureMap::new(&cfg, &names(&["J.Qw", "J.Qx", "J.Qy"])),
            Err(FeatureError::BadQuaternion("J".into()))
        );
        let eu = FeatureConfig {
            rotation: Rotation::Euler,
            ..FeatureConfig::default()
        };
        assert!(matches!(
            FeatureMap::new(&eu, &quat),
            Err(FeatureError::QuaternionAsEuler(..))
        ));
    }

    #[test]
    fn constant_joint_detection() {
        let n = names(&["R.Xrotation", "H.Xrotation", "H.Yrotation"]);
        let m = Motion::new(n, 0.1, "t".into(), vec![0.0, 1.0, 2.0, 0.0, 1.0, 5.0]);
        assert_eq!(constant_joints(&[m], 1e-4), vec!["R".to_string()]);
    }

    #[test]
    fn bad_names_are_errors() {
        let cfg = FeatureConfig::default();
        assert!(matches!(
            FeatureMap::new(&cfg, &names(&["J.Wrotation"])),
            Err(FeatureError::UnknownChannel(_))
        ));
        assert!(matches!(
            FeatureMap::new(&cfg, &names(&["J.Xrotation", "J.Xrotation"])),
            Err(FeatureError::Duplicate(_))
        ));
        let ex = FeatureConfig {
            exclude_joints: vec!["J".into()],
            ..FeatureConfig::default()
        };
        assert_eq!(
            FeatureMap::new(&ex, &names(&["J.Xrotation"])),
            Err(FeatureError::Empty)
        );
    }
}
