//! The link's iceoryx2 log, one line per message and repeats summed: the carrier warns once
//! per sample it drops ("An arrival was dropped, the inbox is full"), which after a stall or
//! under load is thousands of lines a second. A line that repeats within a second is counted
//! instead, and the count goes out with its next line or when the link ends. Written to
//! stderr like iceoryx2's own console log; what it holds is a handful of distinct messages.

use iceoryx2_log::{Log, LogLevel};
use std::io::Write;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A message printed again at most this often; the repeats in between are counted.
const EVERY: Duration = Duration::from_secs(1);
/// Distinct messages kept; beyond, the oldest is forgotten (its count printed first).
const KEPT: usize = 32;

struct Seen {
    line: String,
    printed: Instant,
    repeats: u64,
}

pub struct Throttled {
    seen: Mutex<Vec<Seen>>,
}

pub static LOG: Throttled = Throttled {
    seen: Mutex::new(Vec::new()),
};

/// Makes [`LOG`] iceoryx2's logger (before anything of iceoryx2 logs).
pub fn install() {
    iceoryx2_log::set_logger(&LOG);
}

fn level(l: LogLevel) -> &'static str {
    match l {
        LogLevel::Trace => "T",
        LogLevel::Debug => "D",
        LogLevel::Info => "I",
        LogLevel::Warn => "W",
        LogLevel::Error => "E",
        LogLevel::Fatal => "F",
    }
}

fn repeated(seen: &Seen, now: Instant) -> String {
    format!(
        "vfx-link: {} (and {} more like it in the last {:.1} s, not printed)\n",
        seen.line,
        seen.repeats,
        (now - seen.printed).as_secs_f64()
    )
}

impl Throttled {
    /// What a message `line` at `now` prints, if anything.
    fn take(&self, line: String, now: Instant) -> Option<String> {
        let mut seen = self.seen.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(s) = seen.iter_mut().find(|s| s.line == line) {
            if now - s.printed < EVERY {
                s.repeats += 1;
                return None;
            }
            let out = if s.repeats > 0 {
                repeated(s, now)
            } else {
                format!("vfx-link: {line}\n")
            };
            s.printed = now;
            s.repeats = 0;
            return Some(out);
        }
        let mut out = String::new();
        if seen.len() >= KEPT {
            let old = seen.remove(0);
            if old.repeats > 0 {
                out += &repeated(&old, now);
            }
        }
        out += &format!("vfx-link: {line}\n");
        seen.push(Seen {
            line,
            printed: now,
            repeats: 0,
        });
        Some(out)
    }

    /// The counts not yet printed, as lines (and forgets them).
    fn pending(&self, now: Instant) -> String {
        let mut seen = self.seen.lock().unwrap_or_else(|e| e.into_inner());
        let out = seen
            .iter()
            .filter(|s| s.repeats > 0)
            .map(|s| repeated(s, now))
            .collect();
        seen.clear();
        out
    }

    /// Prints the counts not yet printed (at the link's end).
    pub fn flush(&self) {
        let out = self.pending(Instant::now());
        let _ = std::io::stderr().write_all(out.as_bytes());
    }
}

impl Log for Throttled {
    fn log(
        &self,
        log_level: LogLevel,
        origin: core::fmt::Arguments,
        formatted_message: core::fmt::Arguments,
    ) {
        let line = format!("[{}] {origin}: {formatted_message}", level(log_level));
        if let Some(out) = self.take(line, Instant::now()) {
            let _ = std::io::stderr().write_all(out.as_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fresh() -> Throttled {
        Throttled {
            seen: Mutex::new(Vec::new()),
        }
    }

    #[test]
    fn repeats_within_a_second_are_counted_and_go_out_with_the_next_line() {
        let log = fresh();
        let t0 = Instant::now();
        let ms = |n| t0 + Duration::from_millis(n);
        assert_eq!(log.take("a".into(), t0).as_deref(), Some("vfx-link: a\n"));
        for n in 1..=500 {
            assert_eq!(log.take("a".into(), ms(n)), None);
        }
        // Another message is not held back by the first.
        assert_eq!(
            log.take("b".into(), ms(10)).as_deref(),
            Some("vfx-link: b\n")
        );
        assert_eq!(
            log.take("a".into(), ms(1000)).as_deref(),
            Some("vfx-link: a (and 500 more like it in the last 1.0 s, not printed)\n")
        );
        // Counted afresh from there; a lone line a second later prints plainly.
        assert_eq!(log.take("a".into(), ms(1500)), None);
        assert_eq!(
            log.pending(ms(1600)),
            "vfx-link: a (and 1 more like it in the last 0.6 s, not printed)\n"
        );
        assert_eq!(log.pending(ms(1700)), "");
        assert_eq!(
            log.take("a".into(), ms(1800)).as_deref(),
            Some("vfx-link: a\n")
        );
    }

    #[test]
    fn a_forgotten_message_prints_its_count_first() {
        let log = fresh();
        let t0 = Instant::now();
        log.take("first".into(), t0);
        log.take("first".into(), t0);
        for i in 1..KEPT {
            assert!(log.take(format!("m{i}"), t0).is_some());
        }
        assert_eq!(
            log.take("new".into(), t0).as_deref(),
            Some(
                "vfx-link: first (and 1 more like it in the last 0.0 s, not printed)\nvfx-link: new\n"
            )
        );
    }
}
