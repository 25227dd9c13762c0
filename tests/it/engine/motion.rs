//! The tests of `engine/src/motion.rs` (in `tests/it` so that they link the engine instead of
//! compiling it once more with its unit tests).

use motionwarp_engine::motion::*;

#[test]
fn derivative_first_takes_second() {
    let mut d = Vec::new();
    // two curves, three frames: c0 = 1,3,6 ; c1 = 0,0,-1
    derivatives_into(&[1.0, 0.0, 3.0, 0.0, 6.0, -1.0], 2, &mut d);
    assert_eq!(d, vec![2.0, 0.0, 2.0, 0.0, 3.0, -1.0]);
}

#[test]
fn from_curves_is_time_major() {
    let m = Motion::from_curves(
        vec!["a.X".into(), "b.Y".into()],
        0.1,
        "t".into(),
        &[vec![1.0, 2.0], vec![3.0, 4.0]],
    );
    assert_eq!(m.values, vec![1.0, 3.0, 2.0, 4.0]);
    assert_eq!(m.frames(), 2);
    assert_eq!(m.curve(1), vec![3.0, 4.0]);
    assert_eq!(Motion::joint_of("Hand_L.Zrotation"), "Hand_L");
}
