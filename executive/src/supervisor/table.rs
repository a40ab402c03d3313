//! The process table: each process of the set, where it runs, how it is started (again, for a
//! restart), its current incarnation and the ones before. [`Table`] is what the supervision
//! loop asks of it; [`Processes`] is the table of real child processes.

use super::policy::Role;
use runtime::clock;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Where the process of a slot runs, which is what a signal to the slot reaches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// The process itself, on this host.
    Local,
    /// The process runs on another host: in its slot, this host's link to it stands in for
    /// it (its status comes over the link; a signal reaches the link).
    Remote,
    /// This host's link, which carries the run between the hosts for the processes here (an
    /// agent's, a watch's): it ends cleanly once the run's end came through it.
    Link,
}

/// A slot of the table, as the loop knows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Member {
    pub role: Role,
    pub place: Place,
    pub name: &'static str,
}

impl Member {
    /// Who the slot is, for the report: a slot of another host's process names the link
    /// that stands in for it.
    pub fn who(&self) -> String {
        match self.place {
            Place::Remote => format!(
                "{} (on the other host, through this host's link)",
                self.name
            ),
            Place::Local | Place::Link => self.name.to_string(),
        }
    }
}

/// A slot's position in its table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlotId(pub usize);

/// What the supervision loop needs of a process table.
pub trait Table {
    fn len(&self) -> usize;
    fn member(&self, slot: SlotId) -> Member;
    fn alive(&self, slot: SlotId) -> bool;
    /// The pid of the slot's current incarnation.
    fn pid(&self, slot: SlotId) -> u32;
    /// The next exit not handed out yet: each exactly once, even when several come at once.
    fn next_exit(&mut self) -> Option<(SlotId, i32)>;
    /// Every slot exited and every exit was handed out.
    fn all_handled(&mut self) -> bool;
    /// A signal to the slot's current incarnation, if it lives.
    fn signal(&mut self, slot: SlotId, signal: i32);
    /// Starts the slot's process again, to rejoin the run under way.
    fn restart(&mut self, slot: SlotId) -> std::io::Result<()>;
    /// Restarts so far, all slots together.
    fn restarts(&self) -> u32;

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn slots(&self) -> impl Iterator<Item = SlotId> {
        (0..self.len()).map(SlotId)
    }

    /// The slot of a role's process (its own, or the link standing in for it), if any.
    fn of_role(&self, role: Role) -> Option<SlotId> {
        self.slots().find(|&s| {
            let m = self.member(s);
            m.role == role && m.place != Place::Link
        })
    }

    fn signal_all(&mut self, signal: i32) {
        for s in 0..self.len() {
            self.signal(SlotId(s), signal);
        }
    }
}

/// How a slot's process is started: the program and its arguments.
pub struct Start {
    pub program: PathBuf,
    pub args: Vec<OsString>,
    /// A new incarnation is told it joins a run under way (`--rejoin`).
    pub rejoins: bool,
    /// In a process group of its own: a Ctrl-C at the terminal does not reach it.
    pub own_group: bool,
}

impl Start {
    fn spawn(&self, again: bool) -> std::io::Result<Child> {
        let mut c = Command::new(&self.program);
        c.args(&self.args).stdin(Stdio::null());
        if again && self.rejoins {
            c.arg("--rejoin");
        }
        if self.own_group {
            std::os::unix::process::CommandExt::process_group(&mut c, 0);
        }
        with_parent_death(c).spawn()
    }
}

/// One process of the set: its current incarnation and the ones before it.
pub struct Slot {
    pub member: Member,
    start: Start,
    child: Child,
    pub code: Option<i32>,
    /// Its exit was handed out by [`Table::next_exit`].
    reported: bool,
    /// Earlier incarnations (a restart replaced them): pid and exit code.
    pub history: Vec<(u32, i32)>,
}

impl Slot {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

/// How the processes left at the end learn that it is the end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// They have been told already (a STOP, the run's final state): they only get the time.
    Told,
    /// SIGTERM, an orderly stop of a process that has no run-control topic of its own here.
    Terminate,
}

/// The table of real child processes.
#[derive(Default)]
pub struct Processes {
    pub slots: Vec<Slot>,
}

pub fn exit_code(status: std::process::ExitStatus) -> i32 {
    // Killed by a signal: minus the signal number.
    status
        .code()
        .unwrap_or_else(|| -std::os::unix::process::ExitStatusExt::signal(&status).unwrap_or(1))
}

impl Processes {
    /// Starts a process and adds its slot.
    pub fn start(&mut self, member: Member, start: Start) -> std::io::Result<SlotId> {
        let child = start.spawn(false)?;
        self.slots.push(Slot {
            member,
            start,
            child,
            code: None,
            reported: false,
            history: vec![],
        });
        Ok(SlotId(self.slots.len() - 1))
    }

    /// Reaps every child that exited (its code is kept until handed out).
    fn collect(&mut self) {
        for p in self.slots.iter_mut() {
            if p.code.is_none()
                && let Ok(Some(st)) = p.child.try_wait()
            {
                p.code = Some(exit_code(st));
            }
        }
    }

    /// Every child exited (whether or not its exit was handed out).
    pub fn all_exited(&mut self) -> bool {
        self.collect();
        self.slots.iter().all(|p| p.code.is_some())
    }

    /// A slot's last exit (its current incarnation's), if it has exited.
    pub fn code(&mut self, slot: SlotId) -> Option<i32> {
        self.collect();
        self.slots[slot.0].code
    }

    /// Restarts of a role's process so far.
    pub fn restarts_of(&self, role: Role) -> u32 {
        self.slots
            .iter()
            .filter(|p| p.member.role == role && p.member.place != Place::Link)
            .map(|p| p.history.len() as u32)
            .sum()
    }

    /// The end, whatever came before: every child still running gets up to `grace` to exit
    /// (after SIGTERM, when `ending` says so), then SIGKILL; every child reaped.
    pub fn end(&mut self, ending: Ending, grace: Duration) {
        if ending == Ending::Terminate {
            self.signal_all(libc::SIGCONT);
            self.signal_all(libc::SIGTERM);
        }
        let until = clock::now_ns() + grace.as_nanos() as u64;
        while !self.all_exited() && clock::now_ns() < until {
            std::thread::sleep(Duration::from_millis(5));
        }
        for p in self.slots.iter_mut() {
            if p.code.is_none() {
                // A stopped child must be continued to die of SIGKILL promptly.
                let _ = p.child.kill();
                p.code = p.child.wait().ok().map(exit_code);
            }
        }
    }
}

impl Table for Processes {
    fn len(&self) -> usize {
        self.slots.len()
    }

    fn member(&self, slot: SlotId) -> Member {
        self.slots[slot.0].member
    }

    fn alive(&self, slot: SlotId) -> bool {
        self.slots.get(slot.0).is_some_and(|p| p.code.is_none())
    }

    fn pid(&self, slot: SlotId) -> u32 {
        self.slots[slot.0].child.id()
    }

    fn next_exit(&mut self) -> Option<(SlotId, i32)> {
        self.collect();
        let (i, p) = self
            .slots
            .iter_mut()
            .enumerate()
            .find(|(_, p)| p.code.is_some() && !p.reported)?;
        p.reported = true;
        p.code.map(|c| (SlotId(i), c))
    }

    fn all_handled(&mut self) -> bool {
        self.all_exited() && self.slots.iter().all(|p| p.reported)
    }

    fn signal(&mut self, slot: SlotId, signal: i32) {
        if self.alive(slot) {
            // SAFETY: kill(2) on our own child's pid (not yet reaped, so not reused).
            unsafe { libc::kill(self.pid(slot) as i32, signal) };
        }
    }

    fn restart(&mut self, slot: SlotId) -> std::io::Result<()> {
        let p = &mut self.slots[slot.0];
        let child = p.start.spawn(true)?;
        p.history.push((p.child.id(), p.code.unwrap_or(0)));
        p.child = child;
        p.code = None;
        p.reported = false;
        Ok(())
    }

    fn restarts(&self) -> u32 {
        self.slots.iter().map(|p| p.history.len() as u32).sum()
    }
}

/// Should the executive itself die, the child gets SIGTERM: an orderly stop (the plant to its
/// safe stop), never a loop running on unsupervised and unrecorded.
fn with_parent_death(mut cmd: std::process::Command) -> std::process::Command {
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
