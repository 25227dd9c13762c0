//! Progress of long work on stderr: in a terminal an indicatif bar per stage; otherwise a
//! plain line per step (`train: held-out models 3/5 (12.4 s)`), so a log shows the run is
//! alive. The library only calls `progress(done, total)`; the printing is here.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Least time between two plain lines of a stage of many small steps.
const LINE_EVERY: Duration = Duration::from_secs(5);

/// One stage of long work (`what`: `train: held-out models`), its steps counted in `unit`
/// (`pairs`, or "" for none). Shared between worker threads.
pub(crate) struct Stage {
    what: String,
    unit: &'static str,
    /// Without a terminal, a line per step (few long steps: held-out models, folds); else at
    /// most one per [`LINE_EVERY`] and the last (many small steps: δ pairs).
    each_step: bool,
    bar: Option<indicatif::ProgressBar>,
    start: Instant,
    /// Steps done and when, at the last plain line.
    last: Mutex<(usize, Option<Instant>)>,
}

impl Stage {
    /// A stage of few long steps; a bar when stderr is a terminal, else a line per step.
    pub(crate) fn new(what: impl Into<String>, unit: &'static str) -> Self {
        Self::with_terminal(what, unit, true, std::io::stderr().is_terminal())
    }

    /// A stage of many small steps; a bar when stderr is a terminal, else a line at most every
    /// [`LINE_EVERY`] and the last.
    pub(crate) fn many(what: impl Into<String>, unit: &'static str) -> Self {
        Self::with_terminal(what, unit, false, std::io::stderr().is_terminal())
    }

    fn with_terminal(
        what: impl Into<String>,
        unit: &'static str,
        each_step: bool,
        terminal: bool,
    ) -> Self {
        let what = what.into();
        let bar = terminal.then(|| {
            let pb = indicatif::ProgressBar::new(0);
            let template = format!(
                "{} {{bar:40}} {{pos}}/{{len}}{}{}  {{elapsed_precise}} elapsed, ETA {{eta}}",
                what.replace('{', "{{").replace('}', "}}"),
                if unit.is_empty() { "" } else { " " },
                unit
            );
            pb.set_style(
                indicatif::ProgressStyle::with_template(&template)
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            pb
        });
        Stage {
            what,
            unit,
            each_step,
            bar,
            start: Instant::now(),
            last: Mutex::new((0, None)),
        }
    }

    /// `done` of `total` steps are done: the bar moves, or a plain line is written (each step,
    /// or at most one per [`LINE_EVERY`] for [`Stage::many`]; always the last).
    pub(crate) fn update(&self, done: usize, total: usize) {
        if let Some(pb) = &self.bar {
            if pb.length() != Some(total as u64) {
                pb.set_length(total as u64);
            }
            pb.set_position(done as u64);
            return;
        }
        if let Some(line) = self.line(done, total, Instant::now()) {
            eprintln!("{line}");
        }
    }

    /// The plain line for `done` of `total` at `now`, when one is due.
    fn line(&self, done: usize, total: usize, now: Instant) -> Option<String> {
        let Ok(mut last) = self.last.lock() else {
            return None;
        };
        let due = done > last.0
            && (done >= total
                || self.each_step
                || last
                    .1
                    .is_none_or(|t| now.saturating_duration_since(t) >= LINE_EVERY));
        if !due {
            return None;
        }
        *last = (done, Some(now));
        Some(format!(
            "{} {done}/{total}{}{} ({:.1} s)",
            self.what,
            if self.unit.is_empty() { "" } else { " " },
            self.unit,
            now.saturating_duration_since(self.start).as_secs_f64()
        ))
    }

    /// A line for the log above the bar (or on stderr without one).
    pub(crate) fn println(&self, line: &str) {
        match &self.bar {
            Some(pb) => pb.println(line),
            None => eprintln!("{line}"),
        }
    }

    /// Clears the bar (plain lines stay).
    pub(crate) fn finish(&self) {
        if let Some(pb) = &self.bar {
            pb.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_per_step_or_throttled_for_many_small_steps() {
        let s = Stage::with_terminal("train: held-out models", "", true, false);
        let t0 = s.start;
        assert_eq!(s.line(0, 5, t0), None);
        let l = s.line(3, 5, t0 + Duration::from_millis(12_400)).unwrap();
        assert_eq!(l, "train: held-out models 3/5 (12.4 s)");
        // Repeats and steps back write nothing.
        assert_eq!(s.line(3, 5, t0), None);
        let d = Stage::with_terminal("train: δ matrix", "pairs", false, false);
        assert!(d.line(1, 1000, t0).is_some());
        assert_eq!(d.line(2, 1000, t0 + Duration::from_secs(1)), None);
        assert!(d.line(3, 1000, t0 + Duration::from_secs(7)).is_some());
        let end = d.line(1000, 1000, t0 + Duration::from_secs(8)).unwrap();
        assert_eq!(end, "train: δ matrix 1000/1000 pairs (8.0 s)");
    }
}
