//! The tests of `engine/src/warp/pairwise.rs` (in `tests/it` so that they link the engine instead of
//! compiling it once more with its unit tests).

use motionwarp_engine::measure::MeasureKind;
use motionwarp_engine::warp::pairwise::*;
use motionwarp_engine::warp::Mode;
use motionwarp_engine::warp::*;

#[test]
fn matches_one_warper_and_is_symmetric() {
    let names: Vec<String> = (0..3).map(|k| format!("J{}.C{k}", k / 2)).collect();
    let seqs: Vec<Sequence> = (0..7)
        .map(|s| {
            let len = 10 + 3 * s;
            let v: Vec<f32> = (0..len * 3)
                .map(|x| ((x * (s + 2)) as f32 * 0.13).sin())
                .collect();
            Sequence::from_values(&v, 3)
        })
        .collect();
    for mode in Mode::ALL {
        let cfg = WarpConfig {
            measure: MeasureKind::VddtwSum,
            band: 4,
            mode,
        };
        let layout = Layout::new(&names, mode, None);
        let d = pairwise(&seqs, cfg, &layout, 2);
        let half = pairwise_mirrored(&seqs, cfg, &layout, 2);
        let mut w = Warper::new(cfg, layout.clone());
        let rows = std::sync::atomic::AtomicUsize::new(0);
        let d1 = pairwise_with_progress(&seqs, cfg, &layout, 1, false, &|| {
            rows.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        });
        assert_eq!(d, d1, "thread count must not change the matrix");
        assert_eq!(rows.into_inner(), 7);
        for i in 0..7 {
            assert_eq!(d[i * 7 + i], 0.0);
            for j in 0..7 {
                if i != j {
                    assert_eq!(d[i * 7 + j], w.cost(&seqs[i], &seqs[j]), "{mode} {i},{j}");
                }
                assert_eq!(half[i * 7 + j], d[i.min(j) * 7 + i.max(j)]);
            }
        }
    }
}
