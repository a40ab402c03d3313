//! One test per injected fault, through the real processes: the reaction, the report's fault
//! list and flags, no NaN in the recorded state, nothing left behind. Lockstep where the fault
//! can be placed deterministically, realtime otherwise.

mod common;
use common::bin;

use executive::ipc::RunId;
use std::path::PathBuf;
use std::process::Command;

struct Run {
    code: i32,
    report: serde_json::Value,
    csv: String,
    stderr: String,
}

fn run(mode: &str, duration: f64, faults: &[&str], tag: &str) -> Run {
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-fault-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run_id = format!("f{}_{tag}", std::process::id() % 100_000);
    let scenario = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/puma-eye-in-hand.toml"
    ));
    let mut cmd = Command::new(bin("executive"));
    cmd.arg("run").arg(&scenario).args([
        "--mode",
        mode,
        "--quiet",
        "--run-id",
        &run_id,
        "--duration",
        &duration.to_string(),
    ]);
    for f in faults {
        cmd.args(["--fault", f]);
    }
    let out = cmd.arg("--out").arg(&dir).output().unwrap();
    let report = std::fs::read_to_string(dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap_or_default();
    let r = Run {
        code: out.status.code().unwrap_or(-1),
        report,
        csv,
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    };
    // Nothing of the run is left: no process, no iceoryx2 file.
    let id = RunId::new(&run_id).unwrap();
    assert!(
        id.leftover_files().is_empty(),
        "{tag}: files left {:?}",
        id.leftover_files()
    );
    assert_eq!(
        r.report["leftover_iceoryx2_files"],
        serde_json::json!([]),
        "{tag}"
    );
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        if let Ok(c) = std::fs::read(entry.path().join("cmdline")) {
            let ours = c.split(|b| *b == 0).any(|a| a == run_id.as_bytes());
            assert!(!ours, "{tag}: a process of the run is still there");
        }
    }
    r
}

/// Every joint angle and rate in the recorded trajectory is finite.
fn no_nan_in_state(r: &Run) {
    let mut lines = r.csv.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let cols: Vec<usize> = head
        .iter()
        .enumerate()
        .filter(|(_, h)| h.starts_with('q'))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(cols.len(), 12, "q1..q6, qd1..qd6");
    let mut n = 0;
    for line in lines {
        let v: Vec<&str> = line.split(',').collect();
        for &c in &cols {
            let x: f64 = v[c].parse().unwrap();
            assert!(x.is_finite(), "non-finite state in {line}");
        }
        n += 1;
    }
    assert!(n > 100, "{n} rows");
}

fn faults(r: &Run) -> Vec<String> {
    r.report["faults"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| f.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_frame_with_nan_features_is_rejected_and_counted() {
    let r = run("lockstep", 1.5, &["nan-frame@0.5"], "nan");
    assert_eq!(r.report["camera"]["rejected"], 1, "{}", r.stderr);
    assert_eq!(r.report["processes"]["observer"]["exit"], 0);
    assert_eq!(r.report["safe_stop"], false);
    no_nan_in_state(&r);
}

#[test]
fn a_burst_of_outliers_is_rejected_by_the_residual_check() {
    // 0.2 s of 60 Hz frames with every feature 40 px off.
    let r = run("lockstep", 1.5, &["outliers@0.5:0.2"], "outl");
    let rejected = r.report["camera"]["rejected"].as_u64().unwrap();
    assert!(
        (11..=13).contains(&rejected),
        "{rejected} frames rejected: {}",
        r.stderr
    );
    assert_eq!(r.report["safe_stop"], false);
    no_nan_in_state(&r);
}

#[test]
fn dropped_frames_leave_the_estimate_running_on_the_motion_model() {
    let r = run("lockstep", 1.5, &["drop-frames@0.5:0.3"], "drop");
    let published = r.report["recording"]["camera_frame"]["recorded"]
        .as_u64()
        .unwrap();
    // 90 frames in 1.5 s at 60 Hz, 18 of them lost.
    assert!((70..=74).contains(&published), "{published} frames");
    assert_eq!(r.report["camera"]["rejected"], 0);
    assert_eq!(r.report["processes"]["controller"]["exit"], 0);
    no_nan_in_state(&r);
}

#[test]
fn a_nan_torque_puts_the_plant_in_its_safe_stop_and_fails_the_run() {
    let r = run("lockstep", 1.5, &["nan-torque@0.5"], "nant");
    assert_eq!(r.report["safe_stop"], true, "{}", r.stderr);
    assert_eq!(r.code, 1);
    assert!(
        r.stderr.contains("non-finite torque for tick 500"),
        "{}",
        r.stderr
    );
    no_nan_in_state(&r);
}

#[test]
fn late_torques_lead_to_the_safe_stop_after_the_budget_of_consecutive_misses() {
    let r = run("realtime", 2.0, &["late-torque@0.5:40"], "late");
    let misses = r.report["deadlines"]["torque_round_trip"]["misses"]
        .as_u64()
        .unwrap();
    assert!(misses >= 20, "{misses} misses");
    assert_eq!(r.report["safe_stop"], true, "{}", r.stderr);
    assert!(
        r.stderr.contains("consecutive torque misses"),
        "{}",
        r.stderr
    );
    assert_eq!(r.code, 1);
    no_nan_in_state(&r);
}

#[test]
fn killing_the_controller_stops_the_rest_in_order() {
    let r = run("realtime", 3.0, &["kill@1:controller"], "kill");
    let f = faults(&r);
    assert!(
        f.iter()
            .any(|x| x.contains("injected: SIGKILL to controller")),
        "{f:?}"
    );
    assert!(
        f.iter()
            .any(|x| x.starts_with("controller was killed by signal 9")),
        "{f:?}"
    );
    assert_eq!(r.report["processes"]["controller"]["exit"], -9);
    assert_eq!(
        r.report["processes"]["plant"]["exit"]
            .as_i64()
            .map(|c| c <= 1),
        Some(true),
        "{}",
        r.report["processes"]
    );
    assert_eq!(r.report["passed"], false);
    assert_eq!(r.code, 1);
    no_nan_in_state(&r);
}

#[test]
fn a_stalled_observer_makes_the_controller_hold_and_resume() {
    let r = run("realtime", 3.0, &["stall@1:observer:0.5"], "stall");
    let f = faults(&r);
    assert!(
        f.iter()
            .any(|x| x.contains("observer missed its heartbeats")),
        "{f:?}"
    );
    assert!(
        f.iter().any(|x| x.contains("observer heartbeat back")),
        "{f:?}"
    );
    let holds = r.report["controller_hold_ticks"].as_u64().unwrap();
    assert!(holds >= 400, "{holds} hold ticks for a 0.5 s stall");
    // Back to tracking once estimates flow again: the last rows are mode 0.
    let last = r.csv.lines().last().unwrap();
    let head: Vec<&str> = r.csv.lines().next().unwrap().split(',').collect();
    let mode = head.iter().position(|h| *h == "mode").unwrap();
    assert_eq!(last.split(',').nth(mode), Some("0"), "{last}");
    no_nan_in_state(&r);
}

#[test]
fn another_unix_user_cannot_join_a_run_or_publish_on_its_torque_topic() {
    use std::os::unix::fs::PermissionsExt;
    let run_id = format!("u{}", std::process::id() % 100_000);
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-otheruser", std::process::id()));
    let scenario = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/puma-eye-in-hand.toml"
    ));
    let mut exec = Command::new(bin("executive"))
        .arg("run")
        .arg(&scenario)
        .args(["--duration", "3", "--quiet", "--run-id", &run_id])
        .arg("--out")
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1200));
    // Every shared-memory segment and socket of the run is the owner's alone.
    let prefix = RunId::new(&run_id).unwrap().prefix();
    let mut checked = 0;
    for entry in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix) {
            let mode = entry.metadata().unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{:?} has mode {mode:o}", entry.file_name());
            checked += 1;
        }
    }
    assert!(checked > 5, "{checked} segments of the run found");
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc_geteuid() } == 0 {
        // A controller started as `nobody` with the run's id cannot even create its node.
        let out = Command::new("runuser")
            .args(["-u", "nobody", "--"])
            .arg(bin("controller"))
            .arg("--scenario")
            .arg(&scenario)
            .args(["--run-id", &run_id, "--mode", "realtime"])
            .current_dir("/tmp")
            .output()
            .expect("runuser exists");
        assert_eq!(
            out.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("creating the node"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    } else {
        eprintln!(
            "not root: the other-user half of this test needs runuser; the modes were checked"
        );
    }
    exec.wait().unwrap();
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    for p in ["plant", "observer", "controller"] {
        assert_eq!(
            report["processes"][p]["exit"], 0,
            "{p}: the run must be undisturbed"
        );
    }
}

unsafe extern "C" {
    #[link_name = "geteuid"]
    fn libc_geteuid() -> u32;
}
