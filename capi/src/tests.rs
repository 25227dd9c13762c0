//! The ABI driven as C drives it: bad arguments, the same events as `serve`'s loop, no
//! allocation in `mw_push`, a panic contained.

use super::*;
use mw::model::Model;
use mw::spotter::{Spotter, Spotting};
use mw::stream::Feed;
use mw::synth::{self, StreamConfig};
use std::ffi::CString;

// The integration tests' counting allocator (it installs itself as this test binary's global
// allocator); it counts per thread, so the other tests of this binary do not disturb a count.
#[path = "../../tests/it/common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::{allocs, arm};

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/default.json");

fn c(s: &str) -> CString {
    CString::new(s).unwrap()
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(mw_last_error()) }
        .to_str()
        .unwrap()
        .to_owned()
}

/// `call` failed (its result `failed`), with a message containing `says`.
#[track_caller]
fn fails<T: PartialEq + std::fmt::Debug>(got: T, failed: T, says: &str) {
    assert_eq!(got, failed);
    let m = last_error();
    assert!(m.contains(says), "{m:?} should contain {says:?}");
}

fn open() -> *mut mw_recognizer {
    let r = unsafe { mw_open(c(MODEL).as_ptr()) };
    assert!(!r.is_null(), "{}", last_error());
    r
}

fn blank() -> mw_event {
    mw_event {
        label: [0; 64],
        start_frame: 0,
        end_frame: 0,
        score: 0.0,
        emitted_frame: 0,
    }
}

/// An event as compared: label, span, score bits, frame of emission.
type Seen = (String, i64, i64, u32, i64);

fn seen_c(e: &mw_event) -> Seen {
    let label = unsafe { CStr::from_ptr(e.label.as_ptr()) };
    (
        label.to_str().unwrap().to_owned(),
        e.start_frame,
        e.end_frame,
        e.score.to_bits(),
        e.emitted_frame,
    )
}

fn seen(e: &mw::recognizer::Event) -> Seen {
    (
        e.label.to_string(),
        e.start_frame,
        e.end_frame,
        e.score.to_bits(),
        e.emitted_frame,
    )
}

#[test]
fn opening_a_missing_or_broken_model_gives_null_and_says_why() {
    unsafe {
        fails(
            mw_open(std::ptr::null()),
            std::ptr::null_mut(),
            "model_path is NULL",
        );
        fails(
            mw_open(c("/nonexistent/model.json").as_ptr()),
            std::ptr::null_mut(),
            "/nonexistent/model.json",
        );
        let dir = tempfile::tempdir().unwrap();
        let broken = dir.path().join("broken.json");
        std::fs::write(&broken, "{\"schema_version\": 1, \"channels\": [").unwrap();
        let p = c(broken.to_str().unwrap());
        fails(mw_open(p.as_ptr()), std::ptr::null_mut(), "broken.json");
        // Valid JSON, not a model.
        std::fs::write(&broken, "{\"schema_version\": 1}").unwrap();
        fails(mw_open(p.as_ptr()), std::ptr::null_mut(), "broken.json");
        // A model whose version this build does not read.
        let text = std::fs::read_to_string(MODEL).unwrap();
        let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
        json["schema_version"] = 999.into();
        std::fs::write(&broken, json.to_string()).unwrap();
        fails(mw_open(p.as_ptr()), std::ptr::null_mut(), "broken.json");
    }
}

#[test]
fn bad_arguments_give_minus_one_or_null_and_say_why() {
    unsafe {
        let r = open();
        let n = mw_channels(r);
        assert_eq!(n, 51);
        let mut ev = blank();
        let frame = vec![0.0f32; n];
        let null_r = std::ptr::null_mut();

        fails(
            mw_push(null_r, frame.as_ptr(), n, 0, &mut ev),
            -1,
            "r is NULL",
        );
        fails(
            mw_push(r, std::ptr::null(), n, 0, &mut ev),
            -1,
            "frame is NULL",
        );
        fails(
            mw_push(r, frame.as_ptr(), n, 0, std::ptr::null_mut()),
            -1,
            "out is NULL",
        );
        fails(
            mw_push(r, frame.as_ptr(), n - 1, 0, &mut ev),
            -1,
            "frame of 50 values, but the model has 51 channels",
        );
        let mut nan = frame.clone();
        nan[7] = f32::NAN;
        fails(
            mw_push(r, nan.as_ptr(), n, 0, &mut ev),
            -1,
            "value 7 is NaN",
        );
        fails(mw_flush(null_r, &mut ev), -1, "r is NULL");
        fails(mw_flush(r, std::ptr::null_mut()), -1, "out is NULL");

        fails(mw_channels(std::ptr::null()), 0, "mw_channels: r is NULL");
        fails(mw_channel_name(r, n), std::ptr::null(), "channel 51 of 51");
        fails(
            mw_channel_name(std::ptr::null(), 0),
            std::ptr::null(),
            "r is NULL",
        );
        let first = CStr::from_ptr(mw_channel_name(r, 0)).to_str().unwrap();
        assert_eq!(first, "Hips.Zrotation");
        assert!((mw_frame_time(r) - 1.0 / 30.0).abs() < 1e-6);
        fails(mw_frame_time(std::ptr::null()), 0.0, "r is NULL");
        fails(mw_dropped_rounds(std::ptr::null()), 0, "r is NULL");

        fails(mw_set_channels(r, std::ptr::null(), 3), -1, "names is NULL");
        let a = c("Hips.Zrotation");
        let list = [a.as_ptr(), std::ptr::null()];
        fails(mw_set_channels(r, list.as_ptr(), 2), -1, "names[1] is NULL");
        fails(mw_set_channels(r, list.as_ptr(), 0), -1, "n is 0");
        fails(mw_set_channels(null_r, list.as_ptr(), 1), -1, "r is NULL");
        // One declared channel: 50 of the model's are missing, another skeleton: refused,
        // with the joints named, and its frames too.
        fails(
            mw_set_channels(r, list.as_ptr(), 1),
            -1,
            "lacks 50 of the model's 51 channels",
        );
        let text = last_error();
        assert!(text.contains("retrain on that skeleton"), "{text}");
        assert!(text.contains("in the joints Hips, "), "{text}");
        fails(
            mw_push(r, frame.as_ptr(), 1, 0, &mut ev),
            -1,
            "mw_set_channels were refused",
        );
        // 46 of the model's channels, 5 missing (under a tenth): taken, frames 46 wide.
        let names: Vec<*const c_char> = (5..n).map(|i| mw_channel_name(r, i)).collect();
        assert_eq!(mw_set_channels(r, names.as_ptr(), names.len()), 5);
        fails(
            mw_push(r, frame.as_ptr(), n, 0, &mut ev),
            -1,
            "frame of 51 values, but mw_set_channels declared 46 channels",
        );
        assert_eq!(mw_push(r, frame.as_ptr(), 46, 0, &mut ev), 0);
        // A failed call leaves the handle usable.
        assert_eq!(mw_push(r, frame.as_ptr(), 46, 1, &mut ev), 0);
        mw_close(r);
        mw_close(std::ptr::null_mut());
    }
}

#[test]
fn a_panic_inside_a_call_poisons_only_that_handle() {
    unsafe {
        let r = open();
        let got = with_handle("mw_push", r, -1, |_| -> Result<c_int, Failure> {
            panic!("simulated")
        });
        fails(got, -1, "mw_push: internal error (panic): simulated");
        let frame = vec![0.0f32; 51];
        let mut ev = blank();
        fails(
            mw_push(r, frame.as_ptr(), 51, 0, &mut ev),
            -1,
            "panicked in an earlier call",
        );
        fails(mw_flush(r, &mut ev), -1, "panicked in an earlier call");
        mw_close(r);
        let other = open();
        assert_eq!(mw_push(other, frame.as_ptr(), 51, 0, &mut ev), 0);
        mw_close(other);
    }
}

/// A synthetic take in the sender's own channel order, and what `serve`'s per-performer loop
/// (`daemon::worker`: feed, restart → flush + reset, `push_indexed`) emits for `indices`
/// with its default spotting.
fn take_and_serve_events(indices: &[i64]) -> (Vec<String>, Vec<Vec<f32>>, Vec<Seen>) {
    take_and_spotted_events(indices, &Spotting::default())
}

/// [`take_and_serve_events`] with the spotting `how` (`serve --spotting …`).
fn take_and_spotted_events(
    indices: &[i64],
    how: &Spotting,
) -> (Vec<String>, Vec<Vec<f32>>, Vec<Seen>) {
    let model = Model::load(MODEL).unwrap();
    let (take, _) = synth::stream_data(&StreamConfig {
        gestures: 12,
        seed: 5,
        fps: 1.0 / model.frame_time,
        ..StreamConfig::default()
    });
    let names = take.skeleton.channel_names();
    let w = names.len();
    let frames: Vec<Vec<f32>> = take.values.chunks(w).map(<[f32]>::to_vec).collect();
    assert!(frames.len() >= indices.len());

    let mut feed = Feed::new(&model.channels);
    feed.skeleton(&names);
    let mut rec = Spotter::new(&model, how).unwrap();
    let mut events = Vec::new();
    for (f, &i) in frames.iter().zip(indices) {
        if let Ok(a) = feed.frame(Some(i), f) {
            if a.restarted {
                while let Some(e) = rec.flush() {
                    events.push(seen(&e));
                }
                rec.reset();
            }
            if let Some(e) = rec.push_indexed(a.values, a.index) {
                events.push(seen(&e));
            }
        }
    }
    while let Some(e) = rec.flush() {
        events.push(seen(&e));
    }
    (names, frames, events)
}

#[test]
fn pushes_give_exactly_the_events_serve_gives() {
    // The sender's indices: a repeat and a late frame (dropped), three lost frames (bridged),
    // and a restart from 0 half-way.
    let idx: Vec<i64> = (0..1200)
        .map(|t| match t {
            100 => 99,
            150 => 140,
            t if t >= 600 => t - 600,
            t => t,
        })
        .filter(|i| !(200..203).contains(i))
        .collect();
    let (names, frames, want) = take_and_serve_events(&idx);
    assert!(
        want.len() >= 4,
        "the take must hold several gestures: {want:?}"
    );

    unsafe {
        let r = open();
        assert_eq!(push_take(r, &names, &frames, &idx), want);
        // After the flush the take starts afresh: the same frames give the same events again.
        assert_eq!(push_take(r, &names, &frames, &idx), want);
        mw_close(r);
    }
}

/// Declares `names` on `r`, pushes every frame with its index, flushes: the events.
unsafe fn push_take(
    r: *mut mw_recognizer,
    names: &[String],
    frames: &[Vec<f32>],
    idx: &[i64],
) -> Vec<Seen> {
    let cs: Vec<CString> = names.iter().map(|s| c(s)).collect();
    let ptrs: Vec<*const c_char> = cs.iter().map(|s| s.as_ptr()).collect();
    assert_eq!(unsafe { mw_set_channels(r, ptrs.as_ptr(), ptrs.len()) }, 0);
    let mut got = Vec::new();
    let mut ev = blank();
    for (f, &i) in frames.iter().zip(idx) {
        match unsafe { mw_push(r, f.as_ptr(), f.len(), i, &mut ev) } {
            1 => got.push(seen_c(&ev)),
            0 => {}
            e => panic!("mw_push {e}: {}", last_error()),
        }
    }
    while unsafe { mw_flush(r, &mut ev) } == 1 {
        got.push(seen_c(&ev));
    }
    got
}

#[test]
fn the_default_is_serves_default_and_windows_are_selectable() {
    let idx: Vec<i64> = (0..1200).collect();
    let (names, frames, segments) = take_and_serve_events(&idx);
    let windows_how = Spotting::Windows(RecognizerConfig::default());
    let (_, _, windows) = take_and_spotted_events(&idx, &windows_how);
    // The two ways differ on this take, so matching one is not matching the other.
    assert!(segments.len() >= 4, "{segments:?}");
    assert_ne!(
        segments, windows,
        "the take does not tell the two spottings apart"
    );
    unsafe {
        let r = open();
        assert_eq!(push_take(r, &names, &frames, &idx), segments, "mw_open");
        mw_close(r);
        let zero = mw_config::default();
        let r = mw_open_with(c(MODEL).as_ptr(), &zero);
        assert!(!r.is_null(), "{}", last_error());
        assert_eq!(push_take(r, &names, &frames, &idx), segments, "{{0}}");
        mw_close(r);
        let w = mw_config {
            spotting: MW_SPOTTING_WINDOWS,
            ..mw_config::default()
        };
        let r = mw_open_with(c(MODEL).as_ptr(), &w);
        assert!(!r.is_null(), "{}", last_error());
        assert_eq!(push_take(r, &names, &frames, &idx), windows, "windows");
        mw_close(r);
    }
}

#[test]
fn window_settings_without_windows_or_an_unknown_spotting_are_refused() {
    let model = c(MODEL);
    unsafe {
        let budget = mw_config {
            budget: 100_000,
            ..mw_config::default()
        };
        fails(
            mw_open_with(model.as_ptr(), &budget),
            std::ptr::null_mut(),
            "set spotting = MW_SPOTTING_WINDOWS",
        );
        let odd = mw_config {
            spotting: 7,
            ..mw_config::default()
        };
        fails(
            mw_open_with(model.as_ptr(), &odd),
            std::ptr::null_mut(),
            "spotting is 7",
        );
        let windows = mw_config {
            budget: 100_000,
            spotting: MW_SPOTTING_WINDOWS,
            ..mw_config::default()
        };
        let r = mw_open_with(model.as_ptr(), &windows);
        assert!(!r.is_null(), "{}", last_error());
        mw_close(r);
    }
}

#[test]
fn a_take_sent_as_quaternions_gives_the_events_of_its_euler_form() {
    let idx: Vec<i64> = (0..900).collect();
    let (names, frames, want) = take_and_serve_events(&idx);
    assert!(want.len() >= 3, "{want:?}");
    // Every joint's three Euler channels (degrees, intrinsic in channel order) become
    // Qw Qx Qy Qz, computed here independently of the library.
    let mut joints: Vec<(String, Vec<(usize, char)>)> = Vec::new();
    let mut keep = Vec::new();
    for (i, n) in names.iter().enumerate() {
        let (j, ch) = n.rsplit_once('.').unwrap();
        match ch.strip_suffix("rotation") {
            Some(a) => match joints.iter_mut().find(|(k, _)| k == j) {
                Some((_, v)) => v.push((i, a.chars().next().unwrap())),
                None => joints.push((j.to_string(), vec![(i, a.chars().next().unwrap())])),
            },
            None => keep.push(i),
        }
    }
    let mut qnames: Vec<String> = keep.iter().map(|&i| names[i].clone()).collect();
    for (j, _) in &joints {
        qnames.extend(["Qw", "Qx", "Qy", "Qz"].map(|c| format!("{j}.{c}")));
    }
    let mul = |a: [f64; 4], b: [f64; 4]| {
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    };
    let qframes: Vec<Vec<f32>> = frames
        .iter()
        .map(|f| {
            let mut out: Vec<f32> = keep.iter().map(|&i| f[i]).collect();
            for (_, chans) in &joints {
                let q = chans.iter().fold([1.0, 0.0, 0.0, 0.0], |q, &(i, a)| {
                    let (s, c) = ((f[i] as f64).to_radians() * 0.5).sin_cos();
                    let r = match a {
                        'X' => [c, s, 0.0, 0.0],
                        'Y' => [c, 0.0, s, 0.0],
                        _ => [c, 0.0, 0.0, s],
                    };
                    mul(q, r)
                });
                out.extend(q.map(|v| v as f32));
            }
            out
        })
        .collect();
    unsafe {
        let r = open();
        let got = push_take(r, &qnames, &qframes, &idx);
        mw_close(r);
        // The same gestures over the same frames; scores equal up to f32 rounding of the
        // quaternions sent.
        let span = |v: &[Seen]| -> Vec<(String, i64, i64, i64)> {
            v.iter().map(|e| (e.0.clone(), e.1, e.2, e.4)).collect()
        };
        assert_eq!(span(&got), span(&want));
        for (g, w) in got.iter().zip(&want) {
            let (a, b) = (f32::from_bits(g.3), f32::from_bits(w.3));
            assert!((a - b).abs() <= 1e-3 * b.abs().max(1.0), "{g:?} vs {w:?}");
        }
    }
}

/// The synthetic take of [`take_and_serve_events`] (at the model's 30 fps) resampled to
/// `fps` with the library's clip resampler, one frame per row.
fn resampled_take(names: &[String], frames: &[Vec<f32>], fps: f32) -> Vec<Vec<f32>> {
    let model = Model::load(MODEL).unwrap();
    let m = mw::motion::Motion::new(
        names.to_vec(),
        model.frame_time,
        "take".into(),
        frames.concat(),
    );
    let r = mw::retime::resample(&m, 1.0 / fps);
    (0..r.frames()).map(|t| r.frame(t).to_vec()).collect()
}

#[test]
fn a_120_fps_take_with_its_rate_declared_is_spotted_as_at_30_fps_in_its_own_numbering() {
    let idx: Vec<i64> = (0..1200).collect();
    let (names, frames, want) = take_and_serve_events(&idx);
    assert!(want.len() >= 4, "{want:?}");
    let frames = &frames[..idx.len()];
    let fast = resampled_take(&names, frames, 120.0);
    assert_eq!(fast.len(), 4 * (frames.len() - 1) + 1);
    let fast_idx: Vec<i64> = (0..fast.len() as i64).collect();
    // The 30 fps events with every frame number in 120 fps frames: the resampler puts a
    // 120 fps frame on every 30 fps sample and `serve`'s stream retimer finds each fourth
    // one again, so the spotter sees the very frames of the 30 fps take.
    let in_120: Vec<Seen> = want
        .iter()
        .map(|(l, s, e, score, at)| (l.clone(), 4 * s, 4 * e, *score, 4 * at))
        .collect();
    unsafe {
        let r = open();
        assert_eq!(mw_set_rate(r, 120.0), 1, "{}", last_error());
        assert_eq!(push_take(r, &names, &fast, &fast_idx), in_120);
        // A flush keeps the rate: the same take again gives the same events.
        assert_eq!(push_take(r, &names, &fast, &fast_idx), in_120);
        // Back at the model's rate (0, or its own fps), the 30 fps take is as without a rate.
        assert_eq!(mw_set_rate(r, 0.0), 0);
        assert_eq!(push_take(r, &names, frames, &idx), want);
        assert_eq!(mw_set_rate(r, 1.0 / mw_frame_time(r)), 0);
        assert_eq!(push_take(r, &names, frames, &idx), want);
        mw_close(r);

        // Without the rate the 120 fps take reads as a motion four times slower.
        let r = open();
        let misread = push_take(r, &names, &fast, &fast_idx);
        assert_ne!(misread, in_120);
        for bad in [-30.0, f64::NAN, f64::INFINITY, 1e6] {
            fails(mw_set_rate(r, bad), -1, "mw_set_rate: fps is");
        }
        fails(mw_set_rate(std::ptr::null_mut(), 120.0), -1, "r is NULL");
        mw_close(r);
    }
}

#[test]
fn a_rate_declared_mid_take_ends_the_take_first() {
    let idx: Vec<i64> = (0..600).collect();
    let (names, frames, want) = take_and_serve_events(&idx);
    // Up to the end of the first gesture, before it is emitted.
    let cut = want[0].2 as usize + 1;
    assert!(want[0].4 as usize >= cut, "{want:?}");
    let cs: Vec<CString> = names.iter().map(|s| c(s)).collect();
    let ptrs: Vec<*const c_char> = cs.iter().map(|s| s.as_ptr()).collect();
    // The events of the frames up to `cut`, ended by `end` (a rate change or a flush).
    let ended = |end: &dyn Fn(*mut mw_recognizer)| unsafe {
        let r = open();
        assert_eq!(mw_set_channels(r, ptrs.as_ptr(), ptrs.len()), 0);
        let mut ev = blank();
        let mut got = Vec::new();
        for (t, f) in frames[..cut].iter().enumerate() {
            if mw_push(r, f.as_ptr(), f.len(), t as i64, &mut ev) == 1 {
                got.push(seen_c(&ev));
            }
        }
        end(r);
        while mw_flush(r, &mut ev) == 1 {
            got.push(seen_c(&ev));
        }
        mw_close(r);
        got
    };
    let by_flush = ended(&|_| {});
    let by_rate = ended(&|r| unsafe {
        assert_eq!(mw_set_rate(r, 120.0), 1);
        // The same rate again changes nothing.
        assert_eq!(mw_set_rate(r, 120.0), 1);
    });
    assert!(!by_flush.is_empty());
    assert_eq!(by_rate, by_flush);
}

#[test]
fn push_allocates_nothing_after_construction() {
    let n = 900;
    // A restart from 0 at frame 600, so flushing into the queue is counted too.
    let idx: Vec<i64> = (0..n as i64)
        .map(|t| if t >= 600 { t - 600 } else { t })
        .collect();
    let (names, frames, want) = take_and_serve_events(&idx);
    unsafe {
        let r = open();
        let cs: Vec<CString> = names.iter().map(|s| c(s)).collect();
        let ptrs: Vec<*const c_char> = cs.iter().map(|s| s.as_ptr()).collect();
        assert_eq!(mw_set_channels(r, ptrs.as_ptr(), ptrs.len()), 0);
        let mut ev = blank();
        let mut events = 0;
        let before = allocs();
        arm(true);
        for (f, &i) in frames.iter().zip(&idx) {
            events += mw_push(r, f.as_ptr(), f.len(), i, &mut ev);
            // Errors allocate nothing either.
            let _ = mw_push(r, f.as_ptr(), 3, i, &mut ev);
        }
        arm(false);
        assert_eq!(allocs() - before, 0, "allocations in mw_push");
        // The loop did real work.
        assert!(events >= 2 && events as usize <= want.len(), "{events}");
        mw_close(r);
    }
    // Resampled as well: a 120 fps take with its rate declared.
    let fast = resampled_take(&names, &frames, 120.0);
    unsafe {
        let r = open();
        let cs: Vec<CString> = names.iter().map(|s| c(s)).collect();
        let ptrs: Vec<*const c_char> = cs.iter().map(|s| s.as_ptr()).collect();
        assert_eq!(mw_set_channels(r, ptrs.as_ptr(), ptrs.len()), 0);
        assert_eq!(mw_set_rate(r, 120.0), 1);
        let mut ev = blank();
        let mut events = 0;
        let before = allocs();
        arm(true);
        for (i, f) in fast.iter().enumerate() {
            events += mw_push(r, f.as_ptr(), f.len(), i as i64, &mut ev);
        }
        arm(false);
        assert_eq!(allocs() - before, 0, "allocations in mw_push at 120 fps");
        assert!(events >= 2, "{events}");
        mw_close(r);
    }
    // The counter can fail.
    let before = allocs();
    arm(true);
    let v: Vec<u8> = Vec::with_capacity(1);
    arm(false);
    drop(v);
    assert_eq!(allocs() - before, 1, "the counting allocator counts");
}
