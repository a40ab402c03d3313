//! The loop's limit: a minimal chain with the process set's shape, written directly on
//! iceoryx2's API. A plant thread publishes `JointState` k and waits for `TorqueCommand` k;
//! an observer process answers every state with a `PoseEstimate`; a controller process waits
//! for the state and the estimate of the same tick and answers with the torque. The same
//! samples, services paired with event services, strategy, pinning and priorities as an
//! `executive run`, and nothing else: no compute, no telemetry, no recording, no supervision.
//! In realtime the plant publishes on a 1 ms clock and measures the round trip (state k
//! published → torque k received); in lockstep it publishes the next state as soon as the
//! torque came, and the run's wall time is the chain's lockstep speed.

use crate::error::{BenchError, Waited};
use crate::{raw, stats};
use hdrhistogram::Histogram;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use runtime::clock::{self, Strategy};
use runtime::contract::{JointState, PoseEstimate, TorqueCommand, flags};
use runtime::driver::Mode;
use runtime::ipc::{IpcError, RunId};
use std::process::Command;
use std::time::Duration;

const JS: &str = "chain/joint_state";
const EST: &str = "chain/pose_estimate";
const TAU: &str = "chain/torque_command";
/// Subscribers per service: the observer and the controller both read the state.
const SUBSCRIBERS: usize = 2;
/// A peer that sees no state for this long takes the plant for gone.
const SILENCE_NS: u64 = 10_000_000_000;
/// How long the plant waits for the observer and the controller to connect.
const CONNECT_NS: u64 = 20_000_000_000;

/// One of the two processes the plant thread talks to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Observer,
    Controller,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Observer => "observer",
            Role::Controller => "controller",
        }
    }

    /// The process of the run it stands for.
    pub fn in_run(self) -> runtime::contract::Role {
        match self {
            Role::Observer => runtime::contract::Role::Observer,
            Role::Controller => runtime::contract::Role::Controller,
        }
    }

    pub fn parse(s: &str) -> Result<Self, BenchError> {
        match s {
            "observer" => Ok(Role::Observer),
            "controller" => Ok(Role::Controller),
            _ => Err(BenchError::Flag {
                flag: "--role",
                given: s.to_string(),
                why: "must be observer or controller".into(),
            }),
        }
    }
}

/// How a chain run is set up: as `executive run` sets up the process set.
#[derive(Clone, Debug)]
pub struct ChainOpts {
    pub mode: Mode,
    pub strategy: Strategy,
    /// Measured ticks (after the warm-up).
    pub ticks: u64,
    /// Ticks before the measured ones (realtime: the plant's warm-up).
    pub warmup_ticks: u64,
    pub period_ns: u64,
    /// The torque deadline (realtime).
    pub deadline_ns: u64,
    /// CPUs of plant, observer, controller (empty: not pinned).
    pub cpus: Vec<usize>,
    /// SCHED_FIFO priority of the plant; the observer and controller one and two below
    /// (0: SCHED_OTHER for all).
    pub priority: u8,
}

/// What a chain run measured.
pub struct ChainRun {
    /// State k published → torque k received, over the measured ticks (ns).
    pub round_trip: Histogram<u64>,
    /// Torques that did not come by the deadline (realtime).
    pub misses: u64,
    /// Wall time of the measured ticks (s).
    pub wall_s: f64,
}

/// A peer process (`bench chain-peer`): answers every state until the final one.
pub fn peer(
    run: &RunId,
    role: Role,
    mode: Mode,
    strategy: Strategy,
    cpu: Option<usize>,
    priority: u8,
) -> Result<(), BenchError> {
    for w in raw::set_up(mode, cpu, priority) {
        eprintln!("bench chain {}: warning: {w}", role.name());
    }
    let node = runtime::ipc::node(run, role.name())?;
    let joint_state = raw::input::<JointState>(&node, JS, SUBSCRIBERS)?;
    match role {
        Role::Observer => {
            let mut est = raw::out::<PoseEstimate>(&node, EST, SUBSCRIBERS)?;
            while let Some(k) = next_state(&joint_state, strategy)? {
                est.send(PoseEstimate {
                    seq: k,
                    publish_ns: clock::now_ns(),
                    ..Default::default()
                })?;
            }
        }
        Role::Controller => {
            let est = raw::input::<PoseEstimate>(&node, EST, SUBSCRIBERS)?;
            let mut tau = raw::out::<TorqueCommand>(&node, TAU, SUBSCRIBERS)?;
            // The tick of the newest estimate taken.
            let mut newest: Option<u64> = None;
            loop {
                if mode == Mode::Lockstep && !joint_state.has_sample()? {
                    // As the process set's controller in lockstep: the estimate of tick k
                    // comes after state k, so it sleeps until the estimate alone and finds
                    // the state there, one wake-up a tick; after 100 ms (the final state,
                    // which no estimate answers) the state's own wait takes over.
                    let until = clock::now_ns() + 100_000_000;
                    if let Some(s) = est.wait_for(strategy, until, false, |e| Some(e.seq))? {
                        newest = Some(s);
                    }
                }
                let Some(k) = next_state(&joint_state, strategy)? else {
                    break;
                };
                let until = clock::now_ns() + SILENCE_NS;
                if newest.is_none_or(|s| s < k) {
                    newest =
                        est.wait_for(strategy, until, false, |e| (e.seq >= k).then_some(e.seq))?;
                    if newest.is_none() {
                        return Err(BenchError::Silent {
                            waited_for: Waited::Estimate(k),
                            within_s: SILENCE_NS / 1_000_000_000,
                        });
                    }
                }
                tau.send(TorqueCommand {
                    seq: k,
                    publish_ns: clock::now_ns(),
                    ..Default::default()
                })?;
            }
        }
    }
    Ok(())
}

/// A peer's next state to answer, its tick; None at the plant's final state, which nobody
/// answers (as in the process set).
fn next_state(
    joint_state: &raw::In<JointState>,
    strategy: Strategy,
) -> Result<Option<u64>, BenchError> {
    let until = clock::now_ns() + SILENCE_NS;
    match joint_state.wait_for(strategy, until, false, |s| Some((s.seq, s.flags)))? {
        None => Err(BenchError::Silent {
            waited_for: Waited::JointState,
            within_s: SILENCE_NS / 1_000_000_000,
        }),
        Some((_, f)) if f & flags::FINAL != 0 => Ok(None),
        Some((k, _)) => Ok(Some(k)),
    }
}

/// The plant's side: waits for both peers, then publishes the ticks and times the answers.
fn plant(run: &RunId, opts: &ChainOpts) -> Result<ChainRun, BenchError> {
    let node = runtime::ipc::node(run, "plant")?;
    let mut joint_state = raw::out::<JointState>(&node, JS, SUBSCRIBERS)?;
    let tau = raw::input::<TorqueCommand>(&node, TAU, SUBSCRIBERS)?;
    let js_service = raw::pubsub::<JointState>(&node, JS, SUBSCRIBERS)?;
    let tau_service = raw::pubsub::<TorqueCommand>(&node, TAU, SUBSCRIBERS)?;
    let ready_by = clock::now_ns() + CONNECT_NS;
    while js_service.dynamic_config().number_of_subscribers() < 2
        || tau_service.dynamic_config().number_of_publishers() < 1
    {
        if clock::now_ns() > ready_by {
            return Err(BenchError::Silent {
                waited_for: Waited::Connection,
                within_s: CONNECT_NS / 1_000_000_000,
            });
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Let every port see every other, as the executive does before START.
    std::thread::sleep(Duration::from_millis(50));
    joint_state
        .tx
        .update_connections()
        .map_err(|e| IpcError::caused(JS, e))?;
    tau.rx
        .update_connections()
        .map_err(|e| IpcError::caused(TAU, e))?;
    let mut h = stats::histogram();
    let mut misses = 0;
    let n = opts.warmup_ticks + opts.ticks;
    let start = clock::now_ns() + 20_000_000;
    let clk = clock::PeriodicClock::new(start, opts.period_ns, 0);
    let mut measured_from = start;
    for k in 0..=n {
        if k == opts.warmup_ticks {
            measured_from = clock::now_ns();
        }
        if opts.mode == Mode::Realtime {
            clk.wait(k);
        }
        let t0 = clock::now_ns();
        joint_state.send(JointState {
            seq: k,
            publish_ns: t0,
            t_ns: k * opts.period_ns,
            flags: if k == n { flags::FINAL } else { 0 },
            ..Default::default()
        })?;
        if k == n {
            // The final state, answered by nobody: n round trips, as the plant's.
            break;
        }
        let until = match opts.mode {
            Mode::Realtime => t0 + opts.deadline_ns,
            Mode::Lockstep => t0 + SILENCE_NS,
        };
        let precise = opts.mode == Mode::Realtime;
        let got = tau.wait_for(opts.strategy, until, precise, |t| {
            (t.seq == k).then_some(())
        })?;
        let rt = clock::now_ns() - t0;
        let measured = k >= opts.warmup_ticks;
        match got {
            None if opts.mode == Mode::Lockstep => {
                return Err(BenchError::Silent {
                    waited_for: Waited::Torque(k),
                    within_s: SILENCE_NS / 1_000_000_000,
                });
            }
            None => misses += u64::from(measured),
            Some(_) if measured => {
                // As the plant counts: a torque seen after the deadline (the plant itself
                // woke late) is a miss too.
                h.saturating_record(rt.max(1));
                misses += u64::from(opts.mode == Mode::Realtime && rt > opts.deadline_ns);
            }
            Some(_) => {}
        }
    }
    Ok(ChainRun {
        round_trip: h,
        misses,
        wall_s: (clock::now_ns() - measured_from) as f64 * 1e-9,
    })
}

/// One chain run: the observer and controller as child processes (this binary,
/// `chain-peer`), the plant in a thread of this process, each set up as `executive run` sets
/// up its process.
pub fn measure(opts: &ChainOpts) -> Result<ChainRun, BenchError> {
    let run = RunId::fresh();
    let exe = std::env::current_exe().map_err(BenchError::Own)?;
    let realtime = opts.mode == Mode::Realtime && opts.priority > 0;
    let mut children = vec![];
    for (i, role) in [Role::Observer, Role::Controller].into_iter().enumerate() {
        let mut cmd = Command::new(&exe);
        cmd.arg("chain-peer")
            .args(["--run-id", run.as_str(), "--role", role.name()])
            .args(["--mode", &opts.mode.to_string()])
            .args(["--strategy", &opts.strategy.to_string()]);
        if realtime {
            let p = runtime::placement::priority_of(role.in_run(), opts.priority);
            cmd.args(["--priority", &p.to_string()]);
        }
        if let Some(c) = opts.cpus.get(i + 1) {
            cmd.args(["--cpu", &c.to_string()]);
        }
        match cmd.spawn() {
            Ok(c) => children.push(c),
            Err(e) => {
                for mut c in children {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                return Err(BenchError::start(format!("the chain's {}", role.name()))(e));
            }
        }
    }
    let result = std::thread::scope(|sc| {
        sc.spawn(|| {
            for w in raw::set_up(opts.mode, opts.cpus.first().copied(), opts.priority) {
                eprintln!("bench chain plant: warning: {w}");
            }
            plant(&run, opts)
        })
        .join()
        .unwrap_or_else(|_| Err(BenchError::Panicked("the chain's plant thread")))
    });
    let mut failed = vec![];
    for mut c in children {
        if result.is_err() {
            let _ = c.kill();
        }
        match c.wait() {
            Ok(s) if s.success() => {}
            Ok(s) => failed.push(s.to_string()),
            Err(e) => failed.push(e.to_string()),
        }
    }
    run.remove_files();
    let r = result?;
    if !failed.is_empty() {
        return Err(BenchError::Ended {
            what: "a chain peer".into(),
            status: failed.join(", "),
            said: String::new(),
        });
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_parse_and_bad_names_are_refused() {
        for r in [Role::Observer, Role::Controller] {
            assert_eq!(Role::parse(r.name()).unwrap(), r);
        }
        let e = Role::parse("plant").unwrap_err();
        assert!(
            matches!(e, BenchError::Flag { flag: "--role", ref given, .. } if given == "plant"),
            "{e}"
        );
        assert_eq!(
            e.to_string(),
            "--role plant: must be observer or controller"
        );
    }
}
