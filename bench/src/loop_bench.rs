//! `bench loop`: the whole process set in realtime through the executive, in alternating
//! rounds with a minimal chain of the same shape written directly on iceoryx2 ([`chain`]):
//! the torque round trip (state k published → torque k received) of ours against the chain's,
//! and against the chain plus the observer's and controller's measured steps; every deadline
//! path's percentiles and misses, and the share of the period each stage takes.

use crate::chain::{self, ChainOpts};
use crate::error::BenchError;
use crate::stats::{self, Comparison, Percentiles};
use hdrhistogram::Histogram;
use runtime::clock::Strategy;
use runtime::driver::Mode;
use runtime::monitor::PathId;
use runtime::scenario::Scenario;
use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

pub struct LoopOpts<'a> {
    pub scenario: &'a Path,
    pub duration_s: f64,
    pub strategy: String,
    pub priority: u8,
    /// Rounds of each (ours, then the chain), the duration split evenly among them.
    pub rounds: usize,
}

/// One `executive run SCENARIO ARGS --quiet --out RUN_DIR`; its report. A run that failed its
/// checks (exit 1: not converged in a short round, say) still measured its paths; any other
/// exit is an error.
pub fn executive_run(scenario: &Path, args: &[&str], run_dir: &Path) -> Result<Value, BenchError> {
    let exe = std::env::current_exe()
        .map_err(BenchError::Own)?
        .with_file_name("executive");
    let _ = std::fs::remove_dir_all(run_dir);
    let status = Command::new(&exe)
        .arg("run")
        .arg(scenario)
        .args(args)
        .arg("--quiet")
        .arg("--out")
        .arg(run_dir)
        .stdout(std::process::Stdio::null())
        .status()
        .map_err(BenchError::start(format!(
            "{} (build the workspace)",
            exe.display()
        )))?;
    if !matches!(status.code(), Some(0 | 1)) {
        return Err(BenchError::Ended {
            what: format!("executive run {} {}", scenario.display(), args.join(" ")),
            status: status.to_string(),
            said: String::new(),
        });
    }
    std::fs::read_to_string(run_dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| BenchError::NoFigure {
            what: format!("report.json from the run ({status})"),
        })
}

/// `--duration` and `--rounds` of an alternating benchmark, checked.
pub fn check_rounds(duration_s: f64, rounds: usize) -> Result<(), BenchError> {
    if !(duration_s > 0.0) {
        return Err(BenchError::Flag {
            flag: "--duration",
            given: duration_s.to_string(),
            why: "must be positive".into(),
        });
    }
    if rounds == 0 {
        return Err(BenchError::Flag {
            flag: "--rounds",
            given: rounds.to_string(),
            why: "must be at least 1".into(),
        });
    }
    Ok(())
}

/// One realtime round of ours.
fn ours_round(opts: &LoopOpts<'_>, duration_s: f64, run_dir: &Path) -> Result<Value, BenchError> {
    let (d, p) = (duration_s.to_string(), opts.priority.to_string());
    let args = [
        "--mode",
        "realtime",
        "--duration",
        &d,
        "--strategy",
        &opts.strategy,
        "--priority",
        &p,
    ];
    executive_run(opts.scenario, &args, run_dir)
}

/// Adds a node's path counts (`<node>.<path>.counts.csv`) of a run to `h`.
fn add_counts(
    h: &mut Histogram<u64>,
    run_dir: &Path,
    node: &str,
    path: PathId,
) -> Result<(), BenchError> {
    let file = run_dir.join(format!("{node}.{}.counts.csv", path.name()));
    stats::add_counts_file(h, &file)
}

/// Percentile by percentile, the chain's round trip plus the two steps: the loop's limit
/// with our compute in it.
fn plus(a: Percentiles, b: Percentiles, c: Percentiles) -> Percentiles {
    Percentiles {
        samples: a.samples,
        p50: a.p50 + b.p50 + c.p50,
        p90: a.p90 + b.p90 + c.p90,
        p99: a.p99 + b.p99 + c.p99,
        p999: a.p999 + b.p999 + c.p999,
        max: a.max + b.max + c.max,
    }
}

/// What the alternating rounds measured: ours and the chain, merged over every round.
struct Rounds {
    ours: Histogram<u64>,
    raw: Histogram<u64>,
    obs_step: Histogram<u64>,
    ctrl_step: Histogram<u64>,
    ours_misses: u64,
    raw_misses: u64,
    /// The last round's report of ours.
    report: Value,
}

/// The chain set up as `executive run` sets up the process set in realtime, with as many
/// measured ticks as a round of ours has after its warm-up.
fn chain_opts(
    opts: &LoopOpts<'_>,
    scenario: &Scenario,
    round_s: f64,
) -> Result<ChainOpts, BenchError> {
    let period_ns = (scenario.period_s * 1e9).round() as u64;
    let warmup_ticks = scenario.warmup_ticks();
    Ok(ChainOpts {
        mode: Mode::Realtime,
        strategy: Strategy::parse(&opts.strategy)?,
        ticks: ((round_s / scenario.period_s).round() as u64).saturating_sub(warmup_ticks),
        warmup_ticks,
        period_ns,
        deadline_ns: u64::from(scenario.spec.deadlines.torque_us) * 1000,
        cpus: runtime::cpus::auto(Mode::Realtime),
        priority: opts.priority,
    })
}

/// `rounds` rounds of ours, each followed by one of the chain.
fn measure_rounds(
    opts: &LoopOpts<'_>,
    copts: &ChainOpts,
    round_s: f64,
    run_dir: &Path,
) -> Result<Rounds, BenchError> {
    let mut r = Rounds {
        ours: stats::histogram(),
        raw: stats::histogram(),
        obs_step: stats::histogram(),
        ctrl_step: stats::histogram(),
        ours_misses: 0,
        raw_misses: 0,
        report: Value::Null,
    };
    for i in 0..opts.rounds {
        r.report = ours_round(opts, round_s, run_dir)?;
        add_counts(&mut r.ours, run_dir, "plant", PathId::TorqueRoundTrip)?;
        add_counts(&mut r.obs_step, run_dir, "observer", PathId::ObserverStep)?;
        add_counts(
            &mut r.ctrl_step,
            run_dir,
            "controller",
            PathId::ControllerStep,
        )?;
        r.ours_misses += r.report["deadlines"][PathId::TorqueRoundTrip.name()]["misses"]
            .as_u64()
            .unwrap_or(0);
        let c = chain::measure(copts).map_err(BenchError::round("chain", i))?;
        r.raw.add(&c.round_trip)?;
        r.raw_misses += c.misses;
    }
    Ok(r)
}

/// cyclictest on the plant's CPU for `duration_s`, at the same priority and period (None
/// when nothing is pinned), and its line for the table.
fn machine_wakeup(
    copts: &ChainOpts,
    duration_s: f64,
    priority: u8,
) -> (Option<Result<Histogram<u64>, BenchError>>, String) {
    let cyc = copts.cpus.first().map(|&cpu| {
        crate::jitter::cyclictest(&crate::jitter::JitterOpts {
            interval_us: copts.period_ns / 1000,
            duration_s: duration_s.max(1.0),
            priority,
            cpu,
        })
    });
    let line = match &cyc {
        Some(Ok(h)) => {
            let p = Percentiles::of(h);
            format!(
                "cyclictest on the plant's CPU ({duration_s:.0} s, same priority): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs\n",
                p.p50 as f64 / 1e3,
                p.p99 as f64 / 1e3,
                p.max as f64 / 1e3
            )
        }
        Some(Err(e)) => format!("cyclictest: {e}\n"),
        None => String::new(),
    };
    (cyc, line)
}

/// Each stage's share of the period in a run's deadlines: as JSON, and the table's line.
fn stage_shares(deadlines: &Value, period_ns: f64) -> (Value, String) {
    let q = |path: PathId, k: &str| deadlines[path.name()][k].as_f64().unwrap_or(f64::NAN);
    let share = |ns: f64| 100.0 * ns / period_ns;
    // The hops: what the round trip spends outside the observer's and controller's steps.
    let hops = |k: &str| {
        q(PathId::TorqueRoundTrip, k) - q(PathId::ObserverStep, k) - q(PathId::ControllerStep, k)
    };
    let stages = json!({
        "plant_step": { "p50_pct": share(q(PathId::PlantStep, "p50_ns")), "p99_pct": share(q(PathId::PlantStep, "p99_ns")) },
        "observer_step": { "p50_pct": share(q(PathId::ObserverStep, "p50_ns")), "p99_pct": share(q(PathId::ObserverStep, "p99_ns")) },
        "controller_step": { "p50_pct": share(q(PathId::ControllerStep, "p50_ns")), "p99_pct": share(q(PathId::ControllerStep, "p99_ns")) },
        "hops_and_waits": { "p50_pct": share(hops("p50_ns")), "note": "round trip minus observer and controller steps, at the median" },
        "round_trip": { "p50_pct": share(q(PathId::TorqueRoundTrip, "p50_ns")), "p99_pct": share(q(PathId::TorqueRoundTrip, "p99_ns")) },
    });
    let line = format!(
        "\nshare of the period at p50: plant step {:.1} %, observer step {:.1} %, controller step {:.1} %, hops and waits {:.1} % (round trip {:.1} %)\n",
        share(q(PathId::PlantStep, "p50_ns")),
        share(q(PathId::ObserverStep, "p50_ns")),
        share(q(PathId::ControllerStep, "p50_ns")),
        share(hops("p50_ns")),
        share(q(PathId::TorqueRoundTrip, "p50_ns"))
    );
    (stages, line)
}

/// loop.svg: both round trips over every round, the last round's other paths.
fn plot(out: &Path, run_dir: &Path, rounds: &Rounds) -> Result<(), BenchError> {
    let mut lines = vec![];
    for (node, path) in [
        ("plant", PathId::PlantWakeupLateness),
        ("controller", PathId::ControllerStep),
        ("observer", PathId::ObserverStep),
    ] {
        if let Ok(text) =
            std::fs::read_to_string(run_dir.join(format!("{node}.{}.hgrm", path.name())))
        {
            lines.push((path.name(), stats::percentile_points_hgrm(&text)));
        }
    }
    lines.push((
        "torque round trip, all rounds",
        stats::percentile_points(&rounds.ours),
    ));
    lines.push((
        "raw chain round trip, all rounds",
        stats::percentile_points(&rounds.raw),
    ));
    crate::error::write(
        &out.join("loop.svg"),
        stats::percentile_svg_points("The process set at 1 kHz", &lines),
    )
}

pub fn run(opts: &LoopOpts<'_>, out: &Path) -> Result<Value, BenchError> {
    check_rounds(opts.duration_s, opts.rounds)?;
    crate::error::out_dir(out)?;
    let s = Scenario::load(opts.scenario).map_err(BenchError::scenario(opts.scenario))?;
    let round_s = opts.duration_s / opts.rounds as f64;
    let copts = chain_opts(opts, &s, round_s)?;
    let run_dir = out.join("loop_run");
    let r = measure_rounds(opts, &copts, round_s, &run_dir)?;
    // The machine's wake-up on the plant's CPU in the same invocation, for the misses.
    let (cyc, cyc_line) = machine_wakeup(&copts, round_s, opts.priority);
    let d = &r.report["deadlines"];
    let (stages, shares) = stage_shares(d, copts.period_ns as f64);
    plot(out, &run_dir, &r)?;
    let ours = Percentiles::of(&r.ours);
    let cmps = [
        Comparison {
            name: "torque round trip".into(),
            ours,
            limit: Percentiles::of(&r.raw),
            limit_name: "raw chain".into(),
        },
        Comparison {
            name: "torque round trip".into(),
            ours,
            limit: plus(
                Percentiles::of(&r.raw),
                Percentiles::of(&r.obs_step),
                Percentiles::of(&r.ctrl_step),
            ),
            limit_name: "raw chain + steps".into(),
        },
    ];
    let t = format!(
        "{} rounds of {round_s:.1} s each, alternating; misses: ours {}, raw chain {}\n{cyc_line}{}\nthe last round's process set:\n{}{shares}",
        opts.rounds,
        r.ours_misses,
        r.raw_misses,
        stats::table(&cmps),
        executive::report::deadline_table(d),
    );
    stats::write_hgrm(out, "round_trip_ours", &r.ours)?;
    stats::write_hgrm(out, "round_trip_raw_chain", &r.raw)?;
    let report = &r.report;
    let summary = json!({
        "benchmark": "loop",
        "rounds": opts.rounds,
        "round_s": round_s,
        "round_trip": cmps[0].json(),
        "round_trip_vs_chain_plus_steps": cmps[1].json(),
        "misses": { "ours": r.ours_misses, "raw_chain": r.raw_misses },
        "cyclictest": match &cyc {
            Some(Ok(h)) => Percentiles::of(h).json(),
            Some(Err(e)) => json!({ "error": e.to_string() }),
            None => Value::Null,
        },
        "scenario": report["scenario"],
        "duration_s": opts.duration_s,
        "strategy": opts.strategy,
        "passed": report["passed"],
        "converged": report["converged"],
        "deadlines": d,
        "stages": stages,
        "realtime": report["nodes"]["plant"]["realtime"],
    });
    stats::write_json(&out.join("loop.json"), &summary)?;
    stats::write_markdown(&out.join("loop.md"), "bench loop", &stats::printed(&t))?;
    print!("{t}");
    Ok(summary)
}
