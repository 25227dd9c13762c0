//! Writing BVH text that [`super::load`] reads back.

use super::Skeleton;
use crate::motion::Motion;
use std::io::{self, Write};
use std::path::Path;

/// Writes `motion` as BVH with the hierarchy `skeleton`.
///
/// Every channel of the skeleton gets the motion's curve called `Joint.Channel`;
/// channels the motion lacks are written as 0 (so a rotations-only motion writes a
/// file with still root positions). Curves the skeleton lacks are ignored. Values are
/// printed in Rust's shortest round-trip form, so reading back gives the same f32s.
pub fn write<W: Write>(out: &mut W, skeleton: &Skeleton, motion: &Motion) -> io::Result<()> {
    let mut w = io::BufWriter::new(out);
    writeln!(w, "HIERARCHY")?;
    if !skeleton.joints().is_empty() {
        write_joint(&mut w, skeleton, 0, 0)?;
    }
    writeln!(w, "MOTION")?;
    writeln!(w, "Frames: {}", motion.frames())?;
    writeln!(w, "Frame Time: {}", motion.frame_time)?;
    // Frame columns follow the order in which the hierarchy is written (depth first),
    // which is the skeleton's own order whenever it came from a file.
    let mut order = Vec::with_capacity(skeleton.joints().len());
    if !skeleton.joints().is_empty() {
        preorder(skeleton, 0, &mut order);
    }
    let cols: Vec<Option<usize>> = order
        .iter()
        .flat_map(|&j| {
            let joint = &skeleton.joints()[j];
            joint
                .channels
                .iter()
                .map(move |c| format!("{}.{}", joint.name, c))
        })
        .map(|n| motion.index_of(&n))
        .collect();
    let mut line = String::new();
    for t in 0..motion.frames() {
        let frame = motion.frame(t);
        line.clear();
        for (k, col) in cols.iter().enumerate() {
            if k > 0 {
                line.push(' ');
            }
            use std::fmt::Write as _;
            let v = col.map_or(0.0, |c| frame[c]);
            let _ = write!(line, "{v}");
        }
        writeln!(w, "{line}")?;
    }
    w.flush()
}

fn preorder(sk: &Skeleton, j: usize, out: &mut Vec<usize>) {
    out.push(j);
    for (c, child) in sk.joints().iter().enumerate() {
        if child.parent == Some(j) {
            preorder(sk, c, out);
        }
    }
}

fn write_joint<W: Write>(w: &mut W, sk: &Skeleton, j: usize, depth: usize) -> io::Result<()> {
    let joint = &sk.joints()[j];
    let ind = "\t".repeat(depth);
    let kw = if joint.parent.is_none() {
        "ROOT"
    } else {
        "JOINT"
    };
    writeln!(w, "{ind}{kw} {}", joint.name)?;
    writeln!(w, "{ind}{{")?;
    let [x, y, z] = joint.offset;
    writeln!(w, "{ind}\tOFFSET {x} {y} {z}")?;
    let names: Vec<&str> = joint.channels.iter().map(|c| c.name()).collect();
    writeln!(
        w,
        "{ind}\tCHANNELS {}{}{}",
        names.len(),
        if names.is_empty() { "" } else { " " },
        names.join(" ")
    )?;
    for (c, child) in sk.joints().iter().enumerate() {
        if child.parent == Some(j) {
            write_joint(w, sk, c, depth + 1)?;
        }
    }
    if let Some([x, y, z]) = joint.end_site {
        writeln!(w, "{ind}\tEnd Site")?;
        writeln!(w, "{ind}\t{{")?;
        writeln!(w, "{ind}\t\tOFFSET {x} {y} {z}")?;
        writeln!(w, "{ind}\t}}")?;
    }
    writeln!(w, "{ind}}}")
}

/// [`write()`] into a string.
pub fn to_string(skeleton: &Skeleton, motion: &Motion) -> String {
    let mut buf = Vec::new();
    write(&mut buf, skeleton, motion).expect("writing to memory cannot fail");
    String::from_utf8(buf).expect("BVH text is UTF-8")
}

/// [`write()`] into a file.
pub fn write_file(path: &Path, skeleton: &Skeleton, motion: &Motion) -> io::Result<()> {
    let mut f = std::fs::File::create(path)?;
    write(&mut f, skeleton, motion)
}
