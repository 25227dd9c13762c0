//! The tests of `engine/src/warp/resample.rs` (in `tests/it` so that they link the engine instead of
//! compiling it once more with its unit tests).

use motionwarp_engine::warp::resample::*;

#[test]
fn bspline_of_a_line_is_the_line() {
    let b: Vec<f32> = (0..10).map(|x| 2.0 * x as f32 + 1.0).collect();
    for u in [2.0f32, 3.25, 5.5, 7.9] {
        assert!((bspline(&b, 1, 10, 0, u) - (2.0 * u + 1.0)).abs() < 1e-4);
    }
}

#[test]
fn the_three_cases() {
    // A has 5 samples, B has 6: path (0,0) (0,1) (1,2) (2,2) (3,3) (4,4) (4,5)
    // A0 ← mean(B0,B1) (deletion); A1,A2 ← B2 spread (insertion); A3 ← B3 (copy);
    // A4 ← mean(B4,B5).
    let b = [0.0f32, 2.0, 4.0, 6.0, 8.0, 10.0];
    let path = [(0, 0), (0, 1), (1, 2), (2, 2), (3, 3), (4, 4), (4, 5)];
    let mut out = [f32::NAN; 5];
    resample_group(&path, &b, 1, 5, 6, (0, 1), &mut Runs::default(), &mut out);
    assert_eq!(out[0], 1.0);
    assert_eq!(out[3], 6.0);
    assert_eq!(out[4], 9.0);
    // B is a line (step 2), so the spline gives 4 ∓ 2·¼.
    assert!((out[1] - 3.5).abs() < 1e-5, "{out:?}");
    assert!((out[2] - 4.5).abs() < 1e-5, "{out:?}");
}
