//! A run's id and its locks: who may run, or clean up after, a run id.

use runtime::ipc::{BadRunId, RunId};
use runtime::owned::{Lock, OwnedError};
use std::path::PathBuf;

/// `executive clean`: removes what a dead run of id `id` left; the number of files.
pub fn clean(id: &str) -> Result<usize, LockError> {
    let run = RunId::new(id)?;
    let locks = RunLocks::take(&run).map_err(|e| e.here())?;
    let n = remove_leftovers(&run);
    locks.release();
    Ok(n)
}

/// Takes run `run`'s locks for `who` (the command, for its messages), and removes what a
/// dead run of that id left.
pub fn take_clean(run: &RunId, who: &str) -> Result<RunLocks, LockError> {
    let locks = RunLocks::take(run)?;
    if !run.leftover_files().is_empty() {
        let n = remove_leftovers(run);
        eprintln!(
            "{who}: removed {n} files a dead run {} had left",
            run.as_str()
        );
    }
    Ok(locks)
}

/// Removes what a dead run left; the caller holds the run's locks.
pub fn remove_leftovers(run: &RunId) -> usize {
    let found = run.leftover_files().len();
    if found > 0 {
        // Let iceoryx2 release what dead nodes held, then remove the rest.
        if let Ok(node) = runtime::ipc::node(run, "cleaner") {
            let _ = node.try_cleanup_dead_nodes();
        }
    }
    run.remove_files();
    found
}

/// A run's liveness: its executive holds the run lock, its node processes (however they
/// were started) the nodes lock. Whoever holds both exclusively owns the run id.
pub struct RunLocks {
    run: RunId,
    lock: Lock,
    nodes: Option<Lock>,
}

/// Why the run's locks could not be taken.
#[derive(Debug)]
pub enum LockError {
    /// `--run-id` is not a run id.
    RunId(BadRunId),
    /// Another process holds one of the locks: the run is live. `here`: the command runs a
    /// part of a run with that id on this host (the agent, a watch, clean), so another id
    /// will not do.
    Live {
        run: String,
        holder: Holder,
        lock: PathBuf,
        here: bool,
    },
    /// The base directory or a lock file is not ours to use.
    Refused(OwnedError),
}

/// Who holds a live run's lock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Holder {
    Executive,
    /// A plant, observer or controller of it (however it was started).
    Process,
}

impl LockError {
    /// The refusal worded for a command that runs a part of the run here.
    pub fn here(self) -> Self {
        match self {
            Self::Live {
                run, holder, lock, ..
            } => Self::Live {
                run,
                holder,
                lock,
                here: true,
            },
            e => e,
        }
    }
}

impl std::fmt::Display for LockError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::RunId(e) => write!(f, "--run-id: {e}"),
            Self::Live {
                run,
                holder,
                lock,
                here,
            } => {
                let why = match holder {
                    Holder::Executive => format!("another executive holds {}", lock.display()),
                    Holder::Process => format!(
                        "a plant, observer or controller of it is running (it holds {})",
                        lock.display()
                    ),
                };
                if *here {
                    write!(f, "--run-id {run}: that run is live here: {why}")
                } else {
                    write!(
                        f,
                        "--run-id {run}: that run is live: {why}; give another id, or none"
                    )
                }
            }
            Self::Refused(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for LockError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::RunId(e) => Some(e),
            Self::Refused(e) => Some(e),
            Self::Live { .. } => None,
        }
    }
}

impl From<BadRunId> for LockError {
    fn from(e: BadRunId) -> Self {
        Self::RunId(e)
    }
}

impl RunLocks {
    pub fn take(run: &RunId) -> Result<Self, LockError> {
        let live = |holder, lock| LockError::Live {
            run: run.as_str().to_string(),
            holder,
            lock,
            here: false,
        };
        let lock = run
            .lock()
            .map_err(LockError::Refused)?
            .ok_or_else(|| live(Holder::Executive, run.lock_path()))?;
        let nodes = run
            .nodes_lock_exclusive()
            .map_err(LockError::Refused)?
            .ok_or_else(|| live(Holder::Process, run.nodes_lock_path()))?;
        Ok(Self {
            run: run.clone(),
            lock,
            nodes: Some(nodes),
        })
    }

    /// Lets the run's own node processes take the nodes lock.
    pub fn admit_nodes(&mut self) {
        self.nodes = None;
    }

    /// Removes the lock files (the nodes one only if no node process holds it any more).
    pub fn release(self) {
        let nodes = self
            .nodes
            .or_else(|| self.run.nodes_lock_exclusive().ok().flatten());
        if let Some(n) = nodes {
            n.remove();
        }
        self.lock.remove();
    }
}
