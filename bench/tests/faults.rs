//! One test per injected fault, through the real processes: the reaction, the report's fault
//! list and flags, no NaN in the recorded state, nothing left behind. Lockstep where the fault
//! can be placed deterministically, realtime otherwise.

mod common;
use common::{ExecutiveRun, bin};

use runtime::ipc::RunId;
use std::path::PathBuf;
use std::process::Command;

struct Run {
    code: i32,
    report: serde_json::Value,
    csv: String,
    stderr: String,
    /// What the MCAP project's own reader found in run.mcap (scripts/check_mcap.py).
    log: serde_json::Value,
    /// The run's output folder.
    dir: std::path::PathBuf,
}

fn shipped() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/puma-eye-in-hand.toml"
    ))
}

/// A copy of puma-eye-in-hand with `replace` applied and `append` (TOML tables) added.
fn variant(tag: &str, replace: &[(&str, &str)], append: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(shipped()).unwrap();
    for (a, b) in replace {
        assert!(text.contains(a), "{a} is not in the scenario");
        text = text.replace(a, b);
    }
    text.push_str(append);
    let path = std::env::temp_dir().join(format!("vfx-test-{}-{tag}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

/// This shared VM stalls a vCPU for 20 ms and more now and then (cyclictest here: a max of
/// 7.6 ms alone, and the plant catches up tick by tick after a stall); with the shipped
/// `safe_stop_after = 20` that puts the plant in its safe stop, and a loaded run can spend
/// the shipped `miss_budget = 100` — correctly, but that is not what the restart tests are
/// about, and it would fail them for the machine's reasons. Every miss is still counted and
/// reported; the budget and the safe stop have tests of their own.
use common::TOLERANT;

fn run(mode: &str, duration: f64, faults: &[&str], tag: &str) -> Run {
    run_with(&shipped(), mode, duration, faults, &[], tag)
}

fn run_with(
    scenario: &std::path::Path,
    mode: &str,
    duration: f64,
    faults: &[&str],
    extra: &[&str],
    tag: &str,
) -> Run {
    let mut run = ExecutiveRun::new(scenario, mode, &format!("fault-{tag}"))
        .duration(duration)
        .args(extra);
    for f in faults {
        run = run.args(&["--fault", f]);
    }
    let done = run.output();
    let r = Run {
        code: done.code,
        report: done.report.clone(),
        csv: std::fs::read_to_string(done.dir.join("trajectory.csv")).unwrap_or_default(),
        stderr: done.stderr.clone(),
        log: common::check_mcap(&done.dir.join("run.mcap")),
        dir: done.dir.clone(),
    };
    // The run log is a complete MCAP file, whatever the fault, and holds what the report says
    // was recorded; no non-finite value in the recorded state.
    common::log_matches_report(&r.log, &r.report, tag);
    for topic in ["/vfx/joint_state", "/vfx/ground_truth"] {
        assert_eq!(
            r.log["channels"][topic]["nonfinite"],
            serde_json::json!({}),
            "{tag}: {topic}"
        );
    }
    // Nothing of the run is left: no process, no iceoryx2 file.
    done.nothing_left(tag);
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
    // Two of them: each spoils one frame.
    let r = run("lockstep", 1.5, &["nan-frame@0.5", "nan-frame@1.0"], "nan");
    assert_eq!(r.report["camera"]["rejected"], 2, "{}", r.stderr);
    assert_eq!(r.report["processes"]["observer"]["exit"], 0);
    assert_eq!(r.report["safe_stop"], false);
    no_nan_in_state(&r);
    // A rejected frame changes nothing: u_e is held from the last accepted frame across it,
    // so at each fault the correction stays the same for two frame periods instead of one.
    let gaps = held_spans(&r, "u_e1");
    for at in [0.5, 1.0] {
        let held = gaps
            .iter()
            .filter(|(t0, _)| (at - 0.02..at + 0.04).contains(t0))
            .max_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap_or_else(|| panic!("no u_e change near {at} s: {gaps:?}"));
        assert!(
            held.1 > 1.5 / 60.0,
            "u_e held {} s from {} s",
            held.1,
            held.0
        );
    }
    let nominal = gaps.iter().filter(|(t0, _)| (0.2..0.45).contains(t0));
    assert!(nominal.clone().count() > 10);
    assert!(
        nominal.into_iter().all(|(_, d)| *d < 1.5 / 60.0),
        "{gaps:?}"
    );
}

/// The spans (start in s, length in s) over which a recorded column stays the same.
fn held_spans(r: &Run, name: &str) -> Vec<(f64, f64)> {
    let t = column(r, "t");
    let x = column(r, name);
    let changes: Vec<f64> = (1..x.len())
        .filter(|&k| x[k] != x[k - 1])
        .map(|k| t[k])
        .collect();
    changes.windows(2).map(|w| (w[0], w[1] - w[0])).collect()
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
    // No frame, no correction: u_e is held for 1/K_e after the last frame (it has applied
    // the error that frame measured), then zero until frames come back...
    let t = column(&r, "t");
    let ue = column(&r, "u_e1");
    let gaps = held_spans(&r, "u_e1");
    let hold = 1.0 / 10.0; // puma-eye-in-hand's K_e
    let held = gaps
        .iter()
        .find(|(t0, _)| (0.49..0.52).contains(t0))
        .unwrap_or_else(|| panic!("{gaps:?}"));
    assert!(
        (held.0 + held.1 - (0.5 + hold)).abs() < 0.025,
        "{held:?} {gaps:?}"
    );
    let zero: Vec<f64> = t
        .iter()
        .zip(&ue)
        .filter(|(t, _)| (0.5 + hold + 0.02..0.8).contains(*t))
        .map(|(_, u)| *u)
        .collect();
    assert!(
        !zero.is_empty() && zero.iter().all(|u| *u == 0.0),
        "{zero:?}"
    );
    // ... while the estimate runs on the motion model: the true relative pose moves by more
    // than a centimetre over the drop, the estimate stays within a few millimetres of it (a
    // frozen estimate would be off by the whole motion), and it is back within 0.2 mm after.
    let t = column(&r, "t");
    let pos = column(&r, "pos_err_m");
    let est = column(&r, "est_pos_err_m");
    let at = |s: f64| t.iter().position(|x| *x >= s).unwrap();
    let (a, b) = (at(0.5), at(0.8));
    assert!((pos[a] - pos[b]).abs() > 0.01, "{} -> {} m", pos[a], pos[b]);
    let worst = est[a..b].iter().fold(0.0f64, |m, e| m.max(*e));
    assert!(
        worst < 0.005,
        "estimation error up to {worst} m during the drop"
    );
    assert!(
        est[est.len() - 1] < 2e-4,
        "estimation error {} m at the end",
        est[est.len() - 1]
    );
}

/// Through the real processes: frames lost from 1 s to the end of a 10 s run. The observer
/// declares vision lost, the controller holds the posture, and the plant safe-stops when the
/// hold has lasted `vision.safe_stop_after_s`; the plant says why, the run fails, and the
/// report names the loss with the stop. No joint reaches a limit.
#[test]
fn a_loss_longer_than_the_stop_time_ends_in_the_vision_safe_stop() {
    let r = run("lockstep", 10.0, &["drop-frames@1:9"], "vloss");
    assert_ne!(r.code, 0, "the run fails: {}", r.stderr);
    assert!(
        r.stderr
            .contains("the controller held for vision lost on 6000 ticks in a row"),
        "{}",
        r.stderr
    );
    assert_eq!(r.report["safe_stop"], true);
    let v = &r.report["vision"];
    assert_eq!(v["losses"], 1, "{v}");
    let e = &v["episodes"][0];
    let lost = e["lost_s"].as_f64().unwrap();
    let stop = e["safe_stop_s"].as_f64().unwrap();
    // 0.2 s without a frame, then 6 s of hold (the defaults).
    assert!(
        (lost - e["last_frame_s"].as_f64().unwrap() - 0.2).abs() < 0.003,
        "{e}"
    );
    assert!((stop - lost - 6.0).abs() < 0.003, "{e}");
    assert_eq!(e["back_s"], serde_json::Value::Null, "{e}");
    assert_eq!(v["joint_limits"]["joint_limit_ticks"], 0, "{v}");
    // The run log, read by the MCAP project's own reader: the last estimate says lost, its
    // age the whole loss.
    let last = &r.log["channels"]["/vfx/pose_estimate"]["last"];
    assert_eq!(last["vision"], 1, "{last}");
    assert!(
        last["vision_age_ns"].as_u64().unwrap() > 8_900_000_000,
        "{last}"
    );
    let txt = std::fs::read_to_string(r.dir.join("report.txt")).unwrap();
    assert!(
        txt.contains("vision: 1 loss(es)") && txt.contains(", safe stop at "),
        "{txt}"
    );
    no_nan_in_state(&r);
}

#[test]
fn a_nan_torque_puts_the_plant_in_its_safe_stop_and_fails_the_run() {
    let r = run(
        "lockstep",
        1.5,
        &["nan-torque@0.5", "nan-torque@1.0"],
        "nant",
    );
    assert_eq!(r.report["safe_stop"], true, "{}", r.stderr);
    assert_eq!(r.code, 1);
    assert!(
        r.stderr.contains("non-finite torque for tick 500"),
        "{}",
        r.stderr
    );
    // The log keeps what the controller sent (two NaN commands, six joints each); the plant
    // integrated none of it, and flagged each refusal (TORQUE_REJECTED) in the next state.
    assert_eq!(
        r.log["channels"]["/vfx/torque_command"]["nonfinite"],
        serde_json::json!({ "tau": 12 })
    );
    assert_eq!(
        r.log["channels"]["/vfx/joint_state"]["flag_counts"]["8"], 2,
        "{}",
        r.log["channels"]["/vfx/joint_state"]["flag_counts"]
    );
    // At once: the state that follows each NaN torque (ticks 500 and 1000) is the first in the
    // safe stop and carries the refusal; none before it is in the safe stop, and no other
    // state carries a refusal.
    let states = common::check_mcap_with(&r.dir.join("run.mcap"), &["--states"]);
    let flags: Vec<(u64, u32)> = states["joint_states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            let s = s.as_array().unwrap();
            (
                s[0].as_u64().unwrap(),
                s[s.len() - 1].as_u64().unwrap() as u32,
            )
        })
        .collect();
    use runtime::contract::flags::{SAFE_STOP, TORQUE_REJECTED};
    let first_stop = flags.iter().find(|(_, f)| f & SAFE_STOP != 0).map(|s| s.0);
    assert_eq!(first_stop, Some(501), "the first state in the safe stop");
    let rejected: Vec<u64> = flags
        .iter()
        .filter(|(_, f)| f & TORQUE_REJECTED != 0)
        .map(|s| s.0)
        .collect();
    assert_eq!(rejected, vec![501, 1001], "the states that carry a refusal");
    no_nan_in_state(&r);
}

#[test]
fn late_torques_lead_to_the_safe_stop_after_the_budget_of_consecutive_misses() {
    // 40 torques held back past the deadline from tick 500; the safe stop after 30
    // consecutive misses (a VM stall would need 30 ms to do the same).
    let path = variant(
        "late",
        &[("safe_stop_after = 20 ", "safe_stop_after = 30 ")],
        "",
    );
    let r = run_with(&path, "realtime", 2.0, &["late-torque@0.5:40"], &[], "late");
    let misses = r.report["deadlines"]["torque_round_trip"]["misses"]
        .as_u64()
        .unwrap();
    assert!(misses >= 30, "{misses} misses");
    assert_eq!(r.report["safe_stop"], true, "{}", r.stderr);
    assert!(
        r.stderr.contains("consecutive torque misses"),
        "{}",
        r.stderr
    );
    // ... and it is the fault's doing: the safe stop comes inside the injected window, at the
    // 30th miss of a run the window is part of. A stall can only have begun the run earlier
    // (a miss at tick 499 on a busy VM: then the stop is at 528); it cannot move the stop
    // outside the window or change the budget.
    let tick_after = |prefix: &str, end: char| -> u64 {
        r.stderr
            .split(prefix)
            .nth(1)
            .and_then(|t| t.split(end).next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("no `{prefix}` in: {}", r.stderr))
    };
    let tick = tick_after("consecutive torque misses at tick ", ' ');
    let first = tick_after("(the first at tick ", ')');
    assert_eq!(
        tick + 1 - first,
        30,
        "the run of misses: ticks {first}..={tick}"
    );
    assert!(
        first <= 500,
        "the run began at tick {first}, after the window's first"
    );
    assert!((500..540).contains(&tick), "safe stop at tick {tick}");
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
    // The plant stops in order: 1 if its own misses put it in the safe stop before the STOP
    // came (which depends on how fast the executive notices), 0 if the STOP did; never killed.
    let plant_exit = r.report["processes"]["plant"]["exit"].as_i64();
    let cause = r.report["nodes"]["plant"]["safe_stop_cause"].as_str();
    assert!(
        matches!(
            (plant_exit, cause),
            (Some(1), Some("torque misses")) | (Some(0), Some("stop"))
        ),
        "plant exit {plant_exit:?}, safe stop cause {cause:?}: {}",
        r.report["processes"]
    );
    assert_eq!(r.report["processes"]["observer"]["exit"], 0);
    assert_eq!(r.report["passed"], false);
    assert_eq!(r.code, 1);
    // The robot is never without a safe torque: the plant held the last one, then the STOP
    // put it in its safe stop, where it stayed to the end (and the log's last state says so).
    let w = &r.report["fault_windows"][0];
    assert!(
        w["safe_stop_ticks_1s_after"].as_u64().unwrap() >= 200,
        "{w}"
    );
    let flags = r.log["channels"]["/vfx/joint_state"]["last"]["flags"]
        .as_u64()
        .unwrap();
    assert_eq!(
        flags & 0b10_0001,
        0b10_0001,
        "SAFE_STOP and FINAL in {flags:#x}"
    );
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

fn column(r: &Run, name: &str) -> Vec<f64> {
    let head: Vec<&str> = r.csv.lines().next().unwrap().split(',').collect();
    let c = head.iter().position(|h| *h == name).unwrap();
    r.csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn a_killed_observer_is_restarted_rejoins_and_the_loop_converges_again() {
    let path = variant("restart-obs", &TOLERANT, "");
    let r = run_with(
        &path,
        "realtime",
        10.0,
        &["kill@3:observer"],
        &["--on-failure", "restart"],
        "rsobs",
    );
    let f = faults(&r);
    for want in [
        "injected: SIGKILL to observer",
        "observer was killed by signal 9",
        "iceoryx2 resources of 1 dead node(s) removed",
        "restart policy: observer started again (restart 1 of 3)",
        "observer rejoined at tick",
    ] {
        assert!(f.iter().any(|x| x.contains(want)), "{want}: {f:?}");
    }
    let obs = &r.report["processes"]["observer"];
    assert_eq!(obs["restarts"], 1, "{obs}");
    assert_eq!(obs["incarnations"][0]["exit"], -9, "{obs}");
    assert_eq!(obs["exit"], 0, "{obs}");
    assert_eq!(r.report["nodes"]["observer"]["rejoined"], true);
    // While the observer was gone the controller held (stale estimate), so the plant never
    // needed its safe stop.
    let w = &r.report["fault_windows"][0];
    assert!(w["hold_ticks_1s_after"].as_u64().unwrap() > 0, "{w}");
    assert_eq!(r.report["safe_stop_entered"], false, "{}", r.stderr);
    // Nothing lost on any topic (first: a row missing the new observer's estimates would
    // show here before it shows in the errors below).
    let rec = r.report["recording"].as_object().unwrap();
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        assert_eq!(row["lost"], 0, "{topic}: {row}");
    }
    // The restarted observer starts again from the scenario's initial estimate at the tick it
    // rejoined (frames captured before it are refused): the estimation error jumps there,
    // then the loop converges again within the run. The README's figures: the jump is to
    // about 14 cm (the scenario's initial estimate error against the pose at 3 s), and it is
    // back under 1 mm within 0.5 s.
    let e = column(&r, "est_pos_err_m");
    let t = column(&r, "t");
    let k_rejoin: usize = f
        .iter()
        .find_map(|x| x.split("observer rejoined at tick ").nth(1))
        .and_then(|x| x.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no rejoin tick: {f:?}"));
    assert!(e.len() > k_rejoin + 500 && t[k_rejoin] == k_rejoin as f64 * 0.001);
    let before = e[t.iter().position(|x| *x >= 2.9).unwrap()];
    let jump = e[k_rejoin];
    println!(
        "rejoined at tick {k_rejoin}: estimation error {before} m before, {jump} m there, {} m the tick before",
        e[k_rejoin - 1]
    );
    assert!(jump > 10.0 * before, "{before} m, then {jump} m");
    assert!((0.10..0.20).contains(&jump), "{jump} m at the rejoin");
    let back = (k_rejoin..e.len())
        .find(|&k| e[k] < 1e-3)
        .map(|k| t[k] - t[k_rejoin])
        .unwrap_or(f64::INFINITY);
    assert!(back <= 0.5, "back under 1 mm {back} s after the rejoin");
    assert_eq!(r.report["converged"], true, "{}", r.report["final"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    // The estimate's numbering started again with the new observer, and the killed one is
    // counted up to its last recorded sample.
    assert_eq!(rec["pose_estimate"]["publisher_restarts"], 1);
    assert!(
        rec["pose_estimate"]["note"]
            .as_str()
            .is_some_and(|n| n.contains("observer left no count of its own")),
        "{}",
        rec["pose_estimate"]
    );
    no_nan_in_state(&r);
}

#[test]
fn a_killed_controller_is_restarted_and_the_plant_leaves_its_safe_stop() {
    let r = run_with(
        &shipped(),
        "realtime",
        4.0,
        &["kill@1.5:controller"],
        &["--on-failure", "restart"],
        "rsctl",
    );
    let f = faults(&r);
    assert!(
        f.iter()
            .any(|x| x.contains("controller rejoined at tick")
                && x.contains("RESUME sent to the plant")),
        "{f:?}"
    );
    // Dead for longer than 20 periods: the plant held the last torque, then went to its safe
    // stop (gravity compensation and damping), and left it on the RESUME.
    assert_eq!(r.report["safe_stop_entered"], true, "{}", r.stderr);
    assert!(
        r.report["nodes"]["plant"]["resumes"].as_u64().unwrap() >= 1,
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains("leaving the safe stop"), "{}", r.stderr);
    let w = &r.report["fault_windows"][0];
    assert!(w["safe_stop_ticks_1s_after"].as_u64().unwrap() > 0, "{w}");
    assert_eq!(r.report["processes"]["controller"]["restarts"], 1);
    no_nan_in_state(&r);
}

#[test]
fn in_lockstep_a_restarted_process_gets_the_current_tick_and_the_run_completes() {
    // Lockstep: everyone waits for the tick's inputs, so a restarted process must be handed
    // the state (or estimate) already published, from the topic's history.
    let r = run_with(
        &shipped(),
        "lockstep",
        3.0,
        &["kill@1:observer", "kill@2:controller"],
        &["--on-failure", "restart"],
        "rslck",
    );
    let f = faults(&r);
    for want in ["observer rejoined at tick", "controller rejoined at tick"] {
        // The processes' own words too: a plant that ends the run by itself says why there.
        assert!(
            f.iter().any(|x| x.contains(want)),
            "{want}: {f:?}\n{}",
            r.stderr
        );
    }
    // Waiting for an input is not hanging: nobody was declared hung.
    assert!(!f.iter().any(|x| x.contains("hung")), "{f:?}");
    // At the tick it left: nothing advances in lockstep while a process is gone, so the
    // restarted process's first tick is the newest state when it died (the executive notes
    // the death at the newest state it has recorded, which may be one behind the plant's).
    let tick_after = |who: &str, what: &str| -> u64 {
        f.iter()
            .find_map(|x| x.strip_prefix(&format!("{who} {what} at tick ")))
            .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("{who} {what}: {f:?}"))
    };
    for who in ["observer", "controller"] {
        let died = tick_after(who, "was killed by signal 9");
        let rejoined = tick_after(who, "rejoined");
        assert!(
            (died..=died + 1).contains(&rejoined),
            "{who} died at tick {died}, rejoined at {rejoined}"
        );
    }
    assert_eq!(r.report["restarts"], 2);
    assert_eq!(r.report["ticks"], 3001, "every tick is there");
    assert_eq!(r.report["safe_stop_entered"], false);
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r.report["processes"][p]["exit"], 0, "{p}: {}", r.stderr);
    }
    no_nan_in_state(&r);
}

/// With a camera at the plant's rate every state announces a frame. An observer killed in
/// lockstep and started again gets its first state from the topic's history, but not that
/// state's frame, which went out before it subscribed: waiting for it outlasted the plant's
/// wait for the torque, and the plant ended the run. (With the 60 Hz camera the same happened
/// only when the kill fell on a frame's tick, 1 run in 17.)
#[test]
fn in_lockstep_a_restarted_observer_does_not_wait_for_the_frame_it_joined_after() {
    let paper = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-ideal.toml"
    ));
    let text = std::fs::read_to_string(&paper).unwrap();
    assert!(
        text.contains("rate_hz = 1000.0"),
        "paper-ideal's camera is not at 1 kHz"
    );
    let r = run_with(
        &paper,
        "lockstep",
        2.0,
        &["kill@1:observer"],
        &["--on-failure", "restart"],
        "rsfrm",
    );
    let f = faults(&r);
    assert!(
        f.iter().any(|x| x.contains("observer rejoined at tick")),
        "{f:?}\n{}",
        r.stderr
    );
    assert!(!r.stderr.contains("no torque for tick"), "{}", r.stderr);
    assert_eq!(r.report["ticks"], 2001, "every tick is there: {}", r.stderr);
    assert_eq!(r.report["safe_stop_entered"], false);
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r.report["processes"][p]["exit"], 0, "{p}: {}", r.stderr);
    }
}

#[test]
fn restarts_are_bounded_and_the_plant_is_never_restarted() {
    let path = variant(
        "restart-bound",
        &TOLERANT,
        "\n[supervision]\non_failure = \"restart\"\nmax_restarts = 1\n",
    );
    let r = run_with(
        &path,
        "realtime",
        4.0,
        &["kill@1:observer", "kill@2:observer"],
        &[],
        "rsbnd",
    );
    let f = faults(&r);
    assert!(f.iter().any(|x| x.contains("restart 1 of 1")), "{f:?}");
    assert!(
        f.iter()
            .any(|x| x.contains("no restart left (1 of 1 used): orderly stop of the rest")),
        "{f:?}"
    );
    assert_eq!(r.report["restarts"], 1);
    assert_eq!(r.code, 1);
    // The orderly stop leaves the robot in its safe stop, and the log says so last.
    let last = &r.log["channels"]["/vfx/joint_state"]["last"];
    let flags = last["flags"].as_u64().unwrap();
    assert_eq!(flags & 1, 1, "SAFE_STOP in {flags:#x}");
    assert_eq!(flags & (1 << 5), 1 << 5, "FINAL in {flags:#x}");

    let r = run_with(&path, "realtime", 3.0, &["kill@1:plant"], &[], "rsplt");
    let f = faults(&r);
    assert!(
        f.iter().any(|x| x.contains("the plant is never restarted")),
        "{f:?}"
    );
    assert_eq!(r.report["restarts"], 0);
    assert_eq!(r.report["processes"]["plant"]["exit"], -9);
    for p in ["observer", "controller"] {
        assert_eq!(r.report["processes"][p]["exit"], 0, "{p}");
    }
}

#[test]
fn under_restart_a_stall_that_put_the_plant_in_its_safe_stop_is_resumed_from() {
    // The controller silent for 0.4 s: the plant holds, then goes to its safe stop; when the
    // controller's heartbeat is back the executive sends RESUME and the loop goes on.
    let r = run_with(
        &shipped(),
        "realtime",
        4.0,
        &["stall@1:controller:0.4"],
        &["--on-failure", "restart"],
        "rsstl",
    );
    let f = faults(&r);
    assert!(
        f.iter()
            .any(|x| x.contains("controller heartbeat back")
                && x.contains("RESUME sent to the plant")),
        "{f:?}"
    );
    assert_eq!(r.report["safe_stop_entered"], true, "{}", r.stderr);
    assert!(r.report["nodes"]["plant"]["resumes"].as_u64().unwrap() >= 1);
    assert_eq!(r.report["restarts"], 0);
    no_nan_in_state(&r);
}

#[test]
fn two_processes_killed_at_the_same_moment_are_both_handled() {
    let r = run_with(
        &shipped(),
        "realtime",
        3.0,
        &["kill@1:controller", "kill@1:plant"],
        &["--on-failure", "restart"],
        "rstwo",
    );
    let f = faults(&r);
    for want in [
        "plant was killed by signal 9",
        "controller was killed by signal 9",
        "the plant is never restarted",
    ] {
        assert!(f.iter().any(|x| x.contains(want)), "{want}: {f:?}");
    }
    assert_eq!(r.report["processes"]["plant"]["exit"], -9);
    assert_eq!(r.report["processes"]["observer"]["exit"], 0);
    // With the plant gone, the misses come from the recorded states' flags.
    assert!(
        r.report["deadlines_budget"]["counted_from"]
            .as_str()
            .unwrap()
            .contains("TORQUE_MISSED flags"),
        "{}",
        r.report["deadlines_budget"]
    );
}

#[test]
fn a_process_silent_past_hung_after_ms_is_killed_and_restarted() {
    let path = variant(
        "restart-hung",
        &TOLERANT,
        "\n[supervision]\non_failure = \"restart\"\nhung_after_ms = 800\n",
    );
    let r = run_with(
        &path,
        "realtime",
        4.0,
        &["stall@1:observer:2.5"],
        &[],
        "rshung",
    );
    let f = faults(&r);
    for want in [
        "observer missed its heartbeats for 300 ms",
        "observer silent for 800 ms: declared hung, sent SIGKILL",
        "observer was killed by signal 9",
        "observer started again",
        "observer rejoined",
    ] {
        assert!(f.iter().any(|x| x.contains(want)), "{want}: {f:?}");
    }
    assert_eq!(r.report["processes"]["observer"]["exit"], 0);
    no_nan_in_state(&r);
}

#[test]
fn another_unix_user_cannot_join_a_run_or_publish_on_its_torque_topic() {
    let _turn = common::one_realtime_run_at_a_time();
    use std::os::unix::fs::PermissionsExt;
    let run_id = format!("u{}", std::process::id() % 100_000);
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-otheruser", std::process::id()));
    // Undisturbed means by the other user: a VM stall must not end it in the safe stop.
    let scenario = variant("otheruser", &TOLERANT, "");
    let exec = common::Started::spawn(
        Command::new(bin("executive"))
            .arg("run")
            .arg(&scenario)
            .args(["--duration", "3", "--quiet", "--run-id", &run_id])
            .arg("--out")
            .arg(&dir)
            .stdout(std::process::Stdio::null()),
    );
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
    if runtime::owned::euid() == 0 {
        // The run's segments cannot even be opened by another user.
        let ours = std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .find(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .expect("a segment of the run");
        let read = Command::new("runuser")
            .args(["-u", "nobody", "--", "head", "-c", "1"])
            .arg(ours.path())
            .output()
            .expect("runuser exists");
        assert!(!read.status.success(), "nobody read {:?}", ours.path());
        assert!(
            String::from_utf8_lossy(&read.stderr).contains("Permission denied"),
            "{}",
            String::from_utf8_lossy(&read.stderr)
        );
        // A controller started as `nobody` with the run's id lands in nobody's own iceoryx2
        // namespace (its prefix and root carry its uid): it never reaches the run. It waits
        // there for a START that no executive of its own sends, until it is stopped.
        let mut theirs = Command::new("runuser")
            .args(["-u", "nobody", "--"])
            .arg(bin("controller"))
            .arg("--scenario")
            .arg(&scenario)
            .args([
                "--run-id",
                &run_id,
                "--mode",
                "realtime",
                "--run-dir",
                "/tmp",
            ])
            .current_dir("/tmp")
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("runuser exists");
        let theirs_prefix = format!("vfx65534_{run_id}_");
        let t0 = std::time::Instant::now();
        let mut seen = false;
        while !seen && t0.elapsed().as_secs() < 20 && theirs.try_wait().unwrap().is_none() {
            seen = std::fs::read_dir("/dev/shm")
                .unwrap()
                .flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with(&theirs_prefix));
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        assert!(seen, "nobody's controller made no node of its own");
        let _ = Command::new("pkill")
            .args(["-TERM", "-u", "nobody", "-f", &format!("run-id {run_id}")])
            .status();
        let out = theirs.wait_with_output().unwrap();
        let _ = Command::new("runuser")
            .args(["-u", "nobody", "--"])
            .arg(bin("executive"))
            .args(["clean", "--run-id", &run_id])
            .current_dir("/tmp")
            .output();
        assert!(
            !String::from_utf8_lossy(&out.stderr).contains("panicked"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    } else {
        panic!("not root: the other-user half of this test needs runuser (CI runs as root)");
    }
    exec.wait();
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    for p in ["plant", "observer", "controller"] {
        assert_eq!(
            report["processes"][p]["exit"], 0,
            "{p}: the run must be undisturbed"
        );
    }
}
