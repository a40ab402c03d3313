//! The manual cannot drift from the binaries: the command-line reference is what they print,
//! every command the README and docs/ show exists with the flags it uses, and every relative
//! link lands on a file and heading that exist (scripts/docs.py does the reading; these tests
//! run it against this build's binaries).

mod common;
#[path = "docs/numbers.rs"]
mod numbers;

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn bin_dir() -> PathBuf {
    common::bin("executive").parent().unwrap().to_path_buf()
}

/// README.md and every Markdown page under docs/.
fn pages() -> Vec<PathBuf> {
    let mut out = vec![root().join("README.md")];
    let mut dirs = vec![root().join("docs")];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|e| e == "md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// `scripts/docs.py` with `args`, from the repository's root.
fn docs_py<A: AsRef<std::ffi::OsStr>>(args: impl IntoIterator<Item = A>) -> std::process::Output {
    Command::new("python3")
        .arg(root().join("scripts/docs.py"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("python3 runs scripts/docs.py")
}

#[test]
fn the_command_line_reference_is_what_the_binaries_print() {
    let out = docs_py(["cli".as_ref(), bin_dir().as_os_str()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = std::fs::read_to_string(root().join("docs/reference/cli.md")).unwrap();
    assert!(
        committed == String::from_utf8(out.stdout).unwrap(),
        "docs/reference/cli.md differs from the binaries' help: run \
         `scripts/docs.py cli target/release > docs/reference/cli.md`"
    );
}

#[test]
fn every_command_the_manual_shows_exists_with_its_flags() {
    let args = [PathBuf::from("commands"), bin_dir()]
        .into_iter()
        .chain(pages());
    let out = docs_py(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{}{stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
    // The check must have looked at something: the README alone shows several commands.
    let checked: usize = stderr
        .split_whitespace()
        .nth(1)
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(
        checked >= 10,
        "only {checked} commands were checked: {stderr}"
    );
}

#[test]
fn every_relative_link_of_the_manual_resolves() {
    let out = docs_py(std::iter::once(PathBuf::from("links")).chain(pages()));
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_python_package_version_is_the_contract_version() {
    // pyproject.toml: "a client of contract N is vfx-hil N.x".
    let pyproject = std::fs::read_to_string(root().join("python/pyproject.toml")).unwrap();
    let version = pyproject
        .lines()
        .find_map(|l| l.strip_prefix("version = \""))
        .and_then(|v| v.split('.').next())
        .and_then(|major| major.parse::<u32>().ok())
        .expect("python/pyproject.toml has version = \"N.x.y\"");
    assert_eq!(version, runtime::contract::CONTRACT_VERSION);
    assert!(
        pyproject.contains(&format!("contract {version})")),
        "pyproject's description names another contract"
    );
}

/// The numbers the manual states about the code, each beside the constant it comes from: a
/// changed constant fails here until its page says the new value.
#[test]
fn the_numbers_the_manual_states_are_the_codes() {
    use runtime::contract::{self, Command, RECORDER_SLACK};
    use runtime::{clock::Strategy, driver, ipc, placement};
    let hybrid_us = match Strategy::parse("hybrid") {
        Ok(Strategy::Hybrid { spin_ns }) => spin_ns / 1000,
        other => panic!("hybrid parses to {other:?}"),
    };
    let mut stated: Vec<(&str, String)> = vec![
        ("modes.md", format!("more than {RECORDER_SLACK} ticks")),
        ("modes.md", format!("{}-sample", ipc::RECORDER_BUFFER)),
        ("modes.md", format!("polls for {hybrid_us} µs")),
        (
            "contract.md",
            format!("subscribers keep {} samples", ipc::RECORDER_BUFFER),
        ),
        (
            "contract.md",
            format!("`FRAME` ({})", contract::flags::FRAME),
        ),
        (
            "contract.md",
            format!("`command = {}` (STOP)", Command::Stop.code()),
        ),
        (
            "contract.md",
            format!("({} s by default", driver::DEFAULT_LOCKSTEP_WAIT_S),
        ),
        (
            "shared-machine.md",
            format!("{} MiB free", ipc::SHM_BYTES_NEEDED >> 20),
        ),
        (
            "shared-machine.md",
            format!("{} bytes", ipc::UNIX_SOCKET_PATH_MAX),
        ),
        (
            "shared-machine.md",
            format!("at most {} bytes", runtime::scenario::MAX_NAME_LEN),
        ),
        (
            "scenarios.md",
            format!(
                "{} to {}",
                model::camera::MIN_POINTS,
                model::camera::MAX_POINTS
            ),
        ),
        (
            "two-hosts.md",
            format!("nothing\nfor {} s", placement::LINK_SILENCE_S),
        ),
        (
            "two-hosts.md",
            format!("exits with code {}", placement::LINK_SILENT),
        ),
        (
            "run-log.md",
            format!("at most {}, each", executive::supervisor::live::MAX_VIEWERS),
        ),
        (
            "outputs.md",
            format!(
                "at most {}; more are counted",
                thousands(executive::supervisor::recorder::MAX_EVENTS)
            ),
        ),
        (
            "contract.md",
            format!(
                "at least every {} ms",
                driver::HEARTBEAT_EVERY_NS / 1_000_000
            ),
        ),
        (
            "faults.md",
            format!(
                "at least every {} ms",
                driver::HEARTBEAT_EVERY_NS / 1_000_000
            ),
        ),
        (
            "modes.md",
            format!(
                "heartbeats are {} Hz",
                1_000_000_000 / driver::HEARTBEAT_EVERY_NS
            ),
        ),
        (
            "faults.md",
            format!(
                "ready within {} s",
                executive::supervisor::supervise::READY_WITHIN_S
            ),
        ),
        (
            "faults.md",
            format!(
                "`stop_hold_ms` + {0} s after a STOP ({0} s after the plant's final state",
                executive::supervisor::process_loop::END_GRACE_S
            ),
        ),
        (
            "faults.md",
            format!(
                "{} s later SIGKILL",
                executive::supervisor::run::KILL_AFTER_S
            ),
        ),
        (
            "modes.md",
            format!(
                "until {} % of the torque deadline",
                controller::process::ESTIMATE_WAIT_PERCENT
            ),
        ),
        (
            "contract.md",
            format!(
                "starts the plant's clock {} ms after",
                plant::process::AUTOSTART_DELAY_MS
            ),
        ),
        (
            "run-log.md",
            format!("{} KiB", executive::runlog::CHUNK_BYTES / 1024),
        ),
        (
            "run-log.md",
            format!("{} Hz", executive::viewer::LIVE_RATE_HZ),
        ),
        (
            "run-log.md",
            times_a_second(1_000_000_000 / executive::supervisor::metrics::EVERY_NS),
        ),
        (
            "run-log.md",
            times_a_second(1_000_000_000 / executive::supervisor::supervise::FLUSH_EVERY_NS),
        ),
        (
            "shared-machine.md",
            format!(
                "flushed at least {}",
                times_a_second(1_000_000_000 / executive::supervisor::supervise::FLUSH_EVERY_NS)
            ),
        ),
        (
            "outputs.md",
            if executive::report::ULTIMATE_WINDOW == 0.25 {
                "last quarter".to_string()
            } else {
                format!(
                    "the last {} % of the run",
                    executive::report::ULTIMATE_WINDOW * 100.0
                )
            },
        ),
    ];
    stated.extend(fault_defaults());
    stated.extend(limits_of_names());
    stated.extend(sizes_of_the_model());
    stated.extend(numbers::cli_defaults());
    stated.extend(numbers::bench_all());
    stated.extend(numbers::constants());
    stated.extend(numbers::refusals());
    stated.extend(numbers::viewers());
    stated.extend(numbers::codes());
    stated.extend(numbers::shipped());
    stated.extend(numbers::how_tested());
    let mut wrong = Vec::new();
    for (page, text) in &stated {
        let body = std::fs::read_to_string(root().join("docs").join(page)).unwrap();
        // Line breaks in the page are spaces to the reader.
        let flat = body.split_whitespace().collect::<Vec<_>>().join(" ");
        let want = text.split_whitespace().collect::<Vec<_>>().join(" ");
        if !flat.contains(&want) {
            wrong.push(format!("docs/{page} does not say \"{want}\""));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// 10000 as the manual writes it: 10 000.
fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

#[test]
fn the_python_reference_is_what_the_installed_package_says() {
    let out = docs_py(["python"]);
    assert!(
        out.status.success(),
        "scripts/docs.py python (the vfx package installed from python/, as scripts/test does): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = std::fs::read_to_string(root().join("docs/reference/python.md")).unwrap();
    assert!(
        committed == String::from_utf8(out.stdout).unwrap(),
        "docs/reference/python.md differs from the installed vfx package: reinstall it \
         (pip install ./python) and run `scripts/docs.py python > docs/reference/python.md`"
    );
}

/// 10 as the manual writes a rate in words: "ten times a second".
fn times_a_second(n: u64) -> String {
    match n {
        2 => "twice a second".into(),
        10 => "ten times a second".into(),
        n => format!("{n} times a second"),
    }
}

/// Each fault kind's defaults as faults.md's table states them, from parsing the kind with
/// nothing after its time (the defaults the command line and a scenario file get).
fn fault_defaults() -> Vec<(&'static str, String)> {
    use runtime::faults::FaultSpec;
    let parse = |s: &str| FaultSpec::parse(s).unwrap_or_else(|e| panic!("{s}: {e:?}"));
    let drop = parse("drop-frames@1");
    let freeze = parse("freeze-frame@1");
    let outliers = parse("outliers@1");
    let late = parse("late-torque@1");
    let stall = parse("stall@1:observer");
    let moved = parse("move-target@1");
    vec![
        (
            "faults.md",
            format!("`drop-frames@T:D` (D default {} s)", drop.duration_s),
        ),
        (
            "faults.md",
            format!("`freeze-frame@T:D` (D default {} s)", freeze.duration_s),
        ),
        (
            "faults.md",
            format!("`outliers@T:D` (D default {} s)", outliers.duration_s),
        ),
        (
            "faults.md",
            format!(
                "({} px unless the file says otherwise)",
                outliers.magnitude()
            ),
        ),
        (
            "faults.md",
            format!("`late-torque@T:N` (N default {})", late.ticks),
        ),
        (
            "faults.md",
            format!("`stall@T:PROC:D` (D default {} s)", stall.duration_s),
        ),
        (
            "faults.md",
            format!(
                "`move-target@T:M:DEG` (M default {} m, DEG {})",
                moved.shift(),
                moved.turn()
            ),
        ),
    ]
}

/// The limits on names the manual states.
fn limits_of_names() -> Vec<(&'static str, String)> {
    // The longest run id the code takes, found by trying.
    let longest = (1..=100)
        .take_while(|&n| runtime::ipc::RunId::new(&"a".repeat(n)).is_ok())
        .last()
        .unwrap_or(0);
    vec![("shared-machine.md", format!("1 to {longest} characters"))]
}

/// The model's sizes and the lockstep wait's range, as the pages state them.
fn sizes_of_the_model() -> Vec<(&'static str, String)> {
    use model::robot::{NJ, NP, PARAMS_PER_JOINT};
    use runtime::driver::{LOCKSTEP_WAIT_MAX_S, LOCKSTEP_WAIT_MIN_S};
    vec![
        (
            "paper.md",
            format!(
                "θ** has {PARAMS_PER_JOINT} entries per joint, {} for the Puma ({NP} in the padded vector)",
                PARAMS_PER_JOINT * 6
            ),
        ),
        ("your-robot.md", format!("chains of 1 to {NJ} joints")),
        (
            "your-robot.md",
            format!(
                "λ·h/substeps ≤ {}",
                runtime::scenario::stability::RK4_REAL_BOUND
            ),
        ),
        (
            "paper.md",
            format!("physical Iyy = {}", model::robot::LINK3_PHYSICAL_IYY),
        ),
        (
            "contract.md",
            format!("{LOCKSTEP_WAIT_MIN_S} to {LOCKSTEP_WAIT_MAX_S} s"),
        ),
        (
            "two-hosts.md",
            if runtime::placement::LINK_GRACE_S == 1.0 {
                "after a second's grace".to_string()
            } else {
                format!("after {} s of grace", runtime::placement::LINK_GRACE_S)
            },
        ),
    ]
}
