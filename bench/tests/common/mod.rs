//! What the process-level tests share.

use std::path::{Path, PathBuf};

/// A binary of the workspace, next to `bench` in the target folder.
pub fn bin(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_bench")).with_file_name(name);
    assert!(
        p.exists(),
        "{} is missing: build the whole workspace (cargo test --workspace)",
        p.display()
    );
    p
}

/// Reads a run log with the MCAP project's Python reader and ROS 2 decoder
/// (scripts/check_mcap.py; `pip install mcap mcap-ros2-support`) and returns what it found.
#[allow(dead_code)]
pub fn check_mcap(path: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/check_mcap.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(path)
        .output()
        .expect("python3 is installed");
    assert!(
        out.status.success(),
        "{} is not a valid MCAP file, or the reader is missing (pip install mcap mcap-ros2-support): {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("check_mcap.py prints JSON")
}

/// The log has its summary and footer, decodes through its schemas with every sequence
/// number and publish time where the layout puts them, and holds per topic exactly the
/// samples the report counts as recorded.
#[allow(dead_code)]
pub fn log_matches_report(log: &serde_json::Value, report: &serde_json::Value, tag: &str) {
    assert_eq!(log["complete"], true, "{tag}: the file is cut short");
    assert_eq!(log["summary"], true, "{tag}: no summary section");
    assert_eq!(log["records"]["Footer"], 1, "{tag}");
    let rec = report["recording"].as_object().expect("a recording table");
    let mut topics = 0;
    for (topic, row) in rec.iter().filter(|(_, v)| v.is_object()) {
        let c = &log["channels"][format!("/vfx/{topic}")];
        let recorded = row["recorded"].as_u64().unwrap();
        if recorded == 0 {
            continue;
        }
        assert_eq!(c["count"].as_u64(), Some(recorded), "{tag}: {topic}");
        assert_eq!(c["seq_mismatch"], 0, "{tag}: {topic}");
        assert_eq!(c["publish_offset_spread_ns"], 0, "{tag}: {topic}");
        assert_eq!(c["message_encoding"], "cdr", "{tag}: {topic}");
        assert_eq!(c["schema_encoding"], "ros2msg", "{tag}: {topic}");
        topics += 1;
    }
    assert!(topics >= 6, "{tag}: {topics} topics recorded");
}

/// Realtime runs of one test binary take turns: on two shared cores, several at once starve
/// each other and measure the crowd, not the loop.
#[allow(dead_code)]
pub fn one_realtime_run_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A copy of a shipped scenario (in `dir`) that tolerates 500 consecutive torque misses and
/// 5000 in all: on this shared VM one vCPU can stall for 20 ms and more, and with the shipped
/// `safe_stop_after = 20` that ends a run in the safe stop — correct behaviour, with tests of
/// its own, but not what a test of something else is about. Every miss is still counted.
#[allow(dead_code)]
pub fn tolerant_copy(name: &str, dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    let text = std::fs::read_to_string(src).unwrap();
    let text = text
        .replace("safe_stop_after = 20 ", "safe_stop_after = 500 ")
        .replace("miss_budget = 100 ", "miss_budget = 5000 ");
    assert!(text.contains("safe_stop_after = 500"), "{name}");
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(format!("{name}-tolerant.toml"));
    std::fs::write(&path, text).unwrap();
    path
}
