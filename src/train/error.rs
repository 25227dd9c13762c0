//! Why training failed.

use crate::features::FeatureError;

impl From<FeatureError> for TrainError {
    fn from(e: FeatureError) -> Self {
        TrainError::Features(e)
    }
}

/// Why training failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// No clips.
    #[error("no training clips")]
    NoClips,
    /// `labels` does not have one entry per clip.
    #[error("{labels} labels for {clips} clips")]
    LabelCount {
        /// Labels given.
        labels: usize,
        /// Clips given.
        clips: usize,
    },
    /// A clip lacks a channel the model needs.
    #[error("{clip}: has no channel `{channel}` (the model trains on the channels of {first}; restrict them with --channels)")]
    MissingChannel {
        /// The clip's source.
        clip: String,
        /// The channel.
        channel: String,
        /// Where the channel list came from.
        first: String,
    },
    /// A clip has another frame rate.
    #[error("{clip}: frame time {found} s differs from {expected} s of the other clips (resample the clips to one rate)")]
    FrameTime {
        /// The clip's source.
        clip: String,
        /// Its frame time.
        found: f32,
        /// The first clip's.
        expected: f32,
    },
    /// A clip has no frames.
    #[error("{0}: has no frames")]
    Empty(String),
    /// A clip holds NaN or infinite values.
    #[error("{clip}: frame {frame}, channel `{channel}` is {value}")]
    NotFinite {
        /// The clip's source.
        clip: String,
        /// The frame.
        frame: usize,
        /// The channel.
        channel: String,
        /// The value.
        value: f32,
    },
    /// The feature map does not fit the channels (the message holds the feature error's, so
    /// it is not a `source`: an error chain would say it twice).
    #[error("features: {0}")]
    Features(FeatureError),
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
}
