//! The controller process: on each joint state and the estimate for the same tick, computes
//! the robust torque and publishes its telemetry, then the torque.

use controller::{ControllerInput, ControllerNode, Mode as CtrlMode};
use executive::clock;
use executive::contract::{
    self, ControllerTelemetry, JointState, PoseEstimate, TorqueCommand, flags, role, services,
    state,
};
use executive::ipc::{Publisher, Subscriber, Wait};
use executive::monitor::Path;
use executive::node::{self, Control, Mode, NodeArgs};
use executive::scenario::FaultKind;
use model::robot::JointVector;
use nalgebra::Vector6;
use std::process::ExitCode;

/// `TorqueCommand.mode` for a hold on a stale estimate.
const MODE_STALE: u32 = 3;

fn main() -> ExitCode {
    node::main(
        "controller",
        "Passivity-based visual feedback with the saturation-type robust torque law",
        run,
    )
}

fn run(args: &NodeArgs) -> Result<ExitCode, String> {
    let s = args.load_scenario()?;
    let run = args.run()?;
    let node = node::node(&run, "controller")?;
    let ipc = |e: executive::ipc::IpcError| format!("controller: {e}");
    let js_sub = Subscriber::<JointState>::create(&node, services::JOINT_STATE, 4).map_err(ipc)?;
    let est_sub =
        Subscriber::<PoseEstimate>::create(&node, services::POSE_ESTIMATE, 4).map_err(ipc)?;
    let mut tel_pub =
        Publisher::<ControllerTelemetry>::create(&node, services::CONTROLLER_TELEMETRY)
            .map_err(ipc)?;
    let mut tau_pub =
        Publisher::<TorqueCommand>::create(&node, services::TORQUE_COMMAND).map_err(ipc)?;
    let mut control = Control::new(&node, role::CONTROLLER).map_err(ipc)?;
    let ctrl = ControllerNode::from_scenario(&s);
    let period_ns = (s.period_s * 1e9).round() as u64;
    let torque_deadline = u64::from(s.spec.deadlines.torque_us) * 1000;
    let stale_ticks = u64::from(s.spec.deadlines.estimate_us) * 1000 / period_ns;
    let mut latency = Path::new(
        "state_to_torque_published",
        (args.mode == Mode::Realtime).then_some(torque_deadline),
    );
    let mut estimate_wait = Path::new("controller_estimate_wait", None);
    let mut compute = Path::new("controller_step", None);
    let mut holds = 0u64;
    let h = s.period_s;
    let nan_ticks: Vec<u64> = s
        .spec
        .faults
        .iter()
        .filter(|f| f.kind == FaultKind::NanTorque)
        .map(|f| f.tick(h))
        .collect();
    let late: Vec<std::ops::Range<u64>> = s
        .spec
        .faults
        .iter()
        .filter(|f| f.kind == FaultKind::LateTorque)
        .map(|f| f.tick(h)..f.tick(h) + u64::from(f.ticks))
        .collect();
    let rt = args.setup_realtime("controller");

    let mut est: Option<PoseEstimate> = None;
    let mut last_tick = 0u64;
    let mut running = false;
    loop {
        if !running {
            control.update_connections().map_err(ipc)?;
            js_sub.update_connections().map_err(ipc)?;
            est_sub.update_connections().map_err(ipc)?;
            tel_pub.update_connections().map_err(ipc)?;
            tau_pub.update_connections().map_err(ipc)?;
            control.ready().map_err(ipc)?;
        } else {
            control
                .heartbeat(state::RUNNING, last_tick, latency.misses)
                .map_err(ipc)?;
        }
        control.poll().map_err(ipc)?;
        if control.stop {
            // Controller first: stop answering; the plant holds and goes to its safe stop.
            break;
        }
        if js_sub
            .wait_until(args.strategy, clock::now_ns() + 100_000_000)
            .map_err(ipc)?
            == Wait::TimedOut
        {
            continue;
        }
        let js = match args.mode {
            Mode::Lockstep => js_sub.receive().map_err(ipc)?,
            Mode::Realtime => js_sub.latest().map_err(ipc)?,
        };
        let Some(js) = js else { continue };
        if !running {
            running = true;
            control.status(state::RUNNING, js.seq, 0).map_err(ipc)?;
        }
        let k = js.seq;
        // The estimate for tick k: lockstep waits for it; realtime waits until 40 % of the
        // torque deadline, then makes do with the newest one if it is fresh enough — and does
        // not wait at all for an observer that already missed the last tick (stalled or gone):
        // the wait's timeout is coarse (see `Subscriber::wait_until`) and must not eat the
        // plant's deadline.
        let w0 = clock::now_ns();
        let give_up = match args.mode {
            Mode::Lockstep => w0 + 10_000_000_000,
            Mode::Realtime if est.is_some_and(|e| e.seq + 1 < k) => w0,
            Mode::Realtime => js.publish_ns + torque_deadline * 4 / 10,
        };
        while est.is_none_or(|e| e.seq < k) {
            while let Some(e) = est_sub.receive().map_err(ipc)? {
                est = Some(e);
            }
            if est.is_some_and(|e| e.seq >= k) {
                break;
            }
            // Lockstep waits in 100 ms slices, beating its heart: waiting for its input is not
            // being hung.
            let slice = match args.mode {
                Mode::Lockstep => give_up.min(clock::now_ns() + 100_000_000),
                Mode::Realtime => give_up,
            };
            if est_sub.wait_until(args.strategy, slice).map_err(ipc)? == Wait::TimedOut {
                if clock::now_ns() >= give_up {
                    break;
                }
                control
                    .heartbeat(state::RUNNING, last_tick, latency.misses)
                    .map_err(ipc)?;
                control.poll().map_err(ipc)?;
                if control.stop {
                    break;
                }
            }
        }
        estimate_wait.record(clock::now_ns() - w0);
        let t0 = clock::now_ns();
        let q = JointVector::from_column_slice(&js.q);
        let qd = JointVector::from_column_slice(&js.qd);
        let fresh = est.filter(|e| e.seq + stale_ticks >= k);
        let (cmd, out, mode) = match fresh {
            Some(e) => {
                let input = ControllerInput {
                    q,
                    qd,
                    estimate: contract::motion(&e.p, &e.r),
                    u_e: Vector6::from_column_slice(&e.u_e),
                };
                let (cmd, out) = ctrl.on_tick(&input);
                (cmd, Some(out), out.mode as u32)
            }
            None => {
                holds += 1;
                let cmd = match &ctrl {
                    ControllerNode::Arm(c) => c.hold_torque(&q, &qd),
                    ControllerNode::Free { .. } => Vector6::zeros(),
                };
                (cmd, None, MODE_STALE)
            }
        };
        let c_ns = clock::now_ns() - t0;
        compute.record(c_ns);
        let mut tel = ControllerTelemetry {
            seq: k,
            mode,
            compute_ns: c_ns,
            ..Default::default()
        };
        if let Some(o) = &out {
            tel.u_c = o.u_c.into();
            tel.e_c = o.e_c.into();
            tel.xi = o.xi.into();
            tel.qd_r = o.qd_r.into();
            tel.qdd_r = o.qdd_r.into();
            tel.u_s.copy_from_slice(o.u_s.as_slice());
            tel.jacobian_condition = o.jacobian_condition;
            tel.saturated = u32::from(o.saturated);
            if o.mode != CtrlMode::Track {
                holds += 1;
            }
        }
        tel.publish_ns = clock::now_ns();
        tel.latency_ns = tel.publish_ns.saturating_sub(js.publish_ns);
        // Telemetry first: the observer reads u_c of tick k before the plant moves to k + 1.
        tel_pub.publish(&tel).map_err(ipc)?;
        // Injected faults: a NaN torque once; torques held back past the deadline.
        let mut cmd = cmd;
        if nan_ticks.contains(&k) {
            cmd = Vector6::repeat(f64::NAN);
        }
        if args.mode == Mode::Realtime && late.iter().any(|r| r.contains(&k)) {
            clock::sleep_until(js.publish_ns + torque_deadline + 100_000);
        }
        let publish_ns = clock::now_ns();
        tau_pub
            .publish(&TorqueCommand {
                seq: k,
                publish_ns,
                tau: cmd.into(),
                mode,
                _reserved: 0,
                sample: 0,
            })
            .map_err(ipc)?;
        latency.record(publish_ns.saturating_sub(js.publish_ns));
        last_tick = k;
        if js.flags & flags::FINAL != 0 {
            break;
        }
    }
    let extra = serde_json::json!({
        "pid": std::process::id(),
        "rejoined": args.rejoin,
        "realtime": { "fifo": rt.fifo, "pinned": rt.pinned, "memory_locked": rt.memory_locked, "warnings": rt.warnings },
        "last_tick": last_tick,
        "hold_ticks": holds,
        // node_status counts the DONE status that follows the summary.
        "published": {
            "torque_command": tau_pub.sent,
            "controller_telemetry": tel_pub.sent,
            "node_status": control.status_sent() + 1,
        },
    });
    node::write_summary(
        &args.run_dir,
        "controller",
        &[&latency, &estimate_wait, &compute],
        extra,
    )
    .map_err(|e| {
        format!(
            "controller: writing the summary to {}: {e}",
            args.run_dir.display()
        )
    })?;
    control
        .status(state::DONE, last_tick, latency.misses)
        .map_err(ipc)?;
    Ok(ExitCode::SUCCESS)
}
