//! The synthetic humanoid and its parametric gestures.
//!
//! A pose is one frame of every channel of [`skeleton`] in file order: the root
//! `Hips` with `Xposition Yposition Zposition Zrotation Xrotation Yrotation`, then 16
//! joints with `Zrotation Xrotation Yrotation`. Angles are degrees, positions
//! centimetres (Y up, the figure faces +Z).

use crate::bvh::{ChannelKind, Joint, Skeleton};

/// Joint names in file order with parent index and offset from the parent.
const JOINTS: [(&str, Option<usize>, [f32; 3]); 17] = [
    ("Hips", None, [0.0, 0.0, 0.0]),
    ("Spine", Some(0), [0.0, 10.0, 0.0]),
    ("Chest", Some(1), [0.0, 15.0, 0.0]),
    ("Neck", Some(2), [0.0, 20.0, 0.0]),
    ("Head", Some(3), [0.0, 8.0, 0.0]),
    ("UpperArm_L", Some(2), [18.0, 16.0, 0.0]),
    ("LowerArm_L", Some(5), [28.0, 0.0, 0.0]),
    ("Hand_L", Some(6), [25.0, 0.0, 0.0]),
    ("UpperArm_R", Some(2), [-18.0, 16.0, 0.0]),
    ("LowerArm_R", Some(8), [-28.0, 0.0, 0.0]),
    ("Hand_R", Some(9), [-25.0, 0.0, 0.0]),
    ("UpperLeg_L", Some(0), [9.0, -5.0, 0.0]),
    ("LowerLeg_L", Some(11), [0.0, -42.0, 0.0]),
    ("Foot_L", Some(12), [0.0, -40.0, 0.0]),
    ("UpperLeg_R", Some(0), [-9.0, -5.0, 0.0]),
    ("LowerLeg_R", Some(14), [0.0, -42.0, 0.0]),
    ("Foot_R", Some(15), [0.0, -40.0, 0.0]),
];

pub(super) const HIPS: usize = 0;
pub(super) const SPINE: usize = 1;
pub(super) const CHEST: usize = 2;
pub(super) const NECK: usize = 3;
pub(super) const HEAD: usize = 4;
pub(super) const UPPER_ARM_L: usize = 5;
pub(super) const LOWER_ARM_L: usize = 6;
pub(super) const HAND_L: usize = 7;
pub(super) const UPPER_ARM_R: usize = 8;
pub(super) const LOWER_ARM_R: usize = 9;
pub(super) const HAND_R: usize = 10;
pub(super) const UPPER_LEG_L: usize = 11;
pub(super) const LOWER_LEG_L: usize = 12;
pub(super) const FOOT_L: usize = 13;
pub(super) const UPPER_LEG_R: usize = 14;
pub(super) const LOWER_LEG_R: usize = 15;
pub(super) const FOOT_R: usize = 16;

/// Channels in one frame.
pub(super) const WIDTH: usize = 6 + 3 * (JOINTS.len() - 1);

/// Standing height of the hips.
pub(super) const HIP_HEIGHT: f32 = 90.0;

/// The synthetic humanoid: `Hips` (6 channels) and 16 joints with 3 rotation
/// channels in the order `Zrotation Xrotation Yrotation`, end sites on the head,
/// hands and feet.
pub fn skeleton() -> Skeleton {
    use ChannelKind::*;
    let has_child = |j: usize| JOINTS.iter().any(|(_, p, _)| *p == Some(j));
    let joints = JOINTS
        .iter()
        .enumerate()
        .map(|(j, &(name, parent, offset))| Joint {
            name: name.to_string(),
            parent,
            offset,
            channels: if j == HIPS {
                vec![
                    Xposition, Yposition, Zposition, Zrotation, Xrotation, Yrotation,
                ]
            } else {
                vec![Zrotation, Xrotation, Yrotation]
            },
            end_site: (!has_child(j)).then(|| {
                let [x, y, z] = offset;
                [
                    x * 0.4,
                    y * 0.4,
                    z * 0.4
                        + if j == FOOT_L || j == FOOT_R {
                            12.0
                        } else {
                            0.0
                        },
                ]
            }),
        })
        .collect();
    Skeleton::new(joints)
}

/// Index in a frame of joint `j`'s rotation about `axis` (`'X'`, `'Y'`, `'Z'`).
pub(super) fn rot(j: usize, axis: char) -> usize {
    let k = match axis {
        'Z' => 0,
        'X' => 1,
        'Y' => 2,
        _ => unreachable!("axis {axis}"),
    };
    if j == HIPS {
        3 + k
    } else {
        6 + 3 * (j - 1) + k
    }
}

/// Index in a frame of the root position along `axis`.
pub(super) fn pos(axis: char) -> usize {
    match axis {
        'X' => 0,
        'Y' => 1,
        'Z' => 2,
        _ => unreachable!("axis {axis}"),
    }
}

/// The gesture classes, in the order `synth` generates them.
pub const CLASSES: [&str; 7] = [
    "wave",
    "raise-hand",
    "punch",
    "kick",
    "squat",
    "bow",
    "clap",
];

/// Composite classes: two gestures of [`CLASSES`] performed at once, each an arm
/// gesture (`wave`, `raise-hand`, `punch`, `clap`) paired with a body gesture (`kick`,
/// `squat`, `bow`), plus `kick+bow`. Their displacements from rest add up
/// ([`parse_class`]), so each moves the joints of both parts: a classifier has to see
/// both to tell `wave+kick` from `wave`, from `kick` and from `raise-hand+kick`. With
/// [`CLASSES`] they make the [`DISTINCT_CLASSES`] a model of 20 classes is trained on.
pub const COMPOSITES: [&str; 13] = [
    "wave+kick",
    "raise-hand+squat",
    "punch+bow",
    "clap+kick",
    "wave+squat",
    "raise-hand+bow",
    "punch+kick",
    "clap+squat",
    "wave+bow",
    "raise-hand+kick",
    "punch+squat",
    "clap+bow",
    "kick+bow",
];

/// How many genuinely distinct classes the generator offers: [`CLASSES`] then
/// [`COMPOSITES`].
pub const DISTINCT_CLASSES: usize = CLASSES.len() + COMPOSITES.len();

/// The first `n` distinct class names: the single gestures of [`CLASSES`], then the
/// [`COMPOSITES`]; `None` when `n` exceeds [`DISTINCT_CLASSES`].
pub fn distinct_classes(n: usize) -> Option<Vec<String>> {
    (n <= DISTINCT_CLASSES).then(|| {
        CLASSES
            .iter()
            .chain(&COMPOSITES)
            .take(n)
            .map(|c| c.to_string())
            .collect()
    })
}

/// The gestures a class name stands for, as indices into [`CLASSES`]: one for a name
/// of [`CLASSES`], several for names of them joined by `+` (`"wave+kick"`), performed
/// at once (their displacements from rest add). `None` for an unknown part, an empty
/// part or a gesture named twice.
pub fn parse_class(name: &str) -> Option<Vec<usize>> {
    let mut parts = Vec::new();
    for p in name.split('+') {
        let i = CLASSES.iter().position(|c| *c == p)?;
        if parts.contains(&i) {
            return None;
        }
        parts.push(i);
    }
    Some(parts)
}

/// The idle pose: arms hanging, knees straight.
pub(super) fn rest_pose(out: &mut [f32]) {
    out.fill(0.0);
    out[pos('Y')] = HIP_HEIGHT;
    out[rot(UPPER_ARM_L, 'Z')] = -75.0;
    out[rot(UPPER_ARM_R, 'Z')] = 75.0;
    out[rot(LOWER_ARM_L, 'Y')] = -10.0;
    out[rot(LOWER_ARM_R, 'Y')] = 10.0;
}

/// A smooth 0 → 1 → 0 envelope over the phase `u ∈ [0, 1]`: cosine ramps over the
/// first and last `ramp` of the gesture, 1 in between.
pub(super) fn envelope(u: f32, ramp: f32) -> f32 {
    let u = u.clamp(0.0, 1.0);
    let r = |x: f32| 0.5 - 0.5 * (std::f32::consts::PI * x).cos();
    if u < ramp {
        r(u / ramp)
    } else if u > 1.0 - ramp {
        r((1.0 - u) / ramp)
    } else {
        1.0
    }
}

/// Adds class `class`'s displacement from the rest pose at phase `u ∈ [0, 1]`,
/// scaled by `amp`, to `pose`.
pub(super) fn add_gesture(class: usize, u: f32, amp: f32, pose: &mut [f32]) {
    use std::f32::consts::TAU;
    let mut add = |i: usize, v: f32| pose[i] += amp * v;
    match CLASSES[class] {
        "wave" => {
            // Arm raised, forearm swinging three times. Raised about as high as in
            // `raise-hand` on purpose: the two differ in rhythm, not in mean pose,
            // which is what a frame-by-frame distance cannot see once the swings
            // are out of phase.
            let e = envelope(u, 0.25);
            let swing = (TAU * 3.0 * u).sin();
            add(rot(UPPER_ARM_R, 'Z'), -135.0 * e);
            add(rot(UPPER_ARM_R, 'X'), -10.0 * e);
            add(rot(LOWER_ARM_R, 'Z'), e * (-20.0 + 45.0 * swing));
            add(rot(HAND_R, 'Z'), e * 15.0 * swing);
        }
        "raise-hand" => {
            // Arm straight up and held.
            let e = envelope(u, 0.25);
            add(rot(UPPER_ARM_R, 'Z'), -145.0 * e);
            add(rot(UPPER_ARM_R, 'X'), -10.0 * e);
            add(rot(LOWER_ARM_R, 'Z'), -15.0 * e);
            add(rot(SPINE, 'Z'), 4.0 * e);
            add(rot(HEAD, 'X'), -6.0 * e);
        }
        "punch" => {
            // Guard up, then two fast straight punches forward.
            let guard = envelope(u, 0.2);
            let jab = |c: f32| (-((u - c) / 0.07).powi(2)).exp();
            let j = jab(0.4) + jab(0.65);
            add(rot(UPPER_ARM_R, 'Z'), -55.0 * guard);
            add(rot(UPPER_ARM_R, 'X'), -40.0 * guard - 45.0 * j);
            add(rot(LOWER_ARM_R, 'X'), -100.0 * guard + 95.0 * j);
            add(rot(UPPER_ARM_L, 'Z'), 50.0 * guard);
            add(rot(UPPER_ARM_L, 'X'), -40.0 * guard);
            add(rot(LOWER_ARM_L, 'X'), -100.0 * guard);
            add(rot(CHEST, 'Y'), -20.0 * j);
        }
        "kick" => {
            // Knee up, leg snaps forward, back down.
            let e = envelope(u, 0.3);
            let snap = (-((u - 0.55) / 0.1).powi(2)).exp();
            add(rot(UPPER_LEG_R, 'X'), -75.0 * e);
            add(rot(LOWER_LEG_R, 'X'), 80.0 * e - 75.0 * snap);
            add(rot(FOOT_R, 'X'), -25.0 * snap);
            add(rot(HIPS, 'X'), -8.0 * e);
            add(rot(UPPER_ARM_L, 'X'), -25.0 * e);
            add(rot(UPPER_ARM_R, 'X'), 20.0 * e);
        }
        "squat" => {
            // Hips down, knees bent, arms forward for balance.
            let e = envelope(u, 0.4);
            add(pos('Y'), -35.0 * e);
            for (up, low, foot) in [
                (UPPER_LEG_L, LOWER_LEG_L, FOOT_L),
                (UPPER_LEG_R, LOWER_LEG_R, FOOT_R),
            ] {
                add(rot(up, 'X'), -85.0 * e);
                add(rot(low, 'X'), 105.0 * e);
                add(rot(foot, 'X'), -20.0 * e);
            }
            add(rot(SPINE, 'X'), 25.0 * e);
            add(rot(UPPER_ARM_L, 'X'), -70.0 * e);
            add(rot(UPPER_ARM_R, 'X'), -70.0 * e);
            add(rot(UPPER_ARM_L, 'Z'), 45.0 * e);
            add(rot(UPPER_ARM_R, 'Z'), -45.0 * e);
        }
        "bow" => {
            // Bend forward at the waist and come back up.
            let e = envelope(u, 0.4);
            add(rot(SPINE, 'X'), 35.0 * e);
            add(rot(CHEST, 'X'), 20.0 * e);
            add(rot(NECK, 'X'), 15.0 * e);
            add(rot(HIPS, 'X'), 10.0 * e);
            add(rot(UPPER_ARM_L, 'X'), -15.0 * e);
            add(rot(UPPER_ARM_R, 'X'), -15.0 * e);
        }
        "clap" => {
            // Both arms forward, hands meeting four times.
            let e = envelope(u, 0.25);
            let c = 0.5 + 0.5 * (TAU * 4.0 * u).cos();
            for (up, low, hand, s) in [
                (UPPER_ARM_L, LOWER_ARM_L, HAND_L, 1.0),
                (UPPER_ARM_R, LOWER_ARM_R, HAND_R, -1.0),
            ] {
                add(rot(hand, 'Z'), s * 20.0 * e);
                add(rot(up, 'X'), -65.0 * e);
                add(rot(up, 'Z'), s * 55.0 * e);
                add(rot(up, 'Y'), s * e * (-10.0 - 25.0 * c));
                add(rot(low, 'X'), -45.0 * e);
            }
        }
        other => unreachable!("class {other}"),
    }
}
