//! Where and when a result was measured, written into every result file a benchmark makes:
//! the machine (host, kernel, CPUs and their model), the checkout's commit (with `+changes` when
//! tracked files differ from it), the UTC date and the command line.

use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

/// The block every result file carries under `provenance`: found once per process (the git
/// calls and /proc reads are not repeated for each file a benchmark writes), so every file of a
/// run carries the same one, dated by the first.
pub fn block() -> Value {
    static BLOCK: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    BLOCK.get_or_init(find).clone()
}

fn find() -> Value {
    let read = |p: &str| {
        std::fs::read_to_string(p)
            .map(|s| s.trim().to_string())
            .unwrap_or_default()
    };
    let cpu_model = read("/proc/cpuinfo")
        .lines()
        .find_map(|l| l.strip_prefix("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, m)| m.trim().to_string())
        .unwrap_or_default();
    json!({
        "machine": {
            "host": read("/proc/sys/kernel/hostname"),
            "kernel": read("/proc/sys/kernel/osrelease"),
            "cpus": std::thread::available_parallelism().map_or(0, |n| n.get()),
            "cpu_model": cpu_model,
        },
        "commit": commit(Path::new(env!("CARGO_MANIFEST_DIR"))),
        "date": utc_now(),
        "command": std::env::args().collect::<Vec<_>>().join(" "),
    })
}

/// The commit of the checkout this benchmark was built from, `+changes` if tracked files
/// differ from it; "unknown" without git.
fn commit(crate_dir: &Path) -> String {
    let git = |args: &[&str]| {
        Command::new("git")
            .arg("-C")
            .arg(crate_dir)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short", "HEAD"]) {
        Some(c) if !c.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{c}+changes") } else { c }
        }
        _ => "unknown".into(),
    }
}

/// Now, UTC, as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc(secs)
}

/// Seconds since the epoch as a UTC date and time (the proleptic Gregorian calendar).
fn utc(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil from days (Howard Hinnant's algorithm, public domain description).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The block as Markdown lines, for a result's .md file.
pub fn markdown(p: &Value) -> String {
    let m = &p["machine"];
    format!(
        "Measured on {} ({} CPUs, {}; kernel {}), commit {}, {}.\nCommand: `{}`\n",
        m["host"].as_str().unwrap_or("?"),
        m["cpus"],
        m["cpu_model"].as_str().unwrap_or("?"),
        m["kernel"].as_str().unwrap_or("?"),
        p["commit"].as_str().unwrap_or("?"),
        p["date"].as_str().unwrap_or("?"),
        p["command"].as_str().unwrap_or("?"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_the_calendars() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        // 2000-02-29 (a leap day of a century divisible by 400) 12:34:56.
        assert_eq!(utc(951_827_696), "2000-02-29T12:34:56Z");
        // 2100-03-01: 2100 is not a leap year.
        assert_eq!(utc(4_107_542_400), "2100-03-01T00:00:00Z");
        assert_eq!(utc(1_798_761_599), "2026-12-31T23:59:59Z");
    }

    #[test]
    fn every_block_names_the_machine_commit_and_date() {
        let p = block();
        assert!(p["machine"]["cpus"].as_u64().unwrap() >= 1);
        assert!(!p["machine"]["kernel"].as_str().unwrap().is_empty());
        assert!(!p["commit"].as_str().unwrap().is_empty());
        assert_eq!(p["date"].as_str().unwrap().len(), 20);
    }
}
