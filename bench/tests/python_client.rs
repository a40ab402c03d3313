//! The hardware-in-the-loop contract proven from outside: a Python joint-space PID
//! controller (examples/python, iceoryx2 0.10 from PyPI, ctypes mirrors of the samples) drives
//! the real plant process.

mod common;
use common::bin;

use executive::ipc::RunId;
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

#[test]
fn a_python_pid_controller_drives_the_plant() {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let probe = Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .output()
        .expect("python3 is installed");
    assert!(
        probe.status.success(),
        "the Python package is missing: pip install iceoryx2==0.10.0 ({})",
        String::from_utf8_lossy(&probe.stderr)
    );
    let run = RunId::new(&format!("py{}", std::process::id())).unwrap();
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-python", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut plant = lockstep_plant(&run, &dir, "3")
        .spawn()
        .expect("plant starts");
    let py = Command::new("python3")
        .arg(root.join("examples/python/pd_controller.py"))
        .args([
            "--run-id",
            run.as_str(),
            "--offset-deg",
            "5",
            "--tolerance-deg",
            "0.5",
            "--timeout-s",
            "60",
        ])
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
    let err_deg: f64 = stdout
        .split("max joint error ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no final error in {stdout}"));
    assert!(err_deg <= 0.0124, "max joint error {err_deg} deg");
    // The plant's own account: every torque came (lockstep), no safe stop.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap()).unwrap();
    assert_eq!(summary["extra"]["safe_stop"], false);
    assert_eq!(summary["paths"]["torque_round_trip"]["samples"], 3000);
    assert_eq!(summary["paths"]["torque_round_trip"]["lost"], 0);
    // `executive clean` removes what the hand-started set left, as the README says.
    let clean = Command::new(bin("executive"))
        .args(["clean", "--run-id", run.as_str()])
        .output()
        .unwrap();
    assert!(clean.status.success(), "{clean:?}");
    common::nothing_of_the_run_left(run.as_str(), "python client");
}

/// The Python mirrors (`examples/python/vfx_samples.py`, ctypes) have the Rust samples'
/// size, alignment, type name and every field at the Rust offset.
#[test]
fn the_python_mirrors_have_the_rust_layouts() {
    use executive::contract::{
        CONTRACT_VERSION, CameraFrame, Command as Cmd, JointState, NodeState, NodeStatus, Role,
        RunControl, TorqueCommand, flags,
    };
    use executive::runlog::Logged;
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let script = r#"
import ctypes, json, sys
sys.path.insert(0, sys.argv[1])
import vfx_samples as v
out = {}
for name in ["JointState", "TorqueCommand", "CameraFrame", "RunControl", "NodeStatus"]:
    c = getattr(v, name)
    out[name] = {
        "size": ctypes.sizeof(c),
        "align": ctypes.alignment(c),
        "type_name": c.type_name(),
        "offsets": {f[0].lstrip("_"): getattr(c, f[0]).offset for f in c._fields_},
    }
out["codes"] = {k: getattr(v, k) for k in sys.argv[2:]}
print(json.dumps(out))
"#;
    // The codes a client sends and reads, by the Python names.
    let codes: Vec<(&str, u32)> = vec![
        ("CONTRACT_VERSION", CONTRACT_VERSION),
        ("START", Cmd::Start.code()),
        ("STOP", Cmd::Stop.code()),
        ("RESUME", Cmd::Resume.code()),
        ("PLANT", Role::Plant.code()),
        ("OBSERVER", Role::Observer.code()),
        ("CONTROLLER", Role::Controller.code()),
        ("READY", NodeState::Ready.code()),
        ("RUNNING", NodeState::Running.code()),
        ("DONE", NodeState::Done.code()),
        ("FAILED", NodeState::Failed.code()),
        ("SAFE_STOP", flags::SAFE_STOP),
        ("TORQUE_SATURATED", flags::TORQUE_SATURATED),
        ("JOINT_LIMIT", flags::JOINT_LIMIT),
        ("TORQUE_REJECTED", flags::TORQUE_REJECTED),
        ("TORQUE_MISSED", flags::TORQUE_MISSED),
        ("FINAL", flags::FINAL),
        ("INTEGRATION_FAILED", flags::INTEGRATION_FAILED),
    ];
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(root.join("examples/python"))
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
        ("RunControl", rust::<RunControl>()),
        ("NodeStatus", rust::<NodeStatus>()),
    ] {
        assert_eq!(py[name], want, "{name}");
    }
    for (k, v) in codes {
        assert_eq!(py["codes"][k], serde_json::json!(v), "{k}");
    }
}

/// `--lockstep-wait-s`: a client that stalls for 2 s at tick 500 is taken for gone by a plant
/// told to wait 0.3 s (safe stop, the cause named, the run ended at that tick), and not by one
/// that waits the default 10 s (the run goes to its end).
#[test]
fn the_plants_lockstep_wait_for_a_silent_client_is_a_flag() {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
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
        let py = Command::new("python3")
            .arg(root.join("examples/python/pd_controller.py"))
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
