//! The `raystream accuracy` report: the measurements as CSV, and per scene two error–time plots, from the library's
//! [`raystream::accuracy`] measurements.

use raystream::accuracy::Measurement;

use super::svg::{Chart, Point, Series, XAxis, PALETTE};

/// The CSV header of [`csv_row`].
pub const CSV_HEADER: &str =
    "scene,knob,value,spp,cutoff,max_depth,triangle,boxes,seconds,rays,rmse,rel_mse,rmse_knob,rel_mse_knob";

/// One measurement as a CSV line (no newline).
pub fn csv_row(m: &Measurement) -> String {
    let s = &m.setting;
    format!(
        "{},{},{},{},{:e},{},{:?},{:?},{:.6},{},{:.6e},{:.6e},{:.6e},{:.6e}",
        m.scene.replace(',', ";"),
        s.knob,
        s.value,
        s.spp,
        s.cutoff,
        s.max_depth,
        s.triangle,
        s.boxes,
        m.seconds,
        m.rays,
        m.rmse,
        m.rel_mse,
        m.rmse_knob,
        m.rel_mse_knob
    )
}

/// `rows` as a CSV file: the header, then one line per measurement.
pub fn csv(rows: &[Measurement]) -> String {
    let mut text = String::from(CSV_HEADER);
    text.push('\n');
    for m in rows {
        text.push_str(&csv_row(m));
        text.push('\n');
    }
    text
}

/// The error–time plane of one scene: median render time against RMSE against the reference, one colour and line
/// per knob in sweep order, each point labelled with its setting, and the non-dominated settings (the frontier:
/// nothing both faster and more accurate) ringed.
pub fn plot_total(scene: &str, rows: &[Measurement]) -> String {
    plot(&format!("{scene}: RMSE against the reference, against time"), "RMSE against the reference", rows, |m| m.rmse)
}

/// [`plot_total`] with each knob's own error: RMSE against the isolating reference (same spp, every other knob
/// accurate). At 1 spp anti-aliasing error hides every other knob in [`plot_total`]; this plot shows them.
pub fn plot_knob(scene: &str, rows: &[Measurement]) -> String {
    plot(&format!("{scene}: each knob's own RMSE, against time"), "RMSE of the knob alone", rows, |m| m.rmse_knob)
}

/// The knobs of `rows` in sweep order, the reference left out: the series of either plot.
pub fn knobs<'a>(rows: impl IntoIterator<Item = &'a Measurement>) -> Vec<&'static str> {
    let mut knobs: Vec<&'static str> = Vec::new();
    for m in rows.into_iter().filter(|m| m.setting.knob != "reference") {
        if !knobs.contains(&m.setting.knob) {
            knobs.push(m.setting.knob);
        }
    }
    knobs
}

fn plot(title: &str, y_label: &str, rows: &[Measurement], error: fn(&Measurement) -> f64) -> String {
    let rows: Vec<&Measurement> = rows.iter().filter(|m| m.setting.knob != "reference").collect();
    let dominated = |m: &Measurement| {
        rows.iter()
            .any(|o| o.seconds <= m.seconds && error(o) <= error(m) && (o.seconds < m.seconds || error(o) < error(m)))
    };
    let series = knobs(rows.iter().copied())
        .into_iter()
        .enumerate()
        .map(|(k, knob)| Series {
            name: knob.to_string(),
            points: rows
                .iter()
                .filter(|m| m.setting.knob == knob)
                .map(|m| {
                    Some(Point {
                        x: m.seconds,
                        y: error(m),
                        label: Some(m.setting.value.clone()),
                        title: Some(format!("{knob} = {}: {:.4} s, RMSE {:.3e}", m.setting.value, m.seconds, error(m))),
                        ringed: !dominated(m),
                    })
                })
                .collect(),
            color: PALETTE[k % PALETTE.len()],
            dashed: false,
        })
        .collect();
    Chart {
        title: title.to_string(),
        x_label: "render time, seconds (median)".into(),
        y_label: y_label.to_string(),
        x_axis: XAxis::Values,
        series,
        ring_legend: Some("frontier".into()),
    }
    .render()
}
