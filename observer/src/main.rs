//! The observer process: on each joint state, propagates eq. (17) to its tick, corrects
//! from the camera frames that arrived, and publishes the estimate.

use executive::clock;
use executive::contract::{
    self, CameraFrame, ControllerTelemetry, JointState, PoseEstimate, flags, role, services, state,
};
use executive::ipc::{Publisher, Subscriber, Wait};
use executive::monitor::Path;
use executive::node::{self, Control, Mode, NodeArgs};
use model::camera::Features;
use model::robot::JointVector;
use nalgebra::Vector6;
use observer::{FrameInput, ObserverNode};
use std::process::ExitCode;

/// Frames that can arrive in one tick (more is a backlog after a stall).
const MAX_FRAMES_PER_TICK: usize = 8;

fn main() -> ExitCode {
    node::main(
        "observer",
        "The nonlinear visual motion observer, eqs. (17) and (23)",
        run,
    )
}

fn run(args: &NodeArgs) -> Result<ExitCode, String> {
    let s = args.load_scenario()?;
    let run = args.run()?;
    let node = node::node(&run, "observer")?;
    let ipc = |e: executive::ipc::IpcError| format!("observer: {e}");
    let js_sub = Subscriber::<JointState>::create(&node, services::JOINT_STATE, 4).map_err(ipc)?;
    let frame_sub =
        Subscriber::<CameraFrame>::create(&node, services::CAMERA_FRAME, MAX_FRAMES_PER_TICK)
            .map_err(ipc)?;
    let tel_sub =
        Subscriber::<ControllerTelemetry>::create(&node, services::CONTROLLER_TELEMETRY, 4)
            .map_err(ipc)?;
    let mut est_pub =
        Publisher::<PoseEstimate>::create(&node, services::POSE_ESTIMATE).map_err(ipc)?;
    let mut control = Control::new(&node, role::OBSERVER).map_err(ipc)?;
    let mut obs = ObserverNode::from_scenario(&s);
    let vision_deadline = u64::from(s.spec.deadlines.vision_us) * 1000;
    // Lockstep measures the paths but has no deadlines to enforce.
    let mut vision = Path::new(
        "vision_capture_to_estimate",
        (args.mode == Mode::Realtime).then_some(vision_deadline),
    );
    let mut input_age = Path::new("observer_input_age", None);
    let mut compute = Path::new("observer_step", None);
    let commanded = s.spec.observer.velocity_input == executive::scenario::VelocityInput::Commanded;
    let rt = args.setup_realtime("observer");

    let mut frames = [CameraFrame::default(); MAX_FRAMES_PER_TICK];
    let mut feats = [Features {
        n: 0,
        f: [nalgebra::Vector2::zeros(); model::camera::MAX_POINTS],
        visibility: [model::camera::Visibility::Dropped; model::camera::MAX_POINTS],
    }; MAX_FRAMES_PER_TICK];
    let mut u_c_prev = Vector6::zeros();
    // The capture time of the last accepted frame, kept until the next one.
    let mut frame_capture_ns = 0u64;
    let mut last_tick = 0u64;
    let mut running = false;
    loop {
        if !running {
            control.update_connections().map_err(ipc)?;
            js_sub.update_connections().map_err(ipc)?;
            frame_sub.update_connections().map_err(ipc)?;
            tel_sub.update_connections().map_err(ipc)?;
            est_pub.update_connections().map_err(ipc)?;
            control.ready().map_err(ipc)?;
        } else {
            control
                .heartbeat(state::RUNNING, last_tick, vision.misses)
                .map_err(ipc)?;
        }
        control.poll().map_err(ipc)?;
        if control.stop && !running {
            return Ok(ExitCode::SUCCESS);
        }
        if js_sub
            .wait_until(args.strategy, clock::now_ns() + 100_000_000)
            .map_err(ipc)?
            == Wait::TimedOut
        {
            if control.stop {
                break;
            }
            // A controller that joined meanwhile (a restart) gets the newest estimate from the
            // topic's history.
            est_pub.update_connections().map_err(ipc)?;
            continue;
        }
        // Lockstep handles every state in order; realtime skips to the newest.
        let js = match args.mode {
            Mode::Lockstep => js_sub.receive().map_err(ipc)?,
            Mode::Realtime => js_sub.latest().map_err(ipc)?,
        };
        let Some(js) = js else { continue };
        let recv = clock::now_ns();
        if !running {
            running = true;
            if args.rejoin {
                // A restarted observer: the scenario's initial estimate, at this tick.
                obs.rejoin(
                    js.seq,
                    &JointVector::from_column_slice(&js.q),
                    &JointVector::from_column_slice(&js.qd),
                );
            }
            control.status(state::RUNNING, js.seq, 0).map_err(ipc)?;
        }
        input_age.record(recv.saturating_sub(js.publish_ns));
        let t0 = clock::now_ns();
        // Every frame published up to this tick is already here: the plant sends it first.
        let mut n = 0;
        while n < MAX_FRAMES_PER_TICK {
            match frame_sub.receive().map_err(ipc)? {
                Some(f) => {
                    frames[n] = f;
                    n += 1;
                }
                None => break,
            }
        }
        for i in 0..n {
            feats[i] = frames[i].to_features();
        }
        let inputs: [FrameInput<'_>; MAX_FRAMES_PER_TICK] = std::array::from_fn(|i| FrameInput {
            seq: frames[i].seq,
            capture_tick: frames[i].capture_tick,
            features: &feats[i],
        });
        if commanded {
            // u_c of tick k−1; in lockstep it was published before torque k−1, hence before
            // this state.
            while let Some(t) = tel_sub.receive().map_err(ipc)? {
                if t.seq + 1 == js.seq || args.mode == Mode::Realtime {
                    u_c_prev = Vector6::from_column_slice(&t.u_c);
                }
            }
        }
        let q = JointVector::from_column_slice(&js.q);
        let qd = JointVector::from_column_slice(&js.qd);
        let (est, accepted) = obs.on_tick(js.seq, &q, &qd, &u_c_prev, &inputs[..n]);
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
            frame_capture_ns = c;
        }
        compute.record(clock::now_ns() - t0);
        let publish_ns = clock::now_ns();
        est_pub
            .publish(&PoseEstimate {
                seq: js.seq,
                publish_ns,
                p,
                r,
                u_e: est.u_e.into(),
                frame_seq: est.frame_seq.map_or(-1, |x| x as i64),
                frame_capture_ns,
                frames_accepted: obs.observer.frames_accepted,
                frames_rejected: obs.observer.frames_rejected,
                sample: 0,
            })
            .map_err(ipc)?;
        if let Some(c) = last_accepted_capture {
            vision.record(publish_ns.saturating_sub(c));
        }
        last_tick = js.seq;
        if js.flags & flags::FINAL != 0 {
            break;
        }
    }
    let extra = serde_json::json!({
        "realtime": { "fifo": rt.fifo, "pinned": rt.pinned, "memory_locked": rt.memory_locked, "warnings": rt.warnings },
        "pid": std::process::id(),
        "rejoined": args.rejoin,
        "last_tick": last_tick,
        "frames_accepted": obs.observer.frames_accepted,
        "frames_rejected": obs.observer.frames_rejected,
        // node_status counts the DONE status that follows the summary.
        "published": { "pose_estimate": est_pub.sent, "node_status": control.status_sent() + 1 },
    });
    node::write_summary(
        &args.run_dir,
        "observer",
        &[&vision, &input_age, &compute],
        extra,
    )
    .map_err(|e| {
        format!(
            "observer: writing the summary to {}: {e}",
            args.run_dir.display()
        )
    })?;
    control
        .status(state::DONE, last_tick, vision.misses)
        .map_err(ipc)?;
    Ok(ExitCode::SUCCESS)
}
