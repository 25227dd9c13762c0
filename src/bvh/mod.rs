//! *I/O*: reading and writing BVH motion files.
//!
//! [`load`] turns a BVH file into a [`Motion`]: one curve per selected channel, named
//! `Joint.Channel` (`Hand_L.Zrotation`, `Hips.Xposition`), in file order, with
//! rotation channels unwrapped along time. [`read`] keeps everything the file holds
//! ([`BvhData`]: the [`Skeleton`] and every raw channel) for inspection and for
//! writing back with [`write()`].
//!
//! Parsing is a strict one-pass tokeniser of our own (see `scan`), linear in the file:
//! bvh_anim 0.4, used before, panics on some malformed hierarchies, takes NaN and inf
//! silently, reports a wrong value count without a line and looks up parents in
//! O(joints²). Every problem is a [`BvhError`] naming the file and the 1-based line;
//! loading never panics, and no count read from the file is reserved before it is checked.

mod scan;
mod write;

pub use write::{to_string, write, write_file};

use crate::motion::Motion;
use std::fmt;
use std::path::Path;

/// One BVH channel: a translation or rotation about one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ChannelKind {
    /// Translation along X.
    Xposition,
    /// Translation along Y.
    Yposition,
    /// Translation along Z.
    Zposition,
    /// Rotation about X, degrees.
    Xrotation,
    /// Rotation about Y, degrees.
    Yrotation,
    /// Rotation about Z, degrees.
    Zrotation,
    /// Quaternion scalar part `w` (a joint declares `Qw Qx Qy Qz`, in that order, instead of
    /// its three Euler rotation channels).
    Qw,
    /// Quaternion `x`.
    Qx,
    /// Quaternion `y`.
    Qy,
    /// Quaternion `z`.
    Qz,
}

impl ChannelKind {
    /// The name as BVH spells it (`Zrotation`).
    pub fn name(self) -> &'static str {
        match self {
            ChannelKind::Xposition => "Xposition",
            ChannelKind::Yposition => "Yposition",
            ChannelKind::Zposition => "Zposition",
            ChannelKind::Xrotation => "Xrotation",
            ChannelKind::Yrotation => "Yrotation",
            ChannelKind::Zrotation => "Zrotation",
            ChannelKind::Qw => "Qw",
            ChannelKind::Qx => "Qx",
            ChannelKind::Qy => "Qy",
            ChannelKind::Qz => "Qz",
        }
    }

    /// Parses a BVH channel name (case-sensitive, as BVH writers spell it).
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "Xposition" => ChannelKind::Xposition,
            "Yposition" => ChannelKind::Yposition,
            "Zposition" => ChannelKind::Zposition,
            "Xrotation" => ChannelKind::Xrotation,
            "Yrotation" => ChannelKind::Yrotation,
            "Zrotation" => ChannelKind::Zrotation,
            "Qw" => ChannelKind::Qw,
            "Qx" => ChannelKind::Qx,
            "Qy" => ChannelKind::Qy,
            "Qz" => ChannelKind::Qz,
            _ => return None,
        })
    }

    /// Whether this is an Euler rotation (degrees, unwrapped on load).
    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            ChannelKind::Xrotation | ChannelKind::Yrotation | ChannelKind::Zrotation
        )
    }

    /// Whether this is a quaternion component (`Qw`, `Qx`, `Qy`, `Qz`).
    pub fn is_quaternion(self) -> bool {
        matches!(
            self,
            ChannelKind::Qw | ChannelKind::Qx | ChannelKind::Qy | ChannelKind::Qz
        )
    }

    /// Whether this is a translation (file units).
    pub fn is_position(self) -> bool {
        matches!(
            self,
            ChannelKind::Xposition | ChannelKind::Yposition | ChannelKind::Zposition
        )
    }

    /// The axis letter: `'X'`, `'Y'` or `'Z'` (`'W'` for `Qw`).
    pub fn axis(self) -> char {
        match self {
            ChannelKind::Xposition | ChannelKind::Xrotation | ChannelKind::Qx => 'X',
            ChannelKind::Yposition | ChannelKind::Yrotation | ChannelKind::Qy => 'Y',
            ChannelKind::Zposition | ChannelKind::Zrotation | ChannelKind::Qz => 'Z',
            ChannelKind::Qw => 'W',
        }
    }
}

impl fmt::Display for ChannelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One joint of a BVH hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Joint name as in the file.
    pub name: String,
    /// Index of the parent joint in [`Skeleton::joints`]; `None` for the root.
    pub parent: Option<usize>,
    /// Offset from the parent, file units.
    pub offset: [f32; 3],
    /// Channels in file order. The order of the rotation channels is the joint's
    /// Euler rotation order (`Zrotation Xrotation Yrotation` = Z, then X, then Y).
    pub channels: Vec<ChannelKind>,
    /// The `End Site` offset, for leaf joints.
    pub end_site: Option<[f32; 3]>,
}

impl Joint {
    /// The rotation channels in file (= Euler) order.
    pub fn rotations(&self) -> Vec<ChannelKind> {
        self.channels
            .iter()
            .copied()
            .filter(|c| c.is_rotation())
            .collect()
    }

    /// The Euler order as axis letters, for example `"ZXY"`; empty without rotations.
    pub fn rotation_order(&self) -> String {
        self.rotations().iter().map(|c| c.axis()).collect()
    }

    /// Whether the joint has any position channel.
    pub fn has_position(&self) -> bool {
        self.channels.iter().any(|c| c.is_position())
    }
}

/// A BVH hierarchy: joints in file order (parents before children), root first.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    joints: Vec<Joint>,
    /// Index of each joint's first channel in a frame.
    first_channel: Vec<usize>,
    /// Joint index by name (the first of duplicate names), so lookups stay O(1) in files of
    /// many joints.
    by_name: std::collections::HashMap<String, usize>,
}

impl Skeleton {
    /// Builds a skeleton from joints in file order.
    ///
    /// # Panics
    /// When a parent index does not point to an earlier joint (a programming error;
    /// the loader validates files before they get here).
    pub fn new(joints: Vec<Joint>) -> Self {
        let mut first_channel = Vec::with_capacity(joints.len());
        let mut by_name = std::collections::HashMap::with_capacity(joints.len());
        let mut at = 0;
        for (i, j) in joints.iter().enumerate() {
            by_name.entry(j.name.clone()).or_insert(i);
            assert!(
                !matches!(j.parent, Some(p) if p >= i),
                "joint {:?}: parent must come first",
                j.name
            );
            first_channel.push(at);
            at += j.channels.len();
        }
        Skeleton {
            joints,
            first_channel,
            by_name,
        }
    }

    /// The joints in file order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The joint called `name` and its index.
    pub fn find(&self, name: &str) -> Option<(usize, &Joint)> {
        let &i = self.by_name.get(name)?;
        Some((i, &self.joints[i]))
    }

    /// Number of channels in one frame.
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Index in a frame of joint `j`'s first channel.
    pub fn first_channel(&self, j: usize) -> usize {
        self.first_channel[j]
    }

    /// Every channel name, `Joint.Channel`, in file (= frame) order.
    pub fn channel_names(&self) -> Vec<String> {
        self.joints
            .iter()
            .flat_map(|j| j.channels.iter().map(move |c| format!("{}.{}", j.name, c)))
            .collect()
    }
}

/// Which root position [`Selection`] adds to the rotations.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum RootPosition {
    /// No positions (the default).
    #[default]
    None,
    /// The position channels of the first joint (file order) whose position channels
    /// actually move in this clip (range above 1e-4 file units); when none moves, the
    /// first joint with position channels. In the Bandai files `joint_Root` is all
    /// zeros, so this picks `Hips`. The choice is per clip: for a data set, name the
    /// joint ([`RootPosition::Joint`]) so every clip gets the same curves.
    Auto,
    /// The position channels of the named joint.
    Joint(String),
}

/// Which channels [`load`] turns into curves.
///
/// The default is every rotation channel of every joint, in file order. Curves always
/// come out in file order (a joint's channels stay together, its positions before or
/// after its rotations exactly as in the file), whatever the order of the options.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Selection {
    /// Add a root position (see [`RootPosition`]).
    pub root_position: RootPosition,
    /// Keep the rotations of these joints only (`None`: all joints). Unknown names
    /// are an error. Does not restrict the root position.
    pub joints: Option<Vec<String>>,
}

impl Selection {
    /// Every rotation channel (the default).
    pub fn rotations() -> Self {
        Selection::default()
    }

    /// Adds the root position chosen by [`RootPosition::Auto`].
    pub fn with_root_position(mut self) -> Self {
        self.root_position = RootPosition::Auto;
        self
    }

    /// Adds the position channels of the joint `name`.
    pub fn with_position_of(mut self, name: &str) -> Self {
        self.root_position = RootPosition::Joint(name.to_string());
        self
    }

    /// Keeps the rotations of the joints `names` only.
    pub fn only_joints<S: AsRef<str>>(mut self, names: &[S]) -> Self {
        self.joints = Some(names.iter().map(|s| s.as_ref().to_string()).collect());
        self
    }
}

/// Command-line options that build a [`Selection`], for every subcommand that loads
/// BVH files (`#[command(flatten)]` it into the subcommand's arguments).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct SelectionArgs {
    /// The root position to add to the rotations: `auto` (the first joint whose position
    /// channels move; `Hips` in the Bandai data, whose `joint_Root` is still), a joint
    /// name, or `none` (rotations only).
    #[cfg_attr(
        feature = "cli",
        arg(long, value_name = "auto|none|JOINT", default_value = "auto")
    )]
    pub root_position: Option<String>,
    /// Keep the rotations of these joints only (comma-separated; default: all joints).
    #[cfg_attr(
        feature = "cli",
        arg(long, value_delimiter = ',', value_name = "JOINT,...")
    )]
    pub joints: Vec<String>,
}

impl SelectionArgs {
    /// The selection these options describe.
    pub fn selection(&self) -> Selection {
        Selection {
            root_position: match self.root_position.as_deref() {
                None | Some("none") => RootPosition::None,
                Some("auto") => RootPosition::Auto,
                Some(name) => RootPosition::Joint(name.to_string()),
            },
            joints: (!self.joints.is_empty()).then(|| self.joints.clone()),
        }
    }
}

/// What went wrong in a BVH file.
///
/// The message says everything, the I/O error's too, and no variant has a
/// [`std::error::Error::source`]: an error chain printed whole (`{:#}`, anyhow) would
/// otherwise say each cause twice.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The file could not be read.
    #[error("cannot read: {0}")]
    Io(std::io::Error),
    /// The file holds nothing.
    #[error("the file is empty")]
    Empty,
    /// The HIERARCHY section is malformed.
    #[error("bad header: {0}")]
    BadHeader(String),
    /// No `MOTION` line after the hierarchy.
    #[error("no MOTION section: {0}")]
    NoMotion(String),
    /// The `Frames:` or `Frame Time:` line is missing or malformed.
    #[error("bad motion header: {0}")]
    BadMotionHeader(String),
    /// A frame line does not hold one value per channel.
    #[error("a frame line has {found} values but the hierarchy has {expected} channels")]
    ValueCount {
        /// Channels in the hierarchy.
        expected: usize,
        /// Values on the line.
        found: usize,
    },
    /// A value is not a number.
    #[error("{0:?} is not a number")]
    BadNumber(String),
    /// A value is NaN or infinite.
    #[error("{0:?} is not a finite number")]
    NonFinite(String),
    /// The number of frame lines disagrees with `Frames:`.
    #[error("\"Frames: {declared}\" (line {declared_line}) but the file has {found} frame lines")]
    FrameCount {
        /// The count on the `Frames:` line.
        declared: usize,
        /// Line of the `Frames:` line.
        declared_line: usize,
        /// Frame lines present.
        found: usize,
    },
    /// A joint named in a [`Selection`] is not in the file.
    #[error("no joint {0:?} in the file")]
    UnknownJoint(String),
    /// A root position was asked for but no joint has position channels.
    #[error("{0}")]
    NoPosition(String),
}

/// A BVH error: the file, the 1-based line where known, and what is wrong.
///
/// Its message holds the kind's, so the kind is not its [`std::error::Error::source`] (an
/// error chain would say it twice).
#[derive(Debug, thiserror::Error)]
pub struct BvhError {
    /// The file (or the source name given to [`load_str`]).
    pub file: String,
    /// 1-based line, when the problem sits on one.
    pub line: Option<usize>,
    /// What is wrong.
    pub kind: ErrorKind,
}

impl From<std::io::Error> for ErrorKind {
    fn from(e: std::io::Error) -> Self {
        ErrorKind::Io(e)
    }
}

impl fmt::Display for BvhError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.file, l, self.kind),
            None => write!(f, "{}: {}", self.file, self.kind),
        }
    }
}

impl BvhError {
    fn at(file: &str, line: usize, kind: ErrorKind) -> Self {
        BvhError {
            file: file.to_string(),
            line: Some(line),
            kind,
        }
    }

    fn whole(file: &str, kind: ErrorKind) -> Self {
        BvhError {
            file: file.to_string(),
            line: None,
            kind,
        }
    }
}

/// Everything a BVH file holds: the hierarchy and every channel, raw (not unwrapped).
#[derive(Clone, Debug, PartialEq)]
pub struct BvhData {
    /// The hierarchy.
    pub skeleton: Skeleton,
    /// Seconds per frame, as the file says.
    pub frame_time: f64,
    /// Number of frames.
    pub frames: usize,
    /// Time-major raw values, `frames × skeleton.channel_count()`, as in the file.
    pub values: Vec<f32>,
    /// The file path (or source name).
    pub source: String,
}

impl BvhData {
    /// The raw values of the channels named `wanted` (`Joint.Zrotation`), time-major in that
    /// order: a model's channels out of a file that may hold more of them, in another order.
    ///
    /// # Errors
    /// The first name the hierarchy has no channel of.
    pub fn channels_named<'a>(&self, wanted: &'a [String]) -> Result<Vec<f32>, &'a str> {
        let names = self.skeleton.channel_names();
        let index = wanted
            .iter()
            .map(|c| names.iter().position(|n| n == c).ok_or(c.as_str()))
            .collect::<Result<Vec<usize>, _>>()?;
        Ok(self
            .values
            .chunks_exact(names.len().max(1))
            .flat_map(|fr| index.iter().map(move |&i| fr[i]))
            .collect())
    }

    /// The selected channels as a [`Motion`], rotations unwrapped along time.
    pub fn motion(&self, sel: &Selection) -> Result<Motion, BvhError> {
        let sk = &self.skeleton;
        let width = sk.channel_count();
        let err = |k| BvhError::whole(&self.source, k);

        let keep_rot: Vec<bool> = match &sel.joints {
            None => vec![true; sk.joints().len()],
            Some(list) => {
                let mut keep = vec![false; sk.joints().len()];
                for name in list {
                    let (i, _) = sk
                        .find(name)
                        .ok_or_else(|| err(ErrorKind::UnknownJoint(name.clone())))?;
                    keep[i] = true;
                }
                keep
            }
        };
        let pos_joint = match &sel.root_position {
            RootPosition::None => None,
            RootPosition::Joint(name) => {
                let (i, j) = sk
                    .find(name)
                    .ok_or_else(|| err(ErrorKind::UnknownJoint(name.clone())))?;
                if !j.has_position() {
                    return Err(err(ErrorKind::NoPosition(format!(
                        "joint {name:?} has no position channels"
                    ))));
                }
                Some(i)
            }
            // A skeleton without position channels simply has none to add.
            RootPosition::Auto => self.moving_position_joint(),
        };

        let mut cols = Vec::new();
        let mut names = Vec::new();
        for (i, j) in sk.joints().iter().enumerate() {
            for (k, c) in j.channels.iter().enumerate() {
                let take = if c.is_rotation() || c.is_quaternion() {
                    keep_rot[i]
                } else {
                    pos_joint == Some(i)
                };
                if take {
                    cols.push((sk.first_channel(i) + k, c.is_rotation()));
                    names.push(format!("{}.{}", j.name, c));
                }
            }
        }
        let curves = cols.len();
        let mut values = Vec::with_capacity(self.frames * curves);
        for t in 0..self.frames {
            let frame = &self.values[t * width..(t + 1) * width];
            values.extend(cols.iter().map(|&(c, _)| frame[c]));
        }
        for (c, &(_, rot)) in cols.iter().enumerate() {
            if rot {
                unwrap_strided(&mut values, curves, c);
            }
        }
        Ok(Motion::new(
            names,
            self.frame_time as f32,
            self.source.clone(),
            values,
        ))
    }

    /// Every channel as a [`Motion`], raw (not unwrapped), named `Joint.Channel` in
    /// file order: what [`write()`] needs to reproduce the file.
    pub fn full_motion(&self) -> Motion {
        Motion::new(
            self.skeleton.channel_names(),
            self.frame_time as f32,
            self.source.clone(),
            self.values.clone(),
        )
    }

    /// The joint [`RootPosition::Auto`] picks.
    pub fn moving_position_joint(&self) -> Option<usize> {
        let sk = &self.skeleton;
        let width = sk.channel_count();
        let mut first = None;
        for (i, j) in sk.joints().iter().enumerate() {
            if !j.has_position() {
                continue;
            }
            first.get_or_insert(i);
            for (k, c) in j.channels.iter().enumerate() {
                if !c.is_position() {
                    continue;
                }
                let col = sk.first_channel(i) + k;
                let (lo, hi) = (0..self.frames)
                    .map(|t| self.values[t * width + col])
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    });
                if hi - lo > 1e-4 {
                    return Some(i);
                }
            }
        }
        first
    }
}

/// The BVH files named by `paths`: a file is taken as it is (whatever its extension),
/// a folder is searched recursively for `*.bvh` (any case), sorted by path within
/// each folder. A missing path or an unreadable folder is an error naming it.
pub fn find_files<P: AsRef<Path>>(paths: &[P]) -> Result<Vec<std::path::PathBuf>, BvhError> {
    fn walk(p: &Path, top: bool, out: &mut Vec<std::path::PathBuf>) -> Result<(), BvhError> {
        let io = |e| BvhError::whole(&p.display().to_string(), ErrorKind::Io(e));
        let meta = std::fs::metadata(p).map_err(io)?;
        if meta.is_dir() {
            let mut entries = std::fs::read_dir(p)
                .and_then(|rd| {
                    rd.map(|e| e.map(|e| e.path()))
                        .collect::<Result<Vec<_>, _>>()
                })
                .map_err(io)?;
            entries.sort();
            for e in entries {
                if e.is_dir() || e.extension().is_some_and(|x| x.eq_ignore_ascii_case("bvh")) {
                    walk(&e, false, out)?;
                }
            }
        } else if top || meta.is_file() {
            out.push(p.to_path_buf());
        }
        Ok(())
    }
    let mut out = Vec::new();
    for p in paths {
        walk(p.as_ref(), true, &mut out)?;
    }
    Ok(out)
}

/// Reads a BVH file completely (hierarchy and every raw channel).
pub fn read(path: &Path) -> Result<BvhData, BvhError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| BvhError::whole(&name, ErrorKind::Io(e)))?;
    let text = String::from_utf8_lossy(&bytes);
    read_str(&text, &name)
}

/// Reads BVH text; `source` names it in errors and in [`BvhData::source`].
pub fn read_str(text: &str, source: &str) -> Result<BvhData, BvhError> {
    // The strict scan reads the hierarchy and every value itself, in one linear pass: a
    // second parser would add its own O(joints²) parent lookup and its own failure modes.
    let scanned = scan::scan(text, source)?;
    Ok(BvhData {
        skeleton: scanned.skeleton,
        frame_time: scanned.frame_time,
        frames: scanned.frames,
        values: scanned.values,
        source: source.to_string(),
    })
}

/// Loads the selected channels of a BVH file as a [`Motion`] (see [`Selection`]);
/// rotations are unwrapped along time.
pub fn load(path: &Path, sel: &Selection) -> Result<Motion, BvhError> {
    read(path)?.motion(sel)
}

/// [`load`] for many files, in parallel, with one root position for all of them: with
/// [`RootPosition::Auto`] each clip picks its own moving joint, so when they disagree
/// (a clip that stands still picks another joint) the joint most clips picked is
/// taken and the others are read again with it. Results are in the order of `paths`.
pub fn load_all(paths: &[std::path::PathBuf], sel: &Selection) -> Vec<Result<Motion, BvhError>> {
    use rayon::prelude::*;
    let mut out: Vec<Result<Motion, BvhError>> = paths.par_iter().map(|p| load(p, sel)).collect();
    if sel.root_position != RootPosition::Auto {
        return out;
    }
    let root_of = |m: &Motion| {
        m.names
            .iter()
            .find(|n| n.ends_with("position"))
            .map(|n| Motion::joint_of(n).to_string())
    };
    let mut counts: std::collections::BTreeMap<Option<String>, usize> = Default::default();
    for m in out.iter().flatten() {
        *counts.entry(root_of(m)).or_default() += 1;
    }
    let Some((Some(joint), _)) = counts.into_iter().max_by_key(|(_, n)| *n) else {
        return out;
    };
    let fixed = sel.clone().with_position_of(&joint);
    for (p, r) in paths.iter().zip(out.iter_mut()) {
        if matches!(r, Ok(m) if root_of(m).as_deref() != Some(joint.as_str())) {
            *r = load(p, &fixed);
        }
    }
    out
}

/// [`load`] for BVH text in memory; `source` names it in errors and in the motion.
pub fn load_str(text: &str, source: &str, sel: &Selection) -> Result<Motion, BvhError> {
    read_str(text, source)?.motion(sel)
}

/// Unwraps one angle series in degrees in place: every step between neighbours is
/// brought into [−180°, 180°) by adding a multiple of 360° to the rest of the series,
/// so a crossing of ±180° is not a jump. The first sample is kept as it is.
pub fn unwrap_degrees(series: &mut [f32]) {
    unwrap_strided(series, 1, 0);
}

/// [`unwrap_degrees`] on curve `c` of a time-major block of `curves` curves.
fn unwrap_strided(values: &mut [f32], curves: usize, c: usize) {
    let frames = values.len() / curves;
    if frames < 2 {
        return;
    }
    // Work on the raw values and keep the accumulated turn count separately, so the
    // correction is an exact multiple of 360 and no rounding drifts along the clip.
    let mut prev_raw = values[c] as f64;
    let mut turns = 0.0f64;
    for t in 1..frames {
        let i = t * curves + c;
        let raw = values[i] as f64;
        let step = raw - prev_raw;
        turns -= ((step + 180.0) / 360.0).floor();
        prev_raw = raw;
        values[i] = (raw + 360.0 * turns) as f32;
    }
}
