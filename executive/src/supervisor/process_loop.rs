//! The supervision loop, one for every table: the executive's three processes (one of them
//! perhaps on another host, through this host's link), an agent's process and link, a
//! watch's link, a replay's observer and controller. Each cycle it watches exits, heartbeats
//! and the user's stop, injects the process faults, and carries out what the [`Policy`]
//! decides, until every exit is handled or a grace runs out. What it hears and says besides
//! the processes (statuses, STOP and RESUME, the notes) goes through a [`Wire`].

use super::error::SupervisorError;
use super::policy::{Decision, Happened, Policy};
use super::table::{Place, SlotId, Table};
use runtime::contract::{Command, NodeState, NodeStatus, Role};
use runtime::faults::{FaultKind, FaultSpec};
use runtime::placement::{LINK_SILENCE_S, LINK_SILENT};
use runtime::scenario::SupervisionSpec;
use std::time::Duration;

/// The wire of a table whose processes' statuses are watched elsewhere (the agent's, whose
/// run the other host's executive watches over the link) or not at all (a watch's): it hears
/// no status, sends nothing, keeps its notes, and an orderly stop is SIGTERM.
/// After a STOP, what still runs `stop_hold_ms` plus this long (s) later gets SIGTERM (this
/// long after the plant's final state, when there is one).
pub const END_GRACE_S: u64 = 3;

/// What the loop hears and says besides the process table.
pub trait Wire {
    /// The processes' statuses that came since the last call.
    fn statuses(&mut self) -> Result<Vec<NodeStatus>, SupervisorError>;
    /// A run-control command to every process (only with [`StopBy::Command`], and RESUME).
    fn send(&mut self, command: Command) -> Result<(), SupervisorError>;
    /// The run's newest tick, where this host sees the run's ticks.
    fn tick(&self) -> Option<u64>;
    /// Whether the run's final state has come; `after_exit`: a process has just exited 0
    /// (what has come is read first, to take that exit for the normal end it may be).
    fn final_seen(&mut self, after_exit: bool) -> Result<bool, SupervisorError>;
    fn note(&mut self, text: String);
    /// A fault injected (or not) at a tick.
    fn injected(&mut self, tick: u64, text: String);
    /// SIGINT or SIGTERM reached this process.
    fn stop_requested(&self) -> bool;
    /// A process died: what its node held in iceoryx2 is released, so that a new
    /// incarnation finds its place.
    fn dead_process(&mut self) {}
}

pub struct QuietWire {
    pub notes: Vec<String>,
    /// Whether a process's clean exit is the run's end (the agent's: its process ends cleanly
    /// only on the run's end or a STOP, both from the other host).
    pub exit_is_final: bool,
}

impl Wire for QuietWire {
    fn statuses(&mut self) -> Result<Vec<NodeStatus>, SupervisorError> {
        Ok(vec![])
    }

    fn send(&mut self, _: Command) -> Result<(), SupervisorError> {
        Ok(())
    }

    fn tick(&self) -> Option<u64> {
        None
    }

    fn final_seen(&mut self, after_exit: bool) -> Result<bool, SupervisorError> {
        Ok(after_exit && self.exit_is_final)
    }

    fn note(&mut self, text: String) {
        self.notes.push(text);
    }

    fn injected(&mut self, _: u64, text: String) {
        self.notes.push(text);
    }

    fn stop_requested(&self) -> bool {
        runtime::driver::stop_requested()
    }
}

/// How an orderly stop reaches the processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopBy {
    /// STOP on the run-control topic: the controller stops, the plant holds the robot in
    /// its safe stop, then ends the run.
    Command,
    /// SIGTERM to each slot in the table's order (a table whose run is stopped from another
    /// host, or that has no run-control topic of its own).
    Signal,
}

/// The heartbeat limits: silent past `timeout` is reported, past `hung_after` killed.
#[derive(Clone, Copy, Debug)]
pub struct Heartbeats {
    pub timeout: Duration,
    pub hung_after: Duration,
}

/// What a table's loop watches and how it stops.
#[derive(Clone, Copy, Debug)]
pub struct Rules {
    /// None: the processes' statuses are not watched here.
    pub heartbeats: Option<Heartbeats>,
    pub stop_by: StopBy,
    /// After a STOP, how long the processes have before SIGTERM.
    pub stop_grace: Duration,
    /// After the run's final state, how long the processes have to exit before SIGTERM.
    pub final_grace: Duration,
}

impl Rules {
    /// The executive's: every heartbeat watched, STOP on the run-control topic; after a STOP
    /// the plant's hold and 3 s more, after the final state 3 s.
    pub fn of_run(spec: &SupervisionSpec) -> Self {
        Self {
            heartbeats: Some(Heartbeats {
                timeout: Duration::from_millis(spec.heartbeat_timeout_ms.into()),
                hung_after: Duration::from_millis(spec.hung_after_ms.into()),
            }),
            stop_by: StopBy::Command,
            stop_grace: Duration::from_millis(u64::from(spec.stop_hold_ms))
                + Duration::from_secs(END_GRACE_S),
            final_grace: Duration::from_secs(END_GRACE_S),
        }
    }

    /// A table of this host's link and the processes it carries for (an agent, a watch):
    /// no heartbeats here, stopped by SIGTERM, 5 s for the rest once the run's end came.
    pub fn of_link() -> Self {
        Self {
            heartbeats: None,
            stop_by: StopBy::Signal,
            stop_grace: Duration::from_secs(5),
            final_grace: Duration::from_secs(5),
        }
    }
}

/// What the loop keeps of one slot.
#[derive(Clone, Debug, Default)]
struct SlotState {
    last_beat: u64,
    silent: bool,
    /// A restarted process, until it reports RUNNING: when it was started.
    rejoining: Option<u64>,
    /// A process on another host: the pid its newest status gave (a new one is a restart
    /// there, by its agent's policy).
    remote_pid: Option<u32>,
    /// Exits taken for failures (not at the run's end).
    failures: u32,
}

/// The loop's state between its cycles.
pub struct ProcessLoop {
    policy: Policy,
    rules: Rules,
    slots: Vec<SlotState>,
    stop_sent: bool,
    stop_at: Option<u64>,
    final_at: Option<u64>,
    /// Kill and stall faults not sent yet, by tick; stalled slots to continue, by time.
    pending: Vec<(u64, FaultSpec)>,
    to_continue: Vec<(u64, SlotId)>,
    remote_restarts: u32,
}

impl ProcessLoop {
    pub fn new(spec: &SupervisionSpec, rules: Rules, slots: usize, now: u64) -> Self {
        Self {
            policy: Policy::new(spec),
            rules,
            slots: vec![
                SlotState {
                    last_beat: now,
                    ..SlotState::default()
                };
                slots
            ],
            stop_sent: false,
            stop_at: None,
            final_at: None,
            pending: vec![],
            to_continue: vec![],
            remote_restarts: 0,
        }
    }

    /// A kill or stall fault, sent once the run reaches `tick`.
    pub fn schedule(&mut self, tick: u64, fault: FaultSpec) {
        self.pending.push((tick, fault));
    }

    /// Every heartbeat clock starts again now (the run has started).
    pub fn beats_from(&mut self, now: u64) {
        for s in &mut self.slots {
            s.last_beat = now;
        }
    }

    /// This process did not run for `gap` (the machine did not schedule it, or it was
    /// stopped): the heartbeats that came meanwhile may be lost, so the silence clocks move
    /// on by as much. A process really silent is still found once it is as quiet after.
    pub fn moved_on(&mut self, gap: u64, now: u64) {
        for s in &mut self.slots {
            s.last_beat = s.last_beat.saturating_add(gap).min(now);
        }
    }

    pub fn final_at(&self) -> Option<u64> {
        self.final_at
    }

    pub fn user_stopped(&self) -> bool {
        self.policy.user_stopped()
    }

    /// Restarts made on the other host by its agent, seen from the statuses' pids.
    pub fn remote_restarts(&self) -> u32 {
        self.remote_restarts
    }

    /// Exits of the slot taken for failures (not at the run's end).
    pub fn failures(&self, slot: SlotId) -> u32 {
        self.slots[slot.0].failures
    }

    /// An output could not be written: the run stops in order.
    pub fn write_failed<T: Table, W: Wire>(
        &mut self,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        let d = self.policy.decide(&Happened::WriteFailed, t.restarts());
        self.carry_out_stop(&d, t, wire, now)
    }

    /// The run's end from outside the loop (a replay driven to its last tick): an orderly
    /// stop, then cycles until every exit is handled or a grace ran out.
    pub fn finish<T: Table, W: Wire>(
        &mut self,
        t: &mut T,
        wire: &mut W,
        now: impl Fn() -> u64,
    ) -> Result<(), SupervisorError> {
        let d = self.policy.decide(&Happened::Final, t.restarts());
        debug_assert!(matches!(d, Decision::Nothing { .. }));
        self.final_at = Some(now());
        self.stop(t, wire, now())?;
        while !self.cycle(t, wire, now())? {
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }

    /// One cycle of the loop; true when the run is over here.
    pub fn cycle<T: Table, W: Wire>(
        &mut self,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<bool, SupervisorError> {
        self.user_stop(t, wire, now)?;
        if self.stop_grace_is_over(t, wire, now) {
            return Ok(true);
        }
        self.statuses(t, wire, now)?;
        self.silences(t, wire, now);
        self.inject(t, wire, now);
        self.check_final(t, wire, false, now)?;
        self.exits(t, wire, now)?;
        if t.all_handled() {
            return Ok(true);
        }
        // After the final state, give the others a moment to flush; then stop them.
        if self
            .final_at
            .is_some_and(|f| now.saturating_sub(f) > self.rules.final_grace.as_nanos() as u64)
        {
            wire.note(format!(
                "a process did not exit within {} s of the final state",
                self.rules.final_grace.as_secs()
            ));
            terminate(t);
            return Ok(true);
        }
        Ok(false)
    }

    /// The orderly stop, as the rules deliver it.
    fn stop<T: Table, W: Wire>(
        &mut self,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        match self.rules.stop_by {
            StopBy::Command => wire.send(Command::Stop)?,
            StopBy::Signal => terminate(t),
        }
        self.stop_sent = true;
        self.stop_at.get_or_insert(now);
        Ok(())
    }

    fn carry_out_stop<T: Table, W: Wire>(
        &mut self,
        decision: &Decision,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        if let Decision::StopInOrder { .. } = decision {
            self.stop(t, wire, now)?;
        }
        Ok(())
    }

    /// The user's stop (a signal to this process, or Ctrl-C to the whole group, which the
    /// children also get) comes before anything it caused: no restart or resume after it.
    fn user_stop<T: Table, W: Wire>(
        &mut self,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        if wire.stop_requested() && !self.stop_sent && !self.policy.user_stopped() {
            wire.note("stopped by the user (SIGINT/SIGTERM)".into());
            let d = self.policy.decide(&Happened::UserStop, t.restarts());
            self.carry_out_stop(&d, t, wire, now)?;
        }
        Ok(())
    }

    /// After a STOP the processes have the stop's grace to exit; then SIGTERM.
    fn stop_grace_is_over<T: Table, W: Wire>(&mut self, t: &mut T, wire: &mut W, now: u64) -> bool {
        let grace = self.rules.stop_grace.as_nanos() as u64;
        if self.stop_at.is_some_and(|s| now.saturating_sub(s) > grace) && self.final_at.is_none() {
            wire.note(format!(
                "processes still running {} ms after the STOP: SIGTERM",
                grace / 1_000_000
            ));
            terminate(t);
            return true;
        }
        false
    }

    /// Heartbeats: a silent process that is back, a restarted one that reports RUNNING.
    fn statuses<T: Table, W: Wire>(
        &mut self,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        if self.rules.heartbeats.is_none() {
            return Ok(());
        }
        for st in wire.statuses()? {
            let Some(slot) = Role::try_from(st.role).ok().and_then(|r| t.of_role(r)) else {
                continue;
            };
            let m = t.member(slot);
            // Only the current incarnation counts (a process on another host has its pid
            // there: its link here stands in for it).
            let remote = m.place == Place::Remote;
            if !t.alive(slot) || (!remote && st.pid != t.pid(slot)) {
                continue;
            }
            if remote {
                self.remote_incarnation(slot, &st, t, wire);
            }
            let role = m.role;
            if self.slots[slot.0].silent {
                let resume =
                    self.policy.decide(&Happened::Back { role }, t.restarts()) == Decision::Resume;
                wire.note(format!(
                    "{} heartbeat back after {} ms{}",
                    m.who(),
                    now.saturating_sub(self.slots[slot.0].last_beat) / 1_000_000,
                    if resume {
                        "; RESUME sent to the plant"
                    } else {
                        ""
                    }
                ));
                if resume {
                    wire.send(Command::Resume)?;
                }
                self.slots[slot.0].silent = false;
            }
            self.slots[slot.0].last_beat = now;
            let running = st.state == NodeState::Running.code();
            if let Some(t0) = self.slots[slot.0].rejoining.filter(|_| running) {
                self.slots[slot.0].rejoining = None;
                let resume = self
                    .policy
                    .decide(&Happened::Rejoined { role }, t.restarts())
                    == Decision::Resume;
                wire.note(format!(
                    "{} rejoined at tick {} ({} ms after its restart){}",
                    m.name,
                    st.tick,
                    now.saturating_sub(t0) / 1_000_000,
                    if resume {
                        "; RESUME sent to the plant"
                    } else {
                        ", but the run is stopping"
                    }
                ));
                if resume {
                    wire.send(Command::Resume)?;
                }
            }
        }
        Ok(())
    }

    /// A status of the process on another host: a pid other than the one before is that
    /// process started again there (its agent applies the restart policy); noted, counted.
    fn remote_incarnation<T: Table, W: Wire>(
        &mut self,
        slot: SlotId,
        status: &NodeStatus,
        t: &T,
        wire: &mut W,
    ) {
        let s = &mut self.slots[slot.0];
        if let Some(before) = s.remote_pid.filter(|p| *p != status.pid) {
            self.remote_restarts += 1;
            wire.note(format!(
                "{} started again on the other host by its agent (pid {before}, now {}; \
                 restart {} there)",
                t.member(slot).name,
                status.pid,
                self.remote_restarts
            ));
        }
        s.remote_pid = Some(status.pid);
    }

    /// A process that is alive but silent is reported, and past `hung_after` killed: then
    /// it is a dead process like any other.
    fn silences<T: Table, W: Wire>(&mut self, t: &mut T, wire: &mut W, now: u64) {
        let Some(h) = self.rules.heartbeats else {
            return;
        };
        let (timeout, hung_after) = (h.timeout.as_nanos() as u64, h.hung_after.as_nanos() as u64);
        for slot in t.slots().collect::<Vec<_>>() {
            let m = t.member(slot);
            if !t.alive(slot) || self.final_at.is_some() || m.place == Place::Link {
                continue;
            }
            let role = m.role;
            let quiet = now.saturating_sub(self.slots[slot.0].last_beat);
            if !self.slots[slot.0].silent && quiet > timeout {
                self.slots[slot.0].silent = true;
                self.policy.decide(&Happened::Silent { role }, t.restarts());
                wire.note(format!(
                    "{} missed its heartbeats for {} ms at tick {} (hung?)",
                    m.who(),
                    timeout / 1_000_000,
                    wire.tick().unwrap_or(0)
                ));
            }
            if quiet > hung_after {
                if let Decision::Kill(_) =
                    self.policy.decide(&Happened::Hung { role }, t.restarts())
                {
                    wire.note(format!(
                        "{} silent for {} ms: declared hung, {}",
                        m.who(),
                        hung_after / 1_000_000,
                        if m.place == Place::Remote {
                            "nothing of it came over the link: SIGKILL sent to this host's link (the other \
                             host, or the network to it, is gone or stalled)"
                        } else {
                            "sent SIGKILL"
                        }
                    ));
                    t.signal(slot, libc::SIGKILL);
                    t.signal(slot, libc::SIGCONT);
                }
                self.slots[slot.0].last_beat = now;
            }
        }
    }

    /// Kill and stall faults whose tick the run has reached; stalls whose time is up.
    fn inject<T: Table, W: Wire>(&mut self, t: &mut T, wire: &mut W, now: u64) {
        let tick = wire.tick().unwrap_or(0);
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|(at, _)| tick >= *at);
        self.pending = later;
        for (_, f) in due {
            let name = f.process.clone().unwrap_or_default();
            let Some(slot) = Role::from_name(&name).and_then(|r| t.of_role(r)) else {
                continue;
            };
            if !t.alive(slot) {
                wire.injected(tick, format!("not injected: {name} is not running"));
                continue;
            }
            let who = t.member(slot).who();
            if f.kind == FaultKind::Kill {
                t.signal(slot, libc::SIGKILL);
                wire.injected(tick, format!("injected: SIGKILL to {who} at tick {tick}"));
            } else {
                t.signal(slot, libc::SIGSTOP);
                wire.injected(
                    tick,
                    format!(
                        "injected: {who} stopped (SIGSTOP) for {} s at tick {tick}",
                        f.duration_s
                    ),
                );
                self.to_continue
                    .push((now + (f.duration_s * 1e9) as u64, slot));
            }
        }
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.to_continue)
            .into_iter()
            .partition(|(at, _)| now >= *at);
        self.to_continue = later;
        for (_, slot) in due {
            t.signal(slot, libc::SIGCONT);
            let who = t.member(slot).who();
            wire.note(format!("injected: {who} continued (SIGCONT)"));
        }
    }

    /// The run's final state: the run is ending.
    fn check_final<T: Table, W: Wire>(
        &mut self,
        t: &T,
        wire: &mut W,
        after_exit: bool,
        now: u64,
    ) -> Result<(), SupervisorError> {
        if self.final_at.is_none() && wire.final_seen(after_exit)? {
            self.ended(t, now);
        }
        Ok(())
    }

    fn ended<T: Table>(&mut self, t: &T, now: u64) {
        self.final_at = Some(now);
        self.policy.decide(&Happened::Final, t.restarts());
    }

    /// Every exit, once: noted, the dead process's resources released, then what the policy
    /// decides (a restart, or an orderly stop of the rest).
    fn exits<T: Table, W: Wire>(
        &mut self,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        while let Some((slot, code)) = t.next_exit() {
            // A child that exited on the group's Ctrl-C can be reaped before the cycle's first
            // look at the signal saw it; the signal reached this process before that exit
            // did (its handler has run by the time waitpid returns), so looking again here
            // makes the exit the stop's, never a failure to restart.
            self.user_stop(t, wire, now)?;
            let m = t.member(slot);
            if code == 0 && self.final_at.is_none() {
                if m.place == Place::Link {
                    // The link ends cleanly once the run's end came through it.
                    self.ended(t, now);
                } else {
                    // A process that saw the final state may exit before this loop has read
                    // it (behind on a loaded machine): what is there is read first, or a
                    // normal end would be taken for a failure.
                    self.check_final(t, wire, true, now)?;
                }
            }
            if code == 0 && self.final_at.is_some() {
                continue;
            }
            self.exited(slot, code, t, wire, now)?;
        }
        Ok(())
    }

    /// An exit that is not the run's normal end.
    fn exited<T: Table, W: Wire>(
        &mut self,
        slot: SlotId,
        code: i32,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        let m = t.member(slot);
        let how = if code < 0 {
            format!("was killed by signal {}", -code)
        } else {
            format!("exited with code {code}")
        };
        let at = wire
            .tick()
            .map(|k| format!(" at tick {k}"))
            .unwrap_or_default();
        wire.note(format!("{} {how}{at}", m.name));
        if !self.policy.ending() {
            self.slots[slot.0].failures += 1;
        }
        let gone = code == i32::from(LINK_SILENT) && m.place != Place::Local;
        if gone && m.place == Place::Remote {
            wire.note(format!(
                "{}: this host's link heard nothing from the other host for {} s (no beat, \
                 no sample): that host, or the network to it, is gone",
                m.who(),
                LINK_SILENCE_S
            ));
        }
        if gone && m.place == Place::Link {
            wire.note(format!(
                "the other host went silent: this host's link heard nothing from it for {} s",
                LINK_SILENCE_S
            ));
        }
        self.to_continue.retain(|(_, s)| *s != slot);
        self.slots[slot.0].rejoining = None;
        wire.dead_process();
        let role = m.role;
        // A new link to a host gone would wait for it forever; a stand-in link is started
        // again like the process it stands for.
        let h = if gone && m.place == Place::Link {
            Happened::PeerGone { role }
        } else {
            Happened::Exited { role, code }
        };
        match self.policy.decide(&h, t.restarts()) {
            Decision::Restart(_) => self.restart(slot, t, wire, now)?,
            Decision::StopInOrder { why } => {
                // Orderly stop of the rest: the plant goes to its safe stop.
                wire.note(format!("{why}: orderly stop of the rest"));
                self.stop(t, wire, now)?;
            }
            Decision::Nothing { .. } | Decision::Resume | Decision::Kill(_) => {}
        }
        Ok(())
    }

    fn restart<T: Table, W: Wire>(
        &mut self,
        slot: SlotId,
        t: &mut T,
        wire: &mut W,
        now: u64,
    ) -> Result<(), SupervisorError> {
        let m = t.member(slot);
        match t.restart(slot) {
            Ok(()) => {
                let s = &mut self.slots[slot.0];
                s.rejoining = Some(now);
                s.last_beat = now;
                s.silent = false;
                wire.note(format!(
                    "restart policy: {} started again (restart {} of {})",
                    m.name,
                    t.restarts(),
                    self.policy.max_restarts()
                ));
            }
            Err(e) => {
                wire.note(format!("restarting {} failed: {e}; orderly stop", m.name));
                let d = self
                    .policy
                    .decide(&Happened::RestartFailed { role: m.role }, t.restarts());
                self.carry_out_stop(&d, t, wire, now)?;
            }
        }
        Ok(())
    }
}

/// SIGTERM to every slot still running (continued first: a stopped process takes a signal
/// only once continued).
fn terminate<T: Table>(t: &mut T) {
    for slot in t.slots().collect::<Vec<_>>() {
        t.signal(slot, libc::SIGCONT);
        t.signal(slot, libc::SIGTERM);
    }
}

#[cfg(test)]
mod tests {
    //! The loop against a fake table and a fake wire: no process is started, time is given.
    use super::*;
    use crate::supervisor::policy::tests::spec;
    use crate::supervisor::table::Member;
    use runtime::scenario::OnFailure;

    const MS: u64 = 1_000_000;

    /// A slot of the fake table: a signal does to it what it does to a process.
    struct FakeSlot {
        member: Member,
        pid: u32,
        alive: bool,
        stopped: bool,
        exit: Option<i32>,
    }

    /// Processes that die of SIGKILL, end cleanly on SIGTERM, stop and continue; restarts
    /// give a new pid, or fail when told to.
    struct FakeTable {
        slots: Vec<FakeSlot>,
        signals: Vec<(SlotId, i32)>,
        restarts: u32,
        restart_fails: bool,
        next_pid: u32,
    }

    impl FakeTable {
        fn new(places: &[(Role, Place, &'static str)]) -> Self {
            let slots = places
                .iter()
                .enumerate()
                .map(|(i, &(role, place, name))| FakeSlot {
                    member: Member { role, place, name },
                    pid: 100 + i as u32,
                    alive: true,
                    stopped: false,
                    exit: None,
                })
                .collect();
            Self {
                slots,
                signals: vec![],
                restarts: 0,
                restart_fails: false,
                next_pid: 200,
            }
        }

        /// The executive's table: plant, observer, controller here (or the observer
        /// elsewhere, its link in its slot).
        fn run(observer: Place) -> Self {
            Self::new(&[
                (Role::Plant, Place::Local, "plant"),
                (Role::Observer, observer, "observer"),
                (Role::Controller, Place::Local, "controller"),
            ])
        }

        fn die(&mut self, slot: usize, code: i32) {
            let s = &mut self.slots[slot];
            s.alive = false;
            s.exit = Some(code);
        }

        fn signalled(&self, slot: usize) -> Vec<i32> {
            self.signals
                .iter()
                .filter(|(s, _)| s.0 == slot)
                .map(|(_, sig)| *sig)
                .collect()
        }
    }

    impl Table for FakeTable {
        fn len(&self) -> usize {
            self.slots.len()
        }
        fn member(&self, slot: SlotId) -> Member {
            self.slots[slot.0].member
        }
        fn alive(&self, slot: SlotId) -> bool {
            self.slots[slot.0].alive
        }
        fn pid(&self, slot: SlotId) -> u32 {
            self.slots[slot.0].pid
        }
        fn next_exit(&mut self) -> Option<(SlotId, i32)> {
            let i = self.slots.iter().position(|s| s.exit.is_some())?;
            self.slots[i].exit.take().map(|c| (SlotId(i), c))
        }
        fn all_handled(&mut self) -> bool {
            self.slots.iter().all(|s| !s.alive && s.exit.is_none())
        }
        fn signal(&mut self, slot: SlotId, signal: i32) {
            if !self.slots[slot.0].alive {
                return;
            }
            self.signals.push((slot, signal));
            match signal {
                libc::SIGKILL => self.die(slot.0, -9),
                libc::SIGTERM if !self.slots[slot.0].stopped => self.die(slot.0, 0),
                libc::SIGSTOP => self.slots[slot.0].stopped = true,
                libc::SIGCONT => self.slots[slot.0].stopped = false,
                _ => {}
            }
        }
        fn restart(&mut self, slot: SlotId) -> std::io::Result<()> {
            if self.restart_fails {
                return Err(std::io::Error::other("no such binary"));
            }
            self.restarts += 1;
            self.next_pid += 1;
            let s = &mut self.slots[slot.0];
            (s.alive, s.stopped, s.exit, s.pid) = (true, false, None, self.next_pid);
            Ok(())
        }
        fn restarts(&self) -> u32 {
            self.restarts
        }
    }

    /// The statuses to hand out, the commands sent, the notes, the run's tick and end.
    #[derive(Default)]
    struct FakeWire {
        statuses: Vec<NodeStatus>,
        sent: Vec<Command>,
        notes: Vec<String>,
        tick: u64,
        final_state: bool,
        user_stop: bool,
    }

    impl FakeWire {
        fn beat(&mut self, role: Role, pid: u32, state: NodeState) {
            self.statuses.push(NodeStatus {
                seq: 0,
                publish_ns: 0,
                role: role.code(),
                state: state.code(),
                tick: self.tick,
                misses: 0,
                pid,
                contract_version: runtime::contract::CONTRACT_VERSION,
            });
        }

        fn said(&self, text: &str) -> bool {
            self.notes.iter().any(|n| n.contains(text))
        }
    }

    impl Wire for FakeWire {
        fn statuses(&mut self) -> Result<Vec<NodeStatus>, SupervisorError> {
            Ok(std::mem::take(&mut self.statuses))
        }
        fn send(&mut self, command: Command) -> Result<(), SupervisorError> {
            self.sent.push(command);
            Ok(())
        }
        fn tick(&self) -> Option<u64> {
            Some(self.tick)
        }
        fn final_seen(&mut self, _: bool) -> Result<bool, SupervisorError> {
            Ok(self.final_state)
        }
        fn note(&mut self, text: String) {
            self.notes.push(text);
        }
        fn injected(&mut self, _: u64, text: String) {
            self.notes.push(text);
        }
        fn stop_requested(&self) -> bool {
            self.user_stop
        }
    }

    /// A loop over `t` as the executive runs it, started at time 0.
    fn run_loop(t: &FakeTable, on_failure: OnFailure, max_restarts: u32) -> ProcessLoop {
        let sv = spec(on_failure, max_restarts);
        ProcessLoop::new(&sv, Rules::of_run(&sv), t.len(), 0)
    }

    /// A loop over `t` as the agent and watch run it (their own link carries the run).
    fn link_loop(t: &FakeTable, on_failure: OnFailure, max_restarts: u32) -> ProcessLoop {
        ProcessLoop::new(
            &spec(on_failure, max_restarts),
            Rules::of_link(),
            t.len(),
            0,
        )
    }

    /// The agent's table: its link to the other host, and the observer it runs here.
    fn agent_table() -> FakeTable {
        FakeTable::new(&[
            (Role::Observer, Place::Link, "the link"),
            (Role::Observer, Place::Local, "observer"),
        ])
    }

    /// Every live slot beats, as the processes' 10 Hz statuses do.
    fn all_beat(t: &FakeTable, w: &mut FakeWire) {
        for s in t.slots.iter().filter(|s| s.alive && !s.stopped) {
            w.beat(s.member.role, s.pid, NodeState::Running);
        }
    }

    #[test]
    fn a_killed_process_is_restarted_within_the_budget_and_resumed_once_it_runs() {
        for place in [Place::Local, Place::Remote] {
            let mut t = FakeTable::run(place);
            let mut w = FakeWire::default();
            let mut l = run_loop(&t, OnFailure::Restart, 3);
            t.die(1, -9);
            assert!(!l.cycle(&mut t, &mut w, MS).unwrap());
            assert_eq!(t.restarts, 1, "{place:?}");
            assert!(t.slots[1].alive && t.slots[1].pid == 201);
            assert!(
                w.said("observer was killed by signal 9 at tick 0"),
                "{:?}",
                w.notes
            );
            assert!(w.said("restart policy: observer started again (restart 1 of 3)"));
            assert!(w.sent.is_empty());
            // Its first RUNNING: the plant may leave the safe stop.
            w.beat(Role::Observer, 201, NodeState::Running);
            assert!(!l.cycle(&mut t, &mut w, 2 * MS).unwrap());
            assert_eq!(w.sent, [Command::Resume]);
            assert!(w.said("observer rejoined"));
            assert_eq!(l.failures(SlotId(1)), 1);
        }
    }

    #[test]
    fn past_the_budget_the_rest_is_stopped_in_order_once() {
        let mut t = FakeTable::run(Place::Local);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 1);
        t.die(2, -9);
        l.cycle(&mut t, &mut w, MS).unwrap();
        assert_eq!(t.restarts, 1);
        t.die(2, 1);
        l.cycle(&mut t, &mut w, 2 * MS).unwrap();
        assert_eq!(t.restarts, 1);
        assert_eq!(w.sent, [Command::Stop]);
        assert!(w.said("no restart left (1 of 1 used): orderly stop of the rest"));
        // The rest exit after the STOP and the final state: the normal end, no second STOP.
        w.final_state = true;
        t.die(0, 0);
        t.die(1, 0);
        assert!(l.cycle(&mut t, &mut w, 3 * MS).unwrap());
        assert_eq!(w.sent, [Command::Stop]);
        assert_eq!((l.failures(SlotId(0)), l.failures(SlotId(2))), (0, 2));
    }

    #[test]
    fn the_plant_is_never_restarted_and_under_stop_nothing_is() {
        for (on_failure, dies) in [(OnFailure::Restart, 0), (OnFailure::Stop, 2)] {
            let mut t = FakeTable::run(Place::Local);
            let mut w = FakeWire::default();
            let mut l = run_loop(&t, on_failure, 3);
            t.die(dies, -9);
            l.cycle(&mut t, &mut w, MS).unwrap();
            assert_eq!((t.restarts, w.sent.as_slice()), (0, &[Command::Stop][..]));
        }
    }

    #[test]
    fn a_silent_process_is_reported_then_killed_as_hung_then_restarted() {
        for place in [Place::Local, Place::Remote] {
            let mut t = FakeTable::run(place);
            let mut w = FakeWire::default();
            let mut l = run_loop(&t, OnFailure::Restart, 3);
            let mut now = 0;
            // Everyone beats every 100 ms, the observer only until 200 ms.
            while now <= 2400 * MS && t.restarts == 0 {
                now += 100 * MS;
                for s in t.slots.iter().filter(|s| s.alive) {
                    if s.member.role != Role::Observer || now <= 200 * MS {
                        w.beat(s.member.role, s.pid, NodeState::Running);
                    }
                }
                l.cycle(&mut t, &mut w, now).unwrap();
                if now == 600 * MS {
                    assert!(w.said("missed its heartbeats for 300 ms"), "{:?}", w.notes);
                    assert!(t.signals.is_empty());
                }
            }
            // Silent past 2000 ms: SIGKILL (to the link, for a process elsewhere), then the
            // kill's exit restarted it.
            assert_eq!(t.signalled(1), [libc::SIGKILL], "{place:?}");
            assert_eq!(now, 2300 * MS);
            assert_eq!(t.restarts, 1);
            let link = w.said("SIGKILL sent to this host's link");
            assert_eq!(link, place == Place::Remote, "{:?}", w.notes);
            assert!(t.signalled(0).is_empty() && t.signalled(2).is_empty());
        }
    }

    #[test]
    fn a_stalled_process_that_comes_back_is_resumed_only_under_restart() {
        for (on_failure, resumed) in [(OnFailure::Restart, true), (OnFailure::Stop, false)] {
            let mut t = FakeTable::run(Place::Local);
            let mut w = FakeWire::default();
            let mut l = run_loop(&t, on_failure, 3);
            w.beat(Role::Controller, 102, NodeState::Running);
            l.cycle(&mut t, &mut w, 0).unwrap();
            l.cycle(&mut t, &mut w, 500 * MS).unwrap();
            assert!(w.said("controller missed its heartbeats"));
            w.beat(Role::Controller, 102, NodeState::Running);
            l.cycle(&mut t, &mut w, 900 * MS).unwrap();
            assert!(
                w.said("controller heartbeat back after 900 ms"),
                "{:?}",
                w.notes
            );
            assert_eq!(w.sent == [Command::Resume], resumed, "{on_failure}");
            assert!(t.signals.is_empty() && t.restarts == 0);
        }
    }

    #[test]
    fn a_status_of_an_old_incarnation_is_no_heartbeat_but_a_new_pid_elsewhere_is_a_restart_there() {
        let mut t = FakeTable::run(Place::Remote);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        // The controller's pid here is 102: 999 is not it.
        w.beat(Role::Controller, 999, NodeState::Running);
        w.beat(Role::Observer, 7000, NodeState::Running);
        l.cycle(&mut t, &mut w, 400 * MS).unwrap();
        assert!(w.said("controller missed its heartbeats"), "{:?}", w.notes);
        assert!(!w.said("observer (on the other host, through this host's link) missed"));
        w.beat(Role::Observer, 7001, NodeState::Running);
        l.cycle(&mut t, &mut w, 401 * MS).unwrap();
        assert_eq!(l.remote_restarts(), 1);
        assert!(
            w.said("observer started again on the other host by its agent (pid 7000, now 7001")
        );
    }

    #[test]
    fn a_failed_restart_stops_the_run_in_order() {
        let mut t = FakeTable::run(Place::Local);
        t.restart_fails = true;
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        t.die(2, -9);
        l.cycle(&mut t, &mut w, MS).unwrap();
        assert_eq!(w.sent, [Command::Stop]);
        assert!(w.said("restarting controller failed: no such binary; orderly stop"));
    }

    #[test]
    fn a_stand_in_link_that_heard_nothing_is_named_and_restarted_like_its_process() {
        let mut t = FakeTable::run(Place::Remote);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        t.die(1, i32::from(LINK_SILENT));
        l.cycle(&mut t, &mut w, MS).unwrap();
        assert!(w.said("this host's link heard nothing from the other host"));
        assert_eq!(t.restarts, 1);
    }

    #[test]
    fn a_carrying_link_whose_other_host_is_gone_stops_this_hosts_part_in_order() {
        let mut t = agent_table();
        let mut w = FakeWire::default();
        let mut l = link_loop(&t, OnFailure::Restart, 3);
        t.die(0, i32::from(LINK_SILENT));
        assert!(l.cycle(&mut t, &mut w, MS).unwrap());
        // No restart (a new link would wait forever): SIGTERM to the observer.
        assert_eq!(t.restarts, 0);
        assert_eq!(t.signalled(1), [libc::SIGCONT, libc::SIGTERM]);
        assert!(w.said("the other host went silent"), "{:?}", w.notes);
        assert!(w.said("the other host is gone: orderly stop of the rest"));
        assert!(w.sent.is_empty());
        assert_eq!(l.failures(SlotId(0)), 1);
    }

    #[test]
    fn a_carrying_links_clean_exit_is_the_runs_end_and_the_rest_get_their_grace() {
        let mut t = agent_table();
        let mut w = FakeWire::default();
        let mut l = link_loop(&t, OnFailure::Restart, 3);
        t.die(0, 0);
        assert!(!l.cycle(&mut t, &mut w, MS).unwrap());
        assert_eq!(l.final_at(), Some(MS));
        assert!(!l.cycle(&mut t, &mut w, 5000 * MS).unwrap());
        assert!(t.signals.is_empty());
        assert!(l.cycle(&mut t, &mut w, 5002 * MS).unwrap());
        assert_eq!(t.signalled(1), [libc::SIGCONT, libc::SIGTERM]);
        assert!(w.said("a process did not exit within 5 s of the final state"));
        assert_eq!(l.failures(SlotId(0)) + l.failures(SlotId(1)), 0);
    }

    #[test]
    fn the_users_stop_is_one_stop_in_order_and_no_exit_after_it_is_a_failure() {
        let mut t = FakeTable::run(Place::Local);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        w.user_stop = true;
        t.die(2, 130);
        l.cycle(&mut t, &mut w, MS).unwrap();
        assert_eq!(w.sent, [Command::Stop]);
        assert!(l.user_stopped() && t.restarts == 0);
        assert_eq!(l.failures(SlotId(2)), 0);
        // Still running (and beating) past the plant's hold and 3 s: SIGTERM to each,
        // continued first.
        all_beat(&t, &mut w);
        assert!(!l.cycle(&mut t, &mut w, 3251 * MS).unwrap());
        assert!(t.signals.is_empty());
        all_beat(&t, &mut w);
        assert!(l.cycle(&mut t, &mut w, 3252 * MS).unwrap());
        for slot in [0, 1] {
            assert_eq!(t.signalled(slot), [libc::SIGCONT, libc::SIGTERM]);
        }
        assert!(w.said("processes still running 3250 ms after the STOP: SIGTERM"));
        assert_eq!(w.sent, [Command::Stop]);
    }

    #[test]
    fn by_signal_an_orderly_stop_terminates_the_slots_in_the_tables_order() {
        let mut t = FakeTable::run(Place::Local);
        let mut w = FakeWire::default();
        let mut l = link_loop(&t, OnFailure::Stop, 0);
        w.user_stop = true;
        l.cycle(&mut t, &mut w, MS).unwrap();
        let order: Vec<_> = t.signals.iter().map(|(s, sig)| (s.0, *sig)).collect();
        let term = |s| [(s, libc::SIGCONT), (s, libc::SIGTERM)];
        assert_eq!(order, [term(0), term(1), term(2)].concat());
        assert!(w.sent.is_empty());
        // Their exits (0 on SIGTERM) were handled: the loop is over.
        assert!(l.cycle(&mut t, &mut w, 2 * MS).unwrap());
    }

    #[test]
    fn exits_after_the_final_state_are_the_normal_end() {
        let mut t = FakeTable::run(Place::Local);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        w.final_state = true;
        for slot in 0..3 {
            t.die(slot, 0);
        }
        assert!(l.cycle(&mut t, &mut w, MS).unwrap());
        assert!(w.sent.is_empty() && w.notes.is_empty() && t.restarts == 0);
        // Without the final state, a clean exit is a failure like any other.
        let mut t = FakeTable::run(Place::Local);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        t.die(1, 0);
        l.cycle(&mut t, &mut w, MS).unwrap();
        assert_eq!(t.restarts, 1);
    }

    #[test]
    fn kill_and_stall_faults_act_at_their_tick_on_the_named_process() {
        let mut t = FakeTable::run(Place::Remote);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        let stall = FaultSpec::parse("stall@0.1:observer:0.5").unwrap();
        l.schedule(100, stall);
        l.schedule(200, FaultSpec::parse("kill@0.2:controller").unwrap());
        w.tick = 99;
        all_beat(&t, &mut w);
        l.cycle(&mut t, &mut w, 10 * MS).unwrap();
        assert!(t.signals.is_empty());
        w.tick = 100;
        l.cycle(&mut t, &mut w, 20 * MS).unwrap();
        assert_eq!(t.signalled(1), [libc::SIGSTOP]);
        assert!(w.said(
            "injected: observer (on the other host, through this host's link) stopped (SIGSTOP) for 0.5 s at tick 100"
        ));
        w.tick = 200;
        l.cycle(&mut t, &mut w, 519 * MS).unwrap();
        assert_eq!(t.signalled(2), [libc::SIGKILL]);
        assert_eq!(t.restarts, 1);
        l.cycle(&mut t, &mut w, 521 * MS).unwrap();
        assert_eq!(t.signalled(1), [libc::SIGSTOP, libc::SIGCONT]);
        assert!(w.said(
            "injected: observer (on the other host, through this host's link) continued (SIGCONT)"
        ));
    }

    #[test]
    fn a_write_failure_stops_in_order_once() {
        let mut t = FakeTable::run(Place::Local);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        l.write_failed(&mut t, &mut w, MS).unwrap();
        l.write_failed(&mut t, &mut w, 2 * MS).unwrap();
        assert_eq!(w.sent, [Command::Stop]);
    }

    #[test]
    fn an_own_stall_moves_the_heartbeat_clocks_on() {
        let mut t = FakeTable::run(Place::Local);
        let mut w = FakeWire::default();
        let mut l = run_loop(&t, OnFailure::Restart, 3);
        all_beat(&t, &mut w);
        l.cycle(&mut t, &mut w, 0).unwrap();
        // The loop itself did not run for a second: nobody is taken for silent.
        l.moved_on(1000 * MS, 1000 * MS);
        l.cycle(&mut t, &mut w, 1000 * MS).unwrap();
        assert!(w.notes.is_empty(), "{:?}", w.notes);
        l.cycle(&mut t, &mut w, 1301 * MS).unwrap();
        assert!(w.said("missed its heartbeats"));
    }
}
