//! `bench link`: the observer on another host against all on one, in alternating realtime
//! rounds of the same scenario. On one machine the "other host" is a second iceoryx2 domain
//! (its own run id, prefix and root) joined to the first by the two `vfx-link`s over Zenoh on
//! a localhost TCP port, as `executive agent` and `executive run --remote observer` set it up
//! on two real hosts. Measured per round and merged over the rounds: frame captured → the
//! estimate that used it available on the robot's host (one host: the observer's
//! `vision_capture_to_estimate`, published where the controller reads it; two hosts: the
//! robot host's link's `capture_to_estimate_here`, on arrival), and the torque round trip,
//! which stays on the robot's host either way.

use crate::error::BenchError;
use crate::stats::{self, Percentiles};
use hdrhistogram::Histogram;
use serde_json::{Value, json};
use std::path::Path;
use std::process::{Command, Stdio};

pub struct LinkOpts<'a> {
    pub scenario: &'a Path,
    pub duration_s: f64,
    pub rounds: usize,
}

/// A free localhost TCP port for the vision host's link to listen on.
pub fn free_port() -> Result<u16, BenchError> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(BenchError::start("a listener on a free localhost port"))
}

/// A binary next to this one.
fn sibling(name: &str) -> Result<std::path::PathBuf, BenchError> {
    Ok(std::env::current_exe()
        .map_err(BenchError::Own)?
        .with_file_name(name))
}

/// One round across the link: the agent with the observer (listening), then the robot
/// host's run (connecting); the robot host's report.
fn two_host_round(opts: &LinkOpts<'_>, i: usize, dir: &Path) -> Result<Value, BenchError> {
    let port = free_port()?;
    let vision_dir = dir.join("vision");
    let _ = std::fs::remove_dir_all(dir);
    let agent = Command::new(sibling("executive")?)
        .arg("agent")
        .arg(opts.scenario)
        .args(["--role", "observer", "--mode", "realtime"])
        .args([
            "--run-id",
            &format!("bl{}v{i}", std::process::id() % 100_000),
        ])
        .arg("--out")
        .arg(&vision_dir)
        .args(["--link-listen", &format!("tcp/127.0.0.1:{port}")])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(BenchError::start("executive agent"))?;
    let d = opts.duration_s.to_string();
    let connect = format!("tcp/127.0.0.1:{port}");
    let args = [
        "--mode",
        "realtime",
        "--duration",
        &d,
        "--remote",
        "observer",
        "--link-connect",
        &connect,
    ];
    let report = crate::loop_bench::executive_run(opts.scenario, &args, dir);
    let said = agent
        .wait_with_output()
        .map_err(BenchError::start("executive agent (waiting for it)"))?;
    if !said.status.success() {
        return Err(BenchError::round("two-host", i)(BenchError::Ended {
            what: "the vision host's agent".into(),
            status: said.status.to_string(),
            said: String::from_utf8_lossy(&said.stderr).into_owned(),
        }));
    }
    report
}

/// Adds `<dir>/<node>.<path>.counts.csv` to `h`.
fn add(h: &mut Histogram<u64>, dir: &Path, node: &str, path: &str) -> Result<(), BenchError> {
    let file = dir.join(format!("{node}.{path}.counts.csv"));
    crate::stats::add_counts_file(h, &file)
}

/// One placement's measurements, merged over its rounds.
struct Side {
    capture_to_estimate: Histogram<u64>,
    round_trip: Histogram<u64>,
    hold_ticks: u64,
    converged: usize,
    misses: u64,
}

impl Side {
    fn new() -> Self {
        Self {
            capture_to_estimate: stats::histogram(),
            round_trip: stats::histogram(),
            hold_ticks: 0,
            converged: 0,
            misses: 0,
        }
    }

    fn add(
        &mut self,
        report: &Value,
        dir: &Path,
        estimate: (&str, &str),
    ) -> Result<(), BenchError> {
        add(&mut self.capture_to_estimate, dir, estimate.0, estimate.1)?;
        add(&mut self.round_trip, dir, "plant", "torque_round_trip")?;
        self.hold_ticks += report["controller_hold_ticks"].as_u64().unwrap_or(0);
        self.converged += usize::from(report["converged"] == true);
        self.misses += report["deadlines"]["torque_round_trip"]["misses"]
            .as_u64()
            .unwrap_or(0);
        Ok(())
    }
}

pub fn run(opts: &LinkOpts<'_>, out: &Path) -> Result<Value, BenchError> {
    crate::error::out_dir(out)?;
    crate::loop_bench::check_rounds(opts.duration_s, opts.rounds)?;
    let (mut one, mut two) = (Side::new(), Side::new());
    let mut last_link = Value::Null;
    for i in 0..opts.rounds {
        let d = opts.duration_s.to_string();
        let dir = out.join("one_host");
        let r = crate::loop_bench::executive_run(
            opts.scenario,
            &["--mode", "realtime", "--duration", &d],
            &dir,
        )?;
        one.add(&r, &dir, ("observer", "vision_capture_to_estimate"))?;
        let dir = out.join("two_hosts");
        let r = two_host_round(opts, i, &dir)?;
        two.add(&r, &dir, ("link", "capture_to_estimate_here"))?;
        last_link = r["link"].clone();
    }
    let (c1, c2) = (
        Percentiles::of(&one.capture_to_estimate),
        Percentiles::of(&two.capture_to_estimate),
    );
    let (t1, t2) = (
        Percentiles::of(&one.round_trip),
        Percentiles::of(&two.round_trip),
    );
    let us = |x: u64| x as f64 / 1e3;
    let row = |name: &str, p: &Percentiles| {
        format!(
            "| {name} | {:.0} | {:.0} | {:.0} | {:.0} | {} |\n",
            us(p.p50),
            us(p.p99),
            us(p.p999),
            us(p.max),
            p.samples
        )
    };
    let mut t = format!(
        "{} × {} s of {}, realtime, one host and two (the observer behind vfx-link) alternating:\n\
         | µs | p50 | p99 | p99.9 | max | samples |\n|---|---|---|---|---|---|\n",
        opts.rounds,
        opts.duration_s,
        opts.scenario.display()
    );
    t += &row("capture → estimate, one host", &c1);
    t += &row("capture → estimate at the robot host, two hosts", &c2);
    t += &row("torque round trip, one host", &t1);
    t += &row("torque round trip, two hosts", &t2);
    t += &format!(
        "two hosts against one: capture → estimate {:.2}× at p50, {:.2}× at p99; torque round trip {:.2}× at p50, {:.2}× at p99\n\
         controller hold ticks {} against {}, torque misses {} against {}, converged {} of {} against {} of {}\n",
        c2.p50 as f64 / c1.p50 as f64,
        c2.p99 as f64 / c1.p99 as f64,
        t2.p50 as f64 / t1.p50 as f64,
        t2.p99 as f64 / t1.p99 as f64,
        two.hold_ticks,
        one.hold_ticks,
        two.misses,
        one.misses,
        two.converged,
        opts.rounds,
        one.converged,
        opts.rounds
    );
    let p = Percentiles::json;
    let summary = json!({
        "benchmark": "link",
        "scenario": opts.scenario.display().to_string(),
        "rounds": opts.rounds,
        "duration_s": opts.duration_s,
        "one_host": {
            "capture_to_estimate": p(&c1), "torque_round_trip": p(&t1),
            "controller_hold_ticks": one.hold_ticks, "torque_misses": one.misses,
            "converged_rounds": one.converged,
        },
        "two_hosts": {
            "capture_to_estimate_at_robot_host": p(&c2), "torque_round_trip": p(&t2),
            "controller_hold_ticks": two.hold_ticks, "torque_misses": two.misses,
            "converged_rounds": two.converged,
            "last_round_link": last_link,
        },
    });
    stats::write_json(&out.join("link.json"), &summary)?;
    stats::write_markdown(&out.join("link.md"), "bench link", &stats::printed(&t))?;
    print!("{t}");
    Ok(summary)
}
