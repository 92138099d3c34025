//! The `raystream bench` report: Markdown tables in the shape of Boulos et al. 2007's, the raw results as JSON, and
//! the SVG figures, from the library's [`raystream::bench`] measurements.

use std::fmt::Write as _;

use serde::Serialize;

use raystream::bench::{BenchSettings, Measurement, Mode};
use raystream::stats::{median, BounceStats};
use raystream::stream::RayType;

use super::machine::Machine;
use super::svg::{Chart, Series, XAxis, PALETTE};

/// Slowest over fastest repetition: the timing noise of one configuration.
fn spread(v: &[f64]) -> f64 {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(0.0, f64::max);
    if lo > 0.0 {
        hi / lo
    } else {
        1.0
    }
}

fn find<'a>(ms: &'a [Measurement], scene: &str, mode: Mode, policy: &str, packet: &str) -> Option<&'a Measurement> {
    ms.iter().find(|m| m.scene == scene && m.mode == mode && m.policy == policy && m.packet == packet)
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// The files a report consists of.
pub const REPORT_FILES: [&str; 5] =
    ["report.md", "results.json", "fig6_tests_vs_packet.svg", "fig8_tests_vs_depth.svg", "coherence.svg"];

/// The report's files, named as in [`REPORT_FILES`] and in that order: `report.md`, `results.json` and the SVG
/// figures. `notes` are printed near the top (skipped scenes, for instance).
pub fn report(
    machine: &Machine,
    settings: &BenchSettings,
    notes: &[String],
    ms: &[Measurement],
) -> Vec<(&'static str, Vec<u8>)> {
    let mut scenes: Vec<&str> = Vec::new();
    for m in ms {
        if !scenes.contains(&m.scene.as_str()) {
            scenes.push(&m.scene);
        }
    }
    // The figures are drawn for one scene: the paper's conference room when it was benchmarked.
    let focus = scenes.iter().copied().find(|s| *s == "conference").or(scenes.first().copied()).unwrap_or("");
    let packets: Vec<String> = settings.packets.iter().filter(|p| p.rays() > 1).map(|p| p.to_string()).collect();
    let fig_packet = packets.iter().find(|p| *p == "8x8").or(packets.last()).cloned().unwrap_or_default();

    let mut md = String::new();
    let _ = writeln!(md, "# raystream bench report\n");
    if settings.quick {
        let _ =
            writeln!(md, "**Quick smoke run (`--quick`): tiny images, one repetition; the numbers mean little.**\n");
    }
    let _ = writeln!(md, "- machine: {} ({} logical cores available)", machine.cpu, machine.cores);
    let _ = writeln!(md, "- commit: `{}`", machine.commit);
    let _ = writeln!(
        md,
        "- build: {} profile; target features compiled in: {}; RUSTFLAGS at build: {}",
        machine.profile,
        machine.target_features.join(", "),
        machine.rustflags.unwrap_or("(not visible to the crate)")
    );
    let _ = writeln!(
        md,
        "- settings: width {} (height keeps each scene's aspect), {} thread(s), {} timed repetition(s) per \
         configuration (medians; one more counted run per configuration for the work counters), packets {}, modes {}, \
         kernel {}, SIMD path {}",
        settings.width,
        settings.threads,
        settings.reps,
        packets.join(", "),
        settings.modes.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "),
        settings.kernel,
        settings.isa
    );
    let _ = writeln!(
        md,
        "- RCS: camera rays + shadow rays (`max_depth` 0). WRT: Whitted ray tracing to the scene's `max_depth`. \
         *single rays* = every ray traced alone (1x1). *single@P* = camera rays in PxP packets, secondary rays alone."
    );
    for n in notes {
        let _ = writeln!(md, "- note: {n}");
    }

    // Table 1.
    let _ = writeln!(md, "\n## Table 1: Mrays/s, single rays against packets, per packet size\n");
    let _ = writeln!(md, "Speedups are ratios within this run (same rays, same image).\n");
    for &mode in &settings.modes {
        for scene in &scenes {
            let single = find(ms, scene, mode, "single", "1x1").map(|m| m.mrays_per_s);
            let _ = writeln!(md, "### {scene}, {}\n", mode.name());
            let _ = writeln!(
                md,
                "| packet | single rays | single@P | runs | ray type | ray type / single rays | runs / single rays | ray type / runs |"
            );
            let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
            for p in &packets {
                let get = |pol: &str| find(ms, scene, mode, pol, p).map(|m| m.mrays_per_s);
                let (s1, ru, rt) = (get("single"), get("runs"), get("ray-type"));
                let r = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
                let _ = writeln!(
                    md,
                    "| {p} | {} | {} | {} | {} | {}x | {}x | {}x |",
                    fmt_opt(single, 3),
                    fmt_opt(s1, 3),
                    fmt_opt(ru, 3),
                    fmt_opt(rt, 3),
                    fmt_opt(r(rt, single), 2),
                    fmt_opt(r(ru, single), 2),
                    fmt_opt(r(rt, ru), 2)
                );
            }
            let _ = writeln!(md);
        }
    }

    // Table 2.
    let _ = writeln!(md, "## Table 2: RCS and WRT, Mrays/s per scene\n");
    let _ = writeln!(
        md,
        "Ray-type policy at {fig_packet}, and the best packet size; single rays for reference. Rays counted are all \
         rays traced (camera, shadow and secondary).\n"
    );
    let _ = writeln!(
        md,
        "| scene | image | mode | rays/frame | single rays | ray type {fig_packet} | best packet (ray type) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for scene in &scenes {
        for &mode in &settings.modes {
            let Some(base) = find(ms, scene, mode, "single", "1x1") else { continue };
            let at = find(ms, scene, mode, "ray-type", &fig_packet).map(|m| m.mrays_per_s);
            let best = ms
                .iter()
                .filter(|m| m.scene == *scene && m.mode == mode && m.policy == "ray-type")
                .max_by(|a, b| a.mrays_per_s.total_cmp(&b.mrays_per_s));
            let _ = writeln!(
                md,
                "| {scene} | {}x{} | {} | {} | {:.3} | {} | {} |",
                base.width,
                base.height,
                mode.name(),
                base.rays,
                base.mrays_per_s,
                fmt_opt(at, 3),
                best.map_or("–".into(), |b| format!("{:.3} ({})", b.mrays_per_s, b.packet))
            );
        }
    }

    let _ = writeln!(md, "\n## Table 3: DRT (distribution ray tracing)\n");
    let _ = writeln!(
        md,
        "Not available until distribution effects exist: raystream traces Whitted ray trees only (no area lights, \
         glossy sampling or depth of field yet), so the paper's Table 3 (DRT at 4/16/64 spp with one pixel's samples \
         per packet) cannot be measured.\n"
    );

    // Work counters.
    let _ = writeln!(md, "## Work per ray, every configuration\n");
    let _ = writeln!(
        md,
        "Box and primitive tests are per-ray tests (a packet's first-hit test counts once); *lanes* is the mean number \
         of rays a packet carries into a node it visits, *occupancy* that over the packet's size (1 for single rays). \
         *spread* = slowest / fastest timed repetition (noise). *count overhead* = median counted render time / \
         median uncounted time, pairs interleaved.\n"
    );
    let _ = writeln!(
        md,
        "| scene | mode | policy | packet | rays | Mrays/s | spread | box/ray | prim/ray | rays/packet | lanes | occupancy | count overhead |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for m in ms {
        let t = m.stats.total();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.3} | {:.2} | {:.2} | {:.2} | {:.1} | {:.2} | {:.3} | {:.3} |",
            m.scene,
            m.mode.name(),
            m.policy,
            m.packet,
            m.rays,
            m.mrays_per_s,
            spread(&m.seconds),
            t.box_tests_per_ray(),
            t.prim_tests_per_ray(),
            t.rays_per_packet(),
            t.mean_active_lanes(),
            t.occupancy(),
            m.counted_seconds / m.median_seconds.max(1e-12)
        );
    }
    let overheads: Vec<f64> = ms.iter().map(|m| m.counted_seconds / m.median_seconds.max(1e-12)).collect();
    if let Some(overhead) = median(&overheads) {
        let _ = writeln!(md, "\nMedian counting overhead over all configurations: {overhead:.3}x.\n");
    }

    for policy in ["ray-type", "runs"] {
        if let Some(m) = find(ms, focus, Mode::Wrt, policy, &fig_packet) {
            let _ = writeln!(md, "## Per depth and type: {focus}, WRT, {policy}, {fig_packet}\n");
            let _ = writeln!(md, "```text\n{}```\n", m.stats.table());
        }
    }

    let _ = writeln!(md, "## Figures ({focus}, WRT)\n");
    let _ = writeln!(md, "![Figure 6](fig6_tests_vs_packet.svg)\n");
    let _ = writeln!(md, "![Figure 8](fig8_tests_vs_depth.svg)\n");
    let _ = writeln!(md, "![Coherence](coherence.svg)\n");

    #[derive(Serialize)]
    struct Json<'a> {
        machine: &'a Machine,
        settings: &'a BenchSettings,
        notes: &'a [String],
        measurements: &'a [Measurement],
    }
    // Plain data (strings, numbers, vectors): serialising it cannot fail.
    let json = serde_json::to_string_pretty(&Json { machine, settings, notes, measurements: ms })
        .expect("the report serialises");
    vec![
        ("report.md", md.into_bytes()),
        ("results.json", json.into_bytes()),
        ("fig6_tests_vs_packet.svg", fig6(ms, focus, &packets).into_bytes()),
        ("fig8_tests_vs_depth.svg", fig8(ms, focus, &fig_packet).into_bytes()),
        ("coherence.svg", coherence(ms, focus, &fig_packet).into_bytes()),
    ]
}

/// Figure 6: box and primitive tests per ray against packet size, one line per ray type (ray-type policy; the 1x1
/// point is the single-ray baseline).
fn fig6(ms: &[Measurement], scene: &str, packets: &[String]) -> String {
    let mut xs = vec!["1x1".to_string()];
    xs.extend(packets.iter().cloned());
    let at = |p: &str| {
        let policy = if p == "1x1" { "single" } else { "ray-type" };
        find(ms, scene, Mode::Wrt, policy, p).map(|m| m.stats.by_type())
    };
    let mut series = Vec::new();
    for (k, kind) in RayType::ALL.into_iter().enumerate() {
        let get = |f: fn(&BounceStats) -> f64| -> Vec<Option<f64>> {
            xs.iter().map(|p| at(p).map(|b| b[kind.index()]).filter(|b| b.rays > 0).map(|b| f(&b))).collect()
        };
        let boxes = get(BounceStats::box_tests_per_ray);
        if boxes.iter().all(Option::is_none) {
            continue;
        }
        series.push(Series::categorical(format!("{} box", kind.name()), &boxes, PALETTE[k], false));
        let prims = get(BounceStats::prim_tests_per_ray);
        series.push(Series::categorical(format!("{} prim", kind.name()), &prims, PALETTE[k], true));
    }
    Chart {
        title: format!("Fig. 6: tests per ray vs packet size ({scene}, WRT, ray type)"),
        x_label: "packet size".into(),
        y_label: "tests per ray (solid: box, dashed: primitive)".into(),
        x_axis: XAxis::Categories(xs),
        series,
        ring_legend: None,
    }
    .render()
}

fn depth_axis(ms: &[Measurement], scene: &str, packet: &str) -> Vec<String> {
    let deepest = ms
        .iter()
        .filter(|m| m.scene == scene && m.mode == Mode::Wrt && m.packet == packet)
        .filter_map(|m| m.stats.max_depth_reached())
        .max()
        .unwrap_or(0);
    // Past a dozen bounces the rays are few and the curves mere noise.
    (0..=deepest.min(12)).map(|d| d.to_string()).collect()
}

/// Figure 8: box and primitive tests per ray against bounce depth, ray-type policy against runs.
fn fig8(ms: &[Measurement], scene: &str, packet: &str) -> String {
    let xs = depth_axis(ms, scene, packet);
    let mut series = Vec::new();
    for (k, policy) in ["ray-type", "runs"].into_iter().enumerate() {
        let Some(m) = find(ms, scene, Mode::Wrt, policy, packet) else { continue };
        let depths = m.stats.by_depth();
        let get = |f: fn(&BounceStats) -> f64| -> Vec<Option<f64>> {
            (0..xs.len()).map(|d| depths.get(d).filter(|b| b.rays > 0).map(f)).collect()
        };
        let boxes = get(BounceStats::box_tests_per_ray);
        series.push(Series::categorical(format!("{policy} box"), &boxes, PALETTE[k], false));
        let prims = get(BounceStats::prim_tests_per_ray);
        series.push(Series::categorical(format!("{policy} prim"), &prims, PALETTE[k], true));
    }
    Chart {
        title: format!("Fig. 8: tests per ray vs depth ({scene}, WRT, {packet})"),
        x_label: "bounce depth".into(),
        y_label: "tests per ray (solid: box, dashed: primitive)".into(),
        x_axis: XAxis::Categories(xs),
        series,
        ring_legend: None,
    }
    .render()
}

/// Mean rays a packet carries into each node it visits, by depth and ray type, ray-type policy (solid) against
/// runs (dashed).
fn coherence(ms: &[Measurement], scene: &str, packet: &str) -> String {
    let xs = depth_axis(ms, scene, packet);
    let mut series = Vec::new();
    for (dashed, policy) in [(false, "ray-type"), (true, "runs")] {
        let Some(m) = find(ms, scene, Mode::Wrt, policy, packet) else { continue };
        for (k, kind) in RayType::ALL.into_iter().enumerate() {
            let values: Vec<Option<f64>> = (0..xs.len())
                .map(|d| {
                    m.stats
                        .bounces
                        .get(d)
                        .map(|l| l[kind.index()])
                        .filter(|b| b.rays > 0)
                        .map(|b| b.mean_active_lanes())
                })
                .collect();
            if values.iter().any(Option::is_some) {
                series.push(Series::categorical(format!("{policy} {}", kind.name()), &values, PALETTE[k], dashed));
            }
        }
    }
    Chart {
        title: format!("Coherence: rays carried per packet node visit ({scene}, WRT, {packet})"),
        x_label: "bounce depth".into(),
        y_label: "mean active lanes per node visit".into(),
        x_axis: XAxis::Categories(xs),
        series,
        ring_legend: None,
    }
    .render()
}
