//! A motion: a set of curves `q[l,d](t)` sampled on a common frame clock.
//!
//! Storage is frames × curves, time-major (`values[t * curves + c]`), so one frame
//! is one contiguous slice. That layout is what the warping kernels want: at every
//! cell of the dynamic program all curves are read side by side, which the compiler
//! turns into SIMD loads, and a streaming frame from OSC appends in one copy.

use std::fmt;

/// One motion clip (or a window of a live stream): `frames × curves` f32 samples.
#[derive(Clone, PartialEq)]
pub struct Motion {
    /// Curve names, `Joint.Channel` (for example `Hand_L.Zrotation`).
    pub names: Vec<String>,
    /// Seconds between frames.
    pub frame_time: f32,
    /// Where the motion came from (a file path, `osc:performer`, `synth`…), for messages.
    pub source: String,
    /// Time-major samples, `values.len() == frames * names.len()`.
    pub values: Vec<f32>,
}

impl fmt::Debug for Motion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Motion")
            .field("source", &self.source)
            .field("frames", &self.frames())
            .field("curves", &self.curves())
            .field("frame_time", &self.frame_time)
            .finish()
    }
}

impl Motion {
    /// Builds a motion from time-major samples.
    ///
    /// # Panics
    /// When `values.len()` is not a multiple of `names.len()`: that is a programming
    /// error, not bad input (loaders validate before they get here).
    pub fn new(names: Vec<String>, frame_time: f32, source: String, values: Vec<f32>) -> Self {
        assert!(
            (names.is_empty() && values.is_empty())
                || (!names.is_empty() && values.len().is_multiple_of(names.len())),
            "motion values ({}) are not a whole number of frames of {} curves",
            values.len(),
            names.len()
        );
        Motion {
            names,
            frame_time,
            source,
            values,
        }
    }

    /// Builds a motion from curve-major data (`curves[c][t]`); all curves must have one length.
    pub fn from_curves(
        names: Vec<String>,
        frame_time: f32,
        source: String,
        curves: &[Vec<f32>],
    ) -> Self {
        assert_eq!(names.len(), curves.len(), "one name per curve");
        let frames = curves.first().map_or(0, Vec::len);
        assert!(
            curves.iter().all(|c| c.len() == frames),
            "curves differ in length"
        );
        let mut values = Vec::with_capacity(frames * curves.len());
        for t in 0..frames {
            values.extend(curves.iter().map(|c| c[t]));
        }
        Motion::new(names, frame_time, source, values)
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        if self.names.is_empty() {
            0
        } else {
            self.values.len() / self.names.len()
        }
    }

    /// Number of curves.
    pub fn curves(&self) -> usize {
        self.names.len()
    }

    /// The samples of frame `t`, one per curve.
    pub fn frame(&self, t: usize) -> &[f32] {
        let c = self.curves();
        &self.values[t * c..(t + 1) * c]
    }

    /// Curve `c` copied out as a series (curve-major), for plotting and tests.
    pub fn curve(&self, c: usize) -> Vec<f32> {
        (0..self.frames())
            .map(|t| self.values[t * self.curves() + c])
            .collect()
    }

    /// Index of the curve called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Frames `start..end` as a new motion.
    pub fn slice(&self, start: usize, end: usize) -> Motion {
        let c = self.curves();
        Motion::new(
            self.names.clone(),
            self.frame_time,
            self.source.clone(),
            self.values[start * c..end * c].to_vec(),
        )
    }

    /// The joint of a curve name: everything before the last `.`.
    pub fn joint_of(name: &str) -> &str {
        name.rsplit_once('.').map_or(name, |(j, _)| j)
    }
}

/// Derivative estimate of eq. (3) of the paper for one time-major block.
///
/// `D[i] = q[i] − q[i−1]`; the first element takes the second's estimate, and a
/// one-frame series has derivative 0. Writes into `out` (same layout as `values`).
pub fn derivatives_into(values: &[f32], curves: usize, out: &mut Vec<f32>) {
    out.clear();
    out.resize(values.len(), 0.0);
    if curves == 0 {
        return;
    }
    let frames = values.len() / curves;
    for t in 1..frames {
        let (prev, cur) = (
            &values[(t - 1) * curves..t * curves],
            &values[t * curves..(t + 1) * curves],
        );
        let dst = &mut out[t * curves..(t + 1) * curves];
        for ((d, &p), &q) in dst.iter_mut().zip(prev).zip(cur) {
            *d = q - p;
        }
    }
    if frames >= 2 {
        let (first, rest) = out.split_at_mut(curves);
        first.copy_from_slice(&rest[..curves]);
    }
}
