//! Log rate limiting and name shortening: a flood of bad packets or new names must not turn
//! into a flood of log lines (each one a write, and the name inside it the sender's choice).

use std::cell::Cell;
use std::time::{Duration, Instant};

/// Longest performer name quoted in a log line, in characters.
pub const LOGGED_NAME_CHARS: usize = 48;

/// At most one log line per period for one kind of event; counts the lines it held back.
#[derive(Debug)]
pub struct LogLimit {
    period: Duration,
    next: Cell<Option<Instant>>,
    held: Cell<u64>,
}

impl LogLimit {
    /// A limit of one line per `period`.
    pub fn new(period: Duration) -> Self {
        LogLimit {
            period,
            next: Cell::new(None),
            held: Cell::new(0),
        }
    }

    /// Whether a line may be written now: `Some(n)` with the `n` lines held back since the
    /// last one written, or `None` (the line is counted as held back).
    pub fn allow(&self) -> Option<u64> {
        let now = Instant::now();
        match self.next.get() {
            Some(t) if now < t => {
                self.held.set(self.held.get() + 1);
                None
            }
            _ => {
                self.next.set(Some(now + self.period));
                Some(self.held.replace(0))
            }
        }
    }
}

/// `name` quoted for a log line, cut to [`LOGGED_NAME_CHARS`] characters.
pub fn shown(name: &str) -> String {
    match name.char_indices().nth(LOGGED_NAME_CHARS) {
        Some((i, _)) => format!("{:?}…", &name[..i]),
        None => format!("{name:?}"),
    }
}

/// Longest text quoted from a packet in a log line, in characters.
pub const LOGGED_TEXT_CHARS: usize = 200;

/// `text` cut to [`LOGGED_TEXT_CHARS`] characters (an error message quoting a sender's
/// address may be as long as its datagram).
pub fn cut(text: &str) -> String {
    match text.char_indices().nth(LOGGED_TEXT_CHARS) {
        Some((i, _)) => format!("{}…", &text[..i]),
        None => text.to_string(),
    }
}

/// " (N similar lines held back)" when `held > 0`, for the line a [`LogLimit`] lets through.
pub fn held_note(held: u64) -> String {
    if held == 0 {
        String::new()
    } else {
        format!(" ({held} similar lines held back)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_per_period_and_the_rest_counted() {
        let l = LogLimit::new(Duration::from_secs(3600));
        assert_eq!(l.allow(), Some(0));
        for _ in 0..5 {
            assert_eq!(l.allow(), None);
        }
        let l0 = LogLimit::new(Duration::ZERO);
        assert_eq!(l0.allow(), Some(0));
        assert_eq!(l0.allow(), Some(0));
        assert_eq!(held_note(0), "");
        assert!(held_note(5).contains('5'));
    }

    #[test]
    fn long_names_are_cut() {
        assert_eq!(shown("ana"), "\"ana\"");
        let long = "é".repeat(1000);
        let s = shown(&long);
        assert!(s.chars().count() <= LOGGED_NAME_CHARS + 3, "{s}");
        assert!(s.ends_with('…'));
        assert_eq!(cut("short"), "short");
        assert_eq!(
            cut(&"x".repeat(5000)).chars().count(),
            LOGGED_TEXT_CHARS + 1
        );
    }
}
