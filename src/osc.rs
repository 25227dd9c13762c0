//! The OSC 1.0 address space of the daemon: a pure codec over [`rosc`].
//!
//! Input (what a capture bridge sends):
//! - `/mocap/skeleton` — string performer, then one string per channel `Joint.Channel`, in the
//!   order the frames carry them;
//! - `/mocap/frame` — string performer, int32 frame index, then one float32 per channel;
//! - `/mocap/rate` — string performer, float32 frames per second: the rate the performer's
//!   frames come at, when it is not the model's (they are resampled to the model's);
//! - `/mocap/scale` — string performer, float32 factor: what the performer's position
//!   channels are multiplied by to be in the model's unit (metres into a centimetre model: 100);
//! - `/wek/inputs` — floats only, as Wekinator bridges send (performer [`WEK_PERFORMER`]);
//! - bundles (nested) of these.
//!
//! Output: `/mocap/label` — string performer, string label, int32 start frame, int32 end frame,
//! float32 score.
//!
//! Decoding never panics: anything else, or anything malformed, becomes a [`PacketError`] that
//! names the packet (address, size and what is wrong). Inside a bundle, good messages are kept
//! when a sibling is bad.

use rosc::{OscBundle, OscMessage, OscPacket, OscTime, OscType};
use std::fmt;

/// Address of a skeleton declaration.
pub const SKELETON: &str = "/mocap/skeleton";
/// Address of one frame of channel values.
pub const FRAME: &str = "/mocap/frame";
/// Address of a performer's frame rate.
pub const RATE: &str = "/mocap/rate";
/// Highest frame rate `/mocap/rate` accepts (frames per second).
pub const MAX_RATE: f32 = 10_000.0;
/// Address of a performer's position scale.
pub const SCALE: &str = "/mocap/scale";
/// Address Wekinator bridges send their input vectors to.
pub const WEK_INPUTS: &str = "/wek/inputs";
/// Address of a label event sent by the daemon.
pub const LABEL: &str = "/mocap/label";
/// Performer name given to `/wek/inputs` frames (they carry none).
pub const WEK_PERFORMER: &str = "wek";

/// Deepest bundle nesting (and array nesting inside a message) accepted. rosc decodes both
/// recursively, so an adversarial packet of nested bundles could otherwise exhaust the stack of
/// the receiving thread; no bridge nests more than once or twice.
pub const MAX_NESTING: usize = 8;

/// Longest performer name accepted, in bytes: names key the daemon's performer table and
/// appear in its logs and events, and no rig names a performer with more.
pub const MAX_PERFORMER_NAME: usize = 64;

/// Largest frame index magnitude accepted (2^40: ~290 years at 120 fps): int64 indices
/// beyond it are refused, so differences between indices never overflow downstream.
pub const MAX_FRAME_INDEX: i64 = 1 << 40;

/// One decoded input message.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// `/mocap/skeleton`: the channel names the performer's frames carry, in order.
    Skeleton {
        /// Who is moving.
        performer: String,
        /// `Joint.Channel` names.
        channels: Vec<String>,
    },
    /// `/mocap/frame` or `/wek/inputs`: one frame of channel values.
    Frame {
        /// Who is moving ([`WEK_PERFORMER`] for `/wek/inputs`).
        performer: String,
        /// The sender's frame index; `None` for `/wek/inputs`, which carries none.
        index: Option<i64>,
        /// One value per declared channel.
        values: Vec<f32>,
    },
    /// `/mocap/rate`: the frames per second the performer's frames come at.
    Rate {
        /// Who is moving.
        performer: String,
        /// Frames per second, positive and at most [`MAX_RATE`].
        fps: f32,
    },
    /// `/mocap/scale`: the factor the performer's position channels are multiplied by.
    Scale {
        /// Who is moving.
        performer: String,
        /// The factor, finite and within [`crate::units::MAX_POSITION_SCALE`] either way.
        scale: f32,
    },
}

impl Input {
    /// The performer the message is about.
    pub fn performer(&self) -> &str {
        match self {
            Input::Skeleton { performer, .. }
            | Input::Frame { performer, .. }
            | Input::Rate { performer, .. }
            | Input::Scale { performer, .. } => performer,
        }
    }
}

/// Why a packet (or one message of a bundle) was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// Not decodable as OSC 1.0 at all.
    Malformed(String),
    /// Bundles or arrays nested deeper than [`MAX_NESTING`].
    TooDeep,
    /// A well-formed message to an address this daemon does not serve.
    UnknownAddress,
    /// A known address with arguments of the wrong type or count.
    BadArguments(String),
    /// A performer name longer than [`MAX_PERFORMER_NAME`] bytes (its length).
    NameTooLong(usize),
}

/// A refused packet or message, naming what was refused and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PacketError {
    /// The message address when it could be read.
    pub address: Option<String>,
    /// Size in bytes of the UDP datagram it came in.
    pub size: usize,
    /// What is wrong.
    pub kind: ErrorKind,
}

impl PacketError {
    /// A short stable name of the reason, for counters (`malformed`, `too_deep`,
    /// `unknown_address`, `bad_arguments`, `name_too_long`).
    pub fn reason(&self) -> &'static str {
        match self.kind {
            ErrorKind::Malformed(_) => "malformed",
            ErrorKind::TooDeep => "too_deep",
            ErrorKind::UnknownAddress => "unknown_address",
            ErrorKind::BadArguments(_) => "bad_arguments",
            ErrorKind::NameTooLong(_) => "name_too_long",
        }
    }
}

impl fmt::Display for PacketError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "OSC packet of {} bytes", self.size)?;
        if let Some(a) = &self.address {
            write!(f, " to {a}")?;
        }
        match &self.kind {
            ErrorKind::Malformed(e) => write!(f, ": not valid OSC 1.0 ({e})"),
            ErrorKind::TooDeep => write!(
                f,
                ": bundles or arrays nested deeper than {MAX_NESTING} levels"
            ),
            ErrorKind::UnknownAddress => write!(
                f,
                ": unknown address (expected {SKELETON}, {FRAME}, {RATE}, {SCALE} or {WEK_INPUTS})"
            ),
            ErrorKind::BadArguments(e) => write!(f, ": {e}"),
            ErrorKind::NameTooLong(n) => write!(
                f,
                ": performer name of {n} bytes (at most {MAX_PERFORMER_NAME})"
            ),
        }
    }
}

impl std::error::Error for PacketError {}

/// Decodes one UDP datagram into its input messages, in order.
///
/// A datagram that is not OSC yields one error; a bundle yields one entry per message inside it
/// (nested bundles flattened), each either the decoded input or the reason it was refused.
pub fn decode(datagram: &[u8]) -> Vec<Result<Input, PacketError>> {
    let size = datagram.len();
    let fail = |address: Option<String>, kind| {
        vec![Err(PacketError {
            address,
            size,
            kind,
        })]
    };
    match nesting_ok(datagram) {
        Ok(()) => {}
        Err(Nesting::TooDeep) => return fail(None, ErrorKind::TooDeep),
        Err(Nesting::Malformed(e)) => return fail(None, ErrorKind::Malformed(e.into())),
    }
    let packet = match rosc::decoder::decode_udp(datagram) {
        Ok((_rest, p)) => p,
        Err(e) => return fail(peek_address(datagram), ErrorKind::Malformed(e.to_string())),
    };
    let mut out = Vec::new();
    flatten(packet, size, &mut out);
    out
}

/// Recursion is safe here: [`nesting_ok`] bounded the depth to [`MAX_NESTING`] before rosc
/// built the tree.
fn flatten(packet: OscPacket, size: usize, out: &mut Vec<Result<Input, PacketError>>) {
    match packet {
        OscPacket::Message(m) => out.push(message(m, size)),
        OscPacket::Bundle(b) => {
            for p in b.content {
                flatten(p, size, out);
            }
        }
    }
}

fn message(m: OscMessage, size: usize) -> Result<Input, PacketError> {
    let bad = |why: String| PacketError {
        address: Some(m.addr.clone()),
        size,
        kind: ErrorKind::BadArguments(why),
    };
    if let Some(OscType::String(p)) = m.args.first() {
        // Every address that names a performer (`/wek/inputs` names none).
        if p.len() > MAX_PERFORMER_NAME
            && matches!(m.addr.as_str(), SKELETON | FRAME | RATE | SCALE)
        {
            return Err(PacketError {
                address: Some(m.addr.clone()),
                size,
                kind: ErrorKind::NameTooLong(p.len()),
            });
        }
    }
    match m.addr.as_str() {
        SKELETON => {
            let mut args = m.args.iter();
            let performer = performer_arg(args.next()).map_err(&bad)?;
            let mut channels = Vec::with_capacity(m.args.len().saturating_sub(1));
            for (i, a) in args.enumerate() {
                match a {
                    OscType::String(s) if !s.is_empty() => channels.push(s.clone()),
                    other => {
                        return Err(bad(format!(
                            "channel name {} is {}, expected a non-empty string",
                            i + 1,
                            type_name(other)
                        )))
                    }
                }
            }
            if channels.is_empty() {
                return Err(bad("a skeleton needs at least one channel name".into()));
            }
            Ok(Input::Skeleton {
                performer,
                channels,
            })
        }
        FRAME => {
            let performer = performer_arg(m.args.first()).map_err(&bad)?;
            let index = match m.args.get(1) {
                Some(OscType::Int(i)) => *i as i64,
                Some(OscType::Long(i)) if i.unsigned_abs() <= MAX_FRAME_INDEX as u64 => *i,
                Some(OscType::Long(i)) => {
                    return Err(bad(format!("frame index {i} is beyond ±{MAX_FRAME_INDEX}")))
                }
                Some(other) => {
                    return Err(bad(format!(
                        "frame index is {}, expected int32",
                        type_name(other)
                    )))
                }
                None => return Err(bad("missing frame index (int32)".into())),
            };
            let values = numbers(&m.args[2..]).map_err(&bad)?;
            if values.is_empty() {
                return Err(bad("a frame needs at least one value".into()));
            }
            Ok(Input::Frame {
                performer,
                index: Some(index),
                values,
            })
        }
        RATE => {
            let performer = performer_arg(m.args.first()).map_err(&bad)?;
            let fps = one_float(&m.args, "frames per second").map_err(&bad)?;
            if !(fps > 0.0 && fps <= MAX_RATE) {
                return Err(bad(format!(
                    "frame rate {fps} is not between 0 and {MAX_RATE} frames per second"
                )));
            }
            Ok(Input::Rate { performer, fps })
        }
        SCALE => {
            let performer = performer_arg(m.args.first()).map_err(&bad)?;
            let scale = one_float(&m.args, "position scale").map_err(&bad)?;
            let scale = crate::units::check_scale(scale).map_err(|e| bad(e.to_string()))?;
            Ok(Input::Scale { performer, scale })
        }
        WEK_INPUTS => {
            let values = numbers(&m.args).map_err(&bad)?;
            if values.is_empty() {
                return Err(bad("/wek/inputs needs at least one float".into()));
            }
            Ok(Input::Frame {
                performer: WEK_PERFORMER.to_string(),
                index: None,
                values,
            })
        }
        _ => Err(PacketError {
            address: Some(m.addr.clone()),
            size,
            kind: ErrorKind::UnknownAddress,
        }),
    }
}

fn performer_arg(a: Option<&OscType>) -> Result<String, String> {
    match a {
        Some(OscType::String(s)) if !s.is_empty() => Ok(s.clone()),
        Some(other) => Err(format!(
            "performer is {}, expected a non-empty string",
            type_name(other)
        )),
        None => Err("missing performer (string)".into()),
    }
}

/// Channel values: float32 as the address space says; float64 and int32 are taken too, because
/// patchers (Max, Pd) and Python senders produce them without being asked.
fn numbers(args: &[OscType]) -> Result<Vec<f32>, String> {
    let mut v = Vec::with_capacity(args.len());
    for (i, a) in args.iter().enumerate() {
        let x = match a {
            OscType::Float(f) => *f,
            OscType::Double(d) => *d as f32,
            OscType::Int(n) => *n as f32,
            other => {
                return Err(format!(
                    "value {} is {}, expected float32",
                    i + 1,
                    type_name(other)
                ))
            }
        };
        if !x.is_finite() {
            return Err(format!("value {} is {x}, expected a finite number", i + 1));
        }
        v.push(x);
    }
    Ok(v)
}

fn type_name(a: &OscType) -> &'static str {
    match a {
        OscType::Int(_) => "int32",
        OscType::Float(_) => "float32",
        OscType::String(s) if s.is_empty() => "an empty string",
        OscType::String(_) => "a string",
        OscType::Blob(_) => "a blob",
        OscType::Time(_) => "a time tag",
        OscType::Long(_) => "int64",
        OscType::Double(_) => "float64",
        OscType::Char(_) => "a char",
        OscType::Color(_) => "a color",
        OscType::Midi(_) => "a MIDI message",
        OscType::Bool(_) => "a bool",
        OscType::Array(_) => "an array",
        OscType::Nil => "nil",
        OscType::Inf => "infinitum",
    }
}

/// The address string at the start of a datagram, if it is readable, for error messages.
fn peek_address(d: &[u8]) -> Option<String> {
    let end = d.iter().position(|&b| b == 0)?;
    let s = std::str::from_utf8(&d[..end]).ok()?;
    (s.starts_with('/') && end <= 256).then(|| s.to_string())
}

enum Nesting {
    TooDeep,
    Malformed(&'static str),
}

/// Walks bundle framing and message type tags (without decoding arguments) to refuse nesting
/// deeper than [`MAX_NESTING`] before rosc recurses into it. Framing errors it meets are left to
/// rosc to report in full, except those that stop the walk.
///
/// The walk agrees with rosc on where every element's type tags are: OSC 1.0 wants every
/// bundle element's size to be a multiple of 4, and this refuses any other, so an element never
/// starts off the 4-byte grid that rosc pads against (it counts padding from the datagram's
/// start, this from each element's, and the two only agree on the grid). Offsets are taken from
/// the datagram's start anyway, and the walk keeps its own stack, so no input depth recurses.
fn nesting_ok(d: &[u8]) -> Result<(), Nesting> {
    // (start, end, depth) of packets still to look at; at most MAX_NESTING + 1 bundles are open
    // at once, but a bundle may list many siblings, so this grows with the datagram (≤ size/4).
    let mut todo: Vec<(usize, usize, usize)> = vec![(0, d.len(), 0)];
    while let Some((start, end, depth)) = todo.pop() {
        if depth > MAX_NESTING {
            return Err(Nesting::TooDeep);
        }
        let p = &d[start..end];
        if p.starts_with(b"#bundle\0") {
            if p.len() < 16 {
                return Err(Nesting::Malformed("bundle shorter than its header"));
            }
            let mut at = start + 16;
            while end - at >= 4 {
                let n = u32::from_be_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]]) as usize;
                if !n.is_multiple_of(4) {
                    return Err(Nesting::Malformed(
                        "bundle element size is not a multiple of 4 (OSC 1.0)",
                    ));
                }
                let elem_end = (at + 4)
                    .checked_add(n)
                    .filter(|&e| e <= end)
                    .ok_or(Nesting::Malformed("bundle element longer than the bundle"))?;
                todo.push((at + 4, elem_end, depth + 1));
                at = elem_end;
            }
            continue;
        }
        // A message: skip the padded address, then count '[' depth in the type tag string.
        let Some(len) = p.iter().position(|&b| b == 0) else {
            continue;
        };
        // Padding to the next multiple of 4 from the datagram's start, as rosc counts it.
        let tags_at = ((start + len + 4) & !3).min(end);
        let tags = &d[tags_at..end];
        let tags = &tags[..tags.iter().position(|&b| b == 0).unwrap_or(tags.len())];
        let mut level = 0usize;
        for &t in tags {
            match t {
                b'[' => {
                    level += 1;
                    if depth + level > MAX_NESTING {
                        return Err(Nesting::TooDeep);
                    }
                }
                b']' => level = level.saturating_sub(1),
                _ => {}
            }
        }
    }
    Ok(())
}

fn encode_message(addr: &str, args: Vec<OscType>) -> Vec<u8> {
    // rosc only fails to encode unrepresentable time tags, which these messages never carry.
    rosc::encoder::encode(&OscPacket::Message(OscMessage {
        addr: addr.to_string(),
        args,
    }))
    .expect("OSC messages of strings, ints and floats always encode")
}

/// The one float32 after the performer of `/mocap/rate` and `/mocap/scale` (`what` names it
/// in the message).
fn one_float(args: &[OscType], what: &str) -> Result<f32, String> {
    match args.get(1..).unwrap_or(&[]) {
        [a] => Ok(numbers(std::slice::from_ref(a))?[0]),
        [] => Err(format!("missing {what} (float32)")),
        more => Err(format!(
            "{} arguments after the performer, expected one (float32 {what})",
            more.len()
        )),
    }
}

/// Encodes `/mocap/skeleton`.
pub fn encode_skeleton(performer: &str, channels: &[String]) -> Vec<u8> {
    let mut args = Vec::with_capacity(channels.len() + 1);
    args.push(OscType::String(performer.to_string()));
    args.extend(channels.iter().map(|c| OscType::String(c.clone())));
    encode_message(SKELETON, args)
}

/// A message of `addr` holding the performer and one float32 (see [`one_float`]).
fn encode_one_float(addr: &str, performer: &str, v: f32) -> Vec<u8> {
    let args = vec![OscType::String(performer.to_string()), OscType::Float(v)];
    encode_message(addr, args)
}

/// Encodes `/mocap/rate`.
pub fn encode_rate(performer: &str, fps: f32) -> Vec<u8> {
    encode_one_float(RATE, performer, fps)
}

/// Encodes `/mocap/scale`.
pub fn encode_scale(performer: &str, scale: f32) -> Vec<u8> {
    encode_one_float(SCALE, performer, scale)
}

/// Encodes `/mocap/frame`. Frame indices beyond the int32 range wrap, as a bridge's counter would.
pub fn encode_frame(performer: &str, index: i64, values: &[f32]) -> Vec<u8> {
    let mut args = Vec::with_capacity(values.len() + 2);
    args.push(OscType::String(performer.to_string()));
    args.push(OscType::Int(index as i32));
    args.extend(values.iter().map(|&v| OscType::Float(v)));
    encode_message(FRAME, args)
}

/// Encodes `/wek/inputs`.
pub fn encode_wek_inputs(values: &[f32]) -> Vec<u8> {
    encode_message(
        WEK_INPUTS,
        values.iter().map(|&v| OscType::Float(v)).collect(),
    )
}

/// Encodes `/mocap/label`. Frame numbers beyond the int32 range saturate.
pub fn encode_label(
    performer: &str,
    label: &str,
    start_frame: i64,
    end_frame: i64,
    score: f32,
) -> Vec<u8> {
    let clamp = |f: i64| f.clamp(i32::MIN as i64, i32::MAX as i64) as i32;
    encode_message(
        LABEL,
        vec![
            OscType::String(performer.to_string()),
            OscType::String(label.to_string()),
            OscType::Int(clamp(start_frame)),
            OscType::Int(clamp(end_frame)),
            OscType::Float(score),
        ],
    )
}

/// A decoded `/mocap/label`, for receivers written in Rust (tests, tools).
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    /// Who moved.
    pub performer: String,
    /// The class label.
    pub label: String,
    /// First frame of the gesture (sender's frame index).
    pub start_frame: i32,
    /// Last frame of the gesture.
    pub end_frame: i32,
    /// The classifier's log score.
    pub score: f32,
}

/// Decodes `/mocap/label` messages from a datagram (also inside bundles); other messages are
/// skipped.
pub fn decode_labels(datagram: &[u8]) -> Result<Vec<Label>, PacketError> {
    let size = datagram.len();
    if let Err(e) = nesting_ok(datagram) {
        return Err(PacketError {
            address: None,
            size,
            kind: match e {
                Nesting::TooDeep => ErrorKind::TooDeep,
                Nesting::Malformed(m) => ErrorKind::Malformed(m.into()),
            },
        });
    }
    let packet = rosc::decoder::decode_udp(datagram)
        .map_err(|e| PacketError {
            address: peek_address(datagram),
            size,
            kind: ErrorKind::Malformed(e.to_string()),
        })?
        .1;
    let mut stack = vec![packet];
    let mut out = Vec::new();
    while let Some(p) = stack.pop() {
        match p {
            OscPacket::Bundle(b) => stack.extend(b.content.into_iter().rev()),
            OscPacket::Message(m) if m.addr == LABEL => match m.args.as_slice() {
                [OscType::String(p), OscType::String(l), OscType::Int(s), OscType::Int(e), OscType::Float(sc)] => {
                    out.push(Label {
                        performer: p.clone(),
                        label: l.clone(),
                        start_frame: *s,
                        end_frame: *e,
                        score: *sc,
                    })
                }
                _ => {
                    return Err(PacketError {
                        address: Some(m.addr.clone()),
                        size,
                        kind: ErrorKind::BadArguments(
                            "expected string, string, int32, int32, float32".into(),
                        ),
                    })
                }
            },
            OscPacket::Message(_) => {}
        }
    }
    Ok(out)
}

/// Wraps already-encoded messages in one bundle (immediate time tag), as bridges do to send a
/// skeleton and a frame together.
pub fn encode_bundle(messages: &[Vec<u8>]) -> Vec<u8> {
    let content = messages
        .iter()
        .filter_map(|m| rosc::decoder::decode_udp(m).ok().map(|(_, p)| p))
        .collect();
    rosc::encoder::encode(&OscPacket::Bundle(OscBundle {
        timetag: OscTime {
            seconds: 0,
            fractional: 1,
        },
        content,
    }))
    .expect("bundles of decodable messages always encode")
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("J{i}.Zrotation")).collect()
    }

    /// `addr` from performer "ana" with `args` is refused as bad arguments, saying `why`
    /// and naming the address.
    fn refused_naming(addr: &str, args: Vec<OscType>, why: &str) {
        let mut a = vec![OscType::String("ana".into())];
        a.extend(args);
        let e = decode(&encode_message(addr, a))[0].clone().unwrap_err();
        assert_eq!(e.reason(), "bad_arguments");
        assert!(e.to_string().contains(why), "{e}");
        assert!(e.to_string().contains(addr), "{e}");
    }

    #[test]
    fn skeleton_and_frame_round_trip() {
        let sk = decode(&encode_skeleton("ana", &names(3)));
        assert_eq!(
            sk,
            vec![Ok(Input::Skeleton {
                performer: "ana".into(),
                channels: names(3)
            })]
        );
        let fr = decode(&encode_frame("ana", 41, &[1.0, -2.5, 3.0]));
        assert_eq!(
            fr,
            vec![Ok(Input::Frame {
                performer: "ana".into(),
                index: Some(41),
                values: vec![1.0, -2.5, 3.0]
            })]
        );
        let wk = decode(&encode_wek_inputs(&[0.5, 0.25]));
        assert_eq!(
            wk,
            vec![Ok(Input::Frame {
                performer: WEK_PERFORMER.into(),
                index: None,
                values: vec![0.5, 0.25]
            })]
        );
    }

    #[test]
    fn rate_round_trips_and_bad_rates_are_named() {
        assert_eq!(
            decode(&encode_rate("ana", 120.0)),
            vec![Ok(Input::Rate {
                performer: "ana".into(),
                fps: 120.0
            })]
        );
        for (args, why) in [
            (vec![], "missing frames per second"),
            (vec![OscType::Float(0.0)], "frame rate 0"),
            (vec![OscType::Float(-30.0)], "frame rate -30"),
            (vec![OscType::Float(f32::NAN)], "finite"),
            (vec![OscType::Float(1e6)], "frame rate 1000000"),
            (vec![OscType::String("x".into())], "a string"),
            (
                vec![OscType::Float(1.0), OscType::Float(2.0)],
                "expected one",
            ),
        ] {
            refused_naming(RATE, args, why);
        }
    }

    #[test]
    fn scale_round_trips_and_bad_scales_are_named() {
        assert_eq!(
            decode(&encode_scale("ana", 100.0)),
            vec![Ok(Input::Scale {
                performer: "ana".into(),
                scale: 100.0
            })]
        );
        for (args, why) in [
            (vec![], "missing position scale"),
            (vec![OscType::Float(0.0)], "position scale 0"),
            (vec![OscType::Float(-100.0)], "position scale -100"),
            (vec![OscType::Float(f32::INFINITY)], "finite"),
            (vec![OscType::Float(1e9)], "position scale 1000000000"),
        ] {
            refused_naming(SCALE, args, why);
        }
    }

    #[test]
    fn nested_bundles_flatten_in_order_and_keep_good_siblings() {
        let inner = encode_bundle(&[
            encode_frame("b", 1, &[1.0]),
            encode_message("/nope", vec![OscType::Int(3)]),
        ]);
        let outer = encode_bundle(&[encode_skeleton("b", &names(1)), inner]);
        let got = decode(&outer);
        assert_eq!(got.len(), 3);
        assert!(matches!(got[0], Ok(Input::Skeleton { .. })));
        assert!(matches!(got[1], Ok(Input::Frame { index: Some(1), .. })));
        let e = got[2].clone().unwrap_err();
        assert_eq!(e.address.as_deref(), Some("/nope"));
        assert_eq!(e.reason(), "unknown_address");
        assert_eq!(e.size, outer.len());
    }

    #[test]
    fn bad_arguments_name_address_and_problem() {
        let m = encode_message(
            FRAME,
            vec![OscType::String("a".into()), OscType::Float(1.0)],
        );
        let e = decode(&m).remove(0).unwrap_err();
        assert_eq!(e.reason(), "bad_arguments");
        let text = e.to_string();
        assert!(text.contains("/mocap/frame"), "{text}");
        assert!(text.contains("frame index"), "{text}");
        assert!(text.contains(&format!("{} bytes", m.len())), "{text}");

        let m = encode_message(SKELETON, vec![OscType::String("a".into())]);
        assert_eq!(
            decode(&m)[0].as_ref().unwrap_err().reason(),
            "bad_arguments"
        );
        let m = encode_message(
            FRAME,
            vec![
                OscType::String("a".into()),
                OscType::Int(0),
                OscType::Float(f32::NAN),
            ],
        );
        assert!(decode(&m)[0]
            .as_ref()
            .unwrap_err()
            .to_string()
            .contains("finite"));
    }

    #[test]
    fn lenient_numbers_are_taken() {
        let m = encode_message(
            FRAME,
            vec![
                OscType::String("a".into()),
                OscType::Long(7),
                OscType::Double(1.5),
                OscType::Int(2),
            ],
        );
        assert_eq!(
            decode(&m),
            vec![Ok(Input::Frame {
                performer: "a".into(),
                index: Some(7),
                values: vec![1.5, 2.0]
            })]
        );
    }

    #[test]
    fn garbage_is_malformed_not_a_panic() {
        for d in [&b""[..], b"hello", b"/mocap/frame\0\0\0\0,sif\0\0\0\0"] {
            let got = decode(d);
            assert_eq!(got.len(), 1);
            assert_eq!(got[0].as_ref().unwrap_err().reason(), "malformed", "{d:?}");
        }
    }

    #[test]
    fn deep_nesting_is_refused_before_rosc_recurses() {
        let mut p = encode_frame("a", 0, &[1.0]);
        for _ in 0..MAX_NESTING {
            p = encode_bundle(&[p]);
        }
        assert!(decode(&p)[0].is_ok(), "MAX_NESTING levels are accepted");
        // Build deeper nesting by hand: encode_bundle would go through rosc itself.
        let mut deep = p;
        for _ in 0..10_000 {
            let mut b = b"#bundle\0\0\0\0\0\0\0\0\x01".to_vec();
            b.extend((deep.len() as u32).to_be_bytes());
            b.extend(&deep);
            deep = b;
        }
        assert_eq!(decode(&deep)[0].as_ref().unwrap_err().reason(), "too_deep");

        let mut tags = String::from(",");
        tags.extend(std::iter::repeat_n('[', 5000));
        tags.extend(std::iter::repeat_n(']', 5000));
        let mut m = b"/x\0\0".to_vec();
        m.extend(tags.as_bytes());
        m.extend(std::iter::repeat_n(0, 4 - tags.len() % 4));
        assert_eq!(decode(&m)[0].as_ref().unwrap_err().reason(), "too_deep");
    }

    /// The datagram that overflowed the receiver's stack: a bundle whose first element is 9
    /// bytes, then an element whose type tags hold 32,700 nested arrays where rosc (padding from
    /// the datagram's start) reads them but a walk padding from the element's start did not.
    #[test]
    fn unaligned_bundle_element_is_refused_not_recursed() {
        let d = include_bytes!("../tests/corpus/osc/crash-unaligned-element-deep-arrays.bin");
        let got = decode(d);
        assert_eq!(got.len(), 1);
        let e = got[0].as_ref().unwrap_err();
        assert_eq!(e.reason(), "malformed", "{e}");
        assert!(e.to_string().contains("multiple of 4"), "{e}");

        // Any element size off the 4-byte grid is refused, even a harmless one.
        let m = encode_frame("a", 0, &[1.0]);
        let mut b = b"#bundle\0\0\0\0\0\0\0\0\x01".to_vec();
        b.extend(((m.len() + 1) as u32).to_be_bytes());
        b.extend(&m);
        b.push(0);
        assert_eq!(decode(&b)[0].as_ref().unwrap_err().reason(), "malformed");
    }

    /// The depth walk and rosc agree on aligned input too: arrays nested past the limit in a
    /// message that sits inside a bundle are refused.
    #[test]
    fn deep_arrays_inside_a_bundle_are_refused() {
        let mut tags = String::from(",");
        tags.extend(std::iter::repeat_n('[', 100));
        tags.extend(std::iter::repeat_n(']', 100));
        let mut m = b"/xyz\0\0\0\0".to_vec();
        m.extend(tags.as_bytes());
        m.extend(std::iter::repeat_n(0, 4 - tags.len() % 4));
        let mut b = b"#bundle\0\0\0\0\0\0\0\0\x01".to_vec();
        b.extend((m.len() as u32).to_be_bytes());
        b.extend(&m);
        assert_eq!(decode(&b)[0].as_ref().unwrap_err().reason(), "too_deep");
    }

    #[test]
    fn long_names_and_huge_indices_are_refused() {
        let ok = "p".repeat(MAX_PERFORMER_NAME);
        assert!(decode(&encode_frame(&ok, 0, &[1.0]))[0].is_ok());
        let long = "p".repeat(MAX_PERFORMER_NAME + 1);
        for d in [
            encode_frame(&long, 0, &[1.0]),
            encode_skeleton(&long, &names(1)),
            encode_rate(&long, 30.0),
            encode_scale(&long, 100.0),
        ] {
            let e = decode(&d).remove(0).unwrap_err();
            assert_eq!(e.reason(), "name_too_long");
            assert!(e.to_string().contains("65 bytes"), "{e}");
        }
        let m = encode_message(
            FRAME,
            vec![
                OscType::String("a".into()),
                OscType::Long(i64::MIN),
                OscType::Float(1.0),
            ],
        );
        assert_eq!(
            decode(&m)[0].as_ref().unwrap_err().reason(),
            "bad_arguments"
        );
    }

    #[test]
    fn label_round_trips() {
        let d = encode_label("ana", "wave", 10, 52, -3.5);
        assert_eq!(
            decode_labels(&d).unwrap(),
            vec![Label {
                performer: "ana".into(),
                label: "wave".into(),
                start_frame: 10,
                end_frame: 52,
                score: -3.5
            }]
        );
        // The daemon does not take its own output as input.
        assert_eq!(
            decode(&d)[0].as_ref().unwrap_err().reason(),
            "unknown_address"
        );
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let _ = decode(&bytes);
            let _ = decode_labels(&bytes);
        }

        #[test]
        fn mutated_frames_never_panic(
            values in proptest::collection::vec(-1e3f32..1e3, 1..40),
            flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
            cut in any::<prop::sample::Index>(),
        ) {
            let mut d = encode_bundle(&[encode_skeleton("p", &names(values.len())),
                                        encode_frame("p", 3, &values)]);
            for (i, b) in flips {
                let i = i.index(d.len());
                d[i] ^= b;
            }
            d.truncate(cut.index(d.len() + 1));
            for r in decode(&d) {
                if let Err(e) = r {
                    prop_assert!(!e.to_string().is_empty());
                }
            }
        }
    }
}
