//! The report of `raystream bench --render-vs-trace SCENE`: each mode's full render against a trace-only replay of
//! its own rays ([`raystream::replay`]), with issue 8's targets beside the figures.

use std::fmt::Write as _;

use raystream::bench::Mode;
use raystream::replay::Comparison;
use serde::Serialize;

use super::machine::Machine;

/// The files the report writes.
pub const REPLAY_REPORT_FILES: [&str; 2] = ["render-vs-trace.md", "render-vs-trace.json"];

/// The share of the trace-only speed a render must keep (issue 8, §4).
pub const KEPT_TARGET: f64 = 0.60;

/// The one-core render target of `mode` in Mrays/s (issue 8, §4: 10 in RCS, 5 in WRT), if it has one.
pub fn render_target(mode: Mode) -> Option<f64> {
    match mode {
        Mode::Rcs => Some(10.0),
        Mode::Wrt => Some(5.0),
        Mode::Drt => None,
    }
}

/// What the report says about the run: the scene, the image and how it was timed.
#[derive(Clone, Debug, Serialize)]
pub struct ReplaySetup {
    /// The scene file, or `default`.
    pub scene: String,
    /// Image width and height.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Assembly policy and packet: `ray-type 8x8`.
    pub config: String,
    /// Worker threads of the render (the replay runs on one).
    pub threads: usize,
    /// Rounds (each a render and a replay).
    pub reps: usize,
    /// `wall` or `cpu`.
    pub clock: String,
    /// Load average (1 minute) before the run.
    pub load: Option<f64>,
}

/// One row of the report.
#[derive(Serialize)]
struct Row<'a> {
    mode: &'static str,
    #[serde(flatten)]
    comparison: &'a Comparison,
    render_mrays: f64,
    trace_mrays: f64,
    kept: f64,
    kept_target: f64,
    render_target_mrays: Option<f64>,
}

/// `render-vs-trace.md` and `render-vs-trace.json`.
pub fn report(machine: &Machine, setup: &ReplaySetup, rows: &[(Mode, Comparison)]) -> Vec<(&'static str, Vec<u8>)> {
    let mut md = String::new();
    let _ = writeln!(md, "# Full render against trace-only on the same rays: {}\n", setup.scene);
    let _ = writeln!(
        md,
        "{} ({} cores), commit {}, {} build; {}x{}, {}, {} thread(s), {} clock, median of {} round(s) (a render then \
         a replay of its own batches, same kernel and packets, on one thread, outside loading and building){}.\n",
        machine.cpu,
        machine.cores,
        machine.commit,
        machine.profile,
        setup.width,
        setup.height,
        setup.config,
        setup.threads,
        setup.clock,
        setup.reps,
        setup.load.map_or(String::new(), |l| format!("; load average {l:.2} before the run"))
    );
    let _ = writeln!(
        md,
        "| mode | kernel | rays | render s | render Mrays/s | target | trace-only s | trace-only Mrays/s | kept | \
         target |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut json = Vec::new();
    for (mode, c) in rows {
        let target = render_target(*mode);
        let verdict = |ok: bool| if ok { "met" } else { "missed" };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.3} | {:.2} | {} | {:.3} | {:.2} | {:.2} | {:.2} ({}) |",
            mode.name(),
            c.kernel,
            c.rays,
            c.render_seconds,
            c.render_mrays(),
            target.map_or("-".to_string(), |t| format!("{t:.0} ({})", verdict(c.render_mrays() >= t))),
            c.trace_seconds,
            c.trace_mrays(),
            c.kept(),
            KEPT_TARGET,
            verdict(c.kept() >= KEPT_TARGET)
        );
        json.push(Row {
            mode: mode.name(),
            comparison: c,
            render_mrays: c.render_mrays(),
            trace_mrays: c.trace_mrays(),
            kept: c.kept(),
            kept_target: KEPT_TARGET,
            render_target_mrays: target,
        });
    }
    let json = serde_json::json!({ "machine": machine, "setup": setup, "rows": json });
    let json = serde_json::to_vec_pretty(&json).expect("plain data serialises");
    vec![(REPLAY_REPORT_FILES[0], md.into_bytes()), (REPLAY_REPORT_FILES[1], json)]
}
