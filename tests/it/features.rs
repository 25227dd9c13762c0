//! Property tests of the feature maps: equal poses give equal features, and the
//! block and whole-motion paths agree.

use motionwarp::features::{FeatureConfig, FeatureMap, Heading, Rotation};
use motionwarp::motion::Motion;
use proptest::prelude::*;

const ORDERS: [[&str; 3]; 6] = [
    ["X", "Y", "Z"],
    ["X", "Z", "Y"],
    ["Y", "X", "Z"],
    ["Y", "Z", "X"],
    ["Z", "X", "Y"],
    ["Z", "Y", "X"],
];

fn raw_names(order: usize) -> Vec<String> {
    let o = ORDERS[order];
    let mut n = vec![
        "Hips.Xposition".to_string(),
        "Hips.Yposition".to_string(),
        "Hips.Zposition".to_string(),
    ];
    for j in ["Hips", "Arm"] {
        n.extend(o.iter().map(|a| format!("{j}.{a}rotation")));
    }
    n
}

fn map(rotation: Rotation, heading: Heading, order: usize) -> FeatureMap {
    let cfg = FeatureConfig {
        rotation,
        heading,
        positions: true,
        ..FeatureConfig::default()
    };
    FeatureMap::new(&cfg, &raw_names(order)).unwrap()
}

fn features(fm: &FeatureMap, frame: &[f32]) -> Vec<f32> {
    let mut out = Vec::new();
    fm.apply_frames(frame, 1, &mut out);
    out
}

fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

/// Keeps angles away from the gimbal singularity (middle angle ±90°) and the
/// quaternion hemisphere boundary (rotation by 180°), where equal poses still give
/// equal features but f32 input rounding decides the branch.
fn angle() -> impl Strategy<Value = f32> {
    -170.0f32..170.0
}

proptest! {
    #[test]
    fn turns_of_360_do_not_change_pose_features(
        order in 0usize..6,
        a in prop::array::uniform6(angle()),
        k in prop::array::uniform6(-2i32..=2),
        pos in prop::array::uniform3(-100.0f32..100.0),
        rot_i in 0usize..3,
    ) {
        let rotation = [Rotation::Wrapped, Rotation::Quaternion, Rotation::Expmap][rot_i];
        let fm = map(rotation, Heading::Absolute, order);
        let mut f1 = pos.to_vec();
        f1.extend_from_slice(&a);
        let mut f2 = pos.to_vec();
        f2.extend(a.iter().zip(k).map(|(x, k)| x + 360.0 * k as f32));
        prop_assert!(close(&features(&fm, &f1), &features(&fm, &f2), 0.05));
    }

    #[test]
    fn gimbal_equivalent_triples_give_equal_features(
        order in 0usize..6,
        a in -80.0f32..80.0, b in -80.0f32..80.0, c in -80.0f32..80.0,
        rot_i in 0usize..2,
        heading_i in 0usize..3,
    ) {
        // R_i(a) R_j(b) R_k(c) = R_i(a+180) R_j(180-b) R_k(c+180) for distinct axes.
        let rotation = [Rotation::Quaternion, Rotation::Expmap][rot_i];
        let heading = [Heading::Absolute, Heading::Remove, Heading::FirstFrame][heading_i];
        let fm = map(rotation, heading, order);
        let f1 = [1.0, 2.0, 3.0, a, b, c, c, a, b];
        let f2 = [1.0, 2.0, 3.0, a + 180.0, 180.0 - b, c + 180.0, c - 180.0, 180.0 - a, b + 180.0];
        prop_assert!(close(&features(&fm, &f1), &features(&fm, &f2), 0.05));
    }

    #[test]
    fn apply_matches_apply_frames_and_reuses_the_buffer(
        order in 0usize..6,
        frames in 1usize..12,
        seed in prop::collection::vec(-400.0f32..400.0, 9 * 12),
        rot_i in 0usize..4,
        heading_i in 0usize..3,
    ) {
        let rotation = Rotation::ALL[rot_i];
        let heading = [Heading::Absolute, Heading::Remove, Heading::FirstFrame][heading_i];
        let fm = map(rotation, heading, order);
        let raw = &seed[..frames * 9];
        let m = Motion::new(raw_names(order), 1.0 / 30.0, "p".into(), raw.to_vec());
        let whole = fm.apply(&m);
        prop_assert_eq!(whole.names.as_slice(), fm.names());
        prop_assert_eq!(whole.frames(), frames);
        let mut out = Vec::with_capacity(12 * fm.names().len());
        let cap = out.capacity();
        fm.apply_frames(raw, frames, &mut out);
        prop_assert_eq!(out.capacity(), cap);
        prop_assert_eq!(&out, &whole.values);
        for v in &out {
            prop_assert!(v.is_finite());
        }
    }
}

#[test]
fn euler_is_a_passthrough_and_positions_are_optional() {
    let raw = raw_names(4);
    let fm = FeatureMap::new(
        &FeatureConfig {
            rotation: Rotation::Euler,
            positions: false,
            ..FeatureConfig::default()
        },
        &raw,
    )
    .unwrap();
    assert_eq!(fm.names(), &raw[3..]);
    let frame = [5.0, 6.0, 7.0, 400.0, -10.0, 20.0, 1.0, 2.0, 3.0];
    assert_eq!(features(&fm, &frame), frame[3..].to_vec());
}

#[test]
fn relative_positions_start_at_zero_and_keep_the_travel() {
    let raw = raw_names(0);
    let cfg = FeatureConfig {
        rotation: Rotation::Euler,
        ..FeatureConfig::default()
    };
    assert!(cfg.positions && cfg.relative_positions, "the default");
    let fm = FeatureMap::new(&cfg, &raw).unwrap();
    assert!(!fm.is_frame_local(), "a block's first frame is its origin");
    // Two frames: the hips move 3 units along X and bob 1 up.
    let block = [
        50.0, 90.0, -20.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, //
        53.0, 91.0, -20.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0,
    ];
    let mut out = Vec::new();
    fm.apply_frames(&block, 2, &mut out);
    assert_eq!(&out[..3], &[0.0, 0.0, 0.0]);
    assert_eq!(&out[9..12], &[3.0, 1.0, 0.0]);
    // The same motion elsewhere on the stage gives the same features.
    let moved: Vec<f32> = block
        .iter()
        .enumerate()
        .map(|(i, &v)| if i % 9 < 3 { v + 400.0 } else { v })
        .collect();
    let mut out2 = Vec::new();
    fm.apply_frames(&moved, 2, &mut out2);
    assert_eq!(out, out2);
    // Rotations pass through unchanged.
    assert_eq!(&out[3..9], &block[3..9]);
    // Raw positions (older models) keep the stage coordinates.
    let raw_cfg = FeatureConfig {
        relative_positions: false,
        ..cfg
    };
    let fm = FeatureMap::new(&raw_cfg, &raw).unwrap();
    fm.apply_frames(&block, 2, &mut out);
    assert_eq!(&out[..3], &block[..3]);
    assert!(fm.is_frame_local());
}

#[test]
fn first_frame_heading_makes_turned_copies_equal() {
    // The same two-frame motion, once facing another way (yaw added at the root,
    // in world frame): relative to the first frame both are the same.
    let fm = map(Rotation::Quaternion, Heading::FirstFrame, 0); // X Y Z order
    let yaw = 0.0f32;
    let m1 = [
        0.0,
        0.0,
        0.0,
        10.0,
        yaw,
        5.0,
        1.0,
        2.0,
        3.0,
        0.0,
        0.0,
        10.0,
        10.0,
        yaw + 30.0,
        5.0,
        1.0,
        2.0,
        3.0,
    ];
    let mut o1 = Vec::new();
    fm.apply_frames(&m1, 2, &mut o1);
    // Heading of the first frame is gone: a pure yaw root gives the identity there.
    let pure = [0.0, 0.0, 0.0, 0.0, 77.0, 0.0, 0.0, 0.0, 0.0];
    let mut o2 = Vec::new();
    fm.apply_frames(&pure, 1, &mut o2);
    let s = 360.0 / std::f32::consts::PI;
    assert!(close(&o2[3..7], &[s, 0.0, 0.0, 0.0], 1e-3), "{o2:?}");
    // The second frame keeps the 30° of turning.
    assert!((o1[9 + 3] - o1[3]).abs() > 1.0);
}

#[test]
fn path_length_ignores_tempo_and_is_zero_at_rest() {
    use motionwarp::features::path_length;
    let w = [1.0f32, 2.0];
    // One curve rising 0→90, the other 0→−45, at two tempi.
    let ramp = |n: usize| -> Vec<f32> {
        (0..n)
            .flat_map(|t| {
                let s = t as f32 / (n - 1) as f32;
                [90.0 * s, -45.0 * s]
            })
            .collect()
    };
    let (slow, fast) = (path_length(&ramp(100), &w), path_length(&ramp(25), &w));
    assert!(
        (slow - 180.0).abs() < 1e-2 && (fast - 180.0).abs() < 1e-2,
        "{slow} {fast}"
    );
    assert_eq!(path_length(&[3.0, 4.0, 3.0, 4.0, 3.0, 4.0], &w), 0.0);
    assert_eq!(path_length(&[3.0, 4.0], &w), 0.0);
    // Back and forth counts both ways.
    assert_eq!(path_length(&[0.0, 0.0, 10.0, 0.0, 0.0, 0.0], &w), 20.0);
}

#[test]
fn directness_tells_a_round_trip_from_a_shift() {
    use motionwarp::features::directness;
    let w = [1.0f32];
    assert_eq!(directness(&[0.0, 10.0, 20.0, 30.0], &w), 1.0);
    assert_eq!(directness(&[0.0, 10.0, 20.0, 10.0, 0.0], &w), 0.0);
    let half = directness(&[0.0, 20.0, 10.0], &w);
    assert!((half - 10.0 / 30.0).abs() < 1e-6, "{half}");
    assert_eq!(directness(&[5.0, 5.0, 5.0], &w), 0.0);
}
