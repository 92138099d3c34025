//! Readers for the reports `raystream bench` and `raystream accuracy` write, so their tests can check contents
//! (table rows, plotted series, label boxes) rather than that a file exists.
#![allow(dead_code)] // each test binary uses its own subset of these readers

/// The Markdown table that follows the first line starting with `heading`: its header cells and its rows' cells.
///
/// # Panics
/// If there is no such heading or no table after it.
pub fn markdown_table(md: &str, heading: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let start = md.lines().position(|l| l.starts_with(heading)).unwrap_or_else(|| panic!("no heading {heading:?}"));
    let cells = |l: &str| -> Vec<String> {
        l.trim().trim_start_matches('|').trim_end_matches('|').split('|').map(|c| c.trim().to_string()).collect()
    };
    let mut lines = md.lines().skip(start + 1).skip_while(|l| !l.starts_with('|'));
    let header = cells(lines.next().unwrap_or_else(|| panic!("no table after {heading:?}")));
    let rule = lines.next().expect("a rule line under the header");
    assert!(rule.starts_with("|---"), "not a Markdown table rule: {rule}");
    let rows = lines.take_while(|l| l.starts_with('|')).map(cells).collect();
    (header, rows)
}

/// The value of attribute `name` in the tag text `tag`.
pub fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let len = tag[at..].find('"')?;
    Some(&tag[at..at + len])
}

/// One `<g class="series">` of a chart.
#[derive(Debug)]
pub struct SvgSeries {
    /// `data-name`.
    pub name: String,
    /// `data-points`.
    pub declared_points: usize,
    /// `<circle>` markers inside the group.
    pub markers: usize,
    /// Points over all the group's polylines.
    pub line_points: usize,
    /// The markers' centres.
    pub centres: Vec<(f64, f64)>,
}

/// Every series of an SVG chart, in document order.
pub fn svg_series(svg: &str) -> Vec<SvgSeries> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(at) = rest.find("<g class=\"series\"") {
        let group = &rest[at..];
        let end = group.find("</g>").expect("a closed series group");
        let body = &group[..end];
        let open = &body[..body.find('>').expect("a tag")];
        let tags: Vec<&str> = body.split('<').collect();
        let centres: Vec<(f64, f64)> = tags
            .iter()
            .filter(|t| t.starts_with("circle"))
            .map(|t| (attr(t, "cx").unwrap().parse().unwrap(), attr(t, "cy").unwrap().parse().unwrap()))
            .collect();
        let line_points = tags
            .iter()
            .filter(|t| t.starts_with("polyline"))
            .map(|t| attr(t, "points").unwrap().split_whitespace().count())
            .sum();
        out.push(SvgSeries {
            name: attr(open, "data-name").expect("data-name").replace("&amp;", "&"),
            declared_points: attr(open, "data-points").expect("data-points").parse().unwrap(),
            markers: centres.len(),
            line_points,
            centres,
        });
        rest = &group[end..];
    }
    out
}

/// The boxes (`x0 y0 x1 y1`) and texts of every placed point label.
pub fn svg_labels(svg: &str) -> Vec<([f64; 4], String)> {
    svg.split("<text class=\"label\"")
        .skip(1)
        .map(|t| {
            let b: Vec<f64> = attr(t, "data-box").expect("data-box").split(' ').map(|v| v.parse().unwrap()).collect();
            let text = &t[t.find('>').unwrap() + 1..t.find("</text>").unwrap()];
            ([b[0], b[1], b[2], b[3]], text.to_string())
        })
        .collect()
}

/// The rows of the table of coincident points under a chart: letter, then each point's "series label" text.
pub fn svg_coincident(svg: &str) -> Vec<(String, Vec<String>)> {
    let Some(at) = svg.find("<g class=\"coincident\">") else { return Vec::new() };
    let table = &svg[at..at + svg[at..].find("</g>").unwrap()];
    table
        .split("<text ")
        .skip(1)
        .map(|row| {
            let spans: Vec<&str> = row
                .split("<tspan")
                .skip(1)
                .map(|s| &s[s.find('>').unwrap() + 1..s.find("</tspan>").unwrap()])
                .collect();
            (spans[0].to_string(), spans[1..].iter().map(|s| s.to_string()).collect())
        })
        .collect()
}

/// Whether two `x0 y0 x1 y1` boxes overlap.
pub fn overlap(a: &[f64; 4], b: &[f64; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}
