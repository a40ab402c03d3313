//! `bench memory`: a long lockstep run of the executive with its resident memory sampled every
//! few seconds from /proc, and the run's files against the limits the scenario set. The
//! executive keeps nothing per tick, so after the first minute its RSS should stay flat.

use crate::error::BenchError;
use crate::stats;
use executive::svg::{Plot, Series};
use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

pub struct MemoryOpts<'a> {
    pub scenario: &'a Path,
    pub duration_s: f64,
    pub sample_s: f64,
    /// The run log's split: file size (MiB) and how many of the newest are kept.
    pub log_file_mb: u32,
    pub log_keep_files: u32,
}

/// The resident set of `pid` in bytes (VmRSS), if it still runs.
fn rss_bytes(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024).filter(|b| *b > 0)
}

/// Bytes in the regular files of `dir` (not descending).
fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .filter_map(|e| e.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// One sample: wall time (s), the executive's RSS and the run folder's size (bytes).
type Sample = (f64, u64, u64);

/// Until the child exits: every `every_s`, the wall time, its RSS and the run folder's size.
fn sample(
    child: &mut std::process::Child,
    run_dir: &Path,
    started: std::time::Instant,
    every_s: f64,
) -> Result<(Vec<Sample>, std::process::ExitStatus), BenchError> {
    let mut samples = vec![];
    loop {
        if let Some(st) = child
            .try_wait()
            .map_err(BenchError::start("the executive"))?
        {
            return Ok((samples, st));
        }
        let t = started.elapsed().as_secs_f64();
        let dir = dir_bytes(run_dir);
        if let Some(rss) = rss_bytes(child.id()) {
            samples.push((t, rss, dir));
        }
        std::thread::sleep(std::time::Duration::from_secs_f64(every_s));
    }
}

/// The RSS curve against simulated time, with the 60 s + 20 MB line.
/// Simulated seconds after which the resident memory must stop growing.
pub const SETTLE_S: f64 = 60.0;

/// The growth of the resident memory after [`SETTLE_S`] allowed (bytes).
pub const GROWTH_LIMIT_BYTES: u64 = 20_000_000;

fn plot(samples: &[Sample], ratio: f64, rss_60: Option<u64>) -> String {
    let t_sim: Vec<f64> = samples.iter().map(|(t, _, _)| t * ratio).collect();
    let rss_mb: Vec<f64> = samples.iter().map(|(_, r, _)| *r as f64 / 1e6).collect();
    Plot {
        title: "The executive's resident memory over a lockstep run",
        x_label: "simulated time (s)",
        y_label: "RSS (MB)",
        log_y: false,
        invert_y: false,
        x_range: None,
        y_range: Some((0.0, rss_mb.iter().copied().fold(0.0, f64::max) * 1.2 + 1.0)),
        hlines: rss_60
            .map(|r| {
                vec![(
                    (r + GROWTH_LIMIT_BYTES) as f64 / 1e6,
                    format!(
                        "RSS at {SETTLE_S} s + {} MB",
                        GROWTH_LIMIT_BYTES / 1_000_000
                    ),
                )]
            })
            .unwrap_or_default(),
    }
    .render(&[Series {
        label: "VmRSS of the executive",
        x: &t_sim,
        y: &rss_mb,
        points: false,
    }])
}

pub fn run(opts: &MemoryOpts<'_>, out: &Path) -> Result<Value, BenchError> {
    crate::error::out_dir(out)?;
    let exe = std::env::current_exe()
        .map_err(BenchError::Own)?
        .with_file_name("executive");
    let s = runtime::scenario::Scenario::load(opts.scenario)
        .map_err(BenchError::scenario(opts.scenario))?;
    let mut spec = s.spec.clone();
    spec.duration_s = opts.duration_s;
    spec.output.log_file_mb = opts.log_file_mb;
    spec.output.log_keep_files = opts.log_keep_files;
    let s = runtime::scenario::Scenario::validate(spec).map_err(BenchError::Overrides)?;
    let scenario = out.join("memory-scenario.toml");
    crate::error::write(&scenario, s.to_toml())?;
    let run_dir = out.join("memory_run");
    let _ = std::fs::remove_dir_all(&run_dir);
    println!(
        "memory: {} s of {} in lockstep, the executive's RSS every {} s; the run log in files of {} MiB, the newest {} kept",
        opts.duration_s, s.spec.name, opts.sample_s, opts.log_file_mb, opts.log_keep_files
    );
    let started = std::time::Instant::now();
    let mut child = Command::new(&exe)
        .arg("run")
        .arg(&scenario)
        .args(["--mode", "lockstep", "--quiet"])
        .arg("--out")
        .arg(&run_dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .map_err(BenchError::start(format!(
            "{} (build the workspace)",
            exe.display()
        )))?;
    let (samples, status) = sample(&mut child, &run_dir, started, opts.sample_s)?;
    let max_dir = samples.iter().map(|(_, _, d)| *d).max().unwrap_or(0);
    let wall = started.elapsed().as_secs_f64();
    let report: Value = std::fs::read_to_string(run_dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    // Sampled in wall time; the run's own time is wall × its simulated/wall ratio.
    let ratio = opts.duration_s / wall.max(1e-9);
    let at = |sim_s: f64| {
        samples
            .iter()
            .find(|(t, _, _)| t * ratio >= sim_s)
            .map(|(_, r, _)| *r)
    };
    let rss_60 = at(SETTLE_S);
    let rss_max = samples.iter().map(|(_, r, _)| *r).max();
    let growth = rss_max.zip(rss_60).map(|(m, a)| m.saturating_sub(a));
    let limit = u64::from(opts.log_keep_files) * (u64::from(opts.log_file_mb) << 20);
    let csv_bytes = std::fs::metadata(run_dir.join("trajectory.csv")).map_or(0, |m| m.len());
    let svg = plot(&samples, ratio, rss_60);
    crate::error::write(&out.join("rss.svg"), svg)?;
    let mut csv = String::from("wall_s,sim_s,rss_bytes,run_dir_bytes\n");
    for (t, r, d) in &samples {
        csv += &format!("{t:.1},{:.1},{r},{d}\n", t * ratio);
    }
    crate::error::write(&out.join("rss.csv"), csv)?;
    let summary = json!({
        "scenario": s.spec.name,
        "duration_s": opts.duration_s,
        "wall_s": wall,
        "exit": status.code(),
        "samples": samples.len(),
        "rss_at_60s_bytes": rss_60,
        "rss_max_bytes": rss_max,
        "rss_growth_after_60s_bytes": growth,
        "rss_growth_ok": growth.map(|g| g <= GROWTH_LIMIT_BYTES),
        "log_limit_bytes": limit,
        "run_dir_max_bytes": max_dir,
        "trajectory_csv_bytes": csv_bytes,
        "recording": report["recording"],
        "passed": report["passed"],
    });
    stats::write_json(&out.join("memory.json"), &summary)?;
    println!(
        "memory: RSS at {SETTLE_S} s {:.1} MB, max {:.1} MB, growth after {SETTLE_S} s {:.2} MB (limit {} MB); run folder at most {:.0} MB (log limit {:.0} MB + trajectory.csv {:.0} MB); {} samples over {:.0} s wall",
        rss_60.unwrap_or(0) as f64 / 1e6,
        rss_max.unwrap_or(0) as f64 / 1e6,
        growth.unwrap_or(0) as f64 / 1e6,
        GROWTH_LIMIT_BYTES / 1_000_000,
        max_dir as f64 / 1e6,
        limit as f64 / 1e6,
        csv_bytes as f64 / 1e6,
        samples.len(),
        wall
    );
    println!("memory written to {}", out.display());
    Ok(summary)
}
