//! `executive run --metrics`: scraped during a realtime run over HTTP and parsed by the
//! Prometheus project's own Python client (its text-format parser), not by our code.

mod common;
use common::bin;

use std::process::Command;

/// Fetches the URL and prints, as JSON, every sample the Prometheus parser finds:
/// `[[name, {labels}, value], ...]`.
const SCRAPE: &str = r#"
import json, sys, urllib.request
from prometheus_client.parser import text_string_to_metric_families
text = urllib.request.urlopen(sys.argv[1], timeout=10).read().decode()
out = []
for family in text_string_to_metric_families(text):
    for s in family.samples:
        out.append([s.name, s.labels, s.value, family.type])
print(json.dumps(out))
"#;

type Samples = Vec<(
    String,
    serde_json::Map<String, serde_json::Value>,
    f64,
    String,
)>;

fn scrape(url: &str) -> Samples {
    let o = Command::new("python3")
        .args(["-c", SCRAPE, url])
        .output()
        .expect("python3 runs");
    assert!(
        o.status.success(),
        "the scrape failed (pip install prometheus-client): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    v.into_iter()
        .map(|s| {
            (
                s[0].as_str().unwrap().to_string(),
                s[1].as_object().unwrap().clone(),
                s[2].as_f64().unwrap(),
                s[3].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Scrapes until `done` holds for what came (the text is renewed ten times a second); panics
/// with `what` after a minute.
fn scrape_until(url: &str, what: &str, done: impl Fn(&Samples) -> bool) -> Samples {
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        let s = scrape(url);
        if done(&s) {
            return s;
        }
        assert!(
            std::time::Instant::now() < until,
            "metrics never showed {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// The value of `name` with these labels (every label given must match).
fn value(s: &Samples, name: &str, labels: &[(&str, &str)]) -> f64 {
    let hits: Vec<f64> = s
        .iter()
        .filter(|(n, l, _, _)| {
            n == name
                && labels
                    .iter()
                    .all(|(k, v)| l.get(*k).and_then(|x| x.as_str()) == Some(*v))
        })
        .map(|(_, _, v, _)| *v)
        .collect();
    assert_eq!(hits.len(), 1, "{name} {labels:?}: {hits:?}");
    hits[0]
}

#[test]
fn metrics_scraped_during_a_realtime_run_parse_and_follow_the_run() {
    let _turn = common::one_realtime_run_at_a_time();
    let dir = std::env::temp_dir().join(format!("vfx-test-{}-metrics", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scenario = common::tolerant_copy("puma-eye-in-hand", &dir);
    let run_id = format!("m{}", std::process::id() % 1_000_000);
    let out = dir.join("out");
    let run = common::Started::realtime(&scenario, "30", "m", &out, &["--metrics", "127.0.0.1:0"]);
    let url = run.said_after("executive: metrics on ");
    // Twice while the run goes, the second at least 300 ticks after the first and with a
    // frame timed; then the run is stopped (Ctrl-C), well before its 30 s.
    let tick = |s: &Samples| s.iter().find(|x| x.0 == "vfx_tick").map_or(0.0, |x| x.2);
    let a = scrape_until(&url, "tick 300", |a| tick(a) >= 300.0);
    let ta = value(&a, "vfx_tick", &[]);
    let b = scrape_until(&url, "300 ticks more and a frame", |b| {
        tick(b) >= ta + 300.0
            && b.iter().any(|x| {
                x.0 == "vfx_path_latency_seconds_count"
                    && x.1.get("path").and_then(|p| p.as_str())
                        == Some("vision_capture_to_estimate")
                    && x.2 > 0.0
            })
    });
    run.signal(libc::SIGINT, false);
    let (status, said) = run.wait();
    assert_eq!(status.code(), Some(1), "stopped by the user: {said:?}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/report.json")).unwrap())
            .unwrap();

    let info = value(
        &a,
        "vfx_run_info",
        &[("run_id", &run_id), ("mode", "realtime")],
    );
    assert_eq!(info, 1.0);
    assert_eq!(value(&a, "vfx_ticks_planned", &[]), 30_000.0);
    let tb = value(&b, "vfx_tick", &[]);
    assert!(ta > 0.0 && tb > ta && tb < 30_000.0, "ticks {ta} then {tb}");
    let js = [("topic", "vfx/joint_state")];
    let (ra, rb) = (
        value(&a, "vfx_samples_recorded_total", &js),
        value(&b, "vfx_samples_recorded_total", &js),
    );
    assert!(ra > 0.0 && rb > ra, "joint states recorded {ra} then {rb}");
    // Every state up to the newest tick is recorded (tick 0 too).
    assert_eq!(rb, tb + 1.0);
    let final_js = report["recording"]["joint_state"]["recorded"]
        .as_f64()
        .unwrap();
    assert!(rb <= final_js, "{rb} > {final_js}");
    for (name, labels, v, _) in &b {
        if name == "vfx_samples_lost_total" {
            assert_eq!(*v, 0.0, "{labels:?}");
        }
    }
    for who in ["plant", "observer", "controller"] {
        assert_eq!(value(&b, "vfx_restarts_total", &[("process", who)]), 0.0);
    }
    assert_eq!(value(&b, "vfx_safe_stop", &[]), 0.0);
    let misses = value(&b, "vfx_torque_misses_total", &[]);
    assert!(misses >= value(&a, "vfx_torque_misses_total", &[]));

    // The paths: a summary with quantiles in order, its count, the deadline in seconds.
    let p = [("path", "state_to_torque_published")];
    let q = |s: &Samples, quantile: &str| {
        value(
            s,
            "vfx_path_latency_seconds",
            &[p[0], ("quantile", quantile)],
        )
    };
    let (p50, p99) = (q(&b, "0.5"), q(&b, "0.99"));
    assert!(0.0 < p50 && p50 <= p99 && p99 < 1.0, "p50 {p50} p99 {p99}");
    let count = value(&b, "vfx_path_latency_seconds_count", &p);
    assert!(count > value(&a, "vfx_path_latency_seconds_count", &p));
    assert!(count <= rb, "{count} torques timed, {rb} states");
    let deadline = value(&b, "vfx_path_deadline_seconds", &p);
    let deadline_ns = report["deadlines"]["state_to_torque_published"]["deadline_ns"]
        .as_f64()
        .unwrap();
    assert_eq!(deadline, deadline_ns / 1e9);
    assert!(value(&b, "vfx_path_max_seconds", &p) >= p99);
    let families: Vec<&str> = b
        .iter()
        .filter(|s| s.0 == "vfx_path_latency_seconds")
        .map(|s| s.3.as_str())
        .collect();
    assert!(families.iter().all(|t| *t == "summary"), "{families:?}");
    let vision = value(
        &b,
        "vfx_path_latency_seconds_count",
        &[("path", "vision_capture_to_estimate")],
    );
    assert!(vision > 0.0, "no frame timed");
}

#[test]
fn a_metrics_address_that_is_not_one_is_refused_by_name() {
    let out = std::env::temp_dir().join(format!("vfx-test-{}-badmetrics", std::process::id()));
    let refused = |addr: &str| {
        let o = Command::new(bin("executive"))
            .arg("run")
            .arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../scenarios/paper-ideal.toml"
            ))
            .args(["--mode", "lockstep", "--duration", "0.1", "--metrics", addr])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{addr}");
        // Refused before anything was made.
        assert!(!out.exists(), "{addr}: {} was made", out.display());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let err = refused("nowhere");
    assert!(err.contains("--metrics `nowhere`: not an address"), "{err}");
    // A port another program holds.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let at = taken.local_addr().unwrap().to_string();
    let err = refused(&at);
    assert!(
        err.contains(&format!("--metrics {at}: cannot listen")),
        "{err}"
    );
}
