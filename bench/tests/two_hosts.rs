//! Two hosts on one machine: the robot's (plant and controller, `executive run --remote
//! observer`) and the vision host's (`executive agent --role observer`) are two iceoryx2
//! domains, each with its own run id, prefix and root, so neither sees the other's shared
//! memory; only their `vfx-link`s, one each, join them over Zenoh on a localhost TCP port.

mod common;
use common::bin;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"))
}

use common::tmp;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The vision host: `executive agent` with the observer, listening on `port` (stopped if
/// the test fails before it waits for it).
struct VisionHost {
    child: Option<Child>,
    run_id: String,
    dir: PathBuf,
}

impl VisionHost {
    fn start(scenario: &Path, mode: &str, tag: &str, port: u16) -> Self {
        let run_id = format!("v{}{tag}", std::process::id() % 100_000);
        let dir = tmp(&format!("{tag}-vision"));
        let child = Command::new(bin("executive"))
            .arg("agent")
            .arg(scenario)
            .args(["--role", "observer", "--run-id", &run_id, "--mode", mode])
            .arg("--out")
            .arg(&dir)
            .args(["--link-listen", &format!("tcp/127.0.0.1:{port}")])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the agent starts");
        Self {
            child: Some(child),
            run_id,
            dir,
        }
    }

    /// Its exit code and what it said.
    fn wait(mut self) -> (i32, String, String, PathBuf) {
        let child = self.child.take().unwrap();
        let o = common::output_within(child, common::HANG, "executive agent");
        (
            o.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&o.stderr).into_owned(),
            std::mem::take(&mut self.run_id),
            std::mem::take(&mut self.dir),
        )
    }
}

impl Drop for VisionHost {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            // SAFETY: kill(2) on our own child, not yet reaped.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            let _ = c.wait();
        }
    }
}

/// The robot host's run, its observer on the vision host behind the link at `port`.
fn robot_host(
    scenario: &Path,
    mode: &str,
    tag: &str,
    port: u16,
    extra: &[&str],
) -> common::Finished {
    common::ExecutiveRun::new(scenario, mode, tag)
        .args(&["--remote", "observer"])
        .args(&["--link-connect", &format!("tcp/127.0.0.1:{port}")])
        .args(extra)
        .output()
}

/// Lockstep across the link is the in-process run, bit for bit: every joint state and frame
/// crosses to the observer, every estimate back, in order (a state flagged FRAME waits for
/// its frame, which the link may deliver after it).
#[test]
fn lockstep_across_the_link_is_the_in_process_run_bit_for_bit() {
    let name = "puma-eye-in-hand";
    let expected = common::in_process_csv_of(&scenario(name), name, Some(2.0));
    let port = free_port();
    let vision = VisionHost::start(&scenario(name), "lockstep", "2hl", port);
    let robot = robot_host(
        &scenario(name),
        "lockstep",
        "2hl",
        port,
        &["--duration", "2"],
    );
    let (vcode, vsaid, vrun, vdir) = vision.wait();
    assert_eq!(
        robot.code, 1,
        "two seconds do not converge; the run itself must go through: {}",
        robot.stderr
    );
    assert_eq!(vcode, 0, "vision host: {vsaid}");
    let got = std::fs::read_to_string(robot.dir.join("trajectory.csv")).unwrap();
    assert!(
        got == expected,
        "the lockstep trajectory across the link differs from the in-process one"
    );
    // The observer ran on the vision host: its summary is there, not here.
    assert!(vdir.join("observer.json").exists());
    assert!(!robot.dir.join("observer.json").exists());
    assert!(
        robot.report["faults"]
            .to_string()
            .contains("runs on another host"),
        "{}",
        robot.report["faults"]
    );
    robot.nothing_left("robot host");
    common::nothing_of_the_run_left(&vrun, "vision host");
}

/// Realtime across the link: puma-eye-in-hand with its 60 Hz camera, the observer on the
/// other host, runs to its end with every process exiting 0, no safe stop, the observer's
/// heartbeat never lost, and Theorem 1's bound held. The estimate's age budget
/// (`deadlines.estimate_us`, 5 ms on one host) must cover the link both ways: 20 ms here.
/// Whether it converges to the scenario's 2 mm and 0.2° is printed, not asserted: measured,
/// it did on one day and ended just outside on another, with the link's latency on this shared
/// VM (the README has the figures).
#[test]
fn realtime_across_the_link_runs_to_its_end_within_theorem_1() {
    let name = "puma-eye-in-hand";
    let dir = tmp("2hr-scenario");
    let sc = common::tolerant_copy(name, &dir);
    let text = std::fs::read_to_string(&sc).unwrap();
    let from = "estimate_us = 5000 ";
    assert!(text.contains(from));
    std::fs::write(&sc, text.replace(from, "estimate_us = 20000 ")).unwrap();
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hr", port);
    let robot = robot_host(&sc, "realtime", "2hr", port, &[]);
    let (vcode, vsaid, vrun, _) = vision.wait();
    assert_eq!(vcode, 0, "vision host: {vsaid}");
    let r = &robot.report;
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    assert_eq!(r["safe_stop"], false, "{}", robot.stderr);
    assert_eq!(r["uub"]["held"], true, "{}", r["uub"]);
    let faults = r["faults"].to_string();
    assert!(!faults.contains("heartbeat"), "{faults}");
    assert!(!faults.contains("silent"), "{faults}");
    println!(
        "two hosts, realtime: converged {} (final {} m, {} rad), controller hold ticks {}, torque round trip {}",
        r["converged"],
        r["final"]["position_error_m"],
        r["final"]["rotation_error_rad"],
        r["controller_hold_ticks"],
        r["deadlines"]["torque_round_trip"]
    );
    robot.nothing_left("robot host");
    common::nothing_of_the_run_left(&vrun, "vision host");
}

/// A robot host that dies without a word (its executive SIGKILLed mid-run: its link dies
/// with it, no final state crosses) does not leave the vision host waiting: the vision host's
/// link hears no beat for `LINK_SILENCE_S` and exits, and the agent stops its observer,
/// removes what the run left there, and exits 1 saying why.
#[test]
fn the_vision_host_ends_its_part_when_the_robot_host_dies_without_a_word() {
    let _turn = common::one_realtime_run_at_a_time();
    let name = "puma-eye-in-hand";
    let dir = tmp("2hk-scenario");
    let sc = common::tolerant_copy(name, &dir);
    let text = std::fs::read_to_string(&sc).unwrap();
    std::fs::write(
        &sc,
        text.replace("estimate_us = 5000 ", "estimate_us = 20000 "),
    )
    .unwrap();
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hk", port);
    let out = tmp("2hk-robot");
    let robot = common::Started::realtime(
        &sc,
        "30",
        "k2h",
        &out,
        &[
            "--remote",
            "observer",
            "--link-connect",
            &format!("tcp/127.0.0.1:{port}"),
        ],
    );
    let robot_run = format!("k2h{}", std::process::id() % 1_000_000);
    std::thread::sleep(std::time::Duration::from_secs(3));
    robot.signal(libc::SIGKILL, false);
    let killed = std::time::Instant::now();
    let _ = robot.wait();
    let (vcode, vsaid, vrun, _) = vision.wait();
    println!(
        "the agent ended {:.1} s after the robot host's executive was killed",
        killed.elapsed().as_secs_f64()
    );
    assert_eq!(vcode, 1, "vision host: {vsaid}");
    assert!(vsaid.contains("went silent"), "{vsaid}");
    common::nothing_of_the_run_left(&vrun, "vision host");
    // The robot host's children followed their executive; `executive clean` removes the
    // files nobody was left to remove.
    let clean = Command::new(bin("executive"))
        .args(["clean", "--run-id", &robot_run])
        .output()
        .unwrap();
    assert!(clean.status.success(), "{clean:?}");
}

/// `--remote` names only the observer; the link needs its endpoints; the agent too.
#[test]
fn a_placement_that_splits_the_torque_loop_is_refused() {
    let sc = scenario("puma-eye-in-hand");
    for (args, says) in [
        (
            vec!["--remote", "controller", "--link-listen", "tcp/127.0.0.1:1"],
            "torque_command never crosses",
        ),
        (
            vec!["--remote", "plant", "--link-listen", "tcp/127.0.0.1:1"],
            "torque_command never crosses",
        ),
        (
            vec!["--remote", "observer"],
            "--link-listen or --link-connect",
        ),
        (vec!["--link-connect", "tcp/127.0.0.1:1"], "need --remote"),
    ] {
        let o = Command::new(bin("executive"))
            .arg("run")
            .arg(&sc)
            .args(["--mode", "lockstep", "--duration", "0.1", "--quiet"])
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(says), "{args:?}: {e}");
    }
    let o = Command::new(bin("executive"))
        .arg("agent")
        .arg(&sc)
        .args([
            "--role",
            "controller",
            "--run-id",
            "x",
            "--link-listen",
            "tcp/127.0.0.1:1",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("torque_command never crosses"));
    // A link that cannot listen (the port is taken) fails the agent, however its observer
    // ended once stopped.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let vision = VisionHost::start(&sc, "lockstep", "2hp", port);
    let (code, said, run, _) = vision.wait();
    assert_eq!(code, 1, "{said}");
    assert!(said.contains("the link exited with code 2"), "{said}");
    common::nothing_of_the_run_left(&run, "vision host");
}
