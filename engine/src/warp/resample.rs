//! The warped sequence `B_W`: B carried onto A's time axis along a warping path (§3.2).
//!
//! For every sample `i` of A, with `J(i)` the B samples the path matches to it:
//! - **deletion** (`|J(i)| > 1`): several B samples meet one A sample → their mean;
//! - **substitution** (`J(i) = {j}` and `j` matches only `i`) → `b[j]` copied;
//! - **insertion** (`J(i) = {j}` and `j` matches the run `i0..=i0+k` of A) → the
//!   `k+1` A samples get the uniform cubic B-spline of B (control points `b`, ends
//!   clamped) evaluated at `k+1` equally spaced times spread symmetrically around
//!   `j`, `u_r = j + (r + ½)/(k+1) − ½`. This is our reading of the paper's "Timmer
//!   cubic B-spline distribution around the original value": the held sample becomes
//!   a smooth local ramp through its neighbours instead of a flat step. The cubic
//!   B-spline approximates rather than interpolates, so a held sample is smoothed
//!   with weights (1/6, 4/6, 1/6) at its centre.

#![allow(clippy::needless_range_loop)] // index loops over one curve range of a time-major frame read clearer

/// Scratch arrays for [`resample_group`]; reused between calls.
#[derive(Default, Debug)]
pub struct Runs {
    /// For each A sample, the first and last B sample on the path.
    j_range: Vec<(u32, u32)>,
    /// For each B sample, the first and last A sample on the path.
    i_range: Vec<(u32, u32)>,
}

impl Runs {
    /// Empty runs with room for what `self` holds.
    pub fn sized_like(&self) -> Runs {
        Runs {
            j_range: super::sized_like(&self.j_range),
            i_range: super::sized_like(&self.i_range),
        }
    }
}

/// Uniform cubic B-spline of curve `c` of `b` (time-major, `curves` wide, `m` frames) at time `u`.
#[inline]
pub fn bspline(b: &[f32], curves: usize, m: usize, c: usize, u: f32) -> f32 {
    let k = u.floor();
    let t = u - k;
    let k = k as i64;
    let p = |idx: i64| b[(idx.clamp(0, m as i64 - 1) as usize) * curves + c];
    let t2 = t * t;
    let t3 = t2 * t;
    let w0 = (1.0 - t) * (1.0 - t) * (1.0 - t) / 6.0;
    let w1 = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0;
    let w2 = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0;
    let w3 = t3 / 6.0;
    w0 * p(k - 1) + w1 * p(k) + w2 * p(k + 1) + w3 * p(k + 2)
}

/// Writes the curves `curves.0..curves.1` of B, warped along `path`, into `out`
/// (time-major, `n × total_curves`, A's length).
#[allow(clippy::too_many_arguments)] // all plain slices and sizes of one hot loop
pub fn resample_group(
    path: &[(u32, u32)],
    b: &[f32],
    total_curves: usize,
    n: usize,
    m: usize,
    curves: (u32, u32),
    runs: &mut Runs,
    out: &mut [f32],
) {
    runs.j_range.clear();
    runs.j_range.resize(n, (u32::MAX, 0));
    runs.i_range.clear();
    runs.i_range.resize(m, (u32::MAX, 0));
    for &(i, j) in path {
        let jr = &mut runs.j_range[i as usize];
        jr.0 = jr.0.min(j);
        jr.1 = jr.1.max(j);
        let ir = &mut runs.i_range[j as usize];
        ir.0 = ir.0.min(i);
        ir.1 = ir.1.max(i);
    }
    let (c0, c1) = (curves.0 as usize, curves.1 as usize);
    for i in 0..n {
        let (j0, j1) = runs.j_range[i];
        let dst = &mut out[i * total_curves..(i + 1) * total_curves];
        if j1 > j0 {
            let count = (j1 - j0 + 1) as f32;
            for c in c0..c1 {
                let mut s = 0.0;
                for j in j0..=j1 {
                    s += b[j as usize * total_curves + c];
                }
                dst[c] = s / count;
            }
        } else {
            let j = j0 as usize;
            let (i0, i1) = runs.i_range[j];
            if i1 > i0 {
                let k1 = (i1 - i0 + 1) as f32;
                let r = (i - i0 as usize) as f32;
                let u = j as f32 + (r + 0.5) / k1 - 0.5;
                for c in c0..c1 {
                    dst[c] = bspline(b, total_curves, m, c, u);
                }
            } else {
                dst[c0..c1].copy_from_slice(&b[j * total_curves + c0..j * total_curves + c1]);
            }
        }
    }
}
