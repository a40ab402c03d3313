//! How each process of the run is started (again, for a restart).

use super::policy::Role;
use runtime::clock::Strategy;
use runtime::driver::Mode;
use std::path::PathBuf;
use std::process::{Child, Command as Proc, Stdio};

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
