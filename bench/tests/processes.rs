//! The real binaries started as processes by the `executive`: lockstep runs reproduce the
//! in-process run bit for bit, a realtime run converges and writes a complete report, two runs
//! at once do not interfere, and nothing of a run is left behind.

mod common;
use common::bin;

use bench::sim;
use runtime::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(format!(
        "{}/../scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
}

use common::tmp;

/// The in-process run's trajectory.csv, written by the same report code.
fn in_process_csv(name: &str, duration: Option<f64>) -> String {
    in_process_csv_of(&scenario_path(name), name, duration)
}

use common::in_process_csv_of;

type Outcome = common::Finished;

fn executive_run(name: &str, mode: &str, duration: Option<f64>, tag: &str) -> Outcome {
    executive_run_path(&scenario_path(name), mode, duration, tag)
}

fn executive_run_path(scenario: &Path, mode: &str, duration: Option<f64>, tag: &str) -> Outcome {
    let run = common::ExecutiveRun::new(scenario, mode, tag);
    match duration {
        Some(d) => run.duration(d),
        None => run,
    }
    .output()
}

/// No process of the run still exists and no iceoryx2 file of the run remains.
fn nothing_left(o: &Outcome) {
    o.nothing_left("");
}

fn lockstep_equals_in_process(name: &str) {
    let expected = in_process_csv(name, None);
    for attempt in 0..2 {
        let o = executive_run(name, "lockstep", None, &format!("{name}-ls{attempt}"));
        assert_eq!(o.code, 0, "exit code {}: {}", o.code, o.stderr);
        let got = std::fs::read_to_string(o.dir.join("trajectory.csv")).unwrap();
        assert!(
            got == expected,
            "attempt {attempt}: the lockstep trajectory differs from the in-process one"
        );
        for p in ["plant", "observer", "controller"] {
            assert_eq!(o.report["processes"][p]["exit"], 0, "{p}");
            // Lockstep's policy (a woken process does not preempt the one handing on).
            let rt = &o.report["nodes"][p]["realtime"];
            assert_eq!(rt["batch"], true, "{p}: {rt}");
        }
        nothing_left(&o);
    }
}

#[test]
fn lockstep_paper_ideal_is_the_in_process_run_bit_for_bit_twice() {
    lockstep_equals_in_process("paper-ideal");
}

#[test]
fn lockstep_puma_eye_in_hand_is_the_in_process_run_bit_for_bit_twice() {
    lockstep_equals_in_process("puma-eye-in-hand");
}

#[test]
fn lockstep_ur5_and_panda_from_their_urdfs_are_the_in_process_runs_bit_for_bit_twice() {
    lockstep_equals_in_process("ur5-eye-in-hand");
    lockstep_equals_in_process("panda-eye-in-hand");
}

#[test]
fn lockstep_puma_heavy_payload_with_adaptation_is_the_in_process_run_bit_for_bit_twice() {
    lockstep_equals_in_process("puma-heavy-payload");
    // ... and its parameter check, from the controller's last θ̂ in its telemetry, is the
    // in-process one.
    let s = Scenario::load(&scenario_path("puma-heavy-payload")).unwrap();
    let r = sim::run(&s);
    let (_, sum) = sim::analyse(&s, &r);
    let o = executive_run("puma-heavy-payload", "lockstep", None, "heavy-params");
    assert_eq!(
        o.report["parameters"], sum.json["parameters"],
        "{}",
        o.stderr
    );
    assert_eq!(o.report["parameters"]["adaptation"], true);
    // The run log has θ̂ in every telemetry sample, and the recorder's distance of it to θ
    // on /controller/theta_distance: the last ones are the in-process run's at that tick.
    let log = common::check_mcap(&o.dir.join("run.mcap"));
    let last = &log["channels"]["/vfx/controller_telemetry"]["last"];
    let k = last["seq"].as_u64().unwrap() as usize;
    let theta_hat = r.telemetry[k].theta_hat;
    let json: Vec<f64> = theta_hat.iter().copied().collect();
    assert_eq!(last["theta_hat"], serde_json::json!(json), "tick {k}");
    let truth = s.arm.as_ref().unwrap().truth.dynamics.theta();
    let d = model::robot::distances(theta_hat.as_slice(), &truth);
    let derived = &log["derived"]["/controller/theta_distance"]["last"];
    assert_eq!(derived["seq"], k, "{derived}");
    let named: Vec<f64> = model::robot::PARAM_GROUPS
        .iter()
        .map(|g| derived[g].as_f64().unwrap_or(f64::NAN))
        .collect();
    assert_eq!(named, d, "tick {k}: {derived}");
    assert!(d[0] > 0.0, "{d:?}");
}

#[test]
fn lockstep_puma_heavy_payload_without_adaptation_is_the_in_process_run_and_names_the_bound() {
    let dir = tmp("heavy-off");
    let text = std::fs::read_to_string(scenario_path("puma-heavy-payload")).unwrap();
    let off = dir.join("puma-heavy-payload-off.toml");
    std::fs::write(&off, text.replace("enabled = true", "enabled = false")).unwrap();
    let expected = in_process_csv_of(&off, "heavy-off", None);
    let o = executive_run_path(&off, "lockstep", None, "heavy-off-ls");
    let got = std::fs::read_to_string(o.dir.join("trajectory.csv")).unwrap();
    assert!(
        got == expected,
        "the lockstep trajectory differs from the in-process one"
    );
    // Not converged (the bound is wrong), and the report says so, as in-process.
    assert_eq!(o.report["converged"], false);
    assert_ne!(o.code, 0);
    let p = &o.report["parameters"];
    assert_eq!(p["within_rho"], false, "{p}");
    assert_eq!(p["adaptation"], false, "{p}");
    assert_eq!(p["groups"][0]["worst_at"], "joint 6 m", "{p}");
    for proc in ["plant", "observer", "controller"] {
        assert_eq!(o.report["processes"][proc]["exit"], 0, "{proc}");
    }
    nothing_left(&o);
}

#[test]
fn a_realtime_run_converges_and_writes_a_complete_report() {
    // A copy of paper-ideal that tolerates VM stalls (see `tolerant_copy`).
    let path = common::tolerant_copy("paper-ideal", &tmp("rt-scenario"));
    let o = executive_run_path(&path, "realtime", Some(5.0), "rt");
    let r = &o.report;
    assert!(r.is_object(), "no report: {}", o.stderr);
    // report.json has the shape its types give it, and its verdict is the exit code's.
    let typed: executive::report::schema::SupervisedReport =
        serde_json::from_value(r.clone()).expect("report.json reads back into its types");
    assert_eq!(typed.passed, o.code == 0, "{}", o.stderr);
    assert_eq!(typed.run.ticks, r["ticks"].as_u64().unwrap());
    for f in [
        "report.json",
        "report.txt",
        "trajectory.csv",
        "errors.svg",
        "uub.svg",
        "commands.svg",
        "features.svg",
    ] {
        assert!(o.dir.join(f).exists(), "{f} missing");
    }
    // Every path of every process has its .hgrm, and it holds exactly the samples the
    // report counts.
    use runtime::monitor::PathId;
    for path in PathId::ALL {
        let node = match path {
            PathId::TorqueRoundTrip
            | PathId::WarmupTorqueRoundTrip
            | PathId::PlantWakeupLateness
            | PathId::PlantStep => "plant",
            PathId::VisionCaptureToEstimate | PathId::ObserverInputAge | PathId::ObserverStep => {
                "observer"
            }
            PathId::StateToTorquePublished
            | PathId::ControllerEstimateWait
            | PathId::ControllerStep => "controller",
        };
        let hgrm = format!("{node}.{}.hgrm", path.name());
        let text =
            std::fs::read_to_string(o.dir.join(&hgrm)).unwrap_or_else(|e| panic!("{hgrm}: {e}"));
        let rows = runtime::monitor::parse_hgrm(&text);
        let samples = r["deadlines"][path.name()]["samples"].as_u64().unwrap();
        assert!(samples > 0, "{hgrm}: no samples");
        assert_eq!(rows.last().map(|x| x.2), Some(samples), "{hgrm}");
    }
    // The tolerant copy's budget holds whatever this VM does: the run passes.
    assert_eq!(o.code, 0, "{}", o.stderr);
    for key in [
        "scenario",
        "mode",
        "duration_s",
        "ticks",
        "camera_frames",
        "final",
        "uub",
        "deadlines",
        "safe_stop",
        "faults",
        "processes",
    ] {
        assert!(!r[key].is_null(), "report.json lacks {key}");
    }
    for path in ["torque_round_trip", "vision_capture_to_estimate"] {
        for k in [
            "deadline_ns",
            "samples",
            "misses",
            "p50_ns",
            "p90_ns",
            "p99_ns",
            "p999_ns",
            "max_ns",
        ] {
            assert!(r["deadlines"][path][k].is_number(), "deadlines.{path}.{k}");
        }
    }
    assert_eq!(r["mode"], "realtime");
    // Every plant tick recorded; under load the observer and controller may skip the very
    // first states (a late first wake-up), which then have no row yet.
    let rec = &r["recording"];
    assert_eq!(rec["ticks_without_plant_sample"], 0, "{rec}");
    // (How late the first answer comes is the machine's: its misses are counted below.)
    let warmup = runtime::scenario::Scenario::load(&path)
        .unwrap()
        .warmup_ticks();
    let before = rec["ticks_before_the_first_answer"].as_u64().unwrap();
    assert_eq!(r["ticks"].as_u64().unwrap() + before, 5001, "{rec}");
    // Past the warm-up every tick is a torque timed or a torque lost (misses on a shared VM
    // are possible and are reported; the run still has to converge).
    let rt = &r["deadlines"]["torque_round_trip"];
    let answered = rt["samples"].as_u64().unwrap() + rt["lost"].as_u64().unwrap();
    assert_eq!(answered, 5000 - warmup, "{rt}");
    assert!(
        r["converged"].as_bool().unwrap(),
        "final {}: {}",
        r["final"],
        o.stderr
    );
    nothing_left(&o);
}

#[test]
fn a_run_id_that_is_live_is_refused() {
    let _turn = common::one_realtime_run_at_a_time();
    let dir = tmp("dup");
    let run_id = format!("d{}", std::process::id() % 1_000_000);
    let first = common::Started::spawn(
        Command::new(bin("executive"))
            .arg("run")
            .arg(scenario_path("puma-eye-in-hand"))
            .args(["--mode", "realtime", "--quiet", "--duration", "3"])
            .args(["--run-id", &run_id])
            .arg("--out")
            .arg(dir.join("a"))
            .stdout(std::process::Stdio::null()),
    );
    let second = Command::new(bin("executive"))
        .arg("run")
        .arg(scenario_path("puma-eye-in-hand"))
        .args(["--mode", "realtime", "--quiet", "--duration", "3"])
        .args(["--run-id", &run_id])
        .arg("--out")
        .arg(dir.join("b"))
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(2));
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains(&format!("--run-id {run_id}: that run is live")),
        "{err}"
    );
    assert!(!dir.join("b").join("report.json").exists());
    first.wait();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("a/report.json")).unwrap()).unwrap();
    // The first run was not touched: every sample accounted for, one publisher each.
    for (topic, row) in r["recording"].as_object().unwrap() {
        if row.is_object() {
            assert_eq!(row["lost"], 0, "{topic}: {row}");
            assert_eq!(row["publisher_restarts"], 0, "{topic}: {row}");
        }
    }
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    let expected = in_process_csv("paper-ideal", Some(1.5));
    let a = std::thread::spawn(|| executive_run("paper-ideal", "lockstep", Some(1.5), "par-a"));
    let b = std::thread::spawn(|| executive_run("paper-ideal", "lockstep", Some(1.5), "par-b"));
    for o in [a.join().unwrap(), b.join().unwrap()] {
        let got = std::fs::read_to_string(o.dir.join("trajectory.csv")).unwrap_or_default();
        assert!(
            got == expected,
            "a concurrent run differs from the in-process run: {}",
            o.stderr
        );
        nothing_left(&o);
    }
}

#[test]
fn check_names_a_urdf_arm_its_file_and_its_joints() {
    let out = Command::new(bin("executive"))
        .arg("check")
        .arg(scenario_path("panda-eye-in-hand"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("robot: panda, 7 joints from "), "{text}");
    assert!(
        text.contains("robots/panda.urdf (panda_link0 to panda_link8): panda_joint1,"),
        "{text}"
    );
}

/// Where the camera starts and where the target is seen: at the goal the planar target lies at
/// g_d's depth (0.4 m in the shipped file) with every point in the image, and `--views` writes
/// the points of both views, the image border around them, as SVG.
#[test]
fn check_says_where_the_target_is_seen_and_draws_both_views() {
    let dir = tmp("views");
    let svg = dir.join("views.svg");
    let out = Command::new(bin("executive"))
        .arg("check")
        .arg(scenario_path("puma-eye-in-hand"))
        .arg("--views")
        .arg(&svg)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    let s = runtime::scenario::Scenario::load(&scenario_path("puma-eye-in-hand")).unwrap();
    let c = s.initial_camera.p;
    assert!(
        text.contains(&format!(
            "camera at the start: at [{:.3}, {:.3}, {:.3}] m in the world",
            c.x, c.y, c.z
        )),
        "{text}"
    );
    let z = s.goal.p.z;
    assert!(
        text.contains(&format!(
            "target at the goal: {z:.3} to {z:.3} m in front, 5 of 5 points in the image"
        )),
        "{text}"
    );
    assert!(
        text.contains("target at the start: ") && text.contains("5 of 5 points"),
        "{text}"
    );
    let picture = std::fs::read_to_string(&svg).unwrap();
    for label in ["image border", "target at the start", "target at the goal"] {
        assert!(picture.contains(label), "{label} not in the picture");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn check_prints_the_plan_and_refuses_a_bad_file() {
    let out = Command::new(bin("executive"))
        .arg("check")
        .arg(scenario_path("puma-eye-in-hand"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("60 Hz") && text.contains("omega"), "{text}");
    let dir = tmp("bad");
    let bad = dir.join("bad.toml");
    let good = std::fs::read_to_string(scenario_path("puma-eye-in-hand")).unwrap();
    std::fs::write(&bad, good.replace("rate_hz = 60.0", "rate_hz = -60.0")).unwrap();
    let out = Command::new(bin("executive"))
        .arg("check")
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`camera.rate_hz`"));

    // The parameters against the bounds, and the update, before any run.
    let heavy = Command::new(bin("executive"))
        .arg("check")
        .arg(scenario_path("puma-heavy-payload"))
        .output()
        .unwrap();
    let heavy = String::from_utf8_lossy(&heavy.stdout);
    for line in [
        "adaptation: on, gamma mass 100, first moments 10, inertia 1",
        "parameters: the true theta is OUTSIDE theta0 +- rho; inside the adaptation's box",
    ] {
        assert!(heavy.contains(line), "`{line}` not in:\n{heavy}");
    }
    assert!(
        text.contains("parameters: the true theta is inside theta0 +- rho\n"),
        "{text}"
    );
    // The faults in the file and the supervision policy, as given (not the defaults).
    let with = dir.join("with-faults.toml");
    let text = format!(
        "{good}\n[supervision]\non_failure = \"restart\"\nmax_restarts = 2\nheartbeat_timeout_ms = 400\n\
         hung_after_ms = 900\nstop_hold_ms = 100\n\n\
         [[faults]]\nkind = \"kill\"\nat_s = 2.0\nprocess = \"observer\"\n\n\
         [[faults]]\nkind = \"stall\"\nat_s = 3.5\nprocess = \"controller\"\nduration_s = 0.5\n\n\
         [[faults]]\nkind = \"nan-torque\"\nat_s = 1.25\n"
    );
    std::fs::write(&with, text).unwrap();
    let out = Command::new(bin("executive"))
        .arg("check")
        .arg(&with)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for line in [
        "supervision: on failure restart, at most 2 restarts, heartbeat timeout 400 ms, hung after 900 ms, stop hold 100 ms",
        "fault: kill at 2 s (tick 2000): SIGKILL to observer",
        "fault: stall at 3.5 s (tick 3500): controller stopped for 0.5 s",
        "fault: nan-torque at 1.25 s (tick 1250)",
    ] {
        assert!(text.contains(line), "`{line}` not in:\n{text}");
    }
}

/// A folder with the executive, the plant and the observer of this build and, as `controller`,
/// a Python stand-in (tests/fixtures/stand_in_controller.py): the executive starts the
/// processes next to itself.
fn binaries_with_stand_in_controller(tag: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(tag);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["executive", "plant", "observer"] {
        std::fs::hard_link(bin(name), dir.join(name)).unwrap();
    }
    let fake = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/stand_in_controller.py");
    std::os::unix::fs::symlink(&fake, dir.join("controller")).unwrap();
    dir
}

/// A process whose samples have the right layouts and type names but whose status reports
/// another contract version (the stand-in controller) is refused: the run stops in order
/// before START (the stand-in gets the STOP and exits by itself), the error names the process
/// and both versions, and nothing of the run is left. The same stand-in reporting ours is let
/// through to START, so it is the version the executive refuses, not the stand-in.
#[test]
fn a_process_that_reports_another_contract_version_is_refused() {
    let dir = binaries_with_stand_in_controller("other-contract");
    let ours = runtime::contract::CONTRACT_VERSION;
    for (version, tag) in [(ours - 1, "contract-other"), (ours, "contract-ours")] {
        let refusal = format!(
            "controller speaks contract v{}, this executive v{ours}",
            ours - 1
        );
        let o = common::ExecutiveRun::new(&scenario_path("puma-eye-in-hand"), "lockstep", tag)
            .executive(&dir.join("executive"))
            .env("VFX_FAKE_CONTRACT", &version.to_string())
            .duration(0.5)
            .output();
        assert_ne!(o.code, 0, "{tag}: {}", o.stderr);
        let refused = o.stderr.contains(&refusal);
        assert_eq!(refused, version != ours, "{tag}: {}", o.stderr);
        if version != ours {
            assert!(
                !o.stderr.contains("started:"),
                "{tag}: the run started: {}",
                o.stderr
            );
            assert!(
                o.stderr.contains("stand_in_controller: STOP after"),
                "{tag}: the stand-in never got the STOP: {}",
                o.stderr
            );
        } else {
            assert!(o.stderr.contains("started:"), "{tag}: {}", o.stderr);
        }
        common::nothing_of_the_run_left(&o.run_id, tag);
    }
}

/// After the user's STOP: a process that ignores it and SIGTERM (the stand-in controller,
/// stubborn) gets SIGTERM once the plant's final state is 3 s old, then SIGKILL; a process
/// that joins the run after the STOP (a real observer started by hand with `--rejoin`) reads
/// the STOP from the control topic's history and stops; the others stop in order. The
/// order and the outcomes are asserted, not how long each step took.
#[test]
fn after_a_stop_a_late_joiner_stops_and_a_process_that_ignores_it_is_killed() {
    use std::io::BufRead;
    let dir = binaries_with_stand_in_controller("stubborn");
    let out = tmp("stubborn-out");
    let run_id = format!("s{}", std::process::id() % 100_000);
    let mut exec = Command::new(dir.join("executive"))
        .arg("run")
        .arg(scenario_path("puma-eye-in-hand"))
        .args([
            "--mode",
            "lockstep",
            "--quiet",
            "--duration",
            "30",
            "--run-id",
            &run_id,
        ])
        .arg("--out")
        .arg(&out)
        .env(
            "VFX_FAKE_CONTRACT",
            runtime::contract::CONTRACT_VERSION.to_string(),
        )
        .env("VFX_FAKE_STUBBORN", "1")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(exec.stderr.take().unwrap()).lines();
    let mut seen = vec![];
    // Up to the run's start, and the plant waiting for its first torque.
    for l in lines.by_ref() {
        let l = l.unwrap();
        let started = l.contains("started:");
        seen.push(l);
        if started {
            break;
        }
    }
    assert!(seen.iter().any(|l| l.contains("started:")), "{seen:?}");
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(exec.id() as i32, libc::SIGINT) };
    for l in lines.by_ref() {
        let l = l.unwrap();
        let ignored = l.contains("STOP after") && l.contains("ignored");
        seen.push(l);
        if ignored {
            break;
        }
    }
    assert!(seen.iter().any(|l| l.contains("ignored")), "{seen:?}");
    // The run is still there (the stand-in keeps it alive): join it now.
    let joiner_dir = tmp("stubborn-joiner");
    let joiner = Command::new(bin("observer"))
        .arg("--scenario")
        .arg(out.join("scenario.toml"))
        .args(["--run-id", &run_id, "--mode", "lockstep", "--rejoin"])
        .arg("--run-dir")
        .arg(&joiner_dir)
        .output()
        .unwrap();
    let joiner_err = String::from_utf8_lossy(&joiner.stderr);
    assert_eq!(
        joiner.status.code(),
        Some(0),
        "the late observer: {joiner_err}"
    );
    seen.extend(lines.map(Result::unwrap));
    let status = exec.wait().unwrap();
    assert_eq!(status.code(), Some(1), "{seen:#?}");
    let r = common::read_report(&out);
    let faults: Vec<&str> = r["faults"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    let at = |what: &str| {
        faults
            .iter()
            .position(|f| f.contains(what))
            .unwrap_or_else(|| panic!("`{what}` not in {faults:#?}"))
    };
    assert!(at("stopped by the user") < at("a process did not exit within 3 s of the final state"));
    // SIGTERM was ignored: SIGKILL ended it.
    assert_eq!(
        r["processes"]["controller"]["exit"], -9,
        "{}",
        r["processes"]
    );
    for p in ["plant", "observer"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", r["processes"]);
    }
    assert_eq!(
        r["nodes"]["plant"]["safe_stop_cause"], "stop",
        "{}",
        r["nodes"]
    );
    common::nothing_of_the_run_left(&run_id, "stubborn");
}

/// SIGINT to `child` once run `run_id` has published joint state `tick`: the run is under
/// way, whatever the machine's speed.
fn sigint_at_tick(
    child: &mut std::process::Child,
    run_id: &str,
    tick: u64,
) -> std::process::ExitStatus {
    common::wait_for_tick(
        run_id,
        tick,
        std::time::Duration::from_secs(60),
        "before SIGINT",
    );
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, 2) };
    child.wait().unwrap()
}

#[test]
fn ctrl_c_stops_a_realtime_run_in_order_and_leaves_nothing() {
    let _turn = common::one_realtime_run_at_a_time();
    let dir = tmp("sigint");
    let run_id = format!("c{}", std::process::id());
    // Every process must exit 0: a VM stall must not put the plant in its own safe stop first.
    let scenario = common::tolerant_copy("puma-eye-in-hand", &dir);
    let mut child = Command::new(bin("executive"))
        .arg("run")
        .arg(&scenario)
        .args([
            "--mode",
            "realtime",
            "--quiet",
            "--duration",
            "30",
            "--run-id",
            &run_id,
        ])
        .arg("--out")
        .arg(&dir)
        .spawn()
        .unwrap();
    let status = sigint_at_tick(&mut child, &run_id, 600);
    // Stopped by the user: a report, but not a pass.
    assert_eq!(status.code(), Some(1));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert!(
        r["faults"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f.as_str().unwrap().contains("stopped by the user")),
        "{}",
        r["faults"]
    );
    assert!(r["ticks"].as_u64().unwrap() > 500, "the run was under way");
    // In order: the plant took the STOP into its safe stop and held the robot there for
    // stop_hold_ms (250 ticks) before its final state; the controller answered nothing after
    // the tick the STOP reached the plant (bar the one it may have been computing).
    let plant = &r["nodes"]["plant"];
    let stopped = plant["stopped_at_tick"].as_u64().expect("a STOP tick");
    assert_eq!(plant["safe_stop_cause"], "stop", "{plant}");
    assert_eq!(plant["ticks"].as_u64().unwrap(), stopped + 250, "{plant}");
    let ctrl_last = r["nodes"]["controller"]["last_tick"].as_u64().unwrap();
    assert!(
        ctrl_last <= stopped + 1,
        "controller answered tick {ctrl_last}, STOP at {stopped}"
    );
    for p in ["plant", "observer", "controller"] {
        assert_eq!(
            r["processes"][p]["exit"], 0,
            "{p} did not stop cleanly: {}",
            r["processes"]
        );
    }
    assert_eq!(r["leftover_iceoryx2_files"], serde_json::json!([]));
    common::nothing_of_the_run_left(&run_id, "ctrl-c");
}

#[test]
fn launch_sh_runs_the_set_without_the_executive_and_stops_it_cleanly() {
    let _turn = common::one_realtime_run_at_a_time();
    let script = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/launch.sh"));
    let bin_dir = bin("plant").parent().unwrap().to_path_buf();
    // To the end of a short lockstep run.
    let dir = tmp("launch");
    let run_id = format!("l{}", std::process::id());
    let out = Command::new(&script)
        .arg(scenario_path("paper-ideal"))
        .args(["--mode", "lockstep", "--duration", "1", "--run-id", &run_id])
        .arg("--out")
        .arg(&dir)
        .env("VFX_BIN", &bin_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "plant.json",
        "observer.json",
        "controller.json",
        "plant.torque_round_trip.hgrm",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let plant: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap()).unwrap();
    assert_eq!(plant["extra"]["ticks"], 1000);
    common::nothing_of_the_run_left(&run_id, "launch.sh");
    // Interrupted in the middle of a realtime run.
    let dir = tmp("launch-int");
    let run_id = format!("m{}", std::process::id());
    // A VM stall must not put the plant in its own safe stop before it sees the signal.
    let tolerant = common::tolerant_copy("puma-eye-in-hand", &dir);
    // As from a terminal: Ctrl-C not ignored. (A test run started in the background of a
    // non-interactive shell inherits SIGINT ignored, and bash cannot trap a signal ignored on
    // entry; the stress run here found exactly that.)
    use std::os::unix::process::CommandExt;
    let mut launch = Command::new(&script);
    // SAFETY: between fork and exec only signal(2), which is async-signal-safe.
    unsafe {
        launch.pre_exec(|| {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            Ok(())
        });
    }
    let mut child = launch
        .arg(&tolerant)
        .args([
            "--mode",
            "realtime",
            "--duration",
            "30",
            "--run-id",
            &run_id,
        ])
        .arg("--out")
        .arg(&dir)
        .env("VFX_BIN", &bin_dir)
        .spawn()
        .unwrap();
    let status = sigint_at_tick(&mut child, &run_id, 600);
    // launch.sh exits with the plant's code: 0, a stop it was given is not a failure.
    assert!(status.success(), "launch.sh exited with {status}");
    // Stopped early, in the middle: never run to the end of its 30 s.
    let plant: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("plant.json")).expect("the plant's summary"),
    )
    .unwrap();
    assert_eq!(plant["extra"]["stopped_early"], true, "{plant}");
    let ticks = plant["extra"]["ticks"].as_u64().unwrap();
    assert!((600..30_000).contains(&ticks), "{ticks} ticks");
    common::nothing_of_the_run_left(&run_id, "launch.sh interrupted");
}

/// Runs `bench ARGS --out DIR` from the repository's root; its JSON file `json` and stdout.
fn run_bench(args: &[&str], dir: &Path, json: &str) -> (serde_json::Value, String) {
    let _ = std::fs::remove_dir_all(dir);
    let out = Command::new(bin("bench"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args(args)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "bench {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join(json)).unwrap();
    (
        serde_json::from_str(&text).unwrap(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

#[test]
fn bench_all_runs_end_to_end() {
    let _turn = common::one_realtime_run_at_a_time();
    // Short, and only that it runs and writes its files: timings are not a test's business.
    let dir = tmp("bench-all");
    let (s, _) = run_bench(
        &[
            "all",
            "--duration",
            "1",
            "--hop-samples",
            "500",
            "--iterations",
            "500",
        ],
        &dir,
        "summary.json",
    );
    assert_eq!(s["hop"].as_array().unwrap().len(), 6);
    assert!(s["targets"].as_array().unwrap().len() >= 10);
    // No step allocates (a count, not a timing), and the machine's limit was measured beside
    // ours: cyclictest ran (scripts/test installs rt-tests; without it this fails, not passes).
    let steps = s["compute"]["steps"].as_object().unwrap();
    assert!(steps.len() >= 3, "{steps:?}");
    for (step, v) in steps {
        assert_eq!(v["allocations"].as_u64(), Some(0), "{step}: {v}");
    }
    assert_eq!(
        s["jitter"]["wakeup"]["limit_name"], "cyclictest",
        "{}",
        s["jitter"]
    );
    assert!(
        s["jitter"]["wakeup"]["limit"]["samples"]
            .as_u64()
            .unwrap_or(0)
            > 0,
        "cyclictest did not run (install rt-tests): {}",
        s["jitter"]
    );
    // The loop ran ours and the raw chain, both measured the round trip.
    for side in ["ours", "limit"] {
        let n = s["loop"]["round_trip"][side]["samples"]
            .as_u64()
            .unwrap_or(0);
        assert!(n > 0, "loop: no {side} round trips: {}", s["loop"]);
    }
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(md.contains("## Targets") && md.contains("| hop event 64 B within 1.2x raw"));
    for f in [
        "jitter/jitter.svg",
        "jitter/summary.json",
        "jitter/jitter_ours.hgrm",
        "hop/hop_event_64.svg",
        "loop/loop.svg",
        "compute/compute.svg",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
}

#[test]
fn bench_lockstep_runs_ours_the_raw_chain_and_the_in_process_loop_over_the_same_ticks() {
    let dir = tmp("bench-lockstep");
    let scenario = scenario_path("paper-ideal");
    let (s, text) = run_bench(
        &[
            "lockstep",
            scenario.to_str().unwrap(),
            "--duration",
            "0.5",
            "--rounds",
            "2",
        ],
        &dir,
        "lockstep.json",
    );
    // Two rounds of 0.5 s: every tick of the chain answered in order (it stops at the first
    // one that is not), and each loop ran the same simulated time.
    assert_eq!(s["ticks_per_round"], 500);
    assert_eq!(s["raw_chain_ticks_answered"], 1000);
    for k in ["in_process", "raw_chain", "raw_chain_plus_steps", "ours"] {
        assert!(
            (s[k]["sim_s"].as_f64().unwrap() - 1.0).abs() < 1e-9,
            "{k}: {}",
            s[k]
        );
        assert!(s[k]["wall_s"].as_f64().unwrap() > 0.0, "{k}: {}", s[k]);
    }
    // The chain + steps row adds the time our processes spent in their steps to the chain's.
    let wall = |k: &str| s[k]["wall_s"].as_f64().unwrap();
    assert!(
        wall("raw_chain_plus_steps") > wall("raw_chain"),
        "{}",
        s["raw_chain_plus_steps"]
    );
    assert!(text.contains("| raw lockstep chain |"), "{text}");
    assert!(
        text.contains("| raw chain + our steps (their means) |"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn files_a_dead_run_left_under_its_id_are_removed_before_the_run() {
    // What a run killed outright leaves: a segment in /dev/shm with the run's prefix and a
    // file in its root. A new run with the id removes them first, says so, and runs.
    let run = common::ExecutiveRun::new(&scenario_path("paper-ideal"), "lockstep", "dead-run")
        .duration(0.5);
    let euid = runtime::owned::euid();
    let shm = PathBuf::from(format!(
        "/dev/shm/vfx{euid}_{}_left_by_a_dead_run",
        run.run_id
    ));
    std::fs::write(&shm, b"x").unwrap();
    let base = runtime::ipc::RunId::base_dir();
    let root = base.join(&run.run_id);
    std::fs::create_dir_all(&root).unwrap();
    let in_root = root.join("left_by_a_dead_run");
    std::fs::write(&in_root, b"x").unwrap();
    let o = run.output();
    assert!(
        o.stderr.contains("files a dead run") && o.stderr.contains("had left"),
        "{}",
        o.stderr
    );
    assert!(!shm.exists(), "{} is still there", shm.display());
    assert!(!in_root.exists(), "{} is still there", in_root.display());
    assert!(o.report.is_object(), "{}", o.stderr);
    o.nothing_left("dead run");
}
