//! Loading, selecting, unwrapping, validating and writing BVH files.

use crate::common::data::shared_data;
use motionwarp::bvh::{self, ErrorKind, RootPosition, Selection};
use std::path::PathBuf;

/// Two joints with different channel sets and rotation orders, and end sites.
const SMALL: &str = "HIERARCHY
ROOT Base
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Hips
\t{
\t\tOFFSET 1 2 3
\t\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\t\tJOINT Arm
\t\t{
\t\t\tOFFSET 0 1 0
\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 1 0
\t\t\t}
\t\t}
\t\tJOINT Leg
\t\t{
\t\t\tOFFSET 0 -1 0
\t\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 -1 0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.04
0 0 0 0 0 0  5 90 1  170 10 20  1 2 3  4 5 6
0 0 0 0 0 0  6 91 1  179 11 21  1 2 3  4 5 6
0 0 0 0 0 0  7 92 1  -175 12 22  1 2 -170 4 5 6
";

fn names(m: &motionwarp::motion::Motion) -> Vec<&str> {
    m.names.iter().map(String::as_str).collect()
}

#[test]
fn default_selection_is_every_rotation_in_file_order() {
    let m = bvh::load_str(SMALL, "small", &Selection::default()).unwrap();
    assert_eq!(
        names(&m),
        [
            "Base.Zrotation",
            "Base.Xrotation",
            "Base.Yrotation",
            "Hips.Zrotation",
            "Hips.Xrotation",
            "Hips.Yrotation",
            "Arm.Zrotation",
            "Arm.Yrotation",
            "Arm.Xrotation",
            "Leg.Xrotation",
            "Leg.Yrotation",
            "Leg.Zrotation",
        ]
    );
    assert_eq!(m.frames(), 3);
    assert!((m.frame_time - 0.04).abs() < 1e-7);
    assert_eq!(m.source, "small");
    assert_eq!(
        m.curve(m.index_of("Hips.Xrotation").unwrap()),
        [10.0, 11.0, 12.0]
    );
}

#[test]
fn rotations_are_unwrapped_positions_are_not() {
    let m = bvh::load_str(SMALL, "small", &Selection::default()).unwrap();
    // 179 → -175 is a step of +6 across the seam, not -354.
    assert_eq!(
        m.curve(m.index_of("Hips.Zrotation").unwrap()),
        [170.0, 179.0, 185.0]
    );
    // 3 → -170 is a step of -173: within ±180, left alone.
    assert_eq!(
        m.curve(m.index_of("Arm.Xrotation").unwrap()),
        [3.0, 3.0, -170.0]
    );
    let raw = bvh::read_str(SMALL, "small").unwrap();
    assert_eq!(raw.values[2 * 18 + 9], -175.0, "read keeps raw values");
}

#[test]
fn unwrap_removes_every_jump_and_keeps_multiples_of_360() {
    let mut s = vec![170.0, -170.0, -10.0, 170.0, -170.0, 150.0, -150.0, 100.0];
    let raw = s.clone();
    bvh::unwrap_degrees(&mut s);
    for w in s.windows(2) {
        assert!((w[1] - w[0]).abs() <= 180.0, "{s:?}");
    }
    for (u, r) in s.iter().zip(&raw) {
        let k = (u - r) / 360.0;
        assert!((k - k.round()).abs() < 1e-6, "{u} vs {r}");
    }
    assert_eq!(s[0], 170.0);
    assert_eq!(s[1], 190.0);
}

#[test]
fn root_position_picks_the_first_joint_that_moves() {
    let text = SMALL.replace("0 0 0 0 0 0  7 92 1", "0 0 0 0 0 0  7 92 1.5");
    // Base's positions are all zero, Hips' move: Auto picks Hips.
    let m = bvh::load_str(&text, "s", &Selection::default().with_root_position()).unwrap();
    assert_eq!(
        &names(&m)[..6],
        [
            "Base.Zrotation",
            "Base.Xrotation",
            "Base.Yrotation",
            "Hips.Xposition",
            "Hips.Yposition",
            "Hips.Zposition"
        ]
    );
    assert_eq!(
        m.curve(m.index_of("Hips.Xposition").unwrap()),
        [5.0, 6.0, 7.0]
    );
    assert_eq!(m.curves(), 15);
    // Naming the joint overrides the choice.
    let m = bvh::load_str(&text, "s", &Selection::default().with_position_of("Base")).unwrap();
    assert_eq!(
        &names(&m)[..3],
        ["Base.Xposition", "Base.Yposition", "Base.Zposition"]
    );
    // Nothing moves: Auto falls back to the first joint with positions.
    let still = bvh::read_str(SMALL, "s").unwrap();
    let mut still = still;
    for t in 0..3 {
        for c in 6..9 {
            still.values[t * 18 + c] = 1.0;
        }
    }
    assert_eq!(still.moving_position_joint(), Some(0));
}

#[test]
fn joint_filter_keeps_file_order_and_rejects_unknown_names() {
    let sel = Selection::default().only_joints(&["Leg", "Arm"]);
    let m = bvh::load_str(SMALL, "s", &sel).unwrap();
    assert_eq!(
        names(&m),
        [
            "Arm.Zrotation",
            "Arm.Yrotation",
            "Arm.Xrotation",
            "Leg.Xrotation",
            "Leg.Yrotation",
            "Leg.Zrotation"
        ]
    );
    let e = bvh::load_str(SMALL, "s", &Selection::default().only_joints(&["Tail"])).unwrap_err();
    assert!(
        matches!(e.kind, ErrorKind::UnknownJoint(ref n) if n == "Tail"),
        "{e}"
    );
    let sel = Selection {
        root_position: RootPosition::Joint("Arm".into()),
        joints: None,
    };
    let e = bvh::load_str(SMALL, "s", &sel).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::NoPosition(_)), "{e}");
}

#[test]
fn skeleton_keeps_hierarchy_and_rotation_orders() {
    let d = bvh::read_str(SMALL, "s").unwrap();
    let j = d.skeleton.joints();
    assert_eq!(j.len(), 4);
    assert_eq!(j[0].parent, None);
    assert_eq!(j[2].name, "Arm");
    assert_eq!(j[2].parent, Some(1));
    assert_eq!(j[3].parent, Some(1));
    assert_eq!(j[1].offset, [1.0, 2.0, 3.0]);
    assert_eq!(j[2].end_site, Some([0.0, 1.0, 0.0]));
    assert_eq!(j[1].end_site, None);
    assert_eq!(j[1].rotation_order(), "ZXY");
    assert_eq!(j[2].rotation_order(), "ZYX");
    assert_eq!(j[3].rotation_order(), "XYZ");
    assert_eq!(d.skeleton.first_channel(3), 15);
    assert_eq!(d.skeleton.channel_names()[12], "Arm.Zrotation");
}

#[test]
fn write_then_read_gives_the_same_file_content() {
    let d = bvh::read_str(SMALL, "s").unwrap();
    let all = motionwarp::motion::Motion::new(
        d.skeleton.channel_names(),
        d.frame_time as f32,
        "s".into(),
        d.values.clone(),
    );
    let text = bvh::to_string(&d.skeleton, &all);
    let back = bvh::read_str(&text, "back").unwrap();
    assert_eq!(back.skeleton, d.skeleton);
    assert_eq!(back.values, d.values);
    assert_eq!(back.frames, 3);
    assert!((back.frame_time - d.frame_time).abs() < 1e-7);
    // A motion with only some curves writes zeros for the rest.
    let rot = bvh::load_str(SMALL, "s", &Selection::default()).unwrap();
    let back = bvh::load_str(
        &bvh::to_string(&d.skeleton, &rot),
        "b",
        &Selection::default(),
    )
    .unwrap();
    assert_eq!(back.values, rot.values);
    let raw = bvh::read_str(&bvh::to_string(&d.skeleton, &rot), "b").unwrap();
    assert_eq!(raw.values[6], 0.0, "Hips.Xposition was not in the motion");
}

// ---- validation: every bad file is an error naming the file and the line ----

fn bad(text: &str) -> bvh::BvhError {
    match bvh::load_str(text, "bad.bvh", &Selection::default()) {
        Ok(m) => panic!("accepted a bad file: {m:?}"),
        Err(e) => {
            assert_eq!(e.file, "bad.bvh");
            assert!(e.to_string().starts_with("bad.bvh:"), "{e}");
            e
        }
    }
}

/// 1-based line of the line of `text` that is `needle` (trimmed), else the first containing it.
fn line_of(text: &str, needle: &str) -> usize {
    let exact = text.lines().position(|l| l.trim() == needle);
    exact.unwrap_or_else(|| text.lines().position(|l| l.contains(needle)).unwrap()) + 1
}

#[test]
fn wrong_value_count_names_the_line() {
    for (from, to, want) in [
        ("0 0 0 0 0 0  6 91 1  179", "0 0 0 0 0  6 91 1  179", 17),
        ("1 2 -170 4 5 6", "1 2 -170 4 5 6 7", 19),
    ] {
        let text = SMALL.replace(from, to);
        let e = bad(&text);
        assert!(
            matches!(e.kind, ErrorKind::ValueCount { expected: 18, found } if found == want),
            "{e}"
        );
        assert_eq!(e.line, Some(line_of(&text, to)));
    }
}

#[test]
fn nan_inf_and_garbage_values_name_the_line() {
    for (tok, nonfinite) in [
        ("nan", true),
        ("NaN", true),
        ("inf", true),
        ("-inf", true),
        ("1e99", true),
        ("1.2.3", false),
        ("x", false),
    ] {
        let text = SMALL.replace("7 92 1", &format!("7 {tok} 1"));
        let e = bad(&text);
        assert_eq!(e.line, Some(line_of(&text, "-175 12 22")), "{tok}: {e}");
        match (&e.kind, nonfinite) {
            (ErrorKind::NonFinite(t), true) | (ErrorKind::BadNumber(t), false) => {
                assert_eq!(t, tok)
            }
            _ => panic!("{tok}: {e}"),
        }
    }
}

#[test]
fn missing_motion_section_is_an_error() {
    let cut = &SMALL[..SMALL.find("MOTION").unwrap()];
    let e = bad(cut);
    assert!(matches!(e.kind, ErrorKind::NoMotion(_)), "{e}");
    assert_eq!(e.line, Some(cut.lines().count()));
    let text = SMALL.replace("MOTION", "MOTIONS");
    let e = bad(&text);
    assert!(matches!(e.kind, ErrorKind::NoMotion(_)), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "MOTIONS")));
}

#[test]
fn frame_count_disagreeing_with_the_data_is_an_error() {
    // Truncated: fewer frame lines than declared.
    let cut = &SMALL[..SMALL.find("0 0 0 0 0 0  7 92").unwrap()];
    let e = bad(cut);
    assert!(
        matches!(
            e.kind,
            ErrorKind::FrameCount {
                declared: 3,
                found: 2,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(e.line, Some(cut.lines().count()));
    // More frame lines than declared: the first extra line is named.
    let text = SMALL.replace("Frames: 3", "Frames: 2");
    let e = bad(&text);
    assert!(
        matches!(
            e.kind,
            ErrorKind::FrameCount {
                declared: 2,
                found: 3,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(e.line, Some(line_of(&text, "-175 12 22")));
    // A truncated last line is a value-count error on that line.
    let cut = &SMALL[..SMALL.len() - 8];
    let e = bad(cut);
    assert!(matches!(e.kind, ErrorKind::ValueCount { .. }), "{e}");
    assert_eq!(e.line, Some(cut.lines().count()));
}

#[test]
fn bad_motion_headers_are_errors() {
    for (from, to) in [
        ("Frames: 3", "Frames: three"),
        ("Frames: 3", "Frame: 3"),
        ("Frame Time: 0.04", "Frame Time: -1"),
        ("Frame Time: 0.04", "Frame Time: nan"),
        ("Frame Time: 0.04", "Frametime 0.04"),
        ("Frame Time: 0.04", "Frame Time:0.04"),
        ("Frame Time: 0.04", "Frame Time: 0.04 s"),
    ] {
        let text = SMALL.replace(from, to);
        let e = bad(&text);
        assert!(matches!(e.kind, ErrorKind::BadMotionHeader(_)), "{to}: {e}");
        assert_eq!(e.line, Some(line_of(&text, to)), "{to}");
    }
}

#[test]
fn bad_headers_are_errors_not_panics() {
    let cases: &[(&str, &str, &str)] = &[
        ("HIERARCHY", "HIERARCHIE", "HIERARCHIE"),
        ("ROOT Base", "ROOT", "ROOT"),
        ("JOINT Leg", "JOINT", "JOINT"),
        ("JOINT Leg", "JOINT Arm", "JOINT Arm"),
        (
            "CHANNELS 3 Xrotation Yrotation Zrotation",
            "CHANNELS 2 Xrotation Yrotation Zrotation",
            "CHANNELS 2",
        ),
        (
            "CHANNELS 3 Xrotation Yrotation Zrotation",
            "CHANNELS 3 Xrotation Yrotation Wrotation",
            "Wrotation",
        ),
        (
            "CHANNELS 3 Xrotation Yrotation Zrotation",
            "CHANNELS x",
            "CHANNELS x",
        ),
        ("OFFSET 1 2 3", "OFFSET 1 2", "OFFSET 1 2"),
        ("OFFSET 1 2 3", "OFFSET 1 nan 3", "OFFSET 1 nan 3"),
        ("OFFSET 1 2 3", "OFFSET 1 b 3", "OFFSET 1 b 3"),
        ("JOINT Leg", "BONE Leg", "BONE Leg"),
        ("JOINT Leg", "JOINT Left Leg", "JOINT Left Leg"),
        ("\t\t\tEnd Site", "\t\t\tEnd Zone", "End Zone"),
    ];
    for (from, to, at) in cases {
        let text = SMALL.replacen(from, to, 1);
        // The edited line: the first that differs from the good file.
        let changed = text
            .lines()
            .zip(SMALL.lines())
            .position(|(a, b)| a != b)
            .unwrap()
            + 1;
        assert!(text.lines().nth(changed - 1).unwrap().contains(at));
        let e = bad(&text);
        assert!(
            matches!(
                e.kind,
                ErrorKind::BadHeader(_) | ErrorKind::NonFinite(_) | ErrorKind::BadNumber(_)
            ),
            "{to}: {e}"
        );
        assert_eq!(e.line, Some(changed), "{to}: {e}");
    }
    // Unbalanced braces: an extra `}` (bvh_anim underflows on it) and a missing one.
    let text = SMALL.replacen(
        "\t\t}\n\t\tJOINT Leg",
        "\t\t}\n\t\t}\n\t}\n\t}\n\t\tJOINT Leg",
        1,
    );
    assert!(bvh::load_str(&text, "bad.bvh", &Selection::default()).is_err());
    let text = SMALL.replace("}\nMOTION", "MOTION");
    let e = bad(&text);
    assert!(matches!(e.kind, ErrorKind::BadHeader(_)), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "MOTION")));
    // Empty input and a lone header.
    assert!(matches!(bad("").kind, ErrorKind::Empty));
    assert!(matches!(bad("  \n\n").kind, ErrorKind::Empty));
    assert!(matches!(bad("HIERARCHY\n").kind, ErrorKind::BadHeader(_)));
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let e = bvh::load(
        std::path::Path::new("/nonexistent/x.bvh"),
        &Selection::default(),
    )
    .unwrap_err();
    assert_eq!(e.file, "/nonexistent/x.bvh");
    assert!(matches!(e.kind, ErrorKind::Io(_)));
}

#[test]
fn crlf_and_blank_lines_are_fine() {
    let text = SMALL.replace('\n', "\r\n").replace("MOTION", "\r\nMOTION");
    let a = bvh::load_str(&text, "s", &Selection::default()).unwrap();
    let b = bvh::load_str(SMALL, "s", &Selection::default()).unwrap();
    assert_eq!(a.values, b.values);
}

// ---- the shared real data ----

fn bvh_files(dir: &std::path::Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_shared_file_loads_with_the_documented_shape() {
    let Some(data) = shared_data() else { return };
    let bandai = bvh_files(&data.join("bandai-2"));
    assert_eq!(bandai.len(), 300, "bandai clips");
    for p in &bandai {
        let d = bvh::read(p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(d.skeleton.joints().len(), 22, "{}", p.display());
        assert!(d.skeleton.joints().iter().all(|j| j.channels.len() == 6));
        assert!((1.0 / d.frame_time - 30.0).abs() < 0.01, "{}", p.display());
        assert!(d.frames > 0);
        let m = d
            .motion(&Selection::default().with_root_position())
            .unwrap();
        assert_eq!(m.curves(), 22 * 3 + 3);
        assert_eq!(
            m.names[3],
            "Hips.Xposition",
            "{}: joint_Root is still",
            p.display()
        );
        assert!(m.values.iter().all(|v| v.is_finite()));
        for c in 0..m.curves() {
            if m.names[c].ends_with("rotation") {
                let s = m.curve(c);
                assert!(s.windows(2).all(|w| (w[1] - w[0]).abs() <= 180.0));
            }
        }
    }
    let cmu = data.join("cmu/131_01.bvh");
    let d = bvh::read(&cmu).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(d.skeleton.joints().len(), 31);
    assert!((1.0 / d.frame_time - 120.0).abs() < 0.1);
    assert_eq!(d.skeleton.joints()[0].channels.len(), 6);
    assert!(d.skeleton.joints()[1..]
        .iter()
        .all(|j| j.channels.len() == 3));
    assert_eq!(d.skeleton.joints()[1].rotation_order(), "ZYX");
    let m = d.motion(&Selection::default()).unwrap();
    assert_eq!(m.curves(), 31 * 3);
    assert_eq!(m.frames(), d.frames);
}

#[test]
fn no_truncation_or_token_edit_panics() {
    // Every prefix of a valid file, and the file with any one token replaced by
    // something wrong, is either read or rejected with a line: never a panic.
    let mut cuts = 0;
    for (i, _) in SMALL.char_indices() {
        let r = bvh::read_str(&SMALL[..i], "cut");
        if let Err(e) = r {
            assert!(e.line.is_some(), "{e}");
            cuts += 1;
        }
    }
    assert!(cuts > SMALL.len() / 2);
    let toks: Vec<&str> = SMALL.split_whitespace().collect();
    for k in 0..toks.len() {
        for repl in [
            "", "{", "}", "JOINT", "End", "CHANNELS", "OFFSET", "ROOT", "MOTION", "-", "1e40",
        ] {
            let mut t = toks.clone();
            t[k] = repl;
            // Keep the line structure: rebuild from the original lines token by token.
            let mut n = 0;
            let text: String = SMALL
                .lines()
                .map(|l| {
                    let w: Vec<&str> = l
                        .split_whitespace()
                        .map(|_| {
                            n += 1;
                            t[n - 1]
                        })
                        .collect();
                    w.join(" ") + "\n"
                })
                .collect();
            if let Err(e) = bvh::read_str(&text, "edit") {
                assert!(e.line.is_some(), "token {k} -> {repl:?}: {e}");
            }
        }
    }
}

#[test]
fn selection_args_build_the_documented_selection() {
    use bvh::SelectionArgs;
    assert_eq!(SelectionArgs::default().selection(), Selection::default());
    let a = SelectionArgs {
        root_position: Some("auto".into()),
        joints: vec!["Arm".into()],
    };
    assert_eq!(
        a.selection(),
        Selection::default()
            .with_root_position()
            .only_joints(&["Arm"])
    );
    let a = SelectionArgs {
        root_position: Some("Hips".into()),
        joints: vec![],
    };
    assert_eq!(a.selection(), Selection::default().with_position_of("Hips"));
}

mod random_input {
    use super::*;
    use proptest::prelude::*;

    /// Lines built from BVH's own vocabulary, so the parser gets deep into its
    /// states rather than stopping at the first byte.
    fn line() -> impl Strategy<Value = String> {
        let tok = prop::sample::select(vec![
            "HIERARCHY",
            "ROOT",
            "JOINT",
            "End",
            "Site",
            "{",
            "}",
            "OFFSET",
            "CHANNELS",
            "3",
            "6",
            "0",
            "1.5",
            "-2",
            "nan",
            "Xrotation",
            "Yposition",
            "MOTION",
            "Frames:",
            "Frame",
            "Time:",
            "0.033",
            "A",
            "B",
        ]);
        prop::collection::vec(tok, 0..6).prop_map(|t| t.join(" "))
    }

    proptest! {
        #[test]
        fn random_token_files_never_panic(lines in prop::collection::vec(line(), 0..40)) {
            let text = lines.join("\n");
            if let Err(e) = bvh::read_str(&text, "rand") {
                prop_assert!(e.line.is_some(), "{}", e);
            }
        }

        #[test]
        fn random_edits_of_a_good_file_never_panic(cut in 0usize..800, at in 0usize..800, junk in "[ -~\n]{0,8}") {
            let mut text: String = SMALL.chars().take(cut.max(at)).collect();
            let at = at.min(text.len());
            text.insert_str(at, &junk);
            if let Err(e) = bvh::read_str(&text, "edit") {
                prop_assert!(e.line.is_some(), "{}", e);
            }
        }
    }
}
