//! Agglomerative clustering of primitive motions (§4.1 of the paper).
//!
//! Every motion starts in a group of its own. The distance of two groups `G_a`, `G_b`
//! is the average discrepancy `δ` over all pairs inside their union (eq. 5):
//!
//! ```text
//! D_ab = (S_aa + S_bb + S_ab) / C(n_a + n_b, 2)
//! ```
//!
//! where `S_aa` is the sum of `δ` over the pairs inside `G_a` and `S_ab` the sum over
//! the pairs with one motion in each group. The closest pair merges, until the next
//! merge would exceed `D_max` (eq. 6).
//!
//! Keeping the group sums makes a merge cost O(groups): merging `a` and `b` into `k`
//! only needs `S_kk = S_aa + S_bb + S_ab` and `S_kl = S_al + S_bl` for every other `l`,
//! and only distances involving `k` change. Each group caches its nearest other
//! group; after a merge only groups whose nearest was `a` or `b` rescan their row, the
//! rest compare against the new group once. 2,000 motions cluster in about a second.
//! The sums between groups are kept as a strict upper triangle like δ's, `n(n−1)/2`
//! f32s: with δ, `n²` floats of memory while the agglomeration runs (f64 sums were
//! `1.5 n²`, a full square of them `2 n²`). Each merge adds two rows in f64 and rounds
//! once when storing, so a sum carries one f32 rounding per merge it went through
//! (relative error about `6·10⁻⁸` each); the O(n) sums inside groups stay in f64.
//! Only merge decisions that were ties within that rounding can differ from exact sums.
//!
//! The distance is not a reducible linkage (a merged group can be *closer* to a third
//! group than either part was, because the union's average includes the tight
//! inner pairs), so the sequence of merge distances need not rise: the stopping rule
//! stops at the first merge above `D_max`, exactly as eq. (6) says, and
//! [`Dendrogram::cut`] replays that prefix of the merges.

/// A symmetric matrix of discrepancies with a zero diagonal, stored as its strict upper
/// triangle (`n(n−1)/2` floats).
#[derive(Clone, Debug, PartialEq)]
pub struct Discrepancies {
    n: usize,
    upper: Vec<f32>,
}

impl Discrepancies {
    /// An `n × n` matrix of zeros.
    pub fn zeros(n: usize) -> Self {
        Discrepancies {
            n,
            upper: vec![0.0; n * n.saturating_sub(1) / 2],
        }
    }

    /// Builds the matrix from `f(i, j)` for every `i < j`.
    pub fn from_fn(n: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let mut d = Self::zeros(n);
        for i in 0..n {
            for j in i + 1..n {
                d.set(i, j, f(i, j));
            }
        }
        d
    }

    /// Builds the matrix from its strict upper triangle in row order
    /// (`(0,1), (0,2), …, (0,n−1), (1,2), …`), as [`Discrepancies::pairs`] lists it.
    ///
    /// # Panics
    /// When `upper.len() != n(n−1)/2`.
    pub fn from_upper(n: usize, upper: Vec<f32>) -> Self {
        assert_eq!(upper.len(), n * n.saturating_sub(1) / 2, "not a triangle");
        Discrepancies { n, upper }
    }

    /// Every pair `(i, j)`, `i < j`, in storage order.
    pub fn pairs(n: usize) -> impl Iterator<Item = (usize, usize)> {
        (0..n).flat_map(move |i| (i + 1..n).map(move |j| (i, j)))
    }

    /// Number of motions.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the matrix is empty.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    #[inline]
    fn index(&self, i: usize, j: usize) -> usize {
        debug_assert!(i < j && j < self.n);
        // Rows 0..i hold (n−1) + (n−2) + … + (n−i) entries.
        i * (2 * self.n - i - 1) / 2 + (j - i - 1)
    }

    /// `δ(i, j)` (0 on the diagonal).
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f32 {
        match i.cmp(&j) {
            std::cmp::Ordering::Equal => 0.0,
            std::cmp::Ordering::Less => self.upper[self.index(i, j)],
            std::cmp::Ordering::Greater => self.upper[self.index(j, i)],
        }
    }

    /// Sets `δ(i, j) = δ(j, i) = v` (`i ≠ j`).
    pub fn set(&mut self, i: usize, j: usize, v: f32) {
        let k = if i < j {
            self.index(i, j)
        } else {
            self.index(j, i)
        };
        self.upper[k] = v;
    }

    /// The sub-matrix of the motions `idx` (in that order).
    pub fn subset(&self, idx: &[usize]) -> Discrepancies {
        Discrepancies::from_fn(idx.len(), |a, b| self.get(idx[a], idx[b]))
    }
}

/// One merge of the agglomeration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Merge {
    /// A motion of the first group (its smallest index).
    pub a: usize,
    /// A motion of the second group (its smallest index); `a < b`.
    pub b: usize,
    /// The distance of the two groups: the average `δ` inside their union.
    pub distance: f32,
    /// Size of the merged group.
    pub size: usize,
    /// The average `δ` between the two groups only (`S_ab / (n_a n_b)`, average
    /// linkage): how far apart they were, undiluted by their inner pairs.
    pub between: f32,
    /// Size of the smaller of the two groups.
    pub smaller: usize,
    /// `between` over the larger inner average `δ` of the two groups (counting only
    /// groups of two or more): how many times farther apart the groups are than their
    /// members are from each other. 0 when both groups are single motions.
    pub separation: f32,
}

/// The full merge history of an agglomeration, down to a single group.
#[derive(Clone, Debug, PartialEq)]
pub struct Dendrogram {
    /// Number of motions.
    pub n: usize,
    /// The `n − 1` merges in the order they happen.
    pub merges: Vec<Merge>,
}

/// Runs the agglomeration to the end (one group) and records every merge.
///
/// Ties go to the pair with the smallest indices, so the result is deterministic.
/// Sums inside groups are kept in f64 so that thousands of additions do not drift;
/// sums between groups are added in f64 and stored as f32 (see the module docs).
pub fn agglomerate(delta: &Discrepancies) -> Dendrogram {
    agglomerate_stored::<f32>(delta)
}

/// How the sums between groups are stored: f32 in training; f64 (exact up to f64
/// rounding) in the tests that check f32 changes nothing but rounding.
trait Sum: Copy {
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
}

impl Sum for f32 {
    #[inline]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

impl Sum for f64 {
    #[inline]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
}

fn agglomerate_stored<S: Sum>(delta: &Discrepancies) -> Dendrogram {
    let n = delta.len();
    let mut merges = Vec::with_capacity(n.saturating_sub(1));
    if n < 2 {
        return Dendrogram { n, merges };
    }
    // Group k lives in slot k (its smallest member); `inner[k]` is S_kk, `between` the
    // strict upper triangle of S_kl in δ's own layout. f32 like δ: `n(n−1)/2` values,
    // as large as δ itself, and in f64 they were the largest buffer of training.
    let mut between: Vec<S> = delta.upper.iter().map(|&v| S::from_f64(v as f64)).collect();
    let at = |i: usize, j: usize| -> usize {
        let (i, j) = if i < j { (i, j) } else { (j, i) };
        debug_assert!(i < j && j < n);
        i * (2 * n - i - 1) / 2 + (j - i - 1)
    };
    let mut inner = vec![0.0f64; n];
    let mut size = vec![1usize; n];
    let mut alive: Vec<usize> = (0..n).collect();
    let dist = |inner: &[f64], size: &[usize], between: &[S], a: usize, b: usize| -> f64 {
        let s = size[a] + size[b];
        let pairs = (s * (s - 1) / 2) as f64;
        (inner[a] + inner[b] + between[at(a, b)].to_f64()) / pairs
    };
    // Nearest other group of each group: (distance, slot).
    let mut nearest = vec![(f64::INFINITY, usize::MAX); n];
    let rescan =
        |k: usize, alive: &[usize], inner: &[f64], size: &[usize], between: &[S]| -> (f64, usize) {
            let mut best = (f64::INFINITY, usize::MAX);
            for &l in alive {
                if l != k {
                    let d = dist(inner, size, between, k, l);
                    if d < best.0 || (d == best.0 && l < best.1) {
                        best = (d, l);
                    }
                }
            }
            best
        };
    for &k in &alive {
        nearest[k] = rescan(k, &alive, &inner, &size, &between);
    }
    while alive.len() > 1 {
        // The closest pair: the group whose nearest neighbour is nearest.
        let mut best = (f64::INFINITY, usize::MAX, usize::MAX);
        for &k in &alive {
            let (d, l) = nearest[k];
            let (lo, hi) = (k.min(l), k.max(l));
            if d < best.0 || (d == best.0 && (lo, hi) < (best.1, best.2)) {
                best = (d, lo, hi);
            }
        }
        let (d, a, b) = best;
        let between_avg = between[at(a, b)].to_f64() / (size[a] * size[b]) as f64;
        let inner_avg =
            |k: usize| (size[k] > 1).then(|| inner[k] / (size[k] * (size[k] - 1) / 2) as f64);
        let spread = match (inner_avg(a), inner_avg(b)) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, y) => x.or(y),
        };
        let separation = match spread {
            Some(w) if w > 0.0 => between_avg / w,
            Some(_) => f64::INFINITY,
            None => 0.0,
        };
        let smaller = size[a].min(size[b]);
        // Merge b into a (a < b keeps "slot = smallest member").
        inner[a] += inner[b] + between[at(a, b)].to_f64();
        size[a] += size[b];
        alive.retain(|&x| x != b);
        for &l in &alive {
            if l != a {
                // Added in f64, rounded once: the stored sum is the nearest f32 to the
                // exact sum of the two stored parts.
                let v = between[at(a, l)].to_f64() + between[at(b, l)].to_f64();
                between[at(a, l)] = S::from_f64(v);
            }
        }
        merges.push(Merge {
            a,
            b,
            distance: d as f32,
            size: size[a],
            between: between_avg as f32,
            smaller,
            separation: separation as f32,
        });
        if alive.len() < 2 {
            break;
        }
        nearest[a] = rescan(a, &alive, &inner, &size, &between);
        for i in 0..alive.len() {
            let l = alive[i];
            if l == a {
                continue;
            }
            if nearest[l].1 == a || nearest[l].1 == b {
                nearest[l] = rescan(l, &alive, &inner, &size, &between);
            } else {
                let d = dist(&inner, &size, &between, l, a);
                if d < nearest[l].0 || (d == nearest[l].0 && a < nearest[l].1) {
                    nearest[l] = (d, a);
                }
            }
        }
    }
    Dendrogram { n, merges }
}

/// How [`Dendrogram::auto_dmax`] chose its threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AutoDmax {
    /// The chosen `D_max`.
    pub dmax: f32,
    /// Merges applied before the cut.
    pub merges: usize,
    /// The largest merge distance applied so far at the cut (`M_k`).
    pub below: f32,
    /// The first merge distance refused (`d_{k+1}`); infinite when nothing is refused.
    pub above: f32,
    /// Whether a clear gap was found; otherwise everything merges into one group.
    pub gap_found: bool,
}

impl Dendrogram {
    /// The groups after applying merges while their distance is `≤ dmax` and stopping
    /// at the first that exceeds it (eq. 6). Returns one group index per motion;
    /// groups are numbered by their smallest member, in increasing order.
    pub fn cut(&self, dmax: f32) -> Vec<usize> {
        let k = self
            .merges
            .iter()
            .position(|m| m.distance > dmax)
            .unwrap_or(self.merges.len());
        self.cut_after(k)
    }

    /// The groups after the first `k` merges (see [`Dendrogram::cut`]).
    pub fn cut_after(&self, k: usize) -> Vec<usize> {
        let mut parent: Vec<usize> = (0..self.n).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for m in &self.merges[..k.min(self.merges.len())] {
            let (ra, rb) = (find(&mut parent, m.a), find(&mut parent, m.b));
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            parent[hi] = lo;
        }
        let roots: Vec<usize> = (0..self.n).map(|x| find(&mut parent, x)).collect();
        let mut ids = vec![usize::MAX; self.n];
        let mut next = 0;
        let mut out = vec![0; self.n];
        for x in 0..self.n {
            let r = roots[x];
            if ids[r] == usize::MAX {
                ids[r] = next;
                next += 1;
            }
            out[x] = ids[r];
        }
        out
    }

    /// An automatic `D_max` from the dendrogram: cut before the first merge of two real
    /// groups that are clearly apart.
    ///
    /// The union-average distance of eq. (5) dilutes the gap between two groups with
    /// their tight inner pairs (two equal groups with inner average `w` and mutual
    /// average `b` merge at about `(w + b)/2`), so jumps of the merge-distance curve
    /// are faint. The rule looks at each merge's [`Merge::separation`] instead
    /// (`b / w`, how many times farther apart the groups are than their members) and
    /// cuts before the first merge whose two groups both have at least two motions
    /// and whose separation is at least `min_ratio`, provided eq. (6) can stop there
    /// (its union distance exceeds every earlier one). `D_max` is then the midpoint
    /// between the largest merge distance applied and the refused one, so replaying
    /// eq. (6) with it stops exactly there. Without such a merge the motions are
    /// taken as one group (`D_max` = the last merge distance). Single outliers never
    /// trigger a cut: they join the nearest group; and the cut waits until at most a
    /// tenth of the motions (at least one) are still alone, because one `D_max` serves
    /// dense and sparse classes alike, and the densest groups separate long before
    /// the sparse ones have formed.
    pub fn auto_dmax(&self, min_ratio: f32) -> AutoDmax {
        let d: Vec<f32> = self.merges.iter().map(|m| m.distance).collect();
        let top = d.iter().copied().fold(0.0, f32::max);
        let mut running = f32::NEG_INFINITY;
        // Motions still alone before merge k; a cut with many of them left would only
        // have found the densest groups (dense and sparse classes share one D_max).
        let mut alone = self.n;
        let allowed_alone = (self.n / 10).max(1);
        for (k, m) in self.merges.iter().enumerate() {
            if k > 0
                && m.smaller >= 2
                && m.separation >= min_ratio
                && m.distance > running
                && alone <= allowed_alone
            {
                return AutoDmax {
                    dmax: running + 0.5 * (m.distance - running),
                    merges: k,
                    below: running,
                    above: m.distance,
                    gap_found: true,
                };
            }
            running = running.max(m.distance);
            if m.smaller == 1 {
                alone -= if m.size == 2 { 2 } else { 1 };
            }
        }
        AutoDmax {
            dmax: top,
            merges: d.len(),
            below: top,
            above: f32::INFINITY,
            gap_found: false,
        }
    }
}

/// The medoid of `members`: the member with the least summed (hence mean) `δ` to the
/// others; ties go to the first.
pub fn medoid(delta: &Discrepancies, members: &[usize]) -> usize {
    let mut best = (f64::INFINITY, members[0]);
    for &i in members {
        let s: f64 = members.iter().map(|&j| delta.get(i, j) as f64).sum();
        if s < best.0 {
            best = (s, i);
        }
    }
    best.1
}

/// Adjusted Rand index of two labellings of the same items (Hubert & Arabie 1985):
/// 1 for identical partitions (up to renaming), about 0 for independent ones.
pub fn adjusted_rand_index(a: &[usize], b: &[usize]) -> f64 {
    assert_eq!(a.len(), b.len(), "labellings of different lengths");
    let n = a.len();
    if n < 2 {
        return 1.0;
    }
    let ka = a.iter().max().map_or(0, |m| m + 1);
    let kb = b.iter().max().map_or(0, |m| m + 1);
    let mut table = vec![0u64; ka * kb];
    for (&x, &y) in a.iter().zip(b) {
        table[x * kb + y] += 1;
    }
    let c2 = |x: u64| (x * x.saturating_sub(1) / 2) as f64;
    let index: f64 = table.iter().map(|&x| c2(x)).sum();
    let rows: f64 = (0..ka)
        .map(|i| c2(table[i * kb..(i + 1) * kb].iter().sum()))
        .sum();
    let cols: f64 = (0..kb)
        .map(|j| c2((0..ka).map(|i| table[i * kb + j]).sum()))
        .sum();
    let total = c2(n as u64);
    let expected = rows * cols / total;
    let max = 0.5 * (rows + cols);
    if max == expected {
        // Both partitions are all-singletons or all-one-group: identical iff equal.
        return if index == expected { 1.0 } else { 0.0 };
    }
    (index - expected) / (max - expected)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The paper's algorithm written the obvious way: recompute every group distance
    /// from δ at every step.
    fn naive(delta: &Discrepancies) -> Vec<(Vec<usize>, f32)> {
        let n = delta.len();
        let mut groups: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
        let mut out = Vec::new();
        while groups.len() > 1 {
            let mut best = (f64::INFINITY, 0, 0);
            for x in 0..groups.len() {
                for y in x + 1..groups.len() {
                    let u: Vec<usize> = groups[x].iter().chain(&groups[y]).copied().collect();
                    let mut s = 0.0f64;
                    for p in 0..u.len() {
                        for q in p + 1..u.len() {
                            s += delta.get(u[p], u[q]) as f64;
                        }
                    }
                    let d = s / (u.len() * (u.len() - 1) / 2) as f64;
                    if d < best.0 {
                        best = (d, x, y);
                    }
                }
            }
            let (d, x, y) = best;
            let gy = groups.remove(y);
            groups[x].extend(gy);
            groups[x].sort();
            out.push((groups[x].clone(), d as f32));
        }
        out
    }

    #[test]
    fn group_sums_match_naive_recomputation() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for n in [2usize, 3, 5, 9, 17, 30] {
            for _ in 0..5 {
                let d = Discrepancies::from_fn(n, |_, _| rng.gen_range(0.0f32..10.0));
                let fast = agglomerate(&d);
                let slow = naive(&d);
                assert_eq!(fast.merges.len(), slow.len());
                for (k, (m, (members, dist))) in fast.merges.iter().zip(&slow).enumerate() {
                    assert!(
                        (m.distance - dist).abs() <= 1e-4 * dist.max(1.0),
                        "n={n} merge {k}: {} vs {dist}",
                        m.distance
                    );
                    assert_eq!(m.size, members.len(), "n={n} merge {k}");
                    // The merged group is the same set of motions.
                    let labels = fast.cut_after(k + 1);
                    let got: Vec<usize> = (0..n).filter(|&x| labels[x] == labels[m.a]).collect();
                    assert_eq!(&got, members, "n={n} merge {k}");
                }
            }
        }
    }

    /// f32 sums between groups against f64 ones on matrices far larger than the naive
    /// check can afford: the same merges in the same order, distances equal up to
    /// rounding. Uniform random δ is the hard case (no structure, many close
    /// distances); clustered δ is what training sees.
    #[test]
    fn f32_sums_merge_like_f64_sums() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for (n, groups) in [(300usize, 1usize), (300, 6), (600, 12)] {
            let d = Discrepancies::from_fn(n, |i, j| {
                let base = if i % groups == j % groups { 1.0 } else { 4.0 };
                base + rng.gen_range(0.0f32..1.0)
            });
            let single = agglomerate_stored::<f32>(&d);
            let double = agglomerate_stored::<f64>(&d);
            let mut worst = 0.0f32;
            for (k, (x, y)) in single.merges.iter().zip(&double.merges).enumerate() {
                assert_eq!((x.a, x.b, x.size), (y.a, y.b, y.size), "n={n} merge {k}");
                let rel = (x.distance - y.distance).abs() / y.distance;
                worst = worst.max(rel);
            }
            assert!(worst <= 1e-6, "n={n} groups={groups}: relative {worst}");
        }
    }

    #[test]
    fn two_clear_groups_and_auto_dmax() {
        // Motions 0..4 close to each other, 4..9 close, the groups far apart.
        let g = |i: usize| usize::from(i >= 4);
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let d = Discrepancies::from_fn(9, |i, j| {
            if g(i) == g(j) {
                rng.gen_range(1.0..2.0)
            } else {
                rng.gen_range(20.0..25.0)
            }
        });
        let den = agglomerate(&d);
        let auto = den.auto_dmax(1.6);
        assert!(auto.gap_found);
        assert!(auto.dmax > 2.0 && auto.dmax < 20.0, "{auto:?}");
        let labels = den.cut(auto.dmax);
        let truth: Vec<usize> = (0..9).map(g).collect();
        assert_eq!(adjusted_rand_index(&labels, &truth), 1.0);
        assert_eq!(den.cut(-1.0), (0..9).collect::<Vec<_>>());
        assert_eq!(den.cut(f32::INFINITY), vec![0; 9]);
    }

    #[test]
    fn alike_motions_stay_one_group() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let d = Discrepancies::from_fn(12, |_, _| rng.gen_range(1.0..1.5));
        let auto = agglomerate(&d).auto_dmax(1.6);
        assert!(!auto.gap_found, "{auto:?}");
        assert_eq!(agglomerate(&d).cut(auto.dmax), vec![0; 12]);
    }

    #[test]
    fn medoid_is_least_mean_discrepancy() {
        // Points on a line: 0, 1, 2, 10 → the medoid of all four is 1 or 2 (sums 12, 11... ).
        let x = [0.0f32, 1.0, 2.0, 10.0];
        let d = Discrepancies::from_fn(4, |i, j| (x[i] - x[j]).abs());
        // sums: 13, 11, 11, 27 → first of the tie.
        assert_eq!(medoid(&d, &[0, 1, 2, 3]), 1);
        assert_eq!(medoid(&d, &[2, 3]), 2);
    }

    #[test]
    fn ari_known_values() {
        assert_eq!(adjusted_rand_index(&[0, 0, 1, 1], &[1, 1, 0, 0]), 1.0);
        // Classic example: ARI of these two partitions is 0.24242...
        let a = [0, 0, 0, 1, 1, 1];
        let b = [0, 0, 1, 1, 2, 2];
        let ari = adjusted_rand_index(&a, &b);
        assert!((ari - 0.242424).abs() < 1e-4, "{ari}");
    }

    #[test]
    fn triangle_indexing() {
        let d = Discrepancies::from_fn(6, |i, j| (10 * i + j) as f32);
        for i in 0..6 {
            for j in 0..6 {
                let want = if i == j {
                    0.0
                } else {
                    (10 * i.min(j) + i.max(j)) as f32
                };
                assert_eq!(d.get(i, j), want);
            }
        }
        let pairs: Vec<_> = Discrepancies::pairs(4).collect();
        assert_eq!(pairs, vec![(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]);
    }
}
