//! The hardware-in-the-loop contract proven from outside: the Python package `vfx`
//! (`pip install ./python`: iceoryx2 0.10 from PyPI, samples built from the generated
//! contract) and the examples on it (examples/python) against the real processes. A joint PID
//! drives the plant (Puma by hand, UR5 from the package, lockstep and realtime), STOP is sent
//! from Python, and a Python plant plays a recording into the observer and controller.

mod common;
use common::bin;

use std::path::Path;

use runtime::ipc::RunId;
use std::path::PathBuf;
use std::process::Command;

/// The plant of puma-eye-in-hand in lockstep, started by hand for a client (`--autostart`).
fn lockstep_plant(run: &RunId, dir: &std::path::Path, duration_s: &str) -> Command {
    let mut c = Command::new(bin("plant"));
    c.arg("--scenario")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/puma-eye-in-hand.toml"
        ))
        .args([
            "--run-id",
            run.as_str(),
            "--mode",
            "lockstep",
            "--autostart",
        ])
        .args(["--duration", duration_s])
        .arg("--run-dir")
        .arg(dir);
    c
}

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// `python3` with the package `vfx` installed (`pip install ./python`, as `.ci/run` does) and
/// current: its contract is the one the executive prints. The examples run with the binaries'
/// folder in `VFX_BIN_DIR`.
fn python() -> Command {
    static CHECKED: std::sync::Once = std::sync::Once::new();
    CHECKED.call_once(|| {
        let contract = Command::new(bin("executive"))
            .args(["contract", "--format", "json"])
            .output()
            .expect("the executive runs");
        let o = Command::new("python3")
            .args([
                "-c",
                "import json, sys, vfx; print(vfx.contract.SPEC == json.loads(sys.stdin.read()))",
            ])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .and_then(|mut c| {
                use std::io::Write;
                c.stdin.take().unwrap().write_all(&contract.stdout)?;
                c.wait_with_output()
            })
            .expect("python3 runs");
        assert!(
            o.status.success(),
            "the Python package is missing: pip install ./python ({})",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(
            String::from_utf8_lossy(&o.stdout).trim(),
            "True",
            "the installed package `vfx` carries another contract than the executive's: pip install ./python"
        );
    });
    let mut c = Command::new("python3");
    c.env("VFX_BIN_DIR", bin("plant").parent().unwrap());
    c
}

/// A figure printed by the example: the number after `key`.
fn figure(stdout: &str, key: &str) -> f64 {
    stdout
        .split(key)
        .nth(1)
        .and_then(|t| t.split([' ', ',']).next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no `{key}` in {stdout}"))
}

fn summary(dir: &Path, role: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{role}.json"))).unwrap())
        .unwrap()
}

fn test_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A Puma plant started by hand (`--autostart`); the example joins it by run id
/// (`vfx.Plant.connect`) and holds every joint 5° from where it started.
#[test]
fn a_python_pid_controller_drives_a_hand_started_plant() {
    let run = RunId::new(&format!("py{}", std::process::id())).unwrap();
    let dir = test_dir("python");
    let mut plant = lockstep_plant(&run, &dir, "3")
        .spawn()
        .expect("plant starts");
    let py = python()
        .arg(root().join("examples/python/pd_controller.py"))
        .args(["--run-id", run.as_str(), "--offset-deg", "5"])
        .args(["--tolerance-deg", "0.5", "--timeout-s", "60"])
        .output()
        .expect("python3 runs");
    let plant_status = plant.wait().expect("plant exits");
    let stdout = String::from_utf8_lossy(&py.stdout);
    assert!(
        py.status.success(),
        "python: {stdout} {}",
        String::from_utf8_lossy(&py.stderr)
    );
    assert!(plant_status.success(), "plant exit {plant_status}");
    assert!(stdout.contains("final tick 3000"), "{stdout}");
    // The README's figure: every joint held to 0.0124° of its target (lockstep: the same
    // every run, printed to 4 decimals).
    let err_deg = figure(&stdout, "max joint error ");
    assert!(err_deg <= 0.0124, "max joint error {err_deg} deg");
    // The plant's own account: every torque came (lockstep), no safe stop.
    let s = summary(&dir, "plant");
    assert_eq!(s["extra"]["safe_stop"], false);
    assert_eq!(s["paths"]["torque_round_trip"]["samples"], 3000);
    assert_eq!(s["paths"]["torque_round_trip"]["lost"], 0);
    // `executive clean` removes what the hand-started set left, as the README says.
    common::clean_and_check(run.as_str(), "python client");
}

/// `vfx.Plant.start` on the UR5 in `mode`: the example's PID (the UR5's gains) against the
/// plant it started itself; what it printed, and the plant's summary.
fn ur5_pid(mode: &str, scenario: &Path, tag: &str, extra: &[&str]) -> (String, serde_json::Value) {
    let dir = test_dir(tag);
    let run = format!("{tag}{}", std::process::id());
    let py = python()
        .arg(root().join("examples/python/pd_controller.py"))
        .arg("--scenario")
        .arg(scenario)
        .args([
            "--run-id",
            &run,
            "--mode",
            mode,
            "--duration",
            "3",
            "--arm",
            "ur5",
        ])
        .arg("--run-dir")
        .arg(&dir)
        .args(extra)
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&py.stdout).to_string();
    assert!(
        py.status.success(),
        "{tag}: {stdout} {}",
        String::from_utf8_lossy(&py.stderr)
    );
    assert!(stdout.contains(&format!("run {run},")), "{stdout}");
    // The handle stopped, reaped and cleaned up after itself.
    common::nothing_of_the_run_left(&run, tag);
    (stdout, summary(&dir, "plant"))
}

/// The package drives the UR5 plant in lockstep: every torque answers its tick, the joints
/// end within 0.0139° of their targets (the README's figure; lockstep gives it every run).
#[test]
fn the_python_package_drives_the_ur5_plant_in_lockstep() {
    let scenario = root().join("scenarios/ur5-eye-in-hand.toml");
    let (stdout, s) = ur5_pid("lockstep", &scenario, "pyl", &[]);
    assert!(stdout.contains("final tick 3000"), "{stdout}");
    assert!(stdout.contains("plant exit 0"), "{stdout}");
    let err_deg = figure(&stdout, "max joint error ");
    assert!(err_deg <= 0.0139, "max joint error {err_deg} deg");
    assert_eq!(s["extra"]["safe_stop"], false, "{s}");
    assert_eq!(s["extra"]["mode"], "lockstep");
    assert_eq!(s["paths"]["torque_round_trip"]["samples"], 3000);
    assert_eq!(s["paths"]["torque_round_trip"]["lost"], 0);
}

/// The package drives the UR5 plant in realtime: the run reaches its end and the PID holds
/// the joints to the example's tolerance. The scenario is a tolerant copy (a stalled vCPU
/// must not end the run in the safe stop); the torque round trip and its misses are printed,
/// not judged (timing is `bench`'s business).
#[test]
fn the_python_package_drives_the_ur5_plant_in_realtime() {
    let dir = test_dir("pyrt-scenario");
    let scenario = common::tolerant_copy("ur5-eye-in-hand", &dir);
    let turn = common::one_realtime_run_at_a_time();
    let (stdout, s) = ur5_pid("realtime", &scenario, "pyr", &[]);
    drop(turn);
    assert!(stdout.contains("final tick 3000"), "{stdout}");
    assert!(stdout.contains("safe stop False"), "{stdout}");
    assert!(figure(&stdout, "max joint error ") < 0.5, "{stdout}");
    assert_eq!(s["extra"]["mode"], "realtime");
    let rt = &s["paths"]["torque_round_trip"];
    println!(
        "python client, realtime: torque round trip p50 {} µs, p99 {} µs, max {} µs, {} misses of {} ({})",
        rt["p50_ns"].as_f64().unwrap_or(0.0) / 1e3,
        rt["p99_ns"].as_f64().unwrap_or(0.0) / 1e3,
        rt["max_ns"].as_f64().unwrap_or(0.0) / 1e3,
        rt["misses"],
        rt["samples"],
        stdout.trim()
    );
}

/// STOP from Python in lockstep, in both orders: the example publishes a RunControl STOP on
/// `vfx/run_control` while it answers tick 1000 (`Plant.stop`), before its torque or after it.
/// Before: torque 1000 is not applied and the safe stop begins at state 1001. After: torque 1000
/// is applied, state 1001 goes out as usual and the safe stop begins at 1002. Either way the
/// plant holds the arm for the scenario's 250 ms, publishes its final state and exits 0; the
/// tick depends on the order alone, not on when the plant happened to look (before, a STOP after
/// the torque was taken at 1001 or 1002).
#[test]
fn a_stop_sent_from_python_takes_effect_at_the_tick_its_order_defines() {
    let scenario = root().join("scenarios/ur5-eye-in-hand.toml");
    for (extra, id, first_held) in [
        (&["--stop-at", "1000"][..], "pys", 1001),
        (
            &["--stop-at", "1000", "--stop-after-send"][..],
            "pysa",
            1002,
        ),
    ] {
        let (stdout, s) = ur5_pid("lockstep", &scenario, id, extra);
        let x = &s["extra"];
        assert_eq!(x["safe_stop_cause"], "stop", "{extra:?}: {s}");
        assert_eq!(x["stopped_early"], true, "{extra:?}: {s}");
        assert_eq!(x["stopped_at_tick"], first_held, "{extra:?}: {s}");
        assert_eq!(x["ticks"], first_held + 250, "{extra:?}: {s}");
        assert!(
            stdout.contains(&format!("final tick {}", first_held + 250)),
            "{extra:?}: {stdout}"
        );
        // No tick was counted as a torque that never came.
        assert_eq!(s["paths"]["torque_round_trip"]["lost"], 0, "{extra:?}: {s}");
    }
}

/// The other side: a plant written in Python (`vfx.Controller`, examples/python/replay_plant.py)
/// plays a lockstep recording of the UR5 (its joint states and camera frames, read with the
/// MCAP project's reader) into a fresh observer and controller, and their estimates and torques
/// equal the recorded ones bit for bit; with one gain of K_c changed they differ at tick 0.
#[test]
fn a_python_plant_plays_a_recording_into_the_observer_and_controller() {
    let rec = common::ExecutiveRun::new(
        &root().join("scenarios/ur5-eye-in-hand.toml"),
        "lockstep",
        "pyrec",
    )
    .duration(1.0)
    .output();
    // Exit 1: one second does not converge (not this test's subject); the run itself went
    // through.
    assert_eq!(rec.code, 1, "{}", rec.stderr);
    assert_eq!(
        (&rec.report["ticks"], &rec.report["safe_stop"]),
        (&1001.into(), &false.into()),
        "{}",
        rec.stderr
    );
    let replay = |scenario: Option<&Path>| {
        let mut c = python();
        c.arg(root().join("examples/python/replay_plant.py"))
            .arg(&rec.dir)
            .arg("--out")
            .arg(rec.dir.join("pyreplay"));
        if let Some(s) = scenario {
            c.arg("--scenario").arg(s);
        }
        c.output().expect("python3 runs")
    };
    let same = replay(None);
    let stdout = String::from_utf8_lossy(&same.stdout);
    assert!(
        same.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&same.stderr)
    );
    assert!(
        stdout.contains("1000 ticks compared, frames published 59 of 59, identical"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(rec.dir.join("scenario.toml")).unwrap();
    let from = "k_c = [4.0, 4.0, 4.0, 4.0, 4.0, 4.0]";
    assert!(text.contains(from));
    let changed = rec.dir.join("changed-k_c.toml");
    std::fs::write(
        &changed,
        text.replace(from, "k_c = [4.0, 4.0, 4.0, 4.0, 4.0, 4.5]"),
    )
    .unwrap();
    let other = replay(Some(&changed));
    let stdout = String::from_utf8_lossy(&other.stdout);
    assert_eq!(other.status.code(), Some(1), "{stdout}");
    assert!(
        stdout.contains("first difference at tick 0 in tau"),
        "{stdout}"
    );
}

/// The package's samples (ctypes structures built from the generated contract) have the Rust
/// samples' size, alignment, type name and every field at the offset the run log's schema has
/// for it (`Logged`, written apart from the contract's generator), and its codes are the Rust
/// ones.
#[test]
fn the_python_packages_samples_have_the_rust_layouts() {
    use executive::runlog::Logged;
    use runtime::contract::{
        CONTRACT_VERSION, CameraFrame, Command as Cmd, ControllerMode, ControllerTelemetry,
        GroundTruth, JointState, NodeState, NodeStatus, PoseEstimate, Role, RunControl,
        TorqueCommand, VisionState, flags,
    };
    let script = r#"
import ctypes, json, sys
import vfx as v
out = {}
for name in ["JointState", "TorqueCommand", "CameraFrame", "PoseEstimate", "ControllerTelemetry", "GroundTruth", "RunControl", "NodeStatus"]:
    c = v.contract.SAMPLES[name]
    out[name] = {
        "size": ctypes.sizeof(c),
        "align": ctypes.alignment(c),
        "type_name": c.type_name(),
        "offsets": {f[0].lstrip("_"): getattr(c, f[0]).offset for f in c._fields_},
    }
def code(path):
    x = v
    for part in path.split("."):
        x = getattr(x, part)
    return int(x)
out["codes"] = {k: code(k) for k in sys.argv[1:]}
print(json.dumps(out))
"#;
    // The codes a client sends and reads, by the Python names.
    let mut codes: Vec<(String, u32)> = vec![("CONTRACT_VERSION".into(), CONTRACT_VERSION)];
    let mut add = |of: &str, all: Vec<(&str, u32)>| {
        for (ident, code) in all {
            codes.push((format!("{of}.{ident}"), code));
        }
    };
    add(
        "Command",
        vec![
            ("START", Cmd::Start.code()),
            ("STOP", Cmd::Stop.code()),
            ("RESUME", Cmd::Resume.code()),
        ],
    );
    add(
        "Role",
        vec![
            ("PLANT", Role::Plant.code()),
            ("OBSERVER", Role::Observer.code()),
            ("CONTROLLER", Role::Controller.code()),
        ],
    );
    add(
        "NodeState",
        vec![
            ("READY", NodeState::Ready.code()),
            ("RUNNING", NodeState::Running.code()),
            ("DONE", NodeState::Done.code()),
            ("FAILED", NodeState::Failed.code()),
        ],
    );
    add(
        "ControllerMode",
        vec![
            ("TRACK", ControllerMode::Track.code()),
            ("SINGULAR_HOLD", ControllerMode::SingularHold.code()),
            ("INVALID_INPUT", ControllerMode::InvalidInput.code()),
            ("STALE_HOLD", ControllerMode::StaleHold.code()),
            ("VISION_HOLD", ControllerMode::VisionHold.code()),
            ("LIMIT_HOLD", ControllerMode::LimitHold.code()),
        ],
    );
    add(
        "VisionState",
        vec![
            ("TRACKING", VisionState::Tracking.code()),
            ("LOST", VisionState::Lost.code()),
            ("SETTLING", VisionState::Settling.code()),
        ],
    );
    add(
        "Flags",
        vec![
            ("SAFE_STOP", flags::SAFE_STOP),
            ("TORQUE_SATURATED", flags::TORQUE_SATURATED),
            ("JOINT_LIMIT", flags::JOINT_LIMIT),
            ("TORQUE_REJECTED", flags::TORQUE_REJECTED),
            ("TORQUE_MISSED", flags::TORQUE_MISSED),
            ("FINAL", flags::FINAL),
            ("INTEGRATION_FAILED", flags::INTEGRATION_FAILED),
        ],
    );
    let o = python()
        .args(["-c", script])
        .args(codes.iter().map(|(k, _)| k))
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let py: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    fn rust<T: Logged + iceoryx2::prelude::ZeroCopySend>() -> serde_json::Value {
        let offsets: serde_json::Map<String, serde_json::Value> = T::fields()
            .iter()
            .map(|f| (f.name.to_string(), serde_json::json!(f.offset)))
            .collect();
        serde_json::json!({
            "size": core::mem::size_of::<T>(),
            "align": core::mem::align_of::<T>(),
            // SAFETY: type_name only returns the type's name.
            "type_name": unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() },
            "offsets": offsets,
        })
    }
    for (name, want) in [
        ("JointState", rust::<JointState>()),
        ("TorqueCommand", rust::<TorqueCommand>()),
        ("CameraFrame", rust::<CameraFrame>()),
        ("PoseEstimate", rust::<PoseEstimate>()),
        ("ControllerTelemetry", rust::<ControllerTelemetry>()),
        ("GroundTruth", rust::<GroundTruth>()),
        ("RunControl", rust::<RunControl>()),
        ("NodeStatus", rust::<NodeStatus>()),
    ] {
        assert_eq!(py[name], want, "{name}");
    }
    for (k, v) in codes {
        assert_eq!(py["codes"][&k], serde_json::json!(v), "{k}");
    }
}

/// `--lockstep-wait-s`: a client that stalls for 2 s at tick 500 is taken for gone by a plant
/// told to wait 0.3 s (safe stop, the cause named, the run ended at that tick), and not by one
/// that waits the default 10 s (the run goes to its end).
#[test]
fn the_plants_lockstep_wait_for_a_silent_client_is_a_flag() {
    for (wait, gives_up) in [(Some("0.3"), true), (None, false)] {
        let run = RunId::new(&format!("pw{}{}", std::process::id(), u8::from(gives_up))).unwrap();
        let dir =
            std::env::temp_dir().join(format!("vfx-test-{}-pywait-{gives_up}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut cmd = lockstep_plant(&run, &dir, "1");
        cmd.stderr(std::process::Stdio::piped());
        if let Some(w) = wait {
            cmd.args(["--lockstep-wait-s", w]);
        }
        let plant = cmd.spawn().expect("plant starts");
        let py = python()
            .arg(root().join("examples/python/pd_controller.py"))
            .args(["--run-id", run.as_str(), "--timeout-s", "30"])
            .args(["--pause-at", "500", "--pause-s", "2"])
            .output()
            .expect("python3 runs");
        let out = plant.wait_with_output().expect("plant exits");
        let stderr = String::from_utf8_lossy(&out.stderr);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap())
                .unwrap();
        let stdout = String::from_utf8_lossy(&py.stdout);
        if gives_up {
            assert!(
                stderr.contains("no torque for tick 500 in lockstep"),
                "{stderr}"
            );
            assert_eq!(summary["extra"]["safe_stop"], true, "{summary}");
        } else {
            assert!(out.status.success(), "{stderr}");
            assert!(stdout.contains("final tick 1000"), "{stdout}");
            assert_eq!(summary["extra"]["safe_stop"], false, "{summary}");
        }
        // A hand-started set leaves its files to `executive clean`.
        common::clean_and_check(run.as_str(), "lockstep wait");
    }
    let bad = Command::new(bin("plant"))
        .args([
            "--scenario",
            "x.toml",
            "--run-id",
            "x",
            "--lockstep-wait-s",
            "0",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--lockstep-wait-s"));
}
