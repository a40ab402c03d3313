//! `bench jitter`: our cyclic wake-up (the plant's clock: absolute clock_nanosleep, the same
//! real-time set-up) against cyclictest with the same interval, priority and CPU, one after
//! the other — in alternating one-second rounds, so that the drifting noise of a shared VM
//! falls on both alike.

use crate::error::{BenchError, Cyclictest};
use crate::stats::{self, Comparison, Percentiles};
use hdrhistogram::Histogram;
use runtime::clock::{self, PeriodicClock, RtRequest};
use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

#[derive(Clone, Copy, Debug)]
pub struct JitterOpts {
    pub interval_us: u64,
    pub duration_s: f64,
    pub priority: u8,
    pub cpu: usize,
}

/// Our wake-up lateness for `duration_s` (truncated to whole µs like cyclictest's, so the
/// comparison is not biased by half a microsecond), in a fresh thread set up as the plant's, and the
/// periods skipped. After a late wake-up the next deadline is the first one still ahead, as
/// cyclictest does (the plant instead runs the ticks it owes back to back; those catch-up
/// ticks are not wake-ups and would not be comparable).
pub fn ours(opts: &JitterOpts) -> (Histogram<u64>, u64, Vec<String>) {
    let req = RtRequest {
        priority: (opts.priority > 0).then_some(opts.priority),
        cpu: Some(opts.cpu),
        lock_memory: true,
    };
    let interval = opts.interval_us * 1000;
    let n = (opts.duration_s * 1e9 / interval as f64) as u64;
    std::thread::scope(|sc| {
        sc.spawn(|| {
            let rep = clock::setup_realtime(&req);
            let mut h = stats::histogram();
            let clk = PeriodicClock::new(clock::now_ns() + interval, interval, 0);
            let mut k = 0;
            let mut skipped = 0;
            while k < n {
                // Whole microseconds, truncated, as cyclictest's histogram counts them.
                h.saturating_record((clk.wait(k) / 1000 * 1000).max(1));
                let now = clock::now_ns();
                k += 1;
                while clk.deadline(k) <= now {
                    k += 1;
                    skipped += 1;
                }
            }
            (h, skipped, rep.warnings)
        })
        .join()
        .unwrap_or_else(|_| {
            (
                stats::histogram(),
                0,
                vec!["the measuring thread panicked".into()],
            )
        })
    })
}

/// cyclictest's histogram (µs buckets) as a histogram in ns, or why it could not run.
pub fn cyclictest(opts: &JitterOpts) -> Result<Histogram<u64>, BenchError> {
    let out = Command::new("cyclictest")
        .args(["-m", "-q", "-h", "20000"])
        .args([
            "-p",
            &opts.priority.to_string(),
            "-i",
            &opts.interval_us.to_string(),
            "-a",
            &opts.cpu.to_string(),
        ])
        .args(["-D", &format!("{}", opts.duration_s.ceil().max(1.0) as u64)])
        .output()
        .map_err(|e| BenchError::Cyclictest(Cyclictest::NotFound(e)))?;
    if !out.status.success() {
        return Err(BenchError::Cyclictest(Cyclictest::Failed {
            said: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        }));
    }
    parse_cyclictest(&String::from_utf8_lossy(&out.stdout))
}

/// Parses `cyclictest -h` output: `NNNNNN CCCCCC` bucket lines (µs, count), the overflow
/// count and `# Max Latencies`.
pub fn parse_cyclictest(text: &str) -> Result<Histogram<u64>, BenchError> {
    let mut h = stats::histogram();
    let mut max_us = 0u64;
    let mut overflows = 0u64;
    for line in text.lines() {
        let l = line.trim();
        if let Some(rest) = l.strip_prefix("# Max Latencies:") {
            max_us = rest
                .split_whitespace()
                .filter_map(|x| x.parse::<u64>().ok())
                .max()
                .unwrap_or(0);
        } else if let Some(rest) = l.strip_prefix("# Histogram Overflows:") {
            overflows = rest
                .split_whitespace()
                .filter_map(|x| x.parse::<u64>().ok())
                .sum();
        } else if !l.starts_with('#') {
            let mut it = l.split_whitespace();
            if let (Some(a), Some(b)) = (it.next(), it.next()) {
                if let (Ok(v), Ok(c)) = (a.parse::<u64>(), b.parse::<u64>()) {
                    if c > 0 {
                        h.saturating_record_n((v * 1000).max(1), c);
                    }
                }
            }
        }
    }
    if overflows > 0 && max_us > 0 {
        // Beyond the histogram's range cyclictest keeps only a count; put them at its maximum.
        h.saturating_record_n(max_us * 1000, overflows);
    }
    if h.is_empty() {
        return Err(BenchError::Cyclictest(Cyclictest::NoHistogram));
    }
    Ok(h)
}

/// Ours and cyclictest in alternating rounds of at most one second.
fn interleaved(
    opts: &JitterOpts,
) -> (
    Histogram<u64>,
    u64,
    Result<Histogram<u64>, BenchError>,
    Vec<String>,
) {
    let rounds = opts.duration_s.ceil().max(1.0) as usize;
    let slice = JitterOpts {
        duration_s: opts.duration_s / rounds as f64,
        ..*opts
    };
    let mut h = stats::histogram();
    let mut c = stats::histogram();
    let mut warnings = vec![];
    let mut limit_err = None;
    let mut skipped = 0;
    for _ in 0..rounds {
        let (hr, sk, w) = ours(&slice);
        skipped += sk;
        let _ = h.add(&hr);
        if warnings.is_empty() {
            warnings = w;
        }
        if limit_err.is_none() {
            match cyclictest(&JitterOpts {
                duration_s: slice.duration_s.max(1.0),
                ..slice
            }) {
                Ok(cr) => {
                    let _ = c.add(&cr);
                }
                Err(e) => limit_err = Some(e),
            }
        }
    }
    let limit = match limit_err {
        Some(e) => Err(e),
        None => Ok(c),
    };
    (h, skipped, limit, warnings)
}

pub fn run(opts: &JitterOpts, out: &Path) -> Result<Value, BenchError> {
    crate::error::out_dir(out)?;
    let (h, skipped, limit, warnings) = interleaved(opts);
    for w in &warnings {
        eprintln!("bench jitter: warning: {w}");
    }
    stats::write_hgrm(out, "jitter_ours", &h)?;
    let mut hists: Vec<(&str, &Histogram<u64>)> = vec![("ours (executive clock)", &h)];
    let (limit_json, table) = match &limit {
        Ok(c) => {
            stats::write_hgrm(out, "jitter_cyclictest", c)?;
            hists.push(("cyclictest", c));
            let cmp = Comparison {
                name: "wake-up latency".into(),
                ours: Percentiles::of(&h),
                limit: Percentiles::of(c),
                limit_name: "cyclictest".into(),
            };
            (cmp.json(), stats::table(&[cmp]))
        }
        Err(e) => {
            eprintln!("bench jitter: {e}; ours alone:");
            (
                json!({ "ours": Percentiles::of(&h).json(), "limit": null, "limit_error": e.to_string() }),
                format!("ours: {:?}\n", Percentiles::of(&h)),
            )
        }
    };
    crate::error::write(
        &out.join("jitter.svg"),
        stats::percentile_svg("Cyclic wake-up latency", &hists),
    )?;
    let summary = json!({
        "benchmark": "jitter",
        "interval_us": opts.interval_us,
        "duration_s": opts.duration_s,
        "priority": opts.priority,
        "cpu": opts.cpu,
        "warnings": warnings,
        "rounds": opts.duration_s.ceil().max(1.0) as u64,
        "overruns_skipped": skipped,
        "wakeup": limit_json,
    });
    stats::write_json(&out.join("summary.json"), &summary)?;
    print!("{table}");
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_cyclictest_histogram_with_overflows() {
        let text = "# /dev/cpu_dma_latency set to 0us\n000000 000000\n000010 000005\n000020 000090\n000021 000004\n# Total: 000000100\n# Min Latencies: 00010\n# Avg Latencies: 00019\n# Max Latencies: 05161\n# Histogram Overflows: 00001\n";
        let h = parse_cyclictest(text).unwrap();
        assert_eq!(h.len(), 100);
        let p = Percentiles::of(&h);
        assert!((p.p50 as i64 - 20_000).abs() < 20);
        assert!((p.max as i64 - 5_161_000).abs() < 5_000);
        assert!(matches!(
            parse_cyclictest("# nothing\n"),
            Err(BenchError::Cyclictest(Cyclictest::NoHistogram))
        ));
    }
}
