//! `bench loop`: the whole process set in realtime through the executive; every deadline
//! path's percentiles and misses, and the share of the period each stage takes.

use crate::stats;
use executive::monitor::PathId;
use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

pub struct LoopOpts<'a> {
    pub scenario: &'a Path,
    pub duration_s: f64,
    pub strategy: String,
    pub priority: u8,
}

pub fn run(o: &LoopOpts<'_>, out: &Path) -> Result<Value, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("--out {}: {e}", out.display()))?;
    let exe = std::env::current_exe()
        .map_err(|e| e.to_string())?
        .with_file_name("executive");
    let run_dir = out.join("loop_run");
    let status = Command::new(&exe)
        .arg("run")
        .arg(o.scenario)
        .args([
            "--mode",
            "realtime",
            "--quiet",
            "--duration",
            &o.duration_s.to_string(),
            "--strategy",
            &o.strategy,
        ])
        .args(["--priority", &o.priority.to_string()])
        .arg("--out")
        .arg(&run_dir)
        .stdout(std::process::Stdio::null())
        .status()
        .map_err(|e| format!("starting {}: {e} (build the workspace)", exe.display()))?;
    let report: Value = std::fs::read_to_string(run_dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| format!("the run wrote no report (exit {status})"))?;
    let d = &report["deadlines"];
    let period_ns = 1e9 / 1000.0;
    let q = |path: PathId, k: &str| d[path.name()][k].as_f64().unwrap_or(f64::NAN);
    let share = |ns: f64| 100.0 * ns / period_ns;
    // The hops: what the round trip spends outside the observer's and controller's steps.
    let hops = |k: &str| {
        q(PathId::TorqueRoundTrip, k) - q(PathId::ObserverStep, k) - q(PathId::ControllerStep, k)
    };
    let stages = json!({
        "plant_step": { "p50_pct": share(q(PathId::PlantStep, "p50_ns")), "p99_pct": share(q(PathId::PlantStep, "p99_ns")) },
        "observer_step": { "p50_pct": share(q(PathId::ObserverStep, "p50_ns")), "p99_pct": share(q(PathId::ObserverStep, "p99_ns")) },
        "controller_step": { "p50_pct": share(q(PathId::ControllerStep, "p50_ns")), "p99_pct": share(q(PathId::ControllerStep, "p99_ns")) },
        "hops_and_waits": { "p50_pct": share(hops("p50_ns")), "note": "round trip minus observer and controller steps, at the median" },
        "round_trip": { "p50_pct": share(q(PathId::TorqueRoundTrip, "p50_ns")), "p99_pct": share(q(PathId::TorqueRoundTrip, "p99_ns")) },
    });
    let mut t = executive::report::deadline_table(d);
    let mut lines = vec![];
    if d.is_object() {
        for (node, path) in [
            ("plant", PathId::TorqueRoundTrip),
            ("plant", PathId::PlantWakeupLateness),
            ("controller", PathId::ControllerStep),
            ("observer", PathId::ObserverStep),
        ] {
            if let Ok(text) =
                std::fs::read_to_string(run_dir.join(format!("{node}.{}.hgrm", path.name())))
            {
                lines.push((path.name(), stats::percentile_points_hgrm(&text)));
            }
        }
    }
    let named: Vec<(&str, Vec<(f64, f64)>)> = lines.into_iter().collect();
    std::fs::write(
        out.join("loop.svg"),
        stats::percentile_svg_points("The process set at 1 kHz", &named),
    )
    .map_err(|e| e.to_string())?;
    t += &format!(
        "\nshare of the 1 ms period at p50: plant step {:.1} %, observer step {:.1} %, controller step {:.1} %, hops and waits {:.1} % (round trip {:.1} %)\n",
        share(q(PathId::PlantStep, "p50_ns")),
        share(q(PathId::ObserverStep, "p50_ns")),
        share(q(PathId::ControllerStep, "p50_ns")),
        share(hops("p50_ns")),
        share(q(PathId::TorqueRoundTrip, "p50_ns"))
    );
    let summary = json!({
        "benchmark": "loop",
        "scenario": report["scenario"],
        "duration_s": o.duration_s,
        "strategy": o.strategy,
        "passed": report["passed"],
        "converged": report["converged"],
        "deadlines": d,
        "stages": stages,
        "realtime": report["nodes"]["plant"]["realtime"],
    });
    stats::write_json(&out.join("loop.json"), &summary).map_err(|e| e.to_string())?;
    print!("{t}");
    Ok(summary)
}
