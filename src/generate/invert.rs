//! Feature curves → the model's raw channels: the feature map run backwards, per joint.

use crate::features::Rotation;
use crate::model::Model;
use crate::quat::Quat;

/// Euler angles in degrees, in the intrinsic order `axes`, of the rotation `(w, x, y, z)`
/// (any non-zero length).
fn euler_of_quaternion(q: [f64; 4], axes: &[(usize, u8)]) -> [f64; 3] {
    let q = Quat {
        w: q[0],
        x: q[1],
        y: q[2],
        z: q[3],
    }
    .canonical();
    q.to_euler(axes).map(f64::to_degrees)
}

/// How far, degrees, `v` lies outside `[lo, hi]` at its nearest turn (`v + 360 k`).
fn outside_turns(v: f64, [lo, hi]: [f32; 2]) -> f64 {
    let (lo, hi) = (lo as f64, hi as f64);
    (-2..=2)
        .map(|k| {
            let x = v + 360.0 * k as f64;
            (lo - x).max(x - hi).max(0.0)
        })
        .fold(f64::INFINITY, f64::min)
}

/// How far, degrees summed over a joint's three angles, the first Euler triple must lie
/// outside the channels' ranges before [`pick_triple`] writes the other.
const TRIPLE_OUTSIDE: f64 = 5.0;

/// Of the two Euler triples of one rotation about three different axes, `e` (as
/// [`Quat::to_euler`] gives it, `|b| ≤ 90`) and `(a + 180, 180 − b, c + 180)`, the second
/// where it lies inside the joint's channel ranges over the training clips (`ranges`, one
/// per angle) and `e` lies over [`TRIPLE_OUTSIDE`] outside them, else `e`. Chosen by which
/// is less outside, a joint whose two triples are both a little outside (Bandai's upper
/// legs near half a turn) swapped between them from frame to frame, and the channels'
/// limit then bent the two differently: a turn of 150° in a frame. Captures write either: Bandai's exporter the
/// first, frame by frame (the loader then unwraps whole turns), but a knee bent past 90°
/// about its middle axis is often written the second way, and its ranges are in that
/// triple: written the first way, all three channels leave their ranges at once.
fn pick_triple(e: [f64; 3], ranges: &[[f32; 2]]) -> [f64; 3] {
    if ranges.len() != 3 {
        return e;
    }
    let outside = |x: &[f64; 3]| -> f64 {
        x.iter()
            .zip(ranges)
            .map(|(&v, &r)| outside_turns(v, r))
            .sum()
    };
    let other = [e[0] + 180.0, 180.0 - e[1], e[2] + 180.0];
    if outside(&other) <= 1e-6 && outside(&e) > TRIPLE_OUTSIDE {
        other
    } else {
        e
    }
}

/// How one joint's raw channels are rebuilt.
#[derive(Clone, Debug)]
struct JointInverse {
    /// Raw index and axis (0 = X, 1 = Y, 2 = Z) of each rotation channel, in order.
    rot: Vec<(usize, u8)>,
    /// Feature index of the joint's first rotation feature; `None` when the model has
    /// none (an excluded joint).
    feat_rot: Option<usize>,
    /// (raw index, feature index) of each position channel the features keep.
    pos: Vec<(usize, usize)>,
    /// The training range of each rotation channel (as `rot`); empty without ranges.
    ranges: Vec<[f32; 2]>,
}

/// The inverse of a model's feature map (for maps that keep absolute poses).
#[derive(Clone, Debug)]
pub(super) struct Inverse {
    rotation: Rotation,
    raw: usize,
    curves: usize,
    joints: Vec<JointInverse>,
    /// Value of every raw channel no feature describes (the skeleton's rest value, or 0).
    fill: Vec<f32>,
}

const AX: [&str; 3] = ["X", "Y", "Z"];

impl Inverse {
    /// The inverse of `model`'s feature map; raw channels no feature describes take the
    /// model skeleton's rest value (0 without a skeleton).
    pub(super) fn new(model: &Model) -> Inverse {
        let mut fill = vec![0.0f32; model.channels.len()];
        if let Some(spec) = &model.skeleton {
            let names = spec
                .joints
                .iter()
                .flat_map(|j| j.channels.iter().map(move |c| format!("{}.{c}", j.name)));
            for (n, &r) in names.zip(&spec.rest) {
                if let Some(i) = model.channels.iter().position(|c| *c == n) {
                    fill[i] = r;
                }
            }
        }
        let mut inverse = Inverse::build(
            model.features.rotation,
            &model.channels,
            &model.feature_names,
            fill,
        );
        if model.channel_ranges.len() == model.channels.len() {
            for j in &mut inverse.joints {
                j.ranges = j
                    .rot
                    .iter()
                    .map(|&(i, _)| model.channel_ranges[i])
                    .collect();
            }
        }
        inverse
    }

    /// Built from raw channel names and the feature names a map of `rotation` made of
    /// them (valid names: the model checked them).
    pub(super) fn build(
        rotation: Rotation,
        channels: &[String],
        feature_names: &[String],
        fill: Vec<f32>,
    ) -> Inverse {
        let feature = |name: &str| feature_names.iter().position(|n| n == name);
        let mut order: Vec<&str> = Vec::new();
        let mut joints: Vec<JointInverse> = Vec::new();
        let mut pos_raw: Vec<Vec<(usize, u8)>> = Vec::new();
        for (i, name) in channels.iter().enumerate() {
            let (joint, ch) = name.rsplit_once('.').unwrap_or((name, ""));
            let k = match order.iter().position(|j| *j == joint) {
                Some(k) => k,
                None => {
                    order.push(joint);
                    joints.push(JointInverse {
                        rot: Vec::new(),
                        feat_rot: None,
                        pos: Vec::new(),
                        ranges: Vec::new(),
                    });
                    pos_raw.push(Vec::new());
                    order.len() - 1
                }
            };
            let lower = ch.to_ascii_lowercase();
            let axis = match lower.as_bytes().first() {
                Some(b'x') => 0,
                Some(b'y') => 1,
                _ => 2,
            };
            if lower.ends_with("rotation") {
                joints[k].rot.push((i, axis));
            } else {
                pos_raw[k].push((i, axis));
            }
        }
        for ((joint, ji), pr) in order.iter().zip(&mut joints).zip(&pos_raw) {
            let first = match rotation {
                Rotation::Quaternion => format!("{joint}.qw"),
                Rotation::Expmap => format!("{joint}.ex"),
                Rotation::Euler | Rotation::Wrapped => match ji.rot.first() {
                    Some(&(_, a)) => format!("{joint}.{}rotation", AX[a as usize]),
                    None => String::new(),
                },
            };
            if !ji.rot.is_empty() {
                ji.feat_rot = feature(&first);
            }
            for &(i, a) in pr {
                if let Some(f) = feature(&format!("{joint}.{}position", AX[a as usize])) {
                    ji.pos.push((i, f));
                }
            }
        }
        Inverse {
            rotation,
            raw: channels.len(),
            curves: feature_names.len(),
            joints,
            fill,
        }
    }

    /// The rest value of raw channel `i` (the skeleton's, 0 without one), what channels
    /// no feature describes are filled with.
    pub(super) fn rest_of(&self, i: usize) -> f32 {
        self.fill.get(i).copied().unwrap_or(0.0)
    }

    /// Raw channel frames (time-major, the model's channel order) of `frames` feature
    /// frames; rotations unwrapped along time.
    pub(super) fn raw(&self, features: &[f32], frames: usize) -> Vec<f32> {
        let (r, c) = (self.raw, self.curves);
        assert_eq!(
            features.len(),
            frames * c,
            "features are not {frames} frames"
        );
        let mut out = Vec::with_capacity(frames * r);
        for t in 0..frames {
            out.extend_from_slice(&self.fill);
            let f = &features[t * c..(t + 1) * c];
            let dst = &mut out[t * r..(t + 1) * r];
            for j in &self.joints {
                for &(i, k) in &j.pos {
                    dst[i] = f[k];
                }
                let Some(o) = j.feat_rot else { continue };
                let angles: [f64; 3] = match self.rotation {
                    Rotation::Euler | Rotation::Wrapped => {
                        let mut e = [0.0; 3];
                        for (a, v) in e.iter_mut().zip(&f[o..o + j.rot.len()]) {
                            *a = *v as f64;
                        }
                        e
                    }
                    Rotation::Quaternion => {
                        let q = [f[o], f[o + 1], f[o + 2], f[o + 3]].map(|v| v as f64);
                        pick_triple(euler_of_quaternion(q, &j.rot), &j.ranges)
                    }
                    Rotation::Expmap => {
                        let v = [f[o], f[o + 1], f[o + 2]].map(|v| (v as f64).to_radians());
                        let angle = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                        let q = if angle < 1e-12 {
                            [1.0, 0.0, 0.0, 0.0]
                        } else {
                            let s = (angle * 0.5).sin() / angle;
                            [(angle * 0.5).cos(), v[0] * s, v[1] * s, v[2] * s]
                        };
                        pick_triple(euler_of_quaternion(q, &j.rot), &j.ranges)
                    }
                };
                for (&(i, _), a) in j.rot.iter().zip(angles) {
                    dst[i] = a as f32;
                }
            }
        }
        // The loader unwraps rotations along time; so do we, so a generated clip reads
        // back as the same curves.
        for j in &self.joints {
            for &(i, _) in &j.rot {
                for t in 1..frames {
                    let prev = out[(t - 1) * r + i];
                    let v = &mut out[t * r + i];
                    *v += 360.0 * ((prev - *v) / 360.0).round();
                }
            }
        }
        out
    }
}
