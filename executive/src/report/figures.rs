//! The run's own figures — how far it got, its torque misses, the safe stop, the camera's
//! frames — as one value. The live metrics (`--metrics`), report.json (`figures`) and
//! report.txt render this value and nothing else, so a figure is added here, once: a field
//! and its line in [`RunFigures::list`].

use serde_json::{Map, Value, json};
use std::fmt::Write;

/// The figures at one moment of the run (live), or at its end (the report).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunFigures {
    /// The newest tick recorded (the plant's joint state), and the ticks planned.
    pub tick: u64,
    pub ticks_planned: u64,
    /// Simulated time at the newest tick recorded.
    pub simulated_s: f64,
    /// Torque misses: live, the states the plant flagged TORQUE_MISSED; at the end, the
    /// plant's own count when it left one.
    pub torque_misses: u64,
    /// The newest state's SAFE_STOP flag, and whether any state had it.
    pub safe_stop: bool,
    pub safe_stop_entered: bool,
    /// The observer's count of frames it took and refused (its newest estimate).
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    /// Frames the camera dropped: the plant's count, known from its summary at the end.
    pub frames_dropped: Option<u64>,
}

/// Whether a figure only grows (a Prometheus counter) or goes up and down (a gauge).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Counter,
    Gauge,
}

/// One figure: its key in report.json and report.txt, its Prometheus name, kind and help,
/// and its value (None: not known yet).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Figure {
    pub key: &'static str,
    pub metric: &'static str,
    pub kind: Kind,
    pub help: &'static str,
    pub value: Option<f64>,
}

impl RunFigures {
    /// Every figure, in the order they are rendered.
    pub fn list(&self) -> [Figure; 9] {
        let count = |n: u64| Some(n as f64);
        let flag = |b: bool| Some(f64::from(u8::from(b)));
        let f = |key, metric, kind, help, value| Figure {
            key,
            metric,
            kind,
            help,
            value,
        };
        [
            f(
                "tick",
                "vfx_tick",
                Kind::Gauge,
                "The newest tick recorded (the plant's joint state).",
                count(self.tick),
            ),
            f(
                "ticks_planned",
                "vfx_ticks_planned",
                Kind::Gauge,
                "The ticks the run is to take.",
                count(self.ticks_planned),
            ),
            f(
                "simulated_s",
                "vfx_simulated_seconds",
                Kind::Gauge,
                "Simulated time at the newest tick recorded.",
                Some(self.simulated_s),
            ),
            f(
                "torque_misses",
                "vfx_torque_misses_total",
                Kind::Counter,
                "States the plant flagged TORQUE_MISSED: the torque for the tick before came late or never.",
                count(self.torque_misses),
            ),
            f(
                "safe_stop",
                "vfx_safe_stop",
                Kind::Gauge,
                "1 while the plant is in its safe stop (the newest state's SAFE_STOP flag).",
                flag(self.safe_stop),
            ),
            f(
                "safe_stop_entered",
                "vfx_safe_stop_entered",
                Kind::Gauge,
                "1 once the plant has been in its safe stop in this run.",
                flag(self.safe_stop_entered),
            ),
            f(
                "frames_accepted",
                "vfx_frames_accepted_total",
                Kind::Counter,
                "Camera frames the observer took (its newest estimate's count).",
                count(self.frames_accepted),
            ),
            f(
                "frames_rejected",
                "vfx_frames_rejected_total",
                Kind::Counter,
                "Camera frames the observer refused (stale, out of its history, non-finite or outliers).",
                count(self.frames_rejected),
            ),
            f(
                "frames_dropped",
                "vfx_frames_dropped_total",
                Kind::Counter,
                "Camera frames the camera dropped (the plant's count from its summary: in the report, not served live).",
                self.frames_dropped.map(|n| n as f64),
            ),
        ]
    }

    /// Prometheus' text format of every known figure (a figure not known yet is left out).
    pub fn prometheus(&self, out: &mut String) {
        for g in self.list() {
            let Some(v) = g.value else { continue };
            let kind = match g.kind {
                Kind::Counter => "counter",
                Kind::Gauge => "gauge",
            };
            let (name, help) = (g.metric, g.help);
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {}",
                number(v)
            );
        }
    }

    /// report.json's `figures`: key → value (null where not known).
    pub fn json(&self) -> Value {
        let mut m = Map::new();
        for g in self.list() {
            let v = match g.value {
                Some(x) if x.fract() == 0.0 && x.abs() < 9e15 => json!(x as i64),
                Some(x) => json!(x),
                None => Value::Null,
            };
            m.insert(g.key.to_string(), v);
        }
        Value::Object(m)
    }

    /// report.txt's line: `figures: key value, ...` (`-` where not known).
    pub fn text(&self) -> String {
        let items: Vec<String> = self
            .list()
            .iter()
            .map(|g| format!("{} {}", g.key, g.value.map_or("-".into(), number)))
            .collect();
        format!("figures: {}\n", items.join(", "))
    }
}

/// A value as Prometheus' text format (and report.txt) writes it: the shortest decimal that
/// reads back (an integer has no fraction), `NaN`, `+Inf`, `-Inf`.
pub fn number(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 { "+Inf" } else { "-Inf" }.into()
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn some() -> RunFigures {
        RunFigures {
            tick: 1500,
            ticks_planned: 4000,
            simulated_s: 1.5,
            torque_misses: 3,
            safe_stop: false,
            safe_stop_entered: true,
            frames_accepted: 40,
            frames_rejected: 2,
            frames_dropped: None,
        }
    }

    #[test]
    fn values_are_written_as_prometheus_reads_them() {
        assert_eq!(number(4000.0), "4000");
        assert_eq!(number(1.5), "1.5");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(number(f64::INFINITY), "+Inf");
        assert_eq!(number(f64::NEG_INFINITY), "-Inf");
    }

    #[test]
    fn every_figure_has_its_own_key_and_metric() {
        let l = some().list();
        for (i, a) in l.iter().enumerate() {
            for b in &l[i + 1..] {
                assert_ne!(a.key, b.key);
                assert_ne!(a.metric, b.metric);
            }
            assert!(a.metric.starts_with("vfx_"), "{}", a.metric);
            assert_eq!(
                a.kind == Kind::Counter,
                a.metric.ends_with("_total"),
                "{}",
                a.metric
            );
        }
    }

    #[test]
    fn the_manual_lists_every_figure() {
        let page = include_str!("../../../docs/run-log.md");
        for g in RunFigures::default().list() {
            assert!(
                page.contains(&format!("`{}", g.metric)),
                "{} is not in docs/run-log.md",
                g.metric
            );
        }
        assert!(page.contains("`figures`"));
    }

    #[test]
    fn the_three_renderings_carry_the_same_values() {
        let f = some();
        let mut prom = String::new();
        f.prometheus(&mut prom);
        let json = f.json();
        let text = f.text();
        for g in f.list() {
            match g.value {
                Some(v) => {
                    let line = format!("\n{} {}\n", g.metric, number(v));
                    assert!(format!("\n{prom}").contains(&line), "{line} in {prom}");
                    assert_eq!(json[g.key].as_f64(), Some(v), "{}", g.key);
                    assert!(text.contains(&format!("{} {}", g.key, number(v))), "{text}");
                }
                None => {
                    assert!(!prom.contains(g.metric), "{prom}");
                    assert!(json[g.key].is_null());
                    assert!(text.contains(&format!("{} -", g.key)), "{text}");
                }
            }
        }
        assert!(
            text.contains("tick 1500,") && text.contains("simulated_s 1.5,"),
            "{text}"
        );
        assert_eq!(json["safe_stop_entered"], 1);
    }
}
