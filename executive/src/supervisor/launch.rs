//! How each process of the run is started (again, for a restart).

use super::policy::Role;
use runtime::clock;
use runtime::clock::Strategy;
use runtime::contract::services;
use runtime::driver as rt;
use runtime::driver::Mode;
use runtime::ipc::RunId;
use std::path::PathBuf;
use std::process::{Child, Command as Proc, Stdio};
use std::time::Duration;

/// How to start each process of the run (again, for a restart).
pub struct Launch {
    pub binaries: Vec<PathBuf>,
    pub scenario: PathBuf,
    pub run_id: String,
    pub out: PathBuf,
    pub mode: Mode,
    pub strategy: Strategy,
    pub priority: u8,
    pub cpus: Vec<usize>,
    /// A process that runs on another host: in its slot, this host's link to it (the link's
    /// binary and arguments), supervised as its stand-in here.
    pub remote: Option<(usize, PathBuf, Vec<String>)>,
}

impl Launch {
    /// Whether process slot `i` stands for a process on another host (its link is in it).
    pub fn is_remote(&self, i: usize) -> bool {
        self.remote.as_ref().is_some_and(|(r, ..)| *r == i)
    }

    pub fn spawn(&self, i: usize, rejoin: bool) -> std::io::Result<Child> {
        if let Some((r, bin, args)) = &self.remote
            && *r == i
        {
            let mut cmd = Proc::new(bin);
            cmd.args(args).stdin(Stdio::null());
            return with_parent_death(cmd).spawn();
        }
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
            cmd.arg("--priority")
                .arg(priority_of(i, self.priority).to_string());
        }
        if let Some(c) = self.cpus.get(i) {
            cmd.arg("--cpu").arg(c.to_string());
        }
        if rejoin {
            cmd.arg("--rejoin");
        }
        cmd.stdin(Stdio::null());
        with_parent_death(cmd).spawn()
    }
}

/// Should the executive itself die, the child gets SIGTERM: an orderly stop (the plant to its
/// safe stop), never a loop running on unsupervised and unrecorded.
pub fn with_parent_death(mut cmd: Proc) -> Proc {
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
    cmd
}

/// The SCHED_FIFO priority of process `i` (in the order of [`Role::ALL`]) for a run at
/// `priority`: in data-flow order, the plant, then the observer (whose estimate the
/// controller waits for), then the controller, one step each, never below 1.
pub fn priority_of(i: usize, priority: u8) -> u8 {
    let below = i.min(Role::ALL.len() - 1) as u8;
    priority.saturating_sub(below).max(1)
}

/// Waits until the link has made the run's joint-state topic (it makes every topic it
/// carries before it links); an error if the link exits first or takes 20 s.
pub(super) fn wait_for_topics(run: &RunId, link: &mut Child) -> Result<(), String> {
    wait_until_made(run, link, services::JOINT_STATE, "made the run's topics")
}

/// Waits until `child` has made the run's publish-subscribe service `service` (`done` says
/// what that means, for the errors): an error if it exits first or takes 20 s.
pub(super) fn wait_until_made(
    run: &RunId,
    child: &mut Child,
    service: &str,
    done: &str,
) -> Result<(), String> {
    use iceoryx2::prelude::*;
    let cfg = run.config().map_err(|e| e.to_string())?;
    let name = ServiceName::new(service).map_err(|e| format!("{e:?}"))?;
    let until = clock::now_ns() + 20_000_000_000;
    loop {
        if ipc::Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe)
            .unwrap_or(false)
        {
            return Ok(());
        }
        if let Ok(Some(st)) = child.try_wait() {
            return Err(format!(
                "the link exited with code {} before it {done}",
                super::children::exit_code(st)
            ));
        }
        if rt::stop_requested() {
            return Err(format!("stopped by a signal before the link {done}"));
        }
        if clock::now_ns() > until {
            return Err(format!("the link has not {done} within 20 s"));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// SIGTERM to every child still running, then up to 5 s for them, then SIGKILL.
pub(super) fn stop(children: &mut [&mut Child]) {
    for c in children.iter_mut() {
        if c.try_wait().ok().flatten().is_none() {
            // SAFETY: kill(2) on our own child's pid, not yet reaped.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
    }
    let until = clock::now_ns() + 5_000_000_000;
    for c in children.iter_mut() {
        while c.try_wait().ok().flatten().is_none() && clock::now_ns() < until {
            std::thread::sleep(Duration::from_millis(10));
        }
        if c.try_wait().ok().flatten().is_none() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
