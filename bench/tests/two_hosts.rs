//! Two hosts on one machine: the robot's (plant and controller, `executive run --remote
//! observer`) and the vision host's (`executive agent --role observer`) are two iceoryx2
//! domains, each with its own run id, prefix and root, so neither sees the other's shared
//! memory; only their `vfx-link`s, one each, join them over Zenoh on a localhost TCP port.

mod common;
use common::bin;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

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
    child: Option<common::Drained>,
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
            // A group of its own: the agent, its link and its observer end together when
            // the "host" is killed.
            .process_group(0)
            .spawn()
            .expect("the agent starts");
        Self {
            child: Some(common::Drained::new(child)),
            run_id,
            dir,
        }
    }

    /// Its exit code and what it said.
    fn wait(mut self) -> (i32, String, String, PathBuf) {
        let child = self.child.take().unwrap();
        let o = child.output_within(common::HANG, "executive agent");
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
            unsafe { libc::kill(c.child.id() as i32, libc::SIGTERM) };
            let _ = c.child.wait();
        }
    }
}

/// The robot host's run, its observer on the vision host behind the link at `port`; the
/// caller holds the turn for the whole test (each "host" of one is a share of the same two
/// CPUs: a second two-host test beside it would starve its links).
fn robot_host(
    turn: &common::Turn,
    scenario: &Path,
    mode: &str,
    tag: &str,
    port: u16,
    extra: &[&str],
) -> common::Finished {
    common::ExecutiveRun::new(scenario, mode, tag)
        .in_turn(turn)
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
    let turn = common::one_realtime_run_at_a_time();
    let name = "puma-eye-in-hand";
    let expected = common::in_process_csv_of(&scenario(name), name, Some(2.0));
    let port = free_port();
    let vision = VisionHost::start(&scenario(name), "lockstep", "2hl", port);
    let robot = robot_host(
        &turn,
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
    let turn = common::one_realtime_run_at_a_time();
    let sc = across_the_link("2hr");
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hr", port);
    let robot = robot_host(&turn, &sc, "realtime", "2hr", port, &[]);
    let (vcode, vsaid, vrun, vdir) = vision.wait();
    assert_eq!(vcode, 0, "vision host: {vsaid}");
    let r = &robot.report;
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    assert_eq!(r["safe_stop"], false, "{}", robot.stderr);
    assert_eq!(r["uub"]["held"], true, "{}", unconverged(r, &vsaid));
    let faults = r["faults"].to_string();
    assert!(!faults.contains("heartbeat"), "{faults}");
    assert!(!faults.contains("silent"), "{faults}");
    assert_eq!(r["converged"], true, "{}", unconverged(r, &vsaid));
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

/// What a run that did not converge (or left Theorem 1's bound) across the link leaves to
/// read: the final error, the bound, the controller's holds, the deadlines (a VM stall shows
/// as the plant's own wake-up misses), the faults, the links' accounts of both hosts.
fn unconverged(r: &serde_json::Value, vision_said: &str) -> String {
    format!(
        "final {}; uub {}; controller hold ticks {}; deadlines {}; faults {}; robot host's link {}; vision host: {}",
        r["final"],
        r["uub"],
        r["controller_hold_ticks"],
        r["deadlines"],
        r["faults"],
        r["link"],
        vision_said
    )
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
    // Network namespaces need root; a test that cannot run must fail, not pass.
    assert_eq!(
        runtime::owned::euid(),
        0,
        "network namespaces need root: run the tests as root (CI does)"
    );
    let turn = common::one_realtime_run_at_a_time();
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
        .in_turn(&turn)
        .within(&veth.within(&veth.robot))
        .args(&[
            "--remote",
            "observer",
            "--link-connect",
            "tcp/10.200.0.2:7447",
        ]);
    let cut = std::thread::spawn({
        let (ns, dev) = (veth.robot.clone(), veth.dev.clone());
        let robot_run = run.run_id.clone();
        move || {
            // 3 s into the run: the robot host's tick 3000.
            common::wait_for_tick(&robot_run, 3000, common::HANG, "the cut");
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
    // The arm never reaches a joint limit, whatever the cut did to the estimate.
    let limits = &r["vision"]["joint_limits"];
    assert_eq!(limits["joint_limit_ticks"], 0, "{limits}");
    println!("veth cut 1 s: vision {}", r["vision"]);
    assert_eq!(r["safe_stop"], false, "{}", robot.stderr);
    assert_eq!(r["converged"], true, "{}", unconverged(r, &vsaid));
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
/// its link, for 1 s. No estimate comes: the controller holds the arm's posture as for any
/// stale estimate, the report names the outage (the observer's heartbeat,
/// which comes over the link, is missed, then back), the loop converges after it, and nothing
/// of the robot host's own topics is lost from its run log. Estimates the link could not carry
/// meanwhile are its own, and printed.
#[test]
fn a_link_cut_for_a_second_holds_the_controller_and_the_loop_converges_after_it() {
    let turn = common::one_realtime_run_at_a_time();
    let sc = across_the_link("2hc");
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hc", port);
    let robot = robot_host(
        &turn,
        &sc,
        "realtime",
        "2hc",
        port,
        &["--fault", "stall@2:observer:1"],
    );
    let (vcode, vsaid, vrun, _) = vision.wait();
    let r = &robot.report;
    let faults = r["faults"].to_string();
    assert_eq!(
        vcode, 0,
        "vision host: {vsaid}\nrobot host: {faults}\n{}",
        robot.stderr
    );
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
    assert_eq!(r["converged"], true, "{}", unconverged(r, &vsaid));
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
    let turn = common::one_realtime_run_at_a_time();
    let sc = across_the_link("2hs");
    let mut text = std::fs::read_to_string(&sc).unwrap();
    text.push_str("\n[supervision]\non_failure = \"restart\"\n");
    std::fs::write(&sc, text).unwrap();
    let port = free_port();
    let vision = VisionHost::start(&sc, "realtime", "2hs", port);
    let run = common::ExecutiveRun::new(&sc, "realtime", "2hs")
        .in_turn(&turn)
        .args(&["--remote", "observer"])
        .args(&["--link-connect", &format!("tcp/127.0.0.1:{port}")]);
    let kill = std::thread::spawn({
        let robot_run = run.run_id.clone();
        let vrun = vision.run_id.clone();
        move || {
            // 3 s into the run: the robot host's tick 3000.
            common::wait_for_tick(&robot_run, 3000, common::HANG, "the observer's SIGKILL");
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
        "observer was killed by signal 9",
        "restart policy: observer started again (restart 1 of 3)",
    ] {
        assert!(vsaid.contains(want), "{want}: {vsaid}");
    }
    let r = &robot.report;
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    assert_eq!(r["safe_stop"], false, "{}", robot.stderr);
    assert_eq!(r["converged"], true, "{}", unconverged(r, &vsaid));
    let rec = r["recording"].as_object().unwrap();
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        assert_eq!(row["lost"], 0, "{topic}: {row}");
    }
    // The robot host's report says so too: the new pid in the observer's status is its
    // restart over there; this host restarted nothing.
    assert_eq!(r["remote_restarts"], 1, "{}", r["faults"]);
    assert_eq!(r["restarts"], 0, "{}", r["faults"]);
    let said = r["faults"].to_string();
    assert!(
        said.contains(&format!(
            "observer started again on the other host by its agent (pid {killed}, now {};",
            obs["extra"]["pid"]
        )),
        "{said}"
    );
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
    // Under way, the estimates coming over the link (the robot host's run has tick 1000).
    common::wait_for_tick(&robot_run, 1000, common::HANG, "SIGKILL");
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

/// A read-only link stopped in order (as the executive stops it after the run) says in a
/// last beat that the run is over: a monitoring host's link that never got the final state
/// ends at once (its grace) with exit 0, not after 3 s of silence with exit 3.
#[test]
fn a_read_only_link_stopped_after_the_run_ends_the_monitoring_host_without_its_final_state() {
    use iceoryx2::prelude::*;
    // Not beside a realtime run: two links starting (Zenoh sessions, discovery) take enough of
    // the two CPUs to starve that run's links (its estimates then come tens of ms late).
    let _turn = common::one_realtime_run_at_a_time();
    let port = free_port();
    let (robot, mon) = (
        format!("r{}ro", std::process::id() % 100_000),
        format!("m{}ro", std::process::id() % 100_000),
    );
    let ep = format!("tcp/127.0.0.1:{port}");
    let link = |args: &[&str]| {
        common::Drained::new(
            Command::new(bin("vfx-link"))
                .args(args)
                .stderr(Stdio::piped())
                .spawn()
                .expect("vfx-link starts"),
        )
    };
    let read_only = link(&[
        "--run-id",
        &robot,
        "--read-only",
        "--outbound",
        "joint_state",
        "--listen",
        &ep,
    ]);
    let cfg = runtime::ipc::RunId::new(&robot).unwrap().config().unwrap();
    let beat = ServiceName::new(runtime::placement::READ_ONLY_BEAT).unwrap();
    let until = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while !ipc::Service::does_exist(&beat, &cfg, MessagingPattern::PublishSubscribe)
        .unwrap_or(false)
    {
        assert!(
            std::time::Instant::now() < until,
            "the read-only link never listened"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let mut monitor = link(&[
        "--run-id",
        &mon,
        "--monitor",
        "--inbound",
        "joint_state",
        "--until-final",
        "0.5",
        "--silence",
        "3",
        "--connect",
        &ep,
    ]);
    // Once the monitor has heard the read-only link (it then times silence).
    monitor.wait_for_line(
        "the other host's link is heard",
        common::HANG,
        "the monitoring link",
    );
    // SAFETY: kill(2) on the test's own child.
    unsafe { libc::kill(read_only.child.id() as i32, libc::SIGTERM) };
    let stopped = std::time::Instant::now();
    let ro = read_only.output_within(common::HANG, "the read-only link");
    let m = monitor.output_within(common::HANG, "the monitoring link");
    let after = stopped.elapsed().as_secs_f64();
    let said = String::from_utf8_lossy(&m.stderr);
    println!("the monitoring link ended {after:.1} s after the read-only link was stopped");
    assert_eq!(
        ro.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ro.stderr)
    );
    // 0, not LINK_SILENT: it ended on the read-only link's last word, not after silence.
    assert_eq!(m.status.code(), Some(0), "{said}");
    // The links alone leave their run's files to whoever started them (the executive, the
    // agent, the watch): here `executive clean`.
    for (run, tag) in [(&robot, "robot host"), (&mon, "monitoring host")] {
        common::clean_and_check(run, tag);
    }
}

/// The vision host dies without a word (the agent, its link and its observer SIGKILLed at
/// once mid-run): the observer's heartbeat stops coming over the link, and after
/// `hung_after_ms` (2 s, before the link's own 3 s of silence) the supervisor declares it hung
/// and kills its stand-in, this host's link, saying that nothing came over the link; the
/// policy (stop) ends the run in order, the plant in its safe stop, and the robot host's run
/// log loses nothing.
#[test]
fn the_robot_host_notices_when_the_vision_host_dies_without_a_word() {
    let turn = common::one_realtime_run_at_a_time();
    let sc = across_the_link("2hv");
    let port = free_port();
    let mut vision = VisionHost::start(&sc, "realtime", "2hv", port);
    let agent = vision.child.as_ref().unwrap().child.id() as i32;
    let vrun = vision.run_id.clone();
    let run = common::ExecutiveRun::new(&sc, "realtime", "2hv")
        .in_turn(&turn)
        .duration(12.0)
        .args(&["--remote", "observer"])
        .args(&["--link-connect", &format!("tcp/127.0.0.1:{port}")]);
    let robot_run = run.run_id.clone();
    let kill = std::thread::spawn(move || {
        // Under way, the estimates coming over the link: the robot host's tick 1000.
        common::wait_for_tick(&robot_run, 1000, common::HANG, "the vision host's SIGKILL");
        // SAFETY: kill(2) on the process group the test's own child leads.
        unsafe { libc::kill(-agent, libc::SIGKILL) };
    });
    let robot = run.output();
    kill.join().unwrap();
    let _ = vision.child.take().unwrap().child.wait();
    let r = &robot.report;
    let faults = r["faults"].to_string();
    println!("{faults}");
    for want in [
        "observer (on the other host, through this host's link) missed its heartbeats for 300 ms",
        "silent for 2000 ms: declared hung, nothing of it came over the link: SIGKILL sent to this host's link",
        "observer was killed by signal 9",
        "restart policy `stop`: orderly stop of the rest",
    ] {
        assert!(faults.contains(want), "{want}: {faults}");
    }
    for p in ["plant", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    // Stopped in order well before its 12 s: the plant ended in its safe stop.
    assert_eq!(r["safe_stop"], true, "{}", robot.stderr);
    let recorded = r["recording"]["joint_state"]["recorded"].as_u64().unwrap();
    assert!(recorded < 11_000, "{recorded}");
    let rec = r["recording"].as_object().unwrap();
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        assert_eq!(row["lost"], 0, "{topic}: {row}");
    }
    assert_ne!(robot.code, 0);
    robot.nothing_left("robot host");
    // Nobody was left on the vision host to remove its files: `executive clean` does.
    common::clean_and_check(&vrun, "vision host");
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
    // A read-only link that cannot listen refuses the run before any process starts, naming
    // the flag; nothing of the run is left.
    let refused = common::ExecutiveRun::new(&sc, "lockstep", "2hq")
        .duration(0.1)
        .args(&["--monitor-listen", &format!("tcp/127.0.0.1:{port}")])
        .output();
    assert_eq!(refused.code, 2, "{}", refused.stderr);
    assert!(
        refused.stderr.contains("--monitor-listen")
            && refused
                .stderr
                .contains("the link exited with code 2 before it listened"),
        "{}",
        refused.stderr
    );
    assert!(refused.report.is_null());
    common::nothing_of_the_run_left(&refused.run_id, "refused run");
    drop(taken);
}

/// A monitoring host: `executive watch`, connected to the robot host's read-only link at
/// `port` (stopped if the test fails before it waits for it).
struct MonitoringHost {
    child: Option<common::Drained>,
    run_id: String,
    dir: PathBuf,
}

impl MonitoringHost {
    fn start(tag: &str, port: u16) -> Self {
        let run_id = format!("m{}{tag}", std::process::id() % 100_000);
        let dir = tmp(&format!("{tag}-monitor"));
        let child = Command::new(bin("executive"))
            .args(["watch", "--run-id", &run_id])
            .args(["--link-connect", &format!("tcp/127.0.0.1:{port}")])
            .arg("--out")
            .arg(&dir)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("executive watch starts");
        Self {
            child: Some(common::Drained::new(child)),
            run_id,
            dir,
        }
    }

    /// Its exit code and what it said.
    fn wait(mut self) -> (i32, String) {
        let child = self.child.take().unwrap();
        let o = child.output_within(common::HANG, "executive watch");
        (
            o.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    }
}

impl Drop for MonitoringHost {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            // SAFETY: kill(2) on our own child, not yet reaped.
            unsafe { libc::kill(c.child.id() as i32, libc::SIGTERM) };
            let _ = c.child.wait();
        }
    }
}

/// What a reader on the monitoring host saw, and what it tried.
struct OnTheMonitoringHost {
    joint_states: u64,
    final_seen: bool,
    stops_sent: u64,
}

/// A process of the monitoring host's own (this test's thread, in that host's iceoryx2):
/// reads the copied joint states until the final one, and meanwhile publishes STOP on the
/// run's control topic and a torque for the plant's next tick every 20 ms, none of which may
/// reach the robot host.
fn read_and_try_to_stop(run_id: &str) -> OnTheMonitoringHost {
    use iceoryx2::prelude::*;
    use runtime::contract::{
        Command as RunCommand, JointState, RunControl, TorqueCommand, flags, services,
    };
    let run = runtime::ipc::RunId::new(run_id).unwrap();
    let until = std::time::Instant::now() + std::time::Duration::from_secs(120);
    // Only once `executive watch` is up (its link has made the topics): before, it removes
    // whatever files of the run it finds as a dead run's, a node of this reader's among them.
    let cfg = run.config().unwrap();
    let name = ServiceName::new(services::JOINT_STATE).unwrap();
    while !ipc::Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe)
        .unwrap_or(false)
    {
        assert!(
            std::time::Instant::now() < until,
            "no topics on the monitoring host"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let node = runtime::ipc::node(&run, "intruder").unwrap();
    // The monitoring host's link makes the topics; until then there is nothing to open.
    let (js, mut control, mut torque) = loop {
        // Room for a second of states: this reader sleeps 20 ms between reads, longer when
        // the machine is loaded, and what it must see is what came, not its own pace.
        let js = runtime::ipc::Subscriber::<JointState>::create(&node, services::JOINT_STATE, 1024);
        let control = runtime::ipc::Publisher::<RunControl>::create(&node, services::RUN_CONTROL);
        let torque =
            runtime::ipc::Publisher::<TorqueCommand>::create(&node, services::TORQUE_COMMAND);
        if let (Ok(j), Ok(c), Ok(t)) = (js, control, torque) {
            break (j, c, t);
        }
        assert!(
            std::time::Instant::now() < until,
            "no topics on the monitoring host"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut seen = OnTheMonitoringHost {
        joint_states: 0,
        final_seen: false,
        stops_sent: 0,
    };
    let mut newest = 0;
    while !seen.final_seen && std::time::Instant::now() < until {
        while let Ok(Some(j)) = js.receive() {
            seen.joint_states += 1;
            seen.final_seen |= j.flags & flags::FINAL != 0;
            newest = j.seq;
        }
        // And a torque for the tick the plant waits for next.
        let _ = torque.publish(&TorqueCommand {
            seq: newest + 1,
            publish_ns: runtime::clock::now_ns(),
            tau: [50.0; runtime::contract::JOINTS],
            n: 6,
            ..Default::default()
        });
        seen.stops_sent += 1;
        let _ = control.publish(&RunControl {
            seq: seen.stops_sent,
            publish_ns: runtime::clock::now_ns(),
            command: RunCommand::Stop.code(),
            _reserved: 0,
            start_ns: 0,
        });
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    seen
}

/// Read-only copies for a monitoring host: a realtime run with the observer on the vision
/// host and `--monitor-listen`, and `executive watch` on a third "host" (a third iceoryx2
/// domain). Every topic arrives there, the estimates too (they come to the robot host over
/// the other link and go on from there); a reader there sees the joint states up to the final
/// one; STOPs and torques published there all along never reach the run, which goes to its
/// end.
#[test]
fn a_monitoring_host_gets_read_only_copies_and_cannot_stop_the_run() {
    let turn = common::one_realtime_run_at_a_time();
    let sc = across_the_link("2hm");
    let (vport, mport) = (free_port(), free_port());
    let vision = VisionHost::start(&sc, "realtime", "2hm", vport);
    let monitor = MonitoringHost::start("2hm", mport);
    let (mrun, mdir) = (monitor.run_id.clone(), monitor.dir.clone());
    let reader_run = mrun.clone();
    let reader = std::thread::spawn(move || read_and_try_to_stop(&reader_run));
    let robot = robot_host(
        &turn,
        &sc,
        "realtime",
        "2hm",
        vport,
        &[
            "--duration",
            "4",
            "--monitor-listen",
            &format!("tcp/127.0.0.1:{mport}"),
        ],
    );
    let seen = reader.join().expect("the monitoring host's reader");
    let (mcode, msaid) = monitor.wait();
    let (vcode, vsaid, vrun, _) = vision.wait();
    let r = &robot.report;
    println!(
        "monitoring host: {} joint states read, {} STOPs sent; {msaid}",
        seen.joint_states, seen.stops_sent
    );
    assert_eq!(vcode, 0, "vision host: {vsaid}");
    assert_eq!(mcode, 0, "monitoring host: {msaid}");
    assert!(
        seen.final_seen,
        "the final state never reached the monitoring host"
    );
    assert!(seen.stops_sent > 50, "{}", seen.stops_sent);
    // Not one STOP came in: the run went to its end, and its run log has the executive's
    // commands only, each by its own numbering: START, a RESUME for each heartbeat of the
    // observer's that came back after it was missed (the links share two vCPUs with the run
    // here), and a STOP when the plant's end came before the others' (the policy's orderly
    // stop of the rest).
    assert_eq!(
        r["recording"]["joint_state"]["recorded"], 4001,
        "{}",
        robot.stderr
    );
    let faults = r["faults"].to_string();
    let sent = 1
        + faults.matches("RESUME sent to the plant").count()
        + faults.matches("orderly stop").count();
    let control = &r["recording"]["run_control"];
    assert_eq!(control["recorded"], sent, "{control}\n{faults}");
    assert_eq!(control["published"], sent, "{control}");
    assert_eq!(control["publisher_restarts"], 0, "{control}");
    // Nor one of the torques published there: the controller's alone were recorded (one with
    // each telemetry sample).
    assert_eq!(
        r["recording"]["torque_command"]["recorded"],
        r["recording"]["controller_telemetry"]["recorded"],
        "{}",
        r["recording"]
    );
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", robot.stderr);
    }
    let m = &r["monitor_link"];
    assert_eq!(m["exit"], 0, "{m}");
    assert_eq!(m["ended_during_run"], false, "{m}");
    let link = runtime::summary::LinkSummary::read(&mdir).expect("the watch's link.json");
    for topic in [
        "joint_state",
        "camera_frame",
        "pose_estimate",
        "torque_command",
        "controller_telemetry",
        "ground_truth",
    ] {
        let here = r["recording"][topic]["recorded"].as_u64().unwrap();
        let there = link.received.get(topic).copied().unwrap_or(0);
        // What the robot host recorded, but for what the monitoring host's inbox could not
        // hold (the carrier drops beyond 64 a topic and says so).
        assert!(
            there <= here && there * 10 >= here * 9,
            "{topic}: {there} came of the {here} recorded: {:?}",
            link.received
        );
    }
    // The STOPs published on the monitoring host are not counted as having come from the run.
    assert!(
        link.received["run_control"] <= sent as u64,
        "{:?}",
        link.received
    );
    assert!(seen.joint_states >= 3600, "{}", seen.joint_states);
    robot.nothing_left("robot host");
    common::nothing_of_the_run_left(&vrun, "vision host");
    common::nothing_of_the_run_left(&mrun, "monitoring host");
}
