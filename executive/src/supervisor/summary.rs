//! The run report: what was recorded and what the processes said, as report.json and
//! report.txt.

use super::plan::RunKind;
use super::policy::Role;
use super::ports::Recording;
use super::say;
use super::table::{Processes, Table};
use crate::report::figures::RunFigures;
use crate::report::schema::{DeadlineBudget, SupervisedReport};
use crate::report::{self, RunFacts};
use crate::runlog::TopicCount;
use crate::runlog::describe_io;
use runtime::driver::Mode;
use runtime::monitor::PathId;
use runtime::scenario::Scenario;
use runtime::summary::NodeSummary;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Who publishes each topic.
pub const PUBLISHERS: [(&str, &[&str]); 8] = [
    ("joint_state", &["plant"]),
    ("ground_truth", &["plant"]),
    ("camera_frame", &["plant"]),
    ("pose_estimate", &["observer"]),
    ("controller_telemetry", &["controller"]),
    ("torque_command", &["controller"]),
    ("node_status", &["plant", "observer", "controller"]),
    ("run_control", &["executive"]),
];

/// Per topic: published against recorded. Every sample carries its publisher's number, so
/// the log itself shows what was published up to the last sample it holds of each publisher;
/// a process that ended normally also reports its own count, which catches samples lost after
/// its last recorded one. A killed process reports nothing: what it may have sent after its
/// last recorded sample cannot be known (the note says so).
/// `remote`: the process that runs on another host; the gaps in its samples are what the link
/// did not carry (`not_carried`), not samples this host's run log lost.
pub fn recording_table(
    topics: &[TopicCount],
    nodes: &[NodeSummary],
    table: &Processes,
    control_sent: u64,
    remote: Option<Role>,
) -> Value {
    let mut t = serde_json::Map::new();
    for (topic, pubs) in PUBLISHERS {
        let Some(c) = topics
            .iter()
            .find(|c| c.topic.trim_start_matches("vfx/") == topic)
        else {
            continue;
        };
        let mut tail = 0u64;
        let mut killed = vec![];
        let mut not_carried = None;
        for who in pubs {
            if let Some(r) = remote.filter(|r| r.name() == *who) {
                let source = if topic == "node_status" { r.code() } else { 0 };
                not_carried = Some(c.missing_of(source));
                continue;
            }
            let (source, own) = if *who == "executive" {
                (0, Some(control_sent))
            } else {
                let Some(slot) = table.slots.iter().find(|p| p.member.name == *who) else {
                    continue;
                };
                // Its own count, from the summary of the current incarnation.
                let own = nodes
                    .iter()
                    .find(|n| n.node == *who && n.extra.pid == slot.pid())
                    .and_then(|n| n.extra.published.get(topic).copied());
                // An incarnation that wrote no summary (killed, or failed) gave no count.
                if !slot.history.is_empty() || own.is_none() {
                    killed.push(*who);
                }
                let role = Role::from_name(who).map_or(0, Role::code);
                (if topic == "node_status" { role } else { 0 }, own)
            };
            if let Some(own) = own {
                tail += own.saturating_sub(c.numbered_by_last(source));
            }
        }
        let mut row = json!({
            "published": c.numbered() + tail,
            "recorded": c.recorded,
            "lost": c.missing + tail - not_carried.unwrap_or(0),
            "publisher_restarts": c.restarts,
        });
        if let (Some(n), Some(r)) = (not_carried, remote) {
            row["not_carried"] = json!(n);
            row["note"] = json!(format!(
                "{} on the other host: not_carried counts the gaps in its samples as the link \
                 brought them (published there, never here); lost counts this host's",
                r.name()
            ));
        }
        if !killed.is_empty() {
            row["note"] = json!(format!(
                "{} left no count of its own (killed or restarted): counted up to its last recorded sample",
                killed.join(", ")
            ));
        }
        t.insert(topic.to_string(), row);
    }
    Value::Object(t)
}

/// Every process's summary (`<name>.json`) that reads back; a killed process left none.
fn process_summaries(out: &Path) -> Vec<NodeSummary> {
    Role::ALL
        .iter()
        .filter_map(|r| NodeSummary::read(out, r.name()))
        .collect()
}

/// The deadline paths of all the summaries, by name.
fn deadlines(nodes: &[NodeSummary]) -> serde_json::Map<String, Value> {
    nodes
        .iter()
        .flat_map(|n| &n.paths)
        .map(|(k, v)| (k.clone(), json!(v)))
        .collect()
}

/// Each process's own account, for the report's `nodes` (null for one that left none).
fn nodes_json(nodes: &[NodeSummary]) -> Value {
    Role::ALL
        .iter()
        .map(|r| {
            let n = nodes.iter().find(|n| n.node == r.name());
            (r.name().to_string(), json!(n.map(|n| &n.extra)))
        })
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// Every incarnation of every process, and each one's last exit.
fn processes(table: &Processes) -> (Value, Vec<(&'static str, Option<i32>)>) {
    let mut processes = serde_json::Map::new();
    let mut exits = vec![];
    for p in &table.slots {
        let mut inc: Vec<Value> = p
            .history
            .iter()
            .map(|(pid, c)| json!({ "pid": pid, "exit": c }))
            .collect();
        inc.push(json!({ "pid": p.pid(), "exit": p.code }));
        processes.insert(
            p.member.name.to_string(),
            json!({ "exit": p.code, "restarts": p.history.len(), "incarnations": inc }),
        );
        exits.push((p.member.name, p.code));
    }
    (Value::Object(processes), exits)
}

/// Why a run passed or not: each condition of `passed`.
struct Verdict {
    stopped_by_user: bool,
    write_failed: bool,
    converged: bool,
    deadlines_ok: bool,
    lost: u64,
    safe_stop: bool,
    exits_ok: bool,
    complete: bool,
    /// The plant's integration failed, or its state went non-finite (report's `state:`).
    state_failed: bool,
}

impl Verdict {
    fn passed(&self) -> bool {
        self.why().is_empty()
    }

    fn why(&self) -> Vec<&'static str> {
        let mut why = vec![];
        for (failed, text) in [
            (self.stopped_by_user, "stopped by the user"),
            (self.write_failed, "an output write failed"),
            (self.state_failed, "the plant's state failed (see state:)"),
            (!self.converged, "not converged"),
            (!self.deadlines_ok, "over the miss budget"),
            (self.lost > 0, "samples lost in the run log"),
            (self.safe_stop, "ended in the safe stop"),
            (!self.exits_ok, "a process did not exit 0"),
            (!self.complete, "ticks missing"),
        ] {
            if failed {
                why.push(text);
            }
        }
        why
    }
}

/// The run log's part of the report: per topic, published against recorded, and the files.
fn recording_json(
    recorder: &super::recorder::Recorder,
    log: &crate::runlog::LogEnd,
    nodes: &[NodeSummary],
    table: &Processes,
    control_sent: u64,
    remote: Option<Role>,
) -> Value {
    let mut recording = recording_table(&log.topics, nodes, table, control_sent, remote);
    recording["ticks_without_plant_sample"] = json!(recorder.missing);
    recording["ticks_before_the_first_answer"] = json!(recorder.before_first);
    recording["ticks_filled_from_previous"] = json!(recorder.filled);
    recording["samples_after_their_tick_closed"] = json!(recorder.late);
    let files: Vec<String> = log
        .files
        .iter()
        .map(|f| {
            f.file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned())
        })
        .collect();
    recording["file"] = json!(files.first().cloned().unwrap_or_default());
    recording["files"] = json!(files);
    recording["files_removed"] = json!(log.removed);
    recording
}

/// report.txt: the summary, the tables, every event in order and the verdict.
fn report_text(
    summary: &report::Summary,
    figures: &RunFigures,
    faults: &[String],
    exits: &[(&str, Option<i32>)],
    verdict: &Verdict,
    miss_budget: u64,
) -> String {
    let j = &summary.json;
    let mut text = report::text(summary);
    text += &report::deadline_table(&j["deadlines"]);
    if let Some(n) = j["deadlines_note"].as_str() {
        text += &format!("({n})\n");
    }
    text += &report::recording_table(&j["recording"]);
    text += &link_text(&j["link"]);
    text += &report::fault_table(&j["fault_windows"]);
    if !faults.is_empty() {
        text += "faults, observations and reactions, in order:\n";
        for f in faults {
            text += &format!("  {f}\n");
        }
    }
    let exits_text: Vec<String> = exits
        .iter()
        .map(|(n, c)| match c {
            Some(c) if *c < 0 => format!("{n} killed by signal {}", -c),
            Some(c) => format!("{n} exit {c}"),
            None => format!("{n} not reaped"),
        })
        .collect();
    text += &figures.text();
    let b = &j["deadlines_budget"];
    let passed = verdict.passed();
    text += &format!(
        "torque misses {} (from {}) and plant overruns {}, budget {miss_budget}; safe stop at the end {} (entered {}), restarts {}; {}\npassed: {passed}{}\n",
        b["torque_misses"],
        b["counted_from"].as_str().unwrap_or(""),
        b["plant_overruns"],
        verdict.safe_stop,
        j["safe_stop_entered"],
        j["restarts"],
        exits_text.join(", "),
        if passed {
            String::new()
        } else {
            format!(" ({})", verdict.why().join(", "))
        }
    );
    text
}

/// The link's lines of report.txt: the clocks' offset and each path it timed (µs).
pub(super) fn link_text(link: &Value) -> String {
    let Some(paths) = link["paths"].as_object() else {
        return String::new();
    };
    let us = |v: &Value| v.as_f64().map_or("-".into(), |x| format!("{:.0}", x / 1e3));
    let c = &link["clock"];
    let mut t = format!(
        "link: the other host's clock minus ours {} µs (± {} µs), {} exchanges, {} beats sent, {} heard\n",
        us(&c["offset_ns"]),
        us(&c["offset_error_bound_ns"]),
        c["exchanges"],
        c["beats_sent"],
        c["beats_heard"]
    );
    if let Some(n) = link["wakes_found_on_recheck"].as_u64().filter(|n| *n > 0) {
        t += &format!(
            "  arrivals found by the link's 5 ms recheck (their wake-up lost or late): {n} times\n"
        );
    }
    for (name, p) in paths {
        t += &format!(
            "  {name}: p50 {} µs, p99 {} µs, max {} µs, {} samples\n",
            us(&p["p50_ns"]),
            us(&p["p99_ns"]),
            us(&p["max_ns"]),
            p["samples"]
        );
    }
    t
}

/// The plant's own count of torque misses; if the plant left none (killed), the recorded
/// states' flags.
fn torque_misses(
    deadlines: &serde_json::Map<String, Value>,
    recorder: &super::recorder::Recorder,
) -> (u64, &'static str) {
    match deadlines
        .get(PathId::TorqueRoundTrip.name())
        .and_then(|v| v["misses"].as_u64())
    {
        Some(m) => (m, "the plant's torque_round_trip path"),
        None => (
            recorder.flagged_misses,
            "the recorded joint states' TORQUE_MISSED flags (the plant left no summary)",
        ),
    }
}

/// Every tick of the plant is there, and the observer and controller answered from the
/// warm-up on (realtime: in the first ticks after START a late wake-up can skip a state, and
/// those ticks have no estimate or torque to report yet).
fn complete(kind: RunKind, scenario: &Scenario, recorder: &super::recorder::Recorder) -> bool {
    let warmup_ticks = match kind.mode {
        Mode::Realtime => scenario.warmup_ticks(),
        Mode::Lockstep => 0,
    };
    recorder.missing == 0
        && recorder.before_first <= warmup_ticks
        && recorder.acc.rows() + recorder.before_first == scenario.ticks + 1
}

/// report.json, the plots and report.txt, an error naming the file and its errno.
fn write_report(
    out: &Path,
    scenario: &Scenario,
    acc: &report::Accumulator,
    summary: &report::Summary,
    text: &str,
) -> Result<(), ReportError> {
    report::write_summary(out, summary)
        .and_then(|()| report::write_plots(out, scenario, acc))
        .map_err(|source| ReportError::Report {
            out: out.to_path_buf(),
            source,
        })?;
    let path = out.join("report.txt");
    runtime::owned::write_whole(&path, text).map_err(|source| ReportError::Text { path, source })
}

/// Why the report could not be written.
#[derive(Debug)]
pub enum ReportError {
    /// report.json or a plot, in folder `out`.
    Report {
        out: PathBuf,
        source: std::io::Error,
    },
    /// report.txt.
    Text {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl std::fmt::Display for ReportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Report { out, source } => write!(
                f,
                "writing the report to {}: {}",
                out.display(),
                describe_io(source)
            ),
            Self::Text { path, source } => {
                write!(f, "{}: {}", path.display(), describe_io(source))
            }
        }
    }
}

impl std::error::Error for ReportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Report { source, .. } | Self::Text { source, .. } => Some(source),
        }
    }
}

/// The run's figures at its end: the recorder's, with the plant's own account where it left
/// one (where the run ended, in the safe stop or not, as the plant can leave it on RESUME;
/// its torque misses; the camera's drops); and where the misses were counted from.
fn end_figures(
    scenario: &Scenario,
    recorder: &super::recorder::Recorder,
    plant: Option<&runtime::summary::PlantFigures>,
    deadlines: &serde_json::Map<String, Value>,
) -> (RunFigures, &'static str) {
    let recorded = recorder.figures(scenario);
    let (torque_misses, misses_from) = torque_misses(deadlines, recorder);
    let figures = RunFigures {
        torque_misses,
        safe_stop: plant.map_or(recorded.safe_stop, |p| p.safe_stop),
        frames_dropped: plant.map(|p| p.frames_dropped),
        ..recorded
    };
    (figures, misses_from)
}

/// Writes the run report (report.json, report.txt, the plots) and prints report.txt; true
/// when the run passed.
#[allow(clippy::too_many_arguments)]
pub fn finish(
    kind: RunKind,
    scenario: &Scenario,
    out: &Path,
    rec: Recording,
    table: &Processes,
    leftovers: &[PathBuf],
    log: &crate::runlog::LogEnd,
    control_sent: u64,
) -> Result<bool, ReportError> {
    let r = &rec.recorder;
    let nodes = process_summaries(out);
    let deadlines = deadlines(&nodes);
    let plant = nodes.iter().find_map(NodeSummary::plant);
    let (figures, misses_from) = end_figures(scenario, r, plant, &deadlines);
    let (safe_stop, torque_misses) = (figures.safe_stop, figures.torque_misses);
    let overruns = deadlines
        .get(PathId::PlantWakeupLateness.name())
        .and_then(|p| p["misses"].as_u64())
        .unwrap_or(0);
    let (processes, exits) = processes(table);
    let faults = r.faults();
    let facts = RunFacts {
        mode: kind.mode.to_string(),
        frames_accepted: figures.frames_accepted,
        frames_rejected: figures.frames_rejected,
        frames_dropped: figures.frames_dropped.unwrap_or(0),
        deadlines: Value::Object(deadlines),
        safe_stop,
        faults: faults.clone(),
        processes,
        wall_time_s: rec.wall_s,
        theta_hat: r.last_theta_hat(),
    };
    let mut summary = r.acc.summary(scenario, &facts);
    let recording = recording_json(r, log, &nodes, table, control_sent, kind.remote);
    let restarts = table.restarts();
    let verdict = Verdict {
        stopped_by_user: rec.stopped_by_user,
        write_failed: rec.write_error.is_some(),
        converged: summary.converged,
        deadlines_ok: torque_misses + overruns <= scenario.spec.deadlines.miss_budget,
        // Nothing may be missing from the run log.
        lost: recording
            .as_object()
            .map(|m| m.values().filter_map(|v| v["lost"].as_u64()).sum())
            .unwrap_or(0),
        safe_stop,
        exits_ok: exits.iter().all(|(_, c)| *c == Some(0)),
        complete: complete(kind, scenario, r),
        state_failed: summary.report.state_failure.is_some(),
    };
    let passed = verdict.passed();
    let report = SupervisedReport {
        run: summary.report.clone(),
        recording,
        fault_windows: r.fault_windows(),
        safe_stop_entered: r.safe_stop_entered,
        restarts: restarts as u64,
        on_failure: scenario.spec.supervision.on_failure.to_string(),
        nodes: nodes_json(&nodes),
        strategy: kind.strategy.to_string(),
        leftover_iceoryx2_files: leftovers.iter().map(|p| p.display().to_string()).collect(),
        link: kind
            .remote
            .and_then(|_| runtime::summary::LinkSummary::read(out))
            .and_then(|l| serde_json::to_value(l).ok()),
        monitor_link: rec.monitor.clone(),
        remote_restarts: kind.remote.map(|_| rec.remote_restarts),
        deadlines_note: (restarts > 0).then(|| {
            "the paths of a restarted process cover its last incarnation only (a killed process's histograms die with it)".to_string()
        }),
        deadlines_budget: DeadlineBudget {
            torque_misses,
            counted_from: misses_from.to_string(),
            miss_budget: scenario.spec.deadlines.miss_budget,
            plant_overruns: overruns,
        },
        passed,
        output_error: rec.write_error.clone(),
        figures: figures.json(),
    };
    summary.json = serde_json::to_value(&report).unwrap_or(Value::Null);
    let text = report_text(
        &summary,
        &figures,
        &faults,
        &exits,
        &verdict,
        scenario.spec.deadlines.miss_budget,
    );
    write_report(out, scenario, &r.acc, &summary, &text)?;
    say(&text);
    say(&format!("report written to {}\n", out.display()));
    Ok(passed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> Verdict {
        Verdict {
            stopped_by_user: false,
            write_failed: false,
            converged: true,
            deadlines_ok: true,
            lost: 0,
            safe_stop: false,
            exits_ok: true,
            complete: true,
            state_failed: false,
        }
    }

    #[test]
    fn a_run_passes_only_when_every_condition_holds_and_each_failure_is_named() {
        assert!(good().passed());
        let breaks: [(fn(&mut Verdict), &str); 9] = [
            (|v| v.stopped_by_user = true, "stopped by the user"),
            (|v| v.write_failed = true, "an output write failed"),
            (|v| v.converged = false, "not converged"),
            (|v| v.deadlines_ok = false, "over the miss budget"),
            (|v| v.lost = 1, "samples lost in the run log"),
            (|v| v.safe_stop = true, "ended in the safe stop"),
            (|v| v.exits_ok = false, "a process did not exit 0"),
            (|v| v.complete = false, "ticks missing"),
            (
                |v| v.state_failed = true,
                "the plant's state failed (see state:)",
            ),
        ];
        for (brk, why) in breaks {
            let mut v = good();
            brk(&mut v);
            assert!(!v.passed(), "{why}");
            assert_eq!(v.why(), vec![why]);
        }
    }

    #[test]
    fn the_link_text_names_the_waits_that_found_arrivals_on_the_recheck_only_when_there_were_some()
    {
        let link = |found: u64| {
            serde_json::json!({
                "paths": { "link_pose_estimate": { "p50_ns": 300000, "p99_ns": 2000000, "max_ns": 3000000, "samples": 10 } },
                "clock": { "offset_ns": 0, "offset_error_bound_ns": 1000, "exchanges": 1, "beats_sent": 2, "beats_heard": 2 },
                "wakes_found_on_recheck": found
            })
        };
        let line =
            "arrivals found by the link's 5 ms recheck (their wake-up lost or late): 7 times";
        assert!(
            link_text(&link(7)).contains(line),
            "{}",
            link_text(&link(7))
        );
        assert!(
            !link_text(&link(0)).contains("recheck"),
            "{}",
            link_text(&link(0))
        );
        // A link.json written before the count existed reads as none.
        let mut old = link(0);
        old.as_object_mut()
            .unwrap()
            .remove("wakes_found_on_recheck");
        assert!(!link_text(&old).contains("recheck"));
        assert!(link_text(&old).contains("link_pose_estimate: p50 300 µs"));
    }
}
