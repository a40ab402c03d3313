//! `bench lockstep`: how fast lockstep runs a scenario (simulated time over wall time), next to
//! the in-process loop (`bench sim`'s, the same steps without processes) and to the minimal
//! lockstep chain on iceoryx2 ([`chain`], the same hops without compute or recording), in
//! alternating rounds.

use crate::chain::{self, ChainOpts};
use crate::error::BenchError;
use crate::sim;
use runtime::clock::Strategy;
use runtime::driver::Mode;
use runtime::monitor::PathId;
use runtime::scenario::Scenario;
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

pub struct LockstepOpts<'a> {
    pub scenario: &'a Path,
    /// Simulated seconds per round.
    pub duration_s: f64,
    pub strategy: String,
    pub rounds: usize,
}

/// Simulated and wall seconds, summed over the rounds.
#[derive(Clone, Copy, Debug, Default)]
struct Speed {
    sim_s: f64,
    wall_s: f64,
}

impl Speed {
    fn add(&mut self, sim_s: f64, wall_s: f64) {
        self.sim_s += sim_s;
        self.wall_s += wall_s;
    }

    fn ratio(&self) -> f64 {
        self.sim_s / self.wall_s
    }

    fn json(&self) -> Value {
        json!({ "sim_s": self.sim_s, "wall_s": self.wall_s, "sim_to_wall": self.ratio() })
    }
}

/// What one lockstep `executive run` reported: simulated and wall seconds, and the seconds
/// its plant, observer and controller spent in their steps (each step's mean × its count).
struct OursRound {
    sim_s: f64,
    wall_s: f64,
    steps_s: f64,
}

/// The steps whose time is the compute of a lockstep tick.
const STEPS: [PathId; 3] = [
    PathId::PlantStep,
    PathId::ObserverStep,
    PathId::ControllerStep,
];

fn ours_round(opts: &LockstepOpts<'_>, run_dir: &Path) -> Result<OursRound, BenchError> {
    let d = opts.duration_s.to_string();
    let args = [
        "--mode",
        "lockstep",
        "--strategy",
        &opts.strategy,
        "--duration",
        &d,
    ];
    let report = crate::loop_bench::executive_run(opts.scenario, &args, run_dir)?;
    let wall = report["wall_time_s"]
        .as_f64()
        .ok_or_else(|| BenchError::NoFigure {
            what: "wall_time_s in the lockstep run's report".into(),
        })?;
    let mut steps_s = 0.0;
    for step in STEPS {
        let d = &report["deadlines"][step.name()];
        match (d["mean_ns"].as_f64(), d["samples"].as_f64()) {
            (Some(mean), Some(n)) => steps_s += mean * n * 1e-9,
            _ => {
                return Err(BenchError::NoFigure {
                    what: format!("deadlines.{} in the lockstep run's report", step.name()),
                });
            }
        }
    }
    Ok(OursRound {
        sim_s: report["duration_s"].as_f64().unwrap_or(opts.duration_s),
        wall_s: wall,
        steps_s,
    })
}

pub fn run(opts: &LockstepOpts<'_>, out: &Path) -> Result<Value, BenchError> {
    crate::error::out_dir(out)?;
    crate::loop_bench::check_rounds(opts.duration_s, opts.rounds)?;
    let s = Scenario::load(opts.scenario)
        .and_then(|s| s.with_duration(opts.duration_s))
        .map_err(BenchError::scenario(opts.scenario))?;
    let strategy = Strategy::parse(&opts.strategy)?;
    let period_ns = (s.period_s * 1e9).round() as u64;
    let copts = ChainOpts {
        mode: Mode::Lockstep,
        strategy,
        ticks: s.ticks,
        warmup_ticks: 0,
        period_ns,
        deadline_ns: 0,
        // As `executive run --mode lockstep --cpus auto`: the three on the last CPU,
        // SCHED_OTHER.
        cpus: runtime::cpus::auto(Mode::Lockstep),
        priority: 0,
    };
    let (mut ours, mut raw, mut inproc) = (Speed::default(), Speed::default(), Speed::default());
    // The raw chain's wall time plus the time our three processes spent in their steps in
    // the same rounds: what a tick would cost with the hops and the compute and nothing else.
    let mut raw_plus_steps = Speed::default();
    let mut answered = 0;
    for i in 0..opts.rounds {
        let r = ours_round(opts, &out.join("lockstep_run"))?;
        ours.add(r.sim_s, r.wall_s);
        let c = chain::measure(&copts).map_err(BenchError::round("chain", i))?;
        raw.add(s.ticks as f64 * s.period_s, c.wall_s);
        raw_plus_steps.add(s.ticks as f64 * s.period_s, c.wall_s + r.steps_s);
        answered += c.round_trip.len();
        let t0 = Instant::now();
        let r = sim::run(&s);
        inproc.add(s.ticks as f64 * s.period_s, t0.elapsed().as_secs_f64());
        drop(r);
    }
    let per_tick = |r: f64| s.period_s * 1e6 / r;
    let t = format!(
        "lockstep, {} × {} s of {}, {} strategy (simulated / wall time):\n\
         | loop | × real time | µs per tick |\n|---|---|---|\n\
         | in-process (bench sim) | {:.1} | {:.1} |\n\
         | raw lockstep chain | {:.1} | {:.1} |\n\
         | raw chain + our steps (their means) | {:.1} | {:.1} |\n\
         | executive run --mode lockstep | {:.1} | {:.1} |\n\
         ours against the raw chain: {:.2}× its wall time per tick; \
         against the raw chain + our steps: {:.2}×\n",
        opts.rounds,
        opts.duration_s,
        opts.scenario.display(),
        opts.strategy,
        inproc.ratio(),
        per_tick(inproc.ratio()),
        raw.ratio(),
        per_tick(raw.ratio()),
        raw_plus_steps.ratio(),
        per_tick(raw_plus_steps.ratio()),
        ours.ratio(),
        per_tick(ours.ratio()),
        raw.ratio() / ours.ratio(),
        raw_plus_steps.ratio() / ours.ratio(),
    );
    let summary = json!({
        "benchmark": "lockstep",
        "scenario": opts.scenario.display().to_string(),
        "strategy": opts.strategy,
        "rounds": opts.rounds,
        "duration_s": opts.duration_s,
        "in_process": inproc.json(),
        "raw_chain": raw.json(),
        "raw_chain_ticks_answered": answered,
        "ticks_per_round": s.ticks,
        "ours": ours.json(),
        "ours_wall_over_raw_chain": raw.ratio() / ours.ratio(),
        "raw_chain_plus_steps": raw_plus_steps.json(),
        "ours_wall_over_raw_chain_plus_steps": raw_plus_steps.ratio() / ours.ratio(),
    });
    crate::stats::write_json(&out.join("lockstep.json"), &summary)?;
    crate::stats::write_markdown(
        &out.join("lockstep.md"),
        "bench lockstep",
        &crate::stats::printed(&t),
    )?;
    print!("{t}");
    Ok(summary)
}
