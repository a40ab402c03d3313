//! The run log (run.mcap) read back with the MCAP project's own Python reader and ROS 2
//! decoder: complete, decodable through its schemas, every sample the processes published,
//! and still complete after Ctrl-C.

mod common;
use common::{ExecutiveRun, bin, check_mcap, check_mcap_with, log_matches_report};

use std::path::PathBuf;
use std::process::Command;

fn scenario() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/puma-eye-in-hand.toml"
    ))
}

fn report(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

/// `executive run SCENARIO` in `mode` for `seconds`, quiet, under `run_id`, writing to `dir`,
/// once it has said the run started.
fn started(
    scenario: &std::path::Path,
    mode: &str,
    seconds: &str,
    run_id: &str,
    dir: &std::path::Path,
) -> common::Started {
    common::Started::spawn(
        Command::new(bin("executive"))
            .arg("run")
            .arg(scenario)
            .args(["--mode", mode, "--quiet", "--duration", seconds])
            .args(["--run-id", run_id])
            .arg("--out")
            .arg(dir)
            .stdout(std::process::Stdio::null()),
    )
}

/// Every topic: the publishers' own counts equal what the log holds.
fn nothing_lost(r: &serde_json::Value) {
    let rec = r["recording"].as_object().unwrap();
    let topics: Vec<_> = rec.iter().filter(|(_, v)| v.is_object()).collect();
    assert_eq!(topics.len(), 8, "{rec:?}");
    for (topic, row) in topics {
        assert!(row["published"].is_u64(), "{topic}: {row}");
        assert_eq!(row["published"], row["recorded"], "{topic}: {row}");
        assert_eq!(row["lost"], 0, "{topic}: {row}");
    }
}

#[test]
fn a_nominal_run_log_has_every_sample_and_decodes_through_its_schemas() {
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-mcap", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = ExecutiveRun::new(&scenario(), "lockstep", "mcap")
        .duration(2.0)
        .output();
    let run_id = out.run_id.clone();
    let r = report(&dir);
    // Two seconds are too short to converge: that, and only that, fails the run (exit 1).
    assert_eq!(r["converged"], false);
    assert_eq!(out.code, 1, "{}", out.stderr);
    nothing_lost(&r);
    assert_eq!(r["recording"]["joint_state"]["recorded"], 2001);
    let log = check_mcap_with(&dir.join("run.mcap"), &["--states"]);
    log_matches_report(&log, &r, "nominal");
    assert_eq!(log["profile"], "ros2");
    assert_eq!(
        log["attachments"],
        serde_json::json!(["scenario.toml", "robot.urdf"])
    );
    assert_eq!(log["metadata"]["run"]["scenario"], "puma-eye-in-hand");
    assert_eq!(log["metadata"]["run"]["run_id"], run_id.as_str());
    let js = &log["channels"]["/vfx/joint_state"];
    assert_eq!(js["schema"], "vfx_msgs/msg/JointState");
    assert_eq!(
        (js["first_seq"].as_u64(), js["last_seq"].as_u64()),
        (Some(0), Some(2000))
    );
    // The values decoded by the ROS 2 decoder are the ones in the report's trajectory, at
    // every tick.
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let states = log["joint_states"].as_array().expect("joint states");
    assert_eq!(states.len(), rows.len());
    for (k, (st, row)) in states.iter().zip(&rows).enumerate() {
        let st: Vec<u64> = st
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect();
        assert_eq!(st[0], k as u64);
        let csv_bits: Vec<u64> = row[1..13].iter().map(|x| x.to_bits()).collect();
        assert_eq!(st[1..13], csv_bits[..], "tick {k}: q and qd");
    }
    let last = rows.last().unwrap();
    for i in 0..6 {
        assert_eq!(js["last"]["q"][i].as_f64(), Some(last[1 + i]), "q{}", i + 1);
        assert_eq!(
            js["last"]["qd"][i].as_f64(),
            Some(last[7 + i]),
            "qd{}",
            i + 1
        );
    }
    let tel = &log["channels"]["/vfx/controller_telemetry"]["last"];
    // θ-sized: 12 per joint of the largest arm; the Puma's 72 first, the rest zero.
    let u_s = tel["u_s"].as_array().unwrap();
    assert_eq!(u_s.len(), 84);
    assert!(u_s[72..].iter().all(|x| x.as_f64() == Some(0.0)), "{u_s:?}");
    assert!(u_s[..72].iter().any(|x| x.as_f64() != Some(0.0)), "{u_s:?}");
    assert_eq!(tel["seq"], 2000);
    let frames = &log["channels"]["/vfx/camera_frame"]["last"];
    assert_eq!(frames["visibility"].as_array().map(|a| a.len()), Some(16));
    assert_eq!(frames["n"], 5);
    viewer_channels_follow_the_recording(&dir.join("run.mcap"), &log, 2001);
    layout_names_only_channels_the_log_has(&log);
}

/// Every topic the shipped Foxglove layout (docs/foxglove-layout.json) shows is a channel of
/// the run log, recorded or derived.
fn layout_names_only_channels_the_log_has(log: &serde_json::Value) {
    fn strings<'a>(v: &'a serde_json::Value, out: &mut Vec<&'a str>) {
        match v {
            serde_json::Value::String(s) => out.push(s),
            serde_json::Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
            serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| {
                out.push(k);
                strings(x, out)
            }),
            _ => {}
        }
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove-layout.json");
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut all = vec![];
    strings(&layout, &mut all);
    let topics: Vec<&str> = all
        .into_iter()
        .filter(|s| s.starts_with('/'))
        .map(|s| s.split('.').next().unwrap())
        .collect();
    assert!(topics.len() >= 6, "{topics:?}");
    for t in topics {
        assert!(
            log["channels"].get(t).is_some() || log["derived"].get(t).is_some(),
            "the layout shows {t}, which the log does not have"
        );
    }
}

/// The standard channels for viewers, read back independently (MCAP's reader, the ROS 2
/// decoder, an XML parser: `scripts/check_viewer_channels.py`): `/joint_states` with the
/// URDF's joint names and the recorded q to the bit, one per recorded state; `/tf` forms one
/// tree rooted at `world` whose camera is the ground truth's; the URDF is there and its own
/// chain with the recorded q puts the camera where the ground truth has it.
fn viewer_channels_follow_the_recording(path: &std::path::Path, log: &serde_json::Value, n: u64) {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scripts/check_viewer_channels.py"
    );
    let o = Command::new("python3")
        .arg(script)
        .arg(path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names = serde_json::json!(["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]);
    assert_eq!(v["recorded"]["/vfx/joint_state"], n, "{v}");
    let js = &v["joint_states"];
    assert_eq!(
        (&js["count"], &js["names"]),
        (&serde_json::json!(n), &names),
        "{v}"
    );
    assert_eq!(js["not_the_recorded_q"], 0, "{v}");
    let tf = &v["tf"];
    assert_eq!(tf["count"], n, "{v}");
    assert_eq!(tf["one_tree_rooted_at_world"], true, "{v}");
    assert_eq!(tf["compared_with_ground_truth"], n, "{v}");
    assert!(
        tf["camera_position_error_m"].as_f64().unwrap() < 1e-9,
        "{v}"
    );
    assert!(tf["camera_rotation_error"].as_f64().unwrap() < 1e-9, "{v}");
    // The estimate, through the tree, is where the true target is (the observer converges
    // within the run: 0.3 mm after these 2 s).
    assert!(
        tf["last_estimate_position_error_m"].as_f64().unwrap() < 5e-3,
        "{v}"
    );
    assert_eq!(
        tf["static_frames"],
        serde_json::json!(["base_link", "camera", "flange", "target"]),
        "{v}"
    );
    assert_eq!(
        tf["frames"],
        serde_json::json!([
            "link1",
            "link2",
            "link3",
            "link4",
            "link5",
            "link6",
            "target_estimate"
        ]),
        "{v}"
    );
    let u = &v["urdf"];
    assert_eq!(
        (&u["described"], &u["same_as_attachment"]),
        (&serde_json::json!(1), &serde_json::json!(true)),
        "{v}"
    );
    assert_eq!(
        (&u["revolute_joints"], &u["tip"]),
        (&names, &serde_json::json!("camera")),
        "{v}"
    );
    assert_eq!(u["compared_with_ground_truth"], n, "{v}");
    assert!(u["camera_position_error_m"].as_f64().unwrap() < 1e-9, "{v}");
    assert!(u["camera_rotation_error"].as_f64().unwrap() < 1e-9, "{v}");
    // The camera: one calibration and one annotation per recorded frame, the scenario's K,
    // the measured points those recorded, and the estimate's projection on them (the
    // observer has converged by the last frame: within a few pixels of 0.5 px noise).
    let cam = &v["camera"];
    let frames = &v["recorded"]["/vfx/camera_frame"];
    assert!(frames.as_u64().unwrap() > 100, "{v}");
    assert_eq!(
        (&cam["calibrations"], &cam["annotations"]),
        (frames, frames),
        "{v}"
    );
    assert_eq!(
        cam["k"],
        serde_json::json!([800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0]),
        "{v}"
    );
    assert_eq!(
        (&cam["width"], &cam["height"]),
        (&serde_json::json!(640), &serde_json::json!(480))
    );
    assert_eq!(cam["measured_not_the_recorded_features"], 0, "{v}");
    assert_eq!(cam["images"], *frames, "{v}");
    assert_eq!(cam["images_not_png_of_the_camera"], 0, "{v}");
    assert_eq!(cam["images_not_stamped_as_their_annotations"], 0, "{v}");
    assert!(
        cam["last_mean_projection_error_px"].as_f64().unwrap() < 3.0,
        "{v}"
    );
    // check_mcap.py decoded them too, and counts them apart from the recorded topics.
    for topic in ["/joint_states", "/tf"] {
        assert_eq!(log["derived"][topic]["count"], n, "{topic}");
    }
    assert_eq!(log["derived"]["/robot_description"]["count"], 1);
    assert_eq!(log["derived"]["/tf_static"]["count"], 1);
}

#[test]
fn the_run_log_is_complete_after_ctrl_c_and_ends_with_the_robot_in_its_safe_stop() {
    let _turn = common::one_realtime_run_at_a_time();
    use std::os::unix::process::CommandExt;
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-mcap-int", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run_id = format!("i{}", std::process::id() % 1_000_000);
    // Its own process group, as a shell's foreground job: Ctrl-C reaches every process. With
    // the restart policy on, a child that exits on the user's Ctrl-C must not be restarted.
    // Every process must exit 0: a VM stall must not put the plant in its own safe stop first.
    let tolerant = common::tolerant_copy("puma-eye-in-hand", &dir);
    let mut child = Command::new(bin("executive"));
    child
        .arg("run")
        .arg(&tolerant)
        .args(["--mode", "realtime", "--quiet", "--duration", "30"])
        .args(["--on-failure", "restart"])
        .args(["--run-id", &run_id])
        .arg("--out")
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .process_group(0);
    let run = common::Started::spawn(&mut child);
    // Under way (how far does not matter), then Ctrl-C.
    common::wait_for_tick(&run_id, 500, std::time::Duration::from_secs(60), "ctrl-c");
    run.signal(libc::SIGINT, true);
    let (status, said) = run.wait();
    assert_eq!(
        status.code(),
        Some(1),
        "stopped by the user: not a pass: {said:#?}"
    );
    let r = report(&dir);
    nothing_lost(&r);
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", r["processes"]);
    }
    let log = check_mcap(&dir.join("run.mcap"));
    log_matches_report(&log, &r, "ctrl-c");
    let js = &log["channels"]["/vfx/joint_state"];
    assert!(
        js["count"].as_u64().unwrap() > 1,
        "the run was under way: {js}"
    );
    let flags = js["last"]["flags"].as_u64().unwrap();
    assert_eq!(flags & 1, 1, "SAFE_STOP in {flags:#x}");
    assert_eq!(flags & (1 << 5), 1 << 5, "FINAL in {flags:#x}");
    assert_eq!(r["nodes"]["plant"]["safe_stop_cause"], "stop");
    assert_eq!(r["restarts"], 0, "{}", r["faults"]);
    assert!(
        !r["faults"].to_string().contains("RESUME"),
        "{}",
        r["faults"]
    );
}

#[test]
fn samples_the_recorder_could_not_take_are_counted_as_lost() {
    let _turn = common::one_realtime_run_at_a_time();
    // The executive (the recorder) stopped for 4 s, twice its 2048-sample buffers at 1 kHz:
    // they overflow on the 1 kHz topics and iceoryx2 drops the oldest. The publishers'
    // numbering must show it, and the log must miss exactly what the report counts.
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-mcap-loss", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run_id = format!("l{}", std::process::id() % 1_000_000);
    let run = started(&scenario(), "realtime", "7", &run_id, &dir);
    common::wait_for_tick(&run_id, 500, std::time::Duration::from_secs(60), "SIGSTOP");
    run.signal(libc::SIGSTOP, false);
    // A stop's length, not a verdict: the plant publishes about 4000 states meanwhile.
    std::thread::sleep(std::time::Duration::from_millis(4000));
    run.signal(libc::SIGCONT, false);
    run.wait();
    let r = report(&dir);
    let js = &r["recording"]["joint_state"];
    assert_eq!(js["published"], 7001, "{js}");
    let lost = js["lost"].as_u64().unwrap();
    assert!(lost > 0, "nothing lost: {js}");
    assert_eq!(js["recorded"].as_u64().unwrap() + lost, 7001, "{js}");
    assert!(r["recording"]["ground_truth"]["lost"].as_u64().unwrap() > 0);
    // The log, read by the MCAP project's reader, misses exactly the states counted lost,
    // in one run of consecutive ticks: the ones published while the recorder was stopped,
    // beyond what its buffer kept.
    let log = common::check_mcap_with(&dir.join("run.mcap"), &["--states"]);
    let seqs: Vec<u64> = log["joint_states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s[0].as_u64().unwrap())
        .collect();
    let gaps: Vec<(u64, u64)> = seqs
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect();
    assert_eq!(
        gaps.len(),
        1,
        "the missing states are not one run of ticks: {gaps:?}"
    );
    assert_eq!(
        gaps[0].1 - gaps[0].0 - 1,
        lost,
        "the gap {gaps:?} against {lost} lost"
    );
    assert!(gaps[0].0 >= 500, "lost before the stop: {gaps:?}");
    log_matches_report(&check_mcap(&dir.join("run.mcap")), &r, "loss");
    // The children ran on: the executive's own stall was not blamed on them (their
    // heartbeats of the stop may have been pushed out of the status buffer by newer ones).
    for p in ["plant", "observer", "controller"] {
        assert_eq!(r["processes"][p]["restarts"], 0, "{p}");
        assert_eq!(r["processes"][p]["exit"], 0, "{p}: {}", r["faults"]);
    }
    let faults = r["faults"].to_string();
    assert!(
        faults.contains("the executive itself did not run for"),
        "{faults}"
    );
    assert!(!faults.contains("hung"), "{faults}");
}

#[test]
fn in_lockstep_a_stalled_recorder_slows_the_run_and_loses_nothing() {
    // The executive stopped for 1.5 s in the middle of a lockstep run: the plant, which runs
    // at several times real time, would overrun the recorder's 2048-sample buffers in a
    // fraction of that. It waits instead (at most RECORDER_SLACK ticks ahead of the
    // recording), and the run is complete.
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-ls-stall", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run_id = format!("w{}", std::process::id() % 1_000_000);
    let run = started(&scenario(), "lockstep", "30", &run_id, &dir);
    // Under way (tick 2000 of 30 000), then the recorder stops for 1.5 s.
    common::wait_for_tick(&run_id, 2000, std::time::Duration::from_secs(60), "SIGSTOP");
    run.signal(libc::SIGSTOP, false);
    std::thread::sleep(std::time::Duration::from_millis(1500));
    run.signal(libc::SIGCONT, false);
    let (status, said) = run.wait();
    let r = report(&dir);
    // The stall happened while the run was under way (so this test is not vacuous) ...
    assert!(
        r["faults"]
            .to_string()
            .contains("the executive itself did not run for"),
        "{}",
        r["faults"]
    );
    let plant = &r["nodes"]["plant"];
    assert!(plant["recorder_waits"].as_u64().unwrap() > 0, "{plant}");
    // ... and nothing was lost: every topic complete, every tick there, the run passed.
    nothing_lost(&r);
    assert_eq!(r["ticks"], 30001, "{}", r["recording"]);
    assert_eq!(status.code(), Some(0), "{said:#?}");
}

#[test]
fn killing_the_executive_stops_the_children_in_order_and_leaves_a_readable_log() {
    let _turn = common::one_realtime_run_at_a_time();
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-mcap-kill9", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run_id = format!("k{}", std::process::id() % 1_000_000);
    // The plant must see the STOP before a VM stall of 20 ms puts it in its safe stop by
    // itself (see `tolerant_copy`).
    let tolerant = common::tolerant_copy("puma-eye-in-hand", &dir);
    let run = started(&tolerant, "realtime", "20", &run_id, &dir);
    // A second under way: the log has had chunks written.
    common::wait_for_tick(&run_id, 1000, std::time::Duration::from_secs(60), "kill -9");
    run.signal(libc::SIGKILL, false);
    run.wait();
    // The children were told (SIGTERM on their parent's death) and stop in order.
    let ours = || {
        std::fs::read_dir("/proc")
            .unwrap()
            .flatten()
            .filter(|e| {
                std::fs::read(e.path().join("cmdline"))
                    .is_ok_and(|c| c.split(|b| *b == 0).any(|a| a == run_id.as_bytes()))
            })
            .count()
    };
    // (A guard against a hang only: they take a stop hold, 250 ms.)
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while ours() > 0 && std::time::Instant::now() < until {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert_eq!(ours(), 0, "a process of the run outlived its executive");
    let plant: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap()).unwrap();
    assert_eq!(plant["extra"]["safe_stop_cause"], "stop", "{plant}");
    // Nobody was left to remove the run's iceoryx2 files: `executive clean` does.
    let clean = Command::new(bin("executive"))
        .args(["clean", "--run-id", &run_id])
        .output()
        .unwrap();
    assert!(clean.status.success(), "{clean:?}");
    assert!(
        runtime::ipc::RunId::new(&run_id)
            .unwrap()
            .leftover_files()
            .is_empty()
    );
    // The log has no summary or footer, but ends at a record boundary: every chunk written
    // (at least twice a second) reads back.
    let log = check_mcap(&dir.join("run.mcap"));
    assert_eq!(log["complete"], false);
    let states = log["streamed"]["/vfx/joint_state"].as_u64().unwrap();
    // Up to the last half second: the plant published its states until it stopped (after the
    // executive's death it heard SIGTERM at once and held stop_hold_ms = 250 ms more, which
    // nobody recorded, and up to 50 ms to see the signal); at most half a second before that
    // may be missing from the log.
    let published = plant["extra"]["ticks"].as_u64().unwrap() + 1;
    assert!(states > 0, "no joint state readable");
    assert!(
        published.saturating_sub(states) <= 500 + 250 + 50,
        "{states} joint states readable of {published} published"
    );
}

/// puma-eye-in-hand with the run log split into files of `file_mb` MiB, the newest `keep`
/// kept.
fn split_scenario(dir: &std::path::Path, file_mb: u32, keep: u32) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let text = std::fs::read_to_string(scenario()).unwrap();
    let path = dir.join(format!("split-{file_mb}-{keep}.toml"));
    std::fs::write(
        &path,
        format!("{text}\n[output]\nlog_file_mb = {file_mb}\nlog_keep_files = {keep}\n"),
    )
    .unwrap();
    path
}

fn lockstep(scenario: &std::path::Path, seconds: &str, out: &std::path::Path) -> serde_json::Value {
    let tag = format!(
        "ls-{}",
        out.file_name().map_or("", |n| n.to_str().unwrap_or(""))
    );
    let o = ExecutiveRun::new(scenario, "lockstep", &tag)
        .out(out)
        .args(&["--duration", seconds])
        .output();
    assert!(Some(o.code).is_some_and(|c| c <= 1), "{}", o.stderr);
    report(out)
}

#[test]
fn a_split_log_loses_no_sample_across_its_files_and_is_as_large_as_check_says() {
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-split", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let sc = split_scenario(&dir, 4, 0);
    let r = lockstep(&sc, "10", &dir.join("all"));
    nothing_lost(&r);
    let files: Vec<String> = r["recording"]["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    assert_eq!(files[0], "run.mcap");
    assert!(files.len() >= 4, "{files:?}");
    assert_eq!(r["recording"]["files_removed"], 0);
    // Each file is a complete MCAP file on its own; together they hold every joint state.
    let (mut states, mut bytes) = (0, 0);
    for (i, f) in files.iter().enumerate() {
        let path = dir.join("all").join(f);
        if i > 0 {
            assert_eq!(f, &format!("run.{i}.mcap"));
        }
        let log = check_mcap(&path);
        assert_eq!(log["complete"], true, "{f}");
        assert_eq!(log["summary"], true, "{f}");
        assert_eq!(
            log["attachments"],
            serde_json::json!(["scenario.toml", "robot.urdf"]),
            "{f}"
        );
        assert_eq!(
            log["metadata"]["run"]["scenario"], "puma-eye-in-hand",
            "{f}"
        );
        // A viewer opening any one file gets the robot and the static transforms.
        for latched in ["/robot_description", "/tf_static"] {
            assert_eq!(log["derived"][latched]["count"], 1, "{f}: {latched}");
        }
        // The last file can be cut just after the final state and hold only the status
        // and control samples that followed it (seen once on a loaded machine); every
        // other file holds states.
        let n = log["channels"]["/vfx/joint_state"]["count"].as_u64();
        assert!(n.is_some() || i + 1 == files.len(), "{f}: no joint state");
        states += n.unwrap_or(0);
        let len = std::fs::metadata(&path).unwrap().len();
        if i + 1 < files.len() {
            // Closed once the chunks written pass 4 MiB: over by at most the chunk in the
            // making (256 KiB, written whole) and the file's summary.
            assert!(
                (4 << 20..(4 << 20) + (320 << 10)).contains(&len),
                "{f}: {len} bytes"
            );
        }
        bytes += len;
    }
    assert_eq!(states, 10_001);
    // `executive check` estimates the log from the sample sizes: within 3 % of the files.
    let check = Command::new(bin("executive"))
        .arg("check")
        .arg(&sc)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&check.stdout);
    let mb: f64 = text
        .split("run log about ")
        .nth(1)
        .and_then(|t| t.split(" MB").next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("{text}"));
    let ratio = bytes as f64 / (mb * 1e6);
    assert!(
        (0.97..1.03).contains(&ratio),
        "files {bytes} B, estimate {mb} MB"
    );

    // With the newest two kept, the older files are removed and the report says which stay.
    let sc = split_scenario(&dir, 4, 2);
    let r = lockstep(&sc, "10", &dir.join("keep"));
    let kept = r["recording"]["files"].as_array().unwrap();
    assert_eq!(kept.len(), 2, "{kept:?}");
    // This run wrote its own number of files: the same bytes of samples, but the status and
    // control topics follow wall time, which a loaded machine stretches (one file either way
    // of the first run's).
    let n = r["recording"]["files_removed"].as_u64().unwrap() as usize + 2;
    assert!(
        n.abs_diff(files.len()) <= 1,
        "{n} files, the first run {}",
        files.len()
    );
    assert_eq!(kept[0], format!("run.{}.mcap", n - 2).as_str());
    assert_eq!(kept[1], format!("run.{}.mcap", n - 1).as_str());
    let mut on_disk: Vec<String> = std::fs::read_dir(dir.join("keep"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".mcap"))
        .collect();
    on_disk.sort();
    let mut want: Vec<String> = kept.iter().map(|f| f.as_str().unwrap().into()).collect();
    want.sort();
    assert_eq!(on_disk, want);
    let last = check_mcap(&dir.join("keep").join(kept[1].as_str().unwrap()));
    assert_eq!(last["complete"], true);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A STOP another publisher (a client of the user's) sends on run_control stops the run as the
/// executive's would, and leaves its trace: on its own channel of the run log (decoded through
/// the RunControl schema by the MCAP project's reader) and among the report's events.
#[test]
fn a_clients_stop_is_in_the_run_log_and_the_report() {
    use runtime::contract::{Command as RunCommand, RunControl, services};
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-client-stop", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run_id = format!("cs{}", std::process::id() % 1_000_000);
    let run = started(&scenario(), "lockstep", "30", &run_id, &dir);
    common::wait_for_tick(&run_id, 1000, common::HANG, "the client's STOP");
    {
        // Watching before the STOP goes: the lockstep run ends moments after it.
        let watch = common::StateWatch::open(&run_id, common::HANG, "the client's STOP");
        let id = runtime::ipc::RunId::new(&run_id).unwrap();
        let node = runtime::ipc::node(&id, "client").unwrap();
        let mut control =
            runtime::ipc::Publisher::<RunControl>::create(&node, services::RUN_CONTROL).unwrap();
        control
            .publish(&RunControl {
                seq: 7,
                publish_ns: runtime::clock::now_ns(),
                command: RunCommand::Stop.code(),
                _reserved: 0,
                start_ns: 0,
            })
            .unwrap();
        // The publisher stays until the run's final state (after the STOP's hold): a sample
        // whose publisher is gone may be dropped from the executive's queue before it reads it.
        watch.until("the STOP taken and the run's final state", |j| {
            j.flags & runtime::contract::flags::FINAL != 0
        });
    }
    let (status, said) = run.wait();
    assert_eq!(status.code(), Some(1), "{said:#?}");
    let r = report(&dir);
    let faults = r["faults"].to_string();
    assert!(
        faults.contains("STOP on vfx/run_control from another publisher (its seq 7)"),
        "{faults}"
    );
    assert_eq!(
        r["nodes"]["plant"]["safe_stop_cause"], "stop",
        "{}",
        r["nodes"]
    );
    let log = check_mcap(&dir.join("run.mcap"));
    let others = &log["derived"]["/clients/run_control"];
    assert_eq!(others["count"], 1, "{}", log["derived"]);
    assert_eq!(others["schema"], "vfx_msgs/msg/RunControl", "{others}");
    // The executive's own commands stay on their channel, counted as its.
    assert_eq!(
        r["recording"]["run_control"]["lost"], 0,
        "{}",
        r["recording"]
    );
}
