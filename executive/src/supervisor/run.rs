//! `executive run`: set up the run's identity, recorder and processes, supervise them until
//! the end, and hand what was recorded to the report.

use super::disk::DiskUse;
use super::error::SupervisorError;
use super::launch::{Launch, link_start};
use super::live::LiveServer;
use super::locks::{RunLocks, take_clean};
use super::metrics::MetricsServer;
use super::plan::RunPlan;
use super::policy::Role;
use super::ports::{Chans, OTHERS_CONTROL_TOPIC, OwnPorts, Recording};
use super::summary::{ReportError, finish};
use super::supervise::supervise;
use super::table::{Ending, Member, Place, Processes, Start, Table};
use crate::report::{self};
use crate::runlog::RunLog;
use crate::viewer::ViewerChannels;
use runtime::contract::{
    CameraFrame, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, flags,
};
use runtime::driver::Mode;
use runtime::ipc::RunId;
use runtime::owned::OwnedError;
use runtime::placement::sibling;
use runtime::scenario::Scenario;
use std::path::PathBuf;
use std::time::Duration;

/// What is still there this long (s) after its SIGTERM at the end of a run gets SIGKILL.
pub const KILL_AFTER_S: u64 = 5;

pub fn run(plan: &RunPlan) -> Result<bool, RunError> {
    plan.link.check(plan.kind.remote)?;
    let mut s =
        Scenario::load(&plan.scenario).map_err(SupervisorError::scenario(&plan.scenario))?;
    let changes = &plan.overrides;
    let overrides = changes.flags();
    if !overrides.is_empty() {
        let mut spec = s.spec.clone();
        if let Some(d) = changes.duration_s {
            spec.duration_s = d;
        }
        spec.faults.extend(changes.faults.iter().cloned());
        if let Some(p) = changes.on_failure {
            spec.supervision.on_failure = p;
        }
        s = Scenario::validate(spec).map_err(|source| SupervisorError::Scenario {
            path: plan.scenario.clone(),
            overrides,
            source,
        })?;
    }
    let run = plan.run_id.clone().unwrap_or_else(RunId::fresh);
    // One run per identity: a second one on the same topics would corrupt both.
    let mut locks = take_clean(&run, "executive").map_err(SupervisorError::from)?;
    let result = run_locked(plan, s, &run, &mut locks);
    locks.release();
    result
}

/// The output folder, made and checked: it can hold the run, it has the run's scenario, and
/// no summary of an earlier run.
fn prepare_out(plan: &RunPlan, scenario: &Scenario) -> Result<PathBuf, SupervisorError> {
    let out = plan.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!("runs/{}-{}", scenario.spec.name, plan.kind.mode))
    });
    runtime::owned::output_dir(&out).map_err(SupervisorError::out(&out))?;
    let out = out.canonicalize().map_err(|source| {
        SupervisorError::out(&out)(OwnedError::Io {
            path: out.clone(),
            source,
        })
    })?;
    // Refuse a run its output cannot hold, rather than stop it when the disk is full.
    let needs = DiskUse::of(scenario);
    let free = runtime::owned::free_bytes(&out).map_err(SupervisorError::out(&out))?;
    if free < needs.needed() {
        return Err(SupervisorError::OutTooSmall {
            path: out,
            free,
            needs,
        });
    }
    // The processes load the run's own copy: the file with the command line's overrides.
    let scenario_path = out.join("scenario.toml");
    runtime::owned::write_own_file(&scenario_path, scenario.to_toml().as_bytes())
        .map_err(SupervisorError::out(&out))?;
    // A summary left by an earlier run in this folder must not pass for this run's.
    for name in Role::ALL.map(Role::name) {
        let _ = std::fs::remove_file(out.join(format!("{name}.json")));
    }
    Ok(out)
}

/// The run log with its channels, and trajectory.csv (unless it is off).
fn open_outputs(
    plan: &RunPlan,
    scenario: &Scenario,
    run: &RunId,
    out: &std::path::Path,
) -> Result<(RunLog, Chans, ViewerChannels, Option<report::Trajectory>), SupervisorError> {
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("scenario".to_string(), scenario.spec.name.clone());
    meta.insert("mode".to_string(), plan.kind.mode.to_string());
    meta.insert("strategy".to_string(), plan.kind.strategy.to_string());
    meta.insert("run_id".to_string(), run.as_str().to_string());
    meta.insert("ticks".to_string(), scenario.ticks.to_string());
    meta.insert("period_s".to_string(), scenario.period_s.to_string());
    let split = crate::runlog::Split {
        file_bytes: u64::from(scenario.spec.output.log_file_mb) << 20,
        keep_files: scenario.spec.output.log_keep_files,
    };
    let mut attachments = vec![(
        "scenario.toml".to_string(),
        "application/toml".to_string(),
        scenario.to_toml(),
    )];
    if let Some(a) = &scenario.arm {
        attachments.push((
            "robot.urdf".to_string(),
            "application/xml".to_string(),
            a.truth.urdf(&scenario.spec.name, &a.joint_names),
        ));
    }
    let mut log = RunLog::create(&out.join("run.mcap"), &meta, attachments, split)?;
    let csv_path = out.join("trajectory.csv");
    let _ = std::fs::remove_file(&csv_path);
    let csv = (report::trajectory_rows(scenario) > 0)
        .then(|| report::Trajectory::create(&csv_path, scenario))
        .transpose()
        .map_err(SupervisorError::file(&csv_path))?;
    let chans = Chans {
        joint_state: log.channel::<JointState>()?,
        cf: log.channel::<CameraFrame>()?,
        pe: log.channel::<PoseEstimate>()?,
        tc: log.channel::<TorqueCommand>()?,
        tel: log.channel::<ControllerTelemetry>()?,
        gt: log.channel::<GroundTruth>()?,
        control: log.channel::<RunControl>()?,
        control_others: log.side_channel::<RunControl>(OTHERS_CONTROL_TOPIC)?,
        status: log.channel::<NodeStatus>()?,
    };
    let viewer = ViewerChannels::create(&mut log, scenario)?;
    Ok((log, chans, viewer, csv))
}

/// Starts the three processes (in the slot of one on another host, this host's link to it);
/// on a failure, the ones started get SIGTERM.
fn start_all(
    launch: &Launch,
    remote: Option<(Role, Start)>,
    table: &mut Processes,
) -> Result<(), SupervisorError> {
    let mut remote = remote;
    for role in Role::ALL {
        let (place, start) = match remote.take_if(|(r, _)| *r == role) {
            Some((_, link)) => (Place::Remote, link),
            None => (Place::Local, launch.start(role)),
        };
        let member = Member {
            role,
            place,
            name: role.name(),
        };
        if let Err(e) = table.start(member, start) {
            table.signal_all(libc::SIGTERM);
            return Err(SupervisorError::Start {
                what: role.name().to_string(),
                source: e,
            });
        }
    }
    Ok(())
}

/// Where the robot ended, for the message of a run stopped by a write error.
fn robot_at_end(last: Option<JointState>, ticks: u64) -> String {
    match last {
        Some(j) if j.flags & flags::SAFE_STOP != 0 => {
            format!(
                "the robot ended in its safe stop at tick {} of {ticks}",
                j.seq
            )
        }
        Some(j) => format!(
            "the robot's last state was tick {} of {ticks}, not in its safe stop",
            j.seq
        ),
        None => "no state of the robot was recorded".into(),
    }
}

pub fn run_locked(
    plan: &RunPlan,
    scenario: Scenario,
    run: &RunId,
    locks: &mut RunLocks,
) -> Result<bool, RunError> {
    runtime::ipc::check_shm_space().map_err(SupervisorError::from)?;
    let cpus = plan.cpus.of(plan.kind.mode);
    // Lockstep: the executive records off the CPU the three share. (In realtime it is left
    // unpinned: kept off the plant's CPU it shares CPU 0 with the observer and controller,
    // which measured no better, see the README.)
    if plan.kind.mode == Mode::Lockstep
        && let Some(&c) = cpus.first()
        && cpus.iter().all(|&x| x == c)
        && let Err(e) = runtime::clock::keep_off(c)
    {
        eprintln!("executive: warning: {e}; the executive may share the plant's CPU");
    }
    // Before anything is made (a bad or taken address leaves nothing behind), and after
    // keep_off: their threads stay off the lockstep CPU too.
    let (metrics, live) = servers(plan)?;
    let out = prepare_out(plan, &scenario)?;
    // Every binary is there, and the run log can be written, before anything is created.
    let binaries: Vec<PathBuf> = Role::ALL
        .iter()
        .map(|r| sibling(r.name()))
        .collect::<Result<_, _>>()?;
    let remote = match plan.kind.remote {
        Some(r) => {
            let (bin, args) =
                runtime::placement::link_command(&scenario, run.as_str(), true, &plan.link, &out)?;
            Some((r, link_start(bin, &args)))
        }
        None => None,
    };
    // Listening before the processes start: a monitoring host sees the run from its start.
    // Before the run log is opened: a read-only link that cannot listen refuses the run
    // with nothing written.
    let read_only = read_only_link(plan, run, locks, &out)?;
    let (mut log, chans, mut viewer, csv) = open_outputs(plan, &scenario, run, &out)?;
    if let Some(l) = live {
        viewer.attach_live(l, &scenario)?;
    }
    // Recorder and control ports exist before any child starts.
    let node = runtime::ipc::node(run, "executive").map_err(SupervisorError::from)?;
    let mut own = OwnPorts::create(&node)?;
    locks.admit_nodes();
    let launch = Launch {
        binaries,
        scenario: out.join("scenario.toml"),
        run_id: run.as_str().to_string(),
        out: out.clone(),
        mode: plan.kind.mode,
        strategy: plan.kind.strategy,
        priority: plan.priority,
        cpus,
    };
    let mut children = Processes::default();
    let result = start_all(&launch, remote, &mut children).and_then(|()| {
        supervise(
            plan.kind,
            plan.progress,
            &scenario,
            &node,
            &launch,
            &mut children,
            own.ports(&mut log, chans, viewer, metrics.as_ref()),
            csv,
        )
    });
    children.end(Ending::Told, Duration::from_secs(KILL_AFTER_S));
    let monitor = read_only.map(super::watch::ReadOnlyLink::finish);
    let control_sent = own.control.sent;
    let _ = node.try_cleanup_dead_nodes();
    drop(own);
    drop(node);
    conclude(
        plan,
        &scenario,
        run,
        &out,
        result,
        monitor,
        log,
        &children,
        control_sent,
    )
}

/// The metrics endpoint and the live view, bound (or refused) before anything is made.
fn servers(plan: &RunPlan) -> Result<(Option<MetricsServer>, Option<LiveServer>), RunError> {
    let metrics = plan
        .metrics
        .as_deref()
        .map(MetricsServer::bind)
        .transpose()?;
    if let Some(m) = &metrics {
        eprintln!("executive: metrics on http://{}/metrics", m.addr());
    }
    let live = plan.live.as_deref().map(LiveServer::bind).transpose()?;
    if let Some(l) = &live {
        eprintln!(
            "executive: live view on ws://{} (Foxglove: Open connection, Foxglove WebSocket)",
            l.addr()
        );
    }
    Ok((metrics, live))
}

/// The read-only link to monitoring hosts (`--monitor-listen`), listening; none without.
fn read_only_link(
    plan: &RunPlan,
    run: &RunId,
    locks: &mut RunLocks,
    out: &std::path::Path,
) -> Result<Option<super::watch::ReadOnlyLink>, RunError> {
    if plan.monitor_listen.is_empty() {
        return Ok(None);
    }
    locks.admit_nodes();
    match super::watch::ReadOnlyLink::start(run, &plan.monitor_listen, &out.join("monitor_link")) {
        Ok(l) => Ok(Some(l)),
        Err(e) => {
            run.remove_files();
            Err(e.into())
        }
    }
}

/// After the processes are reaped: the run's files removed, the log closed, the recording
/// finished and the report written; a failed write is the run's error.
#[allow(clippy::too_many_arguments)]
fn conclude(
    plan: &RunPlan,
    scenario: &Scenario,
    run: &RunId,
    out: &std::path::Path,
    result: Result<Recording, SupervisorError>,
    monitor: Option<serde_json::Value>,
    log: RunLog,
    children: &Processes,
    control_sent: u64,
) -> Result<bool, RunError> {
    run.remove_files();
    let leftovers = run.leftover_files();
    // The log is closed (summary and footer) whatever happened to the run.
    let end = log.finish();
    let mut rec = result?;
    if let Some(m) = &monitor
        && m["ended_during_run"] == true
    {
        rec.note(m["note"].as_str().unwrap_or_default().to_string());
    }
    rec.monitor = monitor;
    let csv_error = rec.recorder.finish(scenario);
    if rec.write_error.is_none() {
        rec.write_error = end.error.clone().or_else(|| {
            csv_error.map(|e| format!("trajectory.csv: {}", crate::runlog::describe_io(&e)))
        });
    }
    let write_error = rec.write_error.clone();
    let last = rec.recorder.last_joint_state;
    let reported = finish(
        plan.kind,
        scenario,
        out,
        rec,
        children,
        &leftovers,
        &end,
        control_sent,
    );
    if let Some(error) = write_error {
        return Err(RunError::Write {
            error,
            robot: robot_at_end(last, scenario.ticks),
            report: reported.map(|_| ()),
        });
    }
    // What fails here is writing the report: an output error like the log's.
    reported.map_err(RunError::Report)
}

/// How `executive run` failed.
#[derive(Debug)]
pub enum RunError {
    /// The run could not be set up, or broke (exit 2).
    Failed(SupervisorError),
    /// An output file could not be written (`error`, in words); the run was stopped for it
    /// (exit 74, EX_IOERR). Where the robot ended, and whether the report was written.
    Write {
        error: String,
        robot: String,
        report: Result<(), ReportError>,
    },
    /// The report could not be written (exit 74).
    Report(ReportError),
}

impl RunError {
    /// The exit code `executive run` ends with.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Failed(_) => runtime::exit::ERROR,
            Self::Write { .. } | Self::Report(_) => runtime::exit::WRITE_FAILED,
        }
    }
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Failed(e) => e.fmt(f),
            Self::Write {
                error,
                robot,
                report,
            } => {
                write!(f, "output write failed: {error}; {robot}; ")?;
                match report {
                    Ok(()) => f.write_str("report written"),
                    Err(r) => write!(f, "no report ({r})"),
                }
            }
            Self::Report(e) => write!(f, "output write failed: {e}"),
        }
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Failed(e) => Some(e),
            Self::Write { report, .. } => report.as_ref().err().map(|e| e as _),
            Self::Report(e) => Some(e),
        }
    }
}

impl<E> From<E> for RunError
where
    SupervisorError: From<E>,
{
    fn from(e: E) -> Self {
        Self::Failed(SupervisorError::from(e))
    }
}
