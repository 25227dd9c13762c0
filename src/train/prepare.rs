//! Step 1: the clips' raw channels, checked (rate, frames, finite values, channels
//! present) and mapped to feature sequences ready for warping.

use super::TrainError;
use crate::features::FeatureMap;
use crate::motion::Motion;
use crate::warp::Sequence;
use rayon::prelude::*;

/// The clips' raw channels in model order, mapped to features and prepared for warping.
pub(super) fn prepare(
    clips: &[Motion],
    channels: &[String],
    map: &FeatureMap,
    first: &str,
) -> Result<Vec<Sequence>, TrainError> {
    let expected = clips[0].frame_time;
    clips
        .par_iter()
        .map(|clip| {
            if (clip.frame_time - expected).abs() > 1e-4 * expected.abs().max(1e-6) {
                return Err(TrainError::FrameTime {
                    clip: clip.source.clone(),
                    found: clip.frame_time,
                    expected,
                });
            }
            if clip.frames() == 0 {
                return Err(TrainError::Empty(clip.source.clone()));
            }
            let idx: Vec<usize> = channels
                .iter()
                .map(|ch| {
                    clip.index_of(ch).ok_or_else(|| TrainError::MissingChannel {
                        clip: clip.source.clone(),
                        channel: ch.clone(),
                        first: first.to_string(),
                    })
                })
                .collect::<Result<_, _>>()?;
            let mut raw = Vec::with_capacity(clip.frames() * idx.len());
            for t in 0..clip.frames() {
                let f = clip.frame(t);
                for &k in &idx {
                    if !f[k].is_finite() {
                        return Err(TrainError::NotFinite {
                            clip: clip.source.clone(),
                            frame: t,
                            channel: clip.names[k].clone(),
                            value: f[k],
                        });
                    }
                    raw.push(f[k]);
                }
            }
            let mut feat = Vec::new();
            map.apply_frames(&raw, clip.frames(), &mut feat);
            Ok(Sequence::from_values(&feat, map.names().len()))
        })
        .collect()
}
