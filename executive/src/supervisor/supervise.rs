//! The supervision loop: wait until every process is ready, START, then every millisecond
//! record the topics, watch exits, heartbeats and writes, inject the process faults, and carry
//! out what the [`Policy`] decides, until the plant's final state and every exit.

use super::error::SupervisorError;
use super::launch::Launch;
use super::metrics;
use super::plan::RunKind;
use super::policy::Role;
use super::ports::{Ports, Recording, drain_all};
use super::process_loop::{ProcessLoop, Rules, Wire};
use super::recorder::Recorder;
use super::table::{Place, Processes, Table};
use crate::report;
use runtime::clock;
use runtime::contract::{self, Command, NodeState, NodeStatus, flags};
use runtime::driver::{self as rt, Mode};
use runtime::faults::{Acts, FaultKind};
use runtime::scenario::Scenario;
use std::io::Write;
use std::time::Duration;

type Node = iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>;

/// The longest gap between two reads of the status topic not taken for the executive's own
/// stall.
const OWN_STALL_NS: u64 = 100_000_000;

/// What the loop hears and says in a run: the executive's ports, the recording.
struct RunWire<'a, 'p> {
    scenario: &'a Scenario,
    node: &'a Node,
    ports: Ports<'p>,
    recording: Recording,
    stop_sent: bool,
}

impl Wire for RunWire<'_, '_> {
    fn statuses(&mut self) -> Result<Vec<NodeStatus>, SupervisorError> {
        Ok(self.ports.statuses()?)
    }

    fn send(&mut self, command: Command) -> Result<(), SupervisorError> {
        self.stop_sent |= command == Command::Stop;
        Ok(self.ports.send(command, 0)?)
    }

    fn tick(&self) -> Option<u64> {
        Some(self.recording.tick())
    }

    fn final_seen(&mut self, after_exit: bool) -> Result<bool, SupervisorError> {
        if after_exit {
            drain_all(&mut self.ports, &mut self.recording, self.scenario)?;
        }
        let seen = self
            .recording
            .recorder
            .last_joint_state
            .is_some_and(|j| j.flags & flags::FINAL != 0);
        let k = self.recording.tick();
        if seen && k < self.scenario.ticks && !self.stop_sent {
            self.recording.note(format!(
                "the plant ended the run at tick {k} of {} on its own (a signal to it?)",
                self.scenario.ticks
            ));
        }
        Ok(seen)
    }

    fn note(&mut self, text: String) {
        self.recording.note(text);
    }

    fn injected(&mut self, tick: u64, text: String) {
        self.recording.injected(tick, text);
    }

    fn stop_requested(&self) -> bool {
        rt::stop_requested()
    }

    fn dead_process(&mut self) {
        let c = self.node.try_cleanup_dead_nodes();
        if c.cleanups > 0 || c.failed_cleanups > 0 {
            self.recording.note(format!(
                "iceoryx2 resources of {} dead node(s) removed ({} failed)",
                c.cleanups, c.failed_cleanups
            ));
        }
    }
}

/// Every process must report READY within this long (s) of its start, or the run does not
/// start.
pub const READY_WITHIN_S: u64 = 20;
/// The run log is flushed (its chunk written out) at least this often (ns).
pub const FLUSH_EVERY_NS: u64 = 500_000_000;

/// Everything the executive keeps between the loop's cycles.
struct Supervision<'a, 'p> {
    kind: RunKind,
    scenario: &'a Scenario,
    launch: &'a Launch,
    table: &'a mut Processes,
    wire: RunWire<'a, 'p>,
    process_loop: ProcessLoop,
    last_flush: u64,
    /// When the status topic was last read: a longer gap is the executive's own stall.
    last_status_read: u64,
    /// The newest tick told to the plant as recorded (lockstep).
    told_recorded: u64,
    last_progress: u64,
    progress: bool,
    /// When the metrics text was last rendered.
    last_metrics: u64,
}

/// Supervises the run until its end and returns what was recorded.
#[allow(clippy::too_many_arguments)]
pub fn supervise(
    kind: RunKind,
    progress: bool,
    scenario: &Scenario,
    node: &Node,
    launch: &Launch,
    table: &mut Processes,
    ports: Ports<'_>,
    csv: Option<report::Trajectory>,
) -> Result<Recording, SupervisorError> {
    let now = clock::now_ns();
    let slots = table.len();
    let mut sup = Supervision {
        kind,
        scenario,
        launch,
        table,
        wire: RunWire {
            scenario,
            node,
            ports,
            recording: Recording {
                recorder: Recorder::new(scenario, kind.mode, csv),
                stopped_by_user: false,
                write_error: None,
                wall_s: 0.0,
                monitor: None,
                remote_restarts: 0,
            },
            stop_sent: false,
        },
        process_loop: ProcessLoop::new(
            &scenario.spec.supervision,
            Rules::of_run(&scenario.spec.supervision),
            slots,
            now,
        ),
        last_flush: now,
        last_status_read: now,
        told_recorded: 0,
        last_progress: 0,
        // The progress line rewrites itself with \r: only on a terminal, not in a log or a
        // pipe. SAFETY: isatty has no preconditions.
        progress: progress && unsafe { libc::isatty(2) } == 1,
        last_metrics: 0,
    };
    for slot in sup.table.slots() {
        let m = sup.table.member(slot);
        if m.place == Place::Remote {
            sup.wire.recording.note(format!(
                "the {} runs on another host: in its place here, this host's link (vfx-link) is supervised, and its status comes over the link",
                m.name
            ));
        }
    }
    // A run that cannot start is stopped in order: every process waiting for START gets STOP
    // (and exits by itself) rather than being killed when the reaping times out.
    let start_ns = match sup.start() {
        Ok(t) => t,
        Err(e) => {
            let _ = sup.wire.ports.send(Command::Stop, 0);
            return Err(e);
        }
    };
    // Lockstep starts on START at once (realtime at start_ns): its wall time runs from here.
    let wall_from = match kind.mode {
        Mode::Lockstep => clock::now_ns(),
        Mode::Realtime => start_ns,
    };
    sup.schedule_faults();
    sup.process_loop.beats_from(clock::now_ns());
    sup.last_flush = clock::now_ns();
    sup.last_status_read = sup.last_flush;
    while !sup.cycle()? {
        std::thread::sleep(Duration::from_millis(1));
    }
    sup.wire.recording.stopped_by_user = sup.process_loop.user_stopped();
    sup.wire.recording.remote_restarts = sup.process_loop.remote_restarts().into();
    let end = sup.process_loop.final_at().unwrap_or_else(clock::now_ns);
    sup.wire.recording.wall_s = end.saturating_sub(wall_from) as f64 * 1e-9;
    // Whatever is still in the buffers.
    std::thread::sleep(Duration::from_millis(20));
    drain_all(&mut sup.wire.ports, &mut sup.wire.recording, scenario)?;
    // The final figures, with the last samples.
    sup.last_metrics = 0;
    sup.metrics();
    let dropped = sup.wire.ports.viewer.live_dropped();
    if dropped > 0 {
        sup.wire.recording.note(format!(
            "the live view dropped {dropped} messages (its queue was full; the run log has them all)"
        ));
    }
    for _ in sup.wire.ports.statuses()? {}
    if sup.progress {
        let _ = writeln!(std::io::stderr());
    }
    Ok(sup.wire.recording)
}

impl Supervision<'_, '_> {
    /// Waits until every node is alive, its ports made and connected; sends START with the
    /// time of tick 0 and returns it.
    fn start(&mut self) -> Result<u64, SupervisorError> {
        let p = &mut self.wire.ports;
        let mut ready = [false; 3];
        let t_ready = clock::now_ns() + READY_WITHIN_S * 1_000_000_000;
        while !ready.iter().all(|r| *r) {
            if let Some((slot, code)) = self.table.next_exit() {
                return Err(SupervisorError::ExitedBeforeStart {
                    role: self.table.member(slot).role,
                    code,
                });
            }
            if rt::stop_requested() {
                return Err(SupervisorError::InterruptedBeforeStart);
            }
            if clock::now_ns() > t_ready {
                return Err(SupervisorError::NotReady {
                    ready,
                    within_s: 20,
                });
            }
            for x in [
                p.own.joint_state.update_connections(),
                p.own.pe.update_connections(),
                p.own.status.update_connections(),
                p.own.control.update_connections(),
            ] {
                x?;
            }
            for st in p.statuses()? {
                if st.contract_version != contract::CONTRACT_VERSION {
                    return Err(SupervisorError::ContractMismatch {
                        role: Role::try_from(st.role).ok(),
                        theirs: st.contract_version,
                        ours: contract::CONTRACT_VERSION,
                    });
                }
                if let Ok(r) = Role::try_from(st.role) {
                    ready[r.index()] |= st.state == NodeState::Ready.code();
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        // Let every port see every other (they update their connections while ready).
        std::thread::sleep(Duration::from_millis(50));
        for x in [
            p.own.joint_state.update_connections(),
            p.own.cf.update_connections(),
            p.own.pe.update_connections(),
            p.own.tc.update_connections(),
            p.own.tel.update_connections(),
            p.own.gt.update_connections(),
        ] {
            x?;
        }
        let start_ns = clock::now_ns() + 20_000_000;
        p.send(Command::Start, start_ns)?;
        let (kind, s) = (self.kind, self.scenario);
        let _ = writeln!(
            std::io::stderr(),
            "executive: run {} started: {} {} ticks, {} strategy, on failure {}, output {}",
            self.launch.run_id,
            kind.mode,
            s.ticks,
            kind.strategy,
            s.spec.supervision.on_failure,
            self.launch.out.display()
        );
        Ok(start_ns)
    }

    /// Kill and stall faults wait for their tick; data faults act in the plant's camera or
    /// the controller, and are listed now.
    fn schedule_faults(&mut self) {
        let (s, h) = (self.scenario, self.scenario.period_s);
        for f in &s.spec.faults {
            if f.kind.acts() == Acts::Supervisor {
                self.process_loop.schedule(f.tick(h), f.clone());
                continue;
            }
            if f.kind == FaultKind::LateTorque && self.kind.mode == Mode::Lockstep {
                self.wire.recording.injected(
                    f.tick(h),
                    format!(
                        "not injected: late-torque at {} s (lockstep has no deadlines to miss)",
                        f.at_s
                    ),
                );
                continue;
            }
            self.wire.recording.injected(
                f.tick(h),
                format!(
                    "injected: {} at {} s (in the {} process)",
                    f.kind.name(),
                    f.at_s,
                    f.kind.acts().place()
                ),
            );
        }
    }

    /// One cycle: the recording, the plant told what is recorded, the outputs' writes,
    /// then the process loop's cycle; true when the run is over.
    fn cycle(&mut self) -> Result<bool, SupervisorError> {
        drain_all(
            &mut self.wire.ports,
            &mut self.wire.recording,
            self.scenario,
        )?;
        self.tell_recorded()?;
        let now = clock::now_ns();
        self.check_writes(now)?;
        if now - self.last_flush > FLUSH_EVERY_NS {
            self.wire.ports.log.flush();
            // A process that joined since (a restart) gets the last command (a STOP, say)
            // from the control topic's history.
            self.wire.ports.own.control.update_connections()?;
            self.last_flush = now;
        }
        self.own_stall(now);
        if self.process_loop.cycle(self.table, &mut self.wire, now)? {
            return Ok(true);
        }
        self.progress_line();
        self.metrics();
        Ok(false)
    }

    /// Renders the metrics text for `--metrics`, ten times a second.
    fn metrics(&mut self) {
        let Some(m) = self.wire.ports.metrics else {
            return;
        };
        let now = clock::now_ns();
        if self.last_metrics != 0 && now - self.last_metrics < metrics::EVERY_NS {
            return;
        }
        self.last_metrics = now;
        let r = &self.wire.recording.recorder;
        let restarts = Role::ALL.map(|role| self.table.restarts_of(role));
        let mode = self.kind.mode.to_string();
        let text = metrics::render(&metrics::Snapshot {
            run_id: &self.launch.run_id,
            mode: &mode,
            scenario: &self.scenario.spec.name,
            figures: r.figures(self.scenario),
            restarts,
            topics: self
                .wire
                .ports
                .log
                .topics
                .iter()
                .map(|t| (t.topic, t.recorded, t.missing))
                .collect(),
            paths: r.live.all(),
        });
        m.publish(text);
    }

    /// Lockstep: tells the plant the newest tick recorded, so that it does not run more than
    /// [`contract::RECORDER_SLACK`] ticks ahead of the recording (a stalled executive then
    /// slows the run instead of losing samples). Realtime cannot wait, and is not told.
    fn tell_recorded(&mut self) -> Result<(), SupervisorError> {
        let tick = self.wire.recording.tick();
        if self.kind.mode != Mode::Lockstep || tick <= self.told_recorded {
            return Ok(());
        }
        self.told_recorded = tick;
        self.wire.ports.own.recorded.publish(&contract::Recorded {
            seq: tick,
            publish_ns: clock::now_ns(),
            tick,
            sample: 0,
        })?;
        Ok(())
    }

    /// A gap between two reads of the status topic (1 ms apart) longer than
    /// [`OWN_STALL_NS`] is the executive's own stall (the machine did not schedule it, or it
    /// was stopped): the heartbeats that came meanwhile may have been pushed out of the
    /// topic's buffer by newer ones, so the processes' silence clocks do not count the gap. A
    /// process really silent is still found once it is as quiet after the gap as it may be.
    fn own_stall(&mut self, now: u64) {
        let gap = now.saturating_sub(self.last_status_read);
        self.last_status_read = now;
        if gap <= OWN_STALL_NS {
            return;
        }
        self.process_loop.moved_on(gap, now);
        self.wire.recording.note(format!(
            "the executive itself did not run for {} ms at tick {}; heartbeat clocks moved on by as much",
            gap / 1_000_000,
            self.wire.recording.tick()
        ));
    }

    /// The first failed write of the run log or trajectory.csv stops the run in order.
    fn check_writes(&mut self, now: u64) -> Result<(), SupervisorError> {
        let rec = &mut self.wire.recording;
        if rec.write_error.is_some() {
            return Ok(());
        }
        let failed = self
            .wire
            .ports
            .log
            .error()
            .map(|e| format!("run log: {e}"))
            .or_else(|| {
                rec.recorder
                    .csv_error
                    .as_ref()
                    .map(|e| format!("trajectory.csv: {}", crate::runlog::describe_io(e)))
            });
        if let Some(e) = failed {
            // A run that cannot be recorded stops now, the robot in its safe stop.
            let _ = writeln!(
                std::io::stderr(),
                "executive: {e}: orderly stop at tick {}",
                rec.tick()
            );
            rec.note(format!("{e}: write failed; orderly stop"));
            rec.write_error = Some(e);
            self.process_loop
                .write_failed(self.table, &mut self.wire, now)?;
        }
        Ok(())
    }

    fn progress_line(&mut self) {
        if !self.progress || clock::now_ns() - self.last_progress <= 1_000_000_000 {
            return;
        }
        self.last_progress = clock::now_ns();
        let (k, s) = (self.wire.recording.tick(), self.scenario);
        let _ = write!(
            std::io::stderr(),
            "\r  t = {:7.2} s of {:.2} s  ({:3.0} %)   ",
            k as f64 * s.period_s,
            s.spec.duration_s,
            100.0 * k as f64 / s.ticks.max(1) as f64
        );
    }
}
