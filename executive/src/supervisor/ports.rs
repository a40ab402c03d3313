//! What the supervision loop works with: the executive's own ports on the run's topics, the
//! run log's channels, and what it keeps of the run while it goes (the recorder).

use super::metrics::MetricsServer;
use super::recorder::Recorder;
use crate::runlog::{Channel, Derived, Logged, RunLog};
use crate::viewer::ViewerChannels;
use runtime::clock;
use runtime::contract::{
    CameraFrame, Command, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, services,
};
use runtime::ipc::{IpcError, Publisher, Subscriber};
use runtime::scenario::Scenario;

/// The executive's own ports: a recorder subscriber per topic and the control publisher.
pub struct OwnPorts {
    pub joint_state: Subscriber<JointState>,
    pub cf: Subscriber<CameraFrame>,
    pub pe: Subscriber<PoseEstimate>,
    pub tc: Subscriber<TorqueCommand>,
    pub tel: Subscriber<ControllerTelemetry>,
    pub gt: Subscriber<GroundTruth>,
    pub status: Subscriber<NodeStatus>,
    pub control: Publisher<RunControl>,
    /// Every command on run_control, the executive's own among them: another publisher's
    /// (a client's STOP) is recorded apart and noted.
    pub control_in: Subscriber<RunControl>,
    /// The executive's own commands (seq, publish_ns), to tell them from others'.
    sent: Vec<(u64, u64)>,
    /// The newest tick recorded, for a lockstep plant not to run ahead of the recording.
    pub recorded: Publisher<runtime::contract::Recorded>,
}

impl OwnPorts {
    pub(super) fn create(
        node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    ) -> Result<Self, IpcError> {
        let buf = runtime::ipc::RECORDER_BUFFER;
        Ok(Self {
            joint_state: Subscriber::create(node, services::JOINT_STATE, buf)?,
            cf: Subscriber::create(node, services::CAMERA_FRAME, buf)?,
            pe: Subscriber::create(node, services::POSE_ESTIMATE, buf)?,
            tc: Subscriber::create(node, services::TORQUE_COMMAND, buf)?,
            tel: Subscriber::create(node, services::CONTROLLER_TELEMETRY, buf)?,
            gt: Subscriber::create(node, services::GROUND_TRUTH, buf)?,
            status: Subscriber::create(node, services::NODE_STATUS, 64)?,
            control: Publisher::create(node, services::RUN_CONTROL)?,
            control_in: Subscriber::create(node, services::RUN_CONTROL, 16)?,
            sent: vec![],
            recorded: Publisher::create(node, services::RECORDED)?,
        })
    }

    pub(super) fn ports<'a>(
        &'a mut self,
        log: &'a mut RunLog,
        channels: Chans,
        viewer: ViewerChannels,
        metrics: Option<&'a MetricsServer>,
    ) -> Ports<'a> {
        Ports {
            own: self,
            log,
            channels,
            viewer,
            metrics,
        }
    }
}

/// The run log's channels.
#[derive(Clone, Copy)]
pub struct Chans {
    pub joint_state: Channel,
    pub cf: Channel,
    pub pe: Channel,
    pub tc: Channel,
    pub tel: Channel,
    pub gt: Channel,
    pub control: Channel,
    /// Commands on run_control from another publisher than the executive.
    pub control_others: Derived,
    pub status: Channel,
}

/// The run log's topic for the commands another publisher (a client) sent on run_control.
pub const OTHERS_CONTROL_TOPIC: &str = "/clients/run_control";

/// What the supervision loop works with: the executive's ports, the run log, its channels
/// (the recorded topics' and those derived for viewers), the metrics endpoint.
pub struct Ports<'a> {
    pub own: &'a mut OwnPorts,
    pub log: &'a mut RunLog,
    pub channels: Chans,
    pub viewer: ViewerChannels,
    pub metrics: Option<&'a MetricsServer>,
}

impl Ports<'_> {
    /// Publishes a run-control command and logs it.
    pub fn send(&mut self, command: Command, start_ns: u64) -> Result<(), IpcError> {
        let c = RunControl {
            seq: self.own.control.sent + 1,
            publish_ns: clock::now_ns(),
            command: command.code(),
            _reserved: 0,
            start_ns,
        };
        self.own.control.publish(&c)?;
        self.log.write(self.channels.control, &c, c.publish_ns);
        // A run sends a handful of commands; the bound only guards a loop gone wrong.
        if self.own.sent.len() < 1024 {
            self.own.sent.push((c.seq, c.publish_ns));
        }
        Ok(())
    }

    /// Commands on run_control that another publisher sent: each on its own channel of the
    /// run log and in the report's events (the executive's own are logged as it sends them).
    pub fn others_commands(&mut self, recording: &mut Recording) -> Result<(), IpcError> {
        while let Some(c) = self.own.control_in.receive()? {
            if self.own.sent.contains(&(c.seq, c.publish_ns)) {
                continue;
            }
            self.log
                .write_side(self.channels.control_others, &c, clock::now_ns());
            let what = Command::try_from(c.command).map_or_else(
                |_| format!("command {}", c.command),
                |k| k.name().to_uppercase(),
            );
            recording.note(format!(
                "{what} on vfx/run_control from another publisher (its seq {}), recorded on {OTHERS_CONTROL_TOPIC}",
                c.seq
            ));
        }
        Ok(())
    }

    /// The status samples waiting, logged.
    pub fn statuses(&mut self) -> Result<Vec<NodeStatus>, IpcError> {
        let mut v = vec![];
        while let Some(st) = self.own.status.receive()? {
            self.log.write(self.channels.status, &st, clock::now_ns());
            v.push(st);
        }
        Ok(v)
    }
}

/// What the supervision loop keeps: the recorder (bounded) and how the run ended.
pub struct Recording {
    pub recorder: Recorder,
    pub stopped_by_user: bool,
    /// The first output write that failed (the run was stopped for it).
    pub write_error: Option<String>,
    /// Wall-clock time from tick 0 to the final state (or the last state recorded).
    pub wall_s: f64,
    /// The read-only link to monitoring hosts (`--monitor-listen`), as the report shows it.
    pub monitor: Option<serde_json::Value>,
    /// The process on another host: how often its agent started it again (seen by the new
    /// pid in its status).
    pub remote_restarts: u64,
}

impl Recording {
    pub fn tick(&self) -> u64 {
        self.recorder.tick()
    }

    pub fn note(&mut self, text: String) {
        self.recorder.note(text);
    }

    pub fn injected(&mut self, tick: u64, text: String) {
        self.recorder.injected(tick, text);
    }
}

pub fn drain<T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Logged>(
    sub: &Subscriber<T>,
    log: &mut RunLog,
    channel: Channel,
    mut on: impl FnMut(&T, &mut RunLog, u64),
) -> Result<(), IpcError> {
    while let Some(x) = sub.receive()? {
        let recv = clock::now_ns();
        log.write(channel, &x, recv);
        on(&x, log, recv);
    }
    Ok(())
}

/// Everything waiting on the recorded topics, ground truth first (the plant publishes it
/// before the state of the same tick); then the ticks every topic has reached become rows.
pub fn drain_all(
    ports: &mut Ports<'_>,
    recording: &mut Recording,
    scenario: &Scenario,
) -> Result<(), IpcError> {
    let c = ports.channels;
    let r = &mut recording.recorder;
    let v = &mut ports.viewer;
    drain(&ports.own.gt, ports.log, c.gt, |x, log, recv| {
        r.ground_truth(scenario, x);
        v.ground_truth(log, x, recv, r.last_pe.as_ref());
    })?;
    drain(&ports.own.cf, ports.log, c.cf, |x, log, recv| {
        r.camera_frame(x);
        v.camera_frame(log, x, recv, r.last_pe.as_ref());
    })?;
    drain(
        &ports.own.joint_state,
        ports.log,
        c.joint_state,
        |x, log, recv| {
            r.joint_state(scenario, x);
            v.joint_state(log, x, recv, r.last_pe.as_ref());
        },
    )?;
    drain(&ports.own.pe, ports.log, c.pe, |x, _, _| {
        r.pose_estimate(scenario, x)
    })?;
    drain(&ports.own.tel, ports.log, c.tel, |x, log, recv| {
        r.telemetry(scenario, x);
        v.telemetry(log, x, recv);
    })?;
    drain(&ports.own.tc, ports.log, c.tc, |x, _, _| {
        r.torque(scenario, x)
    })?;
    r.settle(scenario);
    ports.others_commands(recording)?;
    Ok(())
}
