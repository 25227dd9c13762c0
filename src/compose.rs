//! Streams composed from labelled clips, for measuring spotting offline.
//!
//! A live performer does not stop between gestures the way clips of a library are cut. A
//! composed stream plays clips one after another as a capture bridge would send them (every
//! raw channel, the clips' own frames) with a rest between them: the previous clip's last
//! pose held for half the gap, then a blend to the next clip's first pose over the other
//! half (angles on the shortest way round, positions straight). A performer does not jump
//! across the stage between two gestures, so each clip's floor position (X and Z; BVH's Y
//! is up) is carried on from where the previous one ended. A gap of 0 puts clips back
//! to back. Sensor noise can be added to every rotation channel of the rests (or of the
//! clips too, as a sensor that is noisy all along would send them), and
//! [`idle`] makes a stream of an idle performer (held poses with noise, slow drifts
//! between them) on which every label is a false trigger.
//!
//! Deterministic for a seed; pure (no I/O): the clips come in as raw frames.

use crate::score::Truth;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// How a stream is composed from clips.
#[derive(Clone, Debug, PartialEq)]
pub struct ComposeConfig {
    /// Seconds between one clip's last frame and the next clip's first (0: back to back).
    pub gap: f32,
    /// Standard deviation, in degrees, of the sensor noise added to the rotation channels
    /// of the rests (0: the held pose is exact).
    pub noise_deg: f32,
    /// Add the same noise to the clips' frames too: a capture whose sensor is noisy while
    /// the performer moves as well as at rest. Off, the clips are played as recorded.
    pub noise_clips: bool,
    /// Seconds of rest before the first clip and after the last.
    pub lead: f32,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for ComposeConfig {
    fn default() -> Self {
        ComposeConfig {
            gap: 1.5,
            noise_deg: 0.0,
            noise_clips: false,
            lead: 1.0,
            seed: 1,
        }
    }
}

/// One labelled clip: raw frames in the stream's channel order.
#[derive(Clone, Copy, Debug)]
pub struct Clip<'a> {
    /// Time-major raw values, `frames × channels`.
    pub values: &'a [f32],
    /// The class label.
    pub label: &'a str,
}

/// A composed stream and where its clips are.
#[derive(Clone, Debug, PartialEq)]
pub struct Composed {
    /// Time-major raw values.
    pub values: Vec<f32>,
    /// Frames in the stream.
    pub frames: usize,
    /// Each clip's label and inclusive frame span, in stream order.
    pub truth: Vec<Truth>,
}

/// What a raw channel is, for composing: how it blends, whether it gets sensor noise, and
/// whether it is carried on from clip to clip.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// A rotation channel (`…rotation`, any case): wraps at 360°, gets sensor noise.
    Angle,
    /// A floor-plane position (`…Xposition`, `…Zposition`): continues from the previous
    /// clip.
    Floor,
    /// Anything else (the height `…Yposition`): blended straight.
    Other,
}

/// Each channel's [`Channel`] kind, by name.
pub fn channel_kinds(names: &[String]) -> Vec<Channel> {
    names
        .iter()
        .map(|n| {
            let n = n.to_ascii_lowercase();
            if n.ends_with("rotation") {
                Channel::Angle
            } else if n.ends_with("xposition") || n.ends_with("zposition") {
                Channel::Floor
            } else {
                Channel::Other
            }
        })
        .collect()
}

/// `a` moved towards `b` by `t` (0..1), angles the shortest way round.
fn blend_into(out: &mut Vec<f32>, a: &[f32], b: &[f32], t: f32, kinds: &[Channel]) {
    out.extend(a.iter().zip(b).zip(kinds).map(|((&a, &b), &k)| {
        let d = if k == Channel::Angle {
            (b - a + 540.0).rem_euclid(360.0) - 180.0
        } else {
            b - a
        };
        a + d * t
    }));
}

/// Appends `frames` copies of `pose` with noise on the angle channels.
fn hold(
    out: &mut Vec<f32>,
    pose: &[f32],
    frames: usize,
    kinds: &[Channel],
    noise: Option<&Normal<f32>>,
    rng: &mut rand::rngs::StdRng,
) {
    for _ in 0..frames {
        out.extend(pose.iter().zip(kinds).map(|(&v, &k)| match noise {
            Some(n) if k == Channel::Angle => v + n.sample(rng),
            _ => v,
        }));
    }
}

/// Plays `clips` in order with `cfg`'s rests between them (see the module docs). Every clip
/// must have `kinds.len()` channels and at least one frame.
///
/// # Panics
/// When a clip's length is not a multiple of the channel count, or a clip is empty.
pub fn compose(clips: &[Clip<'_>], kinds: &[Channel], fps: f32, cfg: &ComposeConfig) -> Composed {
    let w = kinds.len();
    let mut rng = rand::rngs::StdRng::seed_from_u64(cfg.seed);
    let normal = (cfg.noise_deg > 0.0).then(|| Normal::new(0.0, cfg.noise_deg).expect("sd > 0"));
    let frames = |s: f32| (s.max(0.0) * fps).round() as usize;
    let gap = frames(cfg.gap);
    let (held, blend) = (gap / 2, gap - gap / 2);
    let mut values = Vec::new();
    let mut truth = Vec::with_capacity(clips.len());
    // The previous clip's last frame as played (its floor position carried on).
    let mut last: Option<Vec<f32>> = None;
    let mut shift = vec![0f32; w];
    let mut first = Vec::with_capacity(w);
    let mut scratch = Vec::with_capacity(w);
    for c in clips {
        assert!(
            !c.values.is_empty() && c.values.len() % w == 0,
            "a clip of whole frames"
        );
        // Floor channels continue from where the previous clip ended.
        for k in 0..w {
            shift[k] = match (&last, kinds[k]) {
                (Some(prev), Channel::Floor) => prev[k] - c.values[k],
                _ => 0.0,
            };
        }
        first.clear();
        first.extend(c.values[..w].iter().zip(&shift).map(|(v, d)| v + d));
        match &last {
            None => hold(
                &mut values,
                &first,
                frames(cfg.lead),
                kinds,
                normal.as_ref(),
                &mut rng,
            ),
            Some(prev) => {
                hold(&mut values, prev, held, kinds, normal.as_ref(), &mut rng);
                for i in 1..=blend {
                    let t = i as f32 / (blend + 1) as f32;
                    scratch.clear();
                    blend_into(&mut scratch, prev, &first, t, kinds);
                    hold(&mut values, &scratch, 1, kinds, normal.as_ref(), &mut rng);
                }
            }
        }
        let start = values.len() / w;
        let on_clip = normal.as_ref().filter(|_| cfg.noise_clips);
        for f in c.values.chunks_exact(w) {
            scratch.clear();
            scratch.extend(f.iter().zip(&shift).map(|(v, d)| v + d));
            hold(&mut values, &scratch, 1, kinds, on_clip, &mut rng);
        }
        truth.push(Truth {
            label: c.label.to_string(),
            start: start as i64,
            end: (values.len() / w) as i64 - 1,
        });
        // The pose the rest holds is the clip's last as recorded; the rest adds its own noise.
        last = Some(scratch.clone());
    }
    if let Some(prev) = &last {
        hold(
            &mut values,
            prev,
            frames(cfg.lead),
            kinds,
            normal.as_ref(),
            &mut rng,
        );
    }
    Composed {
        frames: values.len() / w.max(1),
        values,
        truth,
    }
}

/// An idle performer for `seconds`: one of `poses` held for 2–4 s with `noise_deg` of sensor
/// noise, then a smooth drift of `drift` seconds to another pose, and so on. Every label
/// spotted on it is a false trigger.
pub fn idle(
    poses: &[&[f32]],
    kinds: &[Channel],
    fps: f32,
    seconds: f32,
    drift: f32,
    noise_deg: f32,
    seed: u64,
) -> Vec<f32> {
    let w = kinds.len();
    let total = (seconds.max(0.0) * fps).round() as usize;
    let mut out = Vec::with_capacity(total * w);
    if poses.is_empty() || w == 0 {
        return out;
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let normal = (noise_deg > 0.0).then(|| Normal::new(0.0, noise_deg).expect("sd > 0"));
    let mut at = rng.gen_range(0..poses.len());
    let drift_frames = ((drift * fps).round() as usize).max(1);
    let mut scratch = Vec::with_capacity(w);
    // One place on the floor: the poses' floor positions are the first pose's.
    let floor = poses[0];
    let poses: Vec<Vec<f32>> = poses
        .iter()
        .map(|p| {
            p.iter()
                .zip(floor)
                .zip(kinds)
                .map(|((&v, &f), &k)| if k == Channel::Floor { f } else { v })
                .collect()
        })
        .collect();
    while out.len() < total * w {
        let held = (rng.gen_range(2.0..4.0) * fps) as usize;
        hold(&mut out, &poses[at], held, kinds, normal.as_ref(), &mut rng);
        let next = rng.gen_range(0..poses.len());
        for i in 1..=drift_frames {
            // Smoothstep: a person eases in and out of a shift of weight.
            let x = i as f32 / (drift_frames + 1) as f32;
            let t = x * x * (3.0 - 2.0 * x);
            scratch.clear();
            blend_into(&mut scratch, &poses[at], &poses[next], t, kinds);
            hold(&mut out, &scratch, 1, kinds, normal.as_ref(), &mut rng);
        }
        at = next;
    }
    out.truncate(total * w);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(v: f32, n: usize) -> Vec<f32> {
        (0..n).flat_map(|i| [v + i as f32, 350.0]).collect()
    }

    /// Clip `a` labelled "a", then `b` labelled "b".
    fn ab<'a>(a: &'a [f32], b: &'a [f32]) -> [Clip<'a>; 2] {
        [
            Clip {
                values: a,
                label: "a",
            },
            Clip {
                values: b,
                label: "b",
            },
        ]
    }

    #[test]
    fn clips_keep_their_frames_and_truth_spans_are_exact() {
        let (a, b) = (clip(0.0, 10), clip(100.0, 5));
        let angles = vec![Channel::Angle, Channel::Angle];
        let cfg = ComposeConfig {
            gap: 1.0,
            lead: 0.5,
            ..Default::default()
        };
        let s = compose(&ab(&a, &b), &angles, 10.0, &cfg);
        assert_eq!(s.truth[0].start, 5);
        assert_eq!(s.truth[0].end, 14);
        assert_eq!(s.truth[1].start, 25);
        assert_eq!(s.frames, 5 + 10 + 10 + 5 + 5);
        for t in &s.truth {
            let src = if t.label == "a" { &a } else { &b };
            assert_eq!(
                &s.values[t.start as usize * 2..(t.end as usize + 1) * 2],
                &src[..]
            );
        }
        // The blend of the second channel stays near 350 (shortest way), never through 0..340.
        assert!(s.values.chunks(2).all(|f| f[1] == 350.0));
    }

    #[test]
    fn back_to_back_has_no_rest_and_noise_only_touches_rests() {
        let (a, b) = (clip(0.0, 4), clip(10.0, 4));
        let s = compose(
            &ab(&a, &b),
            &[Channel::Angle, Channel::Other],
            10.0,
            &ComposeConfig {
                gap: 0.0,
                lead: 0.0,
                noise_deg: 1.0,
                noise_clips: false,
                seed: 3,
            },
        );
        assert_eq!(s.frames, 8);
        assert_eq!(s.truth[1].start, 4);
        assert_eq!(&s.values[..8], &a[..]);
    }

    #[test]
    fn noise_on_the_clips_touches_their_angles_only() {
        let (a, b) = (clip(0.0, 20), clip(10.0, 20));
        let kinds = [Channel::Angle, Channel::Other];
        let cfg = ComposeConfig {
            gap: 0.0,
            lead: 0.0,
            noise_deg: 1.0,
            noise_clips: true,
            seed: 3,
        };
        let s = compose(&ab(&a, &b), &kinds, 10.0, &cfg);
        assert_eq!(s.frames, 40);
        let frames: Vec<&[f32]> = s.values.chunks(2).collect();
        let angles_moved = frames.iter().zip(a.chunks(2).chain(b.chunks(2)));
        let moved = angles_moved.filter(|(f, c)| f[0] != c[0]).count();
        assert!(moved >= 38, "{moved} of 40 angles carry noise");
        assert!(frames
            .iter()
            .zip(a.chunks(2).chain(b.chunks(2)))
            .all(|(f, c)| f[1] == c[1]));
        let sd = (frames
            .iter()
            .zip(a.chunks(2).chain(b.chunks(2)))
            .map(|(f, c)| (f[0] - c[0]).powi(2))
            .sum::<f32>()
            / 40.0)
            .sqrt();
        assert!((0.6..1.5).contains(&sd), "noise sd {sd}");
    }

    #[test]
    fn floor_positions_carry_on_from_clip_to_clip() {
        let names: Vec<String> = ["Hips.Xposition", "Hips.Yposition", "Hips.Zrotation"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let kinds = channel_kinds(&names);
        assert_eq!(kinds, [Channel::Floor, Channel::Other, Channel::Angle]);
        // Each clip walks 3 units along X from its own start, far apart in the library.
        let walk = |x0: f32, y: f32| -> Vec<f32> {
            (0..4).flat_map(|i| [x0 + i as f32, y, 10.0]).collect()
        };
        let (a, b) = (walk(0.0, 90.0), walk(500.0, 80.0));
        let clips = ab(&a, &b);
        let cfg = ComposeConfig {
            gap: 0.4,
            lead: 0.0,
            ..Default::default()
        };
        let s = compose(&clips, &kinds, 10.0, &cfg);
        let x: Vec<f32> = s.values.chunks(3).map(|f| f[0]).collect();
        // No jump anywhere: the second walk starts where the first ended.
        assert!(x.windows(2).all(|p| (p[1] - p[0]).abs() <= 1.0), "{x:?}");
        let b_span = &s.values[s.truth[1].start as usize * 3..];
        assert_eq!(b_span[0], 3.0);
        // Height is not carried: the second clip keeps its own.
        assert_eq!(b_span[1], 80.0);
    }

    #[test]
    fn idle_holds_and_drifts_between_given_poses() {
        let p = [vec![0.0f32, 0.0], vec![90.0, 5.0]];
        let poses: Vec<&[f32]> = p.iter().map(|v| v.as_slice()).collect();
        let v = idle(
            &poses,
            &[Channel::Angle, Channel::Other],
            30.0,
            20.0,
            1.5,
            0.0,
            7,
        );
        assert_eq!(v.len(), 600 * 2);
        // Without noise every frame is on the segment between the two poses.
        assert!(v
            .chunks(2)
            .all(|f| (0.0..=90.0).contains(&f[0]) && (f[1] - f[0] / 18.0).abs() < 1e-3));
        let noisy = idle(
            &poses,
            &[Channel::Angle, Channel::Other],
            30.0,
            20.0,
            1.5,
            0.3,
            7,
        );
        assert!(noisy
            .chunks(2)
            .any(|f| f[0] != 0.0 && f[0] != 90.0 && f[1] == 0.0));
    }
}
