//! A run on a machine other users share, as root: nothing another user made in the temp
//! directory or in /dev/shm is followed, trusted or deleted; the run's files are owner-only;
//! a run's liveness is its lock. These tests need root (to act as `nobody` with runuser and
//! to mount a small /dev/shm), which CI is; they fail, not skip, without it.

mod common;

use common::bin;
use runtime::ipc::RunId;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const NOBODY: u32 = 65534;

fn require_root() {
    assert_eq!(
        runtime::owned::euid(),
        0,
        "these tests act as another user and mount file systems: run them as root (CI does)"
    );
}

fn scenario() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/puma-eye-in-hand.toml"
    ))
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vfx-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o755)).unwrap();
    d
}

/// A short directory to stand for $XDG_RUNTIME_DIR (its `vfx` must be at most 24 bytes).
fn short_xdg(tag: &str) -> PathBuf {
    let d = PathBuf::from(format!("/tmp/vx{tag}{}", std::process::id() % 100_000));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir(&d).unwrap();
    std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert!(d.join("vfx").as_os_str().len() <= 24);
    d
}

fn as_nobody(args: &[&str]) -> Output {
    Command::new("runuser")
        .args(["-u", "nobody", "--"])
        .args(args)
        .current_dir("/tmp")
        .output()
        .expect("runuser exists")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `executive <args>` with XDG_RUNTIME_DIR set to `xdg` (None: unset), so that the test has a
/// base directory of its own instead of the shared `/tmp/vfx_0`; one that does not end within
/// [`common::HANG`] (blocked on something another user planted) fails the test.
fn executive(args: &[&str], xdg: Option<&Path>) -> Output {
    let mut c = Command::new(bin("executive"));
    c.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    match xdg {
        Some(x) => c.env("XDG_RUNTIME_DIR", x),
        None => c.env_remove("XDG_RUNTIME_DIR"),
    };
    common::output_within(
        c.spawn().unwrap(),
        common::HANG,
        &format!("executive {args:?}"),
    )
}

fn lockstep_run(id: &str, seconds: &str, out: &Path, xdg: Option<&Path>) -> Output {
    let sc = scenario();
    executive(
        &[
            "run",
            sc.to_str().unwrap(),
            "--mode",
            "lockstep",
            "--duration",
            seconds,
            "--quiet",
            "--run-id",
            id,
            "--out",
            out.to_str().unwrap(),
        ],
        xdg,
    )
}

fn report(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("report.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    serde_json::from_str(&text).unwrap()
}

fn assert_processes_exited_0(out: &Path) {
    let r = report(out);
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p} in {}", out.display());
    }
}

/// The /dev/shm entries whose names start with `prefix`.
fn shm_entries(prefix: &str) -> Vec<PathBuf> {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .map(|e| e.path())
        .collect()
}

fn victim_with_sentinel(tag: &str) -> (PathBuf, PathBuf) {
    let victim = scratch(tag);
    let sentinel = victim.join("sentinel");
    std::fs::write(&sentinel, b"must survive").unwrap();
    std::fs::set_permissions(&sentinel, std::fs::Permissions::from_mode(0o644)).unwrap();
    (victim, sentinel)
}

fn assert_untouched(sentinel: &Path) {
    let m = std::fs::symlink_metadata(sentinel)
        .unwrap_or_else(|e| panic!("{} was deleted: {e}", sentinel.display()));
    assert_eq!(
        m.mode() & 0o777,
        0o644,
        "{} was chmod-ed",
        sentinel.display()
    );
    assert_eq!(std::fs::read(sentinel).unwrap(), b"must survive");
}

#[test]
fn a_base_directory_another_user_made_first_is_refused_and_nothing_behind_it_is_touched() {
    require_root();
    // The attack on /tmp/vfx_0: another user makes it first, mode 777, with the run's folder
    // a symlink to a directory of root's. Here the base is $XDG_RUNTIME_DIR/vfx, the same code.
    let xdg = short_xdg("o");
    let base = xdg.join("vfx");
    std::fs::create_dir(&base).unwrap();
    std::os::unix::fs::chown(&base, Some(NOBODY), Some(NOBODY)).unwrap();
    std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o777)).unwrap();
    let (victim, sentinel) = victim_with_sentinel("victim-owned");
    std::os::unix::fs::symlink(&victim, base.join("foo")).unwrap();

    let clean = executive(&["clean", "--run-id", "foo"], Some(&xdg));
    assert_eq!(clean.status.code(), Some(2), "{}", stderr(&clean));
    let want = format!("{} belongs to uid {NOBODY}", base.display());
    assert!(stderr(&clean).contains(&want), "{}", stderr(&clean));
    assert_untouched(&sentinel);

    let out = scratch("out-owned");
    for id in [Some("foo"), None] {
        let sc = scenario();
        let mut args = vec!["run", sc.to_str().unwrap(), "--mode", "lockstep", "--quiet"];
        args.extend(["--duration", "0.2", "--out", out.to_str().unwrap()]);
        if let Some(id) = id {
            args.extend(["--run-id", id]);
        }
        let run = executive(&args, Some(&xdg));
        assert_eq!(run.status.code(), Some(2), "{id:?}: {}", stderr(&run));
        assert!(stderr(&run).contains(&want), "{id:?}: {}", stderr(&run));
        assert!(!out.join("report.json").exists(), "{id:?}: a run started");
    }
    assert_untouched(&sentinel);
    for d in [&xdg, &victim, &out] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn a_symlinked_run_folder_in_our_own_base_is_not_followed() {
    require_root();
    let xdg = short_xdg("l");
    let base = xdg.join("vfx");
    std::fs::create_dir(&base).unwrap();
    std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o700)).unwrap();
    let (victim, sentinel) = victim_with_sentinel("victim-link");
    std::os::unix::fs::symlink(&victim, base.join("foo")).unwrap();

    let clean = executive(&["clean", "--run-id", "foo"], Some(&xdg));
    assert_eq!(clean.status.code(), Some(0), "{}", stderr(&clean));
    assert!(
        String::from_utf8_lossy(&clean.stdout).contains("removed 0 files"),
        "{}",
        String::from_utf8_lossy(&clean.stdout)
    );
    assert_untouched(&sentinel);
    // A symlink inside a real run folder of ours is removed itself, never followed.
    let real = base.join("bar");
    std::fs::create_dir(&real).unwrap();
    std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o700)).unwrap();
    std::os::unix::fs::symlink(&victim, real.join("evil_dir")).unwrap();
    std::os::unix::fs::symlink(&sentinel, real.join("evil_file")).unwrap();
    let clean = executive(&["clean", "--run-id", "bar"], Some(&xdg));
    assert_eq!(clean.status.code(), Some(0), "{}", stderr(&clean));
    assert!(
        String::from_utf8_lossy(&clean.stdout).contains("removed 2 files"),
        "{}",
        String::from_utf8_lossy(&clean.stdout)
    );
    assert!(!real.exists(), "the run folder is removed");
    assert_untouched(&sentinel);
    let out = scratch("out-link");
    let run = lockstep_run("foo", "0.2", &out, Some(&xdg));
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    let want = format!(
        "{} is a symlink; refusing to follow it",
        base.join("foo").display()
    );
    assert!(stderr(&run).contains(&want), "{}", stderr(&run));
    assert_untouched(&sentinel);
    for d in [&xdg, &victim, &out] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn what_another_user_plants_in_dev_shm_under_the_run_prefix_is_neither_followed_nor_removed() {
    require_root();
    let id = format!("shm{}", std::process::id() % 100_000);
    let prefix = RunId::new(&id).unwrap().prefix();
    let (victim, sentinel) = victim_with_sentinel("victim-shm");
    let link = format!("/dev/shm/{prefix}planted_link");
    let file = format!("/dev/shm/{prefix}planted_file");
    for args in [
        vec!["ln", "-s", sentinel.to_str().unwrap(), link.as_str()],
        vec!["touch", file.as_str()],
        vec!["chmod", "666", file.as_str()],
    ] {
        let o = as_nobody(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
    let out = scratch("out-shm");
    let run = lockstep_run(&id, "0.5", &out, None);
    assert_ne!(run.status.code(), Some(2), "{}", stderr(&run));
    assert_processes_exited_0(&out);
    assert_untouched(&sentinel);
    // Not the run's, so not removed; and not chmod-ed.
    let l = std::fs::symlink_metadata(&link).expect("the planted link is still there");
    assert!(l.file_type().is_symlink());
    let f = std::fs::symlink_metadata(&file).expect("the planted file is still there");
    assert_eq!((f.uid(), f.mode() & 0o777), (NOBODY, 0o666));
    // Everything else of the run is gone: the file system, looked at directly.
    let left: Vec<_> = shm_entries(&prefix)
        .into_iter()
        .filter(|p| p.to_str() != Some(link.as_str()) && p.to_str() != Some(file.as_str()))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    std::fs::remove_file(&link).unwrap();
    std::fs::remove_file(&file).unwrap();
    std::fs::remove_dir_all(&victim).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}

/// The name iceoryx2 gives run `id`'s node-counter segment in /dev/shm: the one name a run
/// opens there that another user can know before it starts (the hash in it is the same for
/// every run id). Found by making a node of a probe run and looking.
fn node_counter_name(id: &str) -> PathBuf {
    let probe = RunId::new(&format!("np{}", std::process::id() % 100_000)).unwrap();
    let suffix = {
        let _node = runtime::ipc::node(&probe, "probe").unwrap();
        let mine = shm_entries(&probe.prefix());
        let counter = mine
            .iter()
            .find(|p| p.to_string_lossy().ends_with(".global_mgmt"))
            .unwrap_or_else(|| panic!("no node-counter segment among {mine:?}"));
        counter.file_name().unwrap().to_string_lossy()[probe.prefix().len()..].to_string()
    };
    probe.remove_files();
    PathBuf::from(format!(
        "/dev/shm/{}{suffix}",
        RunId::new(id).unwrap().prefix()
    ))
}

/// What a planted entry is, to compare before and after: its type, owner, mode and bytes (a
/// FIFO is not read: opening it would block).
fn fingerprint(p: &Path) -> (String, u32, u32, Vec<u8>) {
    use std::os::unix::fs::FileTypeExt;
    let m = std::fs::symlink_metadata(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let t = m.file_type();
    let (kind, bytes) = if t.is_symlink() {
        (
            "symlink",
            std::fs::read_link(p)
                .unwrap()
                .into_os_string()
                .into_encoded_bytes(),
        )
    } else if t.is_fifo() {
        ("fifo", vec![])
    } else if t.is_dir() {
        ("dir", vec![])
    } else {
        ("file", std::fs::read(p).unwrap())
    };
    (kind.to_string(), m.uid(), m.mode() & 0o7777, bytes)
}

/// Another user makes the run's node-counter name in /dev/shm first: an empty file and a FIFO
/// (on which iceoryx2 waited for ever), a symlink and a directory (refused only as
/// `UnableToGenerateUniqueNodeId`), and a 16-byte file that looks like a valid segment (which
/// root then wrote into). Each is refused before the run starts, naming the file and its
/// owner; nothing of it is changed, and nothing behind the symlink.
#[test]
fn a_node_counter_name_another_user_made_first_is_refused_by_name_and_left_as_it_was() {
    require_root();
    let (victim, sentinel) = victim_with_sentinel("victim-counter");
    for kind in ["empty", "fifo", "symlink", "dir", "valid-looking"] {
        let id = format!("nc{}{}", kind.len(), std::process::id() % 100_000);
        let name = node_counter_name(&id);
        let n = name.to_str().unwrap();
        let made = match kind {
            "empty" => as_nobody(&["touch", n]),
            "fifo" => as_nobody(&["mkfifo", n]),
            "symlink" => as_nobody(&["ln", "-s", sentinel.to_str().unwrap(), n]),
            "dir" => as_nobody(&["mkdir", n]),
            _ => as_nobody(&[
                "sh",
                "-c",
                &format!(
                    "printf '\\001\\000\\000\\000\\000\\000\\000\\000\\000\\000\\000\\000\\000\\000\\000\\000' > {n}"
                ),
            ]),
        };
        assert!(made.status.success(), "{kind}: {}", stderr(&made));
        let before = fingerprint(&name);
        if kind == "valid-looking" {
            assert_eq!(before.3.len(), 16, "{before:?}");
        }
        let out = scratch(&format!("out-counter-{kind}"));
        let run = lockstep_run(&id, "0.5", &out, None);
        let said = stderr(&run);
        assert_eq!(run.status.code(), Some(2), "{kind}: {said}");
        assert!(
            said.contains(&format!("{n} is a")) && said.contains(&format!("of uid {NOBODY}")),
            "{kind}: {said}"
        );
        assert_eq!(fingerprint(&name), before, "{kind} was changed");
        assert_untouched(&sentinel);
        // No process of the run started: nothing of it in /dev/shm but the planted name.
        let prefix = RunId::new(&id).unwrap().prefix();
        let left: Vec<_> = shm_entries(&prefix)
            .into_iter()
            .filter(|p| *p != name)
            .collect();
        assert!(left.is_empty(), "{kind}: {left:?}");
        let rm = as_nobody(&["rm", "-rf", n]);
        assert!(rm.status.success(), "{}", stderr(&rm));
        RunId::new(&id).unwrap().remove_files();
        std::fs::remove_dir_all(&out).unwrap();
    }
    std::fs::remove_dir_all(&victim).unwrap();
}

/// `--out` folders another user made first, given to root's `executive run`: a 0777 folder with
/// a FIFO named scenario.toml and a symlink named report.json in it (the executive blocked in
/// open() on the FIFO for ever, and wrote through the symlink), a symlink to a folder (whose
/// target got the whole run), and a folder of theirs. Each is refused by its path before the
/// run starts, nothing in it or behind it changes, and nothing blocks.
#[test]
fn an_out_folder_another_user_made_first_is_refused_and_nothing_in_it_changes() {
    require_root();
    let (victim, sentinel) = victim_with_sentinel("victim-out");
    let base = scratch("theirs-out");
    std::os::unix::fs::chown(&base, Some(NOBODY), Some(NOBODY)).unwrap();
    let open = base.join("open");
    let link = base.join("link");
    let theirs = base.join("theirs");
    let (o, l, t) = (
        open.to_str().unwrap(),
        link.to_str().unwrap(),
        theirs.to_str().unwrap(),
    );
    let fifo = format!("{o}/scenario.toml");
    let report = format!("{o}/report.json");
    for args in [
        vec!["mkdir", "-m", "0777", o],
        vec!["mkfifo", "-m", "0666", fifo.as_str()],
        vec!["ln", "-s", sentinel.to_str().unwrap(), report.as_str()],
        vec!["ln", "-s", victim.to_str().unwrap(), l],
        vec!["mkdir", "-m", "0755", t],
    ] {
        let made = as_nobody(&args);
        assert!(made.status.success(), "{args:?}: {}", stderr(&made));
    }
    // mkdir -m is subject to nobody's umask; the folder must be open to all.
    let chmod = as_nobody(&["chmod", "0777", o]);
    assert!(chmod.status.success(), "{}", stderr(&chmod));
    let entries = [
        open.clone(),
        PathBuf::from(&fifo),
        PathBuf::from(&report),
        link.clone(),
        theirs.clone(),
    ];
    let before: Vec<_> = entries.iter().map(|p| fingerprint(p)).collect();
    for (out, says) in [
        // Refused for its owner first (it is also writable by others).
        (
            &open,
            format!("{o} belongs to uid {NOBODY}, not to this user (uid 0)"),
        ),
        (&link, format!("{l} is a symlink; refusing to follow it")),
        (
            &theirs,
            format!("{t} belongs to uid {NOBODY}, not to this user (uid 0)"),
        ),
    ] {
        let id = format!("ou{}", std::process::id() % 100_000);
        let run = lockstep_run(&id, "0.5", out, None);
        let said = stderr(&run);
        assert_eq!(run.status.code(), Some(2), "{}: {said}", out.display());
        assert!(said.contains(&says), "{said}");
    }
    let after: Vec<_> = entries.iter().map(|p| fingerprint(p)).collect();
    assert_eq!(after, before, "an entry of the other user's changed");
    assert_untouched(&sentinel);
    let in_victim: Vec<_> = std::fs::read_dir(&victim)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(
        in_victim,
        vec![sentinel.clone()],
        "the run wrote behind the symlink"
    );
    std::fs::remove_dir_all(&base).unwrap();
    std::fs::remove_dir_all(&victim).unwrap();
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        out.push(e.path());
        if e.file_type().unwrap().is_dir() {
            walk(&e.path(), out);
        }
    }
}

#[test]
fn a_hand_started_plant_makes_only_owner_only_files_and_clean_removes_them() {
    require_root();
    let id = format!("hand{}", std::process::id() % 100_000);
    let run = RunId::new(&id).unwrap();
    let dir = scratch("hand");
    let mut plant = Command::new(bin("plant"))
        .arg("--scenario")
        .arg(scenario())
        .args(["--run-id", &id, "--mode", "lockstep", "--run-dir"])
        .arg(&dir)
        .env_remove("XDG_RUNTIME_DIR")
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Its ports exist once it reports READY; wait for the status segment to show up.
    let t0 = std::time::Instant::now();
    while shm_entries(&run.prefix()).len() < 6 && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let shm = shm_entries(&run.prefix());
    assert!(shm.len() >= 6, "{shm:?}");
    let mut files = shm.clone();
    let root = RunId::base_dir().join(&id);
    walk(&root, &mut files);
    let mut checked = 0;
    for p in &files {
        let m = std::fs::symlink_metadata(p).unwrap();
        assert_eq!(m.uid(), 0, "{}", p.display());
        if !m.is_dir() {
            assert_eq!(
                m.mode() & 0o077,
                0,
                "{} has mode {:o}",
                p.display(),
                m.mode()
            );
            checked += 1;
        }
    }
    assert!(checked > 10, "{checked} files checked");
    for d in [RunId::base_dir(), root.clone()] {
        let m = std::fs::symlink_metadata(&d).unwrap();
        assert_eq!(m.mode() & 0o777, 0o700, "{}", d.display());
    }
    // While it lives, the run is live: clean refuses.
    let clean = executive(&["clean", "--run-id", &id], None);
    assert_eq!(clean.status.code(), Some(2), "{}", stderr(&clean));
    assert!(
        stderr(&clean).contains("a plant, observer or controller of it is running"),
        "{}",
        stderr(&clean)
    );
    // SAFETY: kill on our own child.
    unsafe { libc::kill(plant.id() as i32, 15) };
    plant.wait().unwrap();
    let clean = executive(&["clean", "--run-id", &id], None);
    assert_eq!(clean.status.code(), Some(0), "{}", stderr(&clean));
    assert!(
        shm_entries(&run.prefix()).is_empty(),
        "{:?}",
        shm_entries(&run.prefix())
    );
    assert!(!root.exists(), "{} is left", root.display());
    for lock in [run.lock_path(), run.nodes_lock_path()] {
        assert!(!lock.exists(), "{} is left", lock.display());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn another_users_process_with_the_same_run_id_does_not_block_a_run() {
    require_root();
    let id = format!("sq{}", std::process::id() % 100_000);
    let theirs = scratch("squat-theirs");
    std::os::unix::fs::chown(&theirs, Some(NOBODY), Some(NOBODY)).unwrap();
    // A real plant of nobody's, named plant, given --run-id <id>, waiting for its START.
    let mut squat = Command::new("runuser")
        .args(["-u", "nobody", "--"])
        .arg(bin("plant"))
        .arg("--scenario")
        .arg(scenario())
        .args(["--run-id", &id, "--mode", "lockstep", "--run-dir"])
        .arg(&theirs)
        .current_dir("/tmp")
        .env_remove("XDG_RUNTIME_DIR")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let theirs_prefix = format!("vfx{NOBODY}_{id}_");
    let t0 = std::time::Instant::now();
    while shm_entries(&theirs_prefix).len() < 3 && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(
        !shm_entries(&theirs_prefix).is_empty(),
        "the squatter never started"
    );
    let out = scratch("squat-ours");
    let run = lockstep_run(&id, "0.5", &out, None);
    assert_ne!(run.status.code(), Some(2), "{}", stderr(&run));
    assert_processes_exited_0(&out);
    assert!(
        squat.try_wait().unwrap().is_none(),
        "ours must not touch theirs"
    );
    let _ = Command::new("pkill")
        .args(["-TERM", "-u", "nobody", "-f", &format!("run-id {id}")])
        .status();
    squat.wait().unwrap();
    let o = as_nobody(&[bin("executive").to_str().unwrap(), "clean", "--run-id", &id]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(shm_entries(&theirs_prefix).is_empty());
    std::fs::remove_dir_all(&theirs).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn of_two_executives_started_together_with_one_id_exactly_one_runs() {
    require_root();
    let sc = scenario();
    for round in 0..20 {
        let id = format!("two{}_{round}", std::process::id() % 100_000);
        let outs = [
            scratch(&format!("two-a{round}")),
            scratch(&format!("two-b{round}")),
        ];
        let children: Vec<_> = outs
            .iter()
            .map(|out| {
                Command::new(bin("executive"))
                    .arg("run")
                    .arg(&sc)
                    .args(["--mode", "lockstep", "--duration", "2", "--quiet"])
                    .args(["--run-id", &id, "--out"])
                    .arg(out)
                    .env_remove("XDG_RUNTIME_DIR")
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        let results: Vec<Output> = children
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect();
        let refused: Vec<&Output> = results
            .iter()
            .filter(|o| o.status.code() == Some(2))
            .collect();
        assert_eq!(
            refused.len(),
            1,
            "round {round}: {:?}",
            results.iter().map(stderr).collect::<Vec<_>>()
        );
        assert!(
            stderr(refused[0]).contains(&format!("--run-id {id}: that run is live")),
            "round {round}: {}",
            stderr(refused[0])
        );
        let ran: Vec<&PathBuf> = outs
            .iter()
            .filter(|o| o.join("report.json").exists())
            .collect();
        assert_eq!(ran.len(), 1, "round {round}");
        assert_processes_exited_0(ran[0]);
        for o in &outs {
            std::fs::remove_dir_all(o).unwrap();
        }
    }
}

#[test]
fn a_full_dev_shm_is_a_clear_error_before_any_segment() {
    require_root();
    let out = scratch("fullshm");
    // A private mount namespace with a 1 MiB /dev/shm, of which a file takes most.
    let script = format!(
        "mount -t tmpfs -o size=1m tmpfs /dev/shm && \
         head -c 900000 /dev/zero > /dev/shm/filler && \
         exec {} run {} --mode lockstep --duration 0.5 --quiet --run-id fullshm --out {}",
        bin("executive").display(),
        scenario().display(),
        out.display()
    );
    let o = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", &script])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("/dev/shm has"), "{err}");
    assert!(err.contains("bytes free"), "{err}");
    assert!(!out.join("report.json").exists());
    std::fs::remove_dir_all(&out).unwrap();
}

/// /dev/shm filled by someone else the moment the run's first segment appears, after the
/// free-space check: a process whose segment's pages can no longer be backed gets SIGBUS when
/// it first writes one. Before, that process died of it without a word (the report said only
/// "killed by signal 7"); now it says what happened and exits 2, and the executive stops the
/// rest in order with the robot in its safe stop.
#[test]
fn a_dev_shm_filled_during_the_start_is_named_not_a_silent_sigbus() {
    require_root();
    let out = scratch("shm-race");
    // A private mount namespace with a 256 MiB /dev/shm; the filler spins until the run's
    // first name appears there, then takes every byte left.
    let script = format!(
        "mount -t tmpfs -o size=256m tmpfs /dev/shm || exit 9; \
         ( until ls /dev/shm | grep -q '^vfx0_shmrace_'; do :; done; \
           dd if=/dev/zero of=/dev/shm/filler bs=1M 2>/dev/null; echo filled >&2 ) & \
         {exe} run {sc} --mode lockstep --duration 2 --quiet --run-id shmrace --out {out}; \
         echo \"executive exit $?\"",
        exe = bin("executive").display(),
        sc = scenario().display(),
        out = out.join("run").display(),
    );
    let o = common::output_within(
        Command::new("unshare")
            .args(["--mount", "--propagation", "private", "sh", "-c", &script])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        common::HANG,
        "a run beside a /dev/shm filled at its start",
    );
    let (said, err) = (String::from_utf8_lossy(&o.stdout).to_string(), stderr(&o));
    assert!(err.contains("filled"), "the filler did not run: {err}");
    let code: i32 = said
        .lines()
        .find_map(|l| l.strip_prefix("executive exit "))
        .and_then(|c| c.trim().parse().ok())
        .unwrap_or_else(|| panic!("{said}{err}"));
    assert!(code <= 2, "the executive exited {code} (a signal?): {err}");
    assert!(
        !err.contains("signal 7"),
        "a process died of SIGBUS without a word: {err}"
    );
    let named = err.contains(
        ": SIGBUS: a page of a shared-memory segment could not be backed: /dev/shm is full",
    );
    if code != 0 {
        assert!(named || err.contains("/dev/shm"), "not named: {err}");
    }
    if named && code == 1 && !err.contains("plant: SIGBUS") {
        // Another process's: stopped in order, the plant in its safe stop by the STOP (the
        // plant's own is the robot's state gone, which the drive takes over).
        let r = report(&out.join("run"));
        assert_eq!(r["nodes"]["plant"]["safe_stop_cause"], "stop", "{err}");
    }
    println!("executive exit {code}, SIGBUS named: {named}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_full_disk_stops_the_run_in_order_with_the_robot_in_its_safe_stop_and_names_enospc() {
    require_root();
    // A private mount namespace with a 512 MiB tmpfs as the output folder: enough for the
    // 100 s run (`run` checks that first), until another writer fills it once the run is
    // recording (a lockstep run of 100 s takes a few seconds of wall time here).
    let mnt = scratch("fulldisk");
    let script = format!(
        "mount -t tmpfs -o size=512m tmpfs {mnt} || exit 9; \
         {exe} run {sc} --mode lockstep --duration 100 --quiet --run-id fulldisk --out {mnt}/run & \
         pid=$!; while [ ! -s {mnt}/run/trajectory.csv ]; do sleep 0.02; done; \
         head -c 700000000 /dev/zero > {mnt}/filler 2>/dev/null; wait $pid; rc=$?; \
         find {mnt}/run -type f -size 0 | sed 's/^/EMPTY /' >&2; \
         find {mnt}/run -name report.txt | sed 's/^/HAS /' >&2; exit $rc",
        mnt = mnt.display(),
        exe = bin("executive").display(),
        sc = scenario().display(),
    );
    let o = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", &script])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(74), "{err}");
    assert!(err.contains("No space left on device (ENOSPC)"), "{err}");
    // The stop came from the failed write, in the supervision cycle that saw it.
    let stop = err
        .lines()
        .find(|l| {
            l.starts_with("executive: ")
                && l.contains(": No space left on device (ENOSPC): orderly stop at tick ")
        })
        .unwrap_or_else(|| panic!("no orderly stop for the write error: {err}"));
    let at: u64 = stop.rsplit(' ').next().unwrap().parse().unwrap();
    assert!(at < 100_000, "{stop}");
    let last = err
        .lines()
        .find(|l| {
            l.starts_with("executive run: output write failed: ")
                && l.contains("No space left on device (ENOSPC)")
        })
        .unwrap_or_else(|| panic!("{err}"));
    let ended = last
        .split("the robot ended in its safe stop at tick ")
        .nth(1)
        .unwrap_or_else(|| panic!("not in its safe stop: {last}"));
    let end: u64 = ended.split(' ').next().unwrap().parse().unwrap();
    // The run was cut short at the stop: the plant held its safe stop for stop_hold_ms
    // (250 ms by default), then ended; it did not run on to tick 100000.
    assert!(
        end >= at && end < at + 2_000,
        "stopped at {at}, ended at {end}: {last}"
    );
    // With the disk still full, nothing that could not be written is left as an empty file
    // (an empty report.json or .hgrm would read as a real one).
    let empty: Vec<&str> = err.lines().filter(|l| l.starts_with("EMPTY ")).collect();
    assert!(empty.is_empty(), "empty files left: {empty:?}\n{err}");
    std::fs::remove_dir_all(&mnt).unwrap();
}

#[test]
fn a_run_its_output_file_system_cannot_hold_is_refused_before_it_starts() {
    require_root();
    let mnt = scratch("smalldisk");
    let script = format!(
        "mount -t tmpfs -o size=4m tmpfs {mnt} && \
         exec {exe} run {sc} --mode lockstep --duration 20 --quiet --run-id smalldisk --out {mnt}/run",
        mnt = mnt.display(),
        exe = bin("executive").display(),
        sc = scenario().display(),
    );
    let o = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "sh", "-c", &script])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("its file system has"), "{err}");
    assert!(err.contains("output.log_keep_files"), "{err}");
    assert!(!err.contains("started"), "{err}");
    std::fs::remove_dir_all(&mnt).unwrap();
}

#[test]
fn an_unprivileged_user_gets_a_run_with_warnings_instead_of_real_time() {
    // `nobody` may not have SCHED_FIFO, mlockall of everything nor /dev/cpu_dma_latency: each
    // step fails with one warning, and the run goes on under SCHED_OTHER to its report.
    require_root();
    let out = scratch("unpriv");
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o777)).unwrap();
    let run_out = out.join("run");
    let id = format!("np{}", std::process::id() % 100_000);
    let exe = common::bin("executive");
    let sc = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-ideal.toml"
    ));
    let o = as_nobody(&[
        exe.to_str().unwrap(),
        "run",
        sc.to_str().unwrap(),
        "--mode",
        "realtime",
        "--priority",
        "80",
        "--duration",
        "1",
        "--quiet",
        "--run-id",
        &id,
        "--out",
        run_out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    let r = report(&run_out);
    assert!(r.is_object(), "no report: {err}");
    for p in ["plant", "observer", "controller"] {
        let rt = &r["nodes"][p]["realtime"];
        assert_eq!(rt["fifo"], false, "{p}: {rt}");
        assert!(
            rt["warnings"].as_array().is_some_and(|w| !w.is_empty()),
            "{p}: no warning: {rt}"
        );
        assert!(err.contains(&format!("{p}: warning:")), "{p}: {err}");
    }
    // The run went to its end: every tick is in the report (bar the first few a late first
    // wake-up of the observer and controller may leave without an answer).
    let before = r["recording"]["ticks_before_the_first_answer"]
        .as_u64()
        .unwrap();
    assert_eq!(r["ticks"].as_u64().unwrap() + before, 1001, "{err}");
}

/// Started with umask 000 (so nothing is owner-only by inheritance), a whole run — the
/// executive and its three processes — makes only owner-only files: while it runs, every
/// entry of the run in /dev/shm and under its root (looked at directly); after it, every
/// file of its output folder.
#[test]
fn a_run_started_with_umask_000_makes_only_owner_only_files() {
    let id = format!("um{}", std::process::id() % 100_000);
    let out = scratch("umask").join("out");
    // Every process is READY with its ports made once the executive says the run started.
    let run = common::Started::spawn(
        Command::new("sh")
            .arg("-c")
            .arg(r#"umask 000; exec "$0" "$@""#)
            .arg(bin("executive"))
            .arg("run")
            .arg(scenario())
            .args([
                "--mode",
                "lockstep",
                "--duration",
                "20",
                "--quiet",
                "--run-id",
                &id,
            ])
            .arg("--out")
            .arg(&out)
            .env_remove("XDG_RUNTIME_DIR")
            .stdout(Stdio::null()),
    );
    let files = common::files_of_run(&id);
    let euid = runtime::owned::euid();
    let mut checked = 0;
    for p in &files {
        let Ok(m) = std::fs::symlink_metadata(p) else {
            continue; // gone since it was listed (a process's temporary file)
        };
        assert_eq!(m.uid(), euid, "{}", p.display());
        // iceoryx2 sets its directories to 0750 after making them (past the umask); they are
        // all below the run's root, which is 0700 (asserted below), so no one else enters.
        let others = if m.is_dir() { 0o027 } else { 0o077 };
        assert_eq!(
            m.mode() & others,
            0,
            "{} has mode {:o}",
            p.display(),
            m.mode()
        );
        checked += 1;
    }
    assert!(checked > 20, "{checked} files checked: {files:?}");
    let root = RunId::base_dir().join(&id);
    for d in [RunId::base_dir(), root] {
        let m = std::fs::symlink_metadata(&d).unwrap();
        assert_eq!(m.mode() & 0o777, 0o700, "{}", d.display());
    }
    // The shell exec-ed the executive: its pid is the executive's.
    run.signal(libc::SIGINT, false);
    let (status, said) = run.wait();
    assert_eq!(status.code(), Some(1), "stopped by the user: {said:?}");
    let mut outputs = vec![];
    walk(&out, &mut outputs);
    assert!(
        outputs.iter().any(|p| p.ends_with("run.mcap")),
        "{outputs:?}"
    );
    for p in outputs.iter().chain([&out]) {
        let m = std::fs::symlink_metadata(p).unwrap();
        assert_eq!(
            m.mode() & 0o077,
            0,
            "{} has mode {:o}",
            p.display(),
            m.mode()
        );
    }
    common::nothing_of_the_run_left(&id, "umask");
}
