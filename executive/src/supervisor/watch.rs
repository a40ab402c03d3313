//! Read-only copies of a run for monitoring hosts. On the robot host, `executive run
//! --monitor-listen` starts a read-only `vfx-link` that sends every topic and takes nothing
//! in (its Zenoh session denies every sample, put or delete, that arrives); on a monitoring
//! host, `executive watch` runs the other end, which puts the copies in that host's iceoryx2
//! under the run id it is given, for any reader there (e.g. the Python `vfx` package's
//! subscribers). Nothing a monitoring host publishes reaches the robot's processes.

use super::launch::with_parent_death;
use super::launch::{stop, wait_for_topics, wait_until_made};
use super::locks::{RunLocks, take_clean};
use runtime::driver as rt;
use runtime::ipc::RunId;
use runtime::placement::{
    LINK_GRACE_S, LINK_SILENT, READ_ONLY_BEAT, monitor_link_command, read_only_link_command,
};
use runtime::summary::LinkSummary;
use serde_json::{Value, json};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::Duration;

/// The robot host's read-only link, while the run lasts.
pub struct ReadOnlyLink {
    child: Child,
    listen: Vec<String>,
    out: PathBuf,
}

impl ReadOnlyLink {
    /// Starts it and waits until its Zenoh session is listening (its beat's service exists);
    /// an error naming the flag if it exits first (a taken port) or takes too long.
    pub fn start(run: &RunId, listen: &[String], out: &Path) -> Result<Self, String> {
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        let (bin, args) = read_only_link_command(run.as_str(), listen, out).map_err(|e| e.to_string())?;
        let mut c = Command::new(&bin);
        // A group of its own: a Ctrl-C at the terminal stops the run, which then stops this
        // link in order, not the link at once (the watch would miss the run's end).
        c.args(&args)
            .stdin(std::process::Stdio::null())
            .process_group(0);
        let mut child = with_parent_death(c)
            .spawn()
            .map_err(|e| format!("--monitor-listen: {}: {e}", bin.display()))?;
        // Its beat's service is made once its session is listening.
        let ready = wait_until_made(run, &mut child, READ_ONLY_BEAT, "listened");
        if let Err(e) = ready {
            stop(&mut [&mut child]);
            return Err(format!("--monitor-listen {}: {e}", listen.join(",")));
        }
        Ok(Self {
            child,
            listen: listen.to_vec(),
            out: out.to_path_buf(),
        })
    }

    /// After the run: the last samples' grace, then SIGTERM; what the report says of it. A
    /// link that ended during the run is noted, and the run went on without its copies.
    pub fn finish(mut self) -> Value {
        let during = self
            .child
            .try_wait()
            .ok()
            .flatten()
            .map(super::children::exit_code);
        if during.is_none() {
            std::thread::sleep(Duration::from_secs_f64(LINK_GRACE_S));
            stop(&mut [&mut self.child]);
        }
        let exit = self
            .child
            .try_wait()
            .ok()
            .flatten()
            .map(super::children::exit_code);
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

/// `executive watch`'s options.
#[derive(clap::Args)]
pub struct WatchOpts {
    /// The run's identity on this host: its copies appear in this host's iceoryx2 under it
    #[arg(long)]
    pub run_id: String,
    /// The robot host's read-only link (its `executive run --monitor-listen`), e.g.
    /// tcp/10.0.0.1:7448 (repeatable)
    #[arg(long, required = true)]
    pub link_connect: Vec<String>,
    /// Where the link writes link.json (what came in, per topic)
    #[arg(long, default_value = "runs/watch")]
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

pub fn watch(o: &WatchOpts) -> Result<WatchOutcome, String> {
    let run = RunId::new(&o.run_id).map_err(|e| format!("--run-id: {e}"))?;
    let mut locks = take_clean(&run, "executive watch", |why| {
        format!("--run-id {}: that run is live here: {why}", run.as_str())
    })?;
    runtime::owned::output_dir(&o.out).map_err(|e| format!("--out {}: {e}", o.out.display()))?;
    let result = watch_locked(o, &run, &mut locks);
    run.remove_files();
    locks.release();
    result
}

fn watch_locked(o: &WatchOpts, run: &RunId, locks: &mut RunLocks) -> Result<WatchOutcome, String> {
    let (bin, args) = monitor_link_command(run.as_str(), &o.link_connect, &o.out).map_err(|e| e.to_string())?;
    locks.admit_nodes();
    let mut c = Command::new(&bin);
    c.args(&args).stdin(std::process::Stdio::null());
    let mut link = with_parent_death(c)
        .spawn()
        .map_err(|e| format!("{}: {e}", bin.display()))?;
    if let Err(e) = wait_for_topics(run, &mut link) {
        stop(&mut [&mut link]);
        return Err(e);
    }
    eprintln!(
        "executive watch: run {}: waiting for copies from {} (link pid {}); they appear in \
         this host's iceoryx2 under the run's id",
        run.as_str(),
        o.link_connect.join(","),
        link.id()
    );
    let mut notes = vec![];
    let mut stopped = false;
    let link_exit = loop {
        if rt::stop_requested() {
            stopped = true;
            notes.push("stopped by a signal".into());
            stop(&mut [&mut link]);
            break link
                .try_wait()
                .ok()
                .flatten()
                .map(super::children::exit_code);
        }
        if let Ok(Some(st)) = link.try_wait() {
            let code = super::children::exit_code(st);
            if code == LINK_SILENT {
                notes.push(format!(
                    "the robot host went silent before the run's final state came (the link \
                     exited with code {code})"
                ));
            } else if code != 0 {
                notes.push(format!("the link exited with code {code}"));
            }
            break Some(code);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if let Ok(node) = runtime::ipc::node(run, "watch") {
        let _ = node.try_cleanup_dead_nodes();
    }
    let received = LinkSummary::read(&o.out)
        .map(|l| l.received.into_iter().collect())
        .unwrap_or_default();
    Ok(WatchOutcome {
        link_exit,
        stopped,
        notes,
        received,
    })
}
