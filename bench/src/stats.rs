//! What every benchmark reports the same way: percentiles of a histogram, our figure against
//! the machine's limit with the ratio, the latency plot in HdrHistogram's percentile view, and
//! the files of `--out`.

use crate::error::BenchError;
use executive::svg::{Plot, Series};
use hdrhistogram::Histogram;
use serde_json::{Value, json};
use std::path::Path;

/// The percentiles every table shows (ns).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Percentiles {
    pub samples: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

impl Percentiles {
    pub fn of(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return Self {
                samples: 0,
                p50: 0,
                p90: 0,
                p99: 0,
                p999: 0,
                max: 0,
            };
        }
        Self {
            samples: h.len(),
            p50: h.value_at_quantile(0.5),
            p90: h.value_at_quantile(0.9),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }

    pub fn json(&self) -> Value {
        json!({ "samples": self.samples, "p50_ns": self.p50, "p90_ns": self.p90, "p99_ns": self.p99, "p999_ns": self.p999, "max_ns": self.max })
    }

    fn values(&self) -> [u64; 5] {
        [self.p50, self.p90, self.p99, self.p999, self.max]
    }
}

/// A histogram for latencies in ns (1 ns to 60 s, 3 significant digits), made once.
pub fn histogram() -> Histogram<u64> {
    let mut h = Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("constant, valid bounds");
    h.auto(false);
    h
}

/// `ours / limit` per percentile; None where the limit is 0.
pub fn ratios(ours: &Percentiles, limit: &Percentiles) -> [Option<f64>; 5] {
    let (a, b) = (ours.values(), limit.values());
    std::array::from_fn(|i| (b[i] > 0).then(|| a[i] as f64 / b[i] as f64))
}

/// One line of a side-by-side table.
pub struct Comparison {
    pub name: String,
    pub ours: Percentiles,
    pub limit: Percentiles,
    pub limit_name: String,
}

impl Comparison {
    pub fn json(&self) -> Value {
        let r = ratios(&self.ours, &self.limit);
        json!({
            "ours": self.ours.json(),
            "limit": self.limit.json(),
            "limit_name": self.limit_name,
            "ratio": { "p50": r[0], "p90": r[1], "p99": r[2], "p999": r[3], "max": r[4] },
        })
    }
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// The terminal (and Markdown) table: ours, the limit and the ratio, in µs.
pub fn table(rows: &[Comparison]) -> String {
    let mut t = String::from(
        "| measurement | p50 | p90 | p99 | p99.9 | max | samples |\n|---|---|---|---|---|---|---|\n",
    );
    for c in rows {
        let r = ratios(&c.ours, &c.limit);
        let o = c.ours;
        let l = c.limit;
        t += &format!(
            "| {} (ours, µs) | {} | {} | {} | {} | {} | {} |\n",
            c.name,
            us(o.p50),
            us(o.p90),
            us(o.p99),
            us(o.p999),
            us(o.max),
            o.samples
        );
        t += &format!(
            "| {} ({}, µs) | {} | {} | {} | {} | {} | {} |\n",
            c.name,
            c.limit_name,
            us(l.p50),
            us(l.p90),
            us(l.p99),
            us(l.p999),
            us(l.max),
            l.samples
        );
        let f = |x: Option<f64>| x.map_or("–".into(), |v| format!("{v:.2}×"));
        t += &format!(
            "| {} ratio | {} | {} | {} | {} | {} | |\n",
            c.name,
            f(r[0]),
            f(r[1]),
            f(r[2]),
            f(r[3]),
            f(r[4])
        );
    }
    t
}

/// The percentile view of a histogram: (log10 1/(1 − p), latency in µs) points.
pub fn percentile_points(h: &Histogram<u64>) -> Vec<(f64, f64)> {
    let mut out = vec![];
    if !h.is_empty() {
        for v in h.iter_quantiles(5) {
            let q = v.quantile_iterated_to();
            if q >= 1.0 {
                break;
            }
            out.push((
                (1.0 / (1.0 - q)).log10(),
                h.highest_equivalent(v.value_iterated_to()) as f64 / 1000.0,
            ));
        }
    }
    out
}

/// The same points from an `.hgrm` text (values already in µs).
pub fn percentile_points_hgrm(text: &str) -> Vec<(f64, f64)> {
    runtime::monitor::parse_hgrm(text)
        .into_iter()
        .filter(|r| r.1 < 1.0)
        .map(|(v, p, _)| ((1.0 / (1.0 - p)).log10(), v))
        .collect()
}

/// HdrHistogram's percentile view: latency against 1/(1 − percentile) on a log scale, one
/// line per histogram.
pub fn percentile_svg(title: &str, hists: &[(&str, &Histogram<u64>)]) -> String {
    let pts: Vec<(&str, Vec<(f64, f64)>)> = hists
        .iter()
        .map(|(n, h)| (*n, percentile_points(h)))
        .collect();
    percentile_svg_points(title, &pts)
}

/// [`percentile_svg`] from points.
pub fn percentile_svg_points(title: &str, lines: &[(&str, Vec<(f64, f64)>)]) -> String {
    let xs: Vec<Vec<f64>> = lines
        .iter()
        .map(|(_, p)| p.iter().map(|x| x.0).collect())
        .collect();
    let ys: Vec<Vec<f64>> = lines
        .iter()
        .map(|(_, p)| p.iter().map(|x| x.1).collect())
        .collect();
    let hists = lines;
    let series: Vec<Series<'_>> = hists
        .iter()
        .enumerate()
        .map(|(i, (name, _))| Series {
            label: name,
            x: &xs[i],
            y: &ys[i],
            points: false,
        })
        .collect();
    Plot {
        title,
        x_label: "percentile: log10 1/(1-p)  (1 = 90 %, 2 = 99 %, 3 = 99.9 %, 4 = 99.99 %)",
        y_label: "latency (us)",
        log_y: true,
        invert_y: false,
        x_range: None,
        y_range: None,
        hlines: vec![],
    }
    .render(&series)
}

/// Writes a histogram as `.hgrm` (µs).
pub fn write_hgrm(dir: &Path, name: &str, h: &Histogram<u64>) -> Result<(), BenchError> {
    crate::error::write(
        &dir.join(format!("{name}.hgrm")),
        runtime::monitor::hgrm(h, 1000.0),
    )
}

/// Adds the path counts a process wrote (`<node>.<path>.counts.csv`) in `file` to `h`.
pub fn add_counts_file(h: &mut Histogram<u64>, file: &Path) -> Result<(), BenchError> {
    let text = std::fs::read_to_string(file).map_err(BenchError::file(file))?;
    runtime::monitor::add_counts_csv(h, &text).map_err(|source| BenchError::Counts {
        path: file.to_path_buf(),
        source,
    })
}

/// Writes a benchmark's Markdown result file `path`: the heading `# {title}`, the provenance
/// (the same machine, commit and date as its JSON), then `body`.
pub fn write_markdown(path: &Path, title: &str, body: &str) -> Result<(), BenchError> {
    let provenance = crate::provenance::markdown(&crate::provenance::block());
    crate::error::write(path, format!("# {title}\n\n{provenance}\n{body}"))
}

/// A printed summary as a Markdown body: the text as it was printed, in a code block.
pub fn printed(text: &str) -> String {
    format!("```text\n{}\n```\n", text.trim_end())
}

/// Writes `v` as pretty JSON; a result object gets its `provenance` (machine, commit, date,
/// command) if it has none.
pub fn write_json(path: &Path, v: &Value) -> Result<(), BenchError> {
    let mut v = v.clone();
    if let Some(o) = v.as_object_mut() {
        o.entry("provenance")
            .or_insert_with(crate::provenance::block);
    }
    let mut s = serde_json::to_string_pretty(&v).unwrap_or_default();
    s.push('\n');
    crate::error::write(path, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut h = histogram();
        for v in 1..=1000u64 {
            h.record(v * 1000).unwrap();
        }
        let p = Percentiles::of(&h);
        let near = |a: u64, b: u64| (a as f64 - b as f64).abs() <= 0.002 * b as f64;
        assert!(near(p.p50, 500_000), "{}", p.p50);
        assert!(near(p.p90, 900_000));
        assert!(near(p.p99, 990_000));
        assert!(near(p.max, 1_000_000));
        assert_eq!(p.samples, 1000);
    }

    #[test]
    fn ratios_and_table() {
        let a = Percentiles {
            samples: 10,
            p50: 2000,
            p90: 3000,
            p99: 6000,
            p999: 8000,
            max: 9000,
        };
        let b = Percentiles {
            samples: 10,
            p50: 1000,
            p90: 3000,
            p99: 5000,
            p999: 0,
            max: 9000,
        };
        let r = ratios(&a, &b);
        assert_eq!(r[0], Some(2.0));
        assert_eq!(r[1], Some(1.0));
        assert_eq!(r[2], Some(1.2));
        assert_eq!(r[3], None);
        let c = Comparison {
            name: "wake-up".into(),
            ours: a,
            limit: b,
            limit_name: "cyclictest".into(),
        };
        let t = table(&[c]);
        assert!(
            t.contains("| wake-up (ours, µs) | 2.0 | 3.0 | 6.0 | 8.0 | 9.0 | 10 |"),
            "{t}"
        );
        assert!(
            t.contains("| wake-up ratio | 2.00× | 1.00× | 1.20× | – | 1.00× | |"),
            "{t}"
        );
    }

    #[test]
    fn the_percentile_view_has_a_line_per_histogram() {
        let mut h = histogram();
        for v in 1..=10_000u64 {
            h.record(v * 100).unwrap();
        }
        let s = percentile_svg("t", &[("a", &h), ("b", &h)]);
        assert_eq!(s.matches("<path d=\"M").count(), 2);
    }
}
