//! Position units: what 1.0 of a position channel means, and the scale that turns a sender's
//! positions into a model's.
//!
//! BVH has no unit header, so a model records the unit its training clips were in
//! ([`crate::model::Model::position_unit`], given to `train --position-unit`, centimetres by
//! default); a capture bridge sending another unit (most send metres) is scaled on the way in
//! (`serve --position-scale` or `--position-unit`, `/mocap/scale`). Only position channels
//! (`Joint.Xposition`, `Yposition`, `Zposition`) are scaled: angles and quaternions have no
//! unit.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A length unit of position channels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum PositionUnit {
    /// Millimetres.
    Mm,
    /// Centimetres (what BVH exporters usually write, and the Bandai and CMU clips).
    #[default]
    Cm,
    /// Metres (most live capture bridges and game engines).
    M,
    /// Inches.
    In,
}

impl PositionUnit {
    /// Metres in one unit.
    pub fn metres(self) -> f64 {
        match self {
            PositionUnit::Mm => 0.001,
            PositionUnit::Cm => 0.01,
            PositionUnit::M => 1.0,
            PositionUnit::In => 0.0254,
        }
    }

    /// The factor that turns a value in `self` into one in `to` (metres → centimetres: 100).
    pub fn scale_to(self, to: PositionUnit) -> f32 {
        (self.metres() / to.metres()) as f32
    }

    /// The short name (`cm`), as flags and model files spell it.
    pub fn name(self) -> &'static str {
        match self {
            PositionUnit::Mm => "mm",
            PositionUnit::Cm => "cm",
            PositionUnit::M => "m",
            PositionUnit::In => "in",
        }
    }
}

impl fmt::Display for PositionUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Largest position scale accepted (and the inverse is the smallest): kilometres into
/// millimetres is 1e6, so anything beyond is a typo or a hostile message, not a unit.
pub const MAX_POSITION_SCALE: f32 = 1e6;

/// Why a position scale is refused.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("position scale {0} is not a finite number between 1e-6 and 1e6")]
pub struct BadScale(pub f32);

/// `scale` if it is one a unit change can give (finite, positive, within
/// [`MAX_POSITION_SCALE`] either way).
pub fn check_scale(scale: f32) -> Result<f32, BadScale> {
    if scale.is_finite() && (1.0 / MAX_POSITION_SCALE..=MAX_POSITION_SCALE).contains(&scale) {
        Ok(scale)
    } else {
        Err(BadScale(scale))
    }
}

/// True for a position channel name (`Joint.Xposition`, any case).
pub fn is_position(name: &str) -> bool {
    name.rsplit_once('.').is_some_and(|(_, ch)| {
        matches!(
            ch.to_ascii_lowercase().as_str(),
            "xposition" | "yposition" | "zposition"
        )
    })
}

/// Indices of the position channels among `names`.
pub fn position_channels(names: &[String]) -> Vec<usize> {
    names
        .iter()
        .enumerate()
        .filter(|(_, n)| is_position(n))
        .map(|(i, _)| i)
        .collect()
}

/// Multiplies the position channels `at` of every frame in `values` (time-major, `curves`
/// values a frame) by `scale`. Allocation-free; nothing happens at scale 1.
pub fn scale_positions(values: &mut [f32], curves: usize, at: &[usize], scale: f32) {
    if scale == 1.0 || at.is_empty() || curves == 0 {
        return;
    }
    for frame in values.chunks_exact_mut(curves) {
        for &i in at {
            frame[i] *= scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_between_units() {
        assert_eq!(PositionUnit::M.scale_to(PositionUnit::Cm), 100.0);
        assert_eq!(PositionUnit::Mm.scale_to(PositionUnit::Cm), 0.1);
        assert!((PositionUnit::In.scale_to(PositionUnit::Cm) - 2.54).abs() < 1e-6);
        assert_eq!(PositionUnit::Cm.scale_to(PositionUnit::Cm), 1.0);
        assert_eq!(
            serde_json::to_string(&PositionUnit::M).unwrap(),
            "\"m\"".to_string()
        );
    }

    #[test]
    fn only_position_channels_are_scaled() {
        let names: Vec<String> = [
            "Hips.Xposition",
            "Hips.Zrotation",
            "Hips.Qw",
            "Hips.ZPOSITION",
        ]
        .map(String::from)
        .to_vec();
        let at = position_channels(&names);
        assert_eq!(at, vec![0, 3]);
        let mut v = vec![1.0, 2.0, 0.5, 3.0, -1.0, 4.0, 0.5, 5.0];
        scale_positions(&mut v, 4, &at, 100.0);
        assert_eq!(v, vec![100.0, 2.0, 0.5, 300.0, -100.0, 4.0, 0.5, 500.0]);
    }

    #[test]
    fn absurd_scales_are_refused() {
        for s in [0.0, -1.0, f32::NAN, f32::INFINITY, 1e7, 1e-7] {
            assert!(check_scale(s).is_err(), "{s}");
        }
        assert_eq!(check_scale(100.0), Ok(100.0));
    }
}
