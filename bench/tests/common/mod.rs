//! What the process-level tests share.

use std::path::{Path, PathBuf};

/// A binary of the workspace, next to `bench` in the target folder.
pub fn bin(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_bench")).with_file_name(name);
    assert!(
        p.exists(),
        "{} is missing: build the whole workspace (cargo test --workspace)",
        p.display()
    );
    p
}

/// How long a test waits for a process it started before it stops it and fails: far
/// beyond any run of the suite (the longest take under a minute), so reached only by a hang.
#[allow(dead_code)]
pub const HANG: std::time::Duration = std::time::Duration::from_secs(240);

/// Waits for `child` (its stdout and stderr piped) like `wait_with_output`, but for at most
/// `limit`: a process still running then gets SIGTERM (its own orderly stop, 10 s for it),
/// then SIGKILL, and the test fails naming `what` with what it said.
#[allow(dead_code)]
pub fn output_within(
    child: std::process::Child,
    limit: std::time::Duration,
    what: &str,
) -> std::process::Output {
    Drained::new(child).output_within(limit, what)
}

/// A child whose piped stdout and stderr are read from the start, so that it never blocks
/// writing to a full pipe (a process that logs while the test waits for something else
/// would stop in the middle of its write, and what it does stop with it).
#[allow(dead_code)]
pub struct Drained {
    pub child: std::process::Child,
    out: std::thread::JoinHandle<Vec<u8>>,
    err: std::thread::JoinHandle<Vec<u8>>,
    /// What stderr said so far.
    said: std::sync::Arc<std::sync::Mutex<Vec<u8>>>,
}

#[allow(dead_code)]
impl Drained {
    pub fn new(mut child: std::process::Child) -> Self {
        use std::io::Read;
        type Said = std::sync::Arc<std::sync::Mutex<Vec<u8>>>;
        fn drain<R: Read + Send + 'static>(
            r: Option<R>,
            said: Said,
        ) -> std::thread::JoinHandle<Vec<u8>> {
            std::thread::spawn(move || {
                let mut buf = [0u8; 4096];
                if let Some(mut r) = r {
                    while let Ok(n @ 1..) = r.read(&mut buf) {
                        said.lock().unwrap().extend_from_slice(&buf[..n]);
                    }
                }
                said.lock().unwrap().clone()
            })
        }
        let said: Said = Default::default();
        let out = drain(child.stdout.take(), Default::default());
        let err = drain(child.stderr.take(), said.clone());
        Self {
            child,
            out,
            err,
            said,
        }
    }

    /// Waits until stderr has said `text`; panics naming `what` when the process ends first
    /// or after `limit`.
    pub fn wait_for_line(&mut self, text: &str, limit: std::time::Duration, what: &str) {
        let until = std::time::Instant::now() + limit;
        loop {
            let said = String::from_utf8_lossy(&self.said.lock().unwrap()).to_string();
            if said.contains(text) {
                return;
            }
            let ended = self.child.try_wait().expect("waiting for a child");
            assert!(
                ended.is_none() && std::time::Instant::now() < until,
                "{what}: never said `{text}` ({ended:?}); it said:\n{said}"
            );
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// As [`output_within`].
    pub fn output_within(self, limit: std::time::Duration, what: &str) -> std::process::Output {
        let Self {
            mut child,
            out,
            err,
            ..
        } = self;
        let start = std::time::Instant::now();
        let mut status = None;
        while status.is_none() && start.elapsed() < limit {
            status = child.try_wait().expect("waiting for a child");
            if status.is_none() {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        }
        let hung = status.is_none();
        if hung {
            // SAFETY: kill(2) on our own child, not yet reaped.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            let grace = std::time::Instant::now();
            while status.is_none() && grace.elapsed() < std::time::Duration::from_secs(10) {
                std::thread::sleep(std::time::Duration::from_millis(20));
                status = child.try_wait().expect("waiting for a child");
            }
            if status.is_none() {
                let _ = child.kill();
            }
        }
        let status = child.wait().expect("waiting for a child");
        let (stdout, stderr) = (out.join().unwrap(), err.join().unwrap());
        assert!(
            !hung,
            "{what}: still running after {limit:?}, stopped. It said:\n{}",
            String::from_utf8_lossy(&stderr)
        );
        std::process::Output {
            status,
            stdout,
            stderr,
        }
    }
}

/// Reads a run log with the MCAP project's Python reader and ROS 2 decoder
/// (scripts/check_mcap.py; `pip install mcap mcap-ros2-support`) and returns what it found.
#[allow(dead_code)]
pub fn check_mcap(path: &Path) -> serde_json::Value {
    check_mcap_with(path, &[])
}

/// [`check_mcap`] with the script's options (`--states`: every joint state decoded).
#[allow(dead_code)]
pub fn check_mcap_with(path: &Path, options: &[&str]) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/check_mcap.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .args(options)
        .arg(path)
        .output()
        .expect("python3 is installed");
    assert!(
        out.status.success(),
        "{} is not a valid MCAP file, or the reader is missing (pip install mcap mcap-ros2-support): {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("check_mcap.py prints JSON")
}

/// The log has its summary and footer, decodes through its schemas with every sequence
/// number and publish time where the layout puts them, and holds per topic exactly the
/// samples the report counts as recorded.
#[allow(dead_code)]
pub fn log_matches_report(log: &serde_json::Value, report: &serde_json::Value, tag: &str) {
    assert_eq!(log["complete"], true, "{tag}: the file is cut short");
    assert_eq!(log["summary"], true, "{tag}: no summary section");
    assert_eq!(log["records"]["Footer"], 1, "{tag}");
    let rec = report["recording"].as_object().expect("a recording table");
    let mut topics = 0;
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        let c = &log["channels"][format!("/vfx/{topic}")];
        let recorded = row["recorded"].as_u64().unwrap();
        if recorded == 0 {
            continue;
        }
        assert_eq!(c["count"].as_u64(), Some(recorded), "{tag}: {topic}");
        assert_eq!(c["seq_mismatch"], 0, "{tag}: {topic}");
        assert_eq!(c["publish_offset_spread_ns"], 0, "{tag}: {topic}");
        assert_eq!(c["message_encoding"], "cdr", "{tag}: {topic}");
        assert_eq!(c["schema_encoding"], "ros2msg", "{tag}: {topic}");
        topics += 1;
    }
    assert!(topics >= 6, "{tag}: {topics} topics recorded");
}

/// Realtime runs of one test binary take turns: on two shared cores, several at once starve
/// each other and measure the crowd, not the loop.
#[allow(dead_code)]
pub fn one_realtime_run_at_a_time() -> Turn {
    Turn::take()
}

/// A realtime run's turn ([`one_realtime_run_at_a_time`]) that can be moved to another
/// thread with the run's outcome: the turn is held until it is dropped.
pub struct Turn(());

static TURN_TAKEN: std::sync::Mutex<bool> = std::sync::Mutex::new(false);
static TURN_FREE: std::sync::Condvar = std::sync::Condvar::new();

impl Turn {
    pub fn take() -> Self {
        let mut taken = TURN_TAKEN.lock().unwrap_or_else(|e| e.into_inner());
        while *taken {
            taken = TURN_FREE.wait(taken).unwrap_or_else(|e| e.into_inner());
        }
        *taken = true;
        Turn(())
    }
}

impl Drop for Turn {
    fn drop(&mut self) {
        *TURN_TAKEN.lock().unwrap_or_else(|e| e.into_inner()) = false;
        TURN_FREE.notify_one();
    }
}

/// What a tolerant copy of a shipped scenario changes (see [`tolerant_copy`]).
#[allow(dead_code)]
pub const TOLERANT: [(&str, &str); 2] = [
    ("safe_stop_after = 20 ", "safe_stop_after = 500 "),
    ("miss_budget = 100 ", "miss_budget = 5000 "),
];

/// A copy of a shipped scenario (in `dir`) that tolerates 500 consecutive torque misses and
/// 5000 in all: on this shared VM one vCPU can stall for 20 ms and more, and with the shipped
/// `safe_stop_after = 20` that ends a run in the safe stop — correct behaviour, with tests of
/// its own, but not what a test of something else is about. Every miss is still counted. A
/// URDF path in it is made absolute.
#[allow(dead_code)]
pub fn tolerant_copy(name: &str, dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    let text = std::fs::read_to_string(src).unwrap();
    let text = TOLERANT
        .iter()
        .fold(text, |t, (from, to)| t.replace(from, to));
    assert!(text.contains("safe_stop_after = 500"), "{name}");
    // A URDF path is relative to the scenario's folder: the copy's names the same file.
    let robots = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/");
    let text = text.replace("\"../robots/", &format!("\"{}", robots.display()));
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(format!("{name}-tolerant.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `executive run` as every process-level test starts it: a scenario, a mode, an output
/// folder and a run id of the test's own (from its tag), `--quiet`, and whatever else the
/// test adds. Realtime runs take turns ([`one_realtime_run_at_a_time`]).
#[allow(dead_code)]
pub struct ExecutiveRun {
    executive: PathBuf,
    /// A command the executive runs under (`ip netns exec NS`), if any.
    within: Vec<String>,
    envs: Vec<(String, String)>,
    scenario: PathBuf,
    mode: String,
    args: Vec<String>,
    pub dir: PathBuf,
    pub run_id: String,
    turn_held: bool,
}

/// A finished `executive run`.
#[allow(dead_code)]
pub struct Finished {
    pub code: i32,
    pub dir: PathBuf,
    pub run_id: String,
    /// report.json, or null if the run wrote none.
    pub report: serde_json::Value,
    pub stderr: String,
    /// A realtime run's turn, held until the test is done with what it wrote (its checks
    /// load the machine too).
    pub turn: Option<Turn>,
}

#[allow(dead_code)]
impl ExecutiveRun {
    pub fn new(scenario: &Path, mode: &str, tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("vfx-test-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // Short: the id ends up in Unix socket paths (108 bytes at most).
        let hash = tag
            .bytes()
            .fold(0u32, |h, b| h.wrapping_mul(31).wrapping_add(u32::from(b)));
        Self {
            executive: bin("executive"),
            within: vec![],
            envs: vec![],
            scenario: scenario.to_path_buf(),
            mode: mode.to_string(),
            args: vec![],
            dir,
            run_id: format!("t{}_{hash:x}", std::process::id() % 100_000),
            turn_held: false,
        }
    }

    /// The caller holds the realtime turn ([`one_realtime_run_at_a_time`]) for more than this
    /// run (the other hosts' processes of a two-host test): the run does not take it again.
    pub fn in_turn(mut self, _held: &Turn) -> Self {
        self.turn_held = true;
        self
    }

    /// Writes to `dir` instead of the tag's folder.
    pub fn out(mut self, dir: &Path) -> Self {
        self.dir = dir.to_path_buf();
        self
    }

    /// Runs this `executive` binary (its processes are the files next to it).
    pub fn executive(mut self, path: &Path) -> Self {
        self.executive = path.to_path_buf();
        self
    }

    /// Runs the executive under `command` (e.g. `ip netns exec NS`), which execs it.
    pub fn within(mut self, command: &[&str]) -> Self {
        self.within = command.iter().map(|a| a.to_string()).collect();
        self
    }

    /// Sets an environment variable for the executive (and so its processes).
    pub fn env(mut self, key: &str, value: &str) -> Self {
        self.envs.push((key.into(), value.into()));
        self
    }

    pub fn duration(self, seconds: f64) -> Self {
        self.args(&["--duration", &seconds.to_string()])
    }

    pub fn args(mut self, args: &[&str]) -> Self {
        self.args.extend(args.iter().map(|a| a.to_string()));
        self
    }

    /// Runs it to the end.
    pub fn output(self) -> Finished {
        let turn = (self.mode == "realtime" && !self.turn_held).then(Turn::take);
        let within: Vec<&str> = self.within.iter().map(String::as_str).collect();
        let child = command_within(&within, &self.executive)
            .arg("run")
            .arg(&self.scenario)
            .args(["--mode", &self.mode, "--quiet", "--run-id", &self.run_id])
            .arg("--out")
            .arg(&self.dir)
            .args(&self.args)
            .envs(self.envs.iter().map(|(k, v)| (k, v)))
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("executive starts");
        let out = output_within(child, HANG, &format!("executive run {}", self.run_id));
        Finished {
            code: out.status.code().unwrap_or(-1),
            report: read_report(&self.dir),
            dir: self.dir,
            run_id: self.run_id,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
            turn,
        }
    }
}

/// `program`, or `within` (e.g. `ip netns exec NS`, which execs it) running it.
#[allow(dead_code)]
pub fn command_within(within: &[&str], program: &Path) -> std::process::Command {
    match within.split_first() {
        Some((first, rest)) => {
            let mut c = std::process::Command::new(first);
            c.args(rest).arg(program);
            c
        }
        None => std::process::Command::new(program),
    }
}

/// `dir/report.json`, or null.
#[allow(dead_code)]
pub fn read_report(dir: &Path) -> serde_json::Value {
    std::fs::read_to_string(dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// What the file system holds of run `run_id`, looked at directly (not through the
/// executive's own cleanup code): the `/dev/shm` entries with the run's prefix
/// `vfx<euid>_<id>_`, and under either base the README names (`/tmp/vfx_<euid>`,
/// `$XDG_RUNTIME_DIR/vfx`) the run's locks `<id>.lock`, `<id>.nodes.lock` and whatever is
/// inside its root `<base>/<id>/`.
#[allow(dead_code)]
pub fn files_of_run(run_id: &str) -> Vec<PathBuf> {
    let euid = runtime::owned::euid();
    let prefix = format!("vfx{euid}_{run_id}_");
    let mut found: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default();
    let mut bases = vec![PathBuf::from(format!("/tmp/vfx_{euid}"))];
    if let Some(x) = std::env::var_os("XDG_RUNTIME_DIR") {
        bases.push(PathBuf::from(x).join("vfx"));
    }
    for base in bases {
        // The run's locks, beside its root.
        for lock in [format!("{run_id}.lock"), format!("{run_id}.nodes.lock")] {
            if std::fs::symlink_metadata(base.join(&lock)).is_ok() {
                found.push(base.join(lock));
            }
        }
        let mut stack = vec![base.join(run_id)];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
                let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
                if is_dir {
                    stack.push(e.path());
                }
                found.push(e.path());
            }
        }
    }
    found
}

/// No process of run `run_id` still exists, and no file of it remains: neither by the file
/// system looked at directly ([`files_of_run`]) nor by the executive's own account.
#[allow(dead_code)]
pub fn nothing_of_the_run_left(run_id: &str, tag: &str) {
    let files = files_of_run(run_id);
    assert!(files.is_empty(), "{tag}: files of the run left: {files:?}");
    let run = runtime::ipc::RunId::new(run_id).unwrap();
    assert!(
        run.leftover_files().is_empty(),
        "{tag}: files left {:?}",
        run.leftover_files()
    );
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        if let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) {
            let ours = cmdline.split(|b| *b == 0).any(|a| a == run_id.as_bytes());
            assert!(
                !ours,
                "{tag}: process {:?} of the run is still there: {}",
                entry.file_name(),
                String::from_utf8_lossy(&cmdline)
            );
        }
    }
}

#[allow(dead_code)]
impl Finished {
    /// Nothing of the run is left ([`nothing_of_the_run_left`]), and the report lists none.
    pub fn nothing_left(&self, tag: &str) {
        nothing_of_the_run_left(&self.run_id, tag);
        assert_eq!(
            self.report["leftover_iceoryx2_files"],
            serde_json::json!([]),
            "{tag}"
        );
    }
}

/// A spawned `executive run` whose stderr is read on a thread of its own (so the pipe never
/// fills), returned once the executive has said the run started: every process is READY with
/// its ports made, and START is sent.
#[allow(dead_code)]
pub struct Started {
    pub child: std::process::Child,
    /// What stderr said up to the start.
    pub before: Vec<String>,
    rest: std::thread::JoinHandle<Vec<String>>,
}

#[allow(dead_code)]
impl Started {
    /// Spawns `cmd` with stderr piped and waits for its "started:" line; panics with what it
    /// said if it ends without one.
    pub fn spawn(cmd: &mut std::process::Command) -> Self {
        use std::io::BufRead;
        let mut child = cmd.stderr(std::process::Stdio::piped()).spawn().unwrap();
        let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
        let mut before = vec![];
        for l in lines.by_ref().map_while(Result::ok) {
            let started = l.contains("started:");
            before.push(l);
            if started {
                let rest = std::thread::spawn(move || lines.map_while(Result::ok).collect());
                return Self {
                    child,
                    before,
                    rest,
                };
            }
        }
        let status = child.wait().unwrap();
        panic!("the run never started ({status}): {before:#?}");
    }

    /// A realtime `executive run` of `scenario` for `seconds`, quiet, with its own run id (from
    /// `tag`), its output in `out`, and `extra` flags.
    pub fn realtime(scenario: &Path, seconds: &str, tag: &str, out: &Path, extra: &[&str]) -> Self {
        Self::spawn(
            std::process::Command::new(bin("executive"))
                .arg("run")
                .arg(scenario)
                .args(["--mode", "realtime", "--quiet", "--duration", seconds])
                .args([
                    "--run-id",
                    &format!("{tag}{}", std::process::id() % 1_000_000),
                ])
                .args(extra)
                .arg("--out")
                .arg(out)
                .stdout(std::process::Stdio::null()),
        )
    }

    /// What a line said before the start after `prefix` (its first word), e.g. the address
    /// of `--metrics` or `--live`.
    pub fn said_after(&self, prefix: &str) -> String {
        self.before
            .iter()
            .find_map(|l| l.strip_prefix(prefix))
            .and_then(|l| l.split_whitespace().next())
            .unwrap_or_else(|| panic!("nothing said after `{prefix}`: {:?}", self.before))
            .to_string()
    }

    /// Sends `signal` to the executive (or, with `group`, to its process group).
    pub fn signal(&self, signal: i32, group: bool) {
        let pid = self.child.id() as i32;
        // SAFETY: kill(2) on our own child or the process group it leads.
        unsafe { libc::kill(if group { -pid } else { pid }, signal) };
    }

    /// Waits for the end: the exit status and everything stderr said.
    pub fn wait(mut self) -> (std::process::ExitStatus, Vec<String>) {
        let status = self.child.wait().unwrap();
        let mut all = self.before;
        all.extend(self.rest.join().unwrap());
        (status, all)
    }
}

/// A fresh folder of this test process: `<tmp>/vfx-test-<pid>-<name>`.
#[allow(dead_code)]
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vfx-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The in-process run's trajectory.csv (`bench sim` and the same report code), to compare a
/// lockstep run of the processes with, bit for bit.
#[allow(dead_code)]
pub fn in_process_csv_of(path: &Path, name: &str, duration: Option<f64>) -> String {
    let mut s = runtime::scenario::Scenario::load(path).unwrap();
    if let Some(d) = duration {
        s = s.with_duration(d).unwrap();
    }
    let r = bench::sim::run(&s);
    let (d, sum) = bench::sim::analyse(&s, &r);
    let dir = tmp(&format!("sim-{name}-{}", duration.unwrap_or(0.0)));
    executive::report::write(&dir, &s, &sum, &r.rows, &d, &r.frames).unwrap();
    std::fs::read_to_string(dir.join("trajectory.csv")).unwrap()
}

/// `executive clean --run-id ID` for what a run left with nobody to remove it (a hand-started
/// set, a killed executive), then nothing of the run may be left.
#[allow(dead_code)]
pub fn clean_and_check(run_id: &str, tag: &str) {
    let clean = std::process::Command::new(bin("executive"))
        .args(["clean", "--run-id", run_id])
        .output()
        .unwrap();
    assert!(clean.status.success(), "{tag}: {clean:?}");
    nothing_of_the_run_left(run_id, tag);
}

/// Waits until run `run_id` has published joint state `tick` or a later one (see
/// [`wait_for_state`]).
#[allow(dead_code)]
pub fn wait_for_tick(run_id: &str, tick: u64, limit: std::time::Duration, what: &str) {
    wait_for_state(run_id, limit, &format!("{what}: joint state {tick}"), |j| {
        j.seq >= tick
    });
}

/// Waits until run `run_id` publishes a joint state for which `done` holds (a
/// [`StateWatch`] opened and waited on). Panics after `limit` naming `what`.
#[allow(dead_code)]
pub fn wait_for_state(
    run_id: &str,
    limit: std::time::Duration,
    what: &str,
    done: impl Fn(&runtime::contract::JointState) -> bool,
) {
    StateWatch::open(run_id, limit, what).until(what, done);
}

/// A subscriber of the test's own on run `run_id`'s `vfx/joint_state`, opened once the plant
/// has made the topic (polled: until then there is nothing to wait on) and woken by the
/// topic's event after that. Dropped, it leaves no node of the test's for the run's end to
/// find. Open it before acting when the run may answer at once.
#[allow(dead_code)]
pub struct StateWatch {
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    states: runtime::ipc::Subscriber<runtime::contract::JointState>,
    run_id: String,
    until: std::time::Instant,
    limit: std::time::Duration,
}

#[allow(dead_code)]
impl StateWatch {
    pub fn open(run_id: &str, limit: std::time::Duration, what: &str) -> Self {
        use iceoryx2::prelude::*;
        use runtime::contract::{JointState, services};
        let run = runtime::ipc::RunId::new(run_id).unwrap();
        let until = std::time::Instant::now() + limit;
        let name = ServiceName::new(services::JOINT_STATE).unwrap();
        loop {
            // The config needs the run's root, which the executive (or the plant) makes; the
            // subscriber must not make the topic itself (it would get other limits).
            let made = run.config().ok().is_some_and(|cfg| {
                ipc::Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe)
                    .unwrap_or(false)
            });
            if made {
                let node = runtime::ipc::node(&run, "test_reader").unwrap();
                if let Ok(states) =
                    runtime::ipc::Subscriber::<JointState>::create(&node, services::JOINT_STATE, 16)
                {
                    return Self {
                        _node: node,
                        states,
                        run_id: run_id.to_string(),
                        until,
                        limit,
                    };
                }
            }
            assert!(
                std::time::Instant::now() < until,
                "{what}: run {run_id} made no joint_state topic within {limit:?}"
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// Waits for a state for which `done` holds; panics naming `what` at the limit.
    pub fn until(&self, what: &str, done: impl Fn(&runtime::contract::JointState) -> bool) {
        loop {
            while let Ok(Some(j)) = self.states.receive() {
                if done(&j) {
                    return;
                }
            }
            let now = std::time::Instant::now();
            assert!(
                now < self.until,
                "{what}: not seen in run {} within {:?}",
                self.run_id,
                self.limit
            );
            let slice = (self.until - now).min(std::time::Duration::from_millis(100));
            let deadline = runtime::clock::now_ns() + slice.as_nanos() as u64;
            let _ = self
                .states
                .wait_until(runtime::clock::Strategy::Event, deadline);
        }
    }
}
