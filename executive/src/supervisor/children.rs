//! The process table: each process of the set, its current incarnation and the ones before.

use runtime::clock;
use std::process::Child;
use std::time::Duration;

/// One process of the set: its current incarnation and the ones before it.
pub struct Slot {
    pub name: &'static str,
    pub child: Child,
    pub code: Option<i32>,
    /// Its exit was handed out by [`Children::next_exit`].
    pub reported: bool,
    /// Earlier incarnations (a restart replaced them): pid and exit code.
    pub history: Vec<(u32, i32)>,
}

pub struct Children {
    pub procs: Vec<Slot>,
}

pub fn exit_code(st: std::process::ExitStatus) -> i32 {
    // Killed by a signal: minus the signal number.
    st.code()
        .unwrap_or_else(|| -std::os::unix::process::ExitStatusExt::signal(&st).unwrap_or(1))
}

impl Children {
    /// Reaps every child that exited (its code is kept until handed out).
    pub fn collect(&mut self) {
        for p in self.procs.iter_mut() {
            if p.code.is_none()
                && let Ok(Some(st)) = p.child.try_wait()
            {
                p.code = Some(exit_code(st));
            }
        }
    }

    /// The next exit not handed out yet: each one exactly once, even when several children
    /// exit at the same moment.
    pub fn next_exit(&mut self) -> Option<(usize, i32)> {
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
    pub fn all_exited(&mut self) -> bool {
        self.collect();
        self.procs.iter().all(|p| p.code.is_some())
    }

    /// Every child exited and every exit was handed out.
    pub fn all_handled(&mut self) -> bool {
        self.all_exited() && self.procs.iter().all(|p| p.reported)
    }

    pub fn alive(&self, i: usize) -> bool {
        self.procs.get(i).is_some_and(|p| p.code.is_none())
    }

    pub fn pid(&self, i: usize) -> u32 {
        self.procs[i].child.id()
    }

    /// Restarts of process `i` so far.
    pub fn restarts_of(&self, i: usize) -> u32 {
        self.procs.get(i).map_or(0, |p| p.history.len() as u32)
    }

    /// Restarts so far, all processes together.
    pub fn restarts(&self) -> u32 {
        self.procs.iter().map(|p| p.history.len() as u32).sum()
    }

    /// Puts a new incarnation of process `i` in place of the one that exited.
    pub fn replace(&mut self, i: usize, child: Child) {
        let p = &mut self.procs[i];
        p.history.push((p.child.id(), p.code.unwrap_or(0)));
        p.child = child;
        p.code = None;
        p.reported = false;
    }

    pub fn signal(&self, i: usize, sig: i32) {
        if self.alive(i) {
            // SAFETY: kill(2) on our own child's pid (not yet reaped, so not reused).
            unsafe { libc::kill(self.pid(i) as i32, sig) };
        }
    }

    pub fn signal_all(&mut self, sig: i32) {
        for i in 0..self.procs.len() {
            self.signal(i, sig);
        }
    }

    /// Waits up to `timeout` for every child, then kills and reaps the rest.
    pub fn reap(&mut self, timeout: Duration) {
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
