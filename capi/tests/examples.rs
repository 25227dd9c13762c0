//! The examples built and run as the docs say, against the library this build made: the C
//! program (compiled with `cc -std=c99 -Wall -Werror`) and the Python one (ctypes) label a
//! synthetic take (`motionwarp synth --stream`) exactly as `serve`'s per-performer loop does.
//! Without a C compiler or python3 the test says so and skips that part.

use mw::model::Model;
use mw::spotter::{Spotter, Spotting};
use mw::stream::Feed;
use mw::synth::{self, StreamConfig};
use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// One printed event: label, span, score bits.
type Line = (String, i64, i64, u32);

/// A directory (inside `into`) holding this build's library under the name users link,
/// `libmotionwarp.so`: cargo builds the shared library of `motionwarp-capi` (`deps/`, beside
/// the test binary, all the package's crate types before its tests) as
/// `libmotionwarp_capi.so`, and `clib/` re-exports it whole as `libmotionwarp`.
fn lib_dir(into: &Path) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let (prefix, suffix) = (std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX);
    let built = exe
        .parent()
        .unwrap()
        .join(format!("{prefix}motionwarp_capi{suffix}"));
    assert!(built.exists(), "{} was not built", built.display());
    let dir = into.join("lib");
    std::fs::create_dir_all(&dir).unwrap();
    let named = dir.join(format!("{prefix}motionwarp{suffix}"));
    #[cfg(unix)]
    std::os::unix::fs::symlink(&built, &named).unwrap();
    #[cfg(not(unix))]
    std::fs::copy(&built, &named).unwrap();
    dir
}

/// What `motionwarp replay` + `serve` (its default spotting) make of the take: the BVH read
/// as `replay` reads it,
/// its skeleton declared, every frame pushed with its frame number, restarts flushed, and
/// the end of the take flushed, as `daemon::worker` does.
fn serve_events(model: &Path, take: &Path) -> Vec<Line> {
    let model = Model::load(model).unwrap();
    let d = mw::bvh::read(take).unwrap();
    let w = d.skeleton.channel_count();
    let mut feed = Feed::new(&model.channels);
    feed.skeleton(&d.skeleton.channel_names());
    let mut rec = Spotter::new(&model, &Spotting::default()).unwrap();
    let mut out = Vec::new();
    let mut keep = |e: mw::recognizer::Event| {
        out.push((
            e.label.to_string(),
            e.start_frame,
            e.end_frame,
            e.score.to_bits(),
        ))
    };
    for (t, values) in d.values.chunks(w).enumerate() {
        if let Ok(a) = feed.frame(Some(t as i64), values) {
            if a.restarted {
                while let Some(e) = rec.flush() {
                    keep(e);
                }
                rec.reset();
            }
            if let Some(e) = rec.push_indexed(a.values, a.index) {
                keep(e);
            }
        }
    }
    while let Some(e) = rec.flush() {
        keep(e);
    }
    out
}

/// Parses `label start end score` lines; the score is printed with 9 significant digits,
/// which gives back the exact `f32`.
fn parse(stdout: &[u8]) -> Vec<Line> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            assert_eq!(f.len(), 4, "line {l:?}");
            let score: f32 = f[3].parse().unwrap_or_else(|_| panic!("score in {l:?}"));
            (
                f[0].to_owned(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                score.to_bits(),
            )
        })
        .collect()
}

fn run(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn has(program: &str) -> bool {
    Command::new(program).arg("--version").output().is_ok()
}

/// Compiles the C example with the docs' command into `dir`, against the library in `libs`.
fn compile_c(cc: &str, dir: &Path, libs: &Path) -> PathBuf {
    let exe = dir.join("replay");
    run(Command::new(cc)
        .args([
            "-std=c99",
            "-Wall",
            "-Werror",
            "-Iinclude",
            "examples/c/replay.c",
        ])
        .arg(format!("-L{}", libs.display()))
        .arg("-lmotionwarp")
        .arg("-o")
        .arg(&exe)
        .current_dir(ROOT));
    exe
}

#[test]
fn the_c_and_python_examples_label_a_take_as_serve_does() {
    let dir = tempfile::tempdir().unwrap();
    let take = dir.path().join("take.bvh");
    // What `motionwarp synth --stream take.bvh --gestures 8` writes (its defaults otherwise).
    synth::write_stream(
        &take,
        &StreamConfig {
            gestures: 8,
            ..StreamConfig::default()
        },
    )
    .unwrap();
    let model = Path::new(ROOT).join("models/default.json");
    let want = serve_events(&model, &take);
    assert!(
        want.len() >= 5,
        "the take must hold several gestures: {want:?}"
    );
    let libs = lib_dir(dir.path());

    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    if has(&cc) {
        // The docs' command, with this build's library directory.
        let exe = compile_c(&cc, dir.path(), &libs);
        let got = run(Command::new(&exe)
            .arg(&model)
            .arg(&take)
            .env("LD_LIBRARY_PATH", &libs));
        assert_eq!(parse(&got), want, "examples/c/replay.c");
    } else {
        println!("skipped the C example: no C compiler ({cc}) on this machine");
    }

    if has("python3") {
        let got = run(Command::new("python3")
            .arg("examples/python/replay.py")
            .arg(&model)
            .arg(&take)
            .arg(libs.join("libmotionwarp.so"))
            .current_dir(ROOT));
        assert_eq!(parse(&got), want, "examples/python/replay.py");
    } else {
        println!("skipped the Python example: no python3 on this machine");
    }
}

/// Takes the examples cannot label are refused, exit status 1 and a message naming the file
/// and why: another skeleton (the model's channels missing, which would read 0), another
/// frame rate than the model's (read faster or slower), a value that is not a number.
#[test]
fn the_c_and_python_examples_refuse_a_take_they_cannot_label() {
    let dir = tempfile::tempdir().unwrap();
    let take = dir.path().join("take.bvh");
    synth::write_stream(
        &take,
        &StreamConfig {
            gestures: 2,
            ..StreamConfig::default()
        },
    )
    .unwrap();
    let text = std::fs::read_to_string(&take).unwrap();
    let other = dir.path().join("other.bvh");
    std::fs::write(
        &other,
        "HIERARCHY\nROOT Pelvis\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  \
         End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n\
         1 2 3\n4 5 6\n",
    )
    .unwrap();
    let fast = dir.path().join("fast.bvh");
    let time = text.lines().find(|l| l.starts_with("Frame Time:")).unwrap();
    std::fs::write(&fast, text.replace(time, "Frame Time: 0.00833333")).unwrap();
    let nan = dir.path().join("nan.bvh");
    let (head, tail) = text.split_at(text.find(time).unwrap() + time.len() + 1);
    std::fs::write(
        &nan,
        format!("{head}abc{}", &tail[tail.find(' ').unwrap()..]),
    )
    .unwrap();
    let cases = [
        (
            &other,
            "lacks 51 of the model's 51 channels (more than 10 % is refused), in the joints \
             Hips, Spine",
        ),
        (&fast, "120.000 fps, the model 30.000 fps"),
        (&nan, "abc"),
    ];
    let model = Path::new(ROOT).join("models/default.json");
    let libs = lib_dir(dir.path());
    let refused = |cmd: &mut Command, bvh: &Path, want: &str| {
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{cmd:?}: {err}");
        let named = format!("replay: {}: ", bvh.display());
        assert!(
            err.starts_with(&named) && err.contains(want),
            "{cmd:?}: {err}"
        );
        assert!(out.stdout.is_empty(), "{cmd:?}");
    };
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    if has(&cc) {
        let exe = compile_c(&cc, dir.path(), &libs);
        for (bvh, want) in cases {
            refused(
                Command::new(&exe)
                    .arg(&model)
                    .arg(bvh)
                    .env("LD_LIBRARY_PATH", &libs),
                bvh,
                want,
            );
        }
    } else {
        println!("skipped the C example: no C compiler ({cc}) on this machine");
    }
    if has("python3") {
        for (bvh, want) in cases {
            refused(
                Command::new("python3")
                    .arg("examples/python/replay.py")
                    .arg(&model)
                    .arg(bvh)
                    .arg(libs.join("libmotionwarp.so"))
                    .current_dir(ROOT),
                bvh,
                want,
            );
        }
    } else {
        println!("skipped the Python example: no python3 on this machine");
    }
}

#[test]
fn the_header_compiles_as_c99_and_as_cpp_and_links() {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    if !has(&cc) {
        println!("skipped: no C compiler ({cc}) on this machine");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // Every function of the header referenced, so the link resolves each symbol.
    let src = dir.path().join("all.c");
    std::fs::write(
        &src,
        r#"#include "motionwarp.h"
int main(void) {
    mw_config c = {0};
    mw_event e;
    mw_recognizer *r = mw_open_with("/nonexistent.json", &c);
    if (r || mw_last_error()[0] == '\0') return 1;
    r = mw_open("/nonexistent.json");
    const char *names[1] = {"Hips.Zrotation"};
    float f[1] = {0};
    int bad = mw_push(r, f, 1, 0, &e) + mw_flush(r, &e) + mw_set_channels(r, names, 1);
    unsigned long long z = mw_channels(r) + mw_dropped_rounds(r) + (mw_frame_time(r) != 0.0);
    if (mw_channel_name(r, 0)) return 2;
    mw_close(r);
    return (bad == -3 && z == 0) ? 0 : 3;
}
"#,
    )
    .unwrap();
    let libs = lib_dir(dir.path());
    let exe = dir.path().join("all");
    run(Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"])
        .arg(format!("-I{ROOT}/include"))
        .arg(&src)
        .arg(format!("-L{}", libs.display()))
        .arg("-lmotionwarp")
        .arg("-o")
        .arg(&exe));
    run(Command::new(&exe).env("LD_LIBRARY_PATH", &libs));

    if has("c++") {
        let cpp = dir.path().join("all.cpp");
        std::fs::write(
            &cpp,
            "#include \"motionwarp.h\"\nint main() { return mw_channels(nullptr) != 0; }\n",
        )
        .unwrap();
        run(Command::new("c++")
            .args(["-std=c++11", "-Wall", "-Werror"])
            .arg(format!("-I{ROOT}/include"))
            .arg(&cpp)
            .arg(format!("-L{}", libs.display()))
            .arg("-lmotionwarp")
            .arg("-o")
            .arg(dir.path().join("allpp")));
    } else {
        println!("skipped the C++ check: no c++ on this machine");
    }
}
