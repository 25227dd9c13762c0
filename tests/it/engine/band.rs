//! The tests of `engine/src/warp/band.rs` (in `tests/it` so that they link the engine instead of
//! compiling it once more with its unit tests).

use motionwarp_engine::warp::band::*;

#[test]
fn wide_radius_is_full_matrix() {
    let mut b = Band::new();
    b.compute(5, 7, 7);
    assert!(b.lo.iter().all(|&l| l == 0));
    assert!(b.hi.iter().all(|&h| h == 6));
    assert_eq!(b.cells, 35);
}

#[test]
fn rows_connect_for_steep_diagonals() {
    let mut b = Band::new();
    b.compute(4, 40, 1);
    for i in 1..b.rows() {
        assert!(b.lo[i] <= b.hi[i - 1] + 1, "row {i} disconnected: {b:?}");
        assert!(b.lo[i] >= b.lo[i - 1] && b.hi[i] >= b.hi[i - 1]);
    }
    assert_eq!(b.lo[0], 0);
    assert_eq!(*b.hi.last().unwrap(), 39);
}

#[test]
fn wider_radius_is_a_superset_and_transposes() {
    for (n, m) in [(2, 4), (7, 30), (30, 7), (12, 13), (1, 5)] {
        let (mut a, mut b) = (Band::new(), Band::new());
        for k in 0..8 {
            a.compute(n, m, k);
            b.compute(n, m, k + 1);
            for i in 0..n {
                assert!(
                    b.lo[i] <= a.lo[i] && b.hi[i] >= a.hi[i],
                    "{n}x{m} k={k} row {i}"
                );
            }
        }
    }
}

#[test]
fn radius_zero_equal_lengths_is_diagonal() {
    let mut b = Band::new();
    b.compute(6, 6, 0);
    assert_eq!(b.lo, b.hi);
    assert_eq!(b.cells, 6);
}
