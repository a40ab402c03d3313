//! Two hosts on one machine: the robot's (plant and controller, `executive run --remote
//! observer`) and the vision host's (`executive agent --role observer`) are two iceoryx2
//! domains, each with its own run id, prefix and root, so neither sees the other's shared
//! memory; only their `vfx-link`s, one each, join them over Zenoh on a localhost TCP port.

mod common;
use common::bin;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"))
}

use common::tmp;

fn free_port() -> u16 {
    bench::two_hosts::free_port().expect("a free port")
}

/// A tolerant copy of puma-eye-in-hand (see `common::tolerant_copy`) whose estimate budget
/// (`deadlines.estimate_us`, 5 ms on one host) covers the link both ways: 20 ms.
fn across_the_link(tag: &str) -> PathBuf {
    let dir = tmp(&format!("{tag}-scenario"));
    let sc = common::tolerant_copy("puma-eye-in-hand", &dir);
    let text = std::fs::read_to_string(&sc).unwrap();
    let from = "estimate_us = 5000 ";
    assert!(text.contains(from));
    std::fs::write(&sc, text.replace(from, "estimate_us = 20000 ")).unwrap();
    sc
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
        Self::start_at(scenario, mode, tag, &format!("tcp/127.0.0.1:{port}"), &[])
    }

    /// Listening on Zenoh endpoint `listen`, the agent run under `within` (`ip netns exec NS`).
    fn start_at(scenario: &Path, mode: &str, tag: &str, listen: &str, within: &[&str]) -> Self {
        let run_id = format!("v{}{tag}", std::process::id() % 100_000);
        let dir = tmp(&format!("{tag}-vision"));
        let child = common::command_within(within, &bin("executive"))
            .arg("agent")
            .arg(scenario)
            .args(["--role", "observer", "--run-id", &run_id, "--mode", mode])
            .arg("--out")
            .arg(&dir)
            .args(["--link-listen", listen])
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
    // Not beside a realtime run: lockstep keeps both CPUs busy, and a starved link drops what
    // its inbox cannot hold.
    let _turn = common::one_realtime_run_at_a_time();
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
/// And it converges to the scenario's 2 mm and 0.2° (on one day it ended just outside, the
/// controller holding for hundreds of ticks; every run since has converged; the README has
/// the figures).
#[test]
fn realtime_across_the_link_runs_to_its_end_within_theorem_1() {
    let sc = across_the_link("2hr");
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hr", port);
    let robot = robot_host(&sc, "realtime", "2hr", port, &[]);
    let (vcode, vsaid, vrun, vdir) = vision.wait();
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
    assert_eq!(r["converged"], true, "{}", r["final"]);
    // Each link measured the offset between the two hosts' clocks from its beats. Here both
    // are one clock: the offset found must lie within its own error bound of zero.
    let (_, vlink) = link_account(r, &vdir);
    let hops = link_figures(r, &vlink);
    println!("{hops}");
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

/// Two network namespaces of this test joined by a veth pair: the robot host's (10.200.0.1)
/// and the vision host's (10.200.0.2); removed on drop.
struct Veth {
    robot: String,
    vision: String,
    dev: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr)
        ))
    }
}

impl Veth {
    fn make(tag: &str) -> Result<Self, String> {
        let id = std::process::id() % 100_000;
        let v = Self {
            robot: format!("vfx{id}{tag}r"),
            vision: format!("vfx{id}{tag}v"),
            dev: format!("vx{id}{tag}"),
        };
        let peer = format!("{}p", v.dev);
        ip(&["netns", "add", &v.robot])?;
        ip(&["netns", "add", &v.vision])?;
        ip(&["link", "add", &v.dev, "type", "veth", "peer", "name", &peer])?;
        ip(&["link", "set", &v.dev, "netns", &v.robot])?;
        ip(&["link", "set", &peer, "netns", &v.vision])?;
        for (ns, dev, addr) in [
            (&v.robot, &v.dev, "10.200.0.1/30"),
            (&v.vision, &peer, "10.200.0.2/30"),
        ] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(v)
    }

    fn within<'a>(&'a self, ns: &'a str) -> [&'a str; 4] {
        ["ip", "netns", "exec", ns]
    }

    /// The robot host's end of the pair up or down: the network between the hosts cut.
    fn robot_end(&self, up: bool) -> Result<(), String> {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.robot, "link", "set", &self.dev, state])
    }
}

impl Drop for Veth {
    fn drop(&mut self) {
        // Removing a namespace removes its end of the pair, and with it the other end.
        let _ = ip(&["netns", "del", &self.robot]);
        let _ = ip(&["netns", "del", &self.vision]);
    }
}

/// Two network namespaces joined by a veth pair stand in for the two hosts (as root; the
/// tests above use two iceoryx2 domains in one namespace): puma-eye-in-hand in realtime across
/// the pair, and 3 s into the run the network between them is cut for 1 s (the robot host's
/// end of the pair down, then up). TCP carries the link through the cut: the controller holds
/// while no estimate comes, the report names the outage (the remote observer's heartbeat missed,
/// then back), the loop converges after it, and the robot host's run log loses nothing.
#[test]
fn across_a_veth_pair_a_network_cut_of_a_second_is_held_through_and_the_loop_converges() {
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        println!("skipped: network namespaces need root (the CI runs as root)");
        return;
    }
    let veth = Veth::make("n").expect("two network namespaces and a veth pair (as root)");
    let sc = across_the_link("2hn");
    let vision = VisionHost::start_at(
        &sc,
        "realtime",
        "2hn",
        "tcp/10.200.0.2:7447",
        &veth.within(&veth.vision),
    );
    let run = common::ExecutiveRun::new(&sc, "realtime", "2hn")
        .within(&veth.within(&veth.robot))
        .args(&[
            "--remote",
            "observer",
            "--link-connect",
            "tcp/10.200.0.2:7447",
        ]);
    let cut = std::thread::spawn({
        let (ns, dev) = (veth.robot.clone(), veth.dev.clone());
        // The run's copy of its scenario is there once it has its turn and starts.
        let started = run.dir.join("scenario.toml");
        move || {
            while !started.exists() {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            std::thread::sleep(std::time::Duration::from_secs(3));
            let down = ip(&["-n", &ns, "link", "set", &dev, "down"]);
            std::thread::sleep(std::time::Duration::from_secs(1));
            let up = ip(&["-n", &ns, "link", "set", &dev, "up"]);
            down.and(up)
        }
    });
    let robot = run.output();
    cut.join().unwrap().expect("the cut");
    veth.robot_end(true).unwrap();
    let (vcode, vsaid, vrun, vdir) = vision.wait();
    assert_eq!(vcode, 0, "vision host: {vsaid}");
    let r = &robot.report;
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    let faults = r["faults"].to_string();
    for want in [
        "observer (on the other host, through this host's link) missed its heartbeats",
        "observer (on the other host, through this host's link) heartbeat back after",
    ] {
        assert!(faults.contains(want), "{want}: {faults}");
    }
    let held = r["controller_hold_ticks"].as_u64().unwrap();
    assert!(held > 0, "the controller never held: {faults}");
    assert_eq!(r["safe_stop"], false, "{}", robot.stderr);
    assert_eq!(r["converged"], true, "{}", r["final"]);
    let rec = r["recording"].as_object().unwrap();
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        assert_eq!(row["lost"], 0, "{topic}: {row}");
    }
    let (_, vlink) = link_account(r, &vdir);
    println!("{}", link_figures(r, &vlink));
    println!(
        "veth cut 1 s: controller held {held} ticks; final {} m, {} rad; pose_estimate {}; {faults}",
        r["final"]["position_error_m"], r["final"]["rotation_error_rad"], rec["pose_estimate"]
    );
    robot.nothing_left("robot host");
    common::nothing_of_the_run_left(&vrun, "vision host");
}

/// The two links' accounts: the robot host's (in its report) and the vision host's
/// (`link.json` in the agent's folder).
fn link_account(
    report: &serde_json::Value,
    vision_dir: &Path,
) -> (serde_json::Value, serde_json::Value) {
    let text =
        std::fs::read_to_string(vision_dir.join("link.json")).expect("the vision host's link.json");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    (report["link"].clone(), v)
}

/// Checks what both links measured and returns it as a line: on one machine both hosts
/// share a clock, so each offset must lie within its error bound of zero; every inbound
/// topic's hop was timed; capture → estimate at the robot host is at least the camera's
/// modelled latency (17 ms), since a frame is published that long after its capture.
fn link_figures(report: &serde_json::Value, vision: &serde_json::Value) -> String {
    let robot = &report["link"];
    let mut line = String::new();
    for (host, l, hops) in [
        (
            "robot",
            robot,
            &["link_pose_estimate", "link_node_status"][..],
        ),
        (
            "vision",
            vision,
            &["link_joint_state", "link_camera_frame"][..],
        ),
    ] {
        let c = &l["clock"];
        let off = c["offset_ns"]
            .as_i64()
            .unwrap_or_else(|| panic!("{host}: no offset: {l}"));
        let bound = c["offset_error_bound_ns"].as_u64().unwrap();
        assert!(
            off.unsigned_abs() <= bound,
            "{host}: offset {off} ns, bound {bound} ns"
        );
        assert!(c["exchanges"].as_u64().unwrap() > 10, "{host}: {c}");
        for h in hops {
            let p = &l["paths"][*h];
            assert!(p["samples"].as_u64().unwrap() > 0, "{host}: {h}: {l}");
            line += &format!(
                "{host} {h}: p50 {} µs, p99 {} µs ({} samples); ",
                p["p50_ns"].as_u64().unwrap() / 1000,
                p["p99_ns"].as_u64().unwrap() / 1000,
                p["samples"]
            );
        }
        line += &format!("{host} offset {off} ns ± {bound} ns; ");
    }
    let ce = &robot["paths"]["capture_to_estimate_here"];
    assert!(ce["samples"].as_u64().unwrap() > 100, "{ce}");
    assert!(ce["p50_ns"].as_u64().unwrap() >= 16_900_000, "{ce}");
    line += &format!(
        "capture → estimate at the robot host p50 {} µs, p99 {} µs",
        ce["p50_ns"].as_u64().unwrap() / 1000,
        ce["p99_ns"].as_u64().unwrap() / 1000
    );
    line
}

/// The link cut for a second mid-run, while the arm is still on its way: the fault
/// `stall@2:observer:1` stops (SIGSTOP) what stands for the remote observer on the robot host,
/// its link, for 1 s. No estimate comes: the controller holds (gravity compensation and
/// damping) as for any stale estimate, the report names the outage (the observer's heartbeat,
/// which comes over the link, is missed, then back), the loop converges after it, and nothing
/// of the robot host's own topics is lost from its run log. Estimates the link could not carry
/// meanwhile are its own, and printed.
#[test]
fn a_link_cut_for_a_second_holds_the_controller_and_the_loop_converges_after_it() {
    let sc = across_the_link("2hc");
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hc", port);
    let robot = robot_host(
        &sc,
        "realtime",
        "2hc",
        port,
        &["--fault", "stall@2:observer:1"],
    );
    let (vcode, vsaid, vrun, _) = vision.wait();
    assert_eq!(vcode, 0, "vision host: {vsaid}");
    let r = &robot.report;
    let faults = r["faults"].to_string();
    for want in [
        "injected: observer (on the other host, through this host's link) stopped (SIGSTOP) for 1 s",
        "observer (on the other host, through this host's link) missed its heartbeats",
        "observer (on the other host, through this host's link) heartbeat back after",
        "injected: observer (on the other host, through this host's link) continued",
    ] {
        assert!(faults.contains(want), "{want}: {faults}");
    }
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    let w = &r["fault_windows"][0];
    let held = w["hold_ticks_1s_after"].as_u64().unwrap();
    assert!(held > 0, "{w}");
    assert_eq!(r["safe_stop"], false, "{}", robot.stderr);
    assert_eq!(r["converged"], true, "{}", r["final"]);
    assert_eq!(r["uub"]["held"], true, "{}", r["uub"]);
    // Nothing that reached this host is missing from its run log; what the link could not
    // carry during the cut is counted apart, as the link's.
    let rec = r["recording"].as_object().unwrap();
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        assert_eq!(row["lost"], 0, "{topic}: {row}");
    }
    assert!(
        rec["pose_estimate"]["not_carried"].is_u64(),
        "{}",
        rec["pose_estimate"]
    );
    println!(
        "vision host: {}",
        vsaid.lines().rev().take(3).collect::<Vec<_>>().join(" | ")
    );
    println!(
        "link cut 1 s: controller held {held} ticks in the second after; final {} m, {} rad; pose_estimate {}",
        r["final"]["position_error_m"], r["final"]["rotation_error_rad"], rec["pose_estimate"]
    );
    robot.nothing_left("robot host");
    common::nothing_of_the_run_left(&vrun, "vision host");
}

/// The restart policy on the vision host: with `on_failure = "restart"`, the observer killed
/// (SIGKILL) 3 s into a realtime run is started again by its agent, rejoins from the
/// scenario's initial estimate, and the loop converges again by the end; the robot host's run
/// log loses nothing and both hosts end cleanly.
#[test]
fn a_remote_observer_killed_mid_run_is_restarted_by_its_agent_and_the_loop_converges() {
    let sc = across_the_link("2hs");
    let mut text = std::fs::read_to_string(&sc).unwrap();
    text.push_str("\n[supervision]\non_failure = \"restart\"\n");
    std::fs::write(&sc, text).unwrap();
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hs", port);
    let run = common::ExecutiveRun::new(&sc, "realtime", "2hs")
        .args(&["--remote", "observer"])
        .args(&["--link-connect", &format!("tcp/127.0.0.1:{port}")]);
    let kill = std::thread::spawn({
        let started = run.dir.join("scenario.toml");
        let vrun = vision.run_id.clone();
        move || {
            while !started.exists() {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            std::thread::sleep(std::time::Duration::from_secs(3));
            // The vision host's observer: its binary, with the vision host's run id.
            let pid = std::fs::read_dir("/proc")
                .unwrap()
                .flatten()
                .find_map(|e| {
                    let c = std::fs::read(e.path().join("cmdline")).ok()?;
                    let args: Vec<&[u8]> = c.split(|b| *b == 0).collect();
                    let ours = args.first()?.ends_with(b"/observer")
                        && args.iter().any(|a| *a == vrun.as_bytes());
                    ours.then(|| e.file_name().to_str()?.parse::<i32>().ok())?
                })
                .expect("the vision host's observer is running");
            // SAFETY: kill(2) on the test's own grandchild, found by its command line.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            pid
        }
    });
    let robot = run.output();
    let killed = kill.join().unwrap();
    let (vcode, vsaid, vrun, vdir) = vision.wait();
    assert_eq!(vcode, 0, "vision host: {vsaid}");
    // The summary on the vision host is the second incarnation's, which rejoined.
    let obs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(vdir.join("observer.json")).unwrap())
            .unwrap();
    assert_eq!(obs["extra"]["rejoined"], true, "{obs}");
    assert_ne!(obs["extra"]["pid"], killed, "{obs}");
    for want in [
        "observer exited with code -9",
        "restart policy: observer started again (restart 1 of 3)",
    ] {
        assert!(vsaid.contains(want), "{want}: {vsaid}");
    }
    let r = &robot.report;
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    assert_eq!(r["safe_stop"], false, "{}", robot.stderr);
    assert_eq!(r["converged"], true, "{}", r["final"]);
    let rec = r["recording"].as_object().unwrap();
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        assert_eq!(row["lost"], 0, "{topic}: {row}");
    }
    println!(
        "observer {killed} killed and restarted on the vision host; final {} m, {} rad; controller hold ticks {}; {}",
        r["final"]["position_error_m"],
        r["final"]["rotation_error_rad"],
        r["controller_hold_ticks"],
        r["faults"]
    );
    robot.nothing_left("robot host");
    common::nothing_of_the_run_left(&vrun, "vision host");
}

/// A robot host that dies without a word (its executive and every process it started
/// SIGKILLed at once mid-run: no final state crosses, its link is gone) does not leave the
/// vision host waiting: the vision host's link hears no beat for `LINK_SILENCE_S` and exits,
/// and the agent stops its observer, removes what the run left there, and exits 1 saying why.
#[test]
fn the_vision_host_ends_its_part_when_the_robot_host_dies_without_a_word() {
    let _turn = common::one_realtime_run_at_a_time();
    let sc = across_the_link("2hk");
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hk", port);
    let out = tmp("2hk-robot");
    let robot_run = format!("k2h{}", std::process::id() % 1_000_000);
    // Its own process group, so that one SIGKILL ends the executive and every process it
    // started at once: nobody sends a final state or a STOP.
    let robot = common::Started::spawn(
        Command::new(bin("executive"))
            .arg("run")
            .arg(&sc)
            .args(["--mode", "realtime", "--quiet", "--duration", "30"])
            .args(["--run-id", &robot_run, "--remote", "observer"])
            .args(["--link-connect", &format!("tcp/127.0.0.1:{port}")])
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .process_group(0),
    );
    std::thread::sleep(std::time::Duration::from_secs(3));
    robot.signal(libc::SIGKILL, true);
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
