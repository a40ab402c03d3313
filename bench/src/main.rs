//! `bench`: benchmarks and batch simulation. `bench sim <scenario> --out DIR` runs the closed
//! loop in one process and writes the run report; `jitter`, `hop`, `loop`, `compute` measure
//! our figure and the machine's limit in the same run; `soak` injects a fault every few seconds
//! into a long realtime run; `all` runs the benchmarks in sequence.

use bench::{compute, hop, jitter, loop_bench, memory, sim, soak, stats};
use clap::{Parser, Subcommand};
use executive::clock::Strategy;
use executive::report;
use executive::scenario::Scenario;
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
    Sim {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output folder for report.json, report.txt, trajectory.csv and the SVG plots.
        #[arg(long, default_value = "runs/sim")]
        out: PathBuf,
        /// Override the scenario's duration (s).
        #[arg(long)]
        duration: Option<f64>,
        /// Skip the comparison run with the robust term off.
        #[arg(long)]
        no_compare: bool,
    },
    /// Our cyclic wake-up against cyclictest (same interval, priority, CPU), one after the other.
    Jitter {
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
    },
    /// One-way latency between two processes: the executive's IPC path against raw iceoryx2.
    Hop {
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
    },
    #[command(hide = true)]
    HopPeer {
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
    },
    /// The whole process set in realtime: every deadline path and each stage's share of the period.
    Loop {
        scenario: PathBuf,
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        #[arg(long, default_value = "event")]
        strategy: String,
        #[arg(long, default_value_t = 80)]
        priority: u8,
        #[arg(long, default_value = "runs/bench-loop")]
        out: PathBuf,
    },
    /// A long realtime run with a fault every few seconds, restarts on and the run log
    /// recording, next to cyclictest on the plant's CPU; writes soak.md.
    Soak {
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
    },
    /// A long lockstep run with the executive's resident memory sampled every few seconds
    /// and the run's files against their limits; writes rss.svg, rss.csv and memory.json.
    Memory {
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
    },
    /// Per-step compute cost of plant, observer and controller, with allocations counted.
    Compute {
        #[arg(long, default_value = "scenarios/puma-eye-in-hand.toml")]
        scenario: PathBuf,
        #[arg(long, default_value_t = 20000)]
        iterations: usize,
        #[arg(long, default_value = "runs/bench-compute")]
        out: PathBuf,
    },
    /// Everything in sequence; one summary.json and a Markdown table (summary.md).
    All {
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
    },
}

fn fail(what: &str, e: String) -> ExitCode {
    eprintln!("bench {what}: {e}");
    ExitCode::from(2)
}

fn ok_or_fail(what: &str, r: Result<serde_json::Value, String>) -> ExitCode {
    match r {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => fail(what, e),
    }
}

fn load(path: &PathBuf) -> Result<Scenario, String> {
    Scenario::load(path).map_err(|e| format!("{}: {e}", path.display()))
}

fn main() -> ExitCode {
    // `bench ... | head` ends quietly, as a Unix tool does, not with a panic on the closed pipe.
    // SAFETY: restoring the default action of SIGPIPE before any thread or output exists.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = Cli::parse();
    match cli.command {
        Command::Jitter {
            interval_us,
            duration,
            priority,
            cpu,
            out,
        } => {
            if interval_us == 0 || !(duration > 0.0) {
                return fail(
                    "jitter",
                    "--interval-us and --duration must be positive".into(),
                );
            }
            ok_or_fail(
                "jitter",
                jitter::run(
                    &jitter::JitterOpts {
                        interval_us,
                        duration_s: duration,
                        priority,
                        cpu,
                    },
                    &out,
                ),
            )
        }
        Command::Hop {
            strategy,
            payload,
            samples,
            priority,
            out,
        } => {
            let payload = match hop::payload_size(payload) {
                Ok(p) => p,
                Err(e) => return fail("hop", e),
            };
            let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
            let cpus = if ncpu >= 2 {
                (Some(0), Some(1))
            } else {
                (None, None)
            };
            ok_or_fail(
                "hop",
                hop::run(
                    &hop::HopOpts {
                        strategy,
                        payload,
                        samples,
                        cpus,
                        priority,
                    },
                    &out,
                ),
            )
        }
        Command::HopPeer {
            run_id,
            r#impl,
            strategy,
            payload,
            samples,
            cpu,
            priority,
        } => {
            let imp = if r#impl == "raw" {
                hop::Impl::Raw
            } else {
                hop::Impl::Ours
            };
            let run = match executive::ipc::RunId::new(&run_id) {
                Ok(r) => r,
                Err(e) => return fail("hop-peer", e),
            };
            match hop::peer(&run, imp, strategy, payload, samples, cpu, priority) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail("hop-peer", e),
            }
        }
        Command::Loop {
            scenario,
            duration,
            strategy,
            priority,
            out,
        } => ok_or_fail(
            "loop",
            loop_bench::run(
                &loop_bench::LoopOpts {
                    scenario: &scenario,
                    duration_s: duration,
                    strategy,
                    priority,
                },
                &out,
            ),
        ),
        Command::Soak {
            scenario,
            duration,
            every,
            priority,
            out,
        } => ok_or_fail(
            "soak",
            soak::run(
                &soak::SoakOpts {
                    scenario: &scenario,
                    duration_s: duration,
                    every_s: every,
                    priority,
                },
                &out,
            ),
        ),
        Command::Memory {
            scenario,
            duration,
            every,
            log_file_mb,
            log_keep_files,
            out,
        } => ok_or_fail(
            "memory",
            memory::run(
                &memory::MemoryOpts {
                    scenario: &scenario,
                    duration_s: duration,
                    sample_s: every,
                    log_file_mb,
                    log_keep_files,
                },
                &out,
            ),
        ),
        Command::Compute {
            scenario,
            iterations,
            out,
        } => match load(&scenario) {
            Ok(s) => ok_or_fail("compute", compute::run(&s, iterations, &out)),
            Err(e) => fail("compute", e),
        },
        Command::All {
            out,
            duration,
            scenario,
            hop_samples,
            iterations,
        } => ok_or_fail(
            "all",
            all(&out, duration, &scenario, hop_samples, iterations),
        ),
        Command::Sim {
            scenario,
            out,
            duration,
            no_compare,
        } => match run_sim(&scenario, &out, duration, no_compare) {
            Ok(ok) => {
                if ok {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                }
            }
            Err(e) => {
                eprintln!("bench sim: {e}");
                ExitCode::from(2)
            }
        },
    }
}

fn run_sim(
    path: &PathBuf,
    out: &PathBuf,
    duration: Option<f64>,
    no_compare: bool,
) -> Result<bool, String> {
    let mut s = Scenario::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(d) = duration {
        s = s.with_duration(d).map_err(|e| format!("--duration: {e}"))?;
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
    }
    report::write(out, &s, &summary, &run.rows, &derived, &run.frames)
        .map_err(|e| format!("writing {}: {e}", out.display()))?;
    print!("{}", report::text(&summary));
    println!("report written to {}", out.display());
    Ok(summary.converged)
}

/// Every benchmark in sequence, with the targets of the project checked.
fn all(
    out: &PathBuf,
    duration: f64,
    scenario: &PathBuf,
    hop_samples: u64,
    iterations: usize,
) -> Result<serde_json::Value, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("--out {}: {e}", out.display()))?;
    let s = load(scenario)?;
    let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rt_cpu = ncpu.saturating_sub(1);
    println!("== jitter ({duration} s)");
    let jit = jitter::run(
        &jitter::JitterOpts {
            interval_us: 1000,
            duration_s: duration,
            priority: 80,
            cpu: rt_cpu,
        },
        &out.join("jitter"),
    )?;
    let mut hops = vec![];
    for strategy in ["event", "hybrid", "spin"] {
        for payload in [64, 16384] {
            println!("== hop {strategy} {payload} B");
            let st = Strategy::parse(strategy)?;
            let cpus = if ncpu >= 2 {
                (Some(0), Some(1))
            } else {
                (None, None)
            };
            hops.push(hop::run(
                &hop::HopOpts {
                    strategy: st,
                    payload,
                    samples: hop_samples,
                    cpus,
                    priority: 80,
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
            priority: 80,
        },
        &out.join("loop"),
    )?;
    println!("== compute");
    let cmp = compute::run(&s, iterations, &out.join("compute"))?;

    // The targets, each with the figure that decides it.
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let mut targets = vec![];
    let r99 = f(&jit["wakeup"]["ratio"]["p99"]);
    targets.push((
        "wake-up p99 within 1.1x cyclictest p99".to_string(),
        r99 <= 1.1,
        format!("{r99:.2}x"),
    ));
    for h in &hops {
        let name = format!(
            "hop {} {} B within 1.2x raw at p50 and p99",
            h["strategy"].as_str().unwrap_or(""),
            h["payload_bytes"]
        );
        let (a, b) = (
            f(&h["one_way"]["ratio"]["p50"]),
            f(&h["one_way"]["ratio"]["p99"]),
        );
        targets.push((
            name,
            a <= 1.2 && b <= 1.2,
            format!("p50 {a:.2}x, p99 {b:.2}x"),
        ));
    }
    let step = |name: &str| f(&cmp["steps"][name]["p99_ns"]) / 1000.0;
    let c = step("controller step");
    targets.push((
        "controller step p99 <= 10 us".into(),
        c <= 10.0,
        format!("{c:.2} us"),
    ));
    let o = step("observer step (propagate + correct)");
    targets.push((
        "observer step p99 <= 20 us".into(),
        o <= 20.0,
        format!("{o:.2} us"),
    ));
    let p = step("plant step (RK4)");
    targets.push((
        "plant step p99 <= 20 us".into(),
        p <= 20.0,
        format!("{p:.2} us"),
    ));
    let allocs: u64 = cmp["steps"].as_object().map_or(0, |m| {
        m.values().filter_map(|v| v["allocations"].as_u64()).sum()
    });
    targets.push((
        "zero allocations per step".into(),
        allocs == 0,
        format!("{allocs} allocations"),
    ));

    let mut md = String::from("# bench all\n\n");
    md += &format!(
        "Machine: {ncpu} CPUs; real-time CPU {rt_cpu}; priority 80; {duration} s for jitter and loop.\n\n## Wake-up (1 ms interval)\n\n"
    );
    md += &jitter_table(&jit);
    md += "\n## One-way hop (round trip / 2)\n\n| strategy | payload | ours p50 (µs) | raw p50 | ratio | ours p99 | raw p99 | ratio |\n|---|---|---|---|---|---|---|---|\n";
    for h in &hops {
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
    for (name, met, val) in &targets {
        md += &format!(
            "| {name} | {} | {val} |\n",
            if *met { "yes" } else { "**no**" }
        );
    }
    std::fs::write(out.join("summary.md"), &md).map_err(|e| e.to_string())?;
    let summary = json!({
        "benchmark": "all",
        "jitter": jit,
        "hop": hops,
        "loop": lp,
        "compute": cmp,
        "targets": targets.iter().map(|(n, m, v)| json!({ "target": n, "met": m, "measured": v })).collect::<Vec<_>>(),
    });
    stats::write_json(&out.join("summary.json"), &summary).map_err(|e| e.to_string())?;
    println!("\n{md}");
    Ok(summary)
}

fn jitter_table(j: &serde_json::Value) -> String {
    let w = &j["wakeup"];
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
