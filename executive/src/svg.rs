//! Minimal SVG line plots for run reports: no dependency, readable in any browser.

use std::fmt::Write;

/// One line of a plot.
pub struct Series<'a> {
    pub label: &'a str,
    pub x: &'a [f64],
    pub y: &'a [f64],
    /// Draw as points, not a line.
    pub points: bool,
}

impl<'a> Series<'a> {
    /// A line through the points (x[i], y[i]).
    pub fn line(label: &'a str, x: &'a [f64], y: &'a [f64]) -> Self {
        Self {
            label,
            x,
            y,
            points: false,
        }
    }
}

pub struct Plot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_y: bool,
    /// Flip the y axis (image coordinates grow downwards).
    pub invert_y: bool,
    /// Fixed axis ranges, else fitted to the data.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// Horizontal reference lines (value, label).
    pub hlines: Vec<(f64, String)>,
}

const COLOURS: [&str; 10] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

const W: f64 = 760.0;
const H: f64 = 420.0;
const L: f64 = 70.0;
const R: f64 = 170.0;
const T: f64 = 36.0;
const B: f64 = 50.0;

/// The plot area's data ranges (y after the log, if any) and the mapping to pixels.
struct Axes {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    log_y: bool,
    invert_y: bool,
}

impl Axes {
    fn ty(&self, y: f64) -> f64 {
        if self.log_y {
            y.abs().max(1e-300).log10()
        } else {
            y
        }
    }

    fn px(&self, x: f64) -> f64 {
        L + (x - self.x0) / (self.x1 - self.x0) * (W - L - R)
    }

    fn py(&self, y: f64) -> f64 {
        let f = (self.ty(y) - self.y0) / (self.y1 - self.y0);
        if self.invert_y {
            T + f * (H - T - B)
        } else {
            H - B - f * (H - T - B)
        }
    }

    /// Whether `y` can be drawn (finite, and positive on a log axis).
    fn drawable(&self, y: f64) -> bool {
        y.is_finite() && (!self.log_y || y > 0.0)
    }
}

impl Plot<'_> {
    pub fn render(&self, series: &[Series<'_>]) -> String {
        let ax = self.axes(series);
        let mut s = String::new();
        self.frame(&mut s, &ax);
        self.hlines(&mut s, &ax, series.len());
        for (i, ser) in series.iter().enumerate() {
            draw_series(&mut s, &ax, ser, i);
        }
        s.push_str("</svg>\n");
        s
    }

    /// The ranges: fitted to the data and the reference lines, or as given.
    fn axes(&self, series: &[Series<'_>]) -> Axes {
        let mut ax = Axes {
            x0: f64::INFINITY,
            x1: f64::NEG_INFINITY,
            y0: f64::INFINITY,
            y1: f64::NEG_INFINITY,
            log_y: self.log_y,
            invert_y: self.invert_y,
        };
        let points = series.iter().flat_map(|s| s.x.iter().zip(s.y));
        for (&x, &y) in points {
            if x.is_finite() && ax.drawable(y) {
                ax.x0 = ax.x0.min(x);
                ax.x1 = ax.x1.max(x);
                ax.y0 = ax.y0.min(ax.ty(y));
                ax.y1 = ax.y1.max(ax.ty(y));
            }
        }
        for (v, _) in &self.hlines {
            if ax.drawable(*v) {
                ax.y0 = ax.y0.min(ax.ty(*v));
                ax.y1 = ax.y1.max(ax.ty(*v));
            }
        }
        if let Some((a, b)) = self.x_range {
            (ax.x0, ax.x1) = (a, b);
        }
        if let Some((a, b)) = self.y_range {
            (ax.y0, ax.y1) = (ax.ty(a), ax.ty(b));
        }
        if !ax.x0.is_finite() {
            (ax.x0, ax.x1, ax.y0, ax.y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if ax.x1 <= ax.x0 {
            ax.x1 = ax.x0 + 1.0;
        }
        if ax.y1 <= ax.y0 {
            ax.y1 = ax.y0 + 1.0;
        }
        if self.log_y {
            ax.y0 = ax.y0.floor();
            ax.y1 = ax.y1.ceil();
        } else if self.y_range.is_none() {
            let pad = 0.05 * (ax.y1 - ax.y0);
            ax.y0 -= pad;
            ax.y1 += pad;
        }
        ax
    }

    /// The header, the title, the plot area, its ticks and the axis labels.
    fn frame(&self, out: &mut String, axes: &Axes) {
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(out, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = write!(
            out,
            r#"<text x="{}" y="20" font-size="14" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            esc(self.title)
        );
        let _ = write!(
            out,
            r##"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="#333"/>"##,
            W - L - R,
            H - T - B
        );
        for x in nice_ticks(axes.x0, axes.x1) {
            let _ = write!(
                out,
                r#"<text x="{:.1}" y="{}" text-anchor="middle">{}</text>"#,
                axes.px(x),
                H - B + 16.0,
                num(x)
            );
        }
        // y ticks: the decades on a log axis, else round numbers.
        let y_ticks: Vec<(f64, String, &str)> = if self.log_y {
            (axes.y0 as i32..=axes.y1 as i32)
                .map(|e| (10f64.powi(e), format!("1e{e}"), "#ddd"))
                .collect()
        } else {
            nice_ticks(axes.y0, axes.y1)
                .into_iter()
                .map(|y| (y, num(y), "#eee"))
                .collect()
        };
        for (y, label, grid) in y_ticks {
            let _ = write!(
                out,
                r#"<line x1="{L}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="{grid}"/>"#,
                W - R,
                axes.py(y),
                axes.py(y)
            );
            let _ = write!(
                out,
                r#"<text x="{}" y="{:.1}" text-anchor="end">{label}</text>"#,
                L - 4.0,
                axes.py(y) + 4.0
            );
        }
        let _ = write!(
            out,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            H - 12.0,
            esc(self.x_label)
        );
        let _ = write!(
            out,
            r#"<text transform="translate(16,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            (T + H - B) / 2.0,
            esc(self.y_label)
        );
    }

    /// The dashed reference lines, with their legend entries below the series'.
    fn hlines(&self, out: &mut String, axes: &Axes, n_series: usize) {
        for (i, (v, label)) in self.hlines.iter().enumerate() {
            if !axes.drawable(*v) {
                continue;
            }
            let y = axes.py(*v);
            let ly = T + 10.0 + 16.0 * (n_series + i) as f64;
            let _ = write!(
                out,
                r##"<line x1="{L}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#000" stroke-dasharray="6,4"/>"##,
                W - R
            );
            let _ = write!(
                out,
                r##"<line x1="{}" x2="{}" y1="{ly}" y2="{ly}" stroke="#000" stroke-dasharray="4,2"/><text x="{}" y="{}">{}</text>"##,
                W - R + 8.0,
                W - R + 22.0,
                W - R + 26.0,
                ly + 4.0,
                esc(label)
            );
        }
    }
}

/// Series `i`: its points or its line (at most about 2000 of its samples), and its legend
/// entry.
fn draw_series(out: &mut String, axes: &Axes, ser: &Series<'_>, i: usize) {
    let c = COLOURS[i % COLOURS.len()];
    let n = ser.x.len().min(ser.y.len());
    let stride = (n / 2000).max(1);
    let samples = (0..n).step_by(stride).map(|k| (ser.x[k], ser.y[k]));
    if ser.points {
        for (x, y) in samples {
            if x.is_finite() && y.is_finite() {
                let _ = write!(
                    out,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="1.5" fill="{c}"/>"#,
                    axes.px(x),
                    axes.py(y)
                );
            }
        }
    } else {
        let mut d = String::new();
        let mut pen_up = true;
        for (x, y) in samples {
            if !(x.is_finite() && axes.drawable(y)) {
                pen_up = true;
                continue;
            }
            let pen = if pen_up { "M" } else { "L" };
            let _ = write!(d, "{pen}{:.1},{:.1} ", axes.px(x), axes.py(y));
            pen_up = false;
        }
        let _ = write!(
            out,
            r#"<path d="{d}" fill="none" stroke="{c}" stroke-width="1.4"/>"#
        );
    }
    let ly = T + 14.0 + 16.0 * i as f64;
    let _ = write!(
        out,
        r#"<rect x="{}" y="{}" width="14" height="4" fill="{c}"/>"#,
        W - R + 8.0,
        ly - 4.0
    );
    let _ = write!(
        out,
        r#"<text x="{}" y="{}">{}</text>"#,
        W - R + 26.0,
        ly,
        esc(ser.label)
    );
}

/// Ticks at 1, 2 or 5 times a power of ten, about five across the range.
fn nice_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step && out.len() < 20 {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    out
}

fn num(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-2..1e4).contains(&a) {
        format!("{x:.1e}")
    } else {
        format!("{x:.3}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_a_closed_svg_with_every_series() {
        let x = [0.0, 1.0, 2.0];
        let y = [1.0, 0.1, 0.01];
        let p = Plot {
            title: "t < 1",
            x_label: "x",
            y_label: "y",
            log_y: true,
            invert_y: false,
            x_range: None,
            y_range: None,
            hlines: vec![(0.05, "ω".into())],
        };
        let s = p.render(&[Series {
            label: "a",
            x: &x,
            y: &y,
            points: false,
        }]);
        assert!(s.starts_with("<svg") && s.ends_with("</svg>\n"));
        assert!(s.contains("t &lt; 1"));
        assert!(s.contains("<path d=\"M"));
        assert!(s.contains("1e-2") && s.contains("1e0"));
    }
}
