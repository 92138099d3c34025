//! The camera-path report of `raystream bench --camera-path`: per-frame Mrays/s of every configuration, the BVH
//! update of each frame, and the averages over the path.

use std::fmt::Write as _;

use raystream::bench::{BenchSettings, PathFrame};

use super::machine::Machine;

/// The files the camera-path report writes.
pub const PATH_REPORT_FILES: [&str; 2] = ["camera-path.md", "camera-path.json"];

/// `camera-path.md` and `camera-path.json` for the frames of `scene`.
pub fn path_report(
    machine: &Machine,
    settings: &BenchSettings,
    scene: &str,
    frames: &[PathFrame],
) -> Vec<(&'static str, Vec<u8>)> {
    let mut md = String::new();
    let first = frames.first().and_then(|f| f.measurements.first());
    let _ = writeln!(md, "# Camera path: {scene}\n");
    let _ = writeln!(
        md,
        "{} ({} cores), commit {}; {} frames of the scene's animation{}, {}x{} at {} spp ({}), packets on {}, single rays on {}, {} clock, {} \
         thread(s), median of {} repetition(s) per configuration and frame.{}\n",
        machine.cpu,
        machine.cores,
        machine.commit,
        frames.len(),
        match (frames.first(), frames.last()) {
            (Some(a), Some(b)) => format!(" ({} to {})", a.frame, b.frame),
            _ => String::new(),
        },
        first.map_or(0, |m| m.width),
        first.map_or(0, |m| m.height),
        first.map_or(0, |m| m.spp),
        first.map_or("?", |m| m.mode.name()),
        settings.kernels.label_for(raystream::render::RenderOptions::default().packet, settings.isa),
        settings.kernels.label_for(raystream::generate::PacketShape { width: 1, height: 1 }, settings.isa),
        settings.clock.name(),
        settings.threads,
        settings.reps,
        if settings.quick { " A --quick smoke run: its numbers mean little." } else { "" }
    );
    let Some(columns) = frames.first().map(|f| &f.measurements) else {
        return vec![(PATH_REPORT_FILES[0], md.into_bytes()), (PATH_REPORT_FILES[1], b"[]".to_vec())];
    };
    let names: Vec<String> = columns.iter().map(|m| format!("{} {}", m.policy, m.packet)).collect();
    let _ = writeln!(md, "Mrays/s per frame and configuration (policy, packet):\n");
    let _ = writeln!(md, "| frame | BVH | rays | {} |", names.join(" | "));
    let _ = writeln!(md, "|---|---|---|{}", "---|".repeat(names.len()));
    for f in frames {
        let cells: Vec<String> = f.measurements.iter().map(|m| format!("{:.3}", m.mrays_per_s)).collect();
        let rays = f.measurements.first().map_or(0, |m| m.rays);
        let _ = writeln!(
            md,
            "| {} | {} {:.3} s | {rays} | {} |",
            f.frame,
            f.bvh_update,
            f.bvh_update_seconds,
            cells.join(" | ")
        );
    }
    // Two averages: the mean of the frames' rates (each view weighs the same), and all rays over all time (what a
    // whole animation would take).
    let mean: Vec<String> = (0..names.len())
        .map(|k| {
            let sum: f64 = frames.iter().map(|f| f.measurements[k].mrays_per_s).sum();
            format!("{:.3}", sum / frames.len() as f64)
        })
        .collect();
    let pooled: Vec<String> = (0..names.len())
        .map(|k| {
            let rays: u64 = frames.iter().map(|f| f.measurements[k].rays).sum();
            let secs: f64 = frames.iter().map(|f| f.measurements[k].median_seconds).sum();
            format!("{:.3}", rays as f64 / secs.max(1e-12) / 1e6)
        })
        .collect();
    let _ = writeln!(md, "| mean of frames | | | {} |", mean.join(" | "));
    let _ = writeln!(md, "| all rays / all time | | | {} |", pooled.join(" | "));
    // The best configuration per frame: whether one view would have picked another policy.
    let _ = writeln!(md, "\nBest configuration per frame, and its speed-up over single rays (1x1):\n");
    let _ = writeln!(md, "| frame | best | Mrays/s | vs 1x1 | box tests/ray | prim tests/ray |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for f in frames {
        let Some(best) = f.measurements.iter().max_by(|a, b| a.mrays_per_s.total_cmp(&b.mrays_per_s)) else {
            continue;
        };
        let single = f.measurements[0].mrays_per_s;
        let total = best.stats.total();
        let _ = writeln!(
            md,
            "| {} | {} {} | {:.3} | {:.2}x | {:.1} | {:.1} |",
            f.frame,
            best.policy,
            best.packet,
            best.mrays_per_s,
            best.mrays_per_s / single.max(1e-12),
            total.box_tests_per_ray(),
            total.prim_tests_per_ray()
        );
    }
    let json = serde_json::to_vec_pretty(frames).unwrap_or_default();
    vec![(PATH_REPORT_FILES[0], md.into_bytes()), (PATH_REPORT_FILES[1], json)]
}
