//! Where prototypes of one length meet a candidate of another: the band's column range of
//! every row (and block of rows), each covered by one window of B's envelope.

/// Where one prototype length meets the current candidate length.
#[derive(Clone, Debug, Default)]
pub(super) struct Geometry {
    /// The least radius whose window covers every row's band range.
    pub(super) r: usize,
    /// Each row's window centre.
    pub(super) centre: Vec<u32>,
    /// The same for blocks of [`BLOCK`] rows (the union of their ranges).
    pub(super) block_r: usize,
    pub(super) block_centre: Vec<u32>,
}

/// The smallest radius whose window covers each of `ranges` (column ranges of a candidate
/// of `m` frames), and each range's window centre.
pub(super) fn covering(ranges: &[(usize, usize)], m: usize) -> (usize, Vec<u32>) {
    let mut centre = Vec::with_capacity(ranges.len());
    let r = covering_into(ranges, m, &mut centre);
    (r, centre)
}

/// [`covering`] into `centre` (cleared first): no allocation once it is large enough.
pub(super) fn covering_into(ranges: &[(usize, usize)], m: usize, centre: &mut Vec<u32>) -> usize {
    let r = ranges
        .iter()
        .map(|&(lo, hi)| (hi - lo).div_ceil(2))
        .max()
        .unwrap_or(0);
    centre.clear();
    centre.extend(ranges.iter().map(|&(lo, hi)| {
        // Against the left edge the window clips to [0, hi]; elsewhere it starts
        // at lo. A wider window around the same centre covers the range too.
        let t = if lo == 0 {
            hi.saturating_sub(r)
        } else {
            (lo + r).min(m - 1)
        };
        t as u32
    }));
    r
}
