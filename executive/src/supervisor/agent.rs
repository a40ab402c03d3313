//! `executive agent`: the executive of a host that runs one process of a run whose plant and
//! controller run on another host (`executive run --remote observer`). It starts this host's
//! link (`vfx-link`) and the process, applies the scenario's restart policy to both, and when
//! the process is done, or on SIGINT or SIGTERM, stops and reaps them and removes what the run
//! left on this host. Starting, stopping and the run's end come over the link from the other
//! host's executive (START, STOP on `vfx/run_control`, the final joint state).

use super::error::SupervisorError;
use super::launch::{Launch, link_start, wait_for_topics};
use super::locks::{LockError, RunLocks, take_clean};
use super::policy::Role;
use super::process_loop::{ProcessLoop, QuietWire, Rules};
use super::table::{Ending, Member, Place, Processes, SlotId, Table};
use runtime::clock::{self, Strategy};
use runtime::driver::Mode;
use runtime::ipc::RunId;
use runtime::placement::sibling;
use runtime::placement::{Endpoints, link_command};
use runtime::scenario::Scenario;
use std::path::PathBuf;
use std::time::Duration;

/// One `executive agent`: the process this host runs of a run on another host.
#[derive(Clone, Debug)]
pub struct AgentPlan {
    /// The run's scenario (the same file as the other host's).
    pub scenario: PathBuf,
    /// The process this host runs.
    pub role: Role,
    /// The run's identity on this host.
    pub run_id: RunId,
    pub mode: Mode,
    pub strategy: Strategy,
    /// SCHED_FIFO priority of the plant on the other host (the process here gets its own
    /// offset from it, as there); 0 keeps SCHED_OTHER. Realtime only.
    pub priority: u8,
    /// Where the process writes its summary and histograms; None:
    /// `runs/<scenario>-<mode>-<role>`.
    pub out: Option<PathBuf>,
    /// This host's end of the link.
    pub link: Endpoints,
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

pub fn agent(plan: &AgentPlan) -> Result<AgentOutcome, SupervisorError> {
    let s = Scenario::load(&plan.scenario).map_err(SupervisorError::scenario(&plan.scenario))?;
    plan.link.check(Some(plan.role))?;
    let run = &plan.run_id;
    let mut locks = take_clean(run, "executive agent").map_err(LockError::here)?;
    let result = run_locked(plan, &s, run, &plan.link, &mut locks);
    locks.release();
    result
}

fn run_locked(
    plan: &AgentPlan,
    scenario: &Scenario,
    run: &RunId,
    ends: &Endpoints,
    locks: &mut RunLocks,
) -> Result<AgentOutcome, SupervisorError> {
    let out = plan.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/{}-{}-{}",
            scenario.spec.name,
            plan.mode,
            plan.role.name()
        ))
    });
    runtime::owned::output_dir(&out).map_err(SupervisorError::out(&out))?;
    let scenario_file = plan
        .scenario
        .canonicalize()
        .map_err(SupervisorError::file(&plan.scenario))?;
    let (link_bin, link_args) = link_command(scenario, run.as_str(), false, ends, &out)?;
    let mut binaries = vec![PathBuf::new(); Role::ALL.len()];
    binaries[plan.role.index()] = sibling(plan.role.name())?;
    let launch = Launch {
        binaries,
        scenario: scenario_file,
        run_id: run.as_str().to_string(),
        out,
        mode: plan.mode,
        strategy: plan.strategy,
        priority: plan.priority,
        cpus: vec![],
    };
    locks.admit_nodes();
    let mut table = Processes::default();
    let result = start_and_supervise(
        plan.role,
        scenario,
        run,
        &launch,
        link_start(link_bin, &link_args),
        &mut table,
    );
    // The process is done (or given up), and the link too, or they get SIGTERM now.
    table.end(Ending::Terminate, Duration::from_secs(5));
    if let Ok(node) = runtime::ipc::node(run, "agent") {
        let _ = node.try_cleanup_dead_nodes();
    }
    run.remove_files();
    let mut out = result?;
    let (process, link) = (SlotId(PROCESS), SlotId(LINK));
    out.process_exit = table.code(process);
    out.link_exit = table.code(link);
    out.restarts = table.restarts();
    if let Some(l) =
        runtime::summary::LinkSummary::read(&launch.out).and_then(|l| serde_json::to_value(l).ok())
    {
        out.link = super::summary::link_text(&l);
    }
    Ok(out)
}

/// The agent's table: this host's link, then the process of its role.
const LINK: usize = 0;
const PROCESS: usize = 1;

/// Starts the link, waits until it has made the run's topics, starts the process, and runs
/// the supervision loop over the two until the run is over here. The link stands in for the
/// role's connection to the other host: its failure is the role's, its clean exit the run's
/// end come through it; a clean exit of the process is its end of the run (it saw the final
/// state or a STOP).
fn start_and_supervise(
    role: Role,
    scenario: &Scenario,
    run: &RunId,
    launch: &Launch,
    link: super::table::Start,
    table: &mut Processes,
) -> Result<AgentOutcome, SupervisorError> {
    let name = role.name();
    let link_bin = link.program.display().to_string();
    let member = |place, name| Member { role, place, name };
    table
        .start(member(Place::Link, "the link"), link)
        .map_err(|source| SupervisorError::Start {
            what: link_bin,
            source,
        })?;
    // The link makes the topics as the run makes them; the process opens them after.
    wait_for_topics(run, table, SlotId(LINK))?;
    table
        .start(member(Place::Local, name), launch.start(role))
        .map_err(|source| SupervisorError::Start {
            what: launch.binaries[role.index()].display().to_string(),
            source,
        })?;
    eprintln!(
        "executive agent: run {}: {name} (pid {}) and its link (pid {}) started",
        run.as_str(),
        table.pid(SlotId(PROCESS)),
        table.pid(SlotId(LINK)),
    );
    let sv = &scenario.spec.supervision;
    let mut process_loop = ProcessLoop::new(sv, Rules::of_link(), table.len(), clock::now_ns());
    let mut wire = QuietWire {
        notes: vec![],
        exit_is_final: true,
    };
    while !process_loop.cycle(table, &mut wire, clock::now_ns())? {
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(AgentOutcome {
        process_exit: None,
        link_exit: None,
        link_failed: process_loop.failures(SlotId(LINK)) > 0,
        restarts: 0,
        notes: wire.notes,
        link: String::new(),
    })
}
