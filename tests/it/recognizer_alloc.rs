//! The recogniser allocates nothing after construction: counted with a global allocator.
//! Only this test's thread is counted (`common::counting_alloc`), so the tests running
//! beside it in the `it` binary cannot enter the count.

use motionwarp::recognizer::{Event, Recognizer, RecognizerConfig, WindowClassifier};

use crate::common::counting_alloc::{allocs, arm};

/// Nearest-template classifier over per-window means of each channel, with scratch grown
/// lazily — as a real classifier's would be — so the recogniser's warm-up is what keeps the
/// real-time path allocation-free.
struct Templates {
    means: Vec<Vec<f32>>,
    scratch: Vec<f32>,
}

impl WindowClassifier for Templates {
    fn channels(&self) -> usize {
        self.means[0].len()
    }
    fn clusters(&self) -> usize {
        self.means.len()
    }
    fn label(&self, c: usize) -> &str {
        ["a", "b", "c"][c]
    }
    fn prototype_frames(&self, c: usize) -> usize {
        20 + 10 * c
    }
    fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)> {
        let ch = self.channels();
        self.scratch.clear();
        self.scratch.extend_from_slice(raw); // grows only up to the longest window
        let mut best = None;
        for (c, m) in self.means.iter().enumerate() {
            let d: f32 = (0..ch)
                .map(|k| {
                    let mean =
                        (0..frames).map(|t| self.scratch[t * ch + k]).sum::<f32>() / frames as f32;
                    (mean - m[k]).abs()
                })
                .sum();
            if d < 0.3 && best.is_none_or(|(_, s)| -d > s) {
                best = Some((c, -d));
            }
        }
        best
    }
}

#[test]
fn push_allocates_nothing_after_construction() {
    let clf = Templates {
        means: vec![vec![1.0, 0.0], vec![0.0, 1.0], vec![1.0, 1.0]],
        scratch: Vec::new(),
    };
    let mut rec = Recognizer::with_classifier(clf, 1.0 / 60.0, &RecognizerConfig::default());
    let mut events: Vec<Event> = Vec::with_capacity(64);
    let plan: [([f32; 2], usize); 6] = [
        ([0.0, 0.0], 60),
        ([1.0, 0.0], 20),
        ([0.0, 0.0], 60),
        ([0.0, 1.0], 30),
        ([0.0, 0.0], 60),
        ([1.0, 1.0], 40),
    ];
    let before = allocs();
    arm(true);
    let mut index = 0i64;
    for _ in 0..3 {
        for (frame, n) in plan {
            for _ in 0..n {
                // every 7th frame lost: the gap bridging must not allocate either
                if index % 7 != 5 {
                    if let Some(e) = rec.push_indexed(&frame, index) {
                        events.push(e);
                    }
                }
                index += 1;
            }
        }
    }
    while let Some(e) = rec.flush() {
        events.push(e);
    }
    arm(false);
    assert_eq!(allocs() - before, 0, "allocations on the push path");
    // The counter must be able to fail: the loop did real work.
    assert!(events.len() >= 6, "{events:?}");
    arm(true);
    let v: Vec<u8> = Vec::with_capacity(1);
    arm(false);
    drop(v);
    assert_eq!(allocs() - before, 1, "the counting allocator counts");
}
