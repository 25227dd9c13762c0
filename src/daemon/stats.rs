//! Lock-free counters of the daemon, shared by its threads and logged periodically.

use crate::stream::DropReason;
use std::sync::atomic::{AtomicU64, Ordering};
use tracing::info;

/// A monotonically increasing counter.
#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    /// Adds one; returns the value before.
    pub fn inc(&self) -> u64 {
        self.0.fetch_add(1, Ordering::Relaxed)
    }

    /// Adds `n`.
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    /// The current value.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Sub-buckets per power of two: quantiles come out within about 19 % of the true value.
const SUB: usize = 4;
const BUCKETS: usize = 32 * SUB;

/// A log-bucketed histogram of microsecond durations, for p50/p99 without storing samples.
#[derive(Debug)]
pub struct Histogram([AtomicU64; BUCKETS]);

impl Default for Histogram {
    fn default() -> Self {
        Histogram(std::array::from_fn(|_| AtomicU64::new(0)))
    }
}

fn bucket(us: u32) -> usize {
    let v = us.max(1);
    let exp = 31 - v.leading_zeros() as usize;
    // The SUB bits below the leading one pick the sub-bucket.
    let frac = if exp >= 2 {
        ((v >> (exp - 2)) & 3) as usize
    } else {
        ((v << (2 - exp)) & 3) as usize
    };
    (exp * SUB + frac).min(BUCKETS - 1)
}

fn bucket_upper(b: usize) -> u64 {
    let (exp, frac) = (b / SUB, b % SUB);
    // Upper edge of the bucket: (1 + (frac+1)/SUB) * 2^exp.
    ((1u64 << exp) * (SUB + frac + 1) as u64) / SUB as u64
}

impl Histogram {
    /// Records one duration.
    pub fn record(&self, us: u32) {
        self.0[bucket(us)].fetch_add(1, Ordering::Relaxed);
    }

    /// Number of durations recorded.
    pub fn count(&self) -> u64 {
        self.0.iter().map(|b| b.load(Ordering::Relaxed)).sum()
    }

    /// The `q` quantile (0..=1), as the upper edge of its bucket; 0 when empty.
    pub fn quantile(&self, q: f64) -> u64 {
        let counts: Vec<u64> = self.0.iter().map(|b| b.load(Ordering::Relaxed)).collect();
        let total: u64 = counts.iter().sum();
        if total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, c) in counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return bucket_upper(b);
            }
        }
        bucket_upper(BUCKETS - 1)
    }
}

/// Everything the daemon counts.
#[derive(Debug, Default)]
pub struct Stats {
    /// UDP datagrams received.
    pub packets: Counter,
    /// Frame messages decoded.
    pub frames: Counter,
    /// Frames a recogniser took.
    pub frames_taken: Counter,
    /// Frames missing from the senders' numbering: a frame whose index jumps past the last
    /// one taken counts the frames in between (lost on the way, in a full socket buffer, or
    /// dropped here before its performer's feed).
    pub missed: Counter,
    /// Gaps in the senders' numbering (each counts its frames in `missed`).
    pub gaps: Counter,
    /// Performers that sent no `/mocap/rate` and whose frame numbers advance at another pace
    /// than the rate assumed for them (each logged once).
    pub off_pace: Counter,
    /// Events emitted.
    pub events: Counter,
    /// Performers seen.
    pub performers: Counter,
    /// Messages refused as not OSC at all.
    pub malformed: Counter,
    /// Messages refused for nesting too deep.
    pub too_deep: Counter,
    /// Messages to unknown addresses.
    pub unknown_address: Counter,
    /// Messages with wrong arguments.
    pub bad_arguments: Counter,
    /// Messages whose performer name is longer than [`crate::osc::MAX_PERFORMER_NAME`].
    pub name_too_long: Counter,
    /// Frames dropped: no skeleton and the wrong width.
    pub no_skeleton: Counter,
    /// Frames dropped: width differs from the declared skeleton.
    pub wrong_width: Counter,
    /// Frames dropped: older than one already taken.
    pub late: Counter,
    /// Frames dropped: same index as the last one taken.
    pub duplicate: Counter,
    /// Frames dropped: their performer's skeleton was refused (it lacks more than
    /// [`crate::stream::MAX_MISSING_SHARE`] of the model's channels).
    pub unusable_skeleton: Counter,
    /// Frames dropped because a worker's queue was full, or the performer already held its
    /// fair share of it.
    pub overload: Counter,
    /// Datagrams from a source outside `--allow`.
    pub not_allowed: Counter,
    /// New performers refused: `--max-performers` live and none silent long enough to evict.
    pub performers_refused: Counter,
    /// Performers evicted: silent for `--idle-timeout`, or the longest silent when the table
    /// was full.
    pub evicted: Counter,
    /// Pending gestures decided because their performer's frames stopped.
    pub silence_flushes: Counter,
    /// Events dropped because the writer's queue was full (a slow or stuck consumer).
    pub events_dropped: Counter,
    /// Frames still queued when a stop's grace time ran out, dropped unclassified.
    pub stop_dropped: Counter,
    /// Pending gestures left undecided because a stop's budget ran out.
    pub pending_dropped: Counter,
    /// Successful model reloads.
    pub reloads: Counter,
    /// Refused model reloads.
    pub reloads_refused: Counter,
    /// Failed event writes or sends.
    pub write_errors: Counter,
    /// Duration of each classification round, µs.
    pub round_us: Histogram,
}

impl Stats {
    /// Counts a refused OSC message by its [`crate::osc::PacketError::reason`].
    pub fn count_packet_error(&self, reason: &str) {
        match reason {
            "too_deep" => self.too_deep.inc(),
            "unknown_address" => self.unknown_address.inc(),
            "bad_arguments" => self.bad_arguments.inc(),
            "name_too_long" => self.name_too_long.inc(),
            _ => self.malformed.inc(),
        };
    }

    /// Refused OSC messages of every reason.
    pub fn bad_packets_total(&self) -> u64 {
        self.malformed.get()
            + self.too_deep.get()
            + self.unknown_address.get()
            + self.bad_arguments.get()
            + self.name_too_long.get()
    }

    /// Counts a frame the feed refused.
    pub fn count_drop(&self, r: DropReason) {
        match r {
            DropReason::NoSkeleton => self.no_skeleton.inc(),
            DropReason::WrongWidth => self.wrong_width.inc(),
            DropReason::Late => self.late.inc(),
            DropReason::Duplicate => self.duplicate.inc(),
            DropReason::UnusableSkeleton => self.unusable_skeleton.inc(),
        };
    }

    /// A consistent-enough copy of every counter.
    pub fn snapshot(&self) -> StatsSnapshot {
        StatsSnapshot {
            packets: self.packets.get(),
            frames: self.frames.get(),
            frames_taken: self.frames_taken.get(),
            missed: self.missed.get(),
            gaps: self.gaps.get(),
            off_pace: self.off_pace.get(),
            events: self.events.get(),
            performers: self.performers.get(),
            dropped: Dropped {
                malformed: self.malformed.get(),
                too_deep: self.too_deep.get(),
                unknown_address: self.unknown_address.get(),
                bad_arguments: self.bad_arguments.get(),
                name_too_long: self.name_too_long.get(),
                no_skeleton: self.no_skeleton.get(),
                wrong_width: self.wrong_width.get(),
                late: self.late.get(),
                duplicate: self.duplicate.get(),
                unusable_skeleton: self.unusable_skeleton.get(),
                overload: self.overload.get(),
                not_allowed: self.not_allowed.get(),
                performers_refused: self.performers_refused.get(),
                events: self.events_dropped.get(),
                at_stop: self.stop_dropped.get(),
                pending_at_stop: self.pending_dropped.get(),
            },
            evicted: self.evicted.get(),
            silence_flushes: self.silence_flushes.get(),
            write_errors: self.write_errors.get(),
            reloads: self.reloads.get(),
            reloads_refused: self.reloads_refused.get(),
            rounds: self.round_us.count(),
            round_p50_us: self.round_us.quantile(0.5),
            round_p99_us: self.round_us.quantile(0.99),
        }
    }
}

/// Dropped messages and frames by reason.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Dropped {
    /// Not OSC.
    pub malformed: u64,
    /// Nested too deep.
    pub too_deep: u64,
    /// Unknown address.
    pub unknown_address: u64,
    /// Wrong arguments.
    pub bad_arguments: u64,
    /// Performer name too long.
    pub name_too_long: u64,
    /// No skeleton and the wrong width.
    pub no_skeleton: u64,
    /// Width differs from the skeleton.
    pub wrong_width: u64,
    /// Late.
    pub late: u64,
    /// Duplicate.
    pub duplicate: u64,
    /// The performer's skeleton was refused (it lacks too many of the model's channels).
    pub unusable_skeleton: u64,
    /// Worker queue full, or the performer's fair share of it.
    pub overload: u64,
    /// Source address outside `--allow`.
    pub not_allowed: u64,
    /// New performers refused by `--max-performers`.
    pub performers_refused: u64,
    /// Events the writer could not keep up with.
    pub events: u64,
    /// Frames left unclassified when a stop's grace time ran out.
    pub at_stop: u64,
    /// Pending gestures left undecided when a stop's budget ran out.
    pub pending_at_stop: u64,
}

/// The counters at one moment.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct StatsSnapshot {
    /// UDP datagrams received.
    pub packets: u64,
    /// Frame messages decoded.
    pub frames: u64,
    /// Frames taken by a recogniser.
    pub frames_taken: u64,
    /// Frames the senders numbered that never reached a recogniser: the gaps in each
    /// performer's frame indices (UDP loss, a full socket buffer, or the drops counted here
    /// before the feed, such as `overload`). Short gaps are bridged by interpolation, so this
    /// is the only trace they leave.
    pub missed: u64,
    /// Gaps in the senders' frame numbering.
    pub gaps: u64,
    /// Performers without a `/mocap/rate` whose frame numbers advance at another pace than
    /// the rate assumed for them.
    pub off_pace: u64,
    /// Events emitted.
    pub events: u64,
    /// Performers seen.
    pub performers: u64,
    /// Performers evicted (idle, or to make room).
    pub evicted: u64,
    /// Pending gestures decided because their stream stopped.
    pub silence_flushes: u64,
    /// Failed event writes or `/mocap/label` sends.
    pub write_errors: u64,
    /// Dropped, by reason.
    pub dropped: Dropped,
    /// Model reloads.
    pub reloads: u64,
    /// Refused model reloads.
    pub reloads_refused: u64,
    /// Classification rounds.
    pub rounds: u64,
    /// Median round compute time, µs (bucket upper edge).
    pub round_p50_us: u64,
    /// 99th percentile round compute time, µs (bucket upper edge).
    pub round_p99_us: u64,
}

impl StatsSnapshot {
    /// Writes the counters as one log line.
    pub fn log(&self) {
        let d = &self.dropped;
        info!(
            "counters: packets={} frames={} taken={} missed={} gaps={} off_pace={} events={} \
             performers={} evicted={} silence_flushes={} write_errors={} \
             dropped: malformed={} too_deep={} unknown_address={} bad_arguments={} \
             name_too_long={} no_skeleton={} wrong_width={} late={} duplicate={} \
             unusable_skeleton={} overload={} \
             not_allowed={} performers_refused={} events={} at_stop={} pending_at_stop={} \
             rounds={} round_p50_us={} round_p99_us={}",
            self.packets,
            self.frames,
            self.frames_taken,
            self.missed,
            self.gaps,
            self.off_pace,
            self.events,
            self.performers,
            self.evicted,
            self.silence_flushes,
            self.write_errors,
            d.malformed,
            d.too_deep,
            d.unknown_address,
            d.bad_arguments,
            d.name_too_long,
            d.no_skeleton,
            d.wrong_width,
            d.late,
            d.duplicate,
            d.unusable_skeleton,
            d.overload,
            d.not_allowed,
            d.performers_refused,
            d.events,
            d.at_stop,
            d.pending_at_stop,
            self.rounds,
            self.round_p50_us,
            self.round_p99_us
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_within_a_bucket() {
        let h = Histogram::default();
        for us in 1..=1000u32 {
            h.record(us);
        }
        let p50 = h.quantile(0.5) as f64;
        let p99 = h.quantile(0.99) as f64;
        assert!((500.0..=500.0 * 1.26).contains(&p50), "{p50}");
        assert!((990.0..=990.0 * 1.26).contains(&p99), "{p99}");
        assert_eq!(Histogram::default().quantile(0.5), 0);
        // buckets are monotone
        for b in 1..BUCKETS {
            assert!(bucket_upper(b) >= bucket_upper(b - 1));
        }
        for us in [1u32, 2, 3, 5, 7, 100, 65535, u32::MAX] {
            assert!(bucket_upper(bucket(us)) >= us as u64 || bucket(us) == BUCKETS - 1);
        }
    }
}
