/* motionwarp: real-time human motion labelling, C ABI (libmotionwarp).
 *
 * Generated from capi/src by cbindgen (capi/cbindgen.toml); do not edit by hand.
 * One mw_recognizer per tracked performer; a handle is used by one thread at a time.
 * Build: cargo build --release --workspace  (target/release/libmotionwarp.so and .a)
 */

#ifndef MOTIONWARP_H
#define MOTIONWARP_H

#include <stddef.h>
#include <stdint.h>

// `mw_config::spotting`: whole movements cut at rests and accepted by the model's learned
// rule, what `motionwarp serve` does by default (and `mw_open`).
#define MW_SPOTTING_SEGMENTS 0

// `mw_config::spotting`: sliding windows (`serve --spotting windows`): gestures may follow
// each other without rest, and the work per push can be capped (`mw_config::budget`).
#define MW_SPOTTING_WINDOWS 1

// A recogniser for one performer (opaque to C). Open one per tracked player.
typedef struct mw_recognizer mw_recognizer;

// Recogniser settings for `mw_open_with`. Zero in a field means the default `serve` uses
// (`mw_config c = {0};` is exactly `mw_open`).
typedef struct {
  // Windows only: at most about this much classification work per `mw_push`, in cells
  // (one element cost of one curve in a dynamic program, ≈ 0.33 ns on one AVX2 core);
  // searches that do not fit go on at the next push, and rounds are dropped when the
  // budget cannot keep up (`mw_dropped_rounds`). 0: no budget (a round's windows spread
  // over one hop).
  uint64_t budget;
  // Windows only: frames between classification rounds; 0: 0.1 s worth.
  uint32_t hop;
  // Windows only: frames without a better window before a gesture is emitted; 0: 0.2 s
  // worth.
  uint32_t settle;
  // Windows only: longest wait in frames from first finding a gesture to emitting it;
  // 0: 0.6 s worth.
  uint32_t max_delay;
  // How the stream is cut: `MW_SPOTTING_SEGMENTS` (0, the default: whole movements
  // between rests; a segment is classified whole in the push that ends it) or
  // `MW_SPOTTING_WINDOWS`.
  uint32_t spotting;
} mw_config;

// One spotted gesture, filled by `mw_push` and `mw_flush`.
typedef struct {
  // The class label, NUL-terminated (a longer label is cut at a UTF-8 character boundary).
  char label[64];
  // Frame index (the sender's numbering) of the gesture's first frame.
  int64_t start_frame;
  // Frame index of its last frame (inclusive).
  int64_t end_frame;
  // The classifier's log score of the best window (higher is better).
  float score;
  // Frame index of the newest frame when the event was decided (latency: this minus
  // `end_frame`).
  int64_t emitted_frame;
} mw_event;

#ifdef __cplusplus
extern "C" {
#endif // __cplusplus

// Loads a model file (from `motionwarp train`) and opens a recogniser with the defaults
// `motionwarp serve` uses (whole movements cut at rests, `MW_SPOTTING_SEGMENTS`). NULL on
// error; `mw_last_error()` says why. Allocates; call it before the game loop, once per
// tracked player.
//
// # Safety
// `model_path` is NULL or a NUL-terminated string.
mw_recognizer *mw_open(const char *model_path);

// `mw_open` with settings (NULL `config`: the defaults). NULL on error.
//
// # Safety
// `model_path` is NULL or a NUL-terminated string; `config` is NULL or points to an
// `mw_config`.
mw_recognizer *mw_open_with(const char *model_path, const mw_config *config);

// Why the last failing call on this thread failed: NUL-terminated, non-empty after a
// failure, "" before any. Valid until the next failing call on this thread.
const char *mw_last_error(void);

// Raw channels one frame holds (the model's), 0 when `r` is NULL.
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`.
size_t mw_channels(const mw_recognizer *r);

// The name of the model's channel `i`, "Joint.Channel" as in BVH (`Hips.Zrotation`); NULL
// when `i >= mw_channels(r)` or `r` is NULL. Owned by `r`, valid until `mw_close`.
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`.
const char *mw_channel_name(const mw_recognizer *r, size_t i);

// Declares the sender's own channel order once (as `/mocap/skeleton` does for `serve`):
// `names[0..n]` are "Joint.Channel" names; from then on `mw_push` takes frames of `n` values
// in that order, matched to the model's channels by name (extra ones ignored). A joint may
// be sent as a quaternion, "Joint.Qw", "Joint.Qx", "Joint.Qy", "Joint.Qz" (any length and
// sign), instead of the model's Euler channels, or the other way round: it is converted. Returns how
// many of the model's channels the declaration lacks (they read 0), or -1 on error. A
// declaration lacking more than a tenth of the model's channels is another skeleton and is
// refused (-1, `mw_last_error` names the missing joints; retrain on that skeleton, or map its
// joints onto the model's by name), and `mw_push` then refuses frames until a usable order is
// declared.
// Declaring a different order ends the current take (its pending events come out of the
// next calls). Allocates: call it outside the game loop.
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`; `names` is NULL or points to `n` pointers,
// each NULL or a NUL-terminated string.
int mw_set_channels(mw_recognizer *r,
                    const char *const *names,
                    size_t n);

// Declares the rate the sender's frames come at, in frames per second (as `/mocap/rate`
// does for `serve`): frames sent at another rate than the model's (`1 / mw_frame_time`) are
// resampled to it as `serve` resamples them, and events are numbered in the sender's
// frames (`mw_push`'s `index`). 0 means the model's rate (the default). Returns 1 when
// frames will be resampled, 0 when the rate is the model's, -1 on error (NULL `r`, `fps`
// negative, not finite or above 10000). Declaring a different rate ends the current take
// (its pending events come out of the next calls). Allocates: call it outside the game
// loop, before the take's first frame.
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`.
int mw_set_rate(mw_recognizer *r, double fps);

// Pushes one frame: `n` raw channel values in the model's order (`mw_channel_name`), or in
// the order given to `mw_set_channels`, at the rate given to `mw_set_rate` (the model's by
// default); `index` is the sender's frame index (gaps up to 0.25 s are bridged, longer ones
// and jumps back restart the take; repeated and late indices are dropped — all as `serve`
// does). Returns 1 with an event in `*out`, 0 without
// one, -1 on error (NULL pointer, `n` not the expected width, a NaN or infinite value, the
// order `mw_set_channels` declared refused).
// Allocates nothing; its work is bounded per call (see `mw_config::budget`).
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`; `frame` is NULL or points to `n` floats;
// `out` is NULL or points to an `mw_event`.
int mw_push(mw_recognizer *r, const float *frame, size_t n, int64_t index, mw_event *out);

// Ends the take (end of a level, the player left): returns 1 with the next pending event in
// `*out` while any remain, then 0; after the 0 the recogniser starts afresh and the next
// frame may carry any index. -1 on error (NULL pointer).
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`; `out` is NULL or points to an `mw_event`.
int mw_flush(mw_recognizer *r, mw_event *out);

// Seconds per frame the model was trained at (push frames at about this rate); 0 when `r`
// is NULL.
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`.
double mw_frame_time(const mw_recognizer *r);

// Classification rounds dropped so far because `mw_config::budget` could not keep up (0
// without a budget, with segments, or when `r` is NULL).
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`.
uint64_t mw_dropped_rounds(const mw_recognizer *r);

// Frees a recogniser (NULL is fine). `r` must not be used afterwards.
//
// # Safety
// `r` is NULL or a live pointer from `mw_open`, not closed before.
void mw_close(mw_recognizer *r);

#ifdef __cplusplus
}  // extern "C"
#endif  // __cplusplus

#endif  /* MOTIONWARP_H */
