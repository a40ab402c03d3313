//! `executive agent`: the executive of a host that runs one process of a run whose plant and
//! controller run on another host (`executive run --remote observer`). It starts this host's
//! link (`vfx-link`) and the process, applies the scenario's restart policy to both, and when
//! the process is done, or on SIGINT or SIGTERM, stops and reaps them and removes what the run
//! left on this host. Starting, stopping and the run's end come over the link from the other
//! host's executive (START, STOP on `vfx/run_control`, the final joint state).

use super::launch::{Launch, stop, wait_for_topics, with_parent_death};
use super::locks::{RunLocks, take_clean};
use super::policy::{Decision, Happened, Policy, Role};
use runtime::clock::{self, Strategy};
use runtime::driver::{self as rt, Mode};
use runtime::ipc::RunId;
use runtime::placement::sibling;
use runtime::placement::{Endpoints, LINK_SILENT, link_command, parse_remote};
use runtime::scenario::Scenario;
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::Duration;

/// `executive agent`'s options.
#[derive(clap::Args)]
pub struct AgentOpts {
    /// The run's scenario (the same file as the other host's)
    pub scenario: PathBuf,
    /// The process this host runs: `observer`
    #[arg(long, value_parser = parse_remote)]
    pub role: Role,
    /// The run's identity on this host
    #[arg(long)]
    pub run_id: String,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// How the process waits for inputs: event, spin or hybrid
    #[arg(long, default_value = "event", value_parser = Strategy::parse)]
    pub strategy: Strategy,
    /// SCHED_FIFO priority of the plant on the other host (the observer here gets one less,
    /// as there); 0 keeps SCHED_OTHER. Realtime mode only
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(u8).range(0..=99))]
    pub priority: u8,
    /// Where the process writes its summary and histograms (default runs/<scenario>-<mode>-<role>)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A Zenoh endpoint this host's link listens on, e.g. tcp/0.0.0.0:7447 (repeatable)
    #[arg(long)]
    pub link_listen: Vec<String>,
    /// The other host's link, e.g. tcp/10.0.0.1:7447 (repeatable)
    #[arg(long)]
    pub link_connect: Vec<String>,
}

/// How the agent's processes ended.
pub struct AgentOutcome {
    pub process_exit: Option<i32>,
    pub link_exit: Option<i32>,
    /// The link failed by itself (not stopped by this agent): the run here did not end as
    /// the other host ended it, whatever the process's exit code after being stopped.
    pub link_failed: bool,
    pub restarts: u32,
    pub notes: Vec<String>,
    /// The link's account (report.txt's lines), empty if it wrote none.
    pub link: String,
}

impl AgentOutcome {
    pub fn ok(&self) -> bool {
        self.process_exit == Some(0) && !self.link_failed
    }
}

pub fn agent(o: &AgentOpts) -> Result<AgentOutcome, String> {
    let s = Scenario::load(&o.scenario).map_err(|e| format!("{}: {e}", o.scenario.display()))?;
    let ends = Endpoints {
        listen: o.link_listen.clone(),
        connect: o.link_connect.clone(),
    };
    ends.check(Some(o.role)).map_err(|e| e.to_string())?;
    let run = RunId::new(&o.run_id).map_err(|e| format!("--run-id: {e}"))?;
    let mut locks = take_clean(&run, "executive agent", |why| {
        format!("--run-id {}: that run is live here: {why}", run.as_str())
    })?;
    let result = run_locked(o, &s, &run, &ends, &mut locks);
    locks.release();
    result
}

fn run_locked(
    o: &AgentOpts,
    s: &Scenario,
    run: &RunId,
    ends: &Endpoints,
    locks: &mut RunLocks,
) -> Result<AgentOutcome, String> {
    let out = o.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!("runs/{}-{}-{}", s.spec.name, o.mode, o.role.name()))
    });
    runtime::owned::output_dir(&out).map_err(|e| format!("--out {}: {e}", out.display()))?;
    let scenario = o
        .scenario
        .canonicalize()
        .map_err(|e| format!("{}: {e}", o.scenario.display()))?;
    let (link_bin, link_args) = link_command(s, run.as_str(), false, ends, &out).map_err(|e| e.to_string())?;
    let i = o.role.index();
    let mut binaries = vec![PathBuf::new(); Role::ALL.len()];
    binaries[i] = sibling(o.role.name()).map_err(|e| e.to_string())?;
    let launch = Launch {
        binaries,
        scenario,
        run_id: run.as_str().to_string(),
        out,
        mode: o.mode,
        strategy: o.strategy,
        priority: o.priority,
        cpus: vec![],
        remote: None,
    };
    locks.admit_nodes();
    let spawn_link = || {
        let mut c = Command::new(&link_bin);
        c.args(&link_args).stdin(std::process::Stdio::null());
        with_parent_death(c).spawn()
    };
    let mut link = spawn_link().map_err(|e| format!("{}: {e}", link_bin.display()))?;
    // The link makes the topics as the run makes them; the process opens them after.
    if let Err(e) = wait_for_topics(run, &mut link) {
        stop(&mut [&mut link]);
        run.remove_files();
        return Err(e);
    }
    let process = match launch.spawn(i, false) {
        Ok(c) => c,
        Err(e) => {
            stop(&mut [&mut link]);
            run.remove_files();
            return Err(format!("{}: {e}", launch.binaries[i].display()));
        }
    };
    eprintln!(
        "executive agent: run {}: {} (pid {}) and its link (pid {}) started",
        run.as_str(),
        o.role.name(),
        process.id(),
        link.id()
    );
    let mut children = AgentChildren {
        role: o.role,
        launch: &launch,
        spawn_link: &spawn_link,
        process,
        link,
    };
    let mut out = supervise(s, &mut children)?;
    let AgentChildren {
        mut process,
        mut link,
        ..
    } = children;
    // The process is done (or given up): the link follows the final state by itself; give
    // it its grace, then stop whatever still runs.
    let until = clock::now_ns() + 5_000_000_000;
    while out.process_exit == Some(0)
        && link.try_wait().ok().flatten().is_none()
        && clock::now_ns() < until
        && !rt::stop_requested()
    {
        std::thread::sleep(Duration::from_millis(10));
    }
    stop(&mut [&mut process, &mut link]);
    let exit_of = |c: &mut Child| c.try_wait().ok().flatten().map(super::children::exit_code);
    out.process_exit = out.process_exit.or_else(|| exit_of(&mut process));
    out.link_exit = out.link_exit.or_else(|| exit_of(&mut link));
    if let Ok(node) = runtime::ipc::node(run, "agent") {
        let _ = node.try_cleanup_dead_nodes();
    }
    run.remove_files();
    if let Some(l) =
        runtime::summary::LinkSummary::read(&launch.out).and_then(|l| serde_json::to_value(l).ok())
    {
        out.link = super::summary::link_text(&l);
    }
    Ok(out)
}

/// The agent's two children: the process of its role and this host's link.
struct AgentChildren<'a> {
    role: Role,
    launch: &'a Launch,
    spawn_link: &'a dyn Fn() -> std::io::Result<Child>,
    process: Child,
    link: Child,
}

/// Watches the process and the link until the process is done, the run is over, or the
/// policy stops it; a failed child is started again when the policy decides so (the link
/// stands in for the role's connection to the other host: its failure is the role's).
fn supervise(s: &Scenario, c: &mut AgentChildren<'_>) -> Result<AgentOutcome, String> {
    let name = c.role.name();
    let mut policy = Policy::new(&s.spec.supervision);
    let mut out = AgentOutcome {
        process_exit: None,
        link_exit: None,
        link_failed: false,
        restarts: 0,
        notes: vec![],
        link: String::new(),
    };
    // When the link saw the run's end (it exited 0) and the process has not.
    let mut run_over_at: Option<u64> = None;
    let max = s.spec.supervision.max_restarts;
    loop {
        if rt::stop_requested() {
            policy.decide(&Happened::UserStop, out.restarts);
            out.notes.push("stopped by a signal".into());
            return Ok(out);
        }
        if run_over_at.is_some_and(|t| clock::now_ns() > t + PROCESS_GRACE_NS) {
            out.notes.push(format!(
                "the link saw the run's end, the {name} not within {} s (the final state was lost \
                 on the way): stopped",
                PROCESS_GRACE_NS / 1_000_000_000
            ));
            return Ok(out);
        }
        if let Ok(Some(st)) = c.process.try_wait() {
            let code = super::children::exit_code(st);
            if code == 0 {
                out.process_exit = Some(0);
                return Ok(out);
            }
            out.notes.push(format!("{name} exited with code {code}"));
            match policy.decide(&Happened::Exited { role: c.role, code }, out.restarts) {
                Decision::Restart(_) => {
                    out.restarts += 1;
                    c.process = c
                        .launch
                        .spawn(c.role.index(), true)
                        .map_err(|e| format!("restarting {name}: {e}"))?;
                    out.notes.push(format!(
                        "restart policy: {name} started again (restart {} of {max})",
                        out.restarts
                    ));
                    continue;
                }
                _ => {
                    out.process_exit = Some(code);
                    return Ok(out);
                }
            }
        }
        if out.link_exit.is_none()
            && let Ok(Some(st)) = c.link.try_wait()
        {
            let code = super::children::exit_code(st);
            if code == 0 {
                // It saw the run's end (the final state, or the other link's word of it): the
                // process finishes by itself, given the final state.
                policy.decide(&Happened::Final, out.restarts);
                out.link_exit = Some(0);
                run_over_at = Some(clock::now_ns());
                continue;
            }
            out.link_failed = true;
            if code == LINK_SILENT {
                // The other host is gone (or unreachable): a new link would wait for it
                // forever; this host's part of the run is over.
                out.notes.push(format!(
                    "the other host's link went silent (the link exited with code {code}): \
                     stopping the {name}"
                ));
                out.link_exit = Some(code);
                return Ok(out);
            }
            out.notes.push(format!("the link exited with code {code}"));
            match policy.decide(&Happened::Exited { role: c.role, code }, out.restarts) {
                Decision::Restart(_) => {
                    out.restarts += 1;
                    c.link = (c.spawn_link)().map_err(|e| format!("restarting the link: {e}"))?;
                    out.notes.push(format!(
                        "restart policy: the link started again (restart {} of {max})",
                        out.restarts
                    ));
                    continue;
                }
                _ => {
                    out.link_exit = Some(code);
                    return Ok(out);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// How long the process may take to end by itself once the link has seen the run's end.
const PROCESS_GRACE_NS: u64 = 5_000_000_000;
