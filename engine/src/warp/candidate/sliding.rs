//! B's envelope table for one radius: van Herk / Gil-Werman sliding min and max over
//! every curve, three passes, independent of any prototype.

use super::{greater, lesser};
use crate::warp::kernel::{isa, Isa};

/// `out[..m·c]` = min and `out[m·c..]` = max of `x` over columns `[t − r, t + r] ∩ [0, m)`
/// for every `t`, per curve. Exact (no wider than the clipped window).
pub fn envelope(
    x: &[f32],
    m: usize,
    c: usize,
    r: usize,
    g: &mut Vec<f32>,
    h: &mut Vec<f32>,
    out: &mut [f32],
) {
    let (lo, hi) = out.split_at_mut(m * c);
    match isa() {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 | Isa::Avx512 => {
            // SAFETY: `isa()` returns Avx2/Avx512 only when the CPU has AVX2 and FMA.
            unsafe {
                sweep_avx2::<false>(x, m, c, r, g, h, lo);
                sweep_avx2::<true>(x, m, c, r, g, h, hi);
            }
        }
        _ => {
            sweep::<false>(x, m, c, r, g, h, lo);
            sweep::<true>(x, m, c, r, g, h, hi);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sweep_avx2<const MAX: bool>(
    x: &[f32],
    m: usize,
    c: usize,
    r: usize,
    g: &mut Vec<f32>,
    h: &mut Vec<f32>,
    out: &mut [f32],
) {
    sweep::<MAX>(x, m, c, r, g, h, out)
}

/// One van Herk / Gil-Werman sliding min (or max) over blocks of `w = 2r + 1` columns.
#[inline(always)]
fn sweep<const MAX: bool>(
    x: &[f32],
    m: usize,
    c: usize,
    r: usize,
    g: &mut Vec<f32>,
    h: &mut Vec<f32>,
    out: &mut [f32],
) {
    let op = |a: f32, b: f32| if MAX { greater(a, b) } else { lesser(a, b) };
    let w = 2 * r + 1;
    // Every cell below is written before it is read: grow only.
    for buf in [&mut *g, &mut *h] {
        if buf.len() < m * c {
            buf.resize(m * c, 0.0);
        }
    }
    // g: running extreme from each block's start; h: from each block's end.
    for t in 0..m {
        let row = &x[t * c..(t + 1) * c];
        if t % w == 0 {
            g[t * c..(t + 1) * c].copy_from_slice(row);
        } else {
            let (before, here) = g.split_at_mut(t * c);
            let prev = &before[(t - 1) * c..];
            for ((o, &p), &v) in here[..c].iter_mut().zip(prev).zip(row) {
                *o = op(p, v);
            }
        }
    }
    for t in (0..m).rev() {
        let row = &x[t * c..(t + 1) * c];
        if t % w == w - 1 || t == m - 1 {
            h[t * c..(t + 1) * c].copy_from_slice(row);
        } else {
            let (here, after) = h.split_at_mut((t + 1) * c);
            let next = &after[..c];
            for ((o, &n), &v) in here[t * c..].iter_mut().zip(next).zip(row) {
                *o = op(n, v);
            }
        }
    }
    let last_block = (m - 1) / w;
    for t in 0..m {
        let a = t.saturating_sub(r);
        let b = (t + r).min(m - 1);
        let o = &mut out[t * c..(t + 1) * c];
        if a == 0 {
            // b ≤ 2r: the window lies in block 0.
            o.copy_from_slice(&g[b * c..(b + 1) * c]);
        } else if a / w == last_block {
            o.copy_from_slice(&h[a * c..(a + 1) * c]);
        } else {
            // [a, b] spans two neighbouring blocks (b = m − 1 or b − a = w − 1).
            let (ha, gb) = (&h[a * c..(a + 1) * c], &g[b * c..(b + 1) * c]);
            for ((o, &p), &q) in o.iter_mut().zip(ha).zip(gb) {
                *o = op(p, q);
            }
        }
    }
}
