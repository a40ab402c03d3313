//! `executive`: validates a scenario, launches the plant, observer and controller as
//! separate processes on the run's own iceoryx2 identity, supervises them, records every
//! topic, stops them in order and writes the run report.

use clap::{Args, Parser, Subcommand};
use executive::clock::{self, Strategy};
use executive::contract::{
    self, CameraFrame, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, command, flags, role, services, state,
};
use executive::ipc::{Publisher, RunId, Subscriber};
use executive::node::{self as rt, Mode};
use executive::report::{self, RunFacts};
use executive::runlog::{Channel, Logged, RunLog, TopicCount};
use executive::scenario::{FaultKind, OnFailure, Scenario};
use executive::supervisor::recorder::Recorder;
use serde_json::{Value, json};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Proc, ExitCode, Stdio};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "executive",
    about = "Run the visual feedback process set and report on its deadlines"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate a scenario and print what will run.
    Check { scenario: PathBuf },
    /// Remove what a run left in iceoryx2's directories (after a crash, or after processes
    /// started by hand, e.g. by scripts/launch.sh). Refuses while a process of the run lives.
    Clean {
        #[arg(long)]
        run_id: String,
    },
    /// Launch, supervise and report a run.
    Run(RunOpts),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The run folder, the run log and iceoryx2's files are owner-only from the start.
    executive::owned::owner_only_umask();
    match cli.command {
        Cmd::Check { scenario } => match Scenario::load(&scenario) {
            Ok(s) => {
                say(&describe(&s));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("executive check: {}: {e}", scenario.display());
                ExitCode::from(2)
            }
        },
        Cmd::Clean { run_id } => match clean(&run_id) {
            Ok(n) => {
                say(&format!("removed {n} files of run {run_id}\n"));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("executive clean: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Run(opts) => {
            rt::install_signal_handlers();
            match run(&opts) {
                Ok(true) => ExitCode::SUCCESS,
                Ok(false) => ExitCode::from(1),
                Err(RunError::Failed(e)) => {
                    eprintln!("executive run: {e}");
                    ExitCode::from(2)
                }
                Err(RunError::Write(e)) => {
                    eprintln!("executive run: output write failed: {e}");
                    ExitCode::from(74)
                }
            }
        }
    }
}

/// Prints to stdout; a closed stdout (`| head`) is not an error of the run.
fn say(text: &str) {
    let _ = std::io::stdout().write_all(text.as_bytes());
}

fn clean(id: &str) -> Result<usize, String> {
    let run = RunId::new(id).map_err(|e| format!("--run-id: {e}"))?;
    let locks = RunLocks::take(&run).map_err(|e| match e {
        LockError::Live(why) => format!("run {id} is live: {why}"),
        LockError::Refused(why) => why,
    })?;
    let n = remove_leftovers(&run);
    locks.release();
    Ok(n)
}

/// Removes what a dead run left; the caller holds the run's locks.
fn remove_leftovers(run: &RunId) -> usize {
    let found = run.leftover_files().len();
    if found > 0 {
        // Let iceoryx2 release what dead nodes held, then remove the rest.
        if let Ok(node) = rt::node(run, "cleaner") {
            let _ = node.try_cleanup_dead_nodes();
        }
    }
    run.remove_files();
    found
}

/// A run's liveness: its executive holds the run lock, its node processes (however they
/// were started) the nodes lock. Whoever holds both exclusively owns the run id.
struct RunLocks {
    run: executive::owned::Lock,
    nodes: Option<executive::owned::Lock>,
}

/// Why the run's locks could not be taken.
enum LockError {
    /// Another process holds one: the run is live.
    Live(String),
    /// The base directory or a lock file is not ours to use.
    Refused(String),
}

impl RunLocks {
    fn take(run: &RunId) -> Result<Self, LockError> {
        let refused = |e: executive::owned::OwnedError| LockError::Refused(e.to_string());
        let lock = run.lock().map_err(refused)?.ok_or_else(|| {
            LockError::Live(format!(
                "another executive holds {}",
                run.lock_path().display()
            ))
        })?;
        let nodes = executive::owned::Lock::try_take(&run.nodes_lock_path(), true)
            .map_err(refused)?
            .ok_or_else(|| {
                LockError::Live(format!(
                    "a plant, observer or controller of it is running (it holds {})",
                    run.nodes_lock_path().display()
                ))
            })?;
        Ok(Self {
            run: lock,
            nodes: Some(nodes),
        })
    }

    /// Lets the run's own node processes take the nodes lock.
    fn admit_nodes(&mut self) {
        self.nodes = None;
    }

    /// Removes the lock files (the nodes one only if no node process holds it any more).
    fn release(self) {
        let nodes = self.nodes.or_else(|| {
            executive::owned::Lock::try_take(
                self.run.path().with_extension("nodes.lock").as_path(),
                true,
            )
            .ok()
            .flatten()
        });
        if let Some(n) = nodes {
            n.remove();
        }
        self.run.remove();
    }
}

fn describe(s: &Scenario) -> String {
    let sp = &s.spec;
    let mut t = format!("scenario `{}`: {}\n", sp.name, sp.description);
    t += &format!(
        "  plant: {:?}, {} periods of {} us ({} s, states at ticks 0..={}), {} RK4 substep(s)\n",
        sp.plant.kind, s.ticks, sp.plant.period_us, sp.duration_s, s.ticks, sp.plant.substeps
    );
    t += &format!(
        "  camera: {} Hz, latency {} s ({} ticks), noise {} px, {} points\n",
        sp.camera.rate_hz,
        sp.camera.latency_s,
        s.latency_ticks(),
        sp.camera.noise_px,
        s.target.len()
    );
    t += &format!(
        "  observer: velocity {:?}, K_e {:?}\n",
        sp.observer.velocity_input, sp.observer.k_e
    );
    if let Some(a) = &s.arm {
        t += &format!(
            "  controller: K_c {:?}, K_xi {:?}, robust {}, epsilon {}, sum rho {:.3}\n",
            sp.controller.k_c,
            a.k_xi.as_slice(),
            a.robust,
            a.epsilon[0],
            a.rho.sum()
        );
    }
    if let Some((omega, lam)) = report::uub_radius(s) {
        t += &format!("  Theorem 1: omega = {omega:.4e} (lambda_min(Q) = {lam:.4})\n");
    }
    t += &format!(
        "  deadlines: torque {} us, vision {} us, estimate {} us; safe stop after {} misses, budget {}\n",
        sp.deadlines.torque_us,
        sp.deadlines.vision_us,
        sp.deadlines.estimate_us,
        sp.deadlines.safe_stop_after,
        sp.deadlines.miss_budget
    );
    let du = DiskUse::of(s);
    let out = &sp.output;
    t += &format!(
        "  output: run log about {} in all, in files of {} MiB, {}; trajectory.csv {} rows, about {}; at most {} on disk\n",
        mb(du.log_total),
        out.log_file_mb,
        if out.log_keep_files == 0 {
            "all kept".to_string()
        } else {
            format!(
                "the newest {} kept (at most {})",
                out.log_keep_files,
                mb(du.log_kept)
            )
        },
        report::trajectory_rows(s),
        mb(du.csv),
        mb(du.needed())
    );
    let sv = &sp.supervision;
    t += &format!(
        "  supervision: on failure {}, at most {} restarts, heartbeat timeout {} ms, hung after {} ms, stop hold {} ms\n",
        sv.on_failure, sv.max_restarts, sv.heartbeat_timeout_ms, sv.hung_after_ms, sv.stop_hold_ms
    );
    if sp.faults.is_empty() {
        t += "  faults: none\n";
    }
    for f in &sp.faults {
        let what = match f.kind {
            FaultKind::Kill => format!("SIGKILL to {}", f.process.as_deref().unwrap_or("?")),
            FaultKind::Stall => format!(
                "{} stopped for {} s",
                f.process.as_deref().unwrap_or("?"),
                f.duration_s
            ),
            FaultKind::DropFrames => format!("frames lost for {} s", f.duration_s),
            FaultKind::Outliers => {
                format!("features {} px off for {} s", f.magnitude(), f.duration_s)
            }
            FaultKind::LateTorque => format!("{} torques late (realtime only)", f.ticks),
            FaultKind::NanFrame => "one frame of NaN features".into(),
            FaultKind::NanTorque => "one NaN torque".into(),
        };
        t += &format!(
            "  fault: {} at {} s (tick {}): {what}\n",
            f.kind.name(),
            f.at_s,
            f.tick(s.period_s)
        );
    }
    t
}

fn mb(bytes: u64) -> String {
    format!("{:.1} MB", bytes as f64 / 1e6)
}

/// What a run writes to its output folder, estimated from the sample sizes and the scenario.
struct DiskUse {
    /// The whole run log, and what of it stays on disk (`output.log_keep_files`).
    log_total: u64,
    log_kept: u64,
    csv: u64,
}

/// trajectory.csv, per row (1223 B measured for puma-eye-in-hand, with room).
const CSV_ROW_BYTES: u64 = 1300;
/// The report, the plots, the histograms and the summaries.
const REPORT_BYTES: u64 = 2 << 20;

impl DiskUse {
    fn of(s: &Scenario) -> Self {
        let per_tick = executive::runlog::bytes_per_tick(s.spec.camera.rate_hz, s.period_s);
        let log_total = (per_tick * (s.ticks + 1) as f64) as u64;
        let out = &s.spec.output;
        let file = u64::from(out.log_file_mb) << 20;
        let log_kept = match out.log_keep_files {
            0 => log_total,
            keep => log_total.min(u64::from(keep) * file),
        };
        Self {
            log_total,
            log_kept,
            csv: report::trajectory_rows(s) * CSV_ROW_BYTES,
        }
    }

    fn needed(&self) -> u64 {
        self.log_kept + self.csv + REPORT_BYTES
    }
}

#[derive(Args)]
struct RunOpts {
    scenario: PathBuf,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    mode: Mode,
    /// Override the scenario's duration (s).
    #[arg(long)]
    duration: Option<f64>,
    /// Output folder (default: runs/<scenario>-<mode>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// How the processes wait for inputs: event, spin or hybrid.
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    strategy: Strategy,
    /// SCHED_FIFO priority of the plant (observer and controller get one and two less);
    /// 0 keeps SCHED_OTHER. Realtime mode only.
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(u8).range(0..=99))]
    priority: u8,
    /// CPUs for plant,observer,controller, e.g. `1,0,0`; `auto` (realtime default): the
    /// plant alone on the last CPU, the others on CPU 0; `none`: no pinning.
    #[arg(long, default_value = "auto")]
    cpus: String,
    /// The run's iceoryx2 identity (default: a fresh one).
    #[arg(long)]
    run_id: Option<String>,
    /// Do not print the progress line.
    #[arg(long)]
    quiet: bool,
    /// Inject a fault, KIND@SECONDS[:ARG]: kill@2:controller, stall@2:observer:0.5,
    /// drop-frames@1:0.3, nan-frame@1, outliers@1:0.2, late-torque@2:30, nan-torque@3.
    /// Repeatable; added to the scenario's [[faults]].
    #[arg(long = "fault", value_parser = executive::scenario::FaultSpec::parse)]
    faults: Vec<executive::scenario::FaultSpec>,
    /// Override the scenario's supervision.on_failure: `stop` (orderly stop of the rest,
    /// the robot in its safe stop) or `restart` (start a dead observer or controller again,
    /// at most supervision.max_restarts times).
    #[arg(long, value_parser = parse_on_failure)]
    on_failure: Option<OnFailure>,
}

fn parse_on_failure(s: &str) -> Result<OnFailure, String> {
    match s {
        "stop" => Ok(OnFailure::Stop),
        "restart" => Ok(OnFailure::Restart),
        _ => Err(format!("`{s}`: must be stop or restart")),
    }
}

const ROLES: [(u32, &str); 3] = [
    (role::PLANT, "plant"),
    (role::OBSERVER, "observer"),
    (role::CONTROLLER, "controller"),
];

/// One process of the set: its current incarnation and the ones before it.
struct Slot {
    name: &'static str,
    child: Child,
    code: Option<i32>,
    /// Its exit was handed out by [`Children::next_exit`].
    reported: bool,
    /// Earlier incarnations (a restart replaced them): pid and exit code.
    history: Vec<(u32, i32)>,
}

struct Children {
    procs: Vec<Slot>,
}

fn exit_code(st: std::process::ExitStatus) -> i32 {
    // Killed by a signal: minus the signal number.
    st.code()
        .unwrap_or_else(|| -std::os::unix::process::ExitStatusExt::signal(&st).unwrap_or(1))
}

impl Children {
    /// Reaps every child that exited (its code is kept until handed out).
    fn collect(&mut self) {
        for p in self.procs.iter_mut() {
            if p.code.is_none() {
                if let Ok(Some(st)) = p.child.try_wait() {
                    p.code = Some(exit_code(st));
                }
            }
        }
    }

    /// The next exit not handed out yet: each one exactly once, even when several children
    /// exit at the same moment.
    fn next_exit(&mut self) -> Option<(usize, i32)> {
        self.collect();
        let (i, p) = self
            .procs
            .iter_mut()
            .enumerate()
            .find(|(_, p)| p.code.is_some() && !p.reported)?;
        p.reported = true;
        p.code.map(|c| (i, c))
    }

    /// Every child exited (whether or not its exit was handed out).
    fn all_exited(&mut self) -> bool {
        self.collect();
        self.procs.iter().all(|p| p.code.is_some())
    }

    /// Every child exited and every exit was handed out.
    fn all_handled(&mut self) -> bool {
        self.all_exited() && self.procs.iter().all(|p| p.reported)
    }

    fn alive(&self, i: usize) -> bool {
        self.procs.get(i).is_some_and(|p| p.code.is_none())
    }

    fn pid(&self, i: usize) -> u32 {
        self.procs[i].child.id()
    }

    /// Restarts so far, all processes together.
    fn restarts(&self) -> u32 {
        self.procs.iter().map(|p| p.history.len() as u32).sum()
    }

    /// Puts a new incarnation of process `i` in place of the one that exited.
    fn replace(&mut self, i: usize, child: Child) {
        let p = &mut self.procs[i];
        p.history.push((p.child.id(), p.code.unwrap_or(0)));
        p.child = child;
        p.code = None;
        p.reported = false;
    }

    fn signal(&self, i: usize, sig: i32) {
        if self.alive(i) {
            // SAFETY: kill(2) on our own child's pid (not yet reaped, so not reused).
            unsafe { libc::kill(self.pid(i) as i32, sig) };
        }
    }

    fn signal_all(&mut self, sig: i32) {
        for i in 0..self.procs.len() {
            self.signal(i, sig);
        }
    }

    /// Waits up to `timeout` for every child, then kills and reaps the rest.
    fn reap(&mut self, timeout: Duration) {
        let until = clock::now_ns() + timeout.as_nanos() as u64;
        while !self.all_exited() && clock::now_ns() < until {
            std::thread::sleep(Duration::from_millis(5));
        }
        for p in self.procs.iter_mut() {
            if p.code.is_none() {
                // A stopped child must be continued to die of SIGKILL promptly.
                let _ = p.child.kill();
                p.code = p.child.wait().ok().map(exit_code);
            }
        }
    }
}

/// How to start each process of the run (again, for a restart).
struct Launch {
    binaries: Vec<PathBuf>,
    scenario: PathBuf,
    run_id: String,
    out: PathBuf,
    mode: Mode,
    strategy: Strategy,
    priority: u8,
    cpus: Vec<usize>,
}

impl Launch {
    fn spawn(&self, i: usize, rejoin: bool) -> std::io::Result<Child> {
        let name = ROLES[i].1;
        let mut cmd = Proc::new(&self.binaries[i]);
        cmd.arg("--scenario")
            .arg(&self.scenario)
            .arg("--run-id")
            .arg(&self.run_id)
            .arg("--run-dir")
            .arg(&self.out)
            .arg("--mode")
            .arg(self.mode.to_string())
            .arg("--strategy")
            .arg(self.strategy.to_string());
        if self.mode == Mode::Realtime && self.priority > 0 {
            // In data-flow order: the plant, then the observer (whose estimate the controller
            // waits for), then the controller.
            let below = match name {
                "plant" => 0,
                "observer" => 1,
                _ => 2,
            };
            cmd.arg("--priority")
                .arg(self.priority.saturating_sub(below).max(1).to_string());
        }
        if let Some(c) = self.cpus.get(i) {
            cmd.arg("--cpu").arg(c.to_string());
        }
        if rejoin {
            cmd.arg("--rejoin");
        }
        cmd.stdin(Stdio::null());
        // Should the executive itself die, each child gets SIGTERM: an orderly stop (the plant
        // to its safe stop), never a loop running on unsupervised and unrecorded.
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: between fork and exec only async-signal-safe calls: prctl, getppid, raise.
        unsafe {
            std::os::unix::process::CommandExt::pre_exec(&mut cmd, move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                if libc::getppid() != parent {
                    libc::raise(libc::SIGTERM);
                }
                Ok(())
            });
        }
        cmd.spawn()
    }
}

fn sibling(name: &str) -> Result<PathBuf, String> {
    let exe = std::env::current_exe()
        .map_err(|e| format!("cannot find the executive's own path: {e}"))?;
    let p = exe.with_file_name(name);
    if p.exists() {
        Ok(p)
    } else {
        Err(format!(
            "{} not found next to the executive; build the workspace (cargo build --release)",
            p.display()
        ))
    }
}

fn run(o: &RunOpts) -> Result<bool, RunError> {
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

fn run_locked(
    o: &RunOpts,
    s: Scenario,
    run: &RunId,
    locks: &mut RunLocks,
) -> Result<bool, RunError> {
    executive::ipc::check_shm_space().map_err(|e| format!("executive: {e}"))?;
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
    let free = executive::owned::free_bytes(&out).map_err(|e| format!("--out: {e}"))?;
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
    let split = executive::runlog::Split {
        file_bytes: u64::from(s.spec.output.log_file_mb) << 20,
        keep_files: s.spec.output.log_keep_files,
    };
    let mut log = RunLog::create(&log_path, &meta, Some(&s.to_toml()), split)?;
    let csv_path = out.join("trajectory.csv");
    let _ = std::fs::remove_file(&csv_path);
    let csv = (report::trajectory_rows(&s) > 0)
        .then(|| report::Trajectory::create(&csv_path, &s))
        .transpose()
        .map_err(|e| {
            format!(
                "{}: {}",
                csv_path.display(),
                executive::runlog::describe_io(&e)
            )
        })?;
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
    let ipc = |e: executive::ipc::IpcError| format!("executive: {e}");
    let buf = executive::ipc::RECORDER_BUFFER;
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
            csv_error.map(|e| format!("trajectory.csv: {}", executive::runlog::describe_io(&e)))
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
enum RunError {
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
struct Chans {
    js: Channel,
    cf: Channel,
    pe: Channel,
    tc: Channel,
    tel: Channel,
    gt: Channel,
    control: Channel,
    status: Channel,
}

struct Ports<'a> {
    js: &'a Subscriber<JointState>,
    cf: &'a Subscriber<CameraFrame>,
    pe: &'a Subscriber<PoseEstimate>,
    tc: &'a Subscriber<TorqueCommand>,
    tel: &'a Subscriber<ControllerTelemetry>,
    gt: &'a Subscriber<GroundTruth>,
    status: &'a Subscriber<NodeStatus>,
    control: &'a mut Publisher<RunControl>,
    log: &'a mut RunLog,
    ch: Chans,
}

impl Ports<'_> {
    /// Publishes a run-control command and logs it.
    fn send(&mut self, command: u32, start_ns: u64) -> Result<(), String> {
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
    fn statuses(&mut self) -> Result<Vec<NodeStatus>, String> {
        let mut v = vec![];
        while let Some(st) = self.status.receive().map_err(|e| e.to_string())? {
            self.log.write(self.ch.status, &st, clock::now_ns());
            v.push(st);
        }
        Ok(v)
    }
}

/// What the supervision loop keeps: the recorder (bounded) and how the run ended.
struct Recording {
    r: Recorder,
    stopped_by_user: bool,
    /// The first output write that failed (the run was stopped for it).
    write_error: Option<String>,
    /// Wall-clock time from tick 0 to the final state (or the last state recorded).
    wall_s: f64,
}

impl Recording {
    fn tick(&self) -> u64 {
        self.r.tick()
    }

    fn note(&mut self, text: String) {
        self.r.note(text);
    }

    fn injected(&mut self, tick: u64, text: String) {
        self.r.injected(tick, text);
    }
}

fn drain<T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Logged>(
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
fn drain_all(p: &mut Ports<'_>, rec: &mut Recording, s: &Scenario) -> Result<(), String> {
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

fn supervise(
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
    let mut pending: Vec<(u64, executive::scenario::FaultSpec)> = s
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
                    .map(|e| format!("trajectory.csv: {}", executive::runlog::describe_io(e)))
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
                if !stop_sent && !final_seen {
                    p.send(command::STOP, 0)?;
                    stop_sent = true;
                }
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
            if silent[i] {
                // Under `restart` the loop is to resume: a process that was only silent is
                // back, so the plant may leave a safe stop the silence caused.
                let resume = sv.on_failure == OnFailure::Restart
                    && !stop_sent
                    && !rt::stop_requested()
                    && !final_seen;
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
                    let resume = !stop_sent && !rt::stop_requested();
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
                rec.note(format!(
                    "{} missed its heartbeats for {} ms at tick {} (hung?)",
                    ROLES[i].1,
                    sv.heartbeat_timeout_ms,
                    rec.tick()
                ));
            }
            if quiet > hung_after {
                rec.note(format!(
                    "{} silent for {} ms: declared hung, sent SIGKILL",
                    ROLES[i].1, sv.hung_after_ms
                ));
                ch.signal(i, libc::SIGKILL);
                ch.signal(i, libc::SIGCONT);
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
            final_at = clock::now_ns();
            let k = rec.tick();
            if k < s.ticks && !stop_sent {
                rec.note(format!(
                    "the plant ended the run at tick {k} of {} on its own (a signal to it?)",
                    s.ticks
                ));
            }
        }
        // The user's stop (a signal to the executive, or Ctrl-C to the whole group, which the
        // children also get) comes before any exit it caused: no restart after it.
        if rt::stop_requested() && !stop_sent {
            rec.stopped_by_user = true;
            rec.note("stopped by the user (SIGINT/SIGTERM)".into());
            p.send(command::STOP, 0)?;
            stop_sent = true;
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
                let why_not = if stop_sent || final_seen || rt::stop_requested() {
                    Some("the run is ending".to_string())
                } else if sv.on_failure == OnFailure::Stop {
                    Some("restart policy `stop`".to_string())
                } else if name == "plant" {
                    Some("the plant is never restarted (the robot's state died with it)".into())
                } else if ch.restarts() >= sv.max_restarts {
                    Some(format!(
                        "no restart left ({} of {} used)",
                        ch.restarts(),
                        sv.max_restarts
                    ))
                } else {
                    None
                };
                match why_not {
                    None => match launch.spawn(i, true) {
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
                            p.send(command::STOP, 0)?;
                            stop_sent = true;
                        }
                    },
                    Some(why) if !stop_sent && !final_seen => {
                        // Orderly stop of the rest: the plant goes to its safe stop.
                        rec.note(format!("{why}: orderly stop of the rest"));
                        p.send(command::STOP, 0)?;
                        stop_sent = true;
                    }
                    Some(_) => {}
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

fn read_json(p: &Path) -> Value {
    std::fs::read_to_string(p)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

/// Who publishes each topic.
const PUBLISHERS: [(&str, &[&str]); 8] = [
    ("joint_state", &["plant"]),
    ("ground_truth", &["plant"]),
    ("camera_frame", &["plant"]),
    ("pose_estimate", &["observer"]),
    ("controller_telemetry", &["controller"]),
    ("torque_command", &["controller"]),
    ("node_status", &["plant", "observer", "controller"]),
    ("run_control", &["executive"]),
];

/// Per topic: published against recorded. Every sample carries its publisher's number, so
/// the log itself shows what was published up to the last sample it holds of each publisher;
/// a process that ended normally also reports its own count, which catches samples lost after
/// its last recorded one. A killed process reports nothing: what it may have sent after its
/// last recorded sample cannot be known (the note says so).
fn recording_table(
    topics: &[TopicCount],
    nodes: &serde_json::Map<String, Value>,
    ch: &Children,
    control_sent: u64,
) -> Value {
    let mut t = serde_json::Map::new();
    for (topic, pubs) in PUBLISHERS {
        let Some(c) = topics
            .iter()
            .find(|c| c.topic.trim_start_matches("vfx/") == topic)
        else {
            continue;
        };
        let mut tail = 0u64;
        let mut killed = vec![];
        for who in pubs {
            let (source, own) = if *who == "executive" {
                (0, Some(control_sent))
            } else {
                let Some(slot) = ch.procs.iter().find(|p| p.name == *who) else {
                    continue;
                };
                // Its own count, from the summary of the current incarnation.
                let own = nodes
                    .get(*who)
                    .filter(|x| x["pid"].as_u64() == Some(u64::from(slot.child.id())))
                    .and_then(|x| x["published"][topic].as_u64());
                // An incarnation that wrote no summary (killed, or failed) gave no count.
                if !slot.history.is_empty() || own.is_none() {
                    killed.push(*who);
                }
                let role = ROLES.iter().find(|(_, n)| n == who).map_or(0, |(r, _)| *r);
                (if topic == "node_status" { role } else { 0 }, own)
            };
            if let Some(own) = own {
                tail += own.saturating_sub(c.numbered_by_last(source));
            }
        }
        let mut row = json!({
            "published": c.numbered() + tail,
            "recorded": c.recorded,
            "lost": c.missing + tail,
            "publisher_restarts": c.restarts,
        });
        if !killed.is_empty() {
            row["note"] = json!(format!(
                "{} left no count of its own (killed or restarted): counted up to its last recorded sample",
                killed.join(", ")
            ));
        }
        t.insert(topic.to_string(), row);
    }
    Value::Object(t)
}

#[allow(clippy::too_many_arguments)]
fn finish(
    o: &RunOpts,
    s: &Scenario,
    out: &Path,
    rec: Recording,
    ch: &Children,
    leftovers: &[PathBuf],
    log: &executive::runlog::LogEnd,
    control_sent: u64,
) -> Result<bool, String> {
    let r = &rec.r;
    let topics = &log.topics;
    let (missing, before_first, filled) = (r.missing, r.before_first, r.filled);
    let mut deadlines = serde_json::Map::new();
    let mut nodes = serde_json::Map::new();
    for (_, name) in ROLES {
        let j = read_json(&out.join(format!("{name}.json")));
        if let Some(paths) = j["paths"].as_object() {
            for (k, v) in paths {
                deadlines.insert(k.clone(), v.clone());
            }
        }
        nodes.insert(name.to_string(), j["extra"].clone());
    }
    let plant_extra = &nodes.get("plant").cloned().unwrap_or(Value::Null);
    // Where the run ended: in the safe stop or not (the plant can leave it on RESUME).
    let safe_stop = plant_extra["safe_stop"]
        .as_bool()
        .unwrap_or_else(|| r.last_js.is_some_and(|j| j.flags & flags::SAFE_STOP != 0));
    let safe_stop_entered = r.safe_stop_entered;
    // The plant's own count; if the plant left none (killed), the recorded states' flags.
    let flagged = r.flagged_misses;
    let (torque_misses, misses_from) = match deadlines
        .get("torque_round_trip")
        .and_then(|v| v["misses"].as_u64())
    {
        Some(m) => (m, "the plant's torque_round_trip path"),
        None => (
            flagged,
            "the recorded joint states' TORQUE_MISSED flags (the plant left no summary)",
        ),
    };
    let mut processes = serde_json::Map::new();
    let mut exits = vec![];
    for p in &ch.procs {
        let mut inc: Vec<Value> = p
            .history
            .iter()
            .map(|(pid, c)| json!({ "pid": pid, "exit": c }))
            .collect();
        inc.push(json!({ "pid": p.child.id(), "exit": p.code }));
        processes.insert(
            p.name.to_string(),
            json!({ "exit": p.code, "restarts": p.history.len(), "incarnations": inc }),
        );
        exits.push((p.name, p.code));
    }
    let last_pe = r.last_pe;
    let faults = r.faults();
    let facts = RunFacts {
        mode: o.mode.to_string(),
        frames_accepted: last_pe.map_or(0, |e| e.frames_accepted),
        frames_rejected: last_pe.map_or(0, |e| e.frames_rejected),
        frames_dropped: plant_extra["frames_dropped"].as_u64().unwrap_or(0),
        deadlines: Value::Object(deadlines),
        safe_stop,
        faults: faults.clone(),
        processes: Value::Object(processes),
        wall_time_s: rec.wall_s,
    };
    let mut summary = r.acc.summary(s, &facts);
    let mut recording = recording_table(topics, &nodes, ch, control_sent);
    recording["ticks_without_plant_sample"] = json!(missing);
    recording["ticks_before_the_first_answer"] = json!(before_first);
    recording["ticks_filled_from_previous"] = json!(filled);
    recording["samples_after_their_tick_closed"] = json!(r.late);
    let files: Vec<String> = log
        .files
        .iter()
        .map(|f| {
            f.file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned())
        })
        .collect();
    recording["file"] = json!(files.first().cloned().unwrap_or_default());
    recording["files"] = json!(files);
    recording["files_removed"] = json!(log.removed);
    summary.json["recording"] = recording;
    summary.json["fault_windows"] = r.fault_windows();
    summary.json["safe_stop_entered"] = json!(safe_stop_entered);
    let restarts = ch.restarts();
    summary.json["restarts"] = json!(restarts);
    summary.json["on_failure"] = json!(s.spec.supervision.on_failure.to_string());
    summary.json["nodes"] = Value::Object(nodes);
    summary.json["strategy"] = json!(o.strategy.to_string());
    summary.json["leftover_iceoryx2_files"] = json!(
        leftovers
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
    );
    summary.json["deadlines_budget"] = json!({
        "torque_misses": torque_misses,
        "counted_from": misses_from,
        "miss_budget": s.spec.deadlines.miss_budget,
    });
    if restarts > 0 {
        summary.json["deadlines_note"] = json!(
            "the paths of a restarted process cover its last incarnation only (a killed process's histograms die with it)"
        );
    }
    let exits_ok = exits.iter().all(|(_, c)| *c == Some(0));
    let overruns = summary.json["deadlines"]["plant_wakeup_lateness"]["misses"]
        .as_u64()
        .unwrap_or(0);
    let deadlines_ok = torque_misses + overruns <= s.spec.deadlines.miss_budget;
    // Nothing may be missing from the run log.
    let lost: u64 = summary.json["recording"]
        .as_object()
        .map(|m| m.values().filter_map(|v| v["lost"].as_u64()).sum())
        .unwrap_or(0);
    // Every tick of the plant is there, and the observer and controller answered from the
    // warm-up on (realtime: in the first ticks after START a late wake-up can skip a state,
    // and those ticks have no estimate or torque to report yet).
    let warmup_ticks = match o.mode {
        Mode::Realtime => {
            u64::from(s.spec.deadlines.warmup_ms) * 1_000_000 / (s.period_s * 1e9) as u64
        }
        Mode::Lockstep => 0,
    };
    let complete =
        missing == 0 && before_first <= warmup_ticks && r.acc.rows() + before_first == s.ticks + 1;
    let passed = summary.converged
        && deadlines_ok
        && !safe_stop
        && exits_ok
        && complete
        && lost == 0
        && !rec.stopped_by_user
        && rec.write_error.is_none();
    summary.json["passed"] = json!(passed);
    summary.json["output_error"] = json!(rec.write_error);
    summary.json["deadlines_budget"]["plant_overruns"] = json!(overruns);
    report::write_summary(out, &summary)
        .and_then(|()| report::write_plots(out, s, &r.acc))
        .map_err(|e| {
            format!(
                "writing the report to {}: {}",
                out.display(),
                executive::runlog::describe_io(&e)
            )
        })?;
    let mut text = report::text(&summary);
    text += &report::deadline_table(&summary.json["deadlines"]);
    if let Some(n) = summary.json["deadlines_note"].as_str() {
        text += &format!("({n})\n");
    }
    text += &report::recording_table(&summary.json["recording"]);
    text += &report::fault_table(&summary.json["fault_windows"]);
    if !faults.is_empty() {
        text += "faults, observations and reactions, in order:\n";
        for f in &faults {
            text += &format!("  {f}\n");
        }
    }
    let exits_text: Vec<String> = exits
        .iter()
        .map(|(n, c)| match c {
            Some(c) if *c < 0 => format!("{n} killed by signal {}", -c),
            Some(c) => format!("{n} exit {c}"),
            None => format!("{n} not reaped"),
        })
        .collect();
    text += &format!(
        "torque misses {torque_misses} (from {misses_from}) and plant overruns {overruns}, budget {}; safe stop at the end {safe_stop} (entered {safe_stop_entered}), restarts {}; {}\npassed: {passed}{}\n",
        s.spec.deadlines.miss_budget,
        restarts,
        exits_text.join(", "),
        if passed {
            String::new()
        } else {
            let mut why = vec![];
            if rec.stopped_by_user {
                why.push("stopped by the user");
            }
            if rec.write_error.is_some() {
                why.push("an output write failed");
            }
            if !summary.converged {
                why.push("not converged");
            }
            if !deadlines_ok {
                why.push("over the miss budget");
            }
            if lost > 0 {
                why.push("samples lost in the run log");
            }
            if safe_stop {
                why.push("ended in the safe stop");
            }
            if !exits_ok {
                why.push("a process did not exit 0");
            }
            if !complete {
                why.push("ticks missing");
            }
            format!(" ({})", why.join(", "))
        }
    );
    std::fs::write(out.join("report.txt"), &text).map_err(|e| e.to_string())?;
    say(&text);
    say(&format!("report written to {}\n", out.display()));
    Ok(passed)
}
