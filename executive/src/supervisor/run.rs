//! `executive run`: set up the run's identity, recorder and processes, supervise them until
//! the end, and hand what was recorded to the report.

use super::children::{Children, ROLES, Slot};
use super::disk::{DiskUse, REPORT_BYTES, mb};
use super::launch::{Launch, sibling};
use super::locks::{LockError, RunLocks, remove_leftovers};
use super::policy::{Decision, Happened, Policy, Role};
use super::recorder::Recorder;
use super::summary::finish;
use crate::clock::{self, Strategy};
use crate::contract::{
    self, CameraFrame, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, command, flags, role, services, state,
};
use crate::ipc::{Publisher, RunId, Subscriber};
use crate::node::{self as rt, Mode};
use crate::report::{self};
use crate::runlog::{Channel, Logged, RunLog};
use crate::scenario::{FaultKind, OnFailure, Scenario};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct RunOpts {
    pub scenario: PathBuf,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// Override the scenario's duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output folder (default: runs/<scenario>-<mode>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// How the processes wait for inputs: event, spin or hybrid.
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    pub strategy: Strategy,
    /// SCHED_FIFO priority of the plant (observer and controller get one and two less);
    /// 0 keeps SCHED_OTHER. Realtime mode only.
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(u8).range(0..=99))]
    pub priority: u8,
    /// CPUs for plant,observer,controller, e.g. `1,0,0`; `auto` (realtime default): the
    /// plant alone on the last CPU, the others on CPU 0; `none`: no pinning.
    #[arg(long, default_value = "auto")]
    pub cpus: String,
    /// The run's iceoryx2 identity (default: a fresh one).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Do not print the progress line.
    #[arg(long)]
    pub quiet: bool,
    /// Inject a fault, KIND@SECONDS[:ARG]: kill@2:controller, stall@2:observer:0.5,
    /// drop-frames@1:0.3, nan-frame@1, outliers@1:0.2, late-torque@2:30, nan-torque@3.
    /// Repeatable; added to the scenario's [[faults]].
    #[arg(long = "fault", value_parser = crate::scenario::FaultSpec::parse)]
    pub faults: Vec<crate::scenario::FaultSpec>,
    /// Override the scenario's supervision.on_failure: `stop` (orderly stop of the rest,
    /// the robot in its safe stop) or `restart` (start a dead observer or controller again,
    /// at most supervision.max_restarts times).
    #[arg(long, value_parser = parse_on_failure)]
    pub on_failure: Option<OnFailure>,
}

pub fn parse_on_failure(s: &str) -> Result<OnFailure, String> {
    match s {
        "stop" => Ok(OnFailure::Stop),
        "restart" => Ok(OnFailure::Restart),
        _ => Err(format!("`{s}`: must be stop or restart")),
    }
}

pub fn run(o: &RunOpts) -> Result<bool, RunError> {
    let mut s =
        Scenario::load(&o.scenario).map_err(|e| format!("{}: {e}", o.scenario.display()))?;
    if o.duration.is_some() || !o.faults.is_empty() || o.on_failure.is_some() {
        let mut spec = s.spec.clone();
        if let Some(d) = o.duration {
            spec.duration_s = d;
        }
        spec.faults.extend(o.faults.iter().cloned());
        if let Some(p) = o.on_failure {
            spec.supervision.on_failure = p;
        }
        let mut what = vec![];
        if o.duration.is_some() {
            what.push("--duration");
        }
        if !o.faults.is_empty() {
            what.push("--fault");
        }
        if o.on_failure.is_some() {
            what.push("--on-failure");
        }
        s = Scenario::validate(spec).map_err(|e| {
            format!(
                "{} with {} applied: {e}",
                o.scenario.display(),
                what.join(" and ")
            )
        })?;
    }
    let run = match &o.run_id {
        Some(id) => RunId::new(id).map_err(|e| format!("--run-id: {e}"))?,
        None => RunId::fresh(),
    };
    // One run per identity: a second one on the same topics would corrupt both.
    let mut locks = RunLocks::take(&run).map_err(|e| match e {
        LockError::Live(why) => format!(
            "--run-id {}: that run is live: {why}; give another id, or none",
            run.as_str()
        ),
        LockError::Refused(why) => why,
    })?;
    if !run.leftover_files().is_empty() {
        let n = remove_leftovers(&run);
        eprintln!(
            "executive: removed {n} files a dead run {} had left",
            run.as_str()
        );
    }
    let result = run_locked(o, s, &run, &mut locks);
    locks.release();
    result
}

pub fn run_locked(
    o: &RunOpts,
    s: Scenario,
    run: &RunId,
    locks: &mut RunLocks,
) -> Result<bool, RunError> {
    crate::ipc::check_shm_space().map_err(|e| format!("executive: {e}"))?;
    let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cpus: Vec<usize> = if o.cpus == "none"
        || o.cpus.is_empty()
        || (o.cpus == "auto" && (o.mode == Mode::Lockstep || ncpu < 2))
    {
        vec![]
    } else if o.cpus == "auto" {
        vec![ncpu - 1, 0, 0]
    } else {
        o.cpus
            .split(',')
            .map(|c| {
                c.trim()
                    .parse::<usize>()
                    .map_err(|_| format!("--cpus: `{c}` is not a CPU number"))
            })
            .collect::<Result<_, _>>()?
    };
    if !cpus.is_empty() && cpus.len() != 3 {
        return Err(RunError::Failed(format!(
            "--cpus: give three CPUs (plant,observer,controller), got {}",
            cpus.len()
        )));
    }
    let out = o
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}", s.spec.name, o.mode)));
    std::fs::create_dir_all(&out).map_err(|e| format!("--out {}: {e}", out.display()))?;
    let out = out
        .canonicalize()
        .map_err(|e| format!("--out {}: {e}", out.display()))?;
    // Refuse a run its output cannot hold, rather than stop it when the disk is full.
    let du = DiskUse::of(&s);
    let free = crate::owned::free_bytes(&out).map_err(|e| format!("--out: {e}"))?;
    if free < du.needed() {
        return Err(RunError::Failed(format!(
            "--out {}: its file system has {} free; this run writes about {} (run log {}, trajectory.csv {}, report {}): shorten the run, keep fewer log files (output.log_keep_files) or fewer trajectory rows (output.trajectory_max_rows)",
            out.display(),
            mb(free),
            mb(du.needed()),
            mb(du.log_kept),
            mb(du.csv),
            mb(REPORT_BYTES)
        )));
    }
    // The processes load the run's own copy: the file with the command line's overrides.
    let scenario_path = out.join("scenario.toml");
    std::fs::write(&scenario_path, s.to_toml())
        .map_err(|e| format!("{}: {e}", scenario_path.display()))?;
    // A summary left by an earlier run in this folder must not pass for this run's.
    for (_, name) in ROLES {
        let _ = std::fs::remove_file(out.join(format!("{name}.json")));
    }

    // Every binary is there, and the run log can be written, before anything is created.
    let binaries: Vec<PathBuf> = ROLES
        .iter()
        .map(|(_, name)| sibling(name))
        .collect::<Result<_, _>>()?;
    let log_path = out.join("run.mcap");
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("scenario".to_string(), s.spec.name.clone());
    meta.insert("mode".to_string(), o.mode.to_string());
    meta.insert("strategy".to_string(), o.strategy.to_string());
    meta.insert("run_id".to_string(), run.as_str().to_string());
    meta.insert("ticks".to_string(), s.ticks.to_string());
    meta.insert("period_s".to_string(), s.period_s.to_string());
    let split = crate::runlog::Split {
        file_bytes: u64::from(s.spec.output.log_file_mb) << 20,
        keep_files: s.spec.output.log_keep_files,
    };
    let mut log = RunLog::create(&log_path, &meta, Some(&s.to_toml()), split)?;
    let csv_path = out.join("trajectory.csv");
    let _ = std::fs::remove_file(&csv_path);
    let csv = (report::trajectory_rows(&s) > 0)
        .then(|| report::Trajectory::create(&csv_path, &s))
        .transpose()
        .map_err(|e| format!("{}: {}", csv_path.display(), crate::runlog::describe_io(&e)))?;
    let chans = Chans {
        js: log.channel::<JointState>()?,
        cf: log.channel::<CameraFrame>()?,
        pe: log.channel::<PoseEstimate>()?,
        tc: log.channel::<TorqueCommand>()?,
        tel: log.channel::<ControllerTelemetry>()?,
        gt: log.channel::<GroundTruth>()?,
        control: log.channel::<RunControl>()?,
        status: log.channel::<NodeStatus>()?,
    };
    // Recorder and control ports exist before any child starts.
    let node = rt::node(&run, "executive")?;
    let ipc = |e: crate::ipc::IpcError| format!("executive: {e}");
    let buf = crate::ipc::RECORDER_BUFFER;
    let js_sub =
        Subscriber::<JointState>::create(&node, services::JOINT_STATE, buf).map_err(ipc)?;
    let cf_sub =
        Subscriber::<CameraFrame>::create(&node, services::CAMERA_FRAME, buf).map_err(ipc)?;
    let pe_sub =
        Subscriber::<PoseEstimate>::create(&node, services::POSE_ESTIMATE, buf).map_err(ipc)?;
    let tc_sub =
        Subscriber::<TorqueCommand>::create(&node, services::TORQUE_COMMAND, buf).map_err(ipc)?;
    let tel_sub =
        Subscriber::<ControllerTelemetry>::create(&node, services::CONTROLLER_TELEMETRY, buf)
            .map_err(ipc)?;
    let gt_sub =
        Subscriber::<GroundTruth>::create(&node, services::GROUND_TRUTH, buf).map_err(ipc)?;
    let status_sub =
        Subscriber::<NodeStatus>::create(&node, services::NODE_STATUS, 64).map_err(ipc)?;
    let mut control_pub =
        Publisher::<RunControl>::create(&node, services::RUN_CONTROL).map_err(ipc)?;

    locks.admit_nodes();
    let launch = Launch {
        binaries,
        scenario: scenario_path.clone(),
        run_id: run.as_str().to_string(),
        out: out.clone(),
        mode: o.mode,
        strategy: o.strategy,
        priority: o.priority,
        cpus,
    };
    let mut children = Children { procs: vec![] };
    let mut spawn_error = None;
    for (i, (_, name)) in ROLES.iter().enumerate() {
        match launch.spawn(i, false) {
            Ok(child) => children.procs.push(Slot {
                name,
                child,
                code: None,
                reported: false,
                history: vec![],
            }),
            Err(e) => {
                spawn_error = Some(format!("starting {name}: {e}"));
                break;
            }
        }
    }
    let result = match spawn_error {
        Some(e) => {
            children.signal_all(libc::SIGTERM);
            Err(e)
        }
        None => supervise(
            o,
            &s,
            &node,
            &launch,
            &mut children,
            Ports {
                js: &js_sub,
                cf: &cf_sub,
                pe: &pe_sub,
                tc: &tc_sub,
                tel: &tel_sub,
                gt: &gt_sub,
                status: &status_sub,
                control: &mut control_pub,
                log: &mut log,
                ch: chans,
            },
            csv,
        ),
    };
    children.reap(Duration::from_secs(5));
    let control_sent = control_pub.sent;
    let _ = node.try_cleanup_dead_nodes();
    drop((
        js_sub,
        cf_sub,
        pe_sub,
        tc_sub,
        tel_sub,
        gt_sub,
        status_sub,
        control_pub,
    ));
    drop(node);
    run.remove_files();
    let leftovers = run.leftover_files();
    // The log is closed (summary and footer) whatever happened to the run.
    let end = log.finish();
    let log_error = end.error.clone();
    let mut rec = result?;
    let csv_error = rec.r.finish(&s);
    if rec.write_error.is_none() {
        rec.write_error = log_error.or_else(|| {
            csv_error.map(|e| format!("trajectory.csv: {}", crate::runlog::describe_io(&e)))
        });
    }
    let write_error = rec.write_error.clone();
    let last = rec.r.last_js;
    let reported = finish(o, &s, &out, rec, &children, &leftovers, &end, control_sent);
    if let Some(e) = write_error {
        let robot = match last {
            Some(j) if j.flags & flags::SAFE_STOP != 0 => {
                format!(
                    "the robot ended in its safe stop at tick {} of {}",
                    j.seq, s.ticks
                )
            }
            Some(j) => format!(
                "the robot's last state was tick {} of {}, not in its safe stop",
                j.seq, s.ticks
            ),
            None => "no state of the robot was recorded".into(),
        };
        let report = match &reported {
            Ok(_) => "report written".to_string(),
            Err(r) => format!("no report ({r})"),
        };
        return Err(RunError::Write(format!("{e}; {robot}; {report}")));
    }
    Ok(reported?)
}

/// How `executive run` failed.
#[derive(Debug)]
pub enum RunError {
    /// The run could not be set up, or broke (exit 2).
    Failed(String),
    /// An output file could not be written; the run was stopped for it (exit 74, EX_IOERR).
    Write(String),
}

impl From<String> for RunError {
    fn from(e: String) -> Self {
        Self::Failed(e)
    }
}

/// The run log's channels.
#[derive(Clone, Copy)]
pub struct Chans {
    pub js: Channel,
    pub cf: Channel,
    pub pe: Channel,
    pub tc: Channel,
    pub tel: Channel,
    pub gt: Channel,
    pub control: Channel,
    pub status: Channel,
}

pub struct Ports<'a> {
    pub js: &'a Subscriber<JointState>,
    pub cf: &'a Subscriber<CameraFrame>,
    pub pe: &'a Subscriber<PoseEstimate>,
    pub tc: &'a Subscriber<TorqueCommand>,
    pub tel: &'a Subscriber<ControllerTelemetry>,
    pub gt: &'a Subscriber<GroundTruth>,
    pub status: &'a Subscriber<NodeStatus>,
    pub control: &'a mut Publisher<RunControl>,
    pub log: &'a mut RunLog,
    pub ch: Chans,
}

impl Ports<'_> {
    /// Publishes a run-control command and logs it.
    pub fn send(&mut self, command: u32, start_ns: u64) -> Result<(), String> {
        let c = RunControl {
            seq: self.control.sent + 1,
            publish_ns: clock::now_ns(),
            command,
            _reserved: 0,
            start_ns,
        };
        self.control.publish(&c).map_err(|e| e.to_string())?;
        self.log.write(self.ch.control, &c, c.publish_ns);
        Ok(())
    }

    /// The status samples waiting, logged.
    pub fn statuses(&mut self) -> Result<Vec<NodeStatus>, String> {
        let mut v = vec![];
        while let Some(st) = self.status.receive().map_err(|e| e.to_string())? {
            self.log.write(self.ch.status, &st, clock::now_ns());
            v.push(st);
        }
        Ok(v)
    }
}

/// What the supervision loop keeps: the recorder (bounded) and how the run ended.
pub struct Recording {
    pub r: Recorder,
    pub stopped_by_user: bool,
    /// The first output write that failed (the run was stopped for it).
    pub write_error: Option<String>,
    /// Wall-clock time from tick 0 to the final state (or the last state recorded).
    pub wall_s: f64,
}

impl Recording {
    pub fn tick(&self) -> u64 {
        self.r.tick()
    }

    pub fn note(&mut self, text: String) {
        self.r.note(text);
    }

    pub fn injected(&mut self, tick: u64, text: String) {
        self.r.injected(tick, text);
    }
}

pub fn drain<T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Logged>(
    sub: &Subscriber<T>,
    log: &mut RunLog,
    ch: Channel,
    mut on: impl FnMut(&T),
) -> Result<(), String> {
    while let Some(x) = sub.receive().map_err(|e| format!("recorder: {e}"))? {
        log.write(ch, &x, clock::now_ns());
        on(&x);
    }
    Ok(())
}

/// Everything waiting on the recorded topics, ground truth first (the plant publishes it
/// before the state of the same tick); then the ticks every topic has reached become rows.
pub fn drain_all(p: &mut Ports<'_>, rec: &mut Recording, s: &Scenario) -> Result<(), String> {
    let c = p.ch;
    let r = &mut rec.r;
    drain(p.gt, p.log, c.gt, |x| r.ground_truth(s, x))?;
    drain(p.cf, p.log, c.cf, |x| r.camera_frame(x))?;
    drain(p.js, p.log, c.js, |x| r.joint_state(s, x))?;
    drain(p.pe, p.log, c.pe, |x| r.pose_estimate(s, x))?;
    drain(p.tel, p.log, c.tel, |x| r.telemetry(s, x))?;
    drain(p.tc, p.log, c.tc, |x| r.torque(s, x))?;
    r.settle(s);
    Ok(())
}

pub fn supervise(
    o: &RunOpts,
    s: &Scenario,
    node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    launch: &Launch,
    ch: &mut Children,
    mut p: Ports<'_>,
    csv: Option<report::Trajectory>,
) -> Result<Recording, String> {
    let mut rec = Recording {
        r: Recorder::new(s, csv),
        stopped_by_user: false,
        write_error: None,
        wall_s: 0.0,
    };
    // 1. Wait until every node is alive, its ports made and connected.
    let mut ready = [false; 3];
    let t_ready = clock::now_ns() + 20_000_000_000;
    while !ready.iter().all(|r| *r) {
        if let Some((i, code)) = ch.next_exit() {
            return Err(format!(
                "{} exited with code {code} before the run started (see its message above)",
                ROLES[i].1
            ));
        }
        if rt::stop_requested() {
            p.send(command::STOP, 0)?;
            return Err("interrupted before the run started".into());
        }
        if clock::now_ns() > t_ready {
            return Err(format!(
                "not every process became ready within 20 s: ready {ready:?} (plant, observer, controller)"
            ));
        }
        for x in [
            p.js.update_connections(),
            p.pe.update_connections(),
            p.status.update_connections(),
            p.control.update_connections(),
        ] {
            x.map_err(|e| e.to_string())?;
        }
        for st in p.statuses()? {
            if st.contract_version != contract::CONTRACT_VERSION {
                return Err(format!(
                    "{} speaks contract v{}, this executive v{}",
                    role::name(st.role),
                    st.contract_version,
                    contract::CONTRACT_VERSION
                ));
            }
            if let Some(i) = ROLES.iter().position(|(r, _)| *r == st.role) {
                ready[i] |= st.state == state::READY;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // Let every port see every other (they update their connections while ready).
    std::thread::sleep(Duration::from_millis(50));
    for x in [
        p.js.update_connections(),
        p.cf.update_connections(),
        p.pe.update_connections(),
        p.tc.update_connections(),
        p.tel.update_connections(),
        p.gt.update_connections(),
    ] {
        x.map_err(|e| e.to_string())?;
    }
    let start_ns = clock::now_ns() + 20_000_000;
    p.send(command::START, start_ns)?;
    let _ = writeln!(
        std::io::stderr(),
        "executive: run {} started: {} {} ticks, {} strategy, on failure {}, output {}",
        launch.run_id,
        o.mode,
        s.ticks,
        o.strategy,
        s.spec.supervision.on_failure,
        launch.out.display()
    );

    // 2. Record and supervise until the plant's final state and every child's exit.
    let sv = &s.spec.supervision;
    let beat_timeout = u64::from(sv.heartbeat_timeout_ms) * 1_000_000;
    let hung_after = u64::from(sv.hung_after_ms) * 1_000_000;
    let mut last_progress = 0u64;
    // The progress line rewrites itself with \r: only on a terminal, not in a log or a pipe.
    // SAFETY: isatty has no preconditions.
    let progress = !o.quiet && unsafe { libc::isatty(2) } == 1;
    let mut stop_sent = false;
    let mut final_seen = false;
    let mut final_at = 0u64;
    // Injected process faults, triggered by the tick the plant has reached.
    let h = s.period_s;
    let mut pending: Vec<(u64, crate::scenario::FaultSpec)> = s
        .spec
        .faults
        .iter()
        .filter(|f| matches!(f.kind, FaultKind::Kill | FaultKind::Stall))
        .map(|f| (f.tick(h), f.clone()))
        .collect();
    let mut resume: Vec<(u64, usize)> = vec![];
    for f in s
        .spec
        .faults
        .iter()
        .filter(|f| !matches!(f.kind, FaultKind::Kill | FaultKind::Stall))
    {
        if f.kind == FaultKind::LateTorque && o.mode == Mode::Lockstep {
            rec.injected(
                f.tick(h),
                format!(
                    "not injected: late-torque at {} s (lockstep has no deadlines to miss)",
                    f.at_s
                ),
            );
            continue;
        }
        rec.injected(
            f.tick(h),
            format!(
                "injected: {} at {} s (in the {} process)",
                f.kind.name(),
                f.at_s,
                if matches!(f.kind, FaultKind::NanTorque | FaultKind::LateTorque) {
                    "controller"
                } else {
                    "plant's camera"
                }
            ),
        );
    }
    let mut policy = Policy::new(sv);
    let mut last_beat = [clock::now_ns(); 3];
    let mut silent = [false; 3];
    // A restarted process, until it reports RUNNING: when it was started.
    let mut rejoining: [Option<u64>; 3] = [None; 3];
    let mut last_flush = clock::now_ns();
    let mut stop_at: Option<u64> = None;
    // After a STOP the processes have the plant's hold and 3 s more to exit.
    let stop_grace = (u64::from(sv.stop_hold_ms) + 3000) * 1_000_000;
    loop {
        drain_all(&mut p, &mut rec, s)?;
        let now = clock::now_ns();
        if rec.write_error.is_none() {
            let failed = p.log.error().map(|e| format!("run log: {e}")).or_else(|| {
                rec.r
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
                if let Decision::StopInOrder { .. } =
                    policy.decide(&Happened::WriteFailed, ch.restarts())
                {
                    p.send(command::STOP, 0)?;
                    stop_sent = true;
                }
            }
        }
        // The user's stop (a signal to the executive, or Ctrl-C to the whole group, which the
        // children also get) comes before anything it caused: no restart or resume after it.
        if rt::stop_requested() && !stop_sent && !policy.user_stopped() {
            rec.stopped_by_user = true;
            rec.note("stopped by the user (SIGINT/SIGTERM)".into());
            if let Decision::StopInOrder { .. } = policy.decide(&Happened::UserStop, ch.restarts())
            {
                p.send(command::STOP, 0)?;
                stop_sent = true;
            }
        }
        if now - last_flush > 500_000_000 {
            p.log.flush();
            // A process that joined since (a restart) gets the last command (a STOP, say)
            // from the control topic's history.
            p.control.update_connections().map_err(|e| e.to_string())?;
            last_flush = now;
        }
        if stop_sent && stop_at.is_none() {
            stop_at = Some(now);
        }
        if stop_at.is_some_and(|t| now - t > stop_grace) && !final_seen {
            rec.note(format!(
                "processes still running {} ms after the STOP: SIGTERM",
                stop_grace / 1_000_000
            ));
            ch.signal_all(libc::SIGCONT);
            ch.signal_all(libc::SIGTERM);
            break;
        }
        for st in p.statuses()? {
            let Some(i) = ROLES.iter().position(|(r, _)| *r == st.role) else {
                continue;
            };
            // Only the current incarnation counts.
            if !ch.alive(i) || st.pid != ch.pid(i) {
                continue;
            }
            let role = Role::ALL[i];
            if silent[i] {
                let resume =
                    policy.decide(&Happened::Back { role }, ch.restarts()) == Decision::Resume;
                rec.note(format!(
                    "{} heartbeat back after {} ms{}",
                    ROLES[i].1,
                    (now - last_beat[i]) / 1_000_000,
                    if resume {
                        "; RESUME sent to the plant"
                    } else {
                        ""
                    }
                ));
                if resume {
                    p.send(command::RESUME, 0)?;
                }
                silent[i] = false;
            }
            last_beat[i] = now;
            if let Some(t0) = rejoining[i] {
                if st.state == state::RUNNING {
                    rejoining[i] = None;
                    let resume = policy.decide(&Happened::Rejoined { role }, ch.restarts())
                        == Decision::Resume;
                    rec.note(format!(
                        "{} rejoined at tick {} ({} ms after its restart){}",
                        ROLES[i].1,
                        st.tick,
                        (now - t0) / 1_000_000,
                        if resume {
                            "; RESUME sent to the plant"
                        } else {
                            ", but the run is stopping"
                        }
                    ));
                    if resume {
                        p.send(command::RESUME, 0)?;
                    }
                }
            }
        }
        // A process that is alive but silent is reported, and past `hung_after_ms` killed:
        // then it is a dead process like any other (below).
        for i in 0..3 {
            if !ch.alive(i) || final_seen {
                continue;
            }
            let quiet = now.saturating_sub(last_beat[i]);
            if !silent[i] && quiet > beat_timeout {
                silent[i] = true;
                policy.decide(&Happened::Silent { role: Role::ALL[i] }, ch.restarts());
                rec.note(format!(
                    "{} missed its heartbeats for {} ms at tick {} (hung?)",
                    ROLES[i].1,
                    sv.heartbeat_timeout_ms,
                    rec.tick()
                ));
            }
            let role = Role::ALL[i];
            if quiet > hung_after {
                if let Decision::Kill(role) = policy.decide(&Happened::Hung { role }, ch.restarts())
                {
                    rec.note(format!(
                        "{} silent for {} ms: declared hung, sent SIGKILL",
                        role.name(),
                        sv.hung_after_ms
                    ));
                    ch.signal(role.index(), libc::SIGKILL);
                    ch.signal(role.index(), libc::SIGCONT);
                }
                last_beat[i] = now;
            }
        }
        let tick = rec.tick();
        let mut k = 0;
        while k < pending.len() {
            if tick < pending[k].0 {
                k += 1;
                continue;
            }
            let (_, f) = pending.remove(k);
            let name = f.process.clone().unwrap_or_default();
            let Some(i) = ROLES.iter().position(|(_, n)| *n == name) else {
                continue;
            };
            if !ch.alive(i) {
                rec.injected(tick, format!("not injected: {name} is not running"));
                continue;
            }
            match f.kind {
                FaultKind::Kill => {
                    ch.signal(i, libc::SIGKILL);
                    rec.injected(tick, format!("injected: SIGKILL to {name} at tick {tick}"));
                }
                _ => {
                    ch.signal(i, libc::SIGSTOP);
                    rec.injected(
                        tick,
                        format!(
                            "injected: {name} stopped (SIGSTOP) for {} s at tick {tick}",
                            f.duration_s
                        ),
                    );
                    resume.push((now + (f.duration_s * 1e9) as u64, i));
                }
            }
        }
        let mut k = 0;
        while k < resume.len() {
            if now >= resume[k].0 {
                let (_, i) = resume.remove(k);
                ch.signal(i, libc::SIGCONT);
                rec.note(format!("injected: {} continued (SIGCONT)", ROLES[i].1));
            } else {
                k += 1;
            }
        }
        if !final_seen && rec.r.last_js.is_some_and(|j| j.flags & flags::FINAL != 0) {
            final_seen = true;
            policy.decide(&Happened::Final, ch.restarts());
            final_at = clock::now_ns();
            let k = rec.tick();
            if k < s.ticks && !stop_sent {
                rec.note(format!(
                    "the plant ended the run at tick {k} of {} on its own (a signal to it?)",
                    s.ticks
                ));
            }
        }
        while let Some((i, code)) = ch.next_exit() {
            let name = ROLES[i].1;
            if code != 0 || !final_seen {
                let how = if code < 0 {
                    format!("was killed by signal {}", -code)
                } else {
                    format!("exited with code {code}")
                };
                rec.note(format!("{name} {how} at tick {}", rec.tick()));
                resume.retain(|(_, j)| *j != i);
                rejoining[i] = None;
                // What the dead node held in iceoryx2 (its ports, its node entry) is
                // released now, so that a new incarnation finds its place.
                let c = node.try_cleanup_dead_nodes();
                if c.cleanups > 0 || c.failed_cleanups > 0 {
                    rec.note(format!(
                        "iceoryx2 resources of {} dead node(s) removed ({} failed)",
                        c.cleanups, c.failed_cleanups
                    ));
                }
                let role = Role::ALL[i];
                match policy.decide(&Happened::Exited { role, code }, ch.restarts()) {
                    Decision::Restart(role) => match launch.spawn(role.index(), true) {
                        Ok(child) => {
                            ch.replace(i, child);
                            rejoining[i] = Some(now);
                            last_beat[i] = now;
                            silent[i] = false;
                            rec.note(format!(
                                "restart policy: {name} started again (restart {} of {})",
                                ch.restarts(),
                                sv.max_restarts
                            ));
                        }
                        Err(e) => {
                            rec.note(format!("restarting {name} failed: {e}; orderly stop"));
                            if let Decision::StopInOrder { .. } =
                                policy.decide(&Happened::RestartFailed { role }, ch.restarts())
                            {
                                p.send(command::STOP, 0)?;
                                stop_sent = true;
                            }
                        }
                    },
                    Decision::StopInOrder { why } => {
                        // Orderly stop of the rest: the plant goes to its safe stop.
                        rec.note(format!("{why}: orderly stop of the rest"));
                        p.send(command::STOP, 0)?;
                        stop_sent = true;
                    }
                    _ => {}
                }
            }
        }
        if ch.all_handled() {
            break;
        }
        // After the final state, give the others a moment to flush; then stop them.
        if final_seen && clock::now_ns() - final_at > 3_000_000_000 {
            rec.note("a process did not exit within 3 s of the final state".into());
            ch.signal_all(libc::SIGCONT);
            ch.signal_all(libc::SIGTERM);
            break;
        }
        if progress && clock::now_ns() - last_progress > 1_000_000_000 {
            last_progress = clock::now_ns();
            let k = rec.tick();
            let _ = write!(
                std::io::stderr(),
                "\r  t = {:7.2} s of {:.2} s  ({:3.0} %)   ",
                k as f64 * s.period_s,
                s.spec.duration_s,
                100.0 * k as f64 / s.ticks.max(1) as f64
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let end = if final_seen {
        final_at
    } else {
        clock::now_ns()
    };
    rec.wall_s = end.saturating_sub(start_ns) as f64 * 1e-9;
    // Whatever is still in the buffers.
    std::thread::sleep(Duration::from_millis(20));
    drain_all(&mut p, &mut rec, s)?;
    for _ in p.statuses()? {}
    if progress {
        let _ = writeln!(std::io::stderr());
    }
    Ok(rec)
}
