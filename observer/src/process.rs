//! The observer process: on each joint state, propagates eq. (17) to its tick, corrects
//! from the camera frames that arrived, and publishes the estimate.

use crate::{FrameInput, ObserverStepper};
use model::camera::Features;
use model::robot::JointVector;
use nalgebra::Vector6;
use runtime::clock::{self, Strategy};
use runtime::contract::{
    self, CameraFrame, ControllerTelemetry, JointState, NodeState, PoseEstimate, Role, flags,
    services,
};
use runtime::driver::{
    Context, Control, DrivenProcess, Flow, JointStateInput, Mode, Next, OnStop, ProcessError,
    Summary,
};
use runtime::ipc::{IpcError, Publisher, Subscriber, Wait};
use runtime::monitor::{Path, PathId};
use runtime::summary::{ObserverFigures, RoleFigures};

/// Frames that can arrive in one tick (more is a backlog after a stall).
const MAX_FRAMES_PER_TICK: usize = 8;

struct Ports {
    joint_state: JointStateInput,
    frame: Subscriber<CameraFrame>,
    tel: Subscriber<ControllerTelemetry>,
    est: Publisher<PoseEstimate>,
}

struct Paths {
    vision: Path,
    input_age: Path,
    compute: Path,
}

pub struct ObserverProcess {
    ports: Ports,
    paths: Paths,
    obs: ObserverStepper,
    mode: Mode,
    strategy: Strategy,
    lockstep_wait_ns: u64,
    period_ns: u64,
    /// Frames announced by the joint states (flag FRAME) and frames taken, since this process
    /// started.
    frames_due: u64,
    frames_taken: u64,
    rejoin: bool,
    /// The observer is fed the commanded u_c of the last tick (else the measured velocity).
    commanded: bool,
    frames: [CameraFrame; MAX_FRAMES_PER_TICK],
    feats: [Features; MAX_FRAMES_PER_TICK],
    u_c_prev: Vector6<f64>,
    /// The capture time of the last accepted frame, kept until the next one.
    frame_capture_ns: u64,
    last_tick: u64,
    /// The first joint state was handled.
    running: bool,
}

impl DrivenProcess for ObserverProcess {
    const ROLE: Role = Role::Observer;

    fn open(cx: &Context<'_>) -> Result<Self, ProcessError> {
        let (s, args) = (cx.scenario, cx.args);
        let ports = Ports {
            joint_state: JointStateInput::create(cx, OnStop::WhenIdle)?,
            frame: Subscriber::create(cx.node, services::CAMERA_FRAME, MAX_FRAMES_PER_TICK)?,
            tel: Subscriber::create(cx.node, services::CONTROLLER_TELEMETRY, 4)?,
            est: Publisher::create(cx.node, services::POSE_ESTIMATE)?,
        };
        let vision_deadline = u64::from(s.spec.deadlines.vision_us) * 1000;
        // Lockstep measures the paths but has no deadlines to enforce.
        let paths = Paths {
            vision: Path::new(
                PathId::VisionCaptureToEstimate,
                (args.mode == Mode::Realtime).then_some(vision_deadline),
            ),
            input_age: Path::new(PathId::ObserverInputAge, None),
            compute: Path::new(PathId::ObserverStep, None),
        };
        Ok(Self {
            ports,
            paths,
            obs: ObserverStepper::from_scenario(s),
            mode: args.mode,
            strategy: args.strategy,
            lockstep_wait_ns: args.lockstep_wait_ns(),
            period_ns: (s.period_s * 1e9).round() as u64,
            frames_due: 0,
            frames_taken: 0,
            rejoin: args.rejoin,
            commanded: s.spec.observer.velocity_input
                == runtime::scenario::VelocityInput::Commanded,
            frames: [CameraFrame::default(); MAX_FRAMES_PER_TICK],
            feats: [Features {
                n: 0,
                f: [nalgebra::Vector2::zeros(); model::camera::MAX_POINTS],
                visibility: [model::camera::Visibility::Dropped; model::camera::MAX_POINTS],
            }; MAX_FRAMES_PER_TICK],
            u_c_prev: Vector6::zeros(),
            frame_capture_ns: 0,
            last_tick: 0,
            running: false,
        })
    }

    fn connect(&self) -> Result<(), IpcError> {
        self.ports.joint_state.update_connections()?;
        self.ports.frame.update_connections()?;
        self.ports.tel.update_connections()?;
        self.ports.est.update_connections()
    }

    fn wait(&mut self, _: &mut Control, _: Option<u64>) -> Result<Option<u64>, ProcessError> {
        Ok(self.ports.joint_state.wait_to_start()?)
    }

    fn tick(&mut self, control: &mut Control) -> Result<Flow, ProcessError> {
        let misses = self.paths.vision.misses;
        let joint_state = match self
            .ports
            .joint_state
            .next(control, self.last_tick, misses)?
        {
            Next::State(joint_state) => joint_state,
            Next::Stopped => return Ok(Flow::Done),
            Next::Idle => {
                // A controller that joined meanwhile (a restart) gets the newest estimate
                // from the topic's history.
                self.ports.est.update_connections()?;
                return Ok(Flow::Continue);
            }
        };
        let recv = clock::now_ns();
        let rejoined_here = !std::mem::replace(&mut self.running, true) && self.rejoin;
        if rejoined_here {
            // A restarted observer: the scenario's initial estimate, at this tick.
            self.obs.rejoin(
                joint_state.seq,
                &JointVector::from_column_slice(&joint_state.q),
                &JointVector::from_column_slice(&joint_state.qd),
            );
        }
        self.paths
            .input_age
            .record(recv.saturating_sub(joint_state.publish_ns));
        // A restarted observer's first state came from the topic's history: its frame went
        // out before this process subscribed and never comes (frames keep no history), so it
        // is not waited for (a lockstep wait for it outlasted the plant's wait for torque k).
        // If it is there after all, the step takes it.
        if !rejoined_here {
            self.await_frame(control, &joint_state)?;
        }
        if control.stop {
            return Ok(Flow::Done);
        }
        self.step(&joint_state)?;
        self.last_tick = joint_state.seq;
        Ok(Flow::after(&joint_state))
    }

    fn summary(&self) -> Summary<'_> {
        let p = &self.paths;
        let o = &self.obs.observer;
        Summary {
            paths: vec![&p.vision, &p.input_age, &p.compute],
            published: vec![("pose_estimate", self.ports.est.sent)],
            figures: RoleFigures::Observer(ObserverFigures {
                rejoined: self.rejoin,
                last_tick: self.last_tick,
                frames_accepted: o.frames_accepted,
                frames_rejected: o.frames_rejected,
            }),
            tick: self.last_tick,
            misses: p.vision.misses,
            exit: std::process::ExitCode::SUCCESS,
        }
    }
}

impl ObserverProcess {
    /// Lockstep: a state flagged FRAME follows its tick's frame. On one host the frame is
    /// there first; across a link it may come after the state, so wait for it, up to the
    /// lockstep wait. A frame that does not come by then is given up (the estimate propagates
    /// without it, as for a lost frame) and not waited for again.
    fn await_frame(
        &mut self,
        control: &mut Control,
        joint_state: &JointState,
    ) -> Result<(), IpcError> {
        if self.mode != Mode::Lockstep || joint_state.flags & flags::FRAME == 0 {
            return Ok(());
        }
        self.frames_due += 1;
        let give_up = clock::now_ns() + self.lockstep_wait_ns;
        while self.frames_taken < self.frames_due && !self.ports.frame.has_samples()? {
            let slice = give_up.min(clock::now_ns() + 100_000_000);
            if self.ports.frame.wait_until(self.strategy, slice)? == Wait::TimedOut {
                if clock::now_ns() >= give_up {
                    self.frames_due -= 1;
                    break;
                }
                // Waiting for its input is not being hung.
                control.heartbeat(NodeState::Running, self.last_tick, self.paths.vision.misses)?;
                control.poll()?;
                if control.stop {
                    break;
                }
            }
        }
        Ok(())
    }

    /// Takes the frames that arrived (every frame published up to this tick is already here:
    /// the plant sends it first) and returns how many.
    fn take_frames(&mut self) -> Result<usize, IpcError> {
        let mut n = 0;
        while n < MAX_FRAMES_PER_TICK {
            match self.ports.frame.receive()? {
                Some(f) => {
                    self.frames[n] = f;
                    n += 1;
                }
                None => break,
            }
        }
        for i in 0..n {
            self.feats[i] = self.frames[i].to_features();
        }
        self.frames_taken += n as u64;
        Ok(n)
    }

    /// The observer's step for joint state `joint_state` and the estimate it publishes.
    fn step(&mut self, joint_state: &JointState) -> Result<(), IpcError> {
        let t0 = clock::now_ns();
        let n = self.take_frames()?;
        if self.commanded {
            // u_c of tick k−1; in lockstep it was published before torque k−1, hence before
            // this state.
            while let Some(t) = self.ports.tel.receive()? {
                if t.seq + 1 == joint_state.seq || self.mode == Mode::Realtime {
                    self.u_c_prev = Vector6::from_column_slice(&t.u_c);
                }
            }
        }
        let (frames, feats) = (&self.frames, &self.feats);
        let inputs: [FrameInput<'_>; MAX_FRAMES_PER_TICK] = std::array::from_fn(|i| FrameInput {
            seq: frames[i].seq,
            capture_tick: frames[i].capture_tick,
            features: &feats[i],
        });
        let q = JointVector::from_column_slice(&joint_state.q);
        let qd = JointVector::from_column_slice(&joint_state.qd);
        let (est, accepted) =
            self.obs
                .on_tick(joint_state.seq, &q, &qd, &self.u_c_prev, &inputs[..n]);
        let (p, r) = contract::motion_arrays(&est.pose);
        let last_accepted_capture = if accepted > 0 {
            (0..n)
                .rev()
                .find(|&i| Some(frames[i].seq) == est.frame_seq)
                .map(|i| frames[i].capture_ns)
        } else {
            None
        };
        if let Some(c) = last_accepted_capture {
            self.frame_capture_ns = c;
        }
        self.paths.compute.record(clock::now_ns() - t0);
        let publish_ns = clock::now_ns();
        self.ports.est.publish(&PoseEstimate {
            seq: joint_state.seq,
            publish_ns,
            p,
            r,
            u_e: est.u_e.into(),
            frame_seq: est.frame_seq.map_or(-1, |x| x as i64),
            frame_capture_ns: self.frame_capture_ns,
            frames_accepted: self.obs.observer.frames_accepted,
            frames_rejected: self.obs.observer.frames_rejected,
            vision_age_ns: est.age_ticks * self.period_ns,
            vision: est.vision.code(),
            reinitialisations: est.reinitialisations as u32,
            sample: 0,
        })?;
        if let Some(c) = last_accepted_capture {
            self.paths.vision.record(publish_ns.saturating_sub(c));
        }
        Ok(())
    }
}
