//! The C ABI of motionwarp: `libmotionwarp.so` / `libmotionwarp.a` with the header
//! `include/motionwarp.h` (generated from this crate by cbindgen and checked in; a test fails
//! when they differ).
//!
//! Behind it is the spotter `motionwarp serve` runs for each performer
//! (`motionwarp::spotter::Spotter` with `serve`'s default spotting, whole movements cut at
//! rests; sliding windows with `mw_config::spotting`), with the same feed in front and the
//! same resampling of frames sent at another rate (`mw_set_rate`, as `/mocap/rate`): the
//! same events for the same frames, numbered in the sender's frames. Every entry point catches panics and reports failures
//! as -1 or NULL with a thread-local message (`mw_last_error`); `mw_push` allocates nothing.

mod error;
mod event;
mod handle;

pub use event::mw_event;
pub use handle::mw_recognizer;

use error::{guard, Failure};
use mw::recognizer::RecognizerConfig;
use mw::spotter::Spotting;
use std::ffi::{c_char, c_int, CStr};
use std::path::PathBuf;

/// `mw_config::spotting`: whole movements cut at rests and accepted by the model's learned
/// rule, what `motionwarp serve` does by default (and `mw_open`).
pub const MW_SPOTTING_SEGMENTS: u32 = 0;
/// `mw_config::spotting`: sliding windows (`serve --spotting windows`): gestures may follow
/// each other without rest, and the work per push can be capped (`mw_config::budget`).
pub const MW_SPOTTING_WINDOWS: u32 = 1;

/// Recogniser settings for `mw_open_with`. Zero in a field means the default `serve` uses
/// (`mw_config c = {0};` is exactly `mw_open`).
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct mw_config {
    /// Windows only: at most about this much classification work per `mw_push`, in cells
    /// (one element cost of one curve in a dynamic program, ≈ 0.33 ns on one AVX2 core);
    /// searches that do not fit go on at the next push, and rounds are dropped when the
    /// budget cannot keep up (`mw_dropped_rounds`). 0: no budget (a round's windows spread
    /// over one hop).
    pub budget: u64,
    /// Windows only: frames between classification rounds; 0: 0.1 s worth.
    pub hop: u32,
    /// Windows only: frames without a better window before a gesture is emitted; 0: 0.2 s
    /// worth.
    pub settle: u32,
    /// Windows only: longest wait in frames from first finding a gesture to emitting it;
    /// 0: 0.6 s worth.
    pub max_delay: u32,
    /// How the stream is cut: `MW_SPOTTING_SEGMENTS` (0, the default: whole movements
    /// between rests; a segment is classified whole in the push that ends it) or
    /// `MW_SPOTTING_WINDOWS`.
    pub spotting: u32,
}

impl mw_config {
    /// The spotting these settings select, or why they are contradictory.
    fn spotting(&self) -> Result<Spotting, Failure> {
        let frames = |v: u32| (v > 0).then_some(v as usize);
        match self.spotting {
            MW_SPOTTING_WINDOWS => Ok(Spotting::Windows(RecognizerConfig {
                budget: (self.budget > 0).then_some(self.budget),
                hop: frames(self.hop),
                settle: frames(self.settle),
                max_delay: frames(self.max_delay),
                ..RecognizerConfig::default()
            })),
            MW_SPOTTING_SEGMENTS => {
                if self.budget > 0 || self.hop > 0 || self.settle > 0 || self.max_delay > 0 {
                    return Err(Failure::Message(
                        "mw_open: budget, hop, settle and max_delay are settings of sliding \
                         windows; set spotting = MW_SPOTTING_WINDOWS (1) to use them"
                            .into(),
                    ));
                }
                Ok(Spotting::default())
            }
            other => Err(Failure::Message(format!(
                "mw_open: spotting is {other}; expected MW_SPOTTING_SEGMENTS (0) or \
                 MW_SPOTTING_WINDOWS (1)"
            ))),
        }
    }
}

/// The handle behind `r`, or why there is none / it cannot be used.
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`, used by one thread at a time.
unsafe fn handle<'a>(
    func: &'static str,
    r: *mut mw_recognizer,
) -> Result<&'a mut mw_recognizer, Failure> {
    let h = unsafe { r.as_mut() }.ok_or(Failure::Null(func, "r"))?;
    if h.busy {
        return Err(Failure::Poisoned);
    }
    Ok(h)
}

/// Runs `body` on the handle, marking it busy meanwhile: a panic leaves it marked, so every
/// later call on it fails instead of using half-updated state.
unsafe fn with_handle<T>(
    func: &'static str,
    r: *mut mw_recognizer,
    failed: T,
    body: impl FnOnce(&mut mw_recognizer) -> Result<T, Failure>,
) -> T {
    guard(func, failed, || {
        let h = unsafe { handle(func, r) }?;
        h.busy = true;
        let v = body(h);
        h.busy = false;
        v
    })
}

/// Loads a model file (from `motionwarp train`) and opens a recogniser with the defaults
/// `motionwarp serve` uses (whole movements cut at rests, `MW_SPOTTING_SEGMENTS`). NULL on
/// error; `mw_last_error()` says why. Allocates; call it before the game loop, once per
/// tracked player.
///
/// # Safety
/// `model_path` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn mw_open(model_path: *const c_char) -> *mut mw_recognizer {
    unsafe { mw_open_with(model_path, std::ptr::null()) }
}

/// `mw_open` with settings (NULL `config`: the defaults). NULL on error.
///
/// # Safety
/// `model_path` is NULL or a NUL-terminated string; `config` is NULL or points to an
/// `mw_config`.
#[no_mangle]
pub unsafe extern "C" fn mw_open_with(
    model_path: *const c_char,
    config: *const mw_config,
) -> *mut mw_recognizer {
    guard("mw_open", std::ptr::null_mut(), || {
        if model_path.is_null() {
            return Err(Failure::Null("mw_open", "model_path"));
        }
        let path = path_of(unsafe { CStr::from_ptr(model_path) })?;
        let config = unsafe { config.as_ref() }.copied().unwrap_or_default();
        let h = mw_recognizer::open(&path, &config.spotting()?)?;
        Ok(Box::into_raw(Box::new(h)))
    })
}

#[cfg(unix)]
fn path_of(s: &CStr) -> Result<PathBuf, Failure> {
    use std::os::unix::ffi::OsStrExt;
    Ok(PathBuf::from(std::ffi::OsStr::from_bytes(s.to_bytes())))
}

#[cfg(not(unix))]
fn path_of(s: &CStr) -> Result<PathBuf, Failure> {
    s.to_str()
        .map(PathBuf::from)
        .map_err(|_| Failure::Message("mw_open: model_path is not UTF-8".into()))
}

/// Why the last failing call on this thread failed: NUL-terminated, non-empty after a
/// failure, "" before any. Valid until the next failing call on this thread.
#[no_mangle]
pub extern "C" fn mw_last_error() -> *const c_char {
    error::last()
}

/// Raw channels one frame holds (the model's), 0 when `r` is NULL.
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`.
#[no_mangle]
pub unsafe extern "C" fn mw_channels(r: *const mw_recognizer) -> usize {
    guard("mw_channels", 0, || {
        let h = unsafe { r.as_ref() }.ok_or(Failure::Null("mw_channels", "r"))?;
        Ok(h.names().len())
    })
}

/// The name of the model's channel `i`, "Joint.Channel" as in BVH (`Hips.Zrotation`); NULL
/// when `i >= mw_channels(r)` or `r` is NULL. Owned by `r`, valid until `mw_close`.
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`.
#[no_mangle]
pub unsafe extern "C" fn mw_channel_name(r: *const mw_recognizer, i: usize) -> *const c_char {
    guard("mw_channel_name", std::ptr::null(), || {
        let h = unsafe { r.as_ref() }.ok_or(Failure::Null("mw_channel_name", "r"))?;
        let names = h.names();
        names.get(i).map(|c| c.as_ptr()).ok_or_else(|| {
            Failure::Message(format!(
                "mw_channel_name: channel {i} of {} (0-based)",
                names.len()
            ))
        })
    })
}

/// Declares the sender's own channel order once (as `/mocap/skeleton` does for `serve`):
/// `names[0..n]` are "Joint.Channel" names; from then on `mw_push` takes frames of `n` values
/// in that order, matched to the model's channels by name (extra ones ignored). A joint may
/// be sent as a quaternion, "Joint.Qw", "Joint.Qx", "Joint.Qy", "Joint.Qz" (any length and
/// sign), instead of the model's Euler channels, or the other way round: it is converted. Returns how
/// many of the model's channels the declaration lacks (they read 0), or -1 on error. A
/// declaration lacking more than a tenth of the model's channels is another skeleton and is
/// refused (-1, `mw_last_error` names the missing joints; retrain on that skeleton, or map its
/// joints onto the model's by name), and `mw_push` then refuses frames until a usable order is
/// declared.
/// Declaring a different order ends the current take (its pending events come out of the
/// next calls). Allocates: call it outside the game loop.
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`; `names` is NULL or points to `n` pointers,
/// each NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn mw_set_channels(
    r: *mut mw_recognizer,
    names: *const *const c_char,
    n: usize,
) -> c_int {
    unsafe {
        with_handle("mw_set_channels", r, -1, |h| {
            if names.is_null() {
                return Err(Failure::Null("mw_set_channels", "names"));
            }
            if n == 0 {
                return Err(Failure::Message(
                    "mw_set_channels: n is 0; declare at least one channel".into(),
                ));
            }
            let mut declared = Vec::with_capacity(n);
            for (i, &p) in std::slice::from_raw_parts(names, n).iter().enumerate() {
                if p.is_null() {
                    return Err(Failure::Message(format!(
                        "mw_set_channels: names[{i}] is NULL"
                    )));
                }
                let s = CStr::from_ptr(p).to_str().map_err(|_| {
                    Failure::Message(format!("mw_set_channels: names[{i}] is not UTF-8"))
                })?;
                declared.push(s.to_owned());
            }
            Ok(h.declare(declared)?.try_into().unwrap_or(c_int::MAX))
        })
    }
}

/// Declares the rate the sender's frames come at, in frames per second (as `/mocap/rate`
/// does for `serve`): frames sent at another rate than the model's (`1 / mw_frame_time`) are
/// resampled to it as `serve` resamples them, and events are numbered in the sender's
/// frames (`mw_push`'s `index`). 0 means the model's rate (the default). Returns 1 when
/// frames will be resampled, 0 when the rate is the model's, -1 on error (NULL `r`, `fps`
/// negative, not finite or above 10000). Declaring a different rate ends the current take
/// (its pending events come out of the next calls). Allocates: call it outside the game
/// loop, before the take's first frame.
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`.
#[no_mangle]
pub unsafe extern "C" fn mw_set_rate(r: *mut mw_recognizer, fps: f64) -> c_int {
    unsafe {
        with_handle("mw_set_rate", r, -1, |h| {
            // As `/mocap/rate` takes it: a positive f32 up to the highest rate, or 0.
            let f = fps as f32;
            if fps != 0.0 && !(f > 0.0 && f <= mw::osc::MAX_RATE) {
                return Err(Failure::Message(format!(
                    "mw_set_rate: fps is {fps}; expected frames per second above 0 and at \
                     most {} (or 0: the model's rate)",
                    mw::osc::MAX_RATE
                )));
            }
            Ok(c_int::from(h.set_rate((fps != 0.0).then_some(f))))
        })
    }
}

/// Pushes one frame: `n` raw channel values in the model's order (`mw_channel_name`), or in
/// the order given to `mw_set_channels`, at the rate given to `mw_set_rate` (the model's by
/// default); `index` is the sender's frame index (gaps up to 0.25 s are bridged, longer ones
/// and jumps back restart the take; repeated and late indices are dropped — all as `serve`
/// does). Returns 1 with an event in `*out`, 0 without
/// one, -1 on error (NULL pointer, `n` not the expected width, a NaN or infinite value, the
/// order `mw_set_channels` declared refused).
/// Allocates nothing; its work is bounded per call (see `mw_config::budget`).
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`; `frame` is NULL or points to `n` floats;
/// `out` is NULL or points to an `mw_event`.
#[no_mangle]
pub unsafe extern "C" fn mw_push(
    r: *mut mw_recognizer,
    frame: *const f32,
    n: usize,
    index: i64,
    out: *mut mw_event,
) -> c_int {
    unsafe {
        with_handle("mw_push", r, -1, |h| {
            let out = out.as_mut().ok_or(Failure::Null("mw_push", "out"))?;
            if frame.is_null() {
                return Err(Failure::Null("mw_push", "frame"));
            }
            let frame = std::slice::from_raw_parts(frame, n);
            Ok(match h.push(frame, index)? {
                Some(e) => {
                    mw_event::write(out, &e);
                    1
                }
                None => 0,
            })
        })
    }
}

/// Ends the take (end of a level, the player left): returns 1 with the next pending event in
/// `*out` while any remain, then 0; after the 0 the recogniser starts afresh and the next
/// frame may carry any index. -1 on error (NULL pointer).
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`; `out` is NULL or points to an `mw_event`.
#[no_mangle]
pub unsafe extern "C" fn mw_flush(r: *mut mw_recognizer, out: *mut mw_event) -> c_int {
    unsafe {
        with_handle("mw_flush", r, -1, |h| {
            let out = out.as_mut().ok_or(Failure::Null("mw_flush", "out"))?;
            Ok(match h.flush() {
                Some(e) => {
                    mw_event::write(out, &e);
                    1
                }
                None => 0,
            })
        })
    }
}

/// Seconds per frame the model was trained at (push frames at about this rate); 0 when `r`
/// is NULL.
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`.
#[no_mangle]
pub unsafe extern "C" fn mw_frame_time(r: *const mw_recognizer) -> f64 {
    guard("mw_frame_time", 0.0, || {
        let h = unsafe { r.as_ref() }.ok_or(Failure::Null("mw_frame_time", "r"))?;
        Ok(h.frame_time() as f64)
    })
}

/// Classification rounds dropped so far because `mw_config::budget` could not keep up (0
/// without a budget, with segments, or when `r` is NULL).
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`.
#[no_mangle]
pub unsafe extern "C" fn mw_dropped_rounds(r: *const mw_recognizer) -> u64 {
    guard("mw_dropped_rounds", 0, || {
        let h = unsafe { r.as_ref() }.ok_or(Failure::Null("mw_dropped_rounds", "r"))?;
        Ok(h.dropped_rounds())
    })
}

/// Frees a recogniser (NULL is fine). `r` must not be used afterwards.
///
/// # Safety
/// `r` is NULL or a live pointer from `mw_open`, not closed before.
#[no_mangle]
pub unsafe extern "C" fn mw_close(r: *mut mw_recognizer) {
    guard("mw_close", (), || {
        if !r.is_null() {
            drop(unsafe { Box::from_raw(r) });
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests;
