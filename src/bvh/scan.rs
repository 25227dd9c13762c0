//! The validating pre-scan: a strict tokeniser of the whole file that builds the
//! [`Skeleton`] and checks every frame line before bvh_anim sees the text.
//!
//! Why it exists: bvh_anim 0.4 panics on several malformed hierarchies, accepts NaN
//! and inf silently and reports a wrong value count without a line. Scanning first
//! turns every such case into a [`BvhError`] that names the 1-based line.

use super::{BvhError, ChannelKind, ErrorKind, Joint, Skeleton};

/// What the scan learned: the hierarchy and the motion header.
pub(super) struct Scanned {
    pub skeleton: Skeleton,
    pub frames: usize,
    pub frame_time: f64,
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
                if joints.iter().any(|j| j.name == name) {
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
                        // bvh_anim only records a leaf joint when its End Site closes.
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
        // bvh_anim wants exactly the tokens `Frame`, `Time:` and the number.
        let t: Vec<&str> = l.split_ascii_whitespace().collect();
        match t[..] {
            ["Frame", "Time:", v] => v.parse::<f64>().ok().filter(|t| t.is_finite() && *t > 0.0),
            _ => None,
        }
    })?;

    let mut seen = 0usize;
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
                parse_float(tok).map_err(|k| err(n, k))?;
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
