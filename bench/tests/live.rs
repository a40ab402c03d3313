//! `executive run --live`: a Foxglove WebSocket client written against the protocol's
//! specification (scripts/live_client.py, Python `websockets` and the MCAP project's ROS 2
//! decoder, none of it our code) watches a realtime run.

mod common;
use common::bin;

use std::process::Command;

#[test]
fn a_foxglove_websocket_client_watches_a_realtime_run() {
    let _turn = common::one_realtime_run_at_a_time();
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-live", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scenario = common::tolerant_copy("puma-eye-in-hand", &dir);
    let out = dir.join("out");
    // Long enough for the stalled viewer's 2 s and the client's 3 s of watching.
    let run = common::Started::realtime(&scenario, "8", "lv", &out, &["--live=127.0.0.1:0"]);
    let url = run.said_after("executive: live view on ");
    // A viewer that connects and stalls in the middle of its handshake (and never finishes
    // it) must not keep the real one out: it gets 2 s, then is dropped.
    let mut stalled = std::net::TcpStream::connect(url.trim_start_matches("ws://")).unwrap();
    std::io::Write::write_all(&mut stalled, b"GET / HTTP/1.1\r\nHost: x\r\n").unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/live_client.py");
    let client = Command::new("python3")
        .args([script, &url, "3"])
        .args(["/joint_states", "/tf", "/tf_static", "/robot_description"])
        .args(["/camera/annotations"])
        .output()
        .unwrap();
    drop(stalled);
    let (status, said) = run.wait();
    assert!(
        client.status.success(),
        "the client failed (pip install websockets): {}",
        String::from_utf8_lossy(&client.stderr)
    );
    assert!(matches!(status.code(), Some(0 | 1)), "{status}: {said:?}");
    let v: serde_json::Value = serde_json::from_slice(&client.stdout).unwrap();
    assert!(
        v["closed_by_server"].is_null(),
        "the run ended before the client: {v}"
    );
    assert_eq!(v["subprotocol"], "foxglove.websocket.v1", "{v}");
    assert_eq!(v["server_info"]["op"], "serverInfo");
    for t in [
        "/joint_states",
        "/tf",
        "/tf_static",
        "/robot_description",
        "/camera/calibration",
        "/camera/image",
        "/camera/annotations",
    ] {
        assert!(
            v["advertised"].as_array().unwrap().iter().any(|x| x == t),
            "{t} not advertised: {v}"
        );
    }
    let meta = &v["server_info"]["metadata"];
    let topics = &v["topics"];
    // The advertised rates, met by the messages' own stamps (the run's 1 kHz clock,
    // decimated). How fast they arrived here is this machine's (a slow viewer is dropped
    // behind, by design), so it is printed, not judged.
    for (topic, key) in [
        ("/joint_states", "rate_hz:/joint_states"),
        ("/tf", "rate_hz:/tf"),
        ("/camera/annotations", "rate_hz:/camera/annotations"),
    ] {
        let want: f64 = meta[key].as_str().unwrap().parse().unwrap();
        let t = &topics[topic];
        let by_stamp = t["stamp_rate_hz"].as_f64().unwrap();
        assert!(
            (by_stamp - want).abs() < 0.05 * want,
            "{topic}: {by_stamp} Hz by its stamps, {want} advertised"
        );
        println!(
            "{topic}: {} Hz as received, {want} advertised",
            t["rate_hz"]
        );
        assert_eq!(t["stamps_increase"], true, "{topic}");
        assert!(t["count"].as_u64().unwrap() > 60, "{topic}: {t}");
    }
    assert_eq!(meta["rate_hz:/joint_states"], "50");
    let names = serde_json::json!(["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]);
    assert_eq!(topics["/joint_states"]["first"]["names"], names);
    let frames: Vec<&str> = topics["/tf"]["last"]["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f[1].as_str().unwrap())
        .collect();
    assert_eq!(
        frames,
        [
            "link1",
            "link2",
            "link3",
            "link4",
            "link5",
            "link6",
            "target_estimate"
        ]
    );
    // A viewer that subscribes late still gets the latched robot and static transforms.
    assert_eq!(topics["/robot_description"]["count"], 1, "{v}");
    assert!(
        topics["/robot_description"]["first"]["starts"]
            .as_str()
            .unwrap()
            .starts_with("<?xml")
    );
    assert_eq!(topics["/tf_static"]["count"], 1, "{v}");
    // What the viewer saw is what was recorded: its joint positions are recorded states, bit
    // for bit.
    let log = common::check_mcap_with(&dir.join("out/run.mcap"), &["--states"]);
    let recorded: Vec<Vec<u64>> = log["joint_states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            s.as_array().unwrap()[1..7]
                .iter()
                .map(|x| x.as_u64().unwrap())
                .collect()
        })
        .collect();
    for which in ["first", "last"] {
        let q: Vec<u64> = topics["/joint_states"][which]["position"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap().to_bits())
            .collect();
        assert!(
            recorded.contains(&q),
            "{which} live state not recorded: {q:?}"
        );
    }
}

#[test]
fn a_live_address_that_is_not_one_is_refused_by_name() {
    let out = std::env::temp_dir().join(format!("vfx-test-{}-badlive", std::process::id()));
    let o = Command::new(bin("executive"))
        .arg("run")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/paper-ideal.toml"
        ))
        .args(["--mode", "lockstep", "--duration", "0.1", "--live=here"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--live `here`: not an address"), "{err}");
    assert!(!out.exists(), "refused, yet {} was made", out.display());
}
