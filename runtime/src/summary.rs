//! What a node writes when it stops (`<run_dir>/<node>.json`) and the supervisor reads back
//! for the run report: its deadline paths and its own figures, as serde types on both sides.

use crate::monitor::Path;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One deadline path: its deadline, the samples, the misses and the percentiles (ns).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PathSummary {
    pub deadline_ns: Option<u64>,
    pub samples: u64,
    pub misses: u64,
    /// Samples that never came (counted as misses too).
    pub lost: u64,
    pub p50_ns: u64,
    pub p90_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
    pub mean_ns: f64,
}

impl PathSummary {
    pub fn of(path: &Path) -> Self {
        Self {
            deadline_ns: path.deadline_ns,
            samples: path.samples(),
            misses: path.misses,
            lost: path.lost,
            p50_ns: path.quantile(0.5),
            p90_ns: path.quantile(0.9),
            p99_ns: path.quantile(0.99),
            p999_ns: path.quantile(0.999),
            max_ns: path.max(),
            mean_ns: path.mean_ns(),
        }
    }
}

/// What the real-time set-up achieved.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RealtimeFigures {
    pub fifo: bool,
    pub pinned: bool,
    /// Lockstep: SCHED_BATCH (a woken process does not preempt the running one).
    #[serde(default)]
    pub batch: bool,
    pub memory_locked: bool,
    pub warnings: Vec<String>,
}

/// The plant's own account.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantFigures {
    /// The last tick published.
    pub ticks: u64,
    /// Where the run ended: in the safe stop or not.
    pub safe_stop: bool,
    /// How often it entered the safe stop, why it last did ("" if never), and how often a
    /// RESUME took it out.
    pub safe_stops: u64,
    pub safe_stop_cause: String,
    pub resumes: u64,
    /// The tick a STOP came at, if one came before the end.
    pub stopped_at_tick: Option<u64>,
    pub stopped_early: bool,
    pub frames_captured: u64,
    pub frames_dropped: u64,
    pub frames_lost_to_faults: u64,
    pub mode: String,
    pub strategy: String,
    /// Lockstep: ticks at which it waited for the recording to catch up, and for how long in
    /// all (ms).
    #[serde(default)]
    pub recorder_waits: u64,
    #[serde(default)]
    pub recorder_wait_ms: u64,
}

/// The observer's own account.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObserverFigures {
    /// Started with `--rejoin` (a restart).
    pub rejoined: bool,
    pub last_tick: u64,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
}

/// The controller's own account.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerFigures {
    pub rejoined: bool,
    pub last_tick: u64,
    /// Ticks answered by a hold (stale estimate, singular J_b, invalid input).
    pub hold_ticks: u64,
}

/// Each role's own figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RoleFigures {
    Plant(PlantFigures),
    Observer(ObserverFigures),
    Controller(ControllerFigures),
}

/// A node's figures: what every node reports, and its role's own.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    pub pid: u32,
    pub realtime: RealtimeFigures,
    /// Samples published per topic (`node_status` counts the DONE that follows the summary).
    pub published: BTreeMap<String, u64>,
    #[serde(flatten)]
    pub role: RoleFigures,
}

/// `<run_dir>/<node>.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeSummary {
    pub node: String,
    pub paths: BTreeMap<String, PathSummary>,
    pub extra: Figures,
}

/// Writes `<dir>/<node>.json` (`summary`), and per path its `.hgrm` and its counts
/// (`.counts.csv`).
fn write_with_paths<T: Serialize>(
    dir: &std::path::Path,
    node: &str,
    summary: &T,
    paths: &[&Path],
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for p in paths {
        crate::owned::write_whole(&dir.join(format!("{node}.{}.hgrm", p.name)), p.hgrm())?;
        crate::owned::write_whole(
            &dir.join(format!("{node}.{}.counts.csv", p.name)),
            crate::monitor::counts_csv(p.histogram()),
        )?;
    }
    let text = serde_json::to_string_pretty(summary).map_err(std::io::Error::other)?;
    crate::owned::write_whole(&dir.join(format!("{node}.json")), text)
}

/// The two hosts' clocks as a link measured them from its beats (`vfx-link`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkClock {
    /// The other host's CLOCK_MONOTONIC minus this one's, from the exchange with the shortest
    /// round trip of the last 6.4 s (None: no exchange completed).
    pub offset_ns: Option<i64>,
    /// Half that round trip: the offset is off by at most this much.
    pub offset_error_bound_ns: Option<u64>,
    pub exchanges: u64,
    pub beats_sent: u64,
    pub beats_heard: u64,
}

/// `<run_dir>/link.json`: what a host's link carried and how long it took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinkSummary {
    pub inbound: Vec<String>,
    pub outbound: Vec<String>,
    /// Per inbound topic `link_<topic>`: published on the other host → here (its stamp moved
    /// to this host's clock by `clock.offset_ns`); and, where the estimates come in,
    /// `capture_to_estimate_here`: a frame captured here → the first estimate that used it
    /// here (this host's clock alone).
    pub paths: BTreeMap<String, PathSummary>,
    /// Per inbound topic, the samples that came in.
    #[serde(default)]
    pub received: BTreeMap<String, u64>,
    pub clock: LinkClock,
    /// Samples whose stamp, moved by the offset, lay after their arrival (the offset's error,
    /// or a clock step), recorded as 0.
    pub before_their_stamp: u64,
    /// Waits of the link's wake-up thread (vfx-link's `pass_on_wakes`) that ran their 5 ms
    /// out and found arrivals waiting: wake-ups the carrier's event lost, and any that came
    /// just as the wait ran out. Each cost its arrivals up to 5 ms.
    #[serde(default)]
    pub wakes_found_on_recheck: u64,
}

impl LinkSummary {
    pub const NODE: &'static str = "link";

    pub fn write(&self, dir: &std::path::Path, paths: &[&Path]) -> std::io::Result<()> {
        write_with_paths(dir, Self::NODE, self, paths)
    }

    /// `<dir>/link.json`, if a link wrote one that reads back.
    pub fn read(dir: &std::path::Path) -> Option<Self> {
        let text = std::fs::read_to_string(dir.join(format!("{}.json", Self::NODE))).ok()?;
        serde_json::from_str(&text).ok()
    }
}

impl NodeSummary {
    /// Writes `<dir>/<node>.json`, and per path its `.hgrm` and its counts (`.counts.csv`).
    pub fn write(&self, dir: &std::path::Path, paths: &[&Path]) -> std::io::Result<()> {
        write_with_paths(dir, &self.node, self, paths)
    }

    /// `<dir>/<node>.json`, if the node wrote one that reads back.
    pub fn read(dir: &std::path::Path, node: &str) -> Option<Self> {
        let text = std::fs::read_to_string(dir.join(format!("{node}.json"))).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// The plant's figures, if this is the plant's summary.
    pub fn plant(&self) -> Option<&PlantFigures> {
        match &self.extra.role {
            RoleFigures::Plant(p) => Some(p),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figures(role: RoleFigures) -> Figures {
        Figures {
            pid: 7,
            realtime: RealtimeFigures::default(),
            published: BTreeMap::from([("pose_estimate".to_string(), 3)]),
            role,
        }
    }

    #[test]
    fn each_role_reads_back_as_itself() {
        let roles = [
            RoleFigures::Plant(PlantFigures {
                ticks: 5,
                safe_stop: true,
                safe_stop_cause: "torque misses".into(),
                ..Default::default()
            }),
            RoleFigures::Observer(ObserverFigures {
                rejoined: true,
                last_tick: 4,
                frames_accepted: 2,
                frames_rejected: 1,
            }),
            RoleFigures::Controller(ControllerFigures {
                rejoined: false,
                last_tick: 4,
                hold_ticks: 9,
            }),
        ];
        for role in roles {
            let s = NodeSummary {
                node: "x".into(),
                paths: BTreeMap::from([("p".to_string(), PathSummary::default())]),
                extra: figures(role),
            };
            let text = serde_json::to_string(&s).unwrap();
            let back: NodeSummary = serde_json::from_str(&text).unwrap();
            assert_eq!(back, s, "{text}");
        }
    }

    #[test]
    fn the_figures_are_flat_under_extra() {
        let s = NodeSummary {
            node: "plant".into(),
            paths: BTreeMap::new(),
            extra: figures(RoleFigures::Plant(PlantFigures {
                frames_dropped: 3,
                ..Default::default()
            })),
        };
        let j = serde_json::to_value(&s).unwrap();
        assert_eq!(j["extra"]["frames_dropped"], 3);
        assert_eq!(j["extra"]["pid"], 7);
        assert_eq!(j["extra"]["published"]["pose_estimate"], 3);
        assert_eq!(s.plant().map(|p| p.frames_dropped), Some(3));
    }
}
