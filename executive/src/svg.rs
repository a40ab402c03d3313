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

impl Plot<'_> {
    pub fn render(&self, series: &[Series<'_>]) -> String {
        let ty = |y: f64| {
            if self.log_y {
                y.abs().max(1e-300).log10()
            } else {
                y
            }
        };
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for s in series {
            for (&x, &y) in s.x.iter().zip(s.y) {
                if !(x.is_finite() && y.is_finite()) || (self.log_y && y <= 0.0) {
                    continue;
                }
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(ty(y));
                y1 = y1.max(ty(y));
            }
        }
        for (v, _) in &self.hlines {
            if v.is_finite() && (!self.log_y || *v > 0.0) {
                y0 = y0.min(ty(*v));
                y1 = y1.max(ty(*v));
            }
        }
        if let Some((a, b)) = self.x_range {
            (x0, x1) = (a, b);
        }
        if let Some((a, b)) = self.y_range {
            (y0, y1) = (ty(a), ty(b));
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        if y1 <= y0 {
            y1 = y0 + 1.0;
        }
        if self.log_y {
            y0 = y0.floor();
            y1 = y1.ceil();
        } else if self.y_range.is_none() {
            let pad = 0.05 * (y1 - y0);
            y0 -= pad;
            y1 += pad;
        }
        let px = |x: f64| L + (x - x0) / (x1 - x0) * (W - L - R);
        let py = |y: f64| {
            let f = (ty(y) - y0) / (y1 - y0);
            if self.invert_y {
                T + f * (H - T - B)
            } else {
                H - B - f * (H - T - B)
            }
        };
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = write!(
            s,
            r#"<text x="{}" y="20" font-size="14" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            esc(self.title)
        );
        let _ = write!(
            s,
            r##"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="#333"/>"##,
            W - L - R,
            H - T - B
        );
        // x ticks
        for x in nice_ticks(x0, x1) {
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{}" text-anchor="middle">{}</text>"#,
                px(x),
                H - B + 16.0,
                num(x)
            );
        }
        // y ticks
        if self.log_y {
            let mut e = y0 as i32;
            while e as f64 <= y1 {
                let y = 10f64.powi(e);
                let _ = write!(
                    s,
                    r##"<line x1="{L}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="#ddd"/>"##,
                    W - R,
                    py(y),
                    py(y)
                );
                let _ = write!(
                    s,
                    r#"<text x="{}" y="{:.1}" text-anchor="end">1e{e}</text>"#,
                    L - 4.0,
                    py(y) + 4.0
                );
                e += 1;
            }
        } else {
            for y in nice_ticks(y0, y1) {
                let _ = write!(
                    s,
                    r##"<line x1="{L}" x2="{}" y1="{:.1}" y2="{:.1}" stroke="#eee"/>"##,
                    W - R,
                    py(y),
                    py(y)
                );
                let _ = write!(
                    s,
                    r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
                    L - 4.0,
                    py(y) + 4.0,
                    num(y)
                );
            }
        }
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            H - 12.0,
            esc(self.x_label)
        );
        let _ = write!(
            s,
            r#"<text transform="translate(16,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            (T + H - B) / 2.0,
            esc(self.y_label)
        );
        for (i, (v, label)) in self.hlines.iter().enumerate() {
            if !v.is_finite() || (self.log_y && *v <= 0.0) {
                continue;
            }
            let y = py(*v);
            let ly = T + 10.0 + 16.0 * (series.len() + i) as f64;
            let _ = write!(
                s,
                r##"<line x1="{L}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#000" stroke-dasharray="6,4"/>"##,
                W - R
            );
            let _ = write!(
                s,
                r##"<line x1="{}" x2="{}" y1="{ly}" y2="{ly}" stroke="#000" stroke-dasharray="4,2"/><text x="{}" y="{}">{}</text>"##,
                W - R + 8.0,
                W - R + 22.0,
                W - R + 26.0,
                ly + 4.0,
                esc(label)
            );
        }
        for (i, ser) in series.iter().enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            let n = ser.x.len().min(ser.y.len());
            let stride = (n / 2000).max(1);
            if ser.points {
                for k in (0..n).step_by(stride) {
                    let (x, y) = (ser.x[k], ser.y[k]);
                    if x.is_finite() && y.is_finite() {
                        let _ = write!(
                            s,
                            r#"<circle cx="{:.1}" cy="{:.1}" r="1.5" fill="{c}"/>"#,
                            px(x),
                            py(y)
                        );
                    }
                }
            } else {
                let mut d = String::new();
                let mut pen_up = true;
                for k in (0..n).step_by(stride) {
                    let (x, y) = (ser.x[k], ser.y[k]);
                    if !(x.is_finite() && y.is_finite()) || (self.log_y && y <= 0.0) {
                        pen_up = true;
                        continue;
                    }
                    let _ = write!(
                        d,
                        "{}{:.1},{:.1} ",
                        if pen_up { "M" } else { "L" },
                        px(x),
                        py(y)
                    );
                    pen_up = false;
                }
                let _ = write!(
                    s,
                    r#"<path d="{d}" fill="none" stroke="{c}" stroke-width="1.4"/>"#
                );
            }
            let ly = T + 14.0 + 16.0 * i as f64;
            let _ = write!(
                s,
                r#"<rect x="{}" y="{}" width="14" height="4" fill="{c}"/>"#,
                W - R + 8.0,
                ly - 4.0
            );
            let _ = write!(
                s,
                r#"<text x="{}" y="{}">{}</text>"#,
                W - R + 26.0,
                ly,
                esc(ser.label)
            );
        }
        s.push_str("</svg>\n");
        s
    }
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
