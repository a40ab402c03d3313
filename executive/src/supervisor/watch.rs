//! Read-only copies of a run for monitoring hosts. On the robot host, `executive run
//! --monitor-listen` starts a read-only `vfx-link` that sends every topic and takes nothing
//! in (its Zenoh session denies every sample, put or delete, that arrives); on a monitoring
//! host, `executive watch` runs the other end, which puts the copies in that host's iceoryx2
//! under the run id it is given, for any reader there (e.g. the Python `vfx` package's
//! subscribers). Nothing a monitoring host publishes reaches the robot's processes.

use super::error::SupervisorError;
use super::launch::{link_start, wait_for_topics, wait_until_made};
use super::locks::{LockError, RunLocks, take_clean};
use super::policy::Role;
use super::process_loop::{ProcessLoop, QuietWire, Rules};
use super::table::{Ending, Member, Place, Processes, SlotId, Table};
use runtime::clock;
use runtime::ipc::RunId;
use runtime::placement::{
    LINK_GRACE_S, READ_ONLY_BEAT, monitor_link_command, read_only_link_command,
};
use runtime::scenario::{OnFailure, SupervisionSpec};
use runtime::summary::LinkSummary;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The robot host's read-only link, while the run lasts.
pub struct ReadOnlyLink {
    table: Processes,
    listen: Vec<String>,
    out: PathBuf,
}

impl ReadOnlyLink {
    /// Starts it and waits until its Zenoh session is listening (its beat's service exists);
    /// an error naming the flag if it exits first (a taken port) or takes too long.
    pub fn start(run: &RunId, listen: &[String], out: &Path) -> Result<Self, SupervisorError> {
        std::fs::create_dir_all(out).map_err(SupervisorError::file(out))?;
        let (bin, args) = read_only_link_command(run.as_str(), listen, out)?;
        // A group of its own: a Ctrl-C at the terminal stops the run, which then stops this
        // link in order, not the link at once (the watch would miss the run's end).
        let mut start = link_start(bin, &args);
        start.own_group = true;
        let program = start.program.display().to_string();
        let mut table = Processes::default();
        let slot = table
            .start(monitor_link(), start)
            .map_err(|source| SupervisorError::Start {
                what: format!("--monitor-listen's link {program}"),
                source,
            })?;
        // Its beat's service is made once its session is listening.
        let ready = wait_until_made(run, &mut table, slot, READ_ONLY_BEAT, "listened");
        if let Err(e) = ready {
            table.end(Ending::Terminate, STOP_GRACE);
            return Err(match e {
                SupervisorError::Link { done, why, .. } => SupervisorError::Link {
                    flag: Some(format!("--monitor-listen {}", listen.join(","))),
                    done,
                    why,
                },
                e => e,
            });
        }
        Ok(Self {
            table,
            listen: listen.to_vec(),
            out: out.to_path_buf(),
        })
    }

    /// After the run: the last samples' grace, then SIGTERM; what the report says of it. A
    /// link that ended during the run is noted, and the run went on without its copies.
    pub fn finish(mut self) -> Value {
        let slot = SlotId(0);
        let during = self.table.code(slot);
        if during.is_none() {
            std::thread::sleep(Duration::from_secs_f64(LINK_GRACE_S));
            self.table.end(Ending::Terminate, STOP_GRACE);
        }
        let exit = self.table.code(slot);
        let note = match during {
            Some(c) => format!(
                "the read-only link to monitoring hosts exited with code {c} during the run; \
                 the run went on without copies from then"
            ),
            None => "stopped after the run".into(),
        };
        json!({
            "listen": self.listen,
            "exit": exit,
            "ended_during_run": during.is_some(),
            "note": note,
            "link": LinkSummary::read(&self.out).and_then(|l| serde_json::to_value(l).ok()),
        })
    }
}

/// One `executive watch`: read-only copies of a run on a monitoring host.
#[derive(Clone, Debug)]
pub struct WatchPlan {
    /// The run's identity on this host: its copies appear in this host's iceoryx2 under it.
    pub run_id: RunId,
    /// The robot host's read-only link (its `executive run --monitor-listen`).
    pub link_connect: Vec<String>,
    /// Where the link writes link.json (what came in, per topic).
    pub out: PathBuf,
}

/// How a watch ended.
pub struct WatchOutcome {
    pub link_exit: Option<i32>,
    /// Ended by SIGINT or SIGTERM here, not by the run's end.
    pub stopped: bool,
    pub notes: Vec<String>,
    /// Samples that came in, per topic.
    pub received: Vec<(String, u64)>,
}

impl WatchOutcome {
    /// The run's end came through (the link ended by itself after the final state).
    pub fn ok(&self) -> bool {
        self.link_exit == Some(0) && !self.stopped
    }
}

pub fn watch(plan: &WatchPlan) -> Result<WatchOutcome, SupervisorError> {
    let run = plan.run_id.clone();
    let mut locks = take_clean(&run, "executive watch").map_err(LockError::here)?;
    runtime::owned::output_dir(&plan.out).map_err(SupervisorError::out(&plan.out))?;
    let result = watch_locked(plan, &run, &mut locks);
    run.remove_files();
    locks.release();
    result
}

fn watch_locked(
    plan: &WatchPlan,
    run: &RunId,
    locks: &mut RunLocks,
) -> Result<WatchOutcome, SupervisorError> {
    let (bin, args) = monitor_link_command(run.as_str(), &plan.link_connect, &plan.out)?;
    locks.admit_nodes();
    let mut table = Processes::default();
    let result = watch_link(plan, run, &mut table, link_start(bin, &args));
    table.end(Ending::Terminate, STOP_GRACE);
    if let Ok(node) = runtime::ipc::node(run, "watch") {
        let _ = node.try_cleanup_dead_nodes();
    }
    let (notes, stopped) = result?;
    let received = LinkSummary::read(&plan.out)
        .map(|l| l.received.into_iter().collect())
        .unwrap_or_default();
    Ok(WatchOutcome {
        link_exit: table.code(SlotId(0)),
        stopped,
        notes,
        received,
    })
}

/// The monitoring link's slot: it stands for the robot host's whole run, which is never
/// started again from here.
fn monitor_link() -> Member {
    Member {
        role: Role::Plant,
        place: Place::Link,
        name: "the link",
    }
}

/// How long a link has to end after SIGTERM.
const STOP_GRACE: Duration = Duration::from_secs(5);

/// Starts the monitoring link and runs the supervision loop over it until the run's end came
/// through it, it failed, or a signal stopped the watch: the notes, and whether a signal did.
fn watch_link(
    plan: &WatchPlan,
    run: &RunId,
    table: &mut Processes,
    start: super::table::Start,
) -> Result<(Vec<String>, bool), SupervisorError> {
    let program = start.program.display().to_string();
    let slot = table
        .start(monitor_link(), start)
        .map_err(|source| SupervisorError::Start {
            what: program,
            source,
        })?;
    wait_for_topics(run, table, slot)?;
    eprintln!(
        "executive watch: run {}: waiting for copies from {} (link pid {}); they appear in \
         this host's iceoryx2 under the run's id",
        run.as_str(),
        plan.link_connect.join(","),
        table.pid(slot)
    );
    // Nothing here is restarted: a watch follows one run, and ends with it.
    let spec = SupervisionSpec {
        on_failure: OnFailure::Stop,
        max_restarts: 0,
        ..SupervisionSpec::default()
    };
    let mut process_loop = ProcessLoop::new(&spec, Rules::of_link(), table.len(), clock::now_ns());
    let mut wire = QuietWire {
        notes: vec![],
        exit_is_final: false,
    };
    while !process_loop.cycle(table, &mut wire, clock::now_ns())? {
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok((wire.notes, process_loop.user_stopped()))
}
