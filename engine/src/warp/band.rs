//! Sakoe-Chiba band geometry for series of unequal length.
//!
//! Row `i` of A (length `n`) is centred on column `i·(m−1)/(n−1)` of B (length `m`),
//! the straight line from (0,0) to (n−1,m−1), and covers `radius` columns either side.
//! Rows are widened where needed so that consecutive rows always connect (a warping
//! path can only step right, down or diagonally), which matters when `m` is much
//! larger than `n` and the diagonal is steeper than the band is wide. Each row is
//! the union of the row-wise band `|j − i·s| ≤ K` and the column-wise band
//! `|i − j/s| ≤ K` (`s = (m−1)/(n−1)`), so a wider radius always gives a superset.
//! Row edges are rounded outwards, so for unequal lengths the band of (B, A) is
//! close to, but not exactly, the transpose of the band of (A, B) (a cell at some
//! edges): warping B onto A and A onto B may differ slightly, which is why training
//! symmetrises δ explicitly. A radius of at least `max(n, m)` covers the whole
//! matrix: that is plain unbanded DTW.

/// The columns `lo[i]..=hi[i]` of every row of a banded warping matrix.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Band {
    /// First column of each row.
    pub lo: Vec<u32>,
    /// Last column of each row (inclusive).
    pub hi: Vec<u32>,
    /// The widest row, `max(hi − lo + 1)`: the stride of band-shaped buffers.
    pub width: usize,
    /// Total number of cells in the band.
    pub cells: usize,
}

impl Band {
    /// An empty band, to be filled by [`Band::compute`].
    pub fn new() -> Self {
        Band::default()
    }

    /// An empty band with room for rows as many as `self` held (no allocation in
    /// [`Band::compute`] up to them).
    pub fn sized_like(&self) -> Self {
        Band {
            lo: Vec::with_capacity(self.lo.capacity()),
            hi: Vec::with_capacity(self.hi.capacity()),
            width: 0,
            cells: 0,
        }
    }

    /// Recomputes the band for an `n × m` matrix (A has `n` rows, B has `m` columns), reusing storage.
    pub fn compute(&mut self, n: usize, m: usize, radius: usize) {
        self.lo.clear();
        self.hi.clear();
        self.width = 0;
        self.cells = 0;
        if n == 0 || m == 0 {
            return;
        }
        let slope = if n > 1 {
            (m - 1) as f64 / (n - 1) as f64
        } else {
            0.0
        };
        let r = radius as f64;
        let last = (m - 1) as i64;
        let mut prev_hi: i64 = -1;
        for i in 0..n {
            let x = i as f64;
            let centre = x * slope;
            // Union of the row-wise band |j − i·s| ≤ K and the column-wise band
            // |i − j/s| ≤ K: symmetric in A and B, and growing with K.
            let mut lo = ((centre.floor() - r).min(((x - r) * slope).ceil()) as i64).clamp(0, last);
            let mut hi = ((centre.ceil() + r).max(((x + r) * slope).floor()) as i64).clamp(0, last);
            if n == 1 {
                // A one-row A must cover every column of B.
                lo = 0;
                hi = last;
            }
            if i == 0 {
                lo = 0;
            }
            if i == n - 1 {
                hi = last;
            }
            // Connect to the previous row: the path enters row i at a column ≤ prev_hi + 1.
            // Only radius 0 with a slope above 1 needs this.
            lo = lo.min(prev_hi + 1);
            hi = hi.max(lo);
            self.lo.push(lo as u32);
            self.hi.push(hi as u32);
            let w = (hi - lo + 1) as usize;
            self.width = self.width.max(w);
            self.cells += w;
            prev_hi = hi;
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.lo.len()
    }
}
