//! A run's id and its locks: who may run, or clean up after, a run id.

use runtime::ipc::RunId;
use runtime::owned::{Lock, OwnedError};

pub fn clean(id: &str) -> Result<usize, String> {
    let run = RunId::new(id).map_err(|e| format!("--run-id: {e}"))?;
    let locks = RunLocks::take(&run).map_err(|e| match e {
        LockError::Live(why) => format!("run {id} is live: {why}"),
        LockError::Refused(why) => why,
    })?;
    let n = remove_leftovers(&run);
    locks.release();
    Ok(n)
}

/// Takes run `run`'s locks for `who` (the command, for its messages), and removes what a
/// dead run of that id left; `live` words the refusal of a live run from its reason.
pub fn take_clean(
    run: &RunId,
    who: &str,
    live: impl FnOnce(String) -> String,
) -> Result<RunLocks, String> {
    let locks = RunLocks::take(run).map_err(|e| match e {
        LockError::Live(why) => live(why),
        LockError::Refused(why) => why,
    })?;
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
pub enum LockError {
    /// Another process holds one: the run is live.
    Live(String),
    /// The base directory or a lock file is not ours to use.
    Refused(String),
}

impl RunLocks {
    pub fn take(run: &RunId) -> Result<Self, LockError> {
        let refused = |e: OwnedError| LockError::Refused(e.to_string());
        let lock = run.lock().map_err(refused)?.ok_or_else(|| {
            LockError::Live(format!(
                "another executive holds {}",
                run.lock_path().display()
            ))
        })?;
        let nodes = run
            .nodes_lock_exclusive()
            .map_err(refused)?
            .ok_or_else(|| {
                LockError::Live(format!(
                    "a plant, observer or controller of it is running (it holds {})",
                    run.nodes_lock_path().display()
                ))
            })?;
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
