//! The controller process: on each joint state and the estimate for the same tick, computes
//! the robust torque and publishes its telemetry, then the torque.

use crate::{ControllerInput, ControllerMode, ControllerOutput, ControllerStepper, VisionState};
use model::robot::JointVector;
use nalgebra::Vector6;
use runtime::clock::{self, Strategy};
use runtime::contract::{
    self, ControllerTelemetry, JointState, NodeState, PoseEstimate, Role, TorqueCommand, services,
};
use runtime::driver::{
    Context, Control, DrivenProcess, Flow, JointStateInput, Mode, Next, OnStop, ProcessError,
    Summary,
};
use runtime::faults::FaultKind;
use runtime::ipc::{IpcError, Publisher, Subscriber, Wait};
use runtime::monitor::{Path, PathId};
use runtime::summary::{ControllerFigures, RoleFigures};

/// Realtime: the controller waits for its tick's estimate until this share (%) of the torque
/// deadline has passed since the state's publication, then falls back to the newest.
pub const ESTIMATE_WAIT_PERCENT: u64 = 40;

struct Ports {
    joint_state: JointStateInput,
    est: Subscriber<PoseEstimate>,
    tel: Publisher<ControllerTelemetry>,
    tau: Publisher<TorqueCommand>,
}

struct Paths {
    latency: Path,
    estimate_wait: Path,
    compute: Path,
}

/// The faults the scenario injects here: a NaN torque at these ticks; torques held back
/// past the deadline over these ranges.
struct Faults {
    nan_ticks: Vec<u64>,
    late: Vec<std::ops::Range<u64>>,
}

pub struct ControllerProcess {
    ports: Ports,
    paths: Paths,
    faults: Faults,
    ctrl: ControllerStepper,
    mode: Mode,
    strategy: Strategy,
    rejoin: bool,
    torque_deadline_ns: u64,
    /// Lockstep: how long an estimate is waited for (`--lockstep-wait-s`).
    lockstep_wait_ns: u64,
    /// An estimate older than this many ticks is stale: the controller holds.
    stale_ticks: u64,
    est: Option<PoseEstimate>,
    holds: u64,
    last_tick: u64,
}

impl DrivenProcess for ControllerProcess {
    const ROLE: Role = Role::Controller;

    fn open(cx: &Context<'_>) -> Result<Self, ProcessError> {
        let (s, args) = (cx.scenario, cx.args);
        let ports = Ports {
            joint_state: JointStateInput::create(cx, OnStop::Now)?,
            est: Subscriber::create(cx.node, services::POSE_ESTIMATE, 4)?,
            tel: Publisher::create(cx.node, services::CONTROLLER_TELEMETRY)?,
            tau: Publisher::create(cx.node, services::TORQUE_COMMAND)?,
        };
        let period_ns = (s.period_s * 1e9).round() as u64;
        let torque_deadline_ns = u64::from(s.spec.deadlines.torque_us) * 1000;
        let paths = Paths {
            latency: Path::new(
                PathId::StateToTorquePublished,
                (args.mode == Mode::Realtime).then_some(torque_deadline_ns),
            ),
            estimate_wait: Path::new(PathId::ControllerEstimateWait, None),
            compute: Path::new(PathId::ControllerStep, None),
        };
        let h = s.period_s;
        let of = |kind: FaultKind| s.spec.faults.iter().filter(move |f| f.kind == kind);
        let faults = Faults {
            nan_ticks: of(FaultKind::NanTorque).map(|f| f.tick(h)).collect(),
            late: of(FaultKind::LateTorque)
                .map(|f| f.tick(h)..f.tick(h) + u64::from(f.ticks))
                .collect(),
        };
        Ok(Self {
            ports,
            paths,
            faults,
            ctrl: ControllerStepper::from_scenario(s),
            mode: args.mode,
            lockstep_wait_ns: args.lockstep_wait_ns(),
            strategy: args.strategy,
            rejoin: args.rejoin,
            torque_deadline_ns,
            stale_ticks: u64::from(s.spec.deadlines.estimate_us) * 1000 / period_ns,
            est: None,
            holds: 0,
            last_tick: 0,
        })
    }

    fn connect(&self) -> Result<(), IpcError> {
        self.ports.joint_state.update_connections()?;
        self.ports.est.update_connections()?;
        self.ports.tel.update_connections()?;
        self.ports.tau.update_connections()
    }

    fn wait(&mut self, _: &mut Control, _: Option<u64>) -> Result<Option<u64>, ProcessError> {
        Ok(self.ports.joint_state.wait_to_start()?)
    }

    fn tick(&mut self, control: &mut Control) -> Result<Flow, ProcessError> {
        let misses = self.paths.latency.misses;
        if self.mode == Mode::Lockstep && !self.ports.joint_state.has_state()? {
            // Lockstep: the estimate of tick k comes after state k, so the controller sleeps
            // until the estimate alone and finds the state there: one wake-up per tick, not
            // one for the state and another for its estimate. After 100 ms without it (an
            // observer restarting, a STOP) the state's own wait below takes over.
            self.ports
                .est
                .wait_until(self.strategy, clock::now_ns() + 100_000_000)?;
        }
        let joint_state = match self
            .ports
            .joint_state
            .next(control, self.last_tick, misses)?
        {
            Next::State(joint_state) => joint_state,
            // Controller first: stop answering; the plant holds and goes to its safe stop.
            Next::Stopped => return Ok(Flow::Done),
            Next::Idle => return Ok(Flow::Continue),
        };
        self.await_estimate(control, &joint_state)?;
        self.answer(&joint_state)?;
        self.last_tick = joint_state.seq;
        Ok(Flow::after(&joint_state))
    }

    fn summary(&self) -> Summary<'_> {
        let p = &self.paths;
        Summary {
            paths: vec![&p.latency, &p.estimate_wait, &p.compute],
            published: vec![
                ("torque_command", self.ports.tau.sent),
                ("controller_telemetry", self.ports.tel.sent),
            ],
            figures: RoleFigures::Controller(ControllerFigures {
                rejoined: self.rejoin,
                last_tick: self.last_tick,
                hold_ticks: self.holds,
            }),
            tick: self.last_tick,
            misses: p.latency.misses,
            exit: std::process::ExitCode::SUCCESS,
        }
    }
}

impl ControllerProcess {
    /// Waits for the estimate of tick k: lockstep waits for it; realtime waits until 40 % of
    /// the torque deadline, then makes do with the newest one if it is fresh enough, and does
    /// not wait at all for an observer that already missed the last tick (stalled or gone):
    /// the wait's timeout is coarse (see `Subscriber::wait_until`) and must not eat the
    /// plant's deadline.
    fn await_estimate(
        &mut self,
        control: &mut Control,
        joint_state: &JointState,
    ) -> Result<(), IpcError> {
        let k = joint_state.seq;
        let w0 = clock::now_ns();
        let give_up = match self.mode {
            Mode::Lockstep => w0 + self.lockstep_wait_ns,
            Mode::Realtime if self.est.is_some_and(|e| e.seq + 1 < k) => w0,
            Mode::Realtime => {
                joint_state.publish_ns + self.torque_deadline_ns * ESTIMATE_WAIT_PERCENT / 100
            }
        };
        while self.est.is_none_or(|e| e.seq < k) {
            while let Some(e) = self.ports.est.receive()? {
                self.est = Some(e);
            }
            if self.est.is_some_and(|e| e.seq >= k) {
                break;
            }
            // Lockstep waits in 100 ms slices, beating its heart: waiting for its input is not
            // being hung.
            let slice = match self.mode {
                Mode::Lockstep => give_up.min(clock::now_ns() + 100_000_000),
                Mode::Realtime => give_up,
            };
            if self.ports.est.wait_until(self.strategy, slice)? == Wait::TimedOut {
                if clock::now_ns() >= give_up {
                    break;
                }
                control.heartbeat(
                    NodeState::Running,
                    self.last_tick,
                    self.paths.latency.misses,
                )?;
                control.poll()?;
                if control.stop {
                    break;
                }
            }
        }
        self.paths.estimate_wait.record(clock::now_ns() - w0);
        Ok(())
    }

    /// The torque that answers `joint_state` (a hold if the estimate is stale), its telemetry first,
    /// then the torque, with the injected faults.
    fn answer(&mut self, joint_state: &JointState) -> Result<(), IpcError> {
        let k = joint_state.seq;
        let t0 = clock::now_ns();
        let q = JointVector::from_column_slice(&joint_state.q);
        let qd = JointVector::from_column_slice(&joint_state.qd);
        let fresh = self.est.filter(|e| e.seq + self.stale_ticks >= k);
        let (cmd, out, mode) = match fresh {
            Some(e) => {
                let input = ControllerInput {
                    q,
                    qd,
                    estimate: contract::motion(&e.p, &e.r),
                    u_e: Vector6::from_column_slice(&e.u_e),
                    // A code this build does not know (another observer's) counts as lost.
                    vision: VisionState::try_from(e.vision).unwrap_or(VisionState::Lost),
                };
                let (cmd, out) = self.ctrl.on_tick(&input);
                (cmd, Some(out), out.mode)
            }
            None => match self.ctrl.stale_hold(&q, &qd) {
                (cmd, Some(out)) => (cmd, Some(out), ControllerMode::StaleHold),
                (cmd, None) => {
                    self.holds += 1;
                    (cmd, None, ControllerMode::StaleHold)
                }
            },
        };
        let c_ns = clock::now_ns() - t0;
        self.paths.compute.record(c_ns);
        if out.is_some_and(|o| o.mode != ControllerMode::Track) {
            self.holds += 1;
        }
        // Lockstep: telemetry first, so that the observer has u_c of tick k before the plant
        // moves to k + 1 (the run is then deterministic). Realtime: the torque first, off
        // the plant's round trip; the observer takes the newest u_c, and telemetry k follows
        // torque k by microseconds, a period before state k + 1.
        let lockstep = self.mode == Mode::Lockstep;
        if lockstep {
            self.publish_telemetry(joint_state, mode, c_ns, out.as_ref())?;
        }
        // Injected faults: a NaN torque once; torques held back past the deadline.
        let mut cmd = cmd;
        if self.faults.nan_ticks.contains(&k) {
            cmd = JointVector::from_fn(|j, _| if j < self.ctrl.dof() { f64::NAN } else { 0.0 });
        }
        if self.mode == Mode::Realtime && self.faults.late.iter().any(|r| r.contains(&k)) {
            clock::sleep_until(joint_state.publish_ns + self.torque_deadline_ns + 100_000);
        }
        let publish_ns = clock::now_ns();
        self.ports.tau.publish(&TorqueCommand {
            seq: k,
            publish_ns,
            tau: cmd.into(),
            mode: mode.code(),
            n: self.ctrl.dof() as u32,
            sample: 0,
        })?;
        if !lockstep {
            self.publish_telemetry(joint_state, mode, c_ns, out.as_ref())?;
        }
        self.paths
            .latency
            .record(publish_ns.saturating_sub(joint_state.publish_ns));
        Ok(())
    }
}

impl ControllerProcess {
    fn publish_telemetry(
        &mut self,
        joint_state: &JointState,
        mode: ControllerMode,
        c_ns: u64,
        out: Option<&ControllerOutput>,
    ) -> Result<(), IpcError> {
        let mut tel = telemetry(joint_state.seq, mode, c_ns, out, self.ctrl.theta_hat());
        tel.publish_ns = clock::now_ns();
        tel.latency_ns = tel.publish_ns.saturating_sub(joint_state.publish_ns);
        self.ports.tel.publish(&tel)
    }
}

/// The telemetry sample of tick k (the law's internals when it ran, zeros for a hold).
fn telemetry(
    k: u64,
    mode: ControllerMode,
    compute_ns: u64,
    out: Option<&ControllerOutput>,
    theta_now: Option<&model::robot::Theta>,
) -> ControllerTelemetry {
    let mut tel = ControllerTelemetry {
        seq: k,
        mode: mode.code(),
        compute_ns,
        ..Default::default()
    };
    // The parameters the law used; a stale hold ran no law: the parameters as they stand.
    if let Some(t) = out.map(|o| &o.theta_hat).or(theta_now) {
        tel.theta_hat.copy_from_slice(t.as_slice());
    }
    if let Some(o) = out {
        tel.u_c = o.u_c.into();
        tel.e_c = o.e_c.into();
        tel.xi = o.xi.into();
        tel.qd_r = o.qd_r.into();
        tel.qdd_r = o.qdd_r.into();
        tel.u_s.copy_from_slice(o.u_s.as_slice());
        tel.jacobian_condition = o.jacobian_condition;
        tel.saturated = u32::from(o.saturated);
    }
    tel
}
