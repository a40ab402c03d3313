//! The plant process: owns the 1 kHz clock, publishes the joint state, camera frames and the
//! ground truth, applies the torque that answered each tick if it came in time and otherwise
//! holds the previous one; after too many consecutive misses it enters its safe stop.

use executive::clock::{self, PeriodicClock};
use executive::contract::{
    self, CameraFrame, GroundTruth, JointState, TorqueCommand, flags, role, services, state,
};
use executive::ipc::{Publisher, Subscriber, Wait};
use executive::monitor::Path;
use executive::node::{self, Control, Mode, NodeArgs};
use model::robot::JointVector;
use nalgebra::Vector6;
use plant::PlantNode;
use plant::node::Body;
use std::process::ExitCode;

/// How long lockstep waits for a torque before it decides the controller is gone.
const LOCKSTEP_TIMEOUT_NS: u64 = 10_000_000_000;

fn main() -> ExitCode {
    node::main(
        "plant",
        "The robot and its eye-in-hand camera (hardware-in-the-loop stand-in)",
        run,
    )
}

fn run(args: &NodeArgs) -> Result<ExitCode, String> {
    let s = args.load_scenario()?;
    let run = args.run()?;
    let node = node::node(&run, "plant")?;
    let ipc = |e: executive::ipc::IpcError| format!("plant: {e}");
    let mut js_pub = Publisher::<JointState>::create(&node, services::JOINT_STATE).map_err(ipc)?;
    let mut frame_pub =
        Publisher::<CameraFrame>::create(&node, services::CAMERA_FRAME).map_err(ipc)?;
    let mut gt_pub =
        Publisher::<GroundTruth>::create(&node, services::GROUND_TRUTH).map_err(ipc)?;
    let torque_sub =
        Subscriber::<TorqueCommand>::create(&node, services::TORQUE_COMMAND, 4).map_err(ipc)?;
    let mut control = Control::new(&node, role::PLANT).map_err(ipc)?;

    let mut plant = PlantNode::from_scenario(&s);
    let period_ns = (s.period_s * 1e9).round() as u64;
    let torque_deadline_ns = u64::from(s.spec.deadlines.torque_us) * 1000;
    let safe_stop_after = u64::from(s.spec.deadlines.safe_stop_after);
    let hold_damping = JointVector::from_column_slice(&s.spec.controller.hold_damping);
    let enforce = |d: u64| (args.mode == Mode::Realtime).then_some(d);
    let mut round_trip = Path::new("torque_round_trip", enforce(torque_deadline_ns));
    let mut warmup_round_trip = Path::new("warmup_torque_round_trip", enforce(torque_deadline_ns));
    let warmup_ticks = match args.mode {
        Mode::Realtime => u64::from(s.spec.deadlines.warmup_ms) * 1_000_000 / period_ns,
        Mode::Lockstep => 0,
    };
    // A wake-up later than one period is an overrun: the robot's interface was not served.
    let mut lateness = Path::new("plant_wakeup_lateness", enforce(period_ns));
    let mut compute = Path::new("plant_step", None);
    // Capture times of recent ticks, for frames published after the camera's latency.
    let ring = s.latency_ticks() as usize
        + (1.0 / (s.spec.camera.rate_hz * s.period_s)).ceil() as usize
        + 2;
    let mut tick_ns = vec![0u64; ring];

    // Ready: ports made; wait for the controller's torque publisher and for START.
    let start_ns = loop {
        control.update_connections().map_err(ipc)?;
        for p in [
            js_pub.update_connections(),
            frame_pub.update_connections(),
            gt_pub.update_connections(),
        ] {
            p.map_err(ipc)?;
        }
        torque_sub.update_connections().map_err(ipc)?;
        control.ready().map_err(ipc)?;
        if let Some(t) = control.poll().map_err(ipc)? {
            break t.max(clock::now_ns());
        }
        if control.stop {
            return Ok(ExitCode::SUCCESS);
        }
        if args.autostart && torque_sub.publishers() > 0 {
            // Give the observer and controller a moment to connect to our topics.
            std::thread::sleep(std::time::Duration::from_millis(200));
            break clock::now_ns();
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    let rt = args.setup_realtime("plant");
    let clk = PeriodicClock::new(start_ns, period_ns, 0);
    if args.mode == Mode::Realtime {
        clk.wait(0);
    }
    control.status(state::RUNNING, 0, 0).map_err(ipc)?;

    let ticks = s.ticks;
    let mut tau = Vector6::zeros();
    let mut consecutive = 0u64;
    let mut safe_stop = false;
    let mut missed_last = false;
    // The torque that answered the last tick was not finite and was refused.
    let mut rejected_last = false;
    let mut safe_stops = 0u64;
    let mut resumes = 0u64;
    // A STOP before the end: the tick from which the robot is held in the safe stop, and the
    // tick that ends the run.
    let hold_ticks = u64::from(s.spec.supervision.stop_hold_ms) * 1_000_000 / period_ns;
    let mut stopping: Option<(u64, u64)> = None;
    // Why the plant last entered its safe stop.
    let mut cause = "";
    let mut k = 0u64;
    loop {
        if control.stop && stopping.is_none() && k < ticks {
            stopping = Some((k, k + hold_ticks));
            if !safe_stop {
                safe_stop = true;
                safe_stops += 1;
                cause = "stop";
            }
            eprintln!(
                "plant: STOP at tick {k}: safe stop, held for {} ms before the end",
                s.spec.supervision.stop_hold_ms
            );
        }
        let (out, frame) = plant.output();
        let now = clock::now_ns();
        tick_ns[(k as usize) % ring] = now;
        if let Some(f) = frame {
            let mut cf = CameraFrame::from_features(&f.features);
            cf.seq = f.seq;
            cf.capture_tick = f.capture_tick;
            cf.capture_ns = tick_ns[(f.capture_tick as usize) % ring];
            cf.publish_ns = clock::now_ns();
            frame_pub.publish(&cf).map_err(ipc)?;
        }
        let last = k >= ticks || stopping.is_some_and(|(_, end)| k >= end);
        let (p_co, r_co) = contract::motion_arrays(&out.relative_pose);
        let (p_wc, r_wc) = contract::motion_arrays(&out.camera_pose);
        gt_pub
            .publish(&GroundTruth {
                seq: k,
                publish_ns: clock::now_ns(),
                p_co,
                r_co,
                p_wc,
                r_wc,
                sample: 0,
            })
            .map_err(ipc)?;
        let mut fl = out.flags.bits();
        if safe_stop {
            fl |= flags::SAFE_STOP;
        }
        if missed_last {
            fl |= flags::TORQUE_MISSED;
        }
        if rejected_last {
            fl |= flags::TORQUE_REJECTED;
        }
        if last {
            fl |= flags::FINAL;
        }
        let state_ns = clock::now_ns();
        js_pub
            .publish(&JointState {
                seq: k,
                publish_ns: state_ns,
                t_ns: k * period_ns,
                q: out.q.into(),
                qd: out.qd.into(),
                applied: out.applied.into(),
                flags: fl,
                _reserved: 0,
                sample: 0,
            })
            .map_err(ipc)?;
        if last {
            break;
        }

        // The torque that answers tick k.
        let mut answer: Option<TorqueCommand> = None;
        let mut seen_late = false;
        let warming_up = k < warmup_ticks;
        let rt_path = if warming_up {
            &mut warmup_round_trip
        } else {
            &mut round_trip
        };
        match args.mode {
            // Stopping: no torque is expected any more (the controller stopped first).
            _ if stopping.is_some() => {}
            Mode::Lockstep => {
                let give_up = state_ns + LOCKSTEP_TIMEOUT_NS;
                while answer.is_none() {
                    if torque_sub
                        .wait_until(args.strategy, give_up.min(clock::now_ns() + 100_000_000))
                        .map_err(ipc)?
                        == Wait::Ready
                    {
                        while let Some(t) = torque_sub.receive().map_err(ipc)? {
                            if t.seq == k {
                                answer = Some(t);
                            }
                        }
                    }
                    control.poll().map_err(ipc)?;
                    if control.stop || clock::now_ns() > give_up {
                        break;
                    }
                    if answer.is_none() {
                        // Still waiting: a process that joined meanwhile (a restart) gets state
                        // k from the topic's history now, not never; and waiting is not hanging.
                        js_pub.update_connections().map_err(ipc)?;
                        let misses = rt_path.misses;
                        control.heartbeat(state::RUNNING, k, misses).map_err(ipc)?;
                    }
                }
            }
            Mode::Realtime => {
                let deadline = state_ns + torque_deadline_ns;
                loop {
                    if torque_sub
                        .wait_until_precise(args.strategy, deadline)
                        .map_err(ipc)?
                        == Wait::TimedOut
                    {
                        break;
                    }
                    let recv = clock::now_ns();
                    while let Some(t) = torque_sub.receive().map_err(ipc)? {
                        // Seen after the deadline (the plant itself woke late) is a miss
                        // like any other: the previous torque is held.
                        if t.seq == k {
                            if rt_path.record(recv - state_ns) {
                                seen_late = true;
                            } else {
                                answer = Some(t);
                            }
                        }
                    }
                    if answer.is_some() {
                        break;
                    }
                }
            }
        }
        missed_last = answer.is_none() && stopping.is_none();
        rejected_last = answer.is_some_and(|t| !t.tau.iter().all(|x| x.is_finite()));
        match answer {
            None if stopping.is_some() => {}
            Some(t) => {
                consecutive = 0;
                if args.mode == Mode::Lockstep {
                    rt_path.record(clock::now_ns() - state_ns);
                }
                if !t.tau.iter().all(|x| x.is_finite()) && !safe_stop {
                    // A non-finite torque is never integrated: safe stop at once.
                    safe_stop = true;
                    safe_stops += 1;
                    cause = "non-finite torque";
                    eprintln!("plant: non-finite torque for tick {k}: safe stop");
                }
                if !safe_stop {
                    tau = Vector6::from_column_slice(&t.tau);
                }
            }
            None => {
                if !seen_late {
                    // Nothing arrived at all for this tick.
                    rt_path.record_lost();
                }
                if !warming_up {
                    consecutive += 1;
                }
                if consecutive >= safe_stop_after && !safe_stop {
                    safe_stop = true;
                    safe_stops += 1;
                    cause = "torque misses";
                    eprintln!(
                        "plant: {consecutive} consecutive torque misses at tick {k}: safe stop"
                    );
                }
                if args.mode == Mode::Lockstep && !control.stop {
                    eprintln!("plant: no torque for tick {k} in lockstep: stopping");
                    control.stop = true;
                    if !safe_stop {
                        safe_stop = true;
                        safe_stops += 1;
                        cause = "no torque in lockstep";
                    }
                }
            }
        }
        if safe_stop {
            tau = match &plant.body {
                Body::Arm(a) => {
                    let st = a.state();
                    let g = a
                        .model()
                        .kinematics(&st.q)
                        .map(|kin| kin.gravity())
                        .unwrap_or_default();
                    g - hold_damping.component_mul(&st.qd)
                }
                Body::Free(_) => Vector6::zeros(),
            };
        }
        control.poll().map_err(ipc)?;
        if control.resume {
            // The executive restarted the process that failed and it rejoined: the torques
            // that answer the ticks are applied again (a further run of misses, or a
            // non-finite torque, stops again).
            control.resume = false;
            if safe_stop && !control.stop {
                safe_stop = false;
                consecutive = 0;
                resumes += 1;
                eprintln!("plant: RESUME at tick {k}: leaving the safe stop");
            }
        }
        control
            .heartbeat(state::RUNNING, k, round_trip.misses)
            .map_err(ipc)?;
        if args.mode == Mode::Realtime {
            let late = clk.wait(k + 1);
            if !warming_up {
                lateness.record(late);
            }
        }
        let t0 = clock::now_ns();
        plant.advance(&tau);
        compute.record(clock::now_ns() - t0);
        k += 1;
    }
    let extra = serde_json::json!({
        "pid": std::process::id(),
        "ticks": k,
        "safe_stop": safe_stop,
        "safe_stops": safe_stops,
        "stopped_at_tick": stopping.map(|(k, _)| k),
        "safe_stop_cause": cause,
        "resumes": resumes,
        "stopped_early": k < ticks,
        "frames_captured": plant.camera.frames_captured,
        "frames_dropped": plant.camera.frames_dropped,
        "frames_lost_to_faults": plant.camera.frames_lost_to_faults,
        // Per topic; node_status counts the DONE status that follows the summary.
        "published": {
            "joint_state": js_pub.sent,
            "ground_truth": gt_pub.sent,
            "camera_frame": frame_pub.sent,
            "node_status": control.status_sent() + 1,
        },
        "realtime": { "fifo": rt.fifo, "pinned": rt.pinned, "memory_locked": rt.memory_locked, "warnings": rt.warnings },
        "mode": args.mode.to_string(),
        "strategy": args.strategy.to_string(),
    });
    node::write_summary(
        &args.run_dir,
        "plant",
        &[&round_trip, &warmup_round_trip, &lateness, &compute],
        extra,
    )
    .map_err(|e| {
        format!(
            "plant: writing the summary to {}: {e}",
            args.run_dir.display()
        )
    })?;
    control
        .status(state::DONE, k, round_trip.misses)
        .map_err(ipc)?;
    // Exit 1 when the plant's own checks (misses, a non-finite torque) put it in the safe stop
    // and it ended there; a STOP it was given ends in the safe stop too, as it should.
    Ok(if safe_stop && cause != "stop" {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
