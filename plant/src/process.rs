//! The plant process: owns the 1 kHz clock, publishes the joint state, camera frames and the
//! ground truth, applies the torque that answered each tick if it came in time and otherwise
//! holds the previous one; its [`SafeStop`] decides when the robot is held instead.

use crate::PlantStepper;
use crate::safety::{Answer, Cause, SafeStop};
use model::robot::JointVector;
use runtime::clock::{self, PeriodicClock, Strategy};
use runtime::contract::{
    self, CameraFrame, GroundTruth, JointState, NodeState, RECORDER_SLACK, Recorded, Role,
    TorqueCommand, flags, services,
};
use runtime::driver::{Context, Control, DrivenProcess, Flow, Mode, ProcessError, Summary};
use runtime::ipc::{IpcError, Publisher, Subscriber, Wait};
use runtime::monitor::{Path, PathId};
use runtime::summary::{PlantFigures, RoleFigures};

/// `--autostart`: the plant's clock starts this long (ms) after it sees the controller's
/// torque publisher, so that the observer and controller connect to its topics first.
pub const AUTOSTART_DELAY_MS: u64 = 200;

/// The plant's ports.
struct Ports {
    joint_state: Publisher<JointState>,
    frame: Publisher<CameraFrame>,
    gt: Publisher<GroundTruth>,
    torque: Subscriber<TorqueCommand>,
    /// Lockstep: the executive's newest recorded tick.
    recorded: Option<Subscriber<Recorded>>,
}

/// Its deadline paths.
struct Paths {
    round_trip: Path,
    warmup_round_trip: Path,
    /// A wake-up later than one period is an overrun: the robot's interface was not served.
    lateness: Path,
    compute: Path,
}

/// The run's timing, from the scenario and the command line.
struct Timing {
    mode: Mode,
    strategy: Strategy,
    autostart: bool,
    period_ns: u64,
    torque_deadline_ns: u64,
    /// Lockstep: how long a torque is waited for (`--lockstep-wait-s`).
    lockstep_wait_ns: u64,
    warmup_ticks: u64,
    /// Ticks the robot is held in the safe stop after a STOP before the run ends.
    hold_ticks: u64,
    stop_hold_ms: u32,
    ticks: u64,
}

/// What the torque that answers a tick was, seen from the plant.
struct Answered {
    torque: Option<TorqueCommand>,
    /// A torque came, but after the deadline.
    late: bool,
    /// Lockstep: none is applied because the STOP came first (a torque published after it,
    /// or none before the STOP ended the wait). Not a miss.
    after_stop: bool,
}

pub struct PlantProcess {
    ports: Ports,
    paths: Paths,
    t: Timing,
    plant: PlantStepper,
    safety: SafeStop,
    clk: Option<PeriodicClock>,
    /// Capture times of recent ticks, for frames published after the camera's latency.
    tick_ns: Vec<u64>,
    tau: JointVector,
    missed_last: bool,
    /// The torque that answered the last tick was not finite and was refused.
    rejected_last: bool,
    /// A STOP before the end: the tick from which the robot is held in the safe stop, and
    /// the tick that ends the run.
    stopping: Option<(u64, u64)>,
    /// The `publish_ns` of the torque applied over the previous tick (None when it had none).
    /// Lockstep: a STOP published after it belongs to the tick now being answered.
    applied_torque_ns: Option<u64>,
    k: u64,
    /// Lockstep: the newest tick the executive said it recorded; how often and how long the
    /// plant waited for it.
    recorded: u64,
    recorder_waits: u64,
    recorder_wait_ns: u64,
}

impl DrivenProcess for PlantProcess {
    const ROLE: Role = Role::Plant;

    fn open(cx: &Context<'_>) -> Result<Self, ProcessError> {
        let (s, args) = (cx.scenario, cx.args);
        let ports = Ports {
            joint_state: Publisher::create(cx.node, services::JOINT_STATE)?,
            frame: Publisher::create(cx.node, services::CAMERA_FRAME)?,
            gt: Publisher::create(cx.node, services::GROUND_TRUTH)?,
            torque: Subscriber::create(cx.node, services::TORQUE_COMMAND, 4)?,
            recorded: match args.mode {
                Mode::Lockstep => Some(Subscriber::create(cx.node, services::RECORDED, 2)?),
                Mode::Realtime => None,
            },
        };
        let period_ns = (s.period_s * 1e9).round() as u64;
        let torque_deadline_ns = u64::from(s.spec.deadlines.torque_us) * 1000;
        let enforce = |d: u64| (args.mode == Mode::Realtime).then_some(d);
        let paths = Paths {
            round_trip: Path::new(PathId::TorqueRoundTrip, enforce(torque_deadline_ns)),
            warmup_round_trip: Path::new(
                PathId::WarmupTorqueRoundTrip,
                enforce(torque_deadline_ns),
            ),
            lateness: Path::new(PathId::PlantWakeupLateness, enforce(period_ns)),
            compute: Path::new(PathId::PlantStep, None),
        };
        let t = Timing {
            mode: args.mode,
            strategy: args.strategy,
            autostart: args.autostart,
            period_ns,
            torque_deadline_ns,
            lockstep_wait_ns: args.lockstep_wait_ns(),
            warmup_ticks: match args.mode {
                Mode::Realtime => s.warmup_ticks(),
                Mode::Lockstep => 0,
            },
            hold_ticks: u64::from(s.spec.supervision.stop_hold_ms) * 1_000_000 / period_ns,
            stop_hold_ms: s.spec.supervision.stop_hold_ms,
            ticks: s.ticks,
        };
        let ring = (s.latency_ticks() + s.max_ticks_between_frames()) as usize + 2;
        Ok(Self {
            ports,
            paths,
            t,
            plant: PlantStepper::from_scenario(s),
            safety: SafeStop::new(
                u64::from(s.spec.deadlines.safe_stop_after),
                s.vision_ticks().safe_stop_after,
                s.arm
                    .as_ref()
                    .map_or(JointVector::zeros(), |a| a.hold_damping),
            ),
            clk: None,
            tick_ns: vec![0; ring],
            tau: JointVector::zeros(),
            missed_last: false,
            rejected_last: false,
            stopping: None,
            applied_torque_ns: None,
            k: 0,
            recorded: 0,
            recorder_waits: 0,
            recorder_wait_ns: 0,
        })
    }

    fn connect(&self) -> Result<(), IpcError> {
        self.ports.joint_state.update_connections()?;
        self.ports.frame.update_connections()?;
        self.ports.gt.update_connections()?;
        self.ports.torque.update_connections()
    }

    /// On START; or, with `--autostart`, once the controller's torque publisher is there.
    fn wait(&mut self, _: &mut Control, start: Option<u64>) -> Result<Option<u64>, ProcessError> {
        if let Some(t) = start {
            return Ok(Some(t.max(clock::now_ns())));
        }
        if self.t.autostart && self.ports.torque.publishers() > 0 {
            // Give the observer and controller a moment to connect to our topics.
            std::thread::sleep(std::time::Duration::from_millis(AUTOSTART_DELAY_MS));
            return Ok(Some(clock::now_ns()));
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
        Ok(None)
    }

    fn begin(&mut self, control: &mut Control, start_ns: u64) -> Result<(), ProcessError> {
        let clk = PeriodicClock::new(start_ns, self.t.period_ns, 0);
        if self.t.mode == Mode::Realtime {
            clk.wait(0);
        }
        self.clk = Some(clk);
        control.status(NodeState::Running, 0, 0)?;
        Ok(())
    }

    fn tick(&mut self, control: &mut Control) -> Result<Flow, ProcessError> {
        let k = self.k;
        self.keep_behind_recorder(control, k)?;
        if control.stop
            && self.stopping.is_none()
            && k < self.t.ticks
            && !self.stop_is_for_tick(control)
        {
            self.stopping = Some((k, k + self.t.hold_ticks));
            self.safety.engage(Cause::Stop);
            eprintln!(
                "plant: STOP at tick {k}: safe stop, held for {} ms before the end",
                self.t.stop_hold_ms
            );
        }
        let last = k >= self.t.ticks || self.stopping.is_some_and(|(_, end)| k >= end);
        let state_ns = self.publish(last)?;
        if last {
            return Ok(Flow::Done);
        }
        let warming_up = k < self.t.warmup_ticks;
        let answered = self.answer(control, state_ns, warming_up)?;
        self.apply(control, answered, state_ns, warming_up);
        if self.safety.engaged() {
            self.tau = self.safety.hold_torque(&self.plant);
        }
        control.poll()?;
        if control.resume {
            // The executive restarted the process that failed and it rejoined: the torques
            // that answer the ticks are applied again (a further run of misses, or a
            // non-finite torque, stops again).
            control.resume = false;
            if self.safety.resume(control.stop) {
                eprintln!("plant: RESUME at tick {k}: leaving the safe stop");
            }
        }
        control.heartbeat(NodeState::Running, k, self.paths.round_trip.misses)?;
        if self.t.mode == Mode::Realtime
            && let Some(clk) = &self.clk
        {
            let late = clk.wait(k + 1);
            if !warming_up {
                self.paths.lateness.record(late);
            }
        }
        let t0 = clock::now_ns();
        self.plant.advance(&self.tau);
        self.paths.compute.record(clock::now_ns() - t0);
        self.k += 1;
        Ok(Flow::Continue)
    }

    fn summary(&self) -> Summary<'_> {
        let p = &self.paths;
        let cam = &self.plant.camera;
        let figures = RoleFigures::Plant(PlantFigures {
            ticks: self.k,
            safe_stop: self.safety.engaged(),
            safe_stops: self.safety.entries,
            safe_stop_cause: self.safety.cause().map_or("", Cause::name).into(),
            resumes: self.safety.resumes,
            stopped_at_tick: self.stopping.map(|(k, _)| k),
            stopped_early: self.k < self.t.ticks,
            frames_captured: cam.frames_captured,
            frames_dropped: cam.frames_dropped,
            frames_lost_to_faults: cam.frames_lost_to_faults,
            mode: self.t.mode.to_string(),
            strategy: self.t.strategy.to_string(),
            recorder_waits: self.recorder_waits,
            recorder_wait_ms: self.recorder_wait_ns / 1_000_000,
        });
        Summary {
            paths: vec![&p.round_trip, &p.warmup_round_trip, &p.lateness, &p.compute],
            published: vec![
                ("joint_state", self.ports.joint_state.sent),
                ("ground_truth", self.ports.gt.sent),
                ("camera_frame", self.ports.frame.sent),
            ],
            figures,
            tick: self.k,
            misses: p.round_trip.misses,
            // Exit 1 when the plant's own checks (misses, a non-finite torque) put it in the
            // safe stop and it ended there.
            exit: if self.safety.ended_failed() {
                std::process::ExitCode::from(runtime::exit::FAILED)
            } else {
                std::process::ExitCode::SUCCESS
            },
        }
    }
}

impl PlantProcess {
    /// Publishes tick k: the camera frame due, the ground truth, then the joint state (last,
    /// so that whoever wakes on it finds the rest); returns the joint state's publish time.
    fn publish(&mut self, last: bool) -> Result<u64, IpcError> {
        let k = self.k;
        let ring = self.tick_ns.len();
        let (out, frame) = self.plant.output();
        self.tick_ns[(k as usize) % ring] = clock::now_ns();
        if let Some(f) = frame {
            let mut cf = CameraFrame::from_features(&f.features);
            cf.seq = f.seq;
            cf.capture_tick = f.capture_tick;
            cf.capture_ns = self.tick_ns[(f.capture_tick as usize) % ring];
            cf.publish_ns = clock::now_ns();
            self.ports.frame.publish(&cf)?;
        }
        let (p_co, r_co) = contract::motion_arrays(&out.relative_pose);
        let (p_wc, r_wc) = contract::motion_arrays(&out.camera_pose);
        self.ports.gt.publish(&GroundTruth {
            seq: k,
            publish_ns: clock::now_ns(),
            p_co,
            r_co,
            p_wc,
            r_wc,
            sample: 0,
        })?;
        let mut fl = out.flags.bits();
        for (on, bit) in [
            (self.safety.engaged(), flags::SAFE_STOP),
            (self.missed_last, flags::TORQUE_MISSED),
            (self.rejected_last, flags::TORQUE_REJECTED),
            (last, flags::FINAL),
        ] {
            if on {
                fl |= bit;
            }
        }
        let state_ns = clock::now_ns();
        self.ports.joint_state.publish(&JointState {
            seq: k,
            publish_ns: state_ns,
            t_ns: k * self.t.period_ns,
            q: out.q.into(),
            qd: out.qd.into(),
            applied: out.applied.into(),
            flags: fl,
            n: self.plant.dof() as u32,
            sample: 0,
        })?;
        Ok(state_ns)
    }

    /// Lockstep: whether the STOP seen belongs to the tick about to be published rather than
    /// the one before it. The client answering tick k − 1 published its torque, then the
    /// STOP: state k goes out as usual, no torque is applied for it, and the safe stop begins
    /// at k + 1. Had the STOP come before that torque (or while the plant waited for it),
    /// the torque would not have been applied and the safe stop would begin at k. Either way
    /// the tick depends on the order the client published in, not on when the plant looked.
    fn stop_is_for_tick(&self, control: &Control) -> bool {
        self.t.mode == Mode::Lockstep
            && self
                .applied_torque_ns
                .is_some_and(|torque_ns| control.stop_ns > torque_ns)
    }

    /// Waits for the torque that answers tick k: in lockstep until it comes (or the
    /// controller is given up for gone), in realtime until the deadline.
    /// Lockstep: runs at most [`RECORDER_SLACK`] ticks ahead of the executive's recording,
    /// waiting (in 100 ms slices, with heartbeats) while it is further behind, so that a
    /// recorder the machine stalls slows the run down instead of losing samples. A plant
    /// without an executive (started by hand) has nobody to wait for; a STOP ends the wait.
    fn keep_behind_recorder(&mut self, control: &mut Control, k: u64) -> Result<(), IpcError> {
        let Some(sub) = &self.ports.recorded else {
            return Ok(());
        };
        if let Some(r) = sub.latest()? {
            self.recorded = self.recorded.max(r.tick);
        }
        if k <= self.recorded + RECORDER_SLACK || sub.publishers() == 0 {
            return Ok(());
        }
        let t0 = clock::now_ns();
        while k > self.recorded + RECORDER_SLACK && sub.publishers() > 0 && !control.stop {
            let until = clock::now_ns() + 100_000_000;
            if sub.wait_until(self.t.strategy, until)? == Wait::TimedOut {
                control.heartbeat(NodeState::Running, k, self.paths.round_trip.misses)?;
                control.poll()?;
            }
            if let Some(r) = sub.latest()? {
                self.recorded = self.recorded.max(r.tick);
            }
        }
        self.recorder_waits += 1;
        self.recorder_wait_ns += clock::now_ns() - t0;
        Ok(())
    }

    fn answer(
        &mut self,
        control: &mut Control,
        state_ns: u64,
        warming_up: bool,
    ) -> Result<Answered, IpcError> {
        let mut a = Answered {
            torque: None,
            late: false,
            after_stop: false,
        };
        if self.stopping.is_some() {
            // No torque is expected any more (the controller stopped first).
            return Ok(a);
        }
        if self.t.mode == Mode::Lockstep && control.stop {
            // The STOP came after the torque of the previous tick: this tick's torque, if it
            // ever comes, is published after the STOP and is not applied.
            a.after_stop = true;
            return Ok(a);
        }
        let k = self.k;
        let torque = &self.ports.torque;
        let rt_path = if warming_up {
            &mut self.paths.warmup_round_trip
        } else {
            &mut self.paths.round_trip
        };
        match self.t.mode {
            Mode::Lockstep => {
                let give_up = state_ns + self.t.lockstep_wait_ns;
                while a.torque.is_none() {
                    let slice = give_up.min(clock::now_ns() + 100_000_000);
                    if torque.wait_until(self.t.strategy, slice)? == Wait::Ready {
                        while let Some(t) = torque.receive()? {
                            if t.seq == k {
                                a.torque = Some(t);
                            }
                        }
                    }
                    control.poll()?;
                    if control.stop {
                        // What the client published after its STOP is not applied, and
                        // nothing more is waited for (contract: STOP in lockstep).
                        if a.torque.is_none_or(|t| t.publish_ns > control.stop_ns) {
                            a.torque = None;
                            a.after_stop = true;
                        }
                        break;
                    }
                    if clock::now_ns() > give_up {
                        break;
                    }
                    if a.torque.is_none() {
                        // Still waiting: a process that joined meanwhile (a restart) gets
                        // state k from the topic's history now, not never; and waiting is not
                        // hanging.
                        self.ports.joint_state.update_connections()?;
                        control.heartbeat(NodeState::Running, k, rt_path.misses)?;
                    }
                }
            }
            Mode::Realtime => {
                let deadline = state_ns + self.t.torque_deadline_ns;
                while torque.wait_until_precise(self.t.strategy, deadline)? == Wait::Ready {
                    let recv = clock::now_ns();
                    while let Some(t) = torque.receive()? {
                        // Seen after the deadline (the plant itself woke late) is a miss like
                        // any other: the previous torque is held.
                        if t.seq == k {
                            if rt_path.record(recv - state_ns) {
                                a.late = true;
                            } else {
                                a.torque = Some(t);
                            }
                        }
                    }
                    if a.torque.is_some() {
                        break;
                    }
                }
            }
        }
        Ok(a)
    }

    /// Acts on what answered tick k: the torque to hold over the next period, the misses,
    /// the safe stop.
    fn apply(&mut self, control: &mut Control, a: Answered, state_ns: u64, warming_up: bool) {
        let k = self.k;
        let stopping = self.stopping.is_some() || a.after_stop;
        self.missed_last = a.torque.is_none() && !stopping;
        self.applied_torque_ns = None;
        let n = self.plant.dof();
        self.rejected_last = a
            .torque
            .is_some_and(|t| t.n as usize != n || !t.tau[..n].iter().all(|x| x.is_finite()));
        let rt_path = if warming_up {
            &mut self.paths.warmup_round_trip
        } else {
            &mut self.paths.round_trip
        };
        match a.torque {
            None if stopping => {}
            Some(t) => {
                if self.t.mode == Mode::Lockstep {
                    rt_path.record(clock::now_ns() - state_ns);
                }
                self.applied_torque_ns = Some(t.publish_ns);
                match self.safety.on_torque(&t, n) {
                    Answer::Apply(tau) => self.tau = tau,
                    Answer::Hold => {}
                    Answer::Engaged(Cause::VisionLost) => {
                        let held = self.safety.vision_holds();
                        eprintln!(
                            "plant: the controller held for vision lost on {held} ticks in a row at tick {k} (since tick {}): safe stop",
                            (k + 1).saturating_sub(held)
                        );
                    }
                    Answer::Engaged(cause) => {
                        // A refused torque is never integrated: safe stop at once.
                        eprintln!(
                            "plant: {} for tick {k} (a command for {} joints, the robot has {n}): safe stop",
                            cause.name(),
                            t.n
                        );
                    }
                }
            }
            None => {
                if !a.late {
                    // Nothing arrived at all for this tick.
                    rt_path.record_lost();
                }
                if self.safety.on_miss(!warming_up) {
                    // Every tick past the warm-up is a torque or a miss, so the run of misses
                    // began `consecutive - 1` ticks ago (a stall may have begun it before an
                    // injected fault did).
                    let run = self.safety.consecutive_misses();
                    eprintln!(
                        "plant: {run} consecutive torque misses at tick {k} (the first at tick {}): safe stop",
                        (k + 1).saturating_sub(run)
                    );
                }
                if self.t.mode == Mode::Lockstep && !control.stop {
                    eprintln!("plant: no torque for tick {k} in lockstep: stopping");
                    control.stop_at(clock::now_ns());
                    self.safety.engage(Cause::NoTorqueInLockstep);
                }
            }
        }
    }
}
