//! The BVH reader: a strict tokeniser of the whole file that builds the [`Skeleton`]
//! and reads every frame line, in one pass linear in the file.
//!
//! It replaced bvh_anim 0.4, which panics on several malformed hierarchies, accepts
//! NaN and inf silently, reports a wrong value count without a line and looks parents
//! up in O(joints²). Every malformed case is a [`BvhError`] naming the 1-based line;
//! the rules it keeps (a leaf joint needs an End Site, `Frame Time:` spelled exactly)
//! are the ones files written for bvh_anim already follow.

use super::{BvhError, ChannelKind, ErrorKind, Joint, Skeleton};

/// What the scan learned: the hierarchy and the motion header.
pub(super) struct Scanned {
    pub skeleton: Skeleton,
    pub frames: usize,
    pub frame_time: f64,
    /// Time-major values, `frames × skeleton.channel_count()`.
    pub values: Vec<f32>,
}

/// One block on the hierarchy stack.
enum Block {
    /// A joint (index into the joint list).
    Joint(usize),
    /// An `End Site` of the joint with that index.
    EndSite(usize),
}

/// What the line before a `{` announced.
enum Pending {
    Nothing,
    Joint(usize),
    EndSite(usize),
}

/// Channels one joint can have: X, Y and Z position and rotation.
const MAX_JOINT_CHANNELS: usize = 7;

fn parse_float(tok: &str) -> Result<f32, ErrorKind> {
    match tok.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(ErrorKind::NonFinite(tok.to_string())),
        Err(_) => Err(ErrorKind::BadNumber(tok.to_string())),
    }
}

pub(super) fn scan(text: &str, file: &str) -> Result<Scanned, BvhError> {
    let err = |line: usize, kind: ErrorKind| BvhError::at(file, line, kind);
    let header = |line: usize, msg: String| BvhError::at(file, line, ErrorKind::BadHeader(msg));

    let mut lines = Lines {
        iter: text.lines().enumerate(),
        last: 0,
    };
    match lines.next_nonempty() {
        Some((_, "HIERARCHY")) => {}
        Some((n, l)) => {
            return Err(header(
                n,
                format!("expected HIERARCHY, found {:?}", shorten(l)),
            ))
        }
        None => return Err(err(1, ErrorKind::Empty)),
    }

    let mut joints: Vec<Joint> = Vec::new();
    // Joint names seen, so a file of many joints is checked for duplicates in linear time.
    let mut names: std::collections::HashSet<String> = std::collections::HashSet::new();
    let mut stack: Vec<Block> = Vec::new();
    let mut pending = Pending::Nothing;
    let mut has_offset: Vec<bool> = Vec::new();
    let mut has_channels: Vec<bool> = Vec::new();
    let mut children: Vec<usize> = Vec::new();
    let mut end_offset_seen = false;
    let mut started = false;

    loop {
        let Some((n, line)) = lines.next_nonempty() else {
            let what = if started {
                "the hierarchy ends before its closing braces"
            } else {
                "the hierarchy has no ROOT"
            };
            return Err(header(lines.last.max(1), what.into()));
        };
        let mut toks = line.split_ascii_whitespace();
        let first = toks.next().unwrap_or_default();
        if !matches!(pending, Pending::Nothing) && first != "{" {
            return Err(header(n, format!("expected {{, found {:?}", shorten(line))));
        }
        match first {
            "ROOT" | "JOINT" => {
                let is_root = first == "ROOT";
                if is_root && started {
                    return Err(header(n, "only one ROOT hierarchy is supported".into()));
                }
                if !is_root && !matches!(stack.last(), Some(Block::Joint(_))) {
                    return Err(header(n, "JOINT outside a joint block".into()));
                }
                if started && is_root || !started && !is_root {
                    return Err(header(n, "the hierarchy must start with ROOT".into()));
                }
                let Some(name) = toks.next().map(str::to_string) else {
                    return Err(header(n, format!("{first} without a name")));
                };
                if toks.next().is_some() {
                    return Err(header(
                        n,
                        format!("{first} {name}: text after the name (names cannot hold spaces)"),
                    ));
                }
                if !names.insert(name.clone()) {
                    return Err(header(n, format!("joint {name:?} appears twice")));
                }
                let parent = match stack.last() {
                    Some(Block::Joint(p)) => Some(*p),
                    _ => None,
                };
                if let Some(p) = parent {
                    children[p] += 1;
                }
                joints.push(Joint {
                    name,
                    parent,
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    end_site: None,
                });
                has_offset.push(false);
                has_channels.push(false);
                children.push(0);
                started = true;
                pending = Pending::Joint(joints.len() - 1);
            }
            "End" => {
                if toks.next() != Some("Site") || toks.next().is_some() {
                    return Err(header(
                        n,
                        format!("expected End Site, found {:?}", shorten(line)),
                    ));
                }
                match stack.last() {
                    Some(Block::Joint(j)) if joints[*j].end_site.is_none() => {
                        pending = Pending::EndSite(*j)
                    }
                    Some(Block::Joint(_)) => {
                        return Err(header(n, "a joint with two End Sites".into()))
                    }
                    _ => return Err(header(n, "End Site outside a joint block".into())),
                }
            }
            "{" => {
                if toks.next().is_some() {
                    return Err(header(n, "text after {".into()));
                }
                match std::mem::replace(&mut pending, Pending::Nothing) {
                    Pending::Joint(j) => stack.push(Block::Joint(j)),
                    Pending::EndSite(j) => {
                        end_offset_seen = false;
                        stack.push(Block::EndSite(j))
                    }
                    Pending::Nothing => {
                        return Err(header(n, "{ without ROOT, JOINT or End Site".into()))
                    }
                }
            }
            "}" => {
                if toks.next().is_some() {
                    return Err(header(n, "text after }".into()));
                }
                match stack.pop() {
                    Some(Block::Joint(j)) => {
                        // A leaf joint without an End Site is malformed (BVH writers always
                        // close a chain with one; bvh_anim, used before, lost such joints).
                        if children[j] == 0 && joints[j].end_site.is_none() {
                            return Err(header(
                                n,
                                format!(
                                    "joint {:?} has neither child joints nor an End Site",
                                    joints[j].name
                                ),
                            ));
                        }
                        if !has_offset[j] {
                            return Err(header(
                                n,
                                format!("joint {:?} has no OFFSET", joints[j].name),
                            ));
                        }
                    }
                    Some(Block::EndSite(j)) => {
                        if !end_offset_seen {
                            return Err(header(
                                n,
                                format!("the End Site of {:?} has no OFFSET", joints[j].name),
                            ));
                        }
                    }
                    None => return Err(header(n, "} without an open block".into())),
                }
                if stack.is_empty() {
                    break;
                }
            }
            "OFFSET" => {
                let vals: Vec<&str> = toks.collect();
                if vals.len() != 3 {
                    return Err(header(
                        n,
                        format!("OFFSET needs 3 numbers, found {}", vals.len()),
                    ));
                }
                let mut off = [0.0f32; 3];
                for (o, t) in off.iter_mut().zip(&vals) {
                    *o = parse_float(t).map_err(|k| err(n, k))?;
                }
                match stack.last() {
                    Some(Block::Joint(j)) => {
                        if std::mem::replace(&mut has_offset[*j], true) {
                            return Err(header(n, "a second OFFSET in one joint".into()));
                        }
                        joints[*j].offset = off;
                    }
                    Some(Block::EndSite(j)) => {
                        if std::mem::replace(&mut end_offset_seen, true) {
                            return Err(header(n, "a second OFFSET in one End Site".into()));
                        }
                        joints[*j].end_site = Some(off);
                    }
                    None => return Err(header(n, "OFFSET outside a block".into())),
                }
            }
            "CHANNELS" => {
                let Some(Block::Joint(j)) = stack.last() else {
                    return Err(header(n, "CHANNELS outside a joint block".into()));
                };
                let j = *j;
                if std::mem::replace(&mut has_channels[j], true) {
                    return Err(header(n, "a second CHANNELS in one joint".into()));
                }
                let count: usize = match toks.next().map(str::parse) {
                    Some(Ok(c)) => c,
                    _ => return Err(header(n, "CHANNELS needs a channel count".into())),
                };
                // Checked before anything is reserved: the count is the file's word, and a
                // joint has at most three positions and three Euler or four quaternion channels.
                if count > MAX_JOINT_CHANNELS {
                    return Err(header(
                        n,
                        format!(
                            "CHANNELS says {count}; a joint has at most {MAX_JOINT_CHANNELS} channels"
                        ),
                    ));
                }
                let mut chans = Vec::with_capacity(count);
                for t in toks {
                    let Some(c) = ChannelKind::parse(t) else {
                        return Err(header(n, format!("unknown channel {:?}", shorten(t))));
                    };
                    if chans.contains(&c) {
                        return Err(header(n, format!("channel {t} appears twice")));
                    }
                    chans.push(c);
                }
                if chans.len() != count {
                    return Err(header(
                        n,
                        format!("CHANNELS says {count} but names {}", chans.len()),
                    ));
                }
                let quats: Vec<ChannelKind> = chans
                    .iter()
                    .copied()
                    .filter(|c| c.is_quaternion())
                    .collect();
                if !quats.is_empty() {
                    use ChannelKind::{Qw, Qx, Qy, Qz};
                    if quats != [Qw, Qx, Qy, Qz] {
                        return Err(header(
                            n,
                            "quaternion channels must be all four, in the order Qw Qx Qy Qz".into(),
                        ));
                    }
                    if chans.iter().any(|c| c.is_rotation()) {
                        return Err(header(
                            n,
                            "a joint has either Euler rotation channels or quaternion channels, not both".into(),
                        ));
                    }
                }
                joints[j].channels = chans;
            }
            "MOTION" => {
                return Err(header(n, "MOTION before the hierarchy is closed".into()));
            }
            _ => {
                return Err(header(
                    n,
                    format!("unexpected {:?} in the hierarchy", shorten(line)),
                ))
            }
        }
    }

    let skeleton = Skeleton::new(joints);
    let width = skeleton.channel_count();
    if width == 0 {
        return Err(header(lines.last, "the hierarchy has no channels".into()));
    }

    match lines.next_nonempty() {
        Some((_, "MOTION")) => {}
        Some((n, l)) if l.starts_with("ROOT") => {
            return Err(header(n, "only one ROOT hierarchy is supported".into()))
        }
        Some((n, l)) => {
            return Err(err(
                n,
                ErrorKind::NoMotion(format!("found {:?}", shorten(l))),
            ))
        }
        None => {
            return Err(err(
                lines.last,
                ErrorKind::NoMotion("the file ends after the hierarchy".into()),
            ))
        }
    }

    // One line of the motion header: `parse` gives the value or `None`, and `want`
    // says what the line should look like.
    let mut header_line = |want: &str, parse: &dyn Fn(&str) -> Option<f64>| {
        let bad = |n, msg| err(n, ErrorKind::BadMotionHeader(msg));
        match lines.next_nonempty() {
            Some((n, l)) => parse(l)
                .map(|v| (n, v))
                .ok_or_else(|| bad(n, format!("expected \"{want}\", found {:?}", shorten(l)))),
            None => Err(bad(lines.last, format!("the file ends before \"{want}\""))),
        }
    };
    let (frames_line, frames) = header_line("Frames: N", &|l| {
        let rest = l.strip_prefix("Frames")?.trim_start().strip_prefix(':')?;
        rest.trim().parse::<usize>().ok().map(|f| f as f64)
    })?;
    let frames = frames as usize;
    let (_, frame_time) = header_line("Frame Time: SECONDS (positive)", &|l| {
        // Exactly the tokens `Frame`, `Time:` and the number, as other readers want.
        let t: Vec<&str> = l.split_ascii_whitespace().collect();
        match t[..] {
            ["Frame", "Time:", v] => v.parse::<f64>().ok().filter(|t| t.is_finite() && *t > 0.0),
            _ => None,
        }
    })?;

    let mut seen = 0usize;
    // Not reserved from the header's frame count (the file's word, checked only at the end):
    // the vector grows with the lines actually read.
    let mut values: Vec<f32> = Vec::new();
    while let Some((n, l)) = lines.next_nonempty() {
        if seen == frames {
            return Err(err(
                n,
                ErrorKind::FrameCount {
                    declared: frames,
                    declared_line: frames_line,
                    found: seen + 1 + lines.remaining_nonempty(),
                },
            ));
        }
        let mut count = 0usize;
        for tok in l.split_ascii_whitespace() {
            count += 1;
            if count <= width {
                values.push(parse_float(tok).map_err(|k| err(n, k))?);
            }
        }
        if count != width {
            return Err(err(
                n,
                ErrorKind::ValueCount {
                    expected: width,
                    found: count,
                },
            ));
        }
        seen += 1;
    }
    if seen != frames {
        return Err(err(
            lines.last.max(frames_line),
            ErrorKind::FrameCount {
                declared: frames,
                declared_line: frames_line,
                found: seen,
            },
        ));
    }

    Ok(Scanned {
        skeleton,
        frames,
        frame_time,
        values,
    })
}

/// A line quoted in an error, cut so a megabyte-long frame line stays readable.
fn shorten(s: &str) -> String {
    const MAX: usize = 60;
    match s.char_indices().nth(MAX) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// Lines with 1-based numbers, remembering the last one read (for errors at the end).
struct Lines<'a> {
    iter: std::iter::Enumerate<std::str::Lines<'a>>,
    last: usize,
}

impl<'a> Lines<'a> {
    fn next_nonempty(&mut self) -> Option<(usize, &'a str)> {
        for (i, l) in self.iter.by_ref() {
            self.last = i + 1;
            let l = l.trim();
            if !l.is_empty() {
                return Some((i + 1, l));
            }
        }
        None
    }

    fn remaining_nonempty(&mut self) -> usize {
        self.iter
            .by_ref()
            .filter(|(_, l)| !l.trim().is_empty())
            .count()
    }
}

#[cfg(test)]
mod tests {
    use crate::bvh::read_str;
    use std::fmt::Write;

    const CORPUS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/corpus/bvh");

    #[test]
    fn huge_channel_counts_are_errors_naming_file_and_line() {
        for n in ["18446744073709551615", "1000000000000"] {
            let name = format!("crash-channels-{n}.bvh");
            let text = std::fs::read_to_string(format!("{CORPUS}/{name}")).unwrap();
            let e = read_str(&text, &name).unwrap_err().to_string();
            assert!(e.contains(&format!("{name}:5:")), "{e}");
            assert!(e.contains("at most 7"), "{e}");
        }
        let text = std::fs::read_to_string(format!("{CORPUS}/valid-one-joint.bvh")).unwrap();
        let d = read_str(&text, "valid").unwrap();
        assert_eq!((d.frames, d.values.len()), (1, 6));
    }

    #[test]
    fn quaternion_channels_load_and_bad_sets_are_named() {
        let bvh = |ch: &str, vals: &str| {
            format!("HIERARCHY\nROOT R\n{{\nOFFSET 0 0 0\nCHANNELS {ch}\nEnd Site\n{{\nOFFSET 0 1 0\n}}\n}}\nMOTION\nFrames: 1\nFrame Time: 0.01\n{vals}\n")
        };
        let ok = bvh(
            "7 Xposition Yposition Zposition Qw Qx Qy Qz",
            "1 2 3 0.5 0.5 0.5 0.5",
        );
        let d = read_str(&ok, "q").unwrap();
        assert_eq!(
            d.skeleton.channel_names()[3..],
            ["R.Qw", "R.Qx", "R.Qy", "R.Qz"]
        );
        let m = d.motion(&crate::bvh::Selection::default()).unwrap();
        assert_eq!(m.names, ["R.Qw", "R.Qx", "R.Qy", "R.Qz"]);
        assert_eq!(m.values, [0.5; 4]);
        for (ch, says) in [
            ("4 Qx Qw Qy Qz", "in the order Qw Qx Qy Qz"),
            ("3 Qw Qx Qy", "all four"),
            ("7 Zrotation Qw Qx Qy Qz Xrotation Yrotation", "not both"),
            ("5 Zrotation Qw Qx Qy Qz", "not both"),
        ] {
            let n: usize = ch[..1].parse().unwrap();
            let vals = vec!["0"; n].join(" ");
            let e = read_str(&bvh(ch, &vals), "q").unwrap_err().to_string();
            assert!(e.contains("q:5:") && e.contains(says), "{ch}: {e}");
        }
    }

    /// 40,000 joints took 12 s to inspect with the quadratic lookups; read in one pass now
    /// (no time asserted: the test would only grow slow again).
    #[test]
    fn many_joints_read_with_their_values() {
        let joints = 40_000;
        let mut t = String::from("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 1 Zrotation\n");
        for j in 0..joints - 1 {
            write!(t, "JOINT J{j}\n{{\nOFFSET 0 1 0\nCHANNELS 1 Xrotation\n").unwrap();
            t.push_str("End Site\n{\nOFFSET 0 1 0\n}\n}\n");
        }
        t.push_str("}\nMOTION\nFrames: 2\nFrame Time: 0.01\n");
        for f in 0..2 {
            for c in 0..joints {
                write!(t, "{} ", (f * joints + c) % 7).unwrap();
            }
            t.push('\n');
        }
        let d = read_str(&t, "many").unwrap();
        assert_eq!(d.skeleton.joints().len(), joints);
        assert_eq!(d.values.len(), 2 * joints);
        assert_eq!(d.values[joints + 3], ((joints + 3) % 7) as f32);
        let (i, _) = d.skeleton.find("J39000").unwrap();
        assert_eq!(i, 39_001);
    }
}
