//! `executive`: validates a scenario, launches the plant, observer and controller as
//! separate processes on the run's own iceoryx2 identity, supervises them, records every
//! topic, stops them in order and writes the run report.

use clap::{Parser, Subcommand};
use executive::clock::{self, Strategy};
use executive::contract::{
    self, CameraFrame, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, command, flags, role, services, state,
};
use executive::ipc::{Publisher, RunId, Subscriber};
use executive::node::{self as rt, Mode};
use executive::report::{self, FrameRecord, Row, RunFacts};
use executive::scenario::{FaultKind, Scenario};
use model::robot::JointVector;
use nalgebra::Vector6;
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
    Run {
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
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Cmd::Check { scenario } => match Scenario::load(&scenario) {
            Ok(s) => {
                print!("{}", describe(&s));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("executive check: {}: {e}", scenario.display());
                ExitCode::from(2)
            }
        },
        Cmd::Clean { run_id } => match clean(&run_id) {
            Ok(n) => {
                println!("removed {n} files of run {run_id}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("executive clean: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Run {
            scenario,
            mode,
            duration,
            out,
            strategy,
            priority,
            cpus,
            run_id,
            quiet,
            faults,
        } => {
            rt::install_signal_handlers();
            let opts = RunOpts {
                scenario,
                mode,
                duration,
                out,
                strategy,
                priority,
                cpus,
                run_id,
                quiet,
                faults,
            };
            match run(&opts) {
                Ok(true) => ExitCode::SUCCESS,
                Ok(false) => ExitCode::from(1),
                Err(e) => {
                    eprintln!("executive run: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}

fn fault_name(k: FaultKind) -> &'static str {
    match k {
        FaultKind::DropFrames => "drop-frames",
        FaultKind::NanFrame => "nan-frame",
        FaultKind::Outliers => "outliers",
        FaultKind::NanTorque => "nan-torque",
        FaultKind::LateTorque => "late-torque",
        FaultKind::Kill => "kill",
        FaultKind::Stall => "stall",
    }
}

fn clean(id: &str) -> Result<usize, String> {
    let run = RunId::new(id).map_err(|e| format!("--run-id: {e}"))?;
    let me = std::process::id().to_string();
    for entry in std::fs::read_dir("/proc")
        .map_err(|e| e.to_string())?
        .flatten()
    {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == me || !name.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) {
            let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
            // Only our own processes count (a script that was given the id does not).
            let prog = args.first().map(|a| {
                Path::new(std::str::from_utf8(a).unwrap_or(""))
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
            });
            let ours = matches!(
                prog.flatten().as_deref(),
                Some("plant" | "observer" | "controller" | "executive")
            );
            if ours
                && args
                    .windows(2)
                    .any(|w| w[0] == b"--run-id" && w[1] == id.as_bytes())
            {
                return Err(format!("process {name} of run {id} is still running"));
            }
        }
    }
    let found = run.leftover_files().len();
    if found > 0 {
        // Let iceoryx2 release what dead nodes held, then remove the rest.
        if let Ok(node) = rt::node(&run, "cleaner") {
            let _ = node.try_cleanup_dead_nodes();
        }
    }
    run.remove_files();
    Ok(found)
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
    t
}

struct RunOpts {
    scenario: PathBuf,
    mode: Mode,
    duration: Option<f64>,
    out: Option<PathBuf>,
    strategy: Strategy,
    priority: u8,
    cpus: String,
    run_id: Option<String>,
    quiet: bool,
    faults: Vec<executive::scenario::FaultSpec>,
}

const ROLES: [(u32, &str); 3] = [
    (role::PLANT, "plant"),
    (role::OBSERVER, "observer"),
    (role::CONTROLLER, "controller"),
];

struct Children {
    procs: Vec<(&'static str, Child, Option<i32>)>,
}

impl Children {
    /// Notices a child that exited; returns its name and code.
    fn poll(&mut self) -> Option<(&'static str, i32)> {
        let mut found = None;
        for (name, child, code) in self.procs.iter_mut() {
            if code.is_none() {
                if let Ok(Some(st)) = child.try_wait() {
                    // Killed by a signal: minus the signal number.
                    let c = st.code().unwrap_or_else(|| {
                        -std::os::unix::process::ExitStatusExt::signal(&st).unwrap_or(1)
                    });
                    *code = Some(c);
                    found = Some((*name, c));
                }
            }
        }
        found
    }

    fn all_exited(&mut self) -> bool {
        self.poll();
        self.procs.iter().all(|(_, _, c)| c.is_some())
    }

    fn signal_all(&mut self, sig: i32) {
        for (_, child, code) in self.procs.iter_mut() {
            if code.is_none() {
                // SAFETY: kill(2) on our own child's pid.
                unsafe { libc::kill(child.id() as i32, sig) };
            }
        }
    }

    /// Waits up to `timeout` for every child, then kills and reaps the rest.
    fn reap(&mut self, timeout: Duration) {
        let until = clock::now_ns() + timeout.as_nanos() as u64;
        while !self.all_exited() && clock::now_ns() < until {
            std::thread::sleep(Duration::from_millis(5));
        }
        for (_, child, code) in self.procs.iter_mut() {
            if code.is_none() {
                let _ = child.kill();
                *code = child.wait().ok().map(|s| s.code().unwrap_or(-9));
            }
        }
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

fn run(o: &RunOpts) -> Result<bool, String> {
    let mut s =
        Scenario::load(&o.scenario).map_err(|e| format!("{}: {e}", o.scenario.display()))?;
    if o.duration.is_some() || !o.faults.is_empty() {
        let mut spec = s.spec.clone();
        if let Some(d) = o.duration {
            spec.duration_s = d;
        }
        spec.faults.extend(o.faults.iter().cloned());
        let what = match (o.duration.is_some(), !o.faults.is_empty()) {
            (true, true) => "--duration and --fault",
            (true, false) => "--duration",
            _ => "--fault",
        };
        s = Scenario::validate(spec).map_err(|e| format!("{what}: {e}"))?;
    }
    let run = match &o.run_id {
        Some(id) => RunId::new(id).map_err(|e| format!("--run-id: {e}"))?,
        None => RunId::fresh(),
    };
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
        return Err(format!(
            "--cpus: give three CPUs (plant,observer,controller), got {}",
            cpus.len()
        ));
    }
    let out = o
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/{}-{}", s.spec.name, o.mode)));
    std::fs::create_dir_all(&out).map_err(|e| format!("--out {}: {e}", out.display()))?;
    let out = out
        .canonicalize()
        .map_err(|e| format!("--out {}: {e}", out.display()))?;
    // The processes load the run's own copy: the file with the command line's overrides.
    let scenario_path = out.join("scenario.toml");
    std::fs::write(&scenario_path, s.to_toml())
        .map_err(|e| format!("{}: {e}", scenario_path.display()))?;

    // Every binary is there before anything is created.
    let binaries: Vec<PathBuf> = ROLES
        .iter()
        .map(|(_, name)| sibling(name))
        .collect::<Result<_, _>>()?;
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

    run.restrict_files();
    let mut children = Children { procs: vec![] };
    for (i, (_, name)) in ROLES.iter().enumerate() {
        let mut cmd = Proc::new(&binaries[i]);
        cmd.arg("--scenario")
            .arg(&scenario_path)
            .arg("--run-id")
            .arg(run.as_str())
            .arg("--run-dir")
            .arg(&out)
            .arg("--mode")
            .arg(o.mode.to_string())
            .arg("--strategy")
            .arg(o.strategy.to_string());
        if o.mode == Mode::Realtime && o.priority > 0 {
            // In data-flow order: the plant, then the observer (whose estimate the controller
            // waits for), then the controller.
            let below = match *name {
                "plant" => 0,
                "observer" => 1,
                _ => 2,
            };
            cmd.arg("--priority")
                .arg(o.priority.saturating_sub(below).max(1).to_string());
        }
        if let Some(c) = cpus.get(i) {
            cmd.arg("--cpu").arg(c.to_string());
        }
        cmd.stdin(Stdio::null());
        match cmd.spawn() {
            Ok(child) => children.procs.push((name, child, None)),
            Err(e) => {
                children.signal_all(libc::SIGTERM);
                children.reap(Duration::from_secs(5));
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
                return Err(format!("starting {name}: {e}"));
            }
        }
    }

    let result = supervise(
        o,
        &s,
        &run,
        &out,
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
        },
    );
    children.reap(Duration::from_secs(5));
    let exits: Vec<(&str, Option<i32>)> = children.procs.iter().map(|(n, _, c)| (*n, *c)).collect();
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
    let rec = result?;
    finish(o, &s, &out, rec, &exits, &leftovers)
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
}

/// Everything recorded from the topics.
#[derive(Default)]
struct Recording {
    js: Vec<JointState>,
    cf: Vec<CameraFrame>,
    pe: Vec<PoseEstimate>,
    tc: Vec<TorqueCommand>,
    tel: Vec<ControllerTelemetry>,
    gt: Vec<GroundTruth>,
    faults: Vec<String>,
    stopped_by_user: bool,
}

fn drain<T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    sub: &Subscriber<T>,
    into: &mut Vec<T>,
) -> Result<(), String> {
    while let Some(x) = sub.receive().map_err(|e| format!("recorder: {e}"))? {
        into.push(x);
    }
    Ok(())
}

/// Everything waiting on the recorded topics, ground truth first (the plant publishes it
/// before the state of the same tick).
fn drain_all(p: &Ports<'_>, rec: &mut Recording) -> Result<(), String> {
    drain(p.gt, &mut rec.gt)?;
    drain(p.cf, &mut rec.cf)?;
    drain(p.js, &mut rec.js)?;
    drain(p.pe, &mut rec.pe)?;
    drain(p.tel, &mut rec.tel)?;
    drain(p.tc, &mut rec.tc)
}

fn supervise(
    o: &RunOpts,
    s: &Scenario,
    run: &RunId,
    out: &Path,
    ch: &mut Children,
    p: Ports<'_>,
) -> Result<Recording, String> {
    let n = s.ticks as usize + 1;
    let mut rec = Recording {
        js: Vec::with_capacity(n),
        pe: Vec::with_capacity(n),
        tc: Vec::with_capacity(n),
        tel: Vec::with_capacity(n),
        gt: Vec::with_capacity(n),
        ..Default::default()
    };
    let control_seq = |c: u32, start_ns: u64, seq: u64| RunControl {
        seq,
        publish_ns: clock::now_ns(),
        command: c,
        _reserved: 0,
        start_ns,
    };
    // 1. Wait until every node is alive, its ports made and connected.
    let mut ready = [false; 3];
    let t_ready = clock::now_ns() + 20_000_000_000;
    while !ready.iter().all(|r| *r) {
        if let Some((name, code)) = ch.poll() {
            return Err(format!(
                "{name} exited with code {code} before the run started (see its message above)"
            ));
        }
        if rt::stop_requested() {
            p.control
                .publish(&control_seq(command::STOP, 0, 1))
                .map_err(|e| e.to_string())?;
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
        while let Some(st) = p.status.receive().map_err(|e| e.to_string())? {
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
    p.control
        .publish(&control_seq(command::START, start_ns, 2))
        .map_err(|e| e.to_string())?;
    let _ = writeln!(
        std::io::stderr(),
        "executive: run {} started: {} {} ticks, {} strategy, output {}",
        run.as_str(),
        o.mode,
        s.ticks,
        o.strategy,
        out.display()
    );

    // 2. Record and supervise until the plant's final state and every child's exit.
    let mut last_progress = 0u64;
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
    let mut resume: Vec<(u64, i32, String)> = vec![];
    for f in s
        .spec
        .faults
        .iter()
        .filter(|f| !matches!(f.kind, FaultKind::Kill | FaultKind::Stall))
    {
        rec.faults.push(format!(
            "injected: {} at {} s (in the {} process)",
            fault_name(f.kind),
            f.at_s,
            if matches!(f.kind, FaultKind::NanTorque | FaultKind::LateTorque) {
                "controller"
            } else {
                "plant's camera"
            }
        ));
    }
    let mut last_beat = [clock::now_ns(); 3];
    let mut silent = [false; 3];
    loop {
        drain_all(&p, &mut rec)?;
        let now = clock::now_ns();
        while let Some(st) = p.status.receive().map_err(|e| e.to_string())? {
            if let Some(i) = ROLES.iter().position(|(r, _)| *r == st.role) {
                if silent[i] {
                    rec.faults.push(format!(
                        "{} heartbeat back after {} ms",
                        ROLES[i].1,
                        (now - last_beat[i]) / 1_000_000
                    ));
                    silent[i] = false;
                }
                last_beat[i] = now;
            }
        }
        // A process that is alive but silent for 300 ms (3 heartbeats) is hung.
        for i in 0..3 {
            let alive = ch.procs.get(i).is_some_and(|(_, _, c)| c.is_none());
            if alive && !silent[i] && !final_seen && now - last_beat[i] > 300_000_000 {
                silent[i] = true;
                rec.faults.push(format!(
                    "{} missed its heartbeats for 300 ms at tick {} (hung?)",
                    ROLES[i].1,
                    rec.js.last().map_or(0, |j| j.seq)
                ));
            }
        }
        let tick = rec.js.last().map_or(0, |j| j.seq);
        let mut i = 0;
        while i < pending.len() {
            if tick < pending[i].0 {
                i += 1;
                continue;
            }
            let (_, f) = pending.remove(i);
            let name = f.process.clone().unwrap_or_default();
            if let Some((_, child, None)) = ch.procs.iter().find(|(n, _, _)| *n == name) {
                let pid = child.id() as i32;
                match f.kind {
                    FaultKind::Kill => {
                        // SAFETY: kill(2) on our own child.
                        unsafe { libc::kill(pid, libc::SIGKILL) };
                        rec.faults
                            .push(format!("injected: SIGKILL to {name} at tick {tick}"));
                    }
                    _ => {
                        // SAFETY: kill(2) on our own child.
                        unsafe { libc::kill(pid, libc::SIGSTOP) };
                        rec.faults.push(format!(
                            "injected: {name} stopped (SIGSTOP) for {} s at tick {tick}",
                            f.duration_s
                        ));
                        resume.push((now + (f.duration_s * 1e9) as u64, pid, name));
                    }
                }
            }
        }
        resume.retain(|(at, pid, name)| {
            if now >= *at {
                // SAFETY: kill(2) on our own child.
                unsafe { libc::kill(*pid, libc::SIGCONT) };
                rec.faults
                    .push(format!("injected: {name} continued (SIGCONT)"));
                false
            } else {
                true
            }
        });
        if !final_seen && rec.js.last().is_some_and(|j| j.flags & flags::FINAL != 0) {
            final_seen = true;
            final_at = clock::now_ns();
        }
        if let Some((name, code)) = ch.poll() {
            if code != 0 || !final_seen {
                let how = if code < 0 {
                    format!("was killed by signal {}", -code)
                } else {
                    format!("exited with code {code}")
                };
                rec.faults.push(format!(
                    "{name} {how} at tick {}",
                    rec.js.last().map_or(0, |j| j.seq)
                ));
                if !stop_sent {
                    // Orderly stop of the rest: the plant goes to its safe stop.
                    p.control
                        .publish(&control_seq(command::STOP, 0, 3))
                        .map_err(|e| e.to_string())?;
                    stop_sent = true;
                }
            }
        }
        if rt::stop_requested() && !stop_sent {
            rec.stopped_by_user = true;
            rec.faults
                .push("stopped by the user (SIGINT/SIGTERM)".into());
            p.control
                .publish(&control_seq(command::STOP, 0, 3))
                .map_err(|e| e.to_string())?;
            stop_sent = true;
        }
        if ch.all_exited() {
            break;
        }
        // After the final state, give the others a moment to flush; then stop them.
        if final_seen && clock::now_ns() - final_at > 3_000_000_000 {
            rec.faults
                .push("a process did not exit within 3 s of the final state".into());
            ch.signal_all(libc::SIGTERM);
            break;
        }
        if !o.quiet && clock::now_ns() - last_progress > 1_000_000_000 {
            last_progress = clock::now_ns();
            let k = rec.js.last().map_or(0, |j| j.seq);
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
    // Whatever is still in the buffers.
    std::thread::sleep(Duration::from_millis(20));
    drain_all(&p, &mut rec)?;
    if !o.quiet {
        let _ = writeln!(std::io::stderr());
    }
    Ok(rec)
}

/// Rows by tick from the recorded topics. A tick needs the plant's state and ground truth; when
/// the observer or controller skipped it (realtime catches up by taking the newest state),
/// their previous samples stand in, which is what the plant had: it held the previous torque.
/// Returns the rows, the ticks without a plant sample, and the ticks filled in.
fn rows(s: &Scenario, rec: &Recording) -> (Vec<Row>, u64, u64) {
    let n = s.ticks as usize + 1;
    let index = |seqs: &mut dyn Iterator<Item = u64>| {
        let mut v = vec![usize::MAX; n];
        for (i, k) in seqs.enumerate() {
            if (k as usize) < n {
                v[k as usize] = i;
            }
        }
        v
    };
    let gi = index(&mut rec.gt.iter().map(|x| x.seq));
    let ji = index(&mut rec.js.iter().map(|x| x.seq));
    let pi = index(&mut rec.pe.iter().map(|x| x.seq));
    let ti = index(&mut rec.tel.iter().map(|x| x.seq));
    let ci = index(&mut rec.tc.iter().map(|x| x.seq));
    let mut out = Vec::with_capacity(n);
    let (mut missing, mut filled) = (0, 0);
    let (mut e, mut t, mut c) = (None, None, None);
    for k in 0..n {
        if gi[k] == usize::MAX || ji[k] == usize::MAX {
            missing += 1;
            continue;
        }
        if [pi[k], ti[k], ci[k]].contains(&usize::MAX) {
            filled += 1;
        }
        if pi[k] != usize::MAX {
            e = Some(&rec.pe[pi[k]]);
        }
        if ti[k] != usize::MAX {
            t = Some(&rec.tel[ti[k]]);
        }
        if ci[k] != usize::MAX {
            c = Some(&rec.tc[ci[k]]);
        }
        let (Some(e), Some(t), Some(c)) = (e, t, c) else {
            missing += 1;
            continue;
        };
        let (g, j) = (&rec.gt[gi[k]], &rec.js[ji[k]]);
        out.push(Row {
            tick: k as u64,
            q: JointVector::from_column_slice(&j.q),
            qd: JointVector::from_column_slice(&j.qd),
            command: Vector6::from_column_slice(&c.tau),
            truth: contract::motion(&g.p_co, &g.r_co),
            estimate: contract::motion(&e.p, &e.r),
            u_c: Vector6::from_column_slice(&t.u_c),
            u_e: Vector6::from_column_slice(&e.u_e),
            xi: JointVector::from_column_slice(&t.xi),
            mode: t.mode as u8,
            flags: j.flags & !(flags::FINAL | flags::TORQUE_MISSED | flags::SAFE_STOP),
        });
    }
    (out, missing, filled)
}

/// Sequence gaps of a recorded topic (samples the recorder did not see).
fn gaps(seqs: impl Iterator<Item = u64>) -> u64 {
    let mut prev: Option<u64> = None;
    let mut lost = 0;
    for s in seqs {
        if let Some(p) = prev {
            if s > p + 1 {
                lost += s - p - 1;
            }
        }
        prev = Some(s);
    }
    lost
}

fn read_json(p: &Path) -> Value {
    std::fs::read_to_string(p)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

fn finish(
    o: &RunOpts,
    s: &Scenario,
    out: &Path,
    rec: Recording,
    exits: &[(&str, Option<i32>)],
    leftovers: &[PathBuf],
) -> Result<bool, String> {
    let (rows, missing, filled) = rows(s, &rec);
    let derived: Vec<_> = rows.iter().map(|r| report::derive(s, r)).collect();
    let latency = s.latency_ticks();
    let frames: Vec<FrameRecord> = rec
        .cf
        .iter()
        .map(|f| FrameRecord {
            publish_tick: f.capture_tick + latency,
            capture_tick: f.capture_tick,
            seq: f.seq,
            features: f.to_features(),
        })
        .collect();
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
    let safe_stop = plant_extra["safe_stop"].as_bool().unwrap_or(false)
        || rec.js.iter().any(|j| j.flags & flags::SAFE_STOP != 0);
    let torque_misses = deadlines
        .get("torque_round_trip")
        .and_then(|v| v["misses"].as_u64())
        .unwrap_or(0);
    let mut processes = serde_json::Map::new();
    for (name, code) in exits {
        processes.insert(name.to_string(), json!({ "exit": code }));
    }
    let last_pe = rec.pe.last();
    let facts = RunFacts {
        mode: o.mode.to_string(),
        frames_accepted: last_pe.map_or(0, |e| e.frames_accepted),
        frames_rejected: last_pe.map_or(0, |e| e.frames_rejected),
        frames_dropped: plant_extra["frames_dropped"].as_u64().unwrap_or(0),
        deadlines: Value::Object(deadlines),
        safe_stop,
        faults: rec.faults.clone(),
        processes: Value::Object(processes),
        wall_time_s: 0.0,
    };
    let mut summary = report::summarise(s, &rows, &derived, &frames, &facts);
    let js_gaps = gaps(rec.js.iter().map(|x| x.seq));
    summary.json["recording"] = json!({
        "joint_state": { "recorded": rec.js.len(), "gaps": js_gaps },
        "camera_frame": { "recorded": rec.cf.len(), "published": plant_extra["frames_published"] },
        "pose_estimate": { "recorded": rec.pe.len(), "gaps": gaps(rec.pe.iter().map(|x| x.seq)) },
        "torque_command": { "recorded": rec.tc.len(), "gaps": gaps(rec.tc.iter().map(|x| x.seq)) },
        "controller_telemetry": { "recorded": rec.tel.len(), "gaps": gaps(rec.tel.iter().map(|x| x.seq)) },
        "ground_truth": { "recorded": rec.gt.len(), "gaps": gaps(rec.gt.iter().map(|x| x.seq)) },
        "ticks_without_plant_sample": missing,
        "ticks_filled_from_previous": filled,
    });
    summary.json["nodes"] = Value::Object(nodes);
    summary.json["strategy"] = json!(o.strategy.to_string());
    summary.json["leftover_iceoryx2_files"] = json!(
        leftovers
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
    );
    summary.json["deadlines_budget"] =
        json!({ "torque_misses": torque_misses, "miss_budget": s.spec.deadlines.miss_budget });
    let exits_ok = exits.iter().all(|(_, c)| *c == Some(0));
    let deadlines_ok = torque_misses <= s.spec.deadlines.miss_budget;
    let complete = rows.len() == s.ticks as usize + 1;
    let passed = summary.converged
        && deadlines_ok
        && !safe_stop
        && exits_ok
        && complete
        && !rec.stopped_by_user;
    summary.json["passed"] = json!(passed);
    report::write(out, s, &summary, &rows, &derived, &frames)
        .map_err(|e| format!("writing the report to {}: {e}", out.display()))?;
    let mut text = report::text(&summary);
    text += &report::deadline_table(&summary.json["deadlines"]);
    text += &format!(
        "torque misses {torque_misses} (budget {}), safe stop {safe_stop}, processes {:?}\npassed: {passed}\n",
        s.spec.deadlines.miss_budget, exits
    );
    std::fs::write(out.join("report.txt"), &text).map_err(|e| e.to_string())?;
    print!("{text}");
    println!("report written to {}", out.display());
    Ok(passed)
}
