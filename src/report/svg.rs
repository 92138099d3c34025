//! Charts as hand-written SVG, the one plotter of both reports (`bench` figures, `accuracy` error–time planes), with
//! no plotting dependency.
//!
//! A [`Chart`] has categorical x positions (packet sizes, depths) or a value x axis, a value y axis, and series of
//! points joined by lines. Value axes are fitted to the data: nice ticks on the data's own range, logarithmic only
//! when the values span at least a decade (a factor of three gets a linear axis), and a separate `0` strip below a
//! logarithmic axis when some values are exactly zero. Point labels are placed greedily with collision boxes, so
//! they never cover each other or a marker; points that coincide share one letter, spelled out in a table under
//! the chart.
//!
//! The output is structured for machines as well as eyes: every series is one `<g class="series">` with its name
//! and point count in `data-name` and `data-points`, holding its polylines and one `<circle>` per point.

use std::fmt::Write as _;

/// Colours for up to eight series, distinguishable in print.
pub const PALETTE: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// One plotted point.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Position on the x axis: a value, or the index of a category.
    pub x: f64,
    /// Value on the y axis.
    pub y: f64,
    /// Text placed next to the point, if any.
    pub label: Option<String>,
    /// Tooltip text.
    pub title: Option<String>,
    /// Drawn with a black ring (the accuracy plots' frontier).
    pub ringed: bool,
}

impl Point {
    /// A point with no label, tooltip or ring.
    pub fn new(x: f64, y: f64) -> Point {
        Point { x, y, label: None, title: None, ringed: false }
    }
}

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points in drawing order; `None` breaks the line (no value at that position).
    pub points: Vec<Option<Point>>,
    /// Stroke and marker colour (any SVG colour).
    pub color: &'static str,
    /// Dashed stroke, to tell a second family of lines from the first.
    pub dashed: bool,
}

impl Series {
    /// A series over categorical x positions `0, 1, ...`: one value (or gap) per category.
    pub fn categorical(name: String, values: &[Option<f64>], color: &'static str, dashed: bool) -> Series {
        let points = values.iter().enumerate().map(|(i, v)| v.map(|y| Point::new(i as f64, y))).collect();
        Series { name, points, color, dashed }
    }
}

/// What the x axis shows.
#[derive(Clone, Debug)]
pub enum XAxis {
    /// Evenly spaced named positions; a point's `x` is the category's index.
    Categories(Vec<String>),
    /// A value axis fitted to the points' `x`.
    Values,
}

/// A line chart with a legend on the right.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// x axis caption (" (log scale)" is appended when the fitted axis is logarithmic).
    pub x_label: String,
    /// y axis caption (likewise).
    pub y_label: String,
    /// The x axis.
    pub x_axis: XAxis,
    /// The lines.
    pub series: Vec<Series>,
    /// Legend text for ringed points, when there are any.
    pub ring_legend: Option<String>,
}

/// Pixel layout: the plot area, and the margins that hold ticks, captions and the legend.
const WIDTH: f64 = 780.0;
const LEFT: f64 = 72.0;
const TOP: f64 = 40.0;
const PLOT_HEIGHT: f64 = 340.0;
const BOTTOM: f64 = 58.0;
const LABEL_FONT: f64 = 10.0;
/// Markers closer than this (pixels, centre to centre) are one cluster: their labels could not tell them apart.
const COINCIDENT: f64 = 7.0;
const MARKER_RADIUS: f64 = 3.5;
/// Space between the `0` strip of a logarithmic axis and the axis proper.
const ZERO_GAP: f64 = 22.0;
/// Inset of the data range inside the plot frame, so no marker sits on the frame.
const INSET: f64 = 10.0;

/// A value axis fitted to its data, mapping values to pixels along `[p0, p1]`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Axis {
    log: bool,
    /// The axis range, nice-rounded outwards from the data's.
    lo: f64,
    hi: f64,
    /// Labelled tick values (in values, not log10).
    ticks: Vec<f64>,
    /// Grid lines without a label, between the ticks of a logarithmic axis over several decades.
    minor: Vec<f64>,
    /// Step between linear ticks, for their number format.
    step: f64,
    /// Whether a `0` strip is drawn below a logarithmic axis (some values are zero).
    zero_strip: bool,
}

/// The nice numbers `m * 10^k` (m in 1, 2, 5) closest to `raw` from above.
fn nice_step(raw: f64) -> f64 {
    let raw = raw.max(1e-300);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f <= 1.0 + 1e-9 {
        1.0
    } else if f <= 2.0 + 1e-9 {
        2.0
    } else if f <= 5.0 + 1e-9 {
        5.0
    } else {
        10.0
    }
}

impl Axis {
    /// Fits an axis to `values` (non-finite ones ignored): logarithmic when the positive values span at least a
    /// decade and none is negative, else linear with about five nice ticks over the data's range.
    pub(crate) fn fit(values: &[f64]) -> Axis {
        let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        let min = finite.iter().copied().fold(f64::INFINITY, f64::min);
        let max = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if finite.is_empty() {
            return Axis::linear(0.0, 1.0);
        }
        let min_pos = finite.iter().copied().filter(|&v| v > 0.0).fold(f64::INFINITY, f64::min);
        if min >= 0.0 && min_pos.is_finite() && max / min_pos >= 10.0 {
            Axis::logarithmic(min_pos, max, min == 0.0)
        } else {
            Axis::linear(min, max)
        }
    }

    fn linear(min: f64, max: f64) -> Axis {
        let (min, max) = if max - min > 1e-12 * max.abs().max(1e-300) {
            (min, max)
        } else {
            // One value: a range around it (or around zero).
            let pad = if min == 0.0 { 1.0 } else { min.abs() * 0.1 };
            (min - pad, max + pad)
        };
        let step = nice_step((max - min) / 5.0);
        let lo = (min / step + 1e-9).floor() * step;
        let hi = (max / step - 1e-9).ceil() * step;
        let n = ((hi - lo) / step).round() as usize;
        let ticks = (0..=n).map(|k| lo + k as f64 * step).collect();
        Axis { log: false, lo, hi, ticks, minor: Vec::new(), step, zero_strip: false }
    }

    fn logarithmic(min: f64, max: f64, zero_strip: bool) -> Axis {
        // The ends are the nice numbers (1, 2 or 5 times a power of ten) just outside the data; the candidates run
        // a decade beyond the data either side, so both exist.
        let candidates: Vec<f64> = ((min.log10().floor() as i32 - 1)..=(max.log10().ceil() as i32 + 1))
            .flat_map(|d| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(d)))
            .collect();
        let lo = candidates.iter().copied().filter(|&t| t <= min * (1.0 + 1e-9)).fold(f64::NEG_INFINITY, f64::max);
        let hi = candidates.iter().copied().filter(|&t| t >= max * (1.0 - 1e-9)).fold(f64::INFINITY, f64::min);
        let within: Vec<f64> =
            candidates.into_iter().filter(|&t| t >= lo * (1.0 - 1e-9) && t <= hi * (1.0 + 1e-9)).collect();
        // Over a few decades 1, 2 and 5 are all labelled; over more they would crowd the axis, so only powers of
        // ten are, and the rest are grid lines.
        let is_decade = |t: f64| (t.log10() - t.log10().round()).abs() < 1e-9;
        let (ticks, minor) = if (hi / lo).log10() > 2.5 {
            within.into_iter().partition(|&t| is_decade(t))
        } else {
            (within, Vec::new())
        };
        Axis { log: true, lo, hi, ticks, minor, step: 0.0, zero_strip }
    }

    /// Whether the axis is logarithmic.
    pub(crate) fn is_log(&self) -> bool {
        self.log
    }

    /// Tick values, `0` first when there is a zero strip.
    pub(crate) fn ticks(&self) -> Vec<f64> {
        let mut t = Vec::new();
        if self.zero_strip {
            t.push(0.0);
        }
        t.extend(&self.ticks);
        t
    }

    /// The range of values the axis shows (a zero strip aside).
    #[cfg(test)]
    pub(crate) fn range(&self) -> (f64, f64) {
        (self.lo, self.hi)
    }

    /// Pixel of `v` on an axis drawn from `p0` (the low end) to `p1`.
    fn pixel(&self, v: f64, p0: f64, p1: f64) -> f64 {
        let dir = if p1 >= p0 { 1.0 } else { -1.0 };
        let (a, b) = if self.log && self.zero_strip { (p0 + dir * ZERO_GAP, p1) } else { (p0, p1) };
        let (a, b) = (a + dir * INSET, b - dir * INSET);
        let (u, lo, hi) = if self.log {
            if v <= 0.0 {
                return p0 + dir * INSET * 0.5;
            }
            (v.log10(), self.lo.log10(), self.hi.log10())
        } else {
            (v, self.lo, self.hi)
        };
        a + (b - a) * (u - lo) / (hi - lo).max(1e-300)
    }

    fn tick_text(&self, v: f64) -> String {
        if v == 0.0 {
            return "0".into();
        }
        if self.log {
            let a = v.abs();
            if !(1e-3..1e5).contains(&a) {
                let e = v.log10().floor() as i32;
                let m = v / 10f64.powi(e);
                return if (m - 1.0).abs() < 1e-6 { format!("1e{e}") } else { format!("{m:.0}e{e}") };
            }
            // Enough decimals for the mantissa's one significant digit.
            let decimals = (-(a.log10().floor()) as i32).max(0) as usize;
            return format!("{v:.decimals$}");
        }
        let decimals = if self.step >= 1.0 { 0 } else { (-(self.step.log10().floor()) as i32).max(0) as usize };
        format!("{v:.decimals$}")
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Estimated width of `text` at `size` pixels in a sans-serif font (generous, so estimated boxes cover the ink).
fn text_width(text: &str, size: f64) -> f64 {
    text.chars().map(|c| if c.is_ascii_uppercase() || c == 'm' || c == 'w' { 0.8 } else { 0.6 }).sum::<f64>() * size
}

/// An axis-aligned box in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rect {
    pub(crate) x0: f64,
    pub(crate) y0: f64,
    pub(crate) x1: f64,
    pub(crate) y1: f64,
}

impl Rect {
    fn around(x: f64, y: f64, r: f64) -> Rect {
        Rect { x0: x - r, y0: y - r, x1: x + r, y1: y + r }
    }

    fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }

    fn inside(&self, o: &Rect) -> bool {
        self.x0 >= o.x0 && self.x1 <= o.x1 && self.y0 >= o.y0 && self.y1 <= o.y1
    }

    /// Whether the segment `a-b` passes through the box (Liang–Barsky clipping).
    fn crosses(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let d = (b.0 - a.0, b.1 - a.1);
        for (p, q) in [(-d.0, a.0 - self.x0), (d.0, self.x1 - a.0), (-d.1, a.1 - self.y0), (d.1, self.y1 - a.1)] {
            if p == 0.0 {
                if q < 0.0 {
                    return false;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
        t0 <= t1
    }

    /// The point of the box nearest to `(x, y)`.
    fn nearest(&self, x: f64, y: f64) -> (f64, f64) {
        (x.clamp(self.x0, self.x1), y.clamp(self.y0, self.y1))
    }
}

/// A point in pixels.
type Pixel = (f64, f64);

/// A label to place: its anchor (the point it names) and its box size.
#[derive(Clone, Debug)]
pub(crate) struct LabelRequest {
    pub(crate) anchor: (f64, f64),
    pub(crate) width: f64,
    pub(crate) height: f64,
}

/// Where a label went: its box, and whether it sits far enough from its point to need a leader line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Placement {
    pub(crate) rect: Rect,
    pub(crate) leader: bool,
    /// False when every candidate position collided; the label is then at the least bad one.
    pub(crate) clear: bool,
}

/// Greedy label placement with collision boxes: labels in `requests` are placed one at a time, the most crowded
/// first, each at the nearest of 8 directions x 8 distances around its point where its box stays inside `bounds`
/// and overlaps no marker in `markers` and no label placed before it; crossing a line of `segments` costs a little.
/// Returns one placement per request, in request order.
pub(crate) fn place_labels(
    requests: &[LabelRequest],
    markers: &[(f64, f64)],
    segments: &[(Pixel, Pixel)],
    bounds: Rect,
) -> Vec<Placement> {
    let marker_boxes: Vec<Rect> = markers.iter().map(|&(x, y)| Rect::around(x, y, MARKER_RADIUS + 1.0)).collect();
    let crowd = |r: &LabelRequest| markers.iter().filter(|m| (m.0 - r.anchor.0).hypot(m.1 - r.anchor.1) < 40.0).count();
    let mut order: Vec<usize> = (0..requests.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(crowd(&requests[i])), i));
    let mut placed: Vec<Option<Placement>> = vec![None; requests.len()];
    let mut taken: Vec<Rect> = Vec::new();
    const DISTANCES: [f64; 8] = [3.0, 8.0, 14.0, 22.0, 32.0, 45.0, 62.0, 85.0];
    // Right of the point first (where a reader looks), then above and below it, then left: a label to the left
    // reads as naming whatever lies further left.
    const DIRECTIONS: [(f64, f64); 8] =
        [(1.0, 0.0), (1.0, -1.0), (1.0, 1.0), (0.0, -1.0), (0.0, 1.0), (-1.0, 0.0), (-1.0, -1.0), (-1.0, 1.0)];
    for i in order {
        let r = &requests[i];
        let (ax, ay) = r.anchor;
        let mut best: Option<(f64, Rect, f64)> = None;
        for &d in &DISTANCES {
            for &(dx, dy) in &DIRECTIONS {
                // The box edge (or corner) nearest the point lies `MARKER_RADIUS + d` away from it.
                let off = MARKER_RADIUS + d;
                let cx = ax + dx * (off + r.width / 2.0);
                let cy = ay + dy * (off + r.height / 2.0);
                let rect = Rect {
                    x0: cx - r.width / 2.0,
                    y0: cy - r.height / 2.0,
                    x1: cx + r.width / 2.0,
                    y1: cy + r.height / 2.0,
                };
                let hard = usize::from(!rect.inside(&bounds))
                    + marker_boxes.iter().filter(|m| m.overlaps(&rect)).count()
                    + taken.iter().filter(|t| t.overlaps(&rect)).count();
                let soft = segments.iter().filter(|&&(a, b)| rect.crosses(a, b)).count();
                let cost = 1e6 * hard as f64 + 12.0 * soft as f64 + d;
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, rect, d));
                }
            }
        }
        let (cost, rect, d) = best.expect("there are candidates");
        taken.push(rect);
        placed[i] = Some(Placement { rect, leader: d > DISTANCES[0], clear: cost < 1e6 });
    }
    placed.into_iter().map(|p| p.expect("every request is placed")).collect()
}

/// Single-linkage clusters of points closer than [`COINCIDENT`]: index lists, in order of first member.
fn clusters(points: &[(f64, f64)]) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..points.len()).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            if (points[i].0 - points[j].0).hypot(points[i].1 - points[j].1) < COINCIDENT {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut group_of = vec![usize::MAX; points.len()];
    for i in 0..points.len() {
        let r = root(&mut parent, i);
        if group_of[r] == usize::MAX {
            group_of[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[group_of[r]].push(i);
    }
    groups
}

impl Chart {
    fn x_values(&self) -> Vec<f64> {
        self.series.iter().flat_map(|s| s.points.iter().flatten().map(|p| p.x)).collect()
    }

    fn y_values(&self) -> Vec<f64> {
        self.series.iter().flat_map(|s| s.points.iter().flatten().map(|p| p.y)).collect()
    }

    /// The fitted y axis.
    pub(crate) fn y_axis(&self) -> Axis {
        Axis::fit(&self.y_values())
    }

    /// The fitted x axis of a value chart (`None` for categories).
    pub(crate) fn x_value_axis(&self) -> Option<Axis> {
        match self.x_axis {
            XAxis::Values => Some(Axis::fit(&self.x_values())),
            XAxis::Categories(_) => None,
        }
    }

    /// The chart as an SVG document.
    pub fn render(&self) -> String {
        let legend_width = self
            .series
            .iter()
            .map(|s| s.name.as_str())
            .chain(self.ring_legend.as_deref())
            .map(|n| text_width(n, 12.0))
            .fold(60.0, f64::max)
            + 50.0;
        let plot_width = WIDTH - LEFT - legend_width - 16.0;
        let (x0, x1, y0, y1) = (LEFT, LEFT + plot_width, TOP + PLOT_HEIGHT, TOP);
        let y_axis = self.y_axis();
        let x_axis = self.x_value_axis();
        let n_categories = match &self.x_axis {
            XAxis::Categories(c) => c.len().max(1),
            XAxis::Values => 1,
        };
        let px = |x: f64| match &x_axis {
            Some(a) => a.pixel(x, x0, x1),
            None if n_categories == 1 => (x0 + x1) / 2.0,
            None => x0 + INSET + (plot_width - 2.0 * INSET) * x / (n_categories - 1) as f64,
        };
        let py = |y: f64| y_axis.pixel(y, y0, y1);
        let shown = |p: &Point| p.x.is_finite() && p.y.is_finite();

        // Markers, line segments and label requests in pixels.
        let mut markers = Vec::new();
        let mut segments = Vec::new();
        let mut labelled: Vec<(usize, (f64, f64), String)> = Vec::new();
        for (k, se) in self.series.iter().enumerate() {
            let mut prev: Option<(f64, f64)> = None;
            for p in &se.points {
                match p.as_ref().filter(|p| shown(p)) {
                    Some(p) => {
                        let at = (px(p.x), py(p.y));
                        markers.push(at);
                        if let Some(q) = prev {
                            segments.push((q, at));
                        }
                        prev = Some(at);
                        if let Some(l) = &p.label {
                            labelled.push((k, at, l.clone()));
                        }
                    }
                    None => prev = None,
                }
            }
        }
        // Coincident labelled points share a letter; the rest get their own text.
        let groups = clusters(&labelled.iter().map(|l| l.1).collect::<Vec<_>>());
        let mut requests = Vec::new();
        let mut texts: Vec<(String, &'static str)> = Vec::new();
        let mut table: Vec<(String, Vec<usize>)> = Vec::new();
        for g in &groups {
            let anchor = labelled[g[0]].1;
            if g.len() == 1 {
                let (k, _, text) = &labelled[g[0]];
                texts.push((text.clone(), self.series[*k].color));
            } else {
                let letter = letter(table.len());
                table.push((letter.clone(), g.clone()));
                texts.push((letter, "black"));
            }
            let text = &texts.last().expect("just pushed").0;
            requests.push(LabelRequest { anchor, width: text_width(text, LABEL_FONT) + 2.0, height: LABEL_FONT + 3.0 });
        }
        let bounds = Rect { x0, y0: y1, x1, y1: y0 };
        let placements = place_labels(&requests, &markers, &segments, bounds);

        // The table of coincident points under the plot: per letter, each point's series and label in its colour,
        // wrapped to the chart's width (a wrapped entry is a tspan starting a new line).
        const TABLE_FONT: f64 = 11.0;
        const TABLE_LINE: f64 = 16.0;
        let table_top = TOP + PLOT_HEIGHT + BOTTOM + 8.0;
        let mut table_svg = Vec::new();
        let mut table_lines = 0usize;
        for (letter, members) in &table {
            let indent = x0 + 16.0;
            let mut line = format!(
                r#"<text x="{x0}" y="{:.1}" font-size="{TABLE_FONT}"><tspan font-weight="bold">{letter}</tspan>"#,
                table_top + TABLE_LINE * table_lines as f64
            );
            table_lines += 1;
            let mut used = text_width(&format!("{letter}: "), TABLE_FONT);
            for (n, &m) in members.iter().enumerate() {
                let (k, _, text) = &labelled[m];
                let se = &self.series[*k];
                let entry = format!("{} {}", se.name, text);
                let width = text_width(&entry, TABLE_FONT) + text_width("; ", TABLE_FONT);
                let sep = if n == 0 { ": " } else { "; " };
                let wrap = if used + width > WIDTH - 10.0 - x0 && n > 0 {
                    used = indent - x0;
                    table_lines += 1;
                    format!(r#" x="{indent}" dy="{TABLE_LINE}""#)
                } else {
                    String::new()
                };
                used += width;
                let _ = write!(line, r#"{sep}<tspan fill="{}"{wrap}>{}</tspan>"#, se.color, escape(&entry));
            }
            line.push_str("</text>");
            table_svg.push(line);
        }
        let table_height = if table.is_empty() { 0.0 } else { 10.0 + TABLE_LINE * table_lines as f64 };
        let height = TOP + PLOT_HEIGHT + BOTTOM + table_height;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" viewBox="0 0 {WIDTH} {height}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="{WIDTH}" height="{height}" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
            (x0 + x1) / 2.0,
            escape(&self.title)
        );
        // Grid and ticks.
        for v in &y_axis.minor {
            let y = py(*v);
            let _ = writeln!(s, r##"<line x1="{x0}" y1="{y:.1}" x2="{x1:.1}" y2="{y:.1}" stroke="#eee"/>"##);
        }
        if let Some(a) = &x_axis {
            for v in &a.minor {
                let x = px(*v);
                let _ = writeln!(s, r##"<line x1="{x:.1}" y1="{y1}" x2="{x:.1}" y2="{y0}" stroke="#eee"/>"##);
            }
        }
        for v in y_axis.ticks() {
            let y = py(v);
            let _ = writeln!(
                s,
                r##"<line x1="{x0}" y1="{y:.1}" x2="{x1:.1}" y2="{y:.1}" stroke="#ddd"/><text class="ytick" x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                x0 - 6.0,
                y + 4.0,
                y_axis.tick_text(v)
            );
        }
        match (&self.x_axis, &x_axis) {
            (XAxis::Categories(names), _) => {
                for (i, t) in names.iter().enumerate() {
                    let x = px(i as f64);
                    let _ = writeln!(
                        s,
                        r#"<text class="xtick" x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                        y0 + 18.0,
                        escape(t)
                    );
                }
            }
            (XAxis::Values, Some(a)) => {
                for v in a.ticks() {
                    let x = px(v);
                    let _ = writeln!(
                        s,
                        r##"<line x1="{x:.1}" y1="{y1}" x2="{x:.1}" y2="{y0}" stroke="#ddd"/><text class="xtick" x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                        y0 + 18.0,
                        a.tick_text(v)
                    );
                }
            }
            (XAxis::Values, None) => {}
        }
        let _ = writeln!(
            s,
            r#"<rect x="{x0}" y="{y1}" width="{plot_width:.1}" height="{PLOT_HEIGHT}" fill="none" stroke="black"/>"#
        );
        if y_axis.zero_strip {
            // A break in the frame between the `0` strip and the logarithmic axis.
            let yb = y0 - ZERO_GAP * 0.6;
            let _ = writeln!(
                s,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="black"/><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="black"/>"#,
                x0 - 5.0,
                yb + 3.0,
                x0 + 5.0,
                yb - 1.0,
                x0 - 5.0,
                yb + 7.0,
                x0 + 5.0,
                yb + 3.0
            );
        }
        let log_note = |log: bool| if log { " (log scale)" } else { "" };
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}{}</text>"#,
            (x0 + x1) / 2.0,
            y0 + 40.0,
            escape(&self.x_label),
            log_note(x_axis.as_ref().is_some_and(Axis::is_log))
        );
        let _ = writeln!(
            s,
            r#"<text transform="translate(16 {:.1}) rotate(-90)" text-anchor="middle">{}{}</text>"#,
            (y0 + y1) / 2.0,
            escape(&self.y_label),
            log_note(y_axis.is_log())
        );

        // Series: one group each, with its polylines (a gap starts a new one) and one marker per point.
        for se in &self.series {
            let dash = if se.dashed { r#" stroke-dasharray="6 4""# } else { "" };
            let count = se.points.iter().flatten().filter(|p| shown(p)).count();
            let _ = writeln!(s, r#"<g class="series" data-name="{}" data-points="{count}">"#, escape(&se.name));
            let mut runs: Vec<Vec<&Point>> = vec![Vec::new()];
            for p in &se.points {
                match p.as_ref().filter(|p| shown(p)) {
                    Some(p) => runs.last_mut().expect("never empty").push(p),
                    None => runs.push(Vec::new()),
                }
            }
            for run in runs.iter().filter(|r| r.len() > 1) {
                let pts: Vec<String> = run.iter().map(|p| format!("{:.1},{:.1}", px(p.x), py(p.y))).collect();
                let _ = writeln!(
                    s,
                    r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"{dash}/>"#,
                    pts.join(" "),
                    se.color
                );
            }
            for p in runs.iter().flatten() {
                let title = p.title.as_ref().map_or(String::new(), |t| format!("<title>{}</title>", escape(t)));
                let _ = writeln!(
                    s,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="{MARKER_RADIUS}" fill="{}">{title}</circle>"#,
                    px(p.x),
                    py(p.y),
                    se.color
                );
            }
            s.push_str("</g>\n");
        }
        for p in self.series.iter().flat_map(|se| se.points.iter().flatten()).filter(|p| p.ringed && shown(p)) {
            let _ = writeln!(
                s,
                r#"<circle class="ring" cx="{:.1}" cy="{:.1}" r="7" fill="none" stroke="black"/>"#,
                px(p.x),
                py(p.y)
            );
        }

        // Labels, with a leader line from the point when placed away from it.
        s.push_str("<g class=\"labels\">\n");
        for ((text, color), (req, pl)) in texts.iter().zip(requests.iter().zip(&placements)) {
            if pl.leader {
                let (lx, ly) = pl.rect.nearest(req.anchor.0, req.anchor.1);
                let _ = writeln!(
                    s,
                    r##"<line class="leader" x1="{:.1}" y1="{:.1}" x2="{lx:.1}" y2="{ly:.1}" stroke="#555" stroke-width="1"/>"##,
                    req.anchor.0, req.anchor.1
                );
            }
            let _ = writeln!(
                s,
                r#"<text class="label" x="{:.1}" y="{:.1}" font-size="{LABEL_FONT}" fill="{color}" data-box="{:.1} {:.1} {:.1} {:.1}">{}</text>"#,
                pl.rect.x0 + 1.0,
                pl.rect.y1 - 3.0,
                pl.rect.x0,
                pl.rect.y0,
                pl.rect.x1,
                pl.rect.y1,
                escape(text)
            );
        }
        s.push_str("</g>\n");

        // Legend.
        let lx = x1 + 16.0;
        let mut ly = y1 + 10.0;
        for se in &self.series {
            let dash = if se.dashed { r#" stroke-dasharray="6 4""# } else { "" };
            let _ = writeln!(
                s,
                r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{}" stroke-width="2"{dash}/><circle cx="{:.1}" cy="{ly:.1}" r="{MARKER_RADIUS}" fill="{}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                lx + 28.0,
                se.color,
                lx + 14.0,
                se.color,
                lx + 36.0,
                ly + 4.0,
                escape(&se.name)
            );
            ly += 20.0;
        }
        if let Some(ring) = &self.ring_legend {
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{ly:.1}" r="7" fill="none" stroke="black"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                lx + 14.0,
                lx + 36.0,
                ly + 4.0,
                escape(ring)
            );
        }

        if !table_svg.is_empty() {
            s.push_str("<g class=\"coincident\">\n");
            for line in &table_svg {
                let _ = writeln!(s, "{line}");
            }
            s.push_str("</g>\n");
        }
        s.push_str("</svg>\n");
        s
    }
}

/// `A`, `B`, ..., `Z`, `AA`, ...
fn letter(i: usize) -> String {
    let mut n = i;
    let mut out = Vec::new();
    loop {
        out.push(b'A' + (n % 26) as u8);
        if n < 26 {
            break;
        }
        n = n / 26 - 1;
    }
    out.reverse();
    String::from_utf8(out).expect("ASCII letters")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_fit_the_data() {
        // A factor of three: linear, ticks inside a small margin of the data.
        let a = Axis::fit(&[0.1, 0.15, 0.3]);
        assert!(!a.is_log());
        let (lo, hi) = a.range();
        assert!((0.05..=0.1).contains(&lo) && (0.3..=0.35).contains(&hi), "{a:?}");
        assert!(a.ticks().len() >= 3 && a.ticks().len() <= 11, "{a:?}");
        // Two decades: logarithmic, from the nice number below the least value to the one above the greatest,
        // not whole decades.
        let a = Axis::fit(&[0.059, 0.2, 1.55]);
        assert!(a.is_log());
        assert_eq!(a.range(), (0.05, 2.0));
        assert_eq!(a.ticks(), vec![0.05, 0.1, 0.2, 0.5, 1.0, 2.0]);
        // Zeros below a logarithmic axis get their own strip.
        let a = Axis::fit(&[0.0, 5e-5, 1e-1]);
        assert!(a.is_log() && a.ticks()[0] == 0.0);
        assert!(a.pixel(0.0, 400.0, 40.0) > a.pixel(5e-5, 400.0, 40.0) + 15.0);
        // Many decades: powers of ten labelled, the 2s and 5s grid lines only.
        let a = Axis::fit(&[2e-5, 0.15]);
        assert_eq!(a.range(), (2e-5, 0.2));
        assert_eq!(a.ticks(), vec![1e-4, 1e-3, 1e-2, 1e-1]);
        assert_eq!(a.minor.len(), 9);
        // Degenerate input still gives a usable axis.
        assert!(!Axis::fit(&[]).is_log());
        let a = Axis::fit(&[2.0, 2.0]);
        assert!(a.range().0 < 2.0 && a.range().1 > 2.0);
        assert_eq!(Axis::fit(&[1.0, 3.0]).tick_text(1.5), "1.5");
        assert_eq!(Axis::fit(&[1e-5, 1.0]).tick_text(1e-5), "1e-5");
        assert_eq!(Axis::fit(&[0.01, 1.0]).tick_text(0.05), "0.05");
    }

    #[test]
    fn labels_of_a_crowded_cluster_do_not_overlap() {
        // Twelve points close together on a line, each with a label, in a roomy plot.
        let markers: Vec<(f64, f64)> = (0..12).map(|i| (200.0 + 9.0 * i as f64, 200.0)).collect();
        let requests: Vec<LabelRequest> =
            markers.iter().map(|&anchor| LabelRequest { anchor, width: 40.0, height: 13.0 }).collect();
        let segments: Vec<_> = markers.windows(2).map(|w| (w[0], w[1])).collect();
        let bounds = Rect { x0: 0.0, y0: 0.0, x1: 600.0, y1: 400.0 };
        let placed = place_labels(&requests, &markers, &segments, bounds);
        for (i, a) in placed.iter().enumerate() {
            assert!(a.clear, "label {i} collided");
            assert!(a.rect.inside(&bounds));
            for m in &markers {
                assert!(!a.rect.overlaps(&Rect::around(m.0, m.1, MARKER_RADIUS)), "label {i} covers a marker");
            }
            for b in &placed[i + 1..] {
                assert!(!a.rect.overlaps(&b.rect), "labels overlap: {a:?} {b:?}");
            }
        }
    }

    #[test]
    fn coincident_points_share_a_letter_and_the_series_are_tagged() {
        let point = |x: f64, y: f64, label: &str| Some(Point { label: Some(label.into()), ..Point::new(x, y) });
        let chart = Chart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_axis: XAxis::Values,
            series: vec![
                Series {
                    name: "a".into(),
                    points: vec![point(1.0, 1.0, "a1"), point(2.0, 3.0, "a2")],
                    color: PALETTE[0],
                    dashed: false,
                },
                Series {
                    name: "b".into(),
                    points: vec![point(1.0, 1.0, "b1"), None, point(3.0, 2.0, "b3")],
                    color: PALETTE[1],
                    dashed: true,
                },
            ],
            ring_legend: None,
        };
        let svg = chart.render();
        assert!(svg.contains(r#"<g class="series" data-name="a" data-points="2">"#), "{svg}");
        assert!(svg.contains(r#"<g class="series" data-name="b" data-points="2">"#), "{svg}");
        // a1 and b1 coincide: one letter, spelled out below; a2 and b3 are labelled by name.
        assert!(svg.contains(">A</text>") && svg.contains(">a a1</tspan>") && svg.contains(">b b1</tspan>"), "{svg}");
        assert!(svg.contains(">a2</text>") && svg.contains(">b3</text>"));
        assert!(!svg.contains(">a1</text>"));
        // b has a gap: no polyline joins its two points.
        assert_eq!(svg.matches("<polyline").count(), 1);
        assert_eq!(letter(0), "A");
        assert_eq!(letter(27), "AB");
    }
}
