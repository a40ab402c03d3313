//! The supervision loop: wait until every process is ready, START, then every millisecond
//! record the topics, watch exits, heartbeats and writes, inject the process faults, and carry
//! out what the [`Policy`] decides, until the plant's final state and every exit.

use super::children::Children;
use super::error::SupervisorError;
use super::launch::Launch;
use super::metrics;
use super::options::RunOpts;
use super::policy::{Decision, Happened, Policy, Role};
use super::ports::{Ports, Recording, drain_all};
use super::recorder::Recorder;
use crate::report;
use runtime::clock;
use runtime::contract::{self, Command, NodeState, flags};
use runtime::driver::{self as rt, Mode};
use runtime::faults::{Acts, FaultKind, FaultSpec};
use runtime::scenario::Scenario;
use std::io::Write;
use std::time::Duration;

type Node = iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>;

/// The longest gap between two reads of the status topic not taken for the executive's own
/// stall.
const OWN_STALL_NS: u64 = 100_000_000;

/// Everything the loop keeps between its cycles.
struct Supervision<'a, 'p> {
    o: &'a RunOpts,
    s: &'a Scenario,
    node: &'a Node,
    launch: &'a Launch,
    ch: &'a mut Children,
    p: Ports<'p>,
    rec: Recording,
    policy: Policy,
    stop_sent: bool,
    stop_at: Option<u64>,
    final_at: Option<u64>,
    /// Kill and stall faults not sent yet, by tick; stalled processes to continue, by time.
    pending: Vec<(u64, FaultSpec)>,
    to_continue: Vec<(u64, usize)>,
    last_beat: [u64; 3],
    silent: [bool; 3],
    /// A restarted process, until it reports RUNNING: when it was started.
    rejoining: [Option<u64>; 3],
    /// The process on another host: the pid its newest status gave (a new one is a restart
    /// there, by its agent's policy).
    remote_pid: Option<u32>,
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
pub fn supervise(
    o: &RunOpts,
    s: &Scenario,
    node: &Node,
    launch: &Launch,
    ch: &mut Children,
    p: Ports<'_>,
    csv: Option<report::Trajectory>,
) -> Result<Recording, SupervisorError> {
    let now = clock::now_ns();
    let mut sup = Supervision {
        o,
        s,
        node,
        launch,
        ch,
        p,
        rec: Recording {
            r: Recorder::new(s, o.mode, csv),
            stopped_by_user: false,
            write_error: None,
            wall_s: 0.0,
            monitor: None,
            remote_restarts: 0,
        },
        policy: Policy::new(&s.spec.supervision),
        stop_sent: false,
        stop_at: None,
        final_at: None,
        pending: vec![],
        to_continue: vec![],
        last_beat: [now; 3],
        silent: [false; 3],
        rejoining: [None; 3],
        remote_pid: None,
        last_flush: now,
        last_status_read: now,
        told_recorded: 0,
        last_progress: 0,
        // The progress line rewrites itself with \r: only on a terminal, not in a log or a
        // pipe. SAFETY: isatty has no preconditions.
        progress: !o.quiet && unsafe { libc::isatty(2) } == 1,
        last_metrics: 0,
    };
    if let Some((i, _, _)) = &launch.remote {
        sup.rec.note(format!(
            "the {} runs on another host: in its place here, this host's link (vfx-link) is supervised, and its status comes over the link",
            Role::ALL[*i].name()
        ));
    }
    // A run that cannot start is stopped in order: every process waiting for START gets STOP
    // (and exits by itself) rather than being killed when the reaping times out.
    let start_ns = match sup.start() {
        Ok(t) => t,
        Err(e) => {
            let _ = sup.p.send(Command::Stop, 0);
            return Err(e);
        }
    };
    // Lockstep starts on START at once (realtime at start_ns): its wall time runs from here.
    let wall_from = match o.mode {
        Mode::Lockstep => clock::now_ns(),
        Mode::Realtime => start_ns,
    };
    sup.schedule_faults();
    sup.last_beat = [clock::now_ns(); 3];
    sup.last_flush = clock::now_ns();
    sup.last_status_read = sup.last_flush;
    while !sup.cycle()? {
        std::thread::sleep(Duration::from_millis(1));
    }
    sup.rec.stopped_by_user = sup.policy.user_stopped();
    let end = sup.final_at.unwrap_or_else(clock::now_ns);
    sup.rec.wall_s = end.saturating_sub(wall_from) as f64 * 1e-9;
    // Whatever is still in the buffers.
    std::thread::sleep(Duration::from_millis(20));
    drain_all(&mut sup.p, &mut sup.rec, s)?;
    // The final figures, with the last samples.
    sup.last_metrics = 0;
    sup.metrics();
    let dropped = sup.p.viewer.live_dropped();
    if dropped > 0 {
        sup.rec.note(format!(
            "the live view dropped {dropped} messages (its queue was full; the run log has them all)"
        ));
    }
    for _ in sup.p.statuses()? {}
    if sup.progress {
        let _ = writeln!(std::io::stderr());
    }
    Ok(sup.rec)
}

impl Supervision<'_, '_> {
    /// Waits until every node is alive, its ports made and connected; sends START with the
    /// time of tick 0 and returns it.
    fn start(&mut self) -> Result<u64, SupervisorError> {
        let p = &mut self.p;
        let mut ready = [false; 3];
        let t_ready = clock::now_ns() + 20_000_000_000;
        while !ready.iter().all(|r| *r) {
            if let Some((i, code)) = self.ch.next_exit() {
                return Err(SupervisorError::ExitedBeforeStart {
                    role: Role::ALL[i],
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
                p.own.js.update_connections(),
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
            p.own.js.update_connections(),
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
        let (o, s) = (self.o, self.s);
        let _ = writeln!(
            std::io::stderr(),
            "executive: run {} started: {} {} ticks, {} strategy, on failure {}, output {}",
            self.launch.run_id,
            o.mode,
            s.ticks,
            o.strategy,
            s.spec.supervision.on_failure,
            self.launch.out.display()
        );
        Ok(start_ns)
    }

    /// Kill and stall faults wait for their tick; data faults act in the plant's camera or
    /// the controller, and are listed now.
    fn schedule_faults(&mut self) {
        let (s, h) = (self.s, self.s.period_s);
        for f in &s.spec.faults {
            if f.kind.acts() == Acts::Supervisor {
                self.pending.push((f.tick(h), f.clone()));
                continue;
            }
            if f.kind == FaultKind::LateTorque && self.o.mode == Mode::Lockstep {
                self.rec.injected(
                    f.tick(h),
                    format!(
                        "not injected: late-torque at {} s (lockstep has no deadlines to miss)",
                        f.at_s
                    ),
                );
                continue;
            }
            self.rec.injected(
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

    /// Sends STOP if the policy decided it.
    fn carry_out_stop(&mut self, d: &Decision) -> Result<(), SupervisorError> {
        if let Decision::StopInOrder { .. } = d {
            self.p.send(Command::Stop, 0)?;
            self.stop_sent = true;
        }
        Ok(())
    }

    /// One cycle of the loop; true when the run is over.
    fn cycle(&mut self) -> Result<bool, SupervisorError> {
        drain_all(&mut self.p, &mut self.rec, self.s)?;
        self.tell_recorded()?;
        let now = clock::now_ns();
        self.check_writes()?;
        self.user_stop()?;
        if now - self.last_flush > 500_000_000 {
            self.p.log.flush();
            // A process that joined since (a restart) gets the last command (a STOP, say)
            // from the control topic's history.
            self.p
                .own
                .control
                .update_connections()
                .map_err(|e| e.to_string())?;
            self.last_flush = now;
        }
        if self.stop_grace_is_over(now) {
            return Ok(true);
        }
        self.own_stall(now);
        self.statuses(now)?;
        self.silences(now);
        self.inject(now);
        self.check_final();
        self.exits(now)?;
        if self.ch.all_handled() {
            return Ok(true);
        }
        // After the final state, give the others a moment to flush; then stop them.
        if self
            .final_at
            .is_some_and(|t| clock::now_ns() - t > 3_000_000_000)
        {
            self.rec
                .note("a process did not exit within 3 s of the final state".into());
            self.ch.signal_all(libc::SIGCONT);
            self.ch.signal_all(libc::SIGTERM);
            return Ok(true);
        }
        self.progress_line();
        self.metrics();
        Ok(false)
    }

    /// Renders the metrics text for `--metrics`, ten times a second.
    fn metrics(&mut self) {
        let Some(m) = self.p.metrics else {
            return;
        };
        let now = clock::now_ns();
        if self.last_metrics != 0 && now - self.last_metrics < metrics::EVERY_NS {
            return;
        }
        self.last_metrics = now;
        let r = &self.rec.r;
        let restarts = [0, 1, 2].map(|i| self.ch.restarts_of(i));
        let mode = self.o.mode.to_string();
        let text = metrics::render(&metrics::Snapshot {
            run_id: &self.launch.run_id,
            mode: &mode,
            scenario: &self.s.spec.name,
            tick: r.tick(),
            ticks: self.s.ticks,
            period_s: self.s.period_s,
            torque_misses: r.flagged_misses,
            safe_stop: r.last_js.is_some_and(|j| j.flags & flags::SAFE_STOP != 0),
            safe_stop_entered: r.safe_stop_entered,
            restarts,
            topics: self
                .p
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
        let tick = self.rec.tick();
        if self.o.mode != Mode::Lockstep || tick <= self.told_recorded {
            return Ok(());
        }
        self.told_recorded = tick;
        self.p.own.recorded.publish(&contract::Recorded {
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
        for b in &mut self.last_beat {
            *b = b.saturating_add(gap).min(now);
        }
        self.rec.note(format!(
            "the executive itself did not run for {} ms at tick {}; heartbeat clocks moved on by as much",
            gap / 1_000_000,
            self.rec.tick()
        ));
    }

    /// The first failed write of the run log or trajectory.csv stops the run in order.
    fn check_writes(&mut self) -> Result<(), SupervisorError> {
        if self.rec.write_error.is_some() {
            return Ok(());
        }
        let failed = self
            .p
            .log
            .error()
            .map(|e| format!("run log: {e}"))
            .or_else(|| {
                self.rec
                    .r
                    .csv_error
                    .as_ref()
                    .map(|e| format!("trajectory.csv: {}", crate::runlog::describe_io(e)))
            });
        if let Some(e) = failed {
            // A run that cannot be recorded stops now, the robot in its safe stop.
            let _ = writeln!(
                std::io::stderr(),
                "executive: {e}: orderly stop at tick {}",
                self.rec.tick()
            );
            self.rec.note(format!("{e}: write failed; orderly stop"));
            self.rec.write_error = Some(e);
            let d = self
                .policy
                .decide(&Happened::WriteFailed, self.ch.restarts());
            self.carry_out_stop(&d)?;
        }
        Ok(())
    }

    /// After a STOP the processes have the plant's hold and 3 s more to exit; then SIGTERM.
    fn stop_grace_is_over(&mut self, now: u64) -> bool {
        let grace = (u64::from(self.s.spec.supervision.stop_hold_ms) + 3000) * 1_000_000;
        if self.stop_sent && self.stop_at.is_none() {
            self.stop_at = Some(now);
        }
        if self.stop_at.is_some_and(|t| now - t > grace) && self.final_at.is_none() {
            self.rec.note(format!(
                "processes still running {} ms after the STOP: SIGTERM",
                grace / 1_000_000
            ));
            self.ch.signal_all(libc::SIGCONT);
            self.ch.signal_all(libc::SIGTERM);
            return true;
        }
        false
    }

    /// Whose process slot `i` is, for the report: a role that runs on another host is
    /// represented here by this host's link, which is what a signal to the slot reaches and
    /// what its heartbeat comes through.
    fn who(&self, i: usize) -> String {
        let name = Role::ALL[i].name();
        if self.launch.is_remote(i) {
            format!("{name} (on the other host, through this host's link)")
        } else {
            name.to_string()
        }
    }

    /// Heartbeats: a silent process that is back, a restarted one that reports RUNNING.
    fn statuses(&mut self, now: u64) -> Result<(), SupervisorError> {
        for st in self.p.statuses()? {
            let Ok(role) = Role::try_from(st.role) else {
                continue;
            };
            let i = role.index();
            // Only the current incarnation counts (a process on another host has its pid
            // there: its link here stands in for it).
            let remote = self.launch.is_remote(i);
            if !self.ch.alive(i) || (!remote && st.pid != self.ch.pid(i)) {
                continue;
            }
            if remote {
                self.remote_incarnation(i, &st);
            }
            if self.silent[i] {
                let resume = self
                    .policy
                    .decide(&Happened::Back { role }, self.ch.restarts())
                    == Decision::Resume;
                self.rec.note(format!(
                    "{} heartbeat back after {} ms{}",
                    self.who(i),
                    (now - self.last_beat[i]) / 1_000_000,
                    if resume {
                        "; RESUME sent to the plant"
                    } else {
                        ""
                    }
                ));
                if resume {
                    self.p.send(Command::Resume, 0)?;
                }
                self.silent[i] = false;
            }
            self.last_beat[i] = now;
            if let Some(t0) = self.rejoining[i].filter(|_| st.state == NodeState::Running.code()) {
                self.rejoining[i] = None;
                let resume = self
                    .policy
                    .decide(&Happened::Rejoined { role }, self.ch.restarts())
                    == Decision::Resume;
                self.rec.note(format!(
                    "{} rejoined at tick {} ({} ms after its restart){}",
                    role.name(),
                    st.tick,
                    (now - t0) / 1_000_000,
                    if resume {
                        "; RESUME sent to the plant"
                    } else {
                        ", but the run is stopping"
                    }
                ));
                if resume {
                    self.p.send(Command::Resume, 0)?;
                }
            }
        }
        Ok(())
    }

    /// A status of the process on another host: a pid other than the one before is that
    /// process started again there (its agent applies the restart policy); noted, counted.
    fn remote_incarnation(&mut self, i: usize, st: &contract::NodeStatus) {
        if let Some(before) = self.remote_pid.filter(|p| *p != st.pid) {
            self.rec.remote_restarts += 1;
            self.rec.note(format!(
                "{} started again on the other host by its agent (pid {before}, now {}; \
                 restart {} there)",
                Role::ALL[i].name(),
                st.pid,
                self.rec.remote_restarts
            ));
        }
        self.remote_pid = Some(st.pid);
    }

    /// A process that is alive but silent is reported, and past `hung_after_ms` killed: then
    /// it is a dead process like any other.
    fn silences(&mut self, now: u64) {
        let sv = &self.s.spec.supervision;
        let beat_timeout = u64::from(sv.heartbeat_timeout_ms) * 1_000_000;
        let hung_after = u64::from(sv.hung_after_ms) * 1_000_000;
        for (i, role) in Role::ALL.into_iter().enumerate() {
            if !self.ch.alive(i) || self.final_at.is_some() {
                continue;
            }
            let quiet = now.saturating_sub(self.last_beat[i]);
            if !self.silent[i] && quiet > beat_timeout {
                self.silent[i] = true;
                self.policy
                    .decide(&Happened::Silent { role }, self.ch.restarts());
                self.rec.note(format!(
                    "{} missed its heartbeats for {} ms at tick {} (hung?)",
                    self.who(i),
                    sv.heartbeat_timeout_ms,
                    self.rec.tick()
                ));
            }
            if quiet > hung_after {
                if let Decision::Kill(role) = self
                    .policy
                    .decide(&Happened::Hung { role }, self.ch.restarts())
                {
                    let remote = self.launch.is_remote(role.index());
                    self.rec.note(format!(
                        "{} silent for {} ms: declared hung, {}",
                        self.who(role.index()),
                        sv.hung_after_ms,
                        if remote {
                            "nothing of it came over the link: SIGKILL sent to this host's link (the other \
                             host, or the network to it, is gone or stalled)"
                        } else {
                            "sent SIGKILL"
                        }
                    ));
                    self.ch.signal(role.index(), libc::SIGKILL);
                    self.ch.signal(role.index(), libc::SIGCONT);
                }
                self.last_beat[i] = now;
            }
        }
    }

    /// Kill and stall faults whose tick the plant has reached; stalls whose time is up.
    fn inject(&mut self, now: u64) {
        let tick = self.rec.tick();
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|(t, _)| tick >= *t);
        self.pending = later;
        for (_, f) in due {
            let name = f.process.clone().unwrap_or_default();
            let Some(i) = Role::from_name(&name).map(Role::index) else {
                continue;
            };
            if !self.ch.alive(i) {
                self.rec
                    .injected(tick, format!("not injected: {name} is not running"));
                continue;
            }
            let who = self.who(i);
            if f.kind == FaultKind::Kill {
                self.ch.signal(i, libc::SIGKILL);
                self.rec
                    .injected(tick, format!("injected: SIGKILL to {who} at tick {tick}"));
            } else {
                self.ch.signal(i, libc::SIGSTOP);
                self.rec.injected(
                    tick,
                    format!(
                        "injected: {who} stopped (SIGSTOP) for {} s at tick {tick}",
                        f.duration_s
                    ),
                );
                self.to_continue
                    .push((now + (f.duration_s * 1e9) as u64, i));
            }
        }
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.to_continue)
            .into_iter()
            .partition(|(t, _)| now >= *t);
        self.to_continue = later;
        for (_, i) in due {
            self.ch.signal(i, libc::SIGCONT);
            let who = self.who(i);
            self.rec
                .note(format!("injected: {who} continued (SIGCONT)"));
        }
    }

    /// The plant's final state: the run is ending.
    fn check_final(&mut self) {
        if self.final_at.is_some()
            || self
                .rec
                .r
                .last_js
                .is_none_or(|j| j.flags & flags::FINAL == 0)
        {
            return;
        }
        self.final_at = Some(clock::now_ns());
        self.policy.decide(&Happened::Final, self.ch.restarts());
        let k = self.rec.tick();
        if k < self.s.ticks && !self.stop_sent {
            self.rec.note(format!(
                "the plant ended the run at tick {k} of {} on its own (a signal to it?)",
                self.s.ticks
            ));
        }
    }

    /// The user's stop (a signal to the executive, or Ctrl-C to the whole group, which the
    /// children also get) comes before anything it caused: no restart or resume after it.
    fn user_stop(&mut self) -> Result<(), SupervisorError> {
        if rt::stop_requested() && !self.stop_sent && !self.policy.user_stopped() {
            self.rec.note("stopped by the user (SIGINT/SIGTERM)".into());
            let d = self.policy.decide(&Happened::UserStop, self.ch.restarts());
            self.carry_out_stop(&d)?;
        }
        Ok(())
    }

    /// Every exit, once: noted, the dead node's iceoryx2 resources released, then what the
    /// policy decides (a restart, or an orderly stop of the rest).
    fn exits(&mut self, now: u64) -> Result<(), SupervisorError> {
        while let Some((i, code)) = self.ch.next_exit() {
            // A child that exited on the group's Ctrl-C can be reaped before the cycle's first
            // look at the signal saw it; the signal reached the executive before that exit
            // did (its handler has run by the time waitpid returns), so looking again here
            // makes the exit the stop's, never a failure to restart.
            self.user_stop()?;
            if code == 0 && self.final_at.is_none() {
                // A process that saw the final state may exit before the recorder here has
                // read it (behind on a loaded machine): what is there is read first, or a
                // normal end would be taken for a failure (a restart, an orderly stop).
                drain_all(&mut self.p, &mut self.rec, self.s)?;
                self.check_final();
            }
            if code == 0 && self.final_at.is_some() {
                continue;
            }
            let role = Role::ALL[i];
            let name = role.name();
            let how = if code < 0 {
                format!("was killed by signal {}", -code)
            } else {
                format!("exited with code {code}")
            };
            let remote = self.launch.is_remote(i);
            self.rec
                .note(format!("{name} {how} at tick {}", self.rec.tick()));
            if remote && code == runtime::placement::LINK_SILENT {
                self.rec.note(format!(
                    "{}: this host's link heard nothing from the other host for {} s (no beat, \
                     no sample): that host, or the network to it, is gone",
                    self.who(i),
                    runtime::placement::LINK_SILENCE_S
                ));
            }
            self.to_continue.retain(|(_, j)| *j != i);
            self.rejoining[i] = None;
            // What the dead node held in iceoryx2 (its ports, its node entry) is released
            // now, so that a new incarnation finds its place.
            let c = self.node.try_cleanup_dead_nodes();
            if c.cleanups > 0 || c.failed_cleanups > 0 {
                self.rec.note(format!(
                    "iceoryx2 resources of {} dead node(s) removed ({} failed)",
                    c.cleanups, c.failed_cleanups
                ));
            }
            match self
                .policy
                .decide(&Happened::Exited { role, code }, self.ch.restarts())
            {
                Decision::Restart(role) => self.restart(role, now)?,
                Decision::StopInOrder { why } => {
                    // Orderly stop of the rest: the plant goes to its safe stop.
                    self.rec.note(format!("{why}: orderly stop of the rest"));
                    self.p.send(Command::Stop, 0)?;
                    self.stop_sent = true;
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn restart(&mut self, role: Role, now: u64) -> Result<(), SupervisorError> {
        let (i, name) = (role.index(), role.name());
        match self.launch.spawn(i, true) {
            Ok(child) => {
                self.ch.replace(i, child);
                self.rejoining[i] = Some(now);
                self.last_beat[i] = now;
                self.silent[i] = false;
                self.rec.note(format!(
                    "restart policy: {name} started again (restart {} of {})",
                    self.ch.restarts(),
                    self.s.spec.supervision.max_restarts
                ));
            }
            Err(e) => {
                self.rec
                    .note(format!("restarting {name} failed: {e}; orderly stop"));
                let d = self
                    .policy
                    .decide(&Happened::RestartFailed { role }, self.ch.restarts());
                self.carry_out_stop(&d)?;
            }
        }
        Ok(())
    }

    fn progress_line(&mut self) {
        if !self.progress || clock::now_ns() - self.last_progress <= 1_000_000_000 {
            return;
        }
        self.last_progress = clock::now_ns();
        let (k, s) = (self.rec.tick(), self.s);
        let _ = write!(
            std::io::stderr(),
            "\r  t = {:7.2} s of {:.2} s  ({:3.0} %)   ",
            k as f64 * s.period_s,
            s.spec.duration_s,
            100.0 * k as f64 / s.ticks.max(1) as f64
        );
    }
}
