//! `bench soak`: a long realtime run through the executive with a fault every few seconds,
//! the restart policy on and the run log recording, next to cyclictest on the plant's CPU for
//! the same time. Writes `soak.md`: per fault, what reacted and the torque deadline misses in
//! the second before and after; per topic, samples published, recorded and lost.

use crate::error::BenchError;
use crate::{jitter, stats};
use runtime::monitor::PathId;
use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

pub struct SoakOpts<'a> {
    pub scenario: &'a Path,
    pub duration_s: f64,
    /// Seconds between faults.
    pub every_s: f64,
    pub priority: u8,
}

/// The fault plan: one every `every_s` seconds, starting at `every_s`, cycling through every
/// kind; the NaN torque (whose safe stop nothing resumes) comes last.
pub fn plan(duration_s: f64, every_s: f64) -> Vec<String> {
    // Process faults and data faults alternate, so that a short soak has both.
    let cycle = [
        "kill@{t}:observer",
        "stall@{t}:observer:0.5",
        "drop-frames@{t}:0.5",
        "kill@{t}:controller",
        "nan-frame@{t}",
        "stall@{t}:controller:0.015",
        "outliers@{t}:0.3",
        "late-torque@{t}:10",
        "stall@{t}:plant:0.05",
    ];
    let mut out = vec![];
    let mut t = every_s;
    let mut i = 0;
    while t < duration_s - every_s - 1e-9 {
        out.push(cycle[i % cycle.len()].replace("{t}", &format!("{t}")));
        t += every_s;
        i += 1;
    }
    if t < duration_s {
        out.push(format!("nan-torque@{t}"));
    }
    out
}

/// The shortest time between two faults of the soak (s).
pub const MIN_EVERY_S: f64 = 1.0;

pub fn run(opts: &SoakOpts<'_>, out: &Path) -> Result<Value, BenchError> {
    if !(opts.every_s >= MIN_EVERY_S) {
        return Err(BenchError::Flag {
            flag: "--every",
            given: opts.every_s.to_string(),
            why: format!("must be at least {MIN_EVERY_S} s"),
        });
    }
    if !(opts.duration_s >= 2.0 * opts.every_s) {
        return Err(BenchError::Flag {
            flag: "--duration",
            given: opts.duration_s.to_string(),
            why: format!("must be at least twice --every ({} s)", opts.every_s),
        });
    }
    crate::error::out_dir(out)?;
    let exe = std::env::current_exe()
        .map_err(BenchError::Own)?
        .with_file_name("executive");
    let ncpu = std::thread::available_parallelism().map_or(1, |n| n.get());
    let plant_cpu = ncpu.saturating_sub(1);
    let faults = plan(opts.duration_s, opts.every_s);
    // A restart for every kill of the plan: the soak is about the reactions over the whole
    // run (the bound on restarts has its own test).
    let kills = faults.iter().filter(|f| f.starts_with("kill@")).count() as u32;
    let s = runtime::scenario::Scenario::load(opts.scenario)
        .map_err(BenchError::scenario(opts.scenario))?;
    let mut spec = s.spec.clone();
    spec.supervision.max_restarts = spec.supervision.max_restarts.max(kills);
    let s = runtime::scenario::Scenario::validate(spec).map_err(BenchError::Overrides)?;
    let scenario = out.join("soak-scenario.toml");
    crate::error::write(&scenario, s.to_toml())?;
    let run_dir = out.join("soak_run");
    let mut cmd = Command::new(&exe);
    cmd.arg("run")
        .arg(&scenario)
        .args(["--mode", "realtime", "--quiet", "--on-failure", "restart"])
        .args(["--duration", &opts.duration_s.to_string()])
        .args(["--priority", &opts.priority.to_string()])
        .arg("--out")
        .arg(&run_dir)
        .stdout(std::process::Stdio::null());
    for f in &faults {
        cmd.args(["--fault", f]);
    }
    println!(
        "soak: {} s realtime, {} faults, cyclictest alongside on CPU {plant_cpu}",
        opts.duration_s,
        faults.len()
    );
    let mut child = cmd.spawn().map_err(BenchError::start(format!(
        "{} (build the workspace)",
        exe.display()
    )))?;
    // The machine's limit over the same time, on the plant's CPU at the plant's priority.
    let cyc = jitter::cyclictest(&jitter::JitterOpts {
        interval_us: 1000,
        duration_s: opts.duration_s,
        priority: opts.priority,
        cpu: plant_cpu,
    });
    let status = child.wait().map_err(BenchError::start("the soak run"))?;
    let report: Value = std::fs::read_to_string(run_dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| BenchError::NoFigure {
            what: format!("report.json from the soak run (exit {status})"),
        })?;
    let cyc = match &cyc {
        Ok(h) => stats::Percentiles::of(h).json(),
        Err(e) => json!({ "error": e.to_string() }),
    };
    let md = markdown(&report, &cyc, opts);
    stats::write_markdown(&out.join("soak.md"), "bench soak", &md)?;
    print!("{md}");
    let summary = json!({
        "duration_s": opts.duration_s,
        "faults": faults,
        "exit": status.code(),
        "cyclictest": cyc,
        "report": run_dir.join("report.json").display().to_string(),
    });
    stats::write_json(&out.join("soak.json"), &summary)?;
    println!("soak written to {}", out.display());
    Ok(summary)
}

fn count(n: u64, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}

fn us(v: &Value) -> String {
    v.as_f64()
        .map_or("-".into(), |x| format!("{:.0}", x / 1000.0))
}

fn markdown(recording: &Value, cyc: &Value, opts: &SoakOpts<'_>) -> String {
    let mut t = format!(
        "Soak: `{}`, {} s realtime, a fault every {} s, `--on-failure restart` with a restart for every kill, run log on.\n\n",
        recording["scenario"].as_str().unwrap_or("?"),
        opts.duration_s,
        opts.every_s
    );
    t += "| t (s) | fault | reactions (executive; measured in the second after) | misses 1 s before | misses 1 s after |\n|---:|---|---|---:|---:|\n";
    if let Some(w) = recording["fault_windows"].as_array() {
        for f in w {
            let mut react: Vec<String> = f["reactions"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(|x| x.as_str())
                        .filter(|x| !x.starts_with("injected"))
                        .map(String::from)
                        .collect()
                })
                .unwrap_or_default();
            let n = |k: &str| f[k].as_u64().unwrap_or(0);
            if n("torque_misses_1s_after") > 0 {
                react.push(format!(
                    "plant: {} without a torque in time (the previous one held)",
                    count(n("torque_misses_1s_after"), "tick")
                ));
            }
            if n("hold_ticks_1s_after") > 0 {
                react.push(format!(
                    "controller held {}",
                    count(n("hold_ticks_1s_after"), "tick")
                ));
            }
            if n("frames_rejected_1s_after") > 0 {
                react.push(format!(
                    "observer rejected {}",
                    count(n("frames_rejected_1s_after"), "frame")
                ));
            }
            let expected = f["frames_expected_1s"].as_f64().unwrap_or(0.0) as u64;
            let got = n("frames_recorded_1s_after");
            if got + 2 < expected {
                react.push(format!("{got} of {expected} frames arrived"));
            }
            if n("safe_stop_ticks_1s_after") > 0 {
                react.push(format!(
                    "plant in safe stop {} ticks",
                    n("safe_stop_ticks_1s_after")
                ));
            }
            t += &format!(
                "| {:.1} | {} | {} | {} | {} |\n",
                f["t_s"].as_f64().unwrap_or(0.0),
                f["fault"]
                    .as_str()
                    .unwrap_or("")
                    .trim_start_matches("injected: "),
                if react.is_empty() {
                    "—".to_string()
                } else {
                    react.join("; ")
                },
                n("torque_misses_1s_before"),
                n("torque_misses_1s_after")
            );
        }
    }
    t += "\n| topic | published | recorded | lost | publisher restarts | note |\n|---|---:|---:|---:|---:|---|\n";
    if let Some(m) = recording["recording"].as_object() {
        for (k, v) in m.iter().filter(|(_, v)| v.is_object()) {
            t += &format!(
                "| `{k}` | {} | {} | {} | {} | {} |\n",
                v["published"],
                v["recorded"],
                v["lost"],
                v["publisher_restarts"],
                v["note"].as_str().unwrap_or("")
            );
        }
    }
    let d = &recording["deadlines"];
    t += &format!(
        "\nTorque round trip: {} misses of {} ticks (p50 {} µs, p99 {} µs, max {} µs). Plant wake-up lateness p50 {} µs, p99 {} µs, max {} µs; cyclictest on the same CPU over the same {} s: p50 {} µs, p99 {} µs, max {} µs. Restarts {}, safe stop at the end {}.\n",
        d[PathId::TorqueRoundTrip.name()]["misses"],
        recording["ticks"],
        us(&d[PathId::TorqueRoundTrip.name()]["p50_ns"]),
        us(&d[PathId::TorqueRoundTrip.name()]["p99_ns"]),
        us(&d[PathId::TorqueRoundTrip.name()]["max_ns"]),
        us(&d[PathId::PlantWakeupLateness.name()]["p50_ns"]),
        us(&d[PathId::PlantWakeupLateness.name()]["p99_ns"]),
        us(&d[PathId::PlantWakeupLateness.name()]["max_ns"]),
        opts.duration_s,
        us(&cyc["p50_ns"]),
        us(&cyc["p99_ns"]),
        us(&cyc["max_ns"]),
        recording["restarts"],
        recording["safe_stop"]
    );
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_has_every_kind_and_ends_with_the_nan_torque() {
        let p = plan(60.0, 4.0);
        assert_eq!(p.len(), 14, "{p:?}");
        assert_eq!(p[0], "kill@4:observer");
        assert_eq!(p[1], "stall@8:observer:0.5");
        assert_eq!(p.last().unwrap(), "nan-torque@56");
        for k in [
            "drop-frames",
            "nan-frame",
            "outliers",
            "late-torque",
            "stall@",
            "kill@",
        ] {
            assert!(p.iter().any(|f| f.starts_with(k)), "{k}");
        }
        for f in &p {
            runtime::faults::FaultSpec::parse(f).unwrap();
        }
    }
}
