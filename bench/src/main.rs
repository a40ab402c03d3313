//! `bench`: benchmarks and batch simulation. `bench sim <scenario> --out DIR` runs the closed
//! loop in one process and writes the run report; `jitter`, `hop`, `loop`, `compute` measure
//! our figure and the machine's limit in the same run; `soak` injects a fault every few seconds
//! into a long realtime run; `all` runs the benchmarks in sequence.

use bench::error::BenchError;
use bench::{
    chain, compute, hop, jitter, lockstep, loop_bench, memory, sim, soak, stats, two_hosts,
};
use clap::{Args, Parser, Subcommand};
use executive::report;
use runtime::clock::Strategy;
use runtime::scenario::Scenario;
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "bench",
    about = "Deadline, jitter and compute benchmarks; batch simulation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the closed loop in one process as fast as possible and write the run report.
    Sim(SimCmd),
    /// Our cyclic wake-up against cyclictest (same interval, priority, CPU), one after the other.
    Jitter(JitterCmd),
    /// One-way latency between two processes: the executive's IPC path against raw iceoryx2.
    Hop(HopCmd),
    #[command(hide = true)]
    HopPeer(HopPeerCmd),
    /// The whole process set in realtime against a minimal chain of its shape on iceoryx2, in
    /// alternating rounds: the torque round trip, every deadline path, each stage's share.
    Loop(LoopCmd),
    /// Lockstep's speed (simulated / wall time) next to the in-process loop and a minimal
    /// lockstep chain on iceoryx2, in alternating rounds.
    Lockstep(LockstepCmd),
    /// The observer on another host (behind vfx-link, on this machine a second iceoryx2
    /// domain) against all on one, in alternating realtime rounds: capture → estimate at the
    /// robot's host and the torque round trip.
    Link(LinkCmd),
    #[command(hide = true)]
    ChainPeer(ChainPeerCmd),
    /// A long realtime run with a fault every few seconds, restarts on and the run log
    /// recording, next to cyclictest on the plant's CPU; writes soak.md.
    Soak(SoakCmd),
    /// A long lockstep run with the executive's resident memory sampled every few seconds
    /// and the run's files against their limits; writes rss.svg, rss.csv and memory.json.
    Memory(MemoryCmd),
    /// Per-step compute cost of plant, observer and controller, with allocations counted.
    Compute(ComputeCmd),
    /// Everything in sequence; one summary.json and a Markdown table (summary.md).
    All(AllCmd),
}

#[derive(Args)]
struct SimCmd {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Output folder for report.json, report.txt, trajectory.csv and the SVG plots.
    #[arg(long, default_value = "runs/sim")]
    out: PathBuf,
    /// Override the scenario's duration (s).
    #[arg(long)]
    duration: Option<f64>,
    /// Skip the comparison runs (the robust term off; the parameter update off).
    #[arg(long)]
    no_compare: bool,
}

#[derive(Args)]
struct JitterCmd {
    #[arg(long, default_value_t = 1000)]
    interval_us: u64,
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    #[arg(long, default_value_t = 80)]
    priority: u8,
    #[arg(long, default_value_t = 1)]
    cpu: usize,
    #[arg(long, default_value = "runs/bench-jitter")]
    out: PathBuf,
}

#[derive(Args)]
struct HopCmd {
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    strategy: Strategy,
    /// Payload size (bytes), rounded up to 64, 1024 or 16384.
    #[arg(long, default_value_t = 64)]
    payload: usize,
    #[arg(long, default_value_t = 20000)]
    samples: u64,
    /// SCHED_FIFO priority of both ends (0: SCHED_OTHER).
    #[arg(long, default_value_t = 80)]
    priority: u8,
    #[arg(long, default_value = "runs/bench-hop")]
    out: PathBuf,
}

#[derive(Args)]
struct HopPeerCmd {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    r#impl: String,
    #[arg(long, value_parser = Strategy::parse)]
    strategy: Strategy,
    #[arg(long)]
    payload: usize,
    #[arg(long)]
    samples: u64,
    #[arg(long)]
    cpu: Option<usize>,
    #[arg(long, default_value_t = 0)]
    priority: u8,
}

#[derive(Args)]
struct LoopCmd {
    scenario: PathBuf,
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    #[arg(long, default_value = "event")]
    strategy: String,
    #[arg(long, default_value_t = 80)]
    priority: u8,
    /// Rounds of each (ours, then the raw chain); the duration is split among them.
    #[arg(long, default_value_t = 4)]
    rounds: usize,
    #[arg(long, default_value = "runs/bench-loop")]
    out: PathBuf,
}

#[derive(Args)]
struct LockstepCmd {
    #[arg(default_value = "scenarios/puma-eye-in-hand.toml")]
    scenario: PathBuf,
    /// Simulated seconds per round.
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    #[arg(long, default_value = "event")]
    strategy: String,
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    #[arg(long, default_value = "runs/bench-lockstep")]
    out: PathBuf,
}

#[derive(Args)]
struct LinkCmd {
    #[arg(default_value = "scenarios/puma-eye-in-hand.toml")]
    scenario: PathBuf,
    /// Seconds per round.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    #[arg(long, default_value = "runs/bench-link")]
    out: PathBuf,
}

#[derive(Args)]
struct ChainPeerCmd {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    role: String,
    #[arg(long, value_enum)]
    mode: runtime::driver::Mode,
    #[arg(long, value_parser = Strategy::parse)]
    strategy: Strategy,
    #[arg(long)]
    cpu: Option<usize>,
    #[arg(long, default_value_t = 0)]
    priority: u8,
}

#[derive(Args)]
struct SoakCmd {
    #[arg(long, default_value = "scenarios/puma-eye-in-hand.toml")]
    scenario: PathBuf,
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Seconds between faults.
    #[arg(long, default_value_t = 4.0)]
    every: f64,
    #[arg(long, default_value_t = 80)]
    priority: u8,
    #[arg(long, default_value = "runs/bench-soak")]
    out: PathBuf,
}

#[derive(Args)]
struct MemoryCmd {
    #[arg(long, default_value = "scenarios/puma-eye-in-hand.toml")]
    scenario: PathBuf,
    #[arg(long, default_value_t = 3600.0)]
    duration: f64,
    /// Seconds between samples (wall clock).
    #[arg(long, default_value_t = 2.0)]
    every: f64,
    /// The run log's files (MiB) and how many of the newest to keep.
    #[arg(long, default_value_t = 256)]
    log_file_mb: u32,
    #[arg(long, default_value_t = 4)]
    log_keep_files: u32,
    #[arg(long, default_value = "runs/bench-memory")]
    out: PathBuf,
}

#[derive(Args)]
struct ComputeCmd {
    #[arg(long, default_value = "scenarios/puma-eye-in-hand.toml")]
    scenario: PathBuf,
    #[arg(long, default_value_t = 20000)]
    iterations: usize,
    #[arg(long, default_value = "runs/bench-compute")]
    out: PathBuf,
}

#[derive(Args)]
struct AllCmd {
    #[arg(long, default_value = "runs/bench-all")]
    out: PathBuf,
    /// Seconds for jitter and loop.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    #[arg(long, default_value = "scenarios/puma-eye-in-hand.toml")]
    scenario: PathBuf,
    /// Round trips per hop measurement.
    #[arg(long, default_value_t = 20000)]
    hop_samples: u64,
    /// Iterations per compute step.
    #[arg(long, default_value_t = 20000)]
    iterations: usize,
}

fn fail(what: &str, e: BenchError) -> ExitCode {
    eprintln!("bench {what}: {e}");
    ExitCode::from(runtime::exit::ERROR)
}

fn load(path: &PathBuf) -> Result<Scenario, BenchError> {
    Scenario::load(path).map_err(BenchError::scenario(path))
}

fn main() -> ExitCode {
    // `bench ... | head` ends quietly, as a Unix tool does, not with a panic on the closed pipe.
    // SAFETY: restoring the default action of SIGPIPE before any thread or output exists.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let (what, result) = match Cli::parse().command {
        Command::Sim(c) => return c.run(),
        Command::HopPeer(c) => ("hop-peer", c.run().map(|()| json!(null))),
        Command::Jitter(c) => ("jitter", c.run()),
        Command::Hop(c) => ("hop", c.run()),
        Command::Loop(c) => ("loop", c.run()),
        Command::Lockstep(c) => ("lockstep", c.run()),
        Command::Link(c) => ("link", c.run()),
        Command::ChainPeer(c) => ("chain-peer", c.run().map(|()| json!(null))),
        Command::Soak(c) => ("soak", c.run()),
        Command::Memory(c) => ("memory", c.run()),
        Command::Compute(c) => ("compute", c.run()),
        Command::All(c) => ("all", c.run()),
    };
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => fail(what, e),
    }
}

impl SimCmd {
    /// Exit 0 when the run converged, 1 when not, 2 on an error.
    fn run(self) -> ExitCode {
        match run_sim(&self.scenario, &self.out, self.duration, self.no_compare) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(runtime::exit::FAILED),
            Err(e) => {
                eprintln!("bench sim: {e}");
                ExitCode::from(runtime::exit::ERROR)
            }
        }
    }
}

impl JitterCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        if self.interval_us == 0 {
            return Err(BenchError::Flag {
                flag: "--interval-us",
                given: self.interval_us.to_string(),
                why: "must be positive".into(),
            });
        }
        if !(self.duration > 0.0) {
            return Err(BenchError::Flag {
                flag: "--duration",
                given: self.duration.to_string(),
                why: "must be positive".into(),
            });
        }
        let opts = jitter::JitterOpts {
            interval_us: self.interval_us,
            duration_s: self.duration,
            priority: self.priority,
            cpu: self.cpu,
        };
        jitter::run(&opts, &self.out)
    }
}

/// The two ends of a hop on CPUs 0 and 1, where there are two.
fn hop_cpus() -> (Option<usize>, Option<usize>) {
    let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
    if ncpu >= 2 {
        (Some(0), Some(1))
    } else {
        (None, None)
    }
}

impl HopCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        let opts = hop::HopOpts {
            strategy: self.strategy,
            payload: hop::payload_size(self.payload)?,
            samples: self.samples,
            cpus: hop_cpus(),
            priority: self.priority,
        };
        hop::run(&opts, &self.out)
    }
}

impl HopPeerCmd {
    fn run(self) -> Result<(), BenchError> {
        let imp = if self.r#impl == "raw" {
            hop::Impl::Raw
        } else {
            hop::Impl::Ours
        };
        let run = runtime::ipc::RunId::new(&self.run_id).map_err(|e| BenchError::Flag {
            flag: "--run-id",
            given: self.run_id.clone(),
            why: e.to_string(),
        })?;
        hop::peer(
            &run,
            imp,
            self.strategy,
            self.payload,
            self.samples,
            self.cpu,
            self.priority,
        )
    }
}

impl LoopCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        let opts = loop_bench::LoopOpts {
            scenario: &self.scenario,
            duration_s: self.duration,
            strategy: self.strategy.clone(),
            priority: self.priority,
            rounds: self.rounds,
        };
        loop_bench::run(&opts, &self.out)
    }
}

impl LockstepCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        let opts = lockstep::LockstepOpts {
            scenario: &self.scenario,
            duration_s: self.duration,
            strategy: self.strategy.clone(),
            rounds: self.rounds,
        };
        lockstep::run(&opts, &self.out)
    }
}

impl LinkCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        let opts = two_hosts::LinkOpts {
            scenario: &self.scenario,
            duration_s: self.duration,
            rounds: self.rounds,
        };
        two_hosts::run(&opts, &self.out)
    }
}

impl ChainPeerCmd {
    fn run(self) -> Result<(), BenchError> {
        let run = runtime::ipc::RunId::new(&self.run_id).map_err(|e| BenchError::Flag {
            flag: "--run-id",
            given: self.run_id.clone(),
            why: e.to_string(),
        })?;
        chain::peer(
            &run,
            chain::Role::parse(&self.role)?,
            self.mode,
            self.strategy,
            self.cpu,
            self.priority,
        )
    }
}

impl SoakCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        let opts = soak::SoakOpts {
            scenario: &self.scenario,
            duration_s: self.duration,
            every_s: self.every,
            priority: self.priority,
        };
        soak::run(&opts, &self.out)
    }
}

impl MemoryCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        let opts = memory::MemoryOpts {
            scenario: &self.scenario,
            duration_s: self.duration,
            sample_s: self.every,
            log_file_mb: self.log_file_mb,
            log_keep_files: self.log_keep_files,
        };
        memory::run(&opts, &self.out)
    }
}

impl ComputeCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        compute::run(&load(&self.scenario)?, self.iterations, &self.out)
    }
}

impl AllCmd {
    fn run(self) -> Result<serde_json::Value, BenchError> {
        all(
            &self.out,
            self.duration,
            &self.scenario,
            self.hop_samples,
            self.iterations,
        )
    }
}

fn run_sim(
    path: &PathBuf,
    out: &PathBuf,
    duration: Option<f64>,
    no_compare: bool,
) -> Result<bool, BenchError> {
    let mut s = load(path)?;
    if let Some(d) = duration {
        s = s.with_duration(d).map_err(|e| BenchError::Flag {
            flag: "--duration",
            given: d.to_string(),
            why: e.to_string(),
        })?;
    }
    let run = sim::run(&s);
    let (derived, mut summary) = sim::analyse(&s, &run);
    if !no_compare {
        if let Some(nominal) = sim::without_robust_term(&s) {
            let nrun = sim::run(&nominal);
            let (_, nsum) = sim::analyse(&nominal, &nrun);
            let j = &nsum.json;
            summary.json["comparison"] = serde_json::json!({
                "nominal": { "final": j["final"], "ultimate": j["ultimate"], "uub": j["uub"], "converged": j["converged"] },
                "robust": { "final": summary.json["final"], "ultimate": summary.json["ultimate"], "uub": summary.json["uub"], "converged": summary.json["converged"] },
            });
        }
        if let Some(plain) = sim::without_adaptation(&s) {
            let prun = sim::run(&plain);
            let (_, psum) = sim::analyse(&plain, &prun);
            let j = &psum.json;
            summary.json["comparison"]["without_adaptation"] = serde_json::json!({
                "final": j["final"], "ultimate": j["ultimate"], "converged": j["converged"],
                "parameters": j["parameters"],
            });
        }
    }
    report::write(out, &s, &summary, &run.rows, &derived, &run.frames)
        .map_err(BenchError::file(out))?;
    print!("{}", report::text(&summary));
    println!("report written to {}", out.display());
    Ok(summary.converged)
}

/// What `bench all` measured.
struct AllRuns {
    jit: serde_json::Value,
    hops: Vec<serde_json::Value>,
    lp: serde_json::Value,
    cmp: serde_json::Value,
    ncpu: usize,
    rt_cpu: usize,
}

/// A target of the project: its name, whether it was met, the figure that decides it.
type Target = (String, bool, String);

/// Every benchmark in sequence, with the targets of the project checked.
fn all(
    out: &PathBuf,
    duration: f64,
    scenario: &PathBuf,
    hop_samples: u64,
    iterations: usize,
) -> Result<serde_json::Value, BenchError> {
    bench::error::out_dir(out)?;
    let runs = measure_all(out, duration, scenario, hop_samples, iterations)?;
    let targets = targets(&runs);
    let md = all_markdown(&runs, &targets, duration, iterations);
    bench::stats::write_markdown(&out.join("summary.md"), "bench all", &md)?;
    let AllRuns {
        jit, hops, lp, cmp, ..
    } = runs;
    let summary = json!({
        "benchmark": "all",
        "jitter": jit,
        "hop": hops,
        "loop": lp,
        "compute": cmp,
        "targets": targets.iter().map(|(n, m, v)| json!({ "target": n, "met": m, "measured": v })).collect::<Vec<_>>(),
    });
    stats::write_json(&out.join("summary.json"), &summary)?;
    println!("\n{md}");
    Ok(summary)
}

/// Runs jitter, hop (three strategies, two payloads), loop and compute.
fn measure_all(
    out: &PathBuf,
    duration: f64,
    scenario: &PathBuf,
    hop_samples: u64,
    iterations: usize,
) -> Result<AllRuns, BenchError> {
    let s = load(scenario)?;
    let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rt_cpu = ncpu.saturating_sub(1);
    println!("== jitter ({duration} s)");
    let jit = jitter::run(
        &jitter::JitterOpts {
            interval_us: 1000,
            duration_s: duration,
            priority: bench::all::PRIORITY,
            cpu: rt_cpu,
        },
        &out.join("jitter"),
    )?;
    let mut hops = vec![];
    for strategy in bench::all::HOP_STRATEGIES {
        for payload in bench::all::HOP_PAYLOADS {
            println!("== hop {strategy} {payload} B");
            let st = Strategy::parse(strategy)?;
            let cpus = hop_cpus();
            hops.push(hop::run(
                &hop::HopOpts {
                    strategy: st,
                    payload,
                    samples: hop_samples,
                    cpus,
                    priority: bench::all::PRIORITY,
                },
                &out.join("hop"),
            )?);
        }
    }
    println!("== loop ({duration} s, {})", scenario.display());
    let lp = loop_bench::run(
        &loop_bench::LoopOpts {
            scenario,
            duration_s: duration,
            strategy: "event".into(),
            priority: bench::all::PRIORITY,
            rounds: bench::all::LOOP_ROUNDS,
        },
        &out.join("loop"),
    )?;
    println!("== compute");
    let cmp = compute::run(&s, iterations, &out.join("compute"))?;

    Ok(AllRuns {
        jit,
        hops,
        lp,
        cmp,
        ncpu,
        rt_cpu,
    })
}

/// The targets, each with the figure that decides it.
fn targets(runs: &AllRuns) -> Vec<Target> {
    use bench::all::*;
    let AllRuns {
        jit, hops, cmp, lp, ..
    } = runs;
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let mut targets = vec![];
    let r99 = f(&jit["wakeup"]["ratio"]["p99"]);
    targets.push((
        format!("wake-up p99 within {WAKEUP_P99_OVER_CYCLICTEST}x cyclictest p99"),
        r99 <= WAKEUP_P99_OVER_CYCLICTEST,
        format!("{r99:.2}x"),
    ));
    for h in hops {
        let name = format!(
            "hop {} {} B within {HOP_OVER_RAW}x raw at p50 and p99",
            h["strategy"].as_str().unwrap_or(""),
            h["payload_bytes"]
        );
        let (a, b) = (
            f(&h["one_way"]["ratio"]["p50"]),
            f(&h["one_way"]["ratio"]["p99"]),
        );
        targets.push((
            name,
            a <= HOP_OVER_RAW && b <= HOP_OVER_RAW,
            format!("p50 {a:.2}x, p99 {b:.2}x"),
        ));
    }
    let (a, b) = (
        f(&lp["round_trip_vs_chain_plus_steps"]["ratio"]["p50"]),
        f(&lp["round_trip_vs_chain_plus_steps"]["ratio"]["p99"]),
    );
    targets.push((
        format!(
            "loop round trip within {LOOP_P50_OVER_CHAIN}x (p50) and {LOOP_P99_OVER_CHAIN}x (p99) of the raw chain + steps"
        ),
        a <= LOOP_P50_OVER_CHAIN && b <= LOOP_P99_OVER_CHAIN,
        format!("p50 {a:.2}x, p99 {b:.2}x"),
    ));
    let step = |name: &str| f(&cmp["steps"][name]["p99_ns"]) / 1000.0;
    for (label, name, limit) in [
        ("controller", "controller step", CONTROLLER_STEP_P99_US),
        (
            "observer",
            "observer step (propagate + correct)",
            OBSERVER_STEP_P99_US,
        ),
        ("plant", "plant step (RK4)", PLANT_STEP_P99_US),
    ] {
        let v = step(name);
        targets.push((
            format!("{label} step p99 <= {limit} us"),
            v <= limit,
            format!("{v:.2} us"),
        ));
    }
    let allocs: u64 = cmp["steps"].as_object().map_or(0, |m| {
        m.values().filter_map(|v| v["allocations"].as_u64()).sum()
    });
    targets.push((
        "zero allocations per step".into(),
        allocs == 0,
        format!("{allocs} allocations"),
    ));

    targets
}

/// summary.md: every table of `bench all`, and the targets.
fn all_markdown(runs: &AllRuns, targets: &[Target], duration: f64, iterations: usize) -> String {
    let AllRuns {
        jit,
        hops,
        lp,
        cmp,
        ncpu,
        rt_cpu,
    } = runs;
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let mut md = format!(
        "Machine: {ncpu} CPUs; real-time CPU {rt_cpu}; priority 80; {duration} s for jitter and loop.\n\n## Wake-up (1 ms interval)\n\n"
    );
    md += &jitter_table(&jit);
    md += "\n## One-way hop (round trip / 2)\n\n| strategy | payload | ours p50 (µs) | raw p50 | ratio | ours p99 | raw p99 | ratio |\n|---|---|---|---|---|---|---|---|\n";
    for h in hops {
        let w = &h["one_way"];
        let us = |v: &serde_json::Value| format!("{:.1}", f(v) / 1000.0);
        md += &format!(
            "| {} | {} B | {} | {} | {:.2}× | {} | {} | {:.2}× |\n",
            h["strategy"].as_str().unwrap_or(""),
            h["payload_bytes"],
            us(&w["ours"]["p50_ns"]),
            us(&w["limit"]["p50_ns"]),
            f(&w["ratio"]["p50"]),
            us(&w["ours"]["p99_ns"]),
            us(&w["limit"]["p99_ns"]),
            f(&w["ratio"]["p99"])
        );
    }
    md += "\n## The process set (loop)\n\n| path | samples | misses | p50 (µs) | p99 | p99.9 | max |\n|---|---|---|---|---|---|---|\n";
    if let Some(m) = lp["deadlines"].as_object() {
        for (k, v) in m {
            let us = |key: &str| {
                v[key]
                    .as_f64()
                    .map_or("–".into(), |x| format!("{:.1}", x / 1000.0))
            };
            md += &format!(
                "| {k} | {} | {} | {} | {} | {} | {} |\n",
                v["samples"],
                v["misses"],
                us("p50_ns"),
                us("p99_ns"),
                us("p999_ns"),
                us("max_ns")
            );
        }
    }
    let st = &lp["stages"];
    md += &format!(
        "\nShare of the 1 ms period at p50: plant step {:.1} %, observer step {:.1} %, controller step {:.1} %, hops and waits {:.1} %.\n",
        f(&st["plant_step"]["p50_pct"]),
        f(&st["observer_step"]["p50_pct"]),
        f(&st["controller_step"]["p50_pct"]),
        f(&st["hops_and_waits"]["p50_pct"])
    );
    md += &format!("\n## Compute per step (in-process, {iterations} iterations)\n\n");
    md += "| step | p50 (µs) | p99 | p99.9 | max | allocations |\n|---|---|---|---|---|---|\n";
    if let Some(m) = cmp["steps"].as_object() {
        for (k, v) in m {
            let us = |key: &str| format!("{:.2}", f(&v[key]) / 1000.0);
            md += &format!(
                "| {k} | {} | {} | {} | {} | {} |\n",
                us("p50_ns"),
                us("p99_ns"),
                us("p999_ns"),
                us("max_ns"),
                v["allocations"]
            );
        }
    }
    md += "\n## Targets\n\n| target | met | measured |\n|---|---|---|\n";
    for (name, met, val) in targets {
        md += &format!(
            "| {name} | {} | {val} |\n",
            if *met { "yes" } else { "**no**" }
        );
    }
    md
}

fn jitter_table(jitter: &serde_json::Value) -> String {
    let w = &jitter["wakeup"];
    let f = |v: &serde_json::Value| {
        v.as_f64()
            .map_or("–".into(), |x| format!("{:.1}", x / 1000.0))
    };
    let r = |v: &serde_json::Value| v.as_f64().map_or("–".into(), |x| format!("{x:.2}×"));
    let mut t = String::from(
        "| | p50 (µs) | p90 | p99 | p99.9 | max | samples |\n|---|---|---|---|---|---|---|\n",
    );
    for (name, key) in [("ours (executive clock)", "ours"), ("cyclictest", "limit")] {
        let p = &w[key];
        t += &format!(
            "| {name} | {} | {} | {} | {} | {} | {} |\n",
            f(&p["p50_ns"]),
            f(&p["p90_ns"]),
            f(&p["p99_ns"]),
            f(&p["p999_ns"]),
            f(&p["max_ns"]),
            p["samples"]
        );
    }
    let q = &w["ratio"];
    t += &format!(
        "| ratio | {} | {} | {} | {} | {} | |\n",
        r(&q["p50"]),
        r(&q["p90"]),
        r(&q["p99"]),
        r(&q["p999"]),
        r(&q["max"])
    );
    t
}
