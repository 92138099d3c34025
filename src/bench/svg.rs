//! Line charts as hand-written SVG: enough for the report's figures, with no plotting dependency.

use std::fmt::Write as _;

/// One line of a chart: a value per x position (`None` leaves a gap).
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// One value per x tick.
    pub values: Vec<Option<f64>>,
    /// Stroke colour (any SVG colour).
    pub color: &'static str,
    /// Dashed stroke, to tell a second family of lines from the first.
    pub dashed: bool,
}

/// Colours for up to eight series, distinguishable in print.
pub const PALETTE: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// A "nice" step (1, 2 or 5 times a power of ten) giving about five ticks up to `max`.
fn nice_step(max: f64) -> f64 {
    let raw = (max / 5.0).max(1e-12);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The y axis of a chart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// Linear from 0.
    Linear,
    /// Logarithmic over whole decades (for quantities spanning orders of magnitude; values <= 0 are left out).
    Log,
}

/// An SVG line chart with categorical x ticks, a y axis in `scale`, and a legend on the right.
pub fn line_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    x_ticks: &[String],
    series: &[Series],
    scale: Scale,
) -> String {
    let (w, h) = (760.0, 420.0);
    let (left, right, top, bottom) = (70.0, 210.0, 40.0, 60.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let values = || series.iter().flat_map(|s| s.values.iter().flatten().copied());
    let max = values().fold(0.0f64, f64::max);
    let min_pos = values().filter(|&v| v > 0.0).fold(f64::INFINITY, f64::min);
    // `(a, b)`: the axis runs from `a` to `b` in the scale's own units (values, or their log10).
    let (ticks, step, a, b): (Vec<f64>, f64, f64, f64) = match scale {
        Scale::Linear => {
            let step = nice_step(if max > 0.0 { max } else { 1.0 });
            let ymax = (max / step).ceil().max(1.0) * step;
            let ticks = (0..=(ymax / step).round() as usize).map(|k| k as f64 * step).collect();
            (ticks, step, 0.0, ymax)
        }
        Scale::Log => {
            let lo = if min_pos.is_finite() { min_pos.log10().floor() } else { 0.0 };
            let hi = if max > 0.0 { max.log10().ceil().max(lo + 1.0) } else { lo + 1.0 };
            let mut ticks = Vec::new();
            for d in lo as i32..=hi as i32 {
                for m in [1.0, 2.0, 5.0] {
                    let t = m * 10f64.powi(d);
                    if t <= 10f64.powf(hi) * 1.0001 {
                        ticks.push(t);
                    }
                }
            }
            (ticks, 10f64.powf(lo), lo, hi)
        }
    };
    let n = x_ticks.len().max(1);
    let x = |i: usize| left + if n == 1 { pw / 2.0 } else { pw * i as f64 / (n - 1) as f64 };
    let y = |v: f64| {
        let u = if scale == Scale::Log { v.log10() } else { v };
        top + ph - ph * (u - a) / (b - a)
    };
    let shown = |v: f64| scale == Scale::Linear || v > 0.0;

    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(s, r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#, w / 2.0, escape(title));
    for &v in &ticks {
        let yy = y(v);
        let _ = writeln!(
            s,
            r##"<line x1="{left}" y1="{yy:.1}" x2="{:.1}" y2="{yy:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            left + pw,
            left - 6.0,
            yy + 4.0,
            format_tick(v, step)
        );
    }
    for (i, t) in x_ticks.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            x(i),
            top + ph + 18.0,
            escape(t)
        );
    }
    let _ = writeln!(
        s,
        r#"<line x1="{left}" y1="{top}" x2="{left}" y2="{:.1}" stroke="black"/><line x1="{left}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="black"/>"#,
        top + ph,
        top + ph,
        left + pw,
        top + ph
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
        left + pw / 2.0,
        h - 15.0,
        escape(x_label)
    );
    let _ = writeln!(
        s,
        r#"<text transform="translate(18 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
        top + ph / 2.0,
        escape(y_label)
    );
    for (k, se) in series.iter().enumerate() {
        let dash = if se.dashed { r#" stroke-dasharray="6 4""# } else { "" };
        // Consecutive present values form one polyline; a gap starts a new one.
        let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for (i, v) in se.values.iter().enumerate() {
            match v.filter(|&v| shown(v)) {
                Some(v) => runs.last_mut().expect("never empty").push((x(i), y(v))),
                None => runs.push(Vec::new()),
            }
        }
        for run in runs.iter().filter(|r| !r.is_empty()) {
            let pts: Vec<String> = run.iter().map(|(a, b)| format!("{a:.1},{b:.1}")).collect();
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"{dash}/>"#,
                pts.join(" "),
                se.color
            );
            for (a, b) in run {
                let _ = writeln!(s, r#"<circle cx="{a:.1}" cy="{b:.1}" r="3" fill="{}"/>"#, se.color);
            }
        }
        let ly = top + 10.0 + 20.0 * k as f64;
        let lx = left + pw + 15.0;
        let _ = writeln!(
            s,
            r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{}" stroke-width="2"{dash}/><text x="{:.1}" y="{:.1}">{}</text>"#,
            lx + 28.0,
            se.color,
            lx + 34.0,
            ly + 4.0,
            escape(&se.name)
        );
    }
    s.push_str("</svg>\n");
    s
}

fn format_tick(v: f64, step: f64) -> String {
    if step >= 1.0 || v >= 10.0 {
        format!("{v:.0}")
    } else if step >= 0.1 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}
