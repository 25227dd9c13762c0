//! What generation needs from the training clips beyond the Gaussians, added to a trained
//! model by [`describe`]: each member's length (the tempo range), how smooth the members'
//! deviations from the mean are (the time scale of the drawn deviations), and each
//! feature curve's range over the training clips (the joint ranges a take stays in).

use crate::features::FeatureMap;
use crate::model::Model;
use crate::motion::Motion;
use crate::warp::{Sequence, Warp};
use std::collections::HashMap;

/// Fills [`crate::model::GenericModel::member_frames`],
/// [`crate::model::GenericModel::deviation_time`] and [`Model::feature_ranges`] from
/// `clips`, the clips `model` was trained on (matched to members by source; a member
/// whose clip is missing is left out). Channels are picked by name.
pub fn describe(model: &mut Model, clips: &[Motion]) -> Result<(), String> {
    let map = FeatureMap::new(&model.features, &model.channels).map_err(|e| e.to_string())?;
    let c = model.curves();
    let mut features: HashMap<&str, Vec<f32>> = HashMap::with_capacity(clips.len());
    for m in clips {
        let idx: Vec<usize> = model
            .channels
            .iter()
            .map(|ch| {
                m.index_of(ch)
                    .ok_or_else(|| format!("{}: no channel `{ch}`", m.source))
            })
            .collect::<Result<_, _>>()?;
        let raw: Vec<f32> = (0..m.frames())
            .flat_map(|t| idx.iter().map(move |&k| m.frame(t)[k]))
            .collect();
        let mut out = Vec::new();
        map.apply_frames(&raw, m.frames(), &mut out);
        features.insert(m.source.as_str(), out);
    }
    let ranges = super::check::Ranges::of(c, features.values().map(Vec::as_slice));
    model.feature_ranges = ranges.bounds;
    let mut w = super::check::warper(model);
    let mut warp = Warp::default();
    for g in &mut model.clusters {
        let members: Vec<&Vec<f32>> = g
            .member_sources
            .iter()
            .filter_map(|s| features.get(s.as_str()))
            .collect();
        g.member_frames = if members.len() == g.members {
            members.iter().map(|v| v.len() / c).collect()
        } else {
            Vec::new()
        };
        // Lag-1 autocorrelation of the members' standardised deviations from the mean,
        // pooled over members and curves: a Gaussian kernel of width w frames gives
        // exp(−1/4w²), so w = √(−1 / 4 ln ρ).
        let proto = Sequence::from_values(&g.prototype, c);
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for v in &members {
            w.warp_into(&proto, &Sequence::from_values(v, c), &mut warp);
            let z: Vec<f64> = warp
                .warped
                .iter()
                .zip(&g.mean)
                .zip(&g.variance)
                .map(|((&x, &m), &s)| (x as f64 - m as f64) / (s as f64).sqrt())
                .collect();
            for k in 0..c {
                for t in 0..g.frames {
                    let a = z[t * c + k];
                    den += a * a;
                    if t > 0 {
                        num += a * z[(t - 1) * c + k];
                    }
                }
            }
        }
        g.deviation_time = if members.len() >= 2 && den > 0.0 {
            let rho = (num / den).clamp(1e-6, 0.999_999);
            let frames = (-1.0 / (4.0 * rho.ln())).sqrt();
            Some((frames * model.frame_time as f64) as f32)
        } else {
            None
        };
    }
    Ok(())
}
