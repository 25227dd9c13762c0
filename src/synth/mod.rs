//! *I/O (writers only)*: labelled synthetic BVH gestures for fixtures, tests and the demo.
//!
//! A small humanoid ([`skeleton`]) performs parametric gestures of the classes in
//! [`CLASSES`]. Every take differs from its class template by
//!
//! - **performer**: one of [`SynthConfig::performers`] synthetic performers, each with
//!   their own speed (×0.85–1.18), amplitude (×0.92–1.08) and posture (±1.2° per
//!   rotation channel), like the styles of the real data;
//! - **speed**: the gesture lasts `nominal / speed` frames, the take's own speed
//!   ×0.88–1.13 times the performer's;
//! - **time warping**: the phase runs through a smooth monotone map
//!   `w(u) = u + a₁ sin(πu)/π + a₂ sin(2πu)/(2π)` with `|a₁| + |a₂| < 1`, so
//!   `w(0) = 0`, `w(1) = 1`, `w' > 0`;
//! - **amplitude**: the displacement from rest scaled by ×0.92–1.08 times the performer's;
//! - **offset**: a constant offset per rotation channel (±0.6° on top of the
//!   performer's posture) and a root placement (±20 cm);
//! - **lead-in/out**: 0–8 rest frames before and after;
//! - **noise**: i.i.d. Gaussian noise per sample and a slow idle sway.
//!
//! Besides the 7 gestures, a class may be a composite of them performed at once
//! (`"wave+kick"`, [`parse_class`]); [`distinct_classes`] lists 20 genuinely distinct
//! classes (the 7 and the 13 [`COMPOSITES`]) for models of realistic size. Naming no class
//! gives the 7 of [`CLASSES`], exactly as before the composites existed.
//!
//! Everything is deterministic from [`SynthConfig::seed`] (`rand::rngs::StdRng`).
//! Classes engage different joints, so they are separable, but time warping moves
//! the oscillations of `wave` and `clap` and the jabs of `punch` out of phase, so a
//! plain frame-by-frame Euclidean distance does not always find a take's class where
//! DTW does (`tests/it/synth.rs` checks both).

mod gestures;

pub use gestures::{
    distinct_classes, parse_class, skeleton, CLASSES, COMPOSITES, DISTINCT_CLASSES,
};

use crate::bvh::{BvhData, Selection};
use crate::motion::Motion;
use gestures::{add_gesture, pos, rest_pose, rot, WIDTH};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Nominal gesture length in seconds (at speed 1).
const NOMINAL_SECONDS: f32 = 2.0;

/// What [`generate`] and [`write_dataset`] produce.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    /// Takes per class.
    pub per_class: usize,
    /// Seed of the random generator: the same seed gives the same takes.
    pub seed: u64,
    /// Frames per second.
    pub fps: f32,
    /// The classes to generate (names from [`CLASSES`], or composites of them such as
    /// `"wave+kick"`, see [`parse_class`]); empty means all of [`CLASSES`].
    pub classes: Vec<String>,
    /// Standard deviation of the per-sample noise, degrees.
    pub noise_deg: f32,
    /// Strength of the random time warping, 0 (none) to 1 (the default maximum,
    /// `|a₁| ≤ 0.45`, `|a₂| ≤ 0.25`).
    pub warp: f32,
    /// Number of synthetic performers (`p1`, `p2`, …); take `k` of every class is
    /// performed by performer `k mod performers`. Each has their own speed, amplitude
    /// and posture, like the styles of the real data.
    pub performers: usize,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            per_class: 10,
            seed: 1,
            fps: 30.0,
            classes: Vec::new(),
            noise_deg: 0.4,
            warp: 1.0,
            performers: 3,
        }
    }
}

impl SynthConfig {
    /// The configured classes: each name with its gestures (indices into [`CLASSES`]).
    ///
    /// # Panics
    /// On a name [`parse_class`] does not know (the CLI checks names before).
    fn class_parts(&self) -> Vec<(String, Vec<usize>)> {
        if self.classes.is_empty() {
            return CLASSES
                .iter()
                .enumerate()
                .map(|(i, c)| (c.to_string(), vec![i]))
                .collect();
        }
        self.classes
            .iter()
            .map(|c| {
                let parts = parse_class(c).unwrap_or_else(|| {
                    panic!("unknown synthetic class {c:?}; known: {CLASSES:?} and `+` of them")
                });
                (c.clone(), parts)
            })
            .collect()
    }
}

/// One generated take: its label and every channel of [`skeleton`].
#[derive(Clone, Debug, PartialEq)]
pub struct Take {
    /// The class.
    pub label: String,
    /// Who performed it (`p1`, `p2`, …): a group to hold out, like a style.
    pub performer: String,
    /// The take as a BVH file would hold it (all channels, raw).
    pub data: BvhData,
}

/// Random parameters of one take.
struct TakeParams {
    frames: usize,
    amp: f32,
    a1: f32,
    a2: f32,
}

impl TakeParams {
    fn draw(rng: &mut StdRng, fps: f32, warp: f32, who: &Performer) -> Self {
        let speed: f32 = who.speed * rng.gen_range(0.88..1.13);
        let frames = ((NOMINAL_SECONDS * fps / speed).round() as usize).max(8);
        TakeParams {
            frames,
            amp: who.amp * rng.gen_range(0.92..1.08),
            a1: warp * rng.gen_range(-0.45..0.45),
            a2: warp * rng.gen_range(-0.25..0.25),
        }
    }

    /// The warped phase of gesture frame `i`.
    fn phase(&self, i: usize) -> f32 {
        use std::f32::consts::PI;
        let u = i as f32 / (self.frames - 1) as f32;
        let w = u + self.a1 * (PI * u).sin() / PI + self.a2 * (2.0 * PI * u).sin() / (2.0 * PI);
        w.clamp(0.0, 1.0)
    }
}

/// A synthetic performer: habits shared by all their takes (a "style").
struct Performer {
    name: String,
    /// Speed factor, multiplies each take's own.
    speed: f32,
    /// Amplitude factor, multiplies each take's own.
    amp: f32,
    /// A constant offset per rotation channel (posture).
    posture: Vec<f32>,
}

impl Performer {
    fn draw(rng: &mut StdRng, index: usize) -> Self {
        let mut posture = vec![0.0f32; WIDTH];
        for o in &mut posture[3..] {
            *o = rng.gen_range(-1.2..1.2);
        }
        Performer {
            name: format!("p{}", index + 1),
            speed: rng.gen_range(0.85..1.18),
            amp: rng.gen_range(0.92..1.08),
            posture,
        }
    }

    /// `n` performers (at least one), drawn before anything else so adding takes
    /// does not change who they are.
    fn crowd(rng: &mut StdRng, n: usize) -> Vec<Self> {
        (0..n.max(1)).map(|i| Performer::draw(rng, i)).collect()
    }
}

/// Idle sway and sensor noise, shared by clips and streams.
struct Idle {
    noise: Normal<f32>,
    sway_phase: f32,
    sway_hz: f32,
}

impl Idle {
    fn new(rng: &mut StdRng, noise_deg: f32) -> Self {
        Idle {
            noise: Normal::new(0.0, noise_deg.max(0.0)).expect("finite noise"),
            sway_phase: rng.gen_range(0.0..std::f32::consts::TAU),
            sway_hz: rng.gen_range(0.2..0.4),
        }
    }

    /// Adds sway at time `t` seconds and fresh noise to every rotation of `pose`.
    fn apply(&self, rng: &mut StdRng, t: f32, pose: &mut [f32]) {
        let s = (std::f32::consts::TAU * self.sway_hz * t + self.sway_phase).sin();
        pose[rot(gestures::SPINE, 'Z')] += 1.5 * s;
        pose[rot(gestures::CHEST, 'X')] += 1.0 * s;
        pose[pos('X')] += 1.0 * s;
        for v in &mut pose[3..] {
            *v += self.noise.sample(rng);
        }
    }
}

fn data_from(values: Vec<f32>, fps: f32, source: String) -> BvhData {
    BvhData {
        skeleton: skeleton(),
        frame_time: 1.0 / fps as f64,
        frames: values.len() / WIDTH,
        values,
        source,
    }
}

/// Every take of `cfg`, class by class (`per_class` takes each), all channels.
pub fn takes(cfg: &SynthConfig) -> Vec<Take> {
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let crowd = Performer::crowd(&mut rng, cfg.performers);
    let mut out = Vec::new();
    let mut pose = vec![0.0f32; WIDTH];
    for (label, parts) in cfg.class_parts() {
        for k in 0..cfg.per_class {
            let who = &crowd[k % crowd.len()];
            let p = TakeParams::draw(&mut rng, cfg.fps, cfg.warp, who);
            let (lead_in, lead_out) = (rng.gen_range(0..=8usize), rng.gen_range(0..=8usize));
            let mut offset = who.posture.clone();
            offset[pos('X')] = rng.gen_range(-20.0..20.0);
            offset[pos('Z')] = rng.gen_range(-20.0..20.0);
            for o in &mut offset[3..] {
                *o += rng.gen_range(-0.6..0.6);
            }
            let idle = Idle::new(&mut rng, cfg.noise_deg);
            let total = lead_in + p.frames + lead_out;
            let mut values = Vec::with_capacity(total * WIDTH);
            for t in 0..total {
                rest_pose(&mut pose);
                if (lead_in..lead_in + p.frames).contains(&t) {
                    for &g in &parts {
                        add_gesture(g, p.phase(t - lead_in), p.amp, &mut pose);
                    }
                }
                idle.apply(&mut rng, t as f32 / cfg.fps, &mut pose);
                for (v, o) in pose.iter_mut().zip(&offset) {
                    *v += o;
                }
                values.extend_from_slice(&pose);
            }
            let source = format!("synth:{label}_{:03}", k + 1);
            out.push(Take {
                label: label.clone(),
                performer: who.name.clone(),
                data: data_from(values, cfg.fps, source),
            });
        }
    }
    out
}

/// Every take of `cfg` as the motion [`crate::bvh::load`] gives for its file with the
/// default [`Selection`] (every rotation, unwrapped), with its label.
pub fn generate(cfg: &SynthConfig) -> Vec<(Motion, String)> {
    takes(cfg)
        .into_iter()
        .map(|t| {
            let m = t
                .data
                .motion(&Selection::default())
                .expect("the default selection fits every skeleton");
            (m, t.label)
        })
        .collect()
}

/// Writes every take of `cfg` into `dir` (created if missing) as
/// `{label}_{NNN}.bvh`, and `labels.csv` with the header `file,label,performer`
/// (file names relative to `dir`). Returns the clip paths.
pub fn write_dataset(dir: &Path, cfg: &SynthConfig) -> io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut csv = String::from("file,label,performer\n");
    let mut paths = Vec::new();
    for take in takes(cfg) {
        let name = format!("{}.bvh", take.data.source.trim_start_matches("synth:"));
        let path = dir.join(&name);
        write_data(&path, &take.data)?;
        csv.push_str(&format!("{name},{},{}\n", take.label, take.performer));
        paths.push(path);
    }
    std::fs::write(dir.join("labels.csv"), csv)?;
    Ok(paths)
}

fn write_data(path: &Path, d: &BvhData) -> io::Result<()> {
    crate::bvh::write_file(path, &d.skeleton, &d.full_motion())
}

/// What [`stream`] produces: one long take of gestures separated by rest.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamConfig {
    /// Number of gestures.
    pub gestures: usize,
    /// Seed of the random generator.
    pub seed: u64,
    /// Frames per second.
    pub fps: f32,
    /// Classes to draw from (names as in [`SynthConfig::classes`]); empty means all of
    /// [`CLASSES`].
    pub classes: Vec<String>,
    /// Rest between gestures (and before the first, after the last), seconds, as
    /// `(min, max)`; each rest is drawn uniformly in between.
    pub rest_seconds: (f32, f32),
    /// Standard deviation of the per-sample noise, degrees.
    pub noise_deg: f32,
    /// Strength of the time warping of each gesture (see [`SynthConfig::warp`]).
    pub warp: f32,
}

impl Default for StreamConfig {
    fn default() -> Self {
        StreamConfig {
            gestures: 20,
            seed: 7,
            fps: 30.0,
            classes: Vec::new(),
            rest_seconds: (1.0, 2.5),
            noise_deg: 0.4,
            warp: 1.0,
        }
    }
}

/// Where a gesture sits in a stream: frames `start_frame..end_frame` (end exclusive).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TruthSpan {
    /// The gesture's class.
    pub label: String,
    /// First frame of the gesture.
    pub start_frame: usize,
    /// One past its last frame.
    pub end_frame: usize,
}

/// One long take: rest (idle pose with sway and noise), then gestures of classes
/// drawn in shuffled rounds so every class appears equally often, each followed by
/// rest. Gestures start and end at the rest pose, so the stream has no jumps.
/// Returns every channel of [`skeleton`] and the truth spans.
pub fn stream_data(cfg: &StreamConfig) -> (BvhData, Vec<TruthSpan>) {
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let classes = SynthConfig {
        classes: cfg.classes.clone(),
        ..SynthConfig::default()
    }
    .class_parts();
    let who = Performer::draw(&mut rng, 0);
    let idle = Idle::new(&mut rng, cfg.noise_deg);
    // A fixed placement of the performer, not zero, so positions are not trivially still.
    let place = [rng.gen_range(-50.0..50.0), rng.gen_range(-50.0..50.0)];
    let mut values = Vec::new();
    let mut spans = Vec::new();
    let mut pose = vec![0.0f32; WIDTH];
    let mut t = 0usize;
    let push = |pose: &mut Vec<f32>, rng: &mut StdRng, t: &mut usize, values: &mut Vec<f32>| {
        idle.apply(rng, *t as f32 / cfg.fps, pose);
        for (v, o) in pose.iter_mut().zip(&who.posture) {
            *v += o;
        }
        pose[pos('X')] += place[0];
        pose[pos('Z')] += place[1];
        values.extend_from_slice(pose);
        *t += 1;
    };
    let rest = |rng: &mut StdRng, t: &mut usize, values: &mut Vec<f32>, pose: &mut Vec<f32>| {
        let (lo, hi) = cfg.rest_seconds;
        let secs = if hi > lo { rng.gen_range(lo..hi) } else { lo };
        for _ in 0..(secs * cfg.fps).round() as usize {
            rest_pose(pose);
            push(pose, rng, t, values);
        }
    };
    rest(&mut rng, &mut t, &mut values, &mut pose);
    let mut round: Vec<usize> = Vec::new();
    for _ in 0..cfg.gestures {
        if round.is_empty() {
            round = (0..classes.len()).collect();
            // Fisher-Yates with our own generator keeps the order seed-determined.
            for i in (1..round.len()).rev() {
                round.swap(i, rng.gen_range(0..=i));
            }
        }
        let (label, parts) = &classes[round.pop().expect("a class")];
        let p = TakeParams::draw(&mut rng, cfg.fps, cfg.warp, &who);
        let start = t;
        for i in 0..p.frames {
            rest_pose(&mut pose);
            for &g in parts {
                add_gesture(g, p.phase(i), p.amp, &mut pose);
            }
            push(&mut pose, &mut rng, &mut t, &mut values);
        }
        spans.push(TruthSpan {
            label: label.clone(),
            start_frame: start,
            end_frame: t,
        });
        rest(&mut rng, &mut t, &mut values, &mut pose);
    }
    (data_from(values, cfg.fps, "synth:stream".into()), spans)
}

/// [`stream_data`] as the motion [`crate::bvh::load`] gives for its file with the
/// default [`Selection`] (every rotation, unwrapped), and the truth spans.
pub fn stream(cfg: &StreamConfig) -> (Motion, Vec<TruthSpan>) {
    let (d, spans) = stream_data(cfg);
    let m = d
        .motion(&Selection::default())
        .expect("the default selection fits every skeleton");
    (m, spans)
}

/// Writes the stream of `cfg` as BVH to `path` and its truth spans as CSV
/// (`label,start_frame,end_frame`, end exclusive) to [`truth_path`]`(path)`.
pub fn write_stream(path: &Path, cfg: &StreamConfig) -> io::Result<Vec<TruthSpan>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let (d, spans) = stream_data(cfg);
    write_data(path, &d)?;
    let mut f = io::BufWriter::new(std::fs::File::create(truth_path(path))?);
    writeln!(f, "label,start_frame,end_frame")?;
    for s in &spans {
        writeln!(f, "{},{},{}", s.label, s.start_frame, s.end_frame)?;
    }
    f.flush()?;
    Ok(spans)
}

/// The values of a random walk of `frames` frames and `curves` curves, frame-major (as
/// `warp::Sequence::from_values` takes them): each curve starts uniformly within `±start`
/// and moves by a uniform step within `±step` per frame. Input of the warp benchmarks and of
/// the tests that compare searches, where the shape of a gesture does not matter.
pub fn random_walk(
    rng: &mut impl Rng,
    frames: usize,
    curves: usize,
    start: f32,
    step: f32,
) -> Vec<f32> {
    let mut v = vec![0.0f32; frames * curves];
    for c in 0..curves {
        let mut x: f32 = rng.gen_range(-start..start);
        for t in 0..frames {
            x += rng.gen_range(-step..step);
            v[t * curves + c] = x;
        }
    }
    v
}

/// Where [`write_stream`] puts the truth of the stream at `path`: the same name
/// with the extension `truth.csv` (`demo.bvh` → `demo.truth.csv`).
pub fn truth_path(path: &Path) -> PathBuf {
    path.with_extension("truth.csv")
}

/// Reads a truth CSV written by [`write_stream`].
pub fn read_truth(path: &Path) -> io::Result<Vec<TruthSpan>> {
    let text = std::fs::read_to_string(path)?;
    let bad = |n: usize, what: &str| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{}:{n}: {what}", path.display()),
        )
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 3 {
            return Err(bad(i + 1, "expected label,start_frame,end_frame"));
        }
        let num = |s: &str| {
            s.parse::<usize>()
                .map_err(|_| bad(i + 1, "not a frame number"))
        };
        out.push(TruthSpan {
            label: f[0].to_string(),
            start_frame: num(f[1])?,
            end_frame: num(f[2])?,
        });
    }
    Ok(out)
}
