//! The tests of `engine/src/measure.rs` (in `tests/it` so that they link the engine instead of
//! compiling it once more with its unit tests).

use motionwarp_engine::measure::*;

#[test]
fn hand_computed_elements() {
    // A: value 1, derivative 0.5; B: value 4, derivative -3.5 → Δv = 3, Δd = 4.
    assert_eq!(Dtw::elem(1.0, 0.5, 4.0, -3.5), 3.0);
    assert_eq!(Ddtw::elem(1.0, 0.5, 4.0, -3.5), 16.0);
    assert_eq!(Vddtw::elem(1.0, 0.5, 4.0, -3.5), 12.0);
    assert_eq!(VddtwSum::elem(1.0, 0.5, 4.0, -3.5), 5.0);
}

#[test]
fn names_round_trip_through_serde() {
    for k in MeasureKind::ALL {
        let s = serde_json::to_string(&k).unwrap();
        assert_eq!(s, format!("\"{}\"", k.name()));
        assert_eq!(serde_json::from_str::<MeasureKind>(&s).unwrap(), k);
    }
}
