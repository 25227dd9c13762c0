//! The tests of `engine/src/warp/transpose.rs` (in `tests/it` so that they link the engine instead of
//! compiling it once more with its unit tests).

use motionwarp_engine::warp::transpose::*;

/// Tiles, right-hand curves and trailing frames all land where a plain index says.
#[test]
fn matches_the_definition() {
    for c in [1usize, 3, 8, 9, 16, 54] {
        for frames in [0usize, 1, 7, 8, 9, 23, 120] {
            let src: Vec<f32> = (0..frames * c).map(|x| x as f32 + 0.5).collect();
            let stride = frames + 8;
            let mut dst = vec![7.0; 3];
            transpose(&src, c, stride, &mut dst);
            assert_eq!(dst.len(), c * stride);
            for k in 0..c {
                for t in 0..stride {
                    let want = if t < frames { src[t * c + k] } else { 0.0 };
                    assert_eq!(
                        dst[k * stride + t],
                        want,
                        "c {c} frames {frames} k {k} t {t}"
                    );
                }
            }
        }
    }
}
