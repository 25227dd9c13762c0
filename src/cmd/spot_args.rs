//! The spotting options `serve`, `demo` and `eval --stream` share, so an offline measurement
//! runs exactly what the daemon would.

use motionwarp::daemon::Spotting;
use motionwarp::recognizer::RecognizerConfig;
use motionwarp::segment::SegmentConfig;

/// How each performer's stream is cut into gestures.
#[derive(clap::Args, Debug, Clone)]
pub struct SpotArgs {
    /// How the stream is cut into candidates: `windows` (sliding windows) or `segments`
    /// (whole movements between rests).
    #[arg(long, value_enum, default_value = "segments")]
    pub spotting: SpottingArg,
    /// Windows: frames between classification rounds (default: 0.1 s worth, 3 at 30 fps).
    #[arg(long, value_parser = frames_arg)]
    pub hop: Option<usize>,
    /// Windows: frames without a better window before a gesture is emitted (default: 0.2 s
    /// worth).
    #[arg(long, value_parser = frames_arg)]
    pub settle: Option<usize>,
    /// Windows: longest wait in frames from first finding a gesture to emitting it
    /// (default: 0.6 s worth).
    #[arg(long, value_parser = frames_arg)]
    pub max_delay: Option<usize>,
    /// Windows: candidate window lengths as multiples of each prototype's length.
    #[arg(long, value_delimiter = ',', default_value = "0.7,0.85,1,1.15,1.3")]
    pub scales: Vec<f32>,
    /// Segments: seconds of stillness that end a movement, counted once the 0.2 s speed has
    /// dropped [default: 0.4].
    #[arg(long, value_parser = seconds_arg)]
    pub min_rest: Option<f32>,
    /// Segments: a pose is still below this fraction of the 90th percentile of the
    /// prototypes' speeds, times the factor the model's learned rule was learned at
    /// [default: 0.1].
    #[arg(long)]
    pub rest_fraction: Option<f32>,
    /// Segments: … and below this many times their 5th percentile (the capture's noise;
    /// 0 for noise-free input) [default: 2].
    #[arg(long)]
    pub noise_factor: Option<f32>,
    /// Segments: seconds over which the pose's speed is measured [default: 0.2].
    #[arg(long, value_parser = seconds_arg)]
    pub speed_lag: Option<f32>,
    /// Segments: frames of the quick stillness test (0: off) [default: 1].
    #[arg(long, value_parser = small_frames_arg)]
    pub quick_lag: Option<usize>,
    /// Segments: the quick test's fraction of the prototypes' 90th percentile speed
    /// [default: 0.02].
    #[arg(long)]
    pub quick_fraction: Option<f32>,
    /// Segments: frames the quick test must hold [default: 3].
    #[arg(long, value_parser = small_frames_arg)]
    pub quick_rest: Option<usize>,
    /// Segments: a pose is also still below this many times the stream's smallest
    /// one-frame step of the last 2 s, over the speed lag (the sensor's own noise; 0: off)
    /// [default: 2].
    #[arg(long)]
    pub live_noise: Option<f32>,
    /// Segments: a rejected segment is tried again from the deepest dip of its speed in
    /// its first half, when that speed is below this many times the highest before and
    /// after it (a transition into the gesture that did not rest; 0: off) [default: 0.5].
    #[arg(long)]
    pub lead_in: Option<f32>,
    /// Segments: do not apply the model's learned acceptance rule (gates only).
    #[arg(long)]
    pub no_accept_rule: bool,
}

/// `--spotting`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SpottingArg {
    /// Sliding windows.
    Windows,
    /// Whole movements between rests.
    Segments,
}

impl SpotArgs {
    /// The recogniser's configuration from these options.
    pub fn recognizer_config(&self) -> RecognizerConfig {
        RecognizerConfig {
            hop: self.hop,
            settle: self.settle,
            max_delay: self.max_delay,
            scales: self.scales.clone(),
            ..RecognizerConfig::default()
        }
    }

    /// The spotting these options select.
    pub fn spotting(&self) -> Spotting {
        match self.spotting {
            SpottingArg::Windows => Spotting::Windows(self.recognizer_config()),
            SpottingArg::Segments => {
                let d = SegmentConfig::default();
                Spotting::Segments(SegmentConfig {
                    min_rest: self.min_rest.unwrap_or(d.min_rest),
                    rest_fraction: self.rest_fraction.unwrap_or(d.rest_fraction),
                    noise_factor: self.noise_factor.unwrap_or(d.noise_factor),
                    lag: self.speed_lag.unwrap_or(d.lag),
                    quick_lag: self.quick_lag.unwrap_or(d.quick_lag),
                    quick_fraction: self.quick_fraction.unwrap_or(d.quick_fraction),
                    quick_rest: self.quick_rest.unwrap_or(d.quick_rest),
                    live_noise: self.live_noise.unwrap_or(d.live_noise),
                    lead_in: self.lead_in.unwrap_or(d.lead_in),
                    learned: !self.no_accept_rule,
                    ..d
                })
            }
        }
    }
}

/// A frame count of the recogniser (bounded: rings and rounds are sized from it).
fn frames_arg(s: &str) -> Result<usize, String> {
    const MAX: usize = 10_000;
    match s.parse::<usize>() {
        Ok(n) if (1..=MAX).contains(&n) => Ok(n),
        _ => Err(format!("expected a frame count from 1 to {MAX}")),
    }
}

/// A frame count of the quick stillness test (0 switches it off).
fn small_frames_arg(s: &str) -> Result<usize, String> {
    const MAX: usize = 1_000;
    match s.parse::<usize>() {
        Ok(n) if n <= MAX => Ok(n),
        _ => Err(format!("expected a frame count from 0 to {MAX}")),
    }
}

/// Seconds of a segmenter setting (bounded: its buffers are sized from it).
fn seconds_arg(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(x) if x.is_finite() && x > 0.0 && x <= 60.0 => Ok(x),
        _ => Err("expected seconds above 0 and at most 60".into()),
    }
}
