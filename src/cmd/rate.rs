//! Input as capture sends it: clips at another frame rate than the model's (the
//! `--no-resample` flag `classify`, `eval` and `train` share, and the resampling with its note
//! on stderr), and positions in another unit (`--position-scale`, `--position-unit`).

use motionwarp::model::Model;
use motionwarp::motion::Motion;
use motionwarp::retime;
use motionwarp::units::{self, PositionUnit};

/// Resampling of clips whose frame time is not the model's (or the first training clip's).
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct ResampleArgs {
    /// Refuse clips at another frame rate than the model's (or the first training clip's)
    /// instead of resampling them (slerp of the joint rotations, linear positions).
    #[arg(long)]
    pub no_resample: bool,
}

impl ResampleArgs {
    /// Brings every motion to `frame_time` seconds per frame unless `--no-resample` (then
    /// the command's own check refuses them), saying on stderr how many were resampled.
    pub fn apply(&self, motions: &mut [Motion], frame_time: f32, target: &str) {
        if self.no_resample {
            return;
        }
        let mut rates: Vec<(f32, usize)> = Vec::new();
        for m in motions.iter_mut() {
            if !retime::rates_differ(m.frame_time, frame_time) {
                continue;
            }
            match rates
                .iter_mut()
                .find(|(t, _)| !retime::rates_differ(*t, m.frame_time))
            {
                Some((_, n)) => *n += 1,
                None => rates.push((m.frame_time, 1)),
            }
            *m = retime::resample(m, frame_time);
        }
        for (t, n) in rates {
            eprintln!(
                "motionwarp: note: {n} clip{} at {} resampled to {} ({target}; --no-resample refuses them)",
                if n == 1 { "" } else { "s" },
                fps(t),
                fps(frame_time),
            );
        }
    }

    /// [`ResampleArgs::apply`] for one motion, the note naming it.
    pub fn apply_one(&self, m: Motion, frame_time: f32, target: &str) -> Motion {
        if self.no_resample || !retime::rates_differ(m.frame_time, frame_time) {
            return m;
        }
        eprintln!(
            "motionwarp: note: {}: {} resampled to {} ({target}; --no-resample refuses it)",
            m.source,
            fps(m.frame_time),
            fps(frame_time),
        );
        retime::resample(&m, frame_time)
    }
}

/// `m` in the channels `wanted` when it sends some of their joints in the other rotation form
/// (quaternion channels for a model of Euler channels, or the reverse; see
/// [`motionwarp::stream::Mapping`]); as it is otherwise, so a channel really missing is
/// reported by whoever needs it.
pub fn to_channels(m: Motion, wanted: &[String]) -> Motion {
    if wanted.iter().all(|w| m.index_of(w).is_some()) {
        return m;
    }
    let map = motionwarp::stream::Mapping::new(&m.names, wanted);
    if map.convert.is_empty() || !map.missing(wanted).is_empty() {
        return m;
    }
    let mut frame = vec![0.0f32; wanted.len()];
    let mut values = Vec::with_capacity(m.frames() * wanted.len());
    for t in 0..m.frames() {
        map.apply(m.frame(t), &mut frame);
        values.extend_from_slice(&frame);
    }
    Motion::new(wanted.to_vec(), m.frame_time, m.source, values)
}

/// A frame time as a rate for messages (`30 fps`, `29.97 fps`).
pub fn fps(frame_time: f32) -> String {
    let f = 1.0 / frame_time as f64;
    if (f - f.round()).abs() < 0.01 {
        format!("{:.0} fps", f)
    } else {
        format!("{:.2} fps", f)
    }
}

/// Input positions in another unit than the model's: the flags `serve`, `classify` and `eval`
/// share.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct UnitArgs {
    /// Multiply every incoming position channel (`*position`) by X before anything else
    /// (metres into a centimetre model: 100). Default 1.
    #[arg(long, value_name = "X", conflicts_with = "position_unit")]
    pub position_scale: Option<f32>,
    /// The unit incoming positions are in, `mm`, `cm`, `m` or `in`; they are scaled to the
    /// model's (`train --position-unit`, recorded in the model file). Default: the model's.
    #[arg(long, value_name = "UNIT", value_parser = unit)]
    pub position_unit: Option<PositionUnit>,
}

/// A unit name as `--position-unit` takes it (any case).
fn unit(s: &str) -> Result<PositionUnit, String> {
    <PositionUnit as clap::ValueEnum>::from_str(s, true)
        .map_err(|_| format!("`{s}` is not a unit: use mm, cm, m or in"))
}

impl UnitArgs {
    /// The factor positions are multiplied by for `model` (1 without either flag).
    pub fn scale(&self, model: &Model) -> anyhow::Result<f32> {
        let s = match (self.position_scale, self.position_unit) {
            (Some(s), _) => s,
            (None, Some(u)) => {
                let Some(to) = model.position_unit else {
                    anyhow::bail!(
                        "--position-unit {u}: the model file does not say its position unit (it predates schema 4, or was trained without one); retrain it with `train --position-unit`, or give --position-scale"
                    );
                };
                u.scale_to(to)
            }
            (None, None) => 1.0,
        };
        units::check_scale(s).map_err(|e| anyhow::anyhow!("--position-scale: {e}"))
    }

    /// [`UnitArgs::scale`] when `--position-unit` is not given (no model needed).
    pub fn scale_without_model(&self) -> anyhow::Result<f32> {
        debug_assert!(self.position_unit.is_none());
        let s = self.position_scale.unwrap_or(1.0);
        units::check_scale(s).map_err(|e| anyhow::anyhow!("--position-scale: {e}"))
    }

    /// `m` with its position channels multiplied by `scale`.
    pub fn apply(mut m: Motion, scale: f32) -> Motion {
        let at = units::position_channels(&m.names);
        let curves = m.curves();
        units::scale_positions(&mut m.values, curves, &at, scale);
        m
    }
}
