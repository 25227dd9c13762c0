//! The step rate of a candidate: how often the root bobs up and down.
//!
//! Warping takes tempo away on purpose: a slow and a quick performance of one gesture should
//! cost alike. Between walking and running that is the one thing that tells them apart for a
//! style training never saw. An elderly run travels no faster than a vigorous walk and
//! swings the legs as little, but every runner takes more steps a second than any walker:
//! on the 300 Bandai clips the root's height bobs at 1.75–2.08 Hz in every walk of every
//! style and at 2.18–2.75 Hz in every run (docs/evaluation.md). The discriminative layer
//! ([`crate::rescore`]) reads the rate as two cues beside the classes' costs.
//!
//! The rate is the period of the first peak of the root height's autocorrelation (after
//! removing its linear trend) between 1.2 and 5 Hz that reaches 0.7 × the highest peak
//! there: the highest alone is often the stride (two steps, when the left and right steps
//! differ), an octave too low. How high that peak is says how periodic the height is: near
//! 1 while walking or running, near 0 for a wave or a raise of the hands, whose rate then
//! counts for nothing. Input faster than 60 frames a second is read at every k-th frame
//! (k the smallest that brings it to 60 or less): steps are far slower than that, and the
//! cost stays that of a 60 fps series.

/// Names of the cues [`cues`] returns, in order.
pub const CUES: [&str; 2] = [
    // The autocorrelation's peak, floored at 0: how periodic the root's height is.
    "periodicity",
    // periodicity × log2(rate / 2 Hz): the step rate in octaves from 2 steps a second,
    // counted as far as the height is periodic.
    "step_rate",
];

/// Slowest and quickest step rates looked for, in Hz.
const SLOWEST: f32 = 1.2;
const QUICKEST: f32 = 5.0;
/// A peak this close to the highest counts as the period (see the module docs).
const NEAR_TOP: f32 = 0.7;
/// The highest rate a series is read at (see the module docs).
const READ_FPS: f32 = 60.0;
/// Lags of the autocorrelation kept, 0 up to one past the slowest period at `READ_FPS`
/// (⌈60 / 1.2⌉ + 1 = 51): room for every lag looked at, on the stack.
const LAGS: usize = 52;

/// The cues ([`CUES`]) of the series `values[offset + t·stride]` for `t` in `0..frames`,
/// sampled at `fps`. Allocation-free; `[0, 0]` when the series is too short to hold two
/// periods of the slowest rate, does not move, or `fps` is not a positive number.
///
/// # Panics
/// When `values` holds fewer than `offset + (frames − 1)·stride + 1` values.
pub fn cues(values: &[f32], stride: usize, offset: usize, frames: usize, fps: f32) -> [f32; 2] {
    let Some((peak, hz)) = rate(values, stride, offset, frames, fps) else {
        return [0.0; 2];
    };
    let r = peak.max(0.0);
    [r, r * (hz / 2.0).log2()]
}

/// The autocorrelation peak and the step rate in Hz (see the module docs).
fn rate(values: &[f32], stride: usize, offset: usize, n: usize, fps: f32) -> Option<(f32, f32)> {
    if !(fps.is_finite() && fps > 0.0) || n == 0 {
        return None;
    }
    // Faster input is read at every `every`-th frame.
    let every = (fps / READ_FPS).ceil().max(1.0) as usize;
    let (stride, n, fps) = (stride * every, n.div_ceil(every), fps / every as f32);
    let lo = ((fps / QUICKEST).floor() as usize).max(2);
    let hi = (fps / SLOWEST).ceil() as usize;
    if n < 2 * hi || stride == 0 || hi + 1 >= LAGS {
        return None;
    }
    let y = |t: usize| values[offset + t * stride] as f64;
    // The least-squares line through the series, so a drift up or down is no period.
    let nf = n as f64;
    let tm = (nf - 1.0) / 2.0;
    let (mut sy, mut sty, mut stt) = (0f64, 0f64, 0f64);
    for t in 0..n {
        sy += y(t);
    }
    let ym = sy / nf;
    for t in 0..n {
        let dt = t as f64 - tm;
        sty += dt * (y(t) - ym);
        stt += dt * dt;
    }
    let slope = sty / stt;
    let d = |t: usize| y(t) - ym - slope * (t as f64 - tm);
    let den: f64 = (0..n).map(|t| d(t) * d(t)).sum();
    if den <= 1e-12 {
        return None;
    }
    // Normalised autocorrelation at every lag looked at, corrected for the shrinking
    // overlap: computed once, read by both passes below.
    let mut ac = [0f64; LAGS];
    for (lag, v) in ac.iter_mut().enumerate().take(hi + 2).skip(lo - 1) {
        let s: f64 = (0..n - lag).map(|t| d(t) * d(t + lag)).sum();
        *v = s / den * nf / (n - lag) as f64;
    }
    // Peaks: lags whose autocorrelation is positive and at least both neighbours'.
    let peak = |lag: usize| ac[lag] > 0.0 && ac[lag] > ac[lag - 1] && ac[lag] >= ac[lag + 1];
    let top = (lo..=hi)
        .filter(|&lag| peak(lag))
        .map(|lag| ac[lag])
        .fold(0f64, f64::max);
    if top <= 0.0 {
        return None;
    }
    let lag = (lo..=hi).find(|&lag| peak(lag) && ac[lag] >= NEAR_TOP as f64 * top)?;
    let (a, b, c) = (ac[lag - 1], ac[lag], ac[lag + 1]);
    // The vertex of the parabola through the three: the period between frames.
    let curve = a - 2.0 * b + c;
    let shift = if curve != 0.0 {
        0.5 * (a - c) / curve
    } else {
        0.0
    };
    Some((b as f32, fps / (lag as f64 + shift) as f32))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bob(hz: f32, frames: usize, fps: f32, stride_bias: f32) -> Vec<f32> {
        // Steps at `hz`, every other one a little higher (a left and a right step), on a
        // slow rise.
        (0..frames)
            .map(|t| {
                let s = t as f32 / fps;
                (std::f32::consts::TAU * hz * s).cos()
                    + stride_bias * (std::f32::consts::PI * hz * s).cos()
                    + 0.3 * s
            })
            .collect()
    }

    #[test]
    fn finds_the_step_not_the_stride() {
        for (hz, fps) in [(1.8, 30.0), (2.5, 30.0), (2.5, 120.0)] {
            let y = bob(hz, (6.0 * fps) as usize, fps, 0.4);
            let (peak, found) = rate(&y, 1, 0, y.len(), fps).unwrap();
            assert!((found - hz).abs() < 0.05, "{hz} Hz at {fps} fps: {found}");
            assert!(peak > 0.5, "{peak}");
        }
        // Walk below 2 Hz, run above, read as octaves.
        let walk = cues(&bob(1.8, 180, 30.0, 0.4), 1, 0, 180, 30.0);
        let run = cues(&bob(2.5, 180, 30.0, 0.4), 1, 0, 180, 30.0);
        assert!(walk[1] < 0.0 && run[1] > 0.0, "{walk:?} {run:?}");
    }

    #[test]
    fn a_still_or_aperiodic_height_counts_for_nothing() {
        assert_eq!(cues(&[1.0; 200], 1, 0, 200, 30.0), [0.0, 0.0]);
        let short: Vec<f32> = (0..40).map(|t| (t as f32 * 0.8).sin()).collect();
        assert_eq!(
            cues(&short, 1, 0, 40, 30.0),
            [0.0, 0.0],
            "two periods of 1.2 Hz need 50 frames"
        );
        assert_ne!(
            cues(&short, 1, 0, 40, 15.0),
            [0.0, 0.0],
            "at 15 fps they need 25"
        );
        // One raise and lowering of the body: no period, a low peak at most.
        let once: Vec<f32> = (0..150)
            .map(|t| (std::f32::consts::PI * t as f32 / 150.0).sin())
            .collect();
        assert!(cues(&once, 1, 0, 150, 30.0)[0] < 0.3);
    }

    #[test]
    fn fast_input_is_read_at_60_fps() {
        // 2.4 Hz steps at 240 fps: read at every 4th frame, found as at 60 fps.
        let fast = bob(2.4, 6 * 240, 240.0, 0.4);
        let slow: Vec<f32> = fast.iter().step_by(4).copied().collect();
        assert_eq!(
            cues(&fast, 1, 0, fast.len(), 240.0),
            cues(&slow, 1, 0, slow.len(), 60.0)
        );
        let (_, hz) = rate(&slow, 1, 0, slow.len(), 60.0).unwrap();
        assert!((hz - 2.4).abs() < 0.05, "{hz}");
    }

    #[test]
    fn reads_one_channel_of_interleaved_frames() {
        let y = bob(2.2, 150, 30.0, 0.0);
        let frames: Vec<f32> = y.iter().flat_map(|&v| [7.0, v, -3.0]).collect();
        assert_eq!(cues(&frames, 3, 1, 150, 30.0), cues(&y, 1, 0, 150, 30.0));
    }
}
